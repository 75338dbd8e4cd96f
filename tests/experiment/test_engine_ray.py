"""The Ray engine against the local engine: the same files from the same seeds, on a local Ray
instance with 2 CPUs; retries, failures and Ctrl-C of Ray tasks."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from virtr.core.config import replace_checked
from virtr.core.errors import DataError
from virtr.experiment.engine import Job
from virtr.experiment.runner import ExperimentConfig, run_experiment
from virtr.repeat.loop import RepeatConfig

ray = pytest.importorskip("ray")

CFG = ExperimentConfig(
    route_length_m=6.0,
    repeats=(1,),
    corrected=True,
    recon_overrides=(("point_spacing_m", 0.3), ("max_cameras", 200)),
    repeat=replace_checked(RepeatConfig(), lidar_preset="os1-64-512"),
)
"""The smallest experiment that has every stage: a 6 m route, one repeat of each modality (the
VirT&R one the first pass the corrected route is made from), a coarse model reconstruction
(0.3 m cloud, visibility from 200 cameras), a light LiDAR."""

TIMING_LOG = {"t_estimator_s", "t_control_s"}
"""Log fields that hold the computer's time (the only ones allowed to differ)."""
TIMING_SUMMARY = {
    "wall_time_s",
    "real_time_factor",
    "estimator_ms_median",
    "estimator_ms_p99",
    "mpc_ms_median",
}


@pytest.fixture(scope="module")
def ray_local(tmp_path_factory):
    """A local Ray instance with 2 CPUs and this test's node cache (shut down after)."""
    os.environ["VIRTR_NODE_CACHE"] = str(tmp_path_factory.mktemp("node-cache"))
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the jobs below
    yield Path(os.environ["VIRTR_NODE_CACHE"])
    ray.shutdown()
    os.environ.pop("VIRTR_NODE_CACHE", None)


@pytest.fixture(scope="module")
def both(ray_local, tmp_path_factory) -> tuple[Path, Path]:
    """The reduced experiment on the local engine and on the Ray engine."""
    from virtr.experiment.ray_engine import RayEngine

    local, distributed = tmp_path_factory.mktemp("local"), tmp_path_factory.mktemp("ray")
    run_experiment(local, CFG)
    engine = RayEngine()
    try:
        run_experiment(distributed, CFG, engine=engine)
    finally:
        engine.close()
    return local, distributed


def _graph(site: Path, route: str) -> tuple[list, list]:
    from virtr.graph.store import GraphStore

    with GraphStore.open(site / "routes" / route / "graph.sqlite") as g:
        verts = [(v.id, v.run_id, v.stamp_ns, v.T_map_vertex.tobytes()) for v in g.vertices(None)]
        edges = [(e.from_id, e.to_id, e.T_from_to.tobytes(), e.edge_type) for e in g.edges()]
    return verts, edges


def test_same_tables_logs_and_graphs(both) -> None:
    local, distributed = both
    for name in ("table_i.md", "table_ii.md"):  # to the printed digit
        assert (distributed / "evaluation" / name).read_text() == (
            local / "evaluation" / name
        ).read_text()
    rows = json.loads((local / "evaluation" / "table_ii.json").read_text())["rows"]
    assert {r["modality"] for r in rows} == {"VirT&R", "LT&R", "VirT&R corrected"}
    for route in ("virtr", "ltr", "virtr-corrected"):
        _assert_same_run(local, distributed, route)
    for rel in (
        "recon/cloud.ply",
        "routes/ltr/lidar_map.ply",
        "routes/virtr/teach_path.csv",
        "runs/virtr/repeat-001/metric_map.ply",  # the first pass came back from its worker
        "routes/virtr-corrected/teach_path.csv",  # and the correction's worker read it
        "routes/virtr-corrected/lidar_map.ply",
        "truth/routes/virtr-corrected/teach_path_true.csv",
    ):
        assert (local / "parking" / rel).read_bytes() == (
            distributed / "parking" / rel
        ).read_bytes()
    # what the driver left: no temporaries; the workers' scratch sites are gone
    assert not [p for p in (distributed / "parking").rglob(".*") if ".tmp" in p.name]
    assert list((Path(os.environ["VIRTR_NODE_CACHE"]) / "scratch").iterdir()) == []


def _assert_same_run(exp_a: Path, exp_b: Path, route: str) -> None:
    """Repeat 1 of ``route`` on parking is the same in two experiment folders: log bit-equal
    (but the computer's times), summary, config and pose-graph rows equal."""
    a, b = (d / "parking" / "runs" / route / "repeat-001" for d in (exp_a, exp_b))
    with np.load(a / "log.npz") as za, np.load(b / "log.npz") as zb:
        assert za.files == zb.files and len(za["stamp_ns"]) > 20
        for k in set(za.files) - TIMING_LOG:  # bit-equal
            assert za[k].tobytes() == zb[k].tobytes(), f"{route} log.npz {k}"
    sa, sb = (json.loads((d / "summary.json").read_text()) for d in (a, b))
    assert {k: v for k, v in sa.items() if k not in TIMING_SUMMARY} == {
        k: v for k, v in sb.items() if k not in TIMING_SUMMARY
    }
    assert (a / "config.json").read_bytes() == (b / "config.json").read_bytes()
    assert _graph(exp_a / "parking", route) == _graph(exp_b / "parking", route)


def test_the_baseline_alone_repeats_as_beside_virtr(both, tmp_path: Path) -> None:
    """``--no-virtr`` (``virtual=False``): no reconstruction, no virtual teach, and the LT&R
    repeat is the one the full experiment made (so sites and modalities can run apart)."""
    import dataclasses

    run_experiment(tmp_path, dataclasses.replace(CFG, virtual=False, corrected=False))
    assert not (tmp_path / "parking" / "recon").exists()
    assert not (tmp_path / "parking" / "routes" / "virtr").exists()
    rows = json.loads((tmp_path / "evaluation" / "table_ii.json").read_text())["rows"]
    assert [r["modality"] for r in rows] == ["LT&R"]
    _assert_same_run(both[0], tmp_path, "ltr")


def test_ray_rerun_skips_what_is_done(both) -> None:
    from virtr.experiment.ray_engine import RayEngine

    distributed = both[1]
    state = (distributed / "parking" / "experiment.json").read_text()
    engine = RayEngine()
    t0 = time.perf_counter()
    try:
        run_experiment(distributed, CFG, engine=engine)
    finally:
        engine.close()
    assert time.perf_counter() - t0 < 30  # only the evaluation again
    assert (distributed / "parking" / "experiment.json").read_text() == state


# --- tasks that fail, are retried, or are interrupted -------------------------------------


def _flaky(site: Path, log: str, fail_times: int, error: str) -> dict:
    """Count the attempt in ``log``; fail the first ``fail_times`` ones; write a result."""
    with open(log, "a") as f:
        f.write("x")
    if len(Path(log).read_text()) <= fail_times:
        raise DataError("no world in this site") if error == "virtr" else RuntimeError("boom")
    (site / "out").mkdir(exist_ok=True)
    (site / "out" / "result.txt").write_text("done")
    return {"attempts": len(Path(log).read_text())}


def _sleepy(site: Path, seconds: float, started: str | None = None) -> dict:
    if started:
        Path(started).write_text("running")  # outside the site: tells the test it runs
    time.sleep(seconds)
    (site / "late.txt").write_text("should never arrive")
    return {}


def _run(engine, jobs):
    got = {}
    engine.run(jobs, lambda job, outcome: got.__setitem__(job.key, outcome))
    return got


def test_retry_once_then_failed_with_reason(ray_local, tmp_path) -> None:
    from virtr.experiment.ray_engine import RayEngine

    site = tmp_path / "site"
    site.mkdir()
    (site / "input.txt").write_text("in")
    logs = {k: str(tmp_path / f"{k}.log") for k in ("once", "always", "virtr")}
    jobs = [
        Job("once", site, _flaky, (logs["once"], 1, "runtime")),
        Job("always", site, _flaky, (logs["always"], 5, "runtime")),
        Job("virtr", site, _flaky, (logs["virtr"], 5, "virtr")),
    ]
    got = _run(RayEngine(), jobs)
    assert got["once"].ok and got["once"].figures == {"attempts": 2}  # retried once
    assert (site / "out" / "result.txt").read_text() == "done"  # its outputs came back
    assert not got["always"].ok and "RuntimeError: boom" in got["always"].error
    assert len(Path(logs["always"]).read_text()) == 2  # one try and one retry
    assert got["virtr"].error == "DataError: no world in this site"
    assert len(Path(logs["virtr"]).read_text()) == 1  # deterministic: not retried


def test_ctrl_c_cancels_and_writes_nothing(ray_local, tmp_path) -> None:
    from virtr.experiment.ray_engine import RayEngine

    site = tmp_path / "site"
    site.mkdir()
    (site / "input.txt").write_text("in")
    started = tmp_path / "started"
    engine = RayEngine()

    def interrupt_once_running() -> None:  # Ctrl-C while the task runs, however loaded
        deadline = time.monotonic() + 120.0
        while not started.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)
        sent.append(time.monotonic())
        os.kill(os.getpid(), signal.SIGINT)

    sent: list[float] = []

    # Ctrl-C raises KeyboardInterrupt even where the shell that started pytest ignored SIGINT
    # (a background job: nohup, CI runners); without this the test would wait out the sleep
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    threading.Thread(target=interrupt_once_running, daemon=True).start()
    got = {}
    with pytest.raises(KeyboardInterrupt), contextlib.ExitStack() as restore:
        restore.callback(signal.signal, signal.SIGINT, previous)
        engine.run(
            [Job("slow", site, _sleepy, (600.0, str(started)))],
            lambda j, o: got.update({j.key: o}),
        )
    assert started.exists() and got == {}
    assert time.monotonic() - sent[0] < 30.0  # cancelled, not waited for
    assert sorted(p.name for p in site.iterdir()) == ["input.txt"]


def _listener(reply: bytes | None):
    """A TCP server on a free loopback port that accepts and sends ``reply`` (None: nothing)."""
    import socket

    srv = socket.create_server(("127.0.0.1", 0))
    held = []

    def serve() -> None:
        with contextlib.suppress(OSError):
            conn, _ = srv.accept()
            held.append(conn)
            if reply is not None:
                conn.sendall(reply)

    threading.Thread(target=serve, daemon=True).start()
    return srv, held


@pytest.mark.parametrize("reply", [None, b"HTTP/1.1 400 Bad Request\r\n\r\n"])
def test_an_address_that_is_not_ray_is_refused_at_once(reply) -> None:
    from virtr.core.errors import ConfigError
    from virtr.experiment.ray_engine import _check_reachable

    srv, held = _listener(reply)
    t0 = time.monotonic()
    with srv, pytest.raises(ConfigError, match="not a Ray cluster"):
        _check_reachable(f"127.0.0.1:{srv.getsockname()[1]}")
    assert time.monotonic() - t0 < 5.0
    for c in held:
        c.close()


def test_a_ray_cluster_passes_the_check(ray_local) -> None:
    from virtr.experiment.ray_engine import _check_reachable

    _check_reachable(ray.get_runtime_context().gcs_address)  # raises if refused
