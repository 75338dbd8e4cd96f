"""The Ray engine: every stage and every repeat is a Ray task (extra ``virtr[cluster]``).

Per batch the driver hashes its site (:class:`~virtr.experiment.sitecache.SiteHasher`), puts
each file's bytes in Ray's object store once per SHA-256, and submits one task per job with the
manifest and the object references. A worker materialises the files it lacks into its node's
cache, runs the job in a private copy of the site and returns what the job wrote
(:mod:`virtr.experiment.sitecache`); the driver writes that into its site, with Ctrl-C held
back until the write is complete, so no worker needs the driver's filesystem.

Resources: a repeat takes ``num_cpus=2`` (the robot's estimator and the LiDAR child process)
and :data:`REPEAT_MEMORY_BYTES`; a stage ``num_cpus=2`` and :data:`STAGE_MEMORY_BYTES`. A task
whose worker dies, or that raises an error other than a virtr error, is retried once
(``max_retries=1, retry_exceptions=True``); a virtr error is deterministic under the seeds and
is reported at once. Ctrl-C cancels the tasks still running and leaves no half-written run.
On a cluster whose largest node has fewer CPUs or less memory, the requests shrink to it.
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from virtr.core.errors import ConfigError, VirtrError
from virtr.experiment.engine import Done, Job, Outcome
from virtr.experiment.sitecache import (
    Manifest,
    NodeCache,
    SiteHasher,
    apply_changes,
    apply_repeat,
    repeat_outputs,
    site_changes,
)

REPEAT_MEMORY_BYTES = 2 * 1024**3
"""Memory a repeat reserves on its node (one repeat measured ~0.35 GB resident for the robot's
process on the parking twin, plus the LiDAR child process and the scratch site), bytes."""
STAGE_MEMORY_BYTES = 4 * 1024**3
"""Memory a stage reserves (the model reconstruction samples up to 15 M points), bytes."""


def _task(job: Job, manifest: Manifest, refs: dict[str, Any]) -> tuple[str, Any, float]:
    """Worker: run ``job`` in a scratch copy of its site; returns (error or "", outputs, wall_s).

    ``wall_s`` is the job's own time (not the copy of the site or the collection of outputs).

    A virtr error comes back as its text (not retried); other exceptions propagate to Ray.
    """
    import ray

    cache = NodeCache()
    with cache.site(job.site.name, manifest, lambda sha: ray.get(refs[sha])) as site:
        t0 = time.perf_counter()
        try:
            figures = job.fn(site, *job.args) or {}
        except VirtrError as e:
            return f"{type(e).__name__}: {e}", None, time.perf_counter() - t0
        wall_s = time.perf_counter() - t0
        if job.is_repeat:
            out: Any = (figures, repeat_outputs(site, job.route, job.run_id))
        else:
            out = (figures, site_changes(site, manifest))
    return "", out, wall_s


def _reason(exc: BaseException) -> str:
    """``Type: message`` of a failed task (the cause inside Ray's wrapper when there is one)."""
    cause = getattr(exc, "cause", None)
    e = cause if isinstance(cause, BaseException) else exc
    text = str(e).strip().splitlines()
    reason = f"{type(e).__name__}: {text[-1] if text else ''}"[:500]
    if "No module named 'virtr" in reason:
        reason += " (install virtr with its extras on every node of the Ray cluster)"
    return reason


_H2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + b"\x00\x00\x00\x04\x00\x00\x00\x00\x00"
"""An HTTP/2 client preface and an empty SETTINGS frame: Ray's GCS (gRPC) answers with a
SETTINGS frame of its own."""


def _check_reachable(address: str) -> None:
    """Refuse at once a ``HOST:PORT`` where no Ray cluster answers (Ray itself retries for
    minutes, or hangs on a port that accepts connections but is not Ray's).

    Raises:
        ConfigError: no TCP connection within 3 s, or no gRPC (HTTP/2) reply within 3 s.
    """
    import socket

    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit() or "://" in address:
        return  # "auto", or a scheme Ray resolves itself
    try:
        with socket.create_connection((host or "127.0.0.1", int(port)), timeout=3.0) as s:
            s.sendall(_H2_PREFACE)
            reply = b""
            while len(reply) < 9:
                chunk = s.recv(9 - len(reply))
                if not chunk:
                    break
                reply += chunk
    except TimeoutError:
        reply = b""
    except OSError as e:
        raise ConfigError(
            f"no Ray cluster answers at {address} ({e.strerror or e}); start one with "
            "`ray start --head` there, or leave --ray-address out for a local instance"
        ) from None
    if len(reply) < 9 or reply[3] != 0x04:  # the server's first frame is SETTINGS (type 4)
        raise ConfigError(
            f"something listens at {address} but it is not a Ray cluster (no gRPC reply); "
            "give the head node's GCS address (`ray status` there shows it, port 6379 by "
            "default), or leave --ray-address out for a local instance"
        )


@contextlib.contextmanager
def _sigint_held() -> Iterator[None]:
    """Hold Ctrl-C back until the block is done (then raise it), so a write completes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got: list[int] = []
    old = signal.signal(signal.SIGINT, lambda signum, frame: got.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
    if got:
        raise KeyboardInterrupt


class RayEngine:
    """Jobs as Ray tasks on a local Ray instance (default) or the cluster at ``address``.

    Args:
        address: ``None`` starts a local Ray instance (shut down by :meth:`close`); ``"auto"``
            or ``HOST:PORT`` joins an existing cluster. When Ray is already initialised in
            this process it is used as it is.
        num_cpus: CPUs of a local instance (None: all of this machine's).
        repeat_memory_bytes: memory a repeat task reserves, bytes.
        stage_memory_bytes: memory a stage task reserves, bytes.

    Raises:
        ConfigError: Ray is not installed.
    """

    name = "ray"

    def __init__(
        self,
        address: str | None = None,
        num_cpus: int | None = None,
        repeat_memory_bytes: int = REPEAT_MEMORY_BYTES,
        stage_memory_bytes: int = STAGE_MEMORY_BYTES,
    ) -> None:
        try:
            import ray
        except ImportError:
            raise ConfigError(
                "the ray engine needs Ray: pip install 'virtr[cluster]' (or use --engine local)"
            ) from None
        self._ray = ray
        self._owns = False
        if not ray.is_initialized():
            kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
            if address is None:
                kw.update(address="local", num_cpus=num_cpus)
            else:
                _check_reachable(address)
                kw.update(address=address)
            try:
                ray.init(**kw)
            except (ConnectionError, ValueError, RuntimeError) as e:
                raise ConfigError(
                    f"cannot reach a Ray cluster at {address!r} ({e}); start one with "
                    "`ray start --head` or leave --ray-address out for a local instance"
                ) from None
            self._owns = True
        fn = ray.remote(_task)
        cpus, memory = self._largest_node()
        opts = {"max_retries": 1, "retry_exceptions": True, "num_cpus": min(2, cpus)}
        self._repeat = fn.options(memory=min(int(repeat_memory_bytes), memory), **opts)
        self._stage = fn.options(memory=min(int(stage_memory_bytes), memory), **opts)
        self._hasher = SiteHasher()
        self._refs: dict[str, Any] = {}

    def _largest_node(self) -> tuple[float, int]:
        """The most CPUs and memory (bytes) any live node offers: a request above them would
        wait forever, so a smaller node runs the tasks with what it has."""
        nodes = [n["Resources"] for n in self._ray.nodes() if n.get("Alive")]
        if not nodes:
            raise ConfigError("the Ray cluster has no live node; start one with `ray start`")
        cpus = max(float(r.get("CPU", 0.0)) for r in nodes)
        memory = max(int(r.get("memory", 0)) for r in nodes)
        if cpus < 1 or memory <= 0:
            raise ConfigError(f"no Ray node has a CPU and memory to run on ({nodes})")
        return cpus, memory

    def _manifest(self, site: Path, runs: set[str]) -> tuple[Manifest, dict[str, Any]]:
        """The site's manifest (with the run folders ``runs``) and an object reference per hash
        (each put once)."""
        manifest = self._hasher.manifest(site, sorted(runs))
        for rel, sha in manifest.items():
            if sha not in self._refs:
                self._refs[sha] = self._ray.put((site / rel).read_bytes())
        return manifest, {sha: self._refs[sha] for sha in set(manifest.values())}

    def run(self, jobs: Sequence[Job], done: Done) -> None:
        """Submit the batch, then write each job's outputs into its site as it finishes."""
        ray = self._ray
        pending: dict[Any, Job] = {}
        sites: dict[Path, tuple[Manifest, dict[str, Any]]] = {}
        reads: dict[Path, set[str]] = {}
        for job in jobs:
            reads.setdefault(job.site, set()).update(job.reads)
        for job in jobs:
            if job.site not in sites:
                sites[job.site] = self._manifest(job.site, reads[job.site])
            task = self._repeat if job.is_repeat else self._stage
            pending[task.remote(job, *sites[job.site])] = job
        try:
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=1)
                job = pending.pop(ready[0])
                with _sigint_held():
                    done(job, self._finish(job, ready[0]))
        except BaseException:  # Ctrl-C, or the driver failed to record a result
            self._cancel(list(pending))
            raise
        # let Ray free the bytes of file versions this batch no longer used (an old graph.sqlite)
        used = {sha for manifest, _ in sites.values() for sha in manifest.values()}
        self._refs = {sha: ref for sha, ref in self._refs.items() if sha in used}

    def _finish(self, job: Job, ref: Any) -> Outcome:
        """Write a finished task's outputs into the driver's site; its outcome."""
        try:
            error, out, wall_s = self._ray.get(ref)
        except self._ray.exceptions.RayError as e:  # after its retry
            return Outcome(error=_reason(e))
        if error:
            return Outcome(error=error, wall_s=wall_s)
        figures, outputs = out
        try:
            if job.is_repeat:
                apply_repeat(job.site, job.route, job.run_id, outputs)
            else:
                apply_changes(job.site, outputs)
        except VirtrError as e:
            return Outcome(error=f"{type(e).__name__}: {e}", wall_s=wall_s)
        return Outcome(figures=figures, wall_s=wall_s)

    def _cancel(self, refs: list[Any]) -> None:
        """Stop running tasks now: kill their workers (``force``: an interrupt would wait for
        the job's C code to return; the LiDAR child goes with its worker, and the next task on
        the node removes the scratch site left behind)."""
        for r in refs:
            with contextlib.suppress(Exception):
                self._ray.cancel(r, force=True)

    def close(self) -> None:
        """Drop the object references; shut down the local instance this engine started."""
        self._refs.clear()
        if self._owns and self._ray.is_initialized():
            self._ray.shutdown()
        self._owns = False
