"""Teach and repeat on the real BALM scans, from a scan folder and from a ROS 2 bag."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from shared_data import SHARED_DATA
from virtr.cli.main import main
from virtr.core.errors import InputError
from virtr.io.scan_sequence import poses_for_files, read_pose_blocks, read_scan_folder, scan_files
from virtr.repeat.replay import ReplayConfig, replay_scans

BALM = SHARED_DATA / "lidar" / "balm_realworld"
pytestmark = pytest.mark.skipif(not BALM.is_dir(), reason="BALM scans not in ../shared/data")


def _balm():
    files = scan_files(BALM)
    stamps, T = poses_for_files(*read_pose_blocks(BALM / "alidarPose.csv"), files)
    return read_scan_folder(BALM, stamps), T


def test_balm_held_out_scans_localize_within_the_bar(tmp_path: Path) -> None:
    scans, T = _balm()
    res = replay_scans(scans, tmp_path, reference_T_world_base=T)
    f = res.figures
    assert f["teach_scans"] == 20 and f["repeat_scans"] == 20
    assert f["localized_fraction"] >= 0.9
    # the bar is 5 cm median / 15 cm p95; measured 1.4 / 2.4 cm
    assert f["translation_error_m_median"] <= 0.05
    assert f["translation_error_m_p95"] <= 0.15
    assert f["rotation_error_deg_median"] <= 1.0
    assert (tmp_path / "graph.sqlite").is_file() and (tmp_path / "teach_map.ply").is_file()


def test_replay_refuses_too_few_scans_and_bad_references(tmp_path: Path) -> None:
    scans, T = _balm()
    with pytest.raises(InputError, match="at least 4 scans"):
        replay_scans(scans[:3], tmp_path)
    with pytest.raises(InputError, match="reference poses must be"):
        replay_scans(scans, tmp_path, reference_T_world_base=T[:5])
    with pytest.raises(Exception, match="teach_every"):
        ReplayConfig(teach_every=1)


def test_cli_replay_from_a_folder_and_from_a_bag(tmp_path: Path, capsys) -> None:
    from virtr.io.rosbag import BagWriter

    out = tmp_path / "folder"
    rc = main(
        ["replay", "--scans", str(BALM), "--poses", str(BALM / "alidarPose.csv"), "--out", str(out)]
    )
    assert rc == 0
    s = json.loads((out / "summary.json").read_text())["figures"]
    assert s["translation_error_m_median"] <= 0.05
    assert "median" in capsys.readouterr().out
    est = np.loadtxt(out / "repeat_estimates.tum", comments="#")
    assert est.shape == (20, 8)
    scans, _ = _balm()
    with BagWriter(tmp_path / "bag", storage="mcap") as bag:
        for sc in scans:
            bag.write_scan("/velodyne_points", "lidar", sc)
    rc = main(
        [
            "replay",
            "--scans",
            str(tmp_path / "bag"),
            "--topic",
            "/velodyne_points",
            "--out",
            str(tmp_path / "from_bag"),
        ]
    )
    assert rc == 0
    s = json.loads((tmp_path / "from_bag" / "summary.json").read_text())["figures"]
    assert s["repeat_scans"] == 20 and s["localized_fraction"] >= 0.9


def test_lidar_teach_from_recorded_scans(tmp_path: Path) -> None:
    from virtr.graph.store import GraphStore

    site = tmp_path / "site"
    site.mkdir()
    rc = main(
        [
            "teach",
            "--lidar",
            "--scans",
            str(BALM),
            "--site",
            str(site),
            "--route",
            "balm",
            "--start",
            "10",
            "5",
            "90",
        ]
    )
    assert rc == 0
    with GraphStore.open(site / "routes" / "balm" / "graph.sqlite") as g:
        assert g.metadata["map_source"] == "lidar"
        v = g.vertices("teach")
        np.testing.assert_allclose(v[0].T_map_vertex[:2, 3], [10.0, 5.0], atol=1e-9)
        assert len(v) > 30 and g.counts()["submaps"] > 5
    s = json.loads((site / "routes" / "balm" / "summary.json").read_text())["figures"]
    assert s["length_m"] == pytest.approx(17.3, abs=1.0)  # the reference path is 17.35 m
