"""The twin's wheel odometry: same physics, 50 Hz samples, recorded in the drive's bag."""

import numpy as np
import pytest
from test_drive import small_world

from virtr.core import se3
from virtr.io.rosbag import read_bag_topics, read_odometry
from virtr.sensors.wheel_odometry import WHEEL_ODOM_TOPIC, WheelOdometryConfig
from virtr.sim.drive import DriveConfig, drive_route
from virtr.sim.twin import TwinRobot


def test_wheel_odometry_leaves_the_physics_unchanged_and_samples_at_50_hz():
    world = small_world()
    poses = []
    for wheel in (None, WheelOdometryConfig()):
        robot = TwinRobot(world, None, wheel_odometry=wheel)
        robot.reset(-12.0, 0.0, 0.0)
        samples = robot.wheel_odometry_samples()
        for k in range(40):
            robot.step(1.0, 0.3 if k > 20 else 0.0, 0.05)
            samples += robot.wheel_odometry_samples()
        poses.append(robot.T_map_base)
    np.testing.assert_array_equal(poses[0], poses[1])  # bit-identical trajectory
    stamps = np.array([s.stamp_ns for s in samples])
    assert stamps[0] == 0 and np.all(np.diff(stamps) == 20_000_000)
    assert stamps[-1] == 2_000_000_000
    # the odometry follows the truth within the slip model's few percent over 2 m
    T0 = se3.pose_from_xyz_yaw(-12.0, 0.0, 0.0, 0.0)
    rel = se3.relative(T0, poses[1])
    d = float(np.linalg.norm(samples[-1].T_odom_base[:2, 3] - rel[:2, 3]))
    assert d < 0.05 * float(np.linalg.norm(rel[:2, 3]))
    assert samples[-1].surfaces == ("ground",) * 4


def test_the_drive_bag_carries_the_wheel_odometry_topic(tmp_path):
    world = small_world()
    bag = tmp_path / "drive"
    cfg = DriveConfig(record_lidar=False, max_distance_m=3.0)
    result = drive_route(world, world.default_route_xy_m, bag, cfg)
    topics = read_bag_topics(bag)
    assert topics[WHEEL_ODOM_TOPIC][0] == "nav_msgs/msg/Odometry"
    stamps, T = read_odometry(bag, WHEEL_ODOM_TOPIC)  # rosbags reads it back
    duration_s = (result.stamps_ns[-1] - result.stamps_ns[0]) * 1e-9
    assert len(stamps) == int(np.floor(duration_s * 50 + 1e-6)) + 1  # 0 .. the last pose
    assert np.all(np.diff(stamps) == 20_000_000)
    # planar odometry in its own frame: it starts at the identity and drives ~3 m forward
    np.testing.assert_allclose(T[0], np.eye(4), atol=1e-9)
    true_rel = se3.relative(result.T_map_base[0], result.T_map_base[-1])
    assert T[-1][0, 3] == pytest.approx(true_rel[0, 3], rel=0.05)
    assert np.all(T[:, 2, 3] == 0.0)
