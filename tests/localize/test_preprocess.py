"""Preprocessing: cleaning, crop, body removal, voxel, cap, deskew, normals."""

from __future__ import annotations

import doctest

import numpy as np
import pytest
from synthetic import box_room, distance_to_scene, raycast_sweep, synthetic_scene

from virtr.core import se3
from virtr.core.errors import ConfigError, InputError
from virtr.localize import odometry, registration, voxel_map
from virtr.localize import preprocess as preprocess_module
from virtr.localize.preprocess import (
    WARTHOG_BODY_MAX_BASE_M,
    WARTHOG_BODY_MIN_BASE_M,
    Cloud,
    PreprocessConfig,
    deskew,
    preprocess,
    transform_points,
    voxel_downsample,
    voxel_keys,
)

NO_BODY = PreprocessConfig(body_min_base_m=None, body_max_base_m=None)


@pytest.mark.parametrize("module", [preprocess_module, registration, voxel_map, odometry])
def test_docstring_examples_run(module):
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.failed == 0 and result.attempted > 0


def test_nonfinite_points_are_dropped_and_counted_and_ranges_cropped():
    rng = np.random.default_rng(0)
    p = rng.uniform(-60, 60, (20000, 3))
    p[:100] = np.nan
    p[100:150, 1] = np.inf
    cfg = PreprocessConfig(body_min_base_m=None, body_max_base_m=None, max_points=10**6)
    cloud = preprocess(p, np.eye(4), cfg)
    assert cloud.num_nonfinite == 150 and cloud.num_input == 20000
    r = np.linalg.norm(cloud.points_m, axis=1)
    assert np.all(np.isfinite(cloud.points_m))
    assert r.min() >= cfg.min_range_m and r.max() <= cfg.max_range_m


def test_range_is_measured_from_the_sensor_and_the_body_box_is_removed():
    T_base_lidar = se3.exp(np.array([0.3, 0.0, 0.7, 0.0, 0.05, 0.1]))
    lo, hi = np.array(WARTHOG_BODY_MIN_BASE_M), np.array(WARTHOG_BODY_MAX_BASE_M)
    rng = np.random.default_rng(1)
    body_base = rng.uniform(lo, hi, (500, 3))
    world_base = rng.uniform(-15, 15, (5000, 3))
    both_base = np.concatenate([body_base, world_base])
    points_lidar = transform_points(se3.inverse(T_base_lidar), both_base)
    cfg = PreprocessConfig(min_range_m=0.0, voxel_size_m=0.01, max_points=10**6)
    cloud = preprocess(points_lidar, T_base_lidar, cfg)
    inside = np.all((cloud.points_m >= lo) & (cloud.points_m <= hi), axis=1)
    assert not np.any(inside)
    expected = ~np.all((world_base >= lo) & (world_base <= hi), axis=1)
    assert cloud.num_points == int(expected.sum())


def test_one_point_per_voxel_exactly_for_float32_and_float64():
    rng = np.random.default_rng(2)
    p = rng.uniform(-30, 30, (50000, 3))
    for points in (p, p.astype(np.float32)):
        idx = voxel_downsample(points, 0.3)
        cells = np.floor(points.astype(np.float64) / 0.3).astype(np.int64)
        assert len(idx) == len(np.unique(cells, axis=0))
        assert len(np.unique(voxel_keys(points[idx], 0.3))) == len(idx)
        assert np.all(np.diff(idx) > 0)
    with pytest.raises(InputError, match="local frame"):
        voxel_keys(np.array([[1e7, 0.0, 0.0]]), 0.3)


def test_cap_is_a_repeatable_subset():
    rng = np.random.default_rng(3)
    p = rng.uniform(-30, 30, (40000, 3))
    cfg = PreprocessConfig(body_min_base_m=None, body_max_base_m=None, max_points=5000)
    a, b = preprocess(p, np.eye(4), cfg), preprocess(p, np.eye(4), cfg)
    assert a.num_points == 5000
    assert np.array_equal(a.points_m, b.points_m)


def test_deskew_is_exact_for_a_constant_twist():
    rng = np.random.default_rng(4)
    p = rng.uniform(-20, 20, (3000, 3))
    t = rng.uniform(0.0, 0.1, 3000)
    for twist in (np.array([1.2, -0.3, 0.1, 0.05, -0.02, 0.6]), np.array([1.0, 0, 0, 0, 0, 0])):
        T = se3.exp(t[:, None] * twist)
        expected = np.einsum("nij,nj->ni", T[:, :3, :3], p) + T[:, :3, 3]
        assert np.abs(deskew(p, t, twist) - expected).max() < 1e-10


def test_a_moving_sweep_is_deskewed_onto_the_scene():
    """A sweep taken at 2 m/s and 0.5 rad/s, deskewed with that twist, lies on the scene's
    surfaces; without deskew it is smeared by centimetres to decimetres."""
    scene = synthetic_scene(1)
    rng = np.random.default_rng(5)
    T_world_lidar = np.eye(4)
    T_world_lidar[2, 3] = 1.0
    twist = np.array([2.0, 0.0, 0.0, 0.0, 0.0, 0.5])
    moving, tau = raycast_sweep(scene, T_world_lidar, twist, rng, beams=32, noise_m=0.0)
    cfg = PreprocessConfig(body_min_base_m=None, body_max_base_m=None, voxel_size_m=0.1)
    fixed = preprocess(moving, np.eye(4), cfg, tau, twist)
    smeared = preprocess(moving, np.eye(4), cfg)
    d_fixed = distance_to_scene(scene, transform_points(T_world_lidar, fixed.points_m))
    d_smeared = distance_to_scene(scene, transform_points(T_world_lidar, smeared.points_m))
    assert d_fixed.max() < 1e-6
    assert np.percentile(d_smeared, 90) > 0.05
    # Deskewed to the middle of the sweep instead: the same points seen from base(0.05 s).
    mid = preprocess(moving, np.eye(4), cfg, tau, twist, deskew_to_s=0.05)
    T_world_mid = T_world_lidar @ se3.exp(0.05 * twist)
    d_mid = distance_to_scene(scene, transform_points(T_world_mid, mid.points_m))
    assert d_mid.max() < 1e-6


def test_normals_and_planarity_of_a_room():
    cloud = preprocess(box_room(seed=0) + [0.0, 0.0, -1.0], np.eye(4), NO_BODY)
    assert np.allclose(np.linalg.norm(cloud.normals, axis=1)[cloud.planarity > 0], 1.0)
    # Most points lie on the six faces: axis-aligned normals and planarity near 1.
    axis_aligned = np.abs(cloud.normals).max(axis=1) > 0.99
    assert axis_aligned.mean() > 0.8 and np.median(cloud.planarity) > 0.9
    # Normals point towards the sensor (base_link origin).
    assert np.all(np.einsum("ij,ij->i", cloud.normals, cloud.points_m) <= 1e-9)
    bare = Cloud.from_points(cloud.points_m)
    assert bare.num_points == cloud.num_points and not np.any(bare.planarity)


def test_bad_inputs_and_configs_raise():
    with pytest.raises(InputError):
        preprocess(np.zeros((10, 4)), np.eye(4))
    with pytest.raises(InputError):
        preprocess(np.zeros((10, 3)), np.ones((4, 4)))
    with pytest.raises(InputError, match="one per point"):
        preprocess(np.ones((10, 3)), np.eye(4), time_offset_s=np.zeros(3))
    with pytest.raises(InputError):
        deskew(np.zeros((3, 3)), np.zeros(3), np.array([np.nan] * 6))
    with pytest.raises(ConfigError):
        PreprocessConfig(min_range_m=50.0)
    with pytest.raises(ConfigError):
        PreprocessConfig(body_min_base_m=None)
    with pytest.raises(InputError):
        Cloud(np.zeros((3, 3)), np.zeros((2, 3)), np.zeros(3))
    empty = preprocess(np.zeros((0, 3)), np.eye(4))
    assert empty.num_points == 0
