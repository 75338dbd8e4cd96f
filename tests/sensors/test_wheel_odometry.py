"""Wheel odometry of the Warthog: encoders on the MuJoCo wheels, slip, bias, label lookup."""

import numpy as np
import pytest

from virtr.core import se3
from virtr.core.errors import ConfigError, InputError
from virtr.core.labels import SemanticLabel
from virtr.sensors.wheel_odometry import (
    WheelOdometryConfig,
    WheelOdometryModel,
    ground_label_grid,
)
from virtr.world.model import Heightfield, WorldMesh

QUIET = dict(encoder_noise_rad=0.0, yaw_rate_bias_radps=0.0)


def _drive(v_mps, w_radps, duration_s, config, surface):
    """Drive the MuJoCo Warthog on flat ground; return (true relative pose, odometry sample)."""
    from virtr.sim.physics import WarthogSim

    z = np.zeros((241, 241))
    sim = WarthogSim(Heightfield(np.array([-30.0, -30.0]), 0.25, z, z), seed=0)
    sim.reset(-20.0, 0.0, 0.0)
    sim.step(v_mps, w_radps, 1.0)  # up to speed
    T0 = sim.T_map_base
    wo = WheelOdometryModel(config, seed=3)
    out = wo.update(0, sim.wheel_angles_rad, surface)
    yaw_true, prev = 0.0, float(se3.yaw_of(T0))
    n = int(round(duration_s * config.rate_hz))
    for k in range(1, n + 1):
        sim.step(v_mps, w_radps, 1.0 / config.rate_hz)
        y = float(se3.yaw_of(sim.T_map_base))
        yaw_true += (y - prev + np.pi) % (2 * np.pi) - np.pi
        prev = y
        out = wo.update(k * config.period_ns, sim.wheel_angles_rad, surface)
    return se3.relative(T0, sim.T_map_base), yaw_true, out


def test_straight_line_distance_within_encoder_tolerance():
    cfg = WheelOdometryConfig()  # with encoder noise and quantisation, seeded
    T_true, _, out = _drive(1.0, 0.0, 10.0, cfg, "paved")
    d_true = float(np.linalg.norm(T_true[:2, 3]))
    d_odo = float(np.linalg.norm(out.T_odom_base[:2, 3]))
    assert d_true == pytest.approx(10.0, abs=0.2)
    # calibration surface: only the encoder error (noise ~ 0.002 rad x sqrt(500) x 0.3 m)
    assert abs(d_odo - d_true) < 0.03
    # grass: the wheels turn 1 % more than the ground passes
    T_true, _, out = _drive(1.0, 0.0, 10.0, cfg, "ground")
    d_odo = float(np.linalg.norm(out.T_odom_base[:2, 3]))
    ratio = d_odo / float(np.linalg.norm(T_true[:2, 3]))
    assert ratio == pytest.approx(1.0 + cfg.longitudinal_slip[1], abs=0.003)


def test_turn_yaw_error_follows_the_configured_slip_and_bias():
    cfg = WheelOdometryConfig(**QUIET)
    _, yaw_true, out = _drive(0.6, 0.3, 8.0, cfg, "paved")
    yaw_odo = float(se3.yaw_of(out.T_odom_base))
    assert yaw_true == pytest.approx(2.4, abs=0.15)
    # calibrated effective track: within 2 % of the physics' turn on the calibration surface
    assert abs(yaw_odo / yaw_true - 1.0) < 0.02
    base_ratio = yaw_odo / yaw_true
    # grass: yaw over-estimated by (1 + longitudinal) (1 + turn slip); a bias adds b * t
    _, yaw_true_g, out = _drive(0.6, 0.3, 8.0, cfg, "ground")
    expected = (1 + cfg.longitudinal_slip[1]) * (1 + cfg.turn_slip[1])
    assert (float(se3.yaw_of(out.T_odom_base)) / yaw_true_g) / base_ratio == pytest.approx(
        expected, abs=0.005
    )
    biased = WheelOdometryConfig(encoder_noise_rad=0.0, yaw_rate_bias_radps=0.01)
    _, yaw_true_b, out_b = _drive(0.6, 0.3, 8.0, biased, "paved")
    err_b = float(se3.yaw_of(out_b.T_odom_base)) - base_ratio * yaw_true_b
    assert err_b == pytest.approx(0.01 * 8.0, abs=0.005)


def test_model_algebra_on_synthetic_wheel_angles():
    cfg = WheelOdometryConfig(**QUIET, encoder_counts_per_rev=1_000_000)
    wo = WheelOdometryModel(cfg)
    r, B = cfg.wheel_radius_m, cfg.effective_track_m
    v, w = 1.0, 0.2  # the body twist the wheel angles imply through the calibration
    for k in range(101):
        t = k * 0.02
        left = (v - w * B / 2) * t / r
        right = (v + w * B / 2) * t / r
        out = wo.update(k * cfg.period_ns, np.array([left, right, left, right]), "paved")
    assert float(se3.yaw_of(out.T_odom_base)) == pytest.approx(w * 2.0, abs=1e-4)
    assert out.twist_base[0] == pytest.approx(v, abs=1e-3)
    radius = v / w
    assert out.T_odom_base[0, 3] == pytest.approx(radius * np.sin(0.4), abs=1e-3)
    assert out.T_odom_base[1, 3] == pytest.approx(radius * (1 - np.cos(0.4)), abs=1e-3)


def test_label_grid_maps_road_and_grass():
    n = 21
    xs = np.linspace(0, 10, n)
    gx, gy = np.meshgrid(xs, xs)
    V = np.stack([gx.ravel(), gy.ravel(), np.zeros(n * n)], 1)
    i = np.arange(n - 1)
    a = (i[None, :] + n * i[:, None]).ravel()
    F = np.concatenate([np.stack([a, a + 1, a + n], 1), np.stack([a + 1, a + n + 1, a + n], 1)])
    cen_x = V[F].mean(axis=1)[:, 0]
    labels = np.where(cen_x < 5.0, SemanticLabel.ROAD, SemanticLabel.GROUND).astype(np.uint8)
    mesh = WorldMesh(V, F.astype(np.int32), np.zeros((len(V), 3), np.uint8), labels)
    grid = ground_label_grid(mesh, np.array([0.0, 0.0]), 0.5, (21, 21))
    got = grid.surface_at(np.array([[2.0, 5.0], [8.0, 5.0], [50.0, 50.0]]), "snow")
    assert got == ["paved", "ground", "snow"]


def test_bad_input_is_refused():
    with pytest.raises(ConfigError, match="turn_slip"):
        WheelOdometryConfig(turn_slip=(0.0, 0.1))
    wo = WheelOdometryModel()
    wo.update(0, np.zeros(4))
    with pytest.raises(InputError, match="not after"):
        wo.update(0, np.zeros(4))
    with pytest.raises(InputError, match="4 finite"):
        wo.update(1, np.zeros(3))
    with pytest.raises(InputError, match="surfaces"):
        wo.update(2, np.zeros(4), "ice")
