"""Behaviour of the Warthog simulation, with explicit tolerances (seeded, deterministic)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sim_terrains import flat, incline, uneven, wall

from virtr.core.errors import InputError, SimulationError
from virtr.core.se3 import so3_log, yaw_of
from virtr.sim.physics import PhysicsConfig, WarthogSim
from virtr.sim.warthog import WarthogParams


def _drive(sim, v, omega, duration_s, dt=0.02):
    """Step at ``dt``; return stacked (poses, twists, contacts, torques) after each step."""
    poses, twists, contacts, torques = [], [], [], []
    for _ in range(int(round(duration_s / dt))):
        sim.step(v, omega, dt)
        poses.append(sim.T_map_base)
        twists.append(sim.twist_base)
        contacts.append(sim.wheels_in_contact())
        torques.append(sim.wheel_torques_nm)
    return np.array(poses), np.array(twists), np.array(contacts), np.array(torques)


@pytest.fixture(scope="module")
def flat_sim():
    return WarthogSim(flat(), seed=0)


def test_reset_places_robot_on_terrain(flat_sim):
    flat_sim.reset(1.0, -2.0, 0.7)
    T = flat_sim.T_map_base
    assert flat_sim.time_s == 0.0
    assert T[:2, 3] == pytest.approx([1.0, -2.0], abs=0.01)
    assert float(yaw_of(T)) == pytest.approx(0.7, abs=0.01)
    # base_link is at axle height: wheel radius above ground less a few mm of tyre sink.
    assert 0.29 < T[2, 3] < 0.30
    assert flat_sim.wheels_in_contact() == 4


def test_straight_drive_holds_heading_and_reaches_speed(flat_sim):
    flat_sim.reset(-12.0, 0.0, 0.0)
    poses, twists, contacts, _ = _drive(flat_sim, 2.0, 0.0, 7.0)
    dist = np.linalg.norm(poses[-1, :2, 3] - poses[0, :2, 3])
    assert dist > 10.0
    drift_deg = np.degrees(np.abs(yaw_of(poses)).max())
    assert drift_deg < 2.0
    assert abs(poses[-1, 1, 3]) < 0.05  # lateral drift over > 10 m, metres
    v_ss = twists[-100:, 0].mean()  # after 5 s
    assert v_ss == pytest.approx(2.0, rel=0.05)
    assert contacts.mean() >= 3.9


def test_turn_in_place_tracks_yaw_rate(flat_sim):
    for omega in (0.3, -0.5, 1.0):
        flat_sim.reset(0.0, 0.0, 0.0)
        poses, twists, _, _ = _drive(flat_sim, 0.0, omega, 4.0)
        yaw_rate = twists[-100:, 5].mean()  # after the lag (last 2 s)
        assert yaw_rate == pytest.approx(omega, rel=0.15)
        assert np.linalg.norm(poses[-1, :2, 3] - poses[0, :2, 3]) < 0.05


def test_skid_turn_is_realistic(flat_sim):
    """v = 1, omega = 0.3: yaw rate tracks the command (effective-track model), while the
    geometric unicycle rate from the wheel speeds, r (w_R - w_L) / track, over-predicts it
    (the tyres slip); the centre slips outward by a small, nonzero side-slip angle."""
    p = flat_sim.params
    flat_sim.reset(0.0, 0.0, 0.0)
    _, twists, contacts, _ = _drive(flat_sim, 1.0, 0.3, 5.0)
    w = flat_sim.wheel_speeds_radps
    tw = twists[-100:].mean(axis=0)
    geometric = p.wheel_radius_m * ((w[1] + w[3]) - (w[0] + w[2])) / 2.0 / p.track_m
    assert tw[5] == pytest.approx(0.3, rel=0.15)
    assert 0.3 * geometric < tw[5] < 0.8 * geometric
    assert tw[0] == pytest.approx(1.0, rel=0.05)
    slip_deg = math.degrees(math.atan2(tw[1], tw[0]))
    assert -5.0 < slip_deg < -0.1  # outward (to the right in a left turn), a few degrees at most
    assert contacts.mean() >= 3.9


def test_slope_needs_more_torque_and_slows(flat_sim):
    v_cmd = 2.0
    flat_sim.reset(-10.0, 0.0, 0.0)
    _, tw_flat, _, tq_flat = _drive(flat_sim, v_cmd, 0.0, 6.0)
    up = WarthogSim(incline(0.2), seed=0)
    up.reset(-10.0, 0.0, 0.0)
    _, tw_up, c_up, tq_up = _drive(up, v_cmd, 0.0, 6.0)
    v_flat, v_up = tw_flat[-100:, 0].mean(), tw_up[-100:, 0].mean()
    assert v_up < v_flat
    # Torque per wheel to hold the grade: m g sin(theta) r / 4 (~40 N m at 20 %).
    p = up.params
    need = p.mass_kg * 9.81 * math.sin(math.atan(0.2)) * p.wheel_radius_m / 4
    extra = tq_up[-100:].mean() - tq_flat[-100:].mean()
    assert extra == pytest.approx(need, rel=0.25)
    assert c_up.mean() >= 3.9
    # Beyond the friction limit (40 deg, tan = 0.84 > mu = 0.8) it cannot climb.
    steep = WarthogSim(incline(math.tan(math.radians(40.0))), seed=0)
    steep.reset(-10.0, 0.0, 0.0)
    x0 = steep.T_map_base[0, 3]
    _drive(steep, v_cmd, 0.0, 4.0)
    assert steep.T_map_base[0, 3] - x0 < 0.2 * v_cmd * 4.0


def test_building_stops_the_robot():
    sim = WarthogSim(wall(x_wall_m=6.0, height_m=3.0), seed=0)
    sim.reset(0.0, 0.0, 0.0)
    poses, _, _, _ = _drive(sim, 1.5, 0.0, 10.0)
    front_m = sim.params.chassis_length_m / 2
    assert poses[:, 0, 3].max() < 6.0 - front_m + 0.15
    assert poses[-1, 0, 3] > 6.0 - front_m - 0.5  # it did reach the wall
    assert poses[:, 2, 3].max() < 1.0  # did not climb it
    assert np.all(np.isfinite(poses))


def test_settles_on_uneven_ground_without_jitter():
    hf = uneven(seed=3)
    sim = WarthogSim(hf, seed=0)
    sim.reset(2.0, -3.0, 0.4)
    poses, twists, contacts, _ = _drive(sim, 0.0, 0.0, 2.0, dt=0.05)
    assert poses[:, :3, 3].std(axis=0).max() < 1e-3
    rot = so3_log(poses[:, :3, :3])
    assert rot.std(axis=0).max() < 1e-3
    assert np.abs(twists[:, 2]).max() < 1e-2  # z velocity, m/s
    assert np.abs(twists[:, 3:5]).max() < 1e-2  # roll and pitch rates, rad/s
    assert contacts.min() == 4
    z_terrain = hf.sample(poses[-1:, :2, 3], "surface")[0]
    assert poses[-1, 2, 3] - z_terrain == pytest.approx(0.3, abs=0.05)


@pytest.mark.parametrize("terrain", ["flat", "uneven"])
def test_wheels_stay_in_contact_while_driving(terrain, flat_sim):
    sim = flat_sim if terrain == "flat" else WarthogSim(uneven(seed=1), seed=0)
    sim.reset(-12.0, 0.0, 0.0)
    counts = []
    for i in range(600):  # 12 s slalom at 20 ms
        t = i * 0.02
        sim.step(1.5 + 0.5 * math.sin(0.3 * t), 0.4 * math.cos(0.6 * t), 0.02)
        counts.append(sim.wheels_in_contact())
    assert np.mean(counts) >= 3.9


def test_same_seed_and_commands_give_bit_identical_trajectories():
    hf = uneven(seed=2)
    cfg = PhysicsConfig(friction_jitter=0.05)
    runs = []
    for seed in (7, 7, 8):
        sim = WarthogSim(hf, config=cfg, seed=seed)
        sim.reset(0.0, 0.0, 0.0)
        poses, _, _, _ = _drive(sim, 1.0, 0.2, 2.0, dt=0.1)
        runs.append((poses, sim.tire_friction, sim.seed))
    assert np.array_equal(runs[0][0], runs[1][0])
    assert runs[0][2] == 7
    assert runs[0][1] != runs[2][1]  # the seed perturbs the friction when jitter is on
    assert abs(runs[2][1] / WarthogParams().tire_friction - 1) <= 0.05


def test_step_advances_whole_physics_steps(flat_sim):
    flat_sim.reset(0.0, 0.0, 0.0)
    flat_sim.step(0.5, 0.0, 0.0301)
    assert flat_sim.time_s == pytest.approx(15 * flat_sim.config.timestep_s, abs=1e-12)
    assert flat_sim.command == (0.5, 0.0)


def test_wheel_speeds_follow_lagged_commands(flat_sim):
    flat_sim.reset(0.0, 0.0, 0.0)
    tau = flat_sim.params.actuator_time_constant_s
    flat_sim.step(1.5, 0.0, tau)
    w_target = 1.5 / flat_sim.params.wheel_radius_m
    w = flat_sim.wheel_speeds_radps
    assert np.all(w > 0.4 * w_target) and np.all(w < 0.8 * w_target)  # ~63 % after one tau
    flat_sim.step(1.5, 0.0, 1.0)
    np.testing.assert_allclose(flat_sim.wheel_speeds_radps, w_target, rtol=0.03)


def test_errors(flat_sim):
    with pytest.raises(SimulationError, match="outside the heightfield"):
        flat_sim.reset(19.8, 0.0, 0.0)
    with pytest.raises(InputError):
        flat_sim.reset(float("nan"), 0.0, 0.0)
    flat_sim.reset(0.0, 0.0, 0.0)
    with pytest.raises(InputError, match="finite"):
        flat_sim.step(float("nan"), 0.0, 0.1)
    with pytest.raises(InputError):
        flat_sim.step(1.0, 0.0, -1.0)
    sim = WarthogSim(flat(size_m=10.0), seed=0)
    with pytest.raises(SimulationError, match="reset"):
        sim.step(1.0, 0.0, 0.1)
    sim.reset(0.0, 0.0, 0.0)
    with pytest.raises(SimulationError, match="outside the heightfield"):
        sim.step(3.0, 0.0, 5.0)
    sim.reset(0.0, 0.0, 0.0)
    sim.data.qvel[0] = float("nan")
    with pytest.raises(SimulationError, match="diverged"):
        sim.step(0.0, 0.0, 0.01)
    blocked = WarthogSim(wall(x_wall_m=0.5), seed=0)
    with pytest.raises(SimulationError, match="obstacle"):
        blocked.reset(0.5, 0.0, 0.0)
