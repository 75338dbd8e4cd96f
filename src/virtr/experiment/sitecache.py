"""A site's files by content hash, for workers that do not share the driver's filesystem.

The driver describes its site as a *manifest* (relative path -> SHA-256 of the bytes) and makes
each file's bytes available once per hash (the Ray engine puts them in Ray's object store). A
worker materialises the manifest into a per-node cache (``<cache>/blobs/<sha256>``, fetched once
per node and checked against its hash), copies it into a private scratch site (copies, not
links: SQLite and some writers change files in place), runs the job there and returns what the
job wrote: for a stage, every file added, changed or deleted (:func:`site_changes`); for a
repeat, its run folder and its rows of the route's pose graph (:func:`repeat_outputs`). The
driver writes them into its site (:func:`apply_changes`, :func:`apply_repeat`): each new folder
atomically, each file atomically, a run's graph rows in one transaction.

Nothing here imports Ray; the fetch of a missing blob is a callable.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import tempfile
import uuid
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from virtr.core.errors import DataError
from virtr.io.atomic import atomic_dir, atomic_path, sha256_file

Manifest = dict[str, str]
"""Relative POSIX path in the site -> hex SHA-256 of the file's bytes."""

_SKIP_DIRS = {"runs", "evaluation"}
"""Top-level site folders a job neither needs nor writes (runs come back as run outputs)."""
_SKIP_NAMES = {"experiment.json"}


def _skipped(rel: Path) -> bool:
    """Bookkeeping the driver keeps to itself: runs, records, locks, journals, temporaries."""
    name = rel.name
    return (
        rel.parts[0] in _SKIP_DIRS
        or name in _SKIP_NAMES
        or name.startswith(".")
        or any(p.startswith(".") for p in rel.parts[:-1])
        or name.endswith((".lock", "-wal", "-shm", "-journal"))
    )


class SiteHasher:
    """Manifests of a site folder, rehashing only files whose size or mtime changed."""

    def __init__(self) -> None:
        self._known: dict[tuple[str, int, int], str] = {}

    def manifest(self, site: Path, runs: Iterable[str] = ()) -> Manifest:
        """The site's manifest (files a job may read; see :func:`_skipped`), with the files of
        the run folders ``runs`` (``<route>/<run-id>``: what a stage reads of them)."""
        out: Manifest = {}
        if not site.is_dir():
            return out
        for p in sorted(site.rglob("*")):
            rel = p.relative_to(site)
            if p.is_file() and not p.is_symlink() and not _skipped(rel):
                out[rel.as_posix()] = self._hash(p)
        for run in runs:
            folder = site / "runs" / run
            for p in sorted(folder.rglob("*")) if folder.is_dir() else ():
                rel = p.relative_to(site)
                if p.is_file() and not p.is_symlink() and not _skipped(Path(*rel.parts[1:])):
                    out[rel.as_posix()] = self._hash(p)
        return out

    def _hash(self, p: Path) -> str:
        st = p.stat()
        key = (str(p), st.st_size, st.st_mtime_ns)
        if key not in self._known:
            self._known[key] = sha256_file(p)
        return self._known[key]


def default_cache_root() -> Path:
    """``$VIRTR_NODE_CACHE`` or ``<tmp>/virtr-node-cache`` (one per node)."""
    return Path(
        os.environ.get("VIRTR_NODE_CACHE") or Path(tempfile.gettempdir()) / "virtr-node-cache"
    )


class NodeCache:
    """Content-addressed blobs on one node and private scratch sites built from them.

    Args:
        root: the cache folder (created).
    """

    def __init__(self, root: Path | None = None) -> None:
        self.root = Path(root or default_cache_root())
        self.blobs = self.root / "blobs"
        self.scratch = self.root / "scratch"
        self.blobs.mkdir(parents=True, exist_ok=True)
        self.scratch.mkdir(parents=True, exist_ok=True)

    def blob(self, sha256: str, fetch: Callable[[str], bytes]) -> Path:
        """The cached file of ``sha256``, fetched (and checked) when this node lacks it.

        Raises:
            DataError: the fetched bytes do not have that hash.
        """
        path = self.blobs / sha256
        if path.is_file():
            return path
        data = fetch(sha256)
        got = hashlib.sha256(data).hexdigest()
        if got != sha256:
            raise DataError(f"site file {sha256[:12]}... arrived with hash {got[:12]}...; rerun")
        with atomic_path(path, suffix="") as tmp:  # two tasks may fetch it at once: both are fine
            tmp.write_bytes(data)
        return path

    @contextlib.contextmanager
    def site(self, name: str, manifest: Manifest, fetch: Callable[[str], bytes]) -> Iterator[Path]:
        """A private copy of the site (folder called ``name``) for one job; removed after."""
        self._remove_orphans()
        box = self.scratch / f"{os.getpid()}-{uuid.uuid4().hex[:12]}"
        site = box / name
        try:
            site.mkdir(parents=True)
            for rel, sha in manifest.items():
                dst = site / rel
                dst.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(self.blob(sha, fetch), dst)
            yield site
        finally:
            shutil.rmtree(box, ignore_errors=True)

    def _remove_orphans(self) -> None:
        """Scratch sites of worker processes that no longer run (a cancelled task's)."""
        for box in self.scratch.iterdir():
            pid = box.name.split("-", 1)[0]
            if pid.isdigit() and not _alive(int(pid)):
                shutil.rmtree(box, ignore_errors=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@dataclass(frozen=True)
class SiteChanges:
    """What a stage wrote: ``files`` relative path -> bytes (new or changed), ``deleted``."""

    files: dict[str, bytes]
    deleted: tuple[str, ...] = ()


def site_changes(site: Path, before: Manifest) -> SiteChanges:
    """The files a job added, changed or deleted in ``site`` against ``before`` (the run
    folders shipped with a stage are its inputs: never returned, never deleted)."""
    now = SiteHasher().manifest(site)
    files = {rel: (site / rel).read_bytes() for rel, sha in now.items() if before.get(rel) != sha}
    gone = (rel for rel in set(before) - set(now) if not _skipped(Path(rel)))
    return SiteChanges(files, tuple(sorted(gone)))


def apply_changes(site: Path, changes: SiteChanges) -> None:
    """Write a stage's changes into the driver's site.

    Files under a folder the site does not have yet are written as that whole folder at once
    (:func:`~virtr.io.atomic.atomic_dir`); the others one by one, each atomically.
    """
    groups: dict[Path, dict[Path, bytes]] = {}
    for rel, data in changes.files.items():
        top = Path(rel).parent
        new = None
        while top != Path(".") and not (site / top).exists():
            new, top = top, top.parent
        if new is None:
            with atomic_path(site / rel) as tmp:
                tmp.write_bytes(data)
        else:
            groups.setdefault(new, {})[Path(rel).relative_to(new)] = data
    for folder, files in groups.items():
        with atomic_dir(site / folder) as tmp:
            for rel, data in files.items():
                (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
                (tmp / rel).write_bytes(data)
    for rel in changes.deleted:
        (site / rel).unlink(missing_ok=True)


@dataclass(frozen=True)
class RepeatOutputs:
    """A repeat's run folder (name -> bytes) and its graph rows (vertices, edges)."""

    files: dict[str, bytes]
    vertices: list[Any]
    edges: list[Any]


def repeat_outputs(site: Path, route: str, run_id: str) -> RepeatOutputs:
    """Read what ``run_repeat`` wrote in a scratch site: the run folder and the run's graph rows."""
    from virtr.graph.routes import route_graph_path
    from virtr.graph.store import GraphStore

    run = site / "runs" / route / run_id
    files = {p.relative_to(run).as_posix(): p.read_bytes() for p in run.rglob("*") if p.is_file()}
    verts: list[Any] = []
    edges: list[Any] = []
    db = route_graph_path(site, route)
    with GraphStore.open(db) as g:
        if any(r["run_id"] == run_id for r in g.runs()):
            verts = g.vertices(run_id)
            ids = {int(v.id) for v in verts}
            edges = [e for e in g.edges("repeat") if e.to_id in ids or e.from_id in ids]
    return RepeatOutputs(files, verts, edges)


def apply_repeat(site: Path, route: str, run_id: str, out: RepeatOutputs) -> Path:
    """Write the run folder atomically, then append its graph rows in one transaction.

    The vertex ids are shifted past the driver's last vertex when other runs came first.

    Raises:
        InputError: the run folder or the run in the graph exists already.
    """
    from virtr.core.errors import InputError
    from virtr.graph.routes import route_graph_path
    from virtr.graph.store import GraphStore

    run = site / "runs" / route / run_id
    if run.exists():
        raise InputError(f"run {run} exists already; remove it to repeat it again")
    with atomic_dir(run) as tmp:
        for rel, data in out.files.items():
            (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
            (tmp / rel).write_bytes(data)
    if out.vertices:
        with GraphStore.open(route_graph_path(site, route), readonly=False) as g:
            g.append_repeat(run_id, out.vertices, out.edges, renumber=True)
    return run
