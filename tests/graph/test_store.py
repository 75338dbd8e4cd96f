"""The SQLite pose-graph store: round trip, WAL, append atomicity, source hash, kills."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from graph_data import ground_cloud, line_path

from virtr.core import se3
from virtr.core.errors import DataError, InputError
from virtr.core.types import Vertex
from virtr.graph import AssociationConfig, Edge, GraphStore, build_teach_map, check_source
from virtr.graph import writer as writer_mod
from virtr.graph.cloud import CylinderCropper, estimate_normals, voxelize

HERE = Path(__file__).parent
HASH = "0123456789abcdef" * 4


@pytest.fixture
def teach_db(tmp_path) -> Path:
    db = tmp_path / "site" / "routes" / "loop" / "graph.sqlite"
    build_teach_map(
        line_path(20.0),
        ground_cloud(),
        db,
        cloud_sha256=HASH,
        site="twin",
        metadata={"geo_origin": [43.66, -79.39, 100.0]},
    )
    return db


def _repeat(g: GraphStore, run_id: str, n: int, offset_m: float = 0.1):
    """n repeat vertices beside the teach path, temporal edges and a spatial edge each."""
    first = g.next_vertex_id()
    teach = g.vertices()
    vs, es = [], []
    for k in range(n):
        tv = teach[k % len(teach)]
        T = tv.T_map_vertex @ se3.pose_from_xyz_yaw(0.0, offset_m, 0.0, 0.01)
        vs.append(Vertex(first + k, 10**12 + k, T, run_id=run_id, kind="repeat"))
        es.append(Edge(first + k, tv.id, se3.relative(T, tv.T_map_vertex), "repeat", "spatial"))
        if k:
            rel = se3.relative(vs[k - 1].T_map_vertex, T)
            es.append(Edge(first + k - 1, first + k, rel, "repeat", "temporal"))
    return vs, es


def test_round_trip(tmp_path, teach_db):
    path, cloud = line_path(20.0), ground_cloud()
    cfg = AssociationConfig()
    with GraphStore.open(teach_db) as g:
        vs = g.vertices()
        ids, stamps, T = g.vertex_poses()
        assert [v.id for v in vs] == list(range(len(vs))) == list(ids)
        np.testing.assert_array_equal(
            stamps, path.stamps_ns[::6][: len(vs) - 1].tolist() + [path.stamps_ns[-1]]
        )
        np.testing.assert_array_equal(T[:-1], path.T_map_base[::6][: len(vs) - 1])
        assert g.vertex(5).stamp_ns == stamps[5] and g.vertex(5).kind == "teach"
        sv = g.submap_vertex_ids()
        pts = voxelize(cloud, cfg.voxel_size_m)
        cropper = CylinderCropper(
            pts, estimate_normals(pts, 16), 30.0, -5.0, 15.0, "vertex", cfg.crop_query_radius_m
        )
        p_want, n_want = cropper.crop(T[sv[3]])
        sm = g.submap(int(sv[3]))
        np.testing.assert_array_equal(sm.points_vertex_m, p_want)
        np.testing.assert_array_equal(sm.normals_vertex, n_want)
        assert sm.points_vertex_m.dtype == np.float32
        assert g.submap_vertex_of(int(sv[3]) + 1)[0] == sv[3]
        md = g.metadata
        assert md["site"] == "twin" and md["geo_origin"] == [43.66, -79.39, 100.0]
        assert md["schema_version"] == 1 and md["software_version"] and md["created"]
        assert g.counts() == {
            "vertices": len(vs),
            "edges": len(vs) - 1,
            "submaps": len(sv),
            "runs": 1,
        }
        assert g.integrity_check() == "ok"
        with pytest.raises(InputError, match="no vertex 9999"):
            g.vertex(9999)
        with pytest.raises(InputError, match="submap_vertex_of"):
            g.submap(int(sv[0]) + 1)


def test_wal_mode_and_schema(teach_db):
    con = sqlite3.connect(teach_db)
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    assert {"metadata", "runs", "vertices", "edges", "submaps"} <= tables
    con.close()
    assert not list(teach_db.parent.glob(".graph.sqlite.*"))  # no temporaries left


def test_bad_files(tmp_path):
    with pytest.raises(DataError, match="no teach map"):
        GraphStore.open(tmp_path / "none.sqlite")
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"not a database" * 100)
    with pytest.raises(DataError, match="not a"):
        GraphStore.open(junk)


def test_append_repeat(teach_db):
    with GraphStore.open(teach_db, readonly=False) as g:
        before = g.counts()
        vs, es = _repeat(g, "run-001", 30)
        g.append_repeat("run-001", vs, es)
        after = g.counts()
        assert after["vertices"] == before["vertices"] + 30
        assert after["edges"] == before["edges"] + 59 and after["runs"] == 2
        got = g.vertices("run-001")
        np.testing.assert_array_equal(got[4].T_map_vertex, vs[4].T_map_vertex)
        assert len(g.edges("repeat")) == 59 and g.runs()[1]["run_id"] == "run-001"
    with GraphStore.open(teach_db) as g, pytest.raises(InputError, match="read-only"):
        g.append_repeat("run-002", *_repeat(g, "run-002", 3))


def test_append_repeat_is_all_or_nothing(teach_db, monkeypatch):
    with GraphStore.open(teach_db, readonly=False) as g:
        before = g.counts()
        vs, es = _repeat(g, "run-a", 20)
        bad = [*es, Edge(vs[0].id, 10**6, np.eye(4), "repeat", "spatial")]
        with pytest.raises(InputError, match="unknown vertices"):
            g.append_repeat("run-a", vs, bad)
        assert g.counts() == before
        # a failure inside the transaction, after the vertices went in: nothing stays
        import virtr.graph.store as store_mod

        def boom(con, edges):
            raise RuntimeError("disk on fire")

        monkeypatch.setattr(store_mod, "insert_edges", boom)
        with pytest.raises(RuntimeError):
            g.append_repeat("run-a", vs, es)
        assert g.counts() == before and g.integrity_check() == "ok"
        monkeypatch.undo()
        g.append_repeat("run-a", vs, es)
        with pytest.raises(InputError, match="already in"):
            vs2, es2 = _repeat(g, "run-a", 2)
            g.append_repeat("run-a", vs2, es2)
        assert g.counts()["runs"] == 2


def test_parallel_repeats_renumber_their_vertices(teach_db):
    """Two repeats of a route draw the same next id; the second to write is shifted past."""
    with (
        GraphStore.open(teach_db, readonly=False) as a,
        GraphStore.open(teach_db, readonly=False) as b,
    ):
        va, ea = _repeat(a, "run-a", 12)
        vb, eb = _repeat(b, "run-b", 7)
        assert va[0].id == vb[0].id  # both drew the same first id
        assert a.append_repeat("run-a", va, ea, renumber=True) == va[0].id
        with pytest.raises(InputError, match="renumber=True"):
            b.append_repeat("run-b", vb, eb)
        first_b = b.append_repeat("run-b", vb, eb, renumber=True)
        assert first_b == va[-1].id + 1
        got = b.vertices("run-b")
        assert [v.id for v in got] == list(range(first_b, first_b + 7))
        np.testing.assert_array_equal(got[3].T_map_vertex, vb[3].T_map_vertex)
        teach_ids = {v.id for v in b.vertices() if v.kind == "teach"}
        edges_b = [e for e in b.edges("repeat") if e.from_id >= first_b]
        assert len(edges_b) == len(eb)
        # temporal edges join run-b's own (shifted) vertices; spatial ones still end on teach
        assert all(e.to_id in teach_ids for e in edges_b if e.edge_type == "spatial")
        assert all(e.to_id == e.from_id + 1 for e in edges_b if e.edge_type == "temporal")
        assert b.integrity_check() == "ok"


def test_check_source(teach_db):
    check_source(teach_db, HASH)
    check_source(teach_db, HASH.upper())
    with pytest.raises(DataError, match="rebuild the route's map"):
        check_source(teach_db, "f" * 64)
    with GraphStore.open(teach_db) as g, pytest.raises(DataError, match="0123456789ab"):
        check_source(g, "e" * 64)


def test_failed_build_leaves_the_old_map(teach_db, monkeypatch):
    with GraphStore.open(teach_db) as g:
        before = g.counts()

    def boom(*a, **k):
        raise RuntimeError("killed")

    monkeypatch.setattr(writer_mod.MapWriter, "add_submap", boom)
    with pytest.raises(RuntimeError):
        build_teach_map(line_path(5.0), ground_cloud(), teach_db, cloud_sha256=HASH)
    with GraphStore.open(teach_db) as g:
        assert g.counts() == before and g.integrity_check() == "ok"
    assert not list(teach_db.parent.glob(".graph.sqlite.*"))


def test_rebuild_refused_while_open(teach_db):
    with GraphStore.open(teach_db), pytest.raises(DataError, match="open in another"):
        import virtr.graph.schema as sc

        with sc.route_lock(teach_db, exclusive=True, wait_s=0.2):
            pass


# --- kill tests: SIGKILL a child at random moments; the map must be old or new, whole -----

_BUILD_CHILD = """
import sys
sys.path.insert(0, {here!r})
from graph_data import ground_cloud, line_path
from virtr.graph import AssociationConfig, build_teach_map
path, cloud = line_path(40.0), ground_cloud(spacing_m=0.25)
cfgs = [AssociationConfig(vertex_spacing_m=0.5, voxel_size_m=0.3),
        AssociationConfig(vertex_spacing_m=0.3, voxel_size_m=0.3)]
print("ready", flush=True)
k = 0
while True:
    build_teach_map(path, cloud, {db!r}, cfgs[k % 2], cloud_sha256=str(k % 2))
    print("built", flush=True)
    k += 1
"""

_APPEND_CHILD = """
import sys
sys.path.insert(0, {here!r})
from test_store import _repeat
from virtr.graph import GraphStore
g = GraphStore.open({db!r}, readonly=False)
print("ready", flush=True)
k = len(g.runs())
while True:
    vs, es = _repeat(g, f"run-{{k}}", 300)
    g.append_repeat(f"run-{{k}}", vs, es)
    k += 1
"""


def _kill_at_random(
    code: str, rng: np.random.Generator, lo_s: float, hi_s: float, after_line: bool = False
) -> None:
    """Start a child, wait for its "ready" (and one more line if ``after_line``), sleep a
    random time in [lo_s, hi_s), SIGKILL it."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    child = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, env=env)
    try:
        assert child.stdout is not None
        assert child.stdout.readline().strip() == b"ready"
        if after_line:
            assert child.stdout.readline().strip() == b"built"
        time.sleep(rng.uniform(lo_s, hi_s))
        assert child.poll() is None, "the child died by itself"
    finally:
        os.kill(child.pid, signal.SIGKILL)
        child.wait()


def _snapshot(db: Path) -> tuple[str, dict[str, int], str]:
    with GraphStore.open(db) as g:
        return g.integrity_check(), g.counts(), g.metadata["cloud_sha256"]


def test_kill_during_build(tmp_path):
    db = tmp_path / "routes" / "r" / "graph.sqlite"
    path, cloud = line_path(40.0), ground_cloud(spacing_m=0.25)
    want = {}
    for k, sp in enumerate((0.5, 0.3)):
        cfg = AssociationConfig(vertex_spacing_m=sp, voxel_size_m=0.3)
        t0 = time.perf_counter()
        build_teach_map(path, cloud, db, cfg, cloud_sha256=str(k))
        build_s = time.perf_counter() - t0
        want[str(k)] = _snapshot(db)[1]
    assert want["0"] != want["1"]
    rng = np.random.default_rng(7)
    seen = []
    # round 0 kills at once (the old map must survive), the last right after a build ended
    # (the new map must be there), the others at random times over about two builds
    windows = [(0.0, 0.01, False), *[(0.0, 2.5 * build_s, False)] * 4, (0.0, 0.01, True)]
    for lo, hi, after in windows:
        code = _BUILD_CHILD.format(here=str(HERE), db=str(db))
        _kill_at_random(code, rng, lo, hi, after)
        ok, counts, which = _snapshot(db)
        assert ok == "ok"
        assert counts == want[which], f"map {which} is incomplete: {counts}"
        seen.append(which)
    assert seen[0] == "1" and seen[-1] == "0", seen
    build_teach_map(path, cloud, db, AssociationConfig(), cloud_sha256="x")  # cleans temps
    assert not list(db.parent.glob(".graph.sqlite.*.tmp*"))


def test_kill_during_append(teach_db):
    with GraphStore.open(teach_db) as g:
        base = g.counts()
    rng = np.random.default_rng(8)
    for _ in range(4):
        _kill_at_random(_APPEND_CHILD.format(here=str(HERE), db=str(teach_db)), rng, 0.0, 0.6)
        with GraphStore.open(teach_db) as g:
            assert g.integrity_check() == "ok"
            c = g.counts()
            runs = c["runs"] - 1
            assert c["vertices"] == base["vertices"] + 300 * runs
            assert c["edges"] == base["edges"] + 599 * runs
            assert all(r["num_vertices"] == 300 for r in g.runs()[1:])
            assert len(g.vertices(None)) == c["vertices"]
