"""Geometry, noise, dropout and error behaviour of the LiDAR model on synthetic meshes."""

from __future__ import annotations

import numpy as np
import pytest
from lidar_worlds import ground, make_mesh, pose, wall_x

from virtr.core.errors import ConfigError, InputError
from virtr.core.labels import SemanticLabel
from virtr.core.types import Scan
from virtr.sensors import LidarConfig, LidarModel
from virtr.world.model import WorldMesh

EXACT = LidarConfig().without_noise()


def wall_points(scan: Scan, max_abs_y_m: float = 5.0) -> np.ndarray:
    """Points labelled BUILDING near the wall's centre line, lidar frame."""
    p = scan.points_lidar_m.astype(np.float64)
    keep = (scan.label == SemanticLabel.BUILDING) & (np.abs(p[:, 1]) < max_abs_y_m)
    return p[keep]


def test_scan_types_and_shapes(wall_mesh: WorldMesh) -> None:
    scan = LidarModel(wall_mesh).scan_static(pose(), 0.0, 123, np.random.default_rng(0))
    assert isinstance(scan, Scan) and scan.stamp_ns == 123
    assert scan.points_lidar_m.dtype == np.float32 and scan.points_lidar_m.shape[1] == 3
    assert scan.time_offset_s.dtype == np.float32
    assert scan.ring.dtype == np.uint16 and scan.intensity.dtype == np.float32
    assert scan.label.dtype == np.uint8
    assert 20_000 < scan.num_points < 131_072
    assert np.all((scan.intensity >= 0) & (scan.intensity <= 1))
    assert scan.time_offset_s.min() >= 0.0 and scan.time_offset_s.max() < 0.1
    assert set(np.unique(scan.label)) <= {SemanticLabel.GROUND, SemanticLabel.BUILDING}


def test_rings_span_vertical_fov(room_mesh: WorldMesh) -> None:
    lidar = LidarModel(room_mesh, EXACT)
    scan = lidar.scan_static(pose(z=0.0), 0.0, 0, np.random.default_rng(0))
    assert scan.num_points == 128 * 1024  # a closed room: every ray returns
    p = scan.points_lidar_m.astype(np.float64)
    elev_deg = np.degrees(np.arctan2(p[:, 2], np.hypot(p[:, 0], p[:, 1])))
    expected = np.linspace(-22.5, 22.5, 128)[scan.ring]
    assert np.abs(elev_deg - expected).max() < 1e-3
    assert scan.ring.min() == 0 and scan.ring.max() == 127
    assert elev_deg[scan.ring == 0].mean() == pytest.approx(-22.5, abs=1e-3)
    # Columns sweep clockwise from +x over one period.
    az = np.arctan2(p[:, 1], p[:, 0])
    col = np.round(scan.time_offset_s / (0.1 / 1024)).astype(int)
    expected_az = np.angle(np.exp(-1j * 2 * np.pi * col / 1024))
    assert np.abs(np.angle(np.exp(1j * (az - expected_az)))).max() < 1e-4
    assert len(np.unique(scan.time_offset_s)) == 1024


@pytest.mark.parametrize(("preset", "beams", "columns"), [("os1-64", 64, 1024),
                         ("os1-128-512", 128, 512), ("os1-128-2048", 128, 2048)])  # fmt: skip
def test_presets_give_their_shapes(room_mesh: WorldMesh, preset: str, beams: int, columns: int):
    lidar = LidarModel(room_mesh, preset)
    scan = lidar.scan_static(pose(z=0.0), 0.0, 0, np.random.default_rng(0))
    assert scan.ring.max() == beams - 1
    assert len(np.unique(scan.time_offset_s)) == columns
    assert lidar.beam_elevations_rad.shape == (beams,)
    assert lidar.column_azimuths_rad.shape == (columns,)


def test_wall_range_within_noise(wall_mesh: WorldMesh) -> None:
    sigma = 0.02
    lidar = LidarModel(wall_mesh, LidarConfig(range_noise_std_m=sigma))
    p = wall_points(lidar.scan_static(pose(), 0.0, 0, np.random.default_rng(1)))
    assert len(p) > 2000
    r_meas = np.linalg.norm(p, axis=1)
    r_true = 10.0 / (p[:, 0] / r_meas)  # the point keeps its beam direction exactly
    err = r_meas - r_true
    assert abs(err.mean()) < 0.005
    assert err.std() == pytest.approx(sigma, rel=0.2)


def test_noise_off_gives_exact_geometry(wall_mesh: WorldMesh) -> None:
    scan = LidarModel(wall_mesh, EXACT).scan_static(pose(), 0.0, 0, np.random.default_rng(0))
    p = scan.points_lidar_m.astype(np.float64)
    on_wall = scan.label == SemanticLabel.BUILDING
    assert np.abs(p[on_wall, 0] - 10.0).max() < 1e-3
    assert np.abs(p[scan.label == SemanticLabel.GROUND, 2] + 1.0).max() < 1e-3


def test_far_from_map_origin_stays_exact() -> None:
    # Embree works in float32; the raycaster recentres the mesh so a site 500 km out is fine.
    x0 = 5.0e5
    mesh = make_mesh([ground(cx=x0), wall_x(x0 + 10.0)])
    scan = LidarModel(mesh, EXACT).scan_static(pose(x=x0), 0.0, 0, np.random.default_rng(0))
    p = wall_points(scan)
    assert len(p) > 1000 and np.abs(p[:, 0] - 10.0).max() < 1e-3


def test_range_limits_respected() -> None:
    # A huge ground plane (hits far beyond 120 m) and a wall 0.5 m away behind the sensor.
    near_wall = wall_x(-0.5, half_y_m=0.3, z0=0.5, z1=1.5)
    mesh = make_mesh([ground(half_m=2000.0), near_wall])
    lidar = LidarModel(mesh)
    scan = lidar.scan_static(pose(), 0.0, 0, np.random.default_rng(0))
    r = np.linalg.norm(scan.points_lidar_m, axis=1)
    assert r.min() >= 0.8 and r.max() <= 120.0
    assert not np.any(scan.label == SemanticLabel.BUILDING)  # closer than min range
    # The near wall still blocks its beams: nothing is seen in the wedge straight behind.
    p = scan.points_lidar_m
    behind = (p[:, 0] < 0) & (np.abs(np.arctan2(p[:, 1], -p[:, 0])) < np.radians(25.0))
    assert not np.any(behind)


def test_grazing_dropout_thins_far_ground() -> None:
    mesh = make_mesh([ground(half_m=200.0)])
    rng = np.random.default_rng(3)
    real = LidarModel(mesh, LidarConfig(range_noise_std_m=0.0)).scan_static(pose(), 0, 0, rng)
    ideal = LidarModel(mesh, EXACT).scan_static(pose(), 0, 0, rng)

    def count(scan: Scan, lo: float, hi: float) -> int:
        r = np.linalg.norm(scan.points_lidar_m, axis=1)
        return int(np.count_nonzero((r >= lo) & (r < hi)))

    assert count(real, 1.0, 5.0) == count(ideal, 1.0, 5.0)  # incidence < 80 deg: no dropout
    assert count(real, 30.0, 80.0) < 0.75 * count(ideal, 30.0, 80.0)
    assert count(real, 10.0, 15.0) > 0.8 * count(ideal, 10.0, 15.0)


def test_long_range_dropout() -> None:
    mesh = make_mesh([wall_x(115.0, half_y_m=20.0, z0=-20.0, z1=20.0)])
    rng = np.random.default_rng(4)
    cfg = LidarConfig(range_noise_std_m=0.0)
    real = LidarModel(mesh, cfg).scan_static(pose(), 0, 0, rng).num_points
    ideal = LidarModel(mesh, EXACT).scan_static(pose(), 0, 0, rng)
    # Loss probability 0.5 * ((r - 90) / 30) ** 2 near max range (the wall is hit head-on).
    r = np.linalg.norm(ideal.points_lidar_m, axis=1)
    p = 0.5 * np.clip((r - 90.0) / 30.0, 0, 1) ** 2
    assert p.mean() > 0.3
    expected, std = np.sum(1 - p), np.sqrt(np.sum(p * (1 - p)))
    assert abs(real - expected) < 5 * std


def test_intensity_falls_with_range_and_incidence(wall_mesh: WorldMesh) -> None:
    scan = LidarModel(wall_mesh).scan_static(pose(), 0.0, 0, np.random.default_rng(0))
    r = np.linalg.norm(scan.points_lidar_m, axis=1)
    wall_near = (scan.label == SemanticLabel.BUILDING) & (r < 11.0)
    ground_far = (scan.label == SemanticLabel.GROUND) & (r > 5.0)
    assert scan.intensity[wall_near].mean() > 3 * scan.intensity[ground_far].mean()


def test_seeded_scans_are_deterministic(wall_mesh: WorldMesh) -> None:
    lidar = LidarModel(wall_mesh)
    a = lidar.scan_static(pose(), 0.0, 0, np.random.default_rng(7))
    b = lidar.scan_static(pose(), 0.0, 0, np.random.default_rng(7))
    c = lidar.scan_static(pose(), 0.0, 0, np.random.default_rng(8))
    for name in ("points_lidar_m", "time_offset_s", "ring", "intensity", "label"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert not np.array_equal(a.points_lidar_m[:100], c.points_lidar_m[:100])


def test_constant_trajectory_equals_static_scan(wall_mesh: WorldMesh) -> None:
    lidar = LidarModel(wall_mesh)
    T = pose(y=0.3)
    a = lidar.scan_static(T, 2.0, 0, np.random.default_rng(5))
    b = lidar.scan(lambda t: np.repeat(T[None], len(t), axis=0), 2.0, 0, np.random.default_rng(5))
    np.testing.assert_array_equal(a.points_lidar_m, b.points_lidar_m)


def test_errors_for_bad_input(wall_mesh: WorldMesh) -> None:
    empty = WorldMesh(np.zeros((0, 3)), np.zeros((0, 3), np.int32), np.zeros((0, 3), np.uint8),
                      np.zeros(0, np.uint8))  # fmt: skip
    with pytest.raises(InputError, match="empty"):
        LidarModel(empty)
    with pytest.raises(InputError, match="World or WorldMesh"):
        LidarModel(np.zeros((3, 3)))  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="valid presets"):
        LidarModel(wall_mesh, "os2-128")
    bad = WorldMesh(np.zeros((3, 3)), np.array([[0, 1, 5]], np.int32), np.zeros((3, 3), np.uint8),
                    np.zeros(1, np.uint8))  # fmt: skip
    with pytest.raises(InputError, match="indices"):
        LidarModel(bad)

    lidar = LidarModel(wall_mesh)
    rng = np.random.default_rng(0)
    T = pose()
    T[0, 3] = np.nan
    with pytest.raises(InputError, match="NaN"):
        lidar.scan_static(T, 0.0, 0, rng)
    with pytest.raises(InputError, match="NaN"):
        lidar.scan(lambda t: np.repeat(T[None], len(t), axis=0), 0.0, 0, rng)
    with pytest.raises(InputError, match=r"\(1024, 4, 4\)"):
        lidar.scan(lambda t: np.eye(4), 0.0, 0, rng)
    with pytest.raises(InputError, match="rigid"):
        lidar.scan_static(2.0 * np.eye(4), 0.0, 0, rng)
