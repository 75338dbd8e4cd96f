"""Run logs, run folders, repeat vertices in the pose graph, fault injection, map checks."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from virtr.core import se3
from virtr.core.errors import DataError, InputError
from virtr.core.types import Scan
from virtr.repeat.faults import NO_FAULTS, ScanFaults
from virtr.repeat.record import (
    LOG_FIELDS,
    RunLog,
    new_run_id,
    repeat_vertices,
    reserve_run_id,
    write_run,
)


def _row(k: int, x: float, accepted: bool = True) -> dict:
    T = se3.pose_from_xyz_yaw(x, 0.0, 0.0, 0.0)
    return dict(
        stamp_ns=k * 100_000_000,
        trunk_id=int(x / 0.3),
        T_vertex_base_est=np.eye(4),
        T_map_base_est=T,
        T_odom_base_est=T,
        status=0,
        accepted=accepted,
        matched_ratio=0.8,
        min_eigenvalue=0.1,
        odometry_ok=True,
        cmd=(1.0, 0.0),
        lateral_error_est_m=0.01,
        arc_length_m=x,
        t_estimator_s=0.01,
        t_control_s=0.002,
        sigma_lateral_m=0.05,
        strain_map=np.zeros(5),
        T_world_base_true=T,
    )


def test_repeats_started_together_hold_distinct_run_ids(tmp_path: Path) -> None:
    import threading

    log = RunLog()
    for k in range(3):
        log.append(**_row(k, 0.1 * k))
    held: list[str] = []
    lock = threading.Lock()
    gate = threading.Barrier(8)
    written = threading.Event()

    def repeat() -> None:
        gate.wait()
        with reserve_run_id(tmp_path, "r1") as rid:
            with lock:
                held.append(rid)
            written.wait(5.0)  # all eight hold their ids at once, then write
            write_run(tmp_path, "r1", rid, log, {}, {"completed": True})

    threads = [threading.Thread(target=repeat) for _ in range(8)]
    for t in threads:
        t.start()
    while len(held) < 8 and any(t.is_alive() for t in threads):
        threading.Event().wait(0.01)
    written.set()
    for t in threads:
        t.join(10.0)
    assert sorted(held) == [f"repeat-{k:03d}" for k in range(1, 9)]
    runs = tmp_path / "runs" / "r1"
    assert sorted(p.name for p in runs.iterdir()) == sorted(held)  # reservations gone
    assert new_run_id(tmp_path, "r1") == "repeat-009"


def test_a_failed_run_releases_its_reserved_id(tmp_path: Path) -> None:
    with pytest.raises(RuntimeError), reserve_run_id(tmp_path, "r1", prefix="robot") as rid:
        assert rid == "robot-001"
        assert new_run_id(tmp_path, "r1", prefix="robot") == "robot-002"  # held
        raise RuntimeError("the physics failed")
    assert not any((tmp_path / "runs" / "r1").iterdir())
    assert new_run_id(tmp_path, "r1", prefix="robot") == "robot-001"


def test_run_log_and_folder(tmp_path: Path) -> None:
    log = RunLog()
    for k in range(20):
        log.append(**_row(k, 0.1 * k))
    with pytest.raises(InputError, match="misses"):
        log.append(stamp_ns=0)
    a = log.arrays()
    assert set(a) == set(LOG_FIELDS)
    assert a["T_map_base_est"].shape == (20, 4, 4) and a["status"].dtype == np.int8
    rid = new_run_id(tmp_path, "r1")
    assert rid == "repeat-001"
    out = write_run(tmp_path, "r1", rid, log, {"a": 1}, {"completed": True})
    assert new_run_id(tmp_path, "r1") == "repeat-002"
    with np.load(out / "log.npz") as z:
        np.testing.assert_allclose(z["arc_length_m"], 0.1 * np.arange(20), atol=1e-6)
    assert json.loads((out / "summary.json").read_text())["run_id"] == "repeat-001"
    with pytest.raises(InputError, match="exists already"):
        write_run(tmp_path, "r1", rid, log, {}, {})
    assert not [p for p in (tmp_path / "runs" / "r1").iterdir() if p.name.startswith(".")]


def test_repeat_vertices_spacing_and_edges() -> None:
    log = RunLog()
    for k in range(31):  # 0 .. 3 m in 0.1 m steps; localization refused on odd scans
        log.append(**_row(k, 0.1 * k, accepted=k % 2 == 0))
    a = log.arrays()
    submap_of = {i: (0, se3.pose_from_xyz_yaw(0.3 * i, 0, 0, 0)) for i in range(11)}
    verts, edges = repeat_vertices("rep", 100, a, submap_of, spacing_m=0.299)
    assert len(verts) == 11  # every 3rd scan
    assert [v.id for v in verts] == list(range(100, 111))
    temporal = [e for e in edges if e.edge_type == "temporal"]
    spatial = [e for e in edges if e.edge_type == "spatial"]
    assert len(temporal) == 10
    assert len(spatial) == sum(1 for k in range(0, 31, 3) if k % 2 == 0)
    np.testing.assert_allclose(temporal[0].T_from_to[0, 3], 0.3, atol=1e-9)


def test_faults_rewrite_the_stream() -> None:
    n = 1000
    s = Scan(
        1_000_000_000,
        np.ones((n, 3), np.float32),
        np.zeros(n, np.float32),
        np.zeros(n, np.uint16),
        np.zeros(n, np.float32),
    )
    f = ScanFaults(
        nonfinite=(0,),
        nonfinite_fraction=0.1,
        duplicate_stamp=(1,),
        backwards_stamp=(2,),
        silent=(3,),
        empty=(4,),
    )
    a = f.apply(s)
    bad = ~np.isfinite(a.points_lidar_m).all(axis=1)
    assert 0.05 < bad.mean() < 0.15
    assert f.apply(s).stamp_ns == s.stamp_ns  # duplicate of the previous
    assert f.apply(s).stamp_ns == s.stamp_ns - 50_000_000
    assert f.apply(s) is None
    assert f.apply(s).num_points == 0
    assert NO_FAULTS.apply(s) is s


def test_teach_map_of_another_site_is_refused(tmp_path: Path) -> None:
    from virtr.graph.association import build_teach_map
    from virtr.io.atomic import write_json
    from virtr.repeat.teachmap import open_teach_map

    site = tmp_path / "site"
    write_json(
        site / "site.json", {"geo_origin": {"lat_deg": 43.78, "lon_deg": -79.47, "alt_m": 150.0}}
    )
    t = np.arange(0.0, 10.0, 0.05)
    from virtr.core.types import TeachPath

    path = TeachPath(
        (t * 1e9).astype(np.int64), np.array([se3.pose_from_xyz_yaw(x, 0.0, 0.0, 0.0) for x in t])
    )
    g = np.mgrid[-40:50:0.5, -40:40:0.5].reshape(2, -1).T
    cloud = np.column_stack([g, np.zeros(len(g))])
    db = site / "routes" / "r" / "graph.sqlite"
    build_teach_map(
        path,
        cloud,
        db,
        cloud_sha256="0" * 64,
        metadata={"map_source": "lidar", "geo_origin": (43.79, -79.47, 150.0)},
    )
    with pytest.raises(DataError, match="another site"):
        open_teach_map(site, "r")
    build_teach_map(
        path,
        cloud,
        db,
        cloud_sha256="0" * 64,
        metadata={"map_source": "lidar", "geo_origin": (43.78, -79.47, 150.0)},
    )
    tm = open_teach_map(site, "r")
    try:
        assert tm.source == "lidar" and len(tm.vertices.ids) == 35
    finally:
        tm.close()
