"""Site files by content hash for workers without the driver's filesystem (no Ray needed), and
the local engine's independence from Ray."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from virtr.core.errors import ConfigError, DataError, InputError
from virtr.core.types import Vertex
from virtr.experiment.engine import make_engine
from virtr.experiment.sitecache import (
    NodeCache,
    RepeatOutputs,
    SiteChanges,
    SiteHasher,
    apply_changes,
    apply_repeat,
    site_changes,
)
from virtr.graph.store import GraphStore, MapWriter
from virtr.graph.types import Edge


def _site(root: Path) -> Path:
    site = root / "parking"
    (site / "truth").mkdir(parents=True)
    (site / "truth" / "world.json").write_text('{"a": 1}')
    (site / "recon").mkdir()
    (site / "recon" / "cloud.ply").write_bytes(b"ply" + bytes(range(256)) * 40)
    (site / "runs" / "virtr" / "repeat-001").mkdir(parents=True)
    (site / "runs" / "virtr" / "repeat-001" / "log.npz").write_bytes(b"x")
    (site / "experiment.json").write_text("{}")
    (site / "routes" / "r").mkdir(parents=True)
    (site / "routes" / "r" / "graph.sqlite.lock").write_text("")
    (site / "routes" / "r" / ".graph.sqlite.abc.tmp").write_text("half")
    return site


def test_manifest_skips_bookkeeping_and_hashes_content(tmp_path) -> None:
    site = _site(tmp_path)
    m = SiteHasher().manifest(site)
    assert sorted(m) == ["recon/cloud.ply", "truth/world.json"]
    assert m["truth/world.json"] == hashlib.sha256(b'{"a": 1}').hexdigest()


def test_a_stage_reads_the_run_folders_it_names_and_gives_none_back(tmp_path) -> None:
    """``virtr correct`` as a stage reads the first pass's run: it is shipped, and a scratch
    site's stage neither returns nor deletes it."""
    site = _site(tmp_path)
    (site / "runs" / "virtr" / "repeat-001" / ".log.npz.tmp").write_bytes(b"half")
    (site / "runs" / "virtr" / "repeat-002").mkdir()
    (site / "runs" / "virtr" / "repeat-002" / "log.npz").write_bytes(b"y")
    m = SiteHasher().manifest(site, ["virtr/repeat-001", "virtr/repeat-009"])
    assert sorted(m) == ["recon/cloud.ply", "runs/virtr/repeat-001/log.npz", "truth/world.json"]
    by_sha = {sha: (site / rel).read_bytes() for rel, sha in m.items()}
    with NodeCache(tmp_path / "cache").site("parking", m, by_sha.__getitem__) as scratch:
        assert (scratch / "runs" / "virtr" / "repeat-001" / "log.npz").read_bytes() == b"x"
        (scratch / "routes" / "virtr-corrected").mkdir(parents=True)
        (scratch / "routes" / "virtr-corrected" / "teach_path.csv").write_text("0,0\n")
        changes = site_changes(scratch, m)
    assert changes == SiteChanges({"routes/virtr-corrected/teach_path.csv": b"0,0\n"}, ())
    (scratch_run := tmp_path / "gone").mkdir()  # a scratch site whose run folder went away
    (scratch_run / "recon").mkdir()
    (scratch_run / "recon" / "cloud.ply").write_bytes((site / "recon" / "cloud.ply").read_bytes())
    (scratch_run / "truth").mkdir()
    (scratch_run / "truth" / "world.json").write_text('{"a": 1}')
    assert site_changes(scratch_run, m) == SiteChanges({}, ())


def test_node_cache_fetches_once_checks_hash_and_cleans_up(tmp_path) -> None:
    site = _site(tmp_path)
    m = SiteHasher().manifest(site)
    by_sha = {sha: (site / rel).read_bytes() for rel, sha in m.items()}
    fetched: list[str] = []

    def fetch(sha: str) -> bytes:
        fetched.append(sha)
        return by_sha[sha]

    cache = NodeCache(tmp_path / "cache")
    for _ in range(2):  # the second scratch site comes from the node's cache
        with cache.site("parking", m, fetch) as scratch:
            assert scratch.name == "parking"
            assert (scratch / "recon" / "cloud.ply").read_bytes() == by_sha[m["recon/cloud.ply"]]
            (scratch / "routes" / "virtr").mkdir(parents=True)
            (scratch / "routes" / "virtr" / "teach_path.csv").write_text("0,0\n")
            (scratch / "truth" / "world.json").write_text('{"a": 2}')
            (scratch / "recon" / "cloud.ply").unlink()
            changes = site_changes(scratch, m)
    assert sorted(fetched) == sorted(m.values())  # once per hash per node
    assert list((tmp_path / "cache" / "scratch").iterdir()) == []
    assert changes.deleted == ("recon/cloud.ply",)
    assert set(changes.files) == {"routes/virtr/teach_path.csv", "truth/world.json"}
    with pytest.raises(DataError, match="arrived with hash"):
        cache.blob("0" * 64, lambda sha: b"not it")
    # a scratch site of a worker that died is removed by the next job on the node
    orphan = tmp_path / "cache" / "scratch" / "999999999-dead"
    orphan.mkdir()
    with cache.site("parking", {}, fetch):
        assert not orphan.exists()

    apply_changes(site, changes)
    assert (site / "routes" / "virtr" / "teach_path.csv").read_text() == "0,0\n"
    assert (site / "truth" / "world.json").read_text() == '{"a": 2}'
    assert not (site / "recon" / "cloud.ply").exists()
    assert not [p for p in (site / "routes").iterdir() if p.name.startswith(".virtr")]


def test_apply_repeat_writes_the_run_then_its_graph_rows(tmp_path) -> None:
    site = tmp_path / "s"
    db = site / "routes" / "r" / "graph.sqlite"
    db.parent.mkdir(parents=True)
    with MapWriter(db, metadata={"site": "s"}) as w:
        w.add_vertices([Vertex(i, i, np.eye(4), "teach", "teach", 0, np.eye(4)) for i in range(2)])
        w.add_submap(0, np.zeros((2, 3), np.float32), np.ones((2, 3), np.float32), 0.9)
    verts = [Vertex(2 + k, k, np.eye(4), "repeat-001", "repeat", 0, np.eye(4)) for k in range(2)]
    edges = [Edge(2, 3, np.eye(4), "repeat"), Edge(0, 2, np.eye(4), "repeat", "spatial")]
    out = RepeatOutputs({"log.npz": b"L", "summary.json": b"{}"}, verts, edges)
    apply_repeat(site, "r", "repeat-001", out)
    assert (site / "runs" / "r" / "repeat-001" / "log.npz").read_bytes() == b"L"
    with GraphStore.open(db) as g:
        assert [v.id for v in g.vertices("repeat-001")] == [2, 3]
    # a second run drawn from the same snapshot: its ids are shifted past the first's
    out2 = RepeatOutputs({"log.npz": b"M"}, [replace(v, run_id="repeat-002") for v in verts], edges)
    apply_repeat(site, "r", "repeat-002", out2)
    with GraphStore.open(db) as g:
        assert [v.id for v in g.vertices("repeat-002")] == [4, 5]
    with pytest.raises(InputError, match="exists already"):
        apply_repeat(site, "r", "repeat-001", out)
    apply_changes(site, SiteChanges({}, ()))  # nothing to do is fine


def test_engines_by_name_and_local_needs_no_ray() -> None:
    assert make_engine("local", workers=1).name == "local"
    with pytest.raises(ConfigError, match="engine must be one of local, ray"):
        make_engine("dask")
    with pytest.raises(ConfigError, match="needs --engine ray"):
        make_engine("local", address="auto")
    code = (
        "import sys; from virtr.cli.main import build_parser; build_parser(); "
        "import virtr.experiment.runner, virtr.experiment.local_engine, virtr.experiment.sweep; "
        "assert 'ray' not in sys.modules, 'ray imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
