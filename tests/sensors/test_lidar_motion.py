"""Motion distortion of a sweep and moving pedestrians."""

from __future__ import annotations

import numpy as np
import pytest
from lidar_worlds import flat_world, ground, make_mesh, pose, wall_x

from virtr.core.labels import SemanticLabel
from virtr.sensors import LidarConfig, LidarModel
from virtr.sensors.pedestrians import ray_cylinder
from virtr.world.model import Pedestrian

EXACT = LidarConfig().without_noise()


def test_moving_toward_wall_matches_per_column_distance() -> None:
    speed, x_wall, t0 = 10.0, 20.0, 3.0
    mesh = make_mesh([ground(), wall_x(x_wall)])
    lidar = LidarModel(mesh, EXACT)

    def trajectory(t_s: np.ndarray) -> np.ndarray:
        T = np.repeat(pose()[None], len(t_s), axis=0)
        T[:, 0, 3] = speed * (t_s - t0)
        return T

    scan = lidar.scan(trajectory, t0, 0, np.random.default_rng(0))
    wall = scan.label == SemanticLabel.BUILDING
    x = scan.points_lidar_m[wall, 0].astype(np.float64)
    dt = scan.time_offset_s[wall].astype(np.float64)
    # Each point sits in the lidar frame of its own column's time.
    assert np.abs(x - (x_wall - speed * dt)).max() < 1e-3
    # The sweep is really distorted: the wall's distance shrinks by ~v * period over the scan.
    assert x.max() - x.min() == pytest.approx(speed * 0.1, abs=0.02)
    # A static scan from the start pose sees the whole wall at 20 m.
    static = lidar.scan_static(pose(), t0, 0, np.random.default_rng(0))
    xs = static.points_lidar_m[static.label == SemanticLabel.BUILDING, 0]
    assert np.abs(xs - x_wall).max() < 1e-3


def test_rotating_sensor_keeps_points_on_the_wall() -> None:
    # Spinning about z while standing still: each point, mapped with its own column's pose,
    # must land on the wall plane x = 10.
    mesh = make_mesh([ground(), wall_x(10.0)])
    lidar = LidarModel(mesh, EXACT)
    omega = 2.0  # rad/s

    def trajectory(t_s: np.ndarray) -> np.ndarray:
        T = np.repeat(pose()[None], len(t_s), axis=0)
        c, s = np.cos(omega * t_s), np.sin(omega * t_s)
        T[:, 0, 0], T[:, 0, 1], T[:, 1, 0], T[:, 1, 1] = c, -s, s, c
        return T

    scan = lidar.scan(trajectory, 0.0, 0, np.random.default_rng(0))
    wall = scan.label == SemanticLabel.BUILDING
    T = trajectory(scan.time_offset_s[wall].astype(np.float64))
    p_map = np.einsum("nij,nj->ni", T[:, :3, :3], scan.points_lidar_m[wall]) + T[:, :3, 3]
    assert np.abs(p_map[:, 0] - 10.0).max() < 1e-3


def test_standing_pedestrian_is_seen_at_its_place() -> None:
    person = Pedestrian(path_xy_m=np.array([[6.0, 0.0], [6.0, 1e-6]]), speed_mps=0.0)
    world = flat_world(make_mesh([ground(), wall_x(10.0)]), (person,))
    scan = LidarModel(world, EXACT).scan_static(pose(), 0.0, 0, np.random.default_rng(0))
    ped = scan.label == SemanticLabel.PEDESTRIAN
    assert ped.sum() > 50
    p = scan.points_lidar_m[ped].astype(np.float64) + (0.0, 0.0, 1.0)  # map frame
    assert np.abs(np.hypot(p[:, 0] - 6.0, p[:, 1]) - person.radius_m).max() < 1e-3
    assert p[:, 2].min() >= 0.0 and p[:, 2].max() <= person.height_m + 1e-6
    # Nearest hit wins: the wall is hidden behind the person.
    q = scan.points_lidar_m[scan.label == SemanticLabel.BUILDING]
    shadow = (np.abs(q[:, 1] / q[:, 0]) < 0.2 / 6.0) & (q[:, 2] < 0.5 * q[:, 0] / 6.0)
    assert not np.any(shadow)


def test_walking_pedestrian_is_seen_at_each_columns_time() -> None:
    person = Pedestrian(path_xy_m=np.array([[5.0, -3.0], [5.0, 3.0]]), speed_mps=1.5)
    world = flat_world(make_mesh([ground()]), (person,))
    t0 = 1.0
    scan = LidarModel(world, EXACT).scan_static(pose(), t0, 0, np.random.default_rng(0))
    ped = scan.label == SemanticLabel.PEDESTRIAN
    assert ped.sum() > 50
    p = scan.points_lidar_m[ped].astype(np.float64) + (0.0, 0.0, 1.0)
    centre = person.position_at(t0 + scan.time_offset_s[ped].astype(np.float64))
    dist = np.linalg.norm(p[:, :2] - centre, axis=1)
    assert np.abs(dist - person.radius_m).max() < 1e-3
    # At t0 the person is at y = -3 + 1.5 = -1.5 and is seen there, not at its start.
    assert np.mean(p[:, 1]) == pytest.approx(-1.5, abs=0.3)


def test_pedestrians_with_noise_keep_label_and_range_noise() -> None:
    person = Pedestrian(path_xy_m=np.array([[0.0, 4.0], [0.0, 4.0 + 1e-6]]), speed_mps=0.0)
    world = flat_world(make_mesh([ground()]), (person,))
    scan = LidarModel(world).scan_static(pose(), 0.0, 0, np.random.default_rng(2))
    ped = scan.label == SemanticLabel.PEDESTRIAN
    p = scan.points_lidar_m[ped].astype(np.float64) + (0.0, 0.0, 1.0)
    assert ped.sum() > 50
    assert np.abs(np.hypot(p[:, 0], p[:, 1] - 4.0) - 0.25).max() < 0.15


def test_ray_cylinder_side_top_and_inside() -> None:
    o = np.array([[0.0, 0, 1], [5.0, 0, 5], [5.0, 0, 1], [0, 0, 3]])
    d = np.array([[1.0, 0, 0], [0, 0, -1.0], [1.0, 0, 0], [1.0, 0, 0]])
    c = np.tile([5.0, 0.0], (4, 1))
    t, n = ray_cylinder(o, d, c, np.zeros(4), 0.25, 1.75)
    assert t[0] == pytest.approx(4.75) and n[0].tolist() == [-1.0, 0.0, 0.0]
    assert t[1] == pytest.approx(5 - 1.75) and n[1].tolist() == [0.0, 0.0, 1.0]
    assert np.isinf(t[2])  # starts inside the person
    assert np.isinf(t[3])  # passes above the head
