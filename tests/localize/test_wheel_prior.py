"""Wheel odometry as the motion prior and the degeneracy-aware update, on a flat plane."""

import numpy as np
import pytest

from virtr.core import se3
from virtr.core.errors import InputError
from virtr.localize.degeneracy import (
    DegeneracyConfig,
    localize_observed,
    observed_directions,
    project_to_observed,
    register_observed,
)
from virtr.localize.health import HealthConfig, HealthMonitor
from virtr.localize.odometry import LidarOdometry, OdometryConfig
from virtr.localize.preprocess import PreprocessConfig
from virtr.localize.registration import RegistrationConfig, make_target
from virtr.localize.wheel_prior import WheelTrack

LIDAR_HEIGHT_M = 1.2


def _plane_scan(rng, x_m: float) -> np.ndarray:
    """A sweep of flat ground (z = 0, 1 cm noise) seen from (x_m, 0) by a lidar 1.2 m up."""
    r = np.sqrt(rng.uniform(1.5**2, 20.0**2, 6000))
    a = rng.uniform(-np.pi, np.pi, 6000)
    pts = np.c_[r * np.cos(a), r * np.sin(a), np.full(6000, -LIDAR_HEIGHT_M)]
    pts[:, 2] += rng.normal(0.0, 0.01, len(pts))
    return pts + [0.0 * x_m, 0.0, 0.0]  # a flat plane looks the same from everywhere


def _odometry() -> LidarOdometry:
    pre = PreprocessConfig(body_min_base_m=None, body_max_base_m=None, estimate_normals=False)
    return LidarOdometry(OdometryConfig(preprocess=pre), np.eye(4))


def _wheel_pose(t_s: float) -> np.ndarray:
    """The wheel odometry's (wrong) belief: 5 % long, turning 0.02 rad/s, rising 0.1 m/s and
    pitching 0.05 rad/s, while the robot truly drives straight at 1 m/s on the flat plane."""
    T = se3.pose_from_xyz_yaw(1.05 * t_s, 0.01 * t_s, 0.1 * t_s, 0.02 * t_s)
    return T @ se3.exp(np.array([0, 0, 0, 0, 0.05 * t_s, 0]))


def test_flat_plane_icp_alone_drifts_and_the_wheel_prior_fills_the_unobserved_directions():
    n = 15
    rng = np.random.default_rng(0)
    alone = _odometry()
    for k in range(n):
        out = alone.register_scan(_plane_scan(rng, 0.1 * k), k * 100_000_000)
    truth_x = 0.1 * (n - 1)
    # a plane does not show the motion: ICP wanders on noise (here 0.6 m off after 1.4 m)
    # or refuses; either way the estimate is far worse than the wheel prior's 5 %
    off_m = float(np.hypot(alone.T_odom_base[0, 3] - truth_x, alone.T_odom_base[1, 3]))
    assert off_m > 0.3 or not out.ok

    rng = np.random.default_rng(0)
    fused = _odometry()
    fused.wheel = WheelTrack()
    t_w = 0
    for k in range(n):
        while t_w <= k * 100_000_000:  # wheel messages (50 Hz) up to the sweep
            fused.wheel.add(t_w, _wheel_pose(t_w * 1e-9))
            t_w += 20_000_000
        out = fused.register_scan(_plane_scan(rng, 0.1 * k), k * 100_000_000)
        assert out.ok, out.reason
    T = fused.T_odom_base
    W = _wheel_pose((n - 1) * 0.1)
    # x, y, yaw: the wheel prior's (unobserved by the plane) ...
    assert T[0, 3] == pytest.approx(W[0, 3], abs=0.02)
    assert T[1, 3] == pytest.approx(W[1, 3], abs=0.01)
    assert float(se3.yaw_of(T)) == pytest.approx(float(se3.yaw_of(W)), abs=np.radians(0.1))
    # ... z, roll, pitch: the scan's (the truth: level, on the plane), not the prior's 0.14 m
    assert abs(T[2, 3]) < 0.01
    up = T[:3, 2]
    assert np.degrees(np.arccos(np.clip(up[2], -1, 1))) < 0.2


def test_register_observed_keeps_the_prior_in_degenerate_directions():
    rng = np.random.default_rng(1)
    g = rng.uniform(-15, 15, (8000, 2))
    ground = np.c_[g, rng.normal(0, 0.005, len(g))]
    target = make_target(ground)
    prior = se3.pose_from_xyz_yaw(0.7, -0.4, 0.15, 0.1)
    out = register_observed(ground, target, prior, RegistrationConfig())
    T = out.result.T_target_source
    assert out.result.converged and out.num_observed == 3
    assert np.allclose(T[:2, 3], prior[:2, 3], atol=0.01)
    assert float(se3.yaw_of(T)) == pytest.approx(0.1, abs=1e-3)
    assert abs(T[2, 3]) < 0.01
    # the observed basis spans z, roll, pitch
    P, lam, basis = observed_directions(out.result.hessian)
    assert np.allclose(np.diag(P), [0, 0, 1, 1, 1, 0], atol=0.05)
    assert lam[:3].max() < DegeneracyConfig().min_eigenvalue < lam[3:].min()
    # project_to_observed: a registered pose moved only along z, roll, pitch
    T_reg = se3.pose_from_xyz_yaw(2.0, 1.0, 0.0, -0.3)
    T_p = project_to_observed(prior, T_reg, out.result.hessian)
    assert np.allclose(T_p[:2, 3], prior[:2, 3], atol=0.05)
    assert float(se3.yaw_of(T_p)) == pytest.approx(0.1, abs=0.01)


def test_without_wheel_odometry_the_prediction_is_constant_velocity():
    odo = _odometry()
    assert odo.wheel is None
    T = odo.predict(100_000_000)
    assert np.allclose(T, np.eye(4))


def test_wheel_track_interpolates_and_refuses_bad_input():
    track = WheelTrack(keep_s=1.0)
    for k in range(200):
        track.add(k * 20_000_000, se3.pose_from_xyz_yaw(0.02 * k, 0.0, 0.0, 0.001 * k))
    assert len(track) <= 63  # about 1 s kept (trimmed in batches)
    assert not track.covers(0)
    T = track.relative(3_010_000_000, 3_950_000_000)
    assert float(np.linalg.norm(T[:3, 3])) == pytest.approx(0.94, abs=1e-3)
    assert float(se3.yaw_of(T)) == pytest.approx(0.047, abs=1e-4)
    with pytest.raises(InputError, match="not after"):
        track.add(1, np.eye(4))
    with pytest.raises(InputError, match="outside"):
        track.pose_at(0)


def test_health_has_a_separate_dead_reckoning_limit_with_wheel_odometry():
    cfg = HealthConfig()
    lidar_only, wheel = HealthMonitor(cfg), HealthMonitor(cfg)
    wheel.wheel_odometry = True
    for h in (lidar_only, wheel):
        h.update(0.0, 0.0, accepted=True)
    assert lidar_only.update(20.0, 15.0, accepted=False).state == "lost"
    assert wheel.update(20.0, 15.0, accepted=False).state == "dead_reckoning"
    assert wheel.update(cfg.max_dead_reckoning_wheel_s + 1, 15.0, False).state == "lost"


def test_localize_observed_is_a_partial_correction_on_flat_ground():
    rng = np.random.default_rng(2)
    g = rng.uniform(-20, 20, (8000, 2))
    submap = np.c_[g, rng.normal(0, 0.01, len(g))]
    scan = submap[rng.choice(len(submap), 3000, replace=False)]
    health = HealthMonitor(HealthConfig())
    prior = se3.pose_from_xyz_yaw(0.3, 0.2, 0.12, 0.02)  # wrong in z by 12 cm
    loc = localize_observed(scan, make_target(submap), prior, health)
    assert loc.reason is None and not loc.full
    assert loc.registration.num_observed == 3
    assert abs(loc.T_target_source[2, 3]) < 0.01
    assert np.allclose(loc.T_target_source[:2, 3], prior[:2, 3], atol=0.01)
    # the usual check refuses the same registration as degenerate
    res = loc.registration.result
    why = health.reason_rejected(res.matched_ratio, res.hessian_eigenvalues[0], True, 0.1, 0.1)
    assert why is not None and "degenerate" in why
