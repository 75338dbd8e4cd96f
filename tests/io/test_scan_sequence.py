"""Scan folders, bags of PointCloud2 and pose-block files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from shared_data import SHARED_DATA
from virtr.core.errors import DataError
from virtr.io.scan_sequence import read_bag_scans, read_pose_blocks, read_scan_folder, scan_files

BALM = SHARED_DATA / "lidar" / "balm_realworld"


@pytest.mark.skipif(not BALM.is_dir(), reason="BALM scans not in ../shared/data")
def test_pose_blocks_of_balm() -> None:
    stamps, T = read_pose_blocks(BALM / "alidarPose.csv")
    assert T.shape == (177, 4, 4)
    assert np.allclose(T[:, 3], [0, 0, 0, 1])
    R = T[:, :3, :3]
    assert np.allclose(R @ R.transpose(0, 2, 1), np.eye(3), atol=1e-9)
    dt = np.diff(stamps) * 1e-9
    assert np.all(dt > 0) and abs(np.median(dt) - 0.5) < 0.01  # 2 Hz


def test_natural_order_and_stamps(tmp_path: Path) -> None:
    from virtr.io.pointcloud import write_pcd

    for k in (10, 2, 1):
        write_pcd(tmp_path / f"scan{k}.pcd", np.full((5, 3), float(k)))
    assert [p.name for p in scan_files(tmp_path)] == ["scan1.pcd", "scan2.pcd", "scan10.pcd"]
    scans = read_scan_folder(tmp_path, rate_hz=4.0)
    assert [s.stamp_ns for s in scans] == [0, 250_000_000, 500_000_000]
    assert float(scans[2].points_lidar_m[0, 0]) == pytest.approx(10.0)
    with pytest.raises(DataError, match="2 stamps for 3 scans"):
        read_scan_folder(tmp_path, np.array([0, 1]))


def test_bad_pose_file(tmp_path: Path) -> None:
    p = tmp_path / "poses.csv"
    p.write_text("1,0,0,0\n0,1,0,0\n0,0,1,0\n")
    with pytest.raises(DataError, match="blocks of 4 rows"):
        read_pose_blocks(p)


def test_bag_round_trip(tmp_path: Path) -> None:
    from virtr.core.types import Scan
    from virtr.io.rosbag import BagWriter

    rng = np.random.default_rng(0)
    pts = rng.normal(size=(100, 3)).astype(np.float32)
    n = len(pts)
    scan = Scan(
        123,
        pts,
        np.linspace(0, 0.1, n, dtype=np.float32),
        np.zeros(n, np.uint16),
        np.ones(n, np.float32),
    )
    with BagWriter(tmp_path / "bag", storage="mcap") as bag:
        bag.write_scan("/ouster/points", "os_sensor", scan)
    scans = read_bag_scans(tmp_path / "bag", "/ouster/points")
    assert len(scans) == 1 and scans[0].stamp_ns == 123
    np.testing.assert_allclose(scans[0].points_lidar_m, pts, atol=1e-6)
    with pytest.raises(DataError, match="no topic"):
        read_bag_scans(tmp_path / "bag", "/nope")
