"""ROS 2 bags round-trip through rosbags' reader for both storage plugins."""

import numpy as np
import pytest

from virtr.core import se3
from virtr.core.errors import DataError, InputError
from virtr.core.types import Scan
from virtr.io.rosbag import BagWriter, read_bag_topics, read_odometry, read_scans


def _scan(rng: np.random.Generator, stamp_ns: int, n: int = 500) -> Scan:
    return Scan(
        stamp_ns=stamp_ns,
        points_lidar_m=rng.normal(size=(n, 3)).astype(np.float32) * 10,
        time_offset_s=np.sort(rng.uniform(0, 0.1, n)).astype(np.float32),
        ring=rng.integers(0, 128, n).astype(np.uint16),
        intensity=rng.uniform(0, 1, n).astype(np.float32),
        label=np.ones(n, dtype=np.uint8),
    )


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_round_trip(tmp_path, storage):
    rng = np.random.default_rng(0)
    out = tmp_path / "bag"
    scans = [_scan(rng, 1_000_000_000 + k * 100_000_000) for k in range(3)]
    poses = [se3.pose_from_xyz_yaw(k, 2 * k, 0.1, 0.3 * k) for k in range(3)]
    with BagWriter(out, storage=storage) as bag:
        bag.write_tf(0, [("base_link", "os_sensor", se3.pose_from_xyz_yaw(0, 0, 0.8, 0))], True)
        for s, T in zip(scans, poses, strict=True):
            bag.write_scan("/ouster/points", "os_sensor", s)
            bag.write_odometry("/odom", s.stamp_ns, "odom", "base_link", T, np.arange(6.0))
            bag.write_tf(s.stamp_ns, [("odom", "base_link", T)])
    topics = read_bag_topics(out)
    assert topics["/ouster/points"] == ("sensor_msgs/msg/PointCloud2", 3)
    assert topics["/odom"] == ("nav_msgs/msg/Odometry", 3)
    assert topics["/tf"] == ("tf2_msgs/msg/TFMessage", 3)
    assert topics["/tf_static"][1] == 1
    got = read_scans(out, "/ouster/points")
    for (stamp, fields), s in zip(got, scans, strict=True):
        assert stamp == s.stamp_ns
        xyz = np.stack([fields["x"], fields["y"], fields["z"]], axis=1)
        np.testing.assert_array_equal(xyz, s.points_lidar_m)
        np.testing.assert_allclose(fields["t"] * 1e-9, s.time_offset_s, atol=1e-9)
        np.testing.assert_array_equal(fields["ring"], s.ring)
    stamps, T = read_odometry(out, "/odom")
    np.testing.assert_array_equal(stamps, [s.stamp_ns for s in scans])
    np.testing.assert_allclose(T, np.stack(poses), atol=1e-9)


def test_failed_write_leaves_no_bag(tmp_path):
    out = tmp_path / "bag"
    with pytest.raises(RuntimeError), BagWriter(out) as bag:
        bag.write_tf(0, [("map", "base_link", np.eye(4))])
        raise RuntimeError("killed")
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_bad_input(tmp_path):
    with pytest.raises(InputError, match="storage"):
        BagWriter(tmp_path / "b", storage="rosbag1")
    (tmp_path / "exists").mkdir()
    with pytest.raises(InputError, match="already exists"):
        BagWriter(tmp_path / "exists")
    with pytest.raises(DataError):
        read_bag_topics(tmp_path / "missing")
    bad = np.eye(4)
    bad[0, 0] = np.nan
    with pytest.raises(InputError), BagWriter(tmp_path / "c") as bag:
        bag.write_tf(0, [("map", "base_link", bad)])
