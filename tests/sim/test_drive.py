"""End-to-end drive of a small synthetic world, recorded to a ROS 2 bag."""

import numpy as np
import pytest

from virtr.core.errors import InputError
from virtr.core.labels import SemanticLabel
from virtr.io.rosbag import read_bag_topics, read_odometry, read_scans
from virtr.sim.drive import DriveConfig, check_route_in_world, drive_route
from virtr.sim.follower import FollowerConfig, PurePursuit
from virtr.world.model import GeoOrigin, Heightfield, World, WorldMesh


def _box(center, size, label):
    c, s = np.asarray(center, float), np.asarray(size, float) / 2
    corners = np.array([[x, y, z] for z in (-1, 1) for y in (-1, 1) for x in (-1, 1)]) * s + c
    faces = np.array(
        [[0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6], [0, 1, 4], [1, 5, 4],
         [2, 6, 3], [3, 6, 7], [0, 4, 2], [2, 4, 6], [1, 3, 5], [3, 7, 5]]
    )  # fmt: skip
    return corners, faces, np.full(12, label, np.uint8)


def small_world() -> World:
    """40 x 40 m flat ground with a row of boxes; route: a 20 m straight then a gentle turn."""
    n = 41
    xs = np.linspace(-20, 20, n)
    gx, gy = np.meshgrid(xs, xs)
    V = [np.stack([gx.ravel(), gy.ravel(), np.zeros(n * n)], 1)]
    i = np.arange(n - 1)
    a = (i[None, :] + n * i[:, None]).ravel()
    F = [np.concatenate([np.stack([a, a + 1, a + n], 1), np.stack([a + 1, a + n + 1, a + n], 1)])]
    L = [np.full(len(F[0]), SemanticLabel.GROUND, np.uint8)]
    off = len(V[0])
    for x in range(-15, 16, 5):
        v, f, lab = _box([x, 8.0, 1.5], [2.0, 2.0, 3.0], SemanticLabel.BUILDING)
        V.append(v)
        F.append(f + off)
        L.append(lab)
        off += len(v)
    verts = np.concatenate(V)
    mesh = WorldMesh(
        vertices_m=verts,
        triangles=np.concatenate(F).astype(np.int32),
        vertex_colors=np.full((len(verts), 3), 128, np.uint8),
        triangle_labels=np.concatenate(L),
    )
    res = 0.25
    g = np.zeros((161, 161))
    s = g.copy()
    cx = np.arange(161) * res - 20
    for x in range(-15, 16, 5):
        s[np.ix_(np.abs(cx - 8.0) <= 1.0, np.abs(cx - x) <= 1.0)] = 3.0
    hf = Heightfield(np.array([-20.0, -20.0]), res, g, s)
    route = np.array([[-12.0, 0.0], [6.0, 0.0], [12.0, -4.0]])
    return World(
        name="small", seed=0, mesh=mesh, heightfield=hf, geo_origin=GeoOrigin(43.7, -79.4, 100.0),
        extent_xy_m=np.array([-20.0, -20.0, 20.0, 20.0]), default_route_xy_m=route,
    )  # fmt: skip


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_drive_records_a_readable_bag(tmp_path, storage):
    world = small_world()
    bag = tmp_path / "drive"
    cfg = DriveConfig(storage=storage, max_distance_m=4.0, lidar_preset="os1-64-512")
    result = drive_route(world, world.default_route_xy_m, bag, cfg)
    fig = result.figures(world.default_route_xy_m)
    assert 3.5 <= fig["distance_m"] <= 5.0
    assert fig["mean_wheels_in_contact"] >= 3.9
    assert fig["cross_track_max_m"] < 0.15
    topics = read_bag_topics(bag)
    n_scans = topics["/ouster/points"][1]
    assert n_scans == result.num_scans
    # One sweep per 0.1 s of driving (the last sweep may still be incomplete).
    assert abs(n_scans - fig["duration_s"] / 0.1) <= 1
    assert topics["/ground_truth/odom"][1] == topics["/tf"][1] == len(result.stamps_ns)
    stamps, T = read_odometry(bag, "/ground_truth/odom")
    np.testing.assert_allclose(T, result.T_map_base, atol=1e-6)
    np.testing.assert_array_equal(stamps, result.stamps_ns)
    scans = read_scans(bag, "/ouster/points")
    assert scans[0][0] == 0
    assert np.diff([s for s, _ in scans]).min() == pytest.approx(1e8, abs=1)
    f = scans[-1][1]
    assert len(f["x"]) > 5000
    assert f["t"].max() * 1e-9 < 0.1
    assert f["ring"].max() < 64


def test_drive_to_the_end_of_the_route(tmp_path):
    world = small_world()
    cfg = DriveConfig(record_lidar=False, follower=FollowerConfig(cruise_speed_mps=1.5))
    result = drive_route(world, world.default_route_xy_m, tmp_path / "b", cfg)
    assert result.completed
    end = result.T_map_base[-1, :2, 3]
    assert np.linalg.norm(end - world.default_route_xy_m[-1]) < 0.35
    assert result.figures(world.default_route_xy_m)["cross_track_rmse_m"] < 0.1


def test_route_leaving_the_world_is_refused(tmp_path):
    world = small_world()
    with pytest.raises(InputError, match="leaves the world at"):
        check_route_in_world(world, np.array([[0.0, 0.0], [30.0, 0.0]]))
    with pytest.raises(InputError, match="NaN"):
        drive_route(world, np.array([[0.0, 0.0], [np.nan, 1.0]]), tmp_path / "b")
    assert not (tmp_path / "b").exists()


def test_pure_pursuit_follows_a_loop_without_stopping_at_the_start():
    t = np.linspace(0, 2 * np.pi, 200)
    loop = np.stack([10 * np.cos(t), 10 * np.sin(t)], 1)
    f = PurePursuit(loop)
    x, y, yaw = 10.0, 0.0, np.pi / 2
    for _ in range(3000):
        v, w = f.command(x, y, yaw)
        if f.done:
            break
        x, y, yaw = x + 0.05 * v * np.cos(yaw), y + 0.05 * v * np.sin(yaw), yaw + 0.05 * w
    assert f.done
    assert f.progress_m > 0.95 * f.length_m


def test_every_nth_sweep(tmp_path):
    world = small_world()
    cfg = DriveConfig(max_distance_m=2.0, lidar_preset="os1-64-512", lidar_every=3)
    result = drive_route(world, world.default_route_xy_m, tmp_path / "b", cfg)
    duration = result.figures(world.default_route_xy_m)["duration_s"]
    assert abs(result.num_scans - duration / 0.3) <= 1
    stamps = [s for s, _ in read_scans(tmp_path / "b", "/ouster/points")]
    assert np.diff(stamps).min() == pytest.approx(3e8, abs=1)
    with pytest.raises(InputError, match="lidar_every"):
        drive_route(world, world.default_route_xy_m, tmp_path / "c", DriveConfig(lidar_every=0))
