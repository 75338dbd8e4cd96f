"""Tests of the unicycle MPC: convergence, bounds, corridor infeasibility, model accuracy."""

import numpy as np
import pytest
from sim_helpers import LaggedUnicycle

from virtr.control.mpc import MpcConfig, UnicycleMpc
from virtr.core.errors import ConfigError, InputError
from virtr.core.path import wrap_angle

H, DT = 15, 0.25


def line_reference(s0: float, yaw: float, v: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Reference along the line through the origin with heading ``yaw``, from arc length s0."""
    s = s0 + np.arange(H + 1) * DT * v
    ref = np.stack([s * np.cos(yaw), s * np.sin(yaw), np.full(H + 1, wrap_angle(yaw))], 1)
    return ref, np.full(H, v)


def along(state: np.ndarray, yaw: float) -> float:
    return float(state[0] * np.cos(yaw) + state[1] * np.sin(yaw))


def lateral(state: np.ndarray, yaw: float) -> float:
    return float(-state[0] * np.sin(yaw) + state[1] * np.cos(yaw))


@pytest.mark.parametrize("path_yaw", [0.0, np.pi, -3.0, 1.2])
def test_converges_from_lateral_offset_and_respects_bounds(path_yaw):
    # Robot 0.3 m left of a straight path (heading pi exercises the angle wrap).
    mpc = UnicycleMpc(MpcConfig())
    c = mpc.config
    start = np.array([-0.3 * np.sin(path_yaw), 0.3 * np.cos(path_yaw), path_yaw])
    robot = LaggedUnicycle(start, tau_s=1e-3)  # ideal unicycle
    lat = []
    u_prev = np.zeros(2)
    for _ in range(100):  # 10 s at 10 Hz
        ref, v_ref = line_reference(along(robot.state, path_yaw), path_yaw)
        sol = mpc.solve(robot.state, ref, v_ref, np.zeros(H), u_prev=u_prev)
        assert sol.ok, sol.status
        assert abs(sol.v_mps) <= c.max_speed_mps + 1e-9
        assert abs(sol.omega_radps) <= c.max_omega_radps + 1e-9
        assert np.all(np.abs(sol.planned_inputs[:, 1]) <= c.max_omega_radps + 1e-9)
        pred_lat = [lateral(p, path_yaw) for p in sol.predicted_xyyaw[1:]]
        assert np.max(np.abs(pred_lat)) <= c.corridor_m + 1e-3
        u_prev = np.array([sol.v_mps, sol.omega_radps])
        robot.step(sol.v_mps, sol.omega_radps, 0.1)
        lat.append(lateral(robot.state, path_yaw))
    lat = np.array(lat)
    assert lat[0] < 0.3  # it turns towards the path at once
    assert np.all(np.abs(lat[60:]) < 0.02)  # within 2 cm after 6 s
    assert abs(wrap_angle(robot.state[2] - path_yaw)) < 0.02


def test_zero_error_on_consistent_curved_reference_gives_reference_inputs():
    # Reference = exact integral of (v, omega) = (1.0, 0.3) on a circle: no correction needed.
    v, w = 1.0, 0.3
    t = np.arange(H + 1) * DT
    R = v / w
    ref = np.stack([R * np.sin(w * t), R * (1 - np.cos(w * t)), wrap_angle(w * t)], 1)
    sol = UnicycleMpc().solve(ref[0], ref, np.full(H, v), np.full(H, w))
    assert sol.ok
    np.testing.assert_allclose(sol.planned_inputs, np.tile([v, w], (H, 1)), atol=2e-3)
    np.testing.assert_allclose(sol.predicted_xyyaw[:, :2], ref[:, :2], atol=2e-3)


def test_prediction_matches_nonlinear_rollout_of_planned_inputs():
    ref, v_ref = line_reference(0.0, 0.4)
    x0 = ref[0] + np.array([0.05, -0.1, 0.08])
    sol = UnicycleMpc().solve(x0, ref, v_ref, np.zeros(H))
    assert sol.ok
    x = x0.copy()
    for k, (v, w) in enumerate(sol.planned_inputs):  # exact unicycle, piecewise-constant input
        robot = LaggedUnicycle(x, tau_s=1e-6, substep_s=0.001)
        robot.u = np.array([v, w])
        x = robot.step(v, w, DT)
        np.testing.assert_allclose(x[:2], sol.predicted_xyyaw[k + 1, :2], atol=0.01)
        assert abs(wrap_angle(x[2] - sol.predicted_xyyaw[k + 1, 2])) < 0.01


def test_corridor_is_hard_and_infeasible_case_reports_failure():
    ref, v_ref = line_reference(0.0, 0.0)
    mpc = UnicycleMpc()
    # 0.45 m left and heading 0.6 rad further out at 1 m/s: e_y after one step >= 0.58 m.
    sol = mpc.solve(np.array([0.0, 0.45, 0.6]), ref, v_ref, np.zeros(H), u_prev=[1.0, 0.0])
    assert not sol.ok
    assert "infeasible" in sol.status
    assert sol.v_mps == 0.0 and sol.omega_radps == 0.0
    assert np.all(np.isnan(sol.predicted_xyyaw))
    # Already outside the corridor: refused before solving.
    out = mpc.solve(np.array([0.0, -0.6, 0.0]), ref, v_ref, np.zeros(H))
    assert not out.ok and "outside corridor" in out.status
    # A feasible solve afterwards still works (the workspace was reset, not poisoned).
    ok = mpc.solve(np.array([0.0, 0.1, 0.0]), ref, v_ref, np.zeros(H))
    assert ok.ok and ok.status == "solved"


def test_non_converged_solve_is_reported():
    ref, v_ref = line_reference(0.0, 0.0)
    mpc = UnicycleMpc(MpcConfig(max_iter=1, polish=False))
    sol = mpc.solve(np.array([0.0, 0.3, 0.2]), ref, v_ref, np.zeros(H))
    assert not sol.ok
    assert sol.status != "solved" and sol.iterations == 1
    assert sol.v_mps == 0.0 and sol.omega_radps == 0.0


def test_no_reverse_when_min_speed_is_zero():
    ref, v_ref = line_reference(0.0, 0.0, v=0.2)
    mpc = UnicycleMpc(MpcConfig(min_speed_mps=0.0))
    sol = mpc.solve(np.array([1.0, 0.0, 0.0]), ref, v_ref, np.zeros(H))  # 1 m ahead of ref
    assert sol.ok and np.all(sol.planned_inputs[:, 0] >= -1e-9)


def test_noisy_states_all_solve_and_report_their_time():
    # Speed is measured by benchmarks/bench_mpc.py, not here (shared, noisy machines).
    mpc = UnicycleMpc()
    rng = np.random.default_rng(0)
    for i in range(200):
        ref, v_ref = line_reference(0.01 * i, 0.0)
        x = ref[0] + rng.normal(0.0, [0.02, 0.05, 0.03])
        sol = mpc.solve(x, ref, v_ref, np.zeros(H))
        assert sol.ok
        assert 0.0 < sol.solve_time_s < 1.0


def test_bad_inputs_and_configs_raise_typed_errors():
    mpc = UnicycleMpc()
    ref, v_ref = line_reference(0.0, 0.0)
    with pytest.raises(InputError):
        mpc.solve(np.zeros(2), ref, v_ref, np.zeros(H))
    with pytest.raises(InputError):
        mpc.solve(np.zeros(3), ref[:-1], v_ref, np.zeros(H))
    with pytest.raises(InputError):
        mpc.solve(np.array([np.nan, 0.0, 0.0]), ref, v_ref, np.zeros(H))
    with pytest.raises(InputError):
        mpc.solve(np.zeros(3), ref, v_ref, np.zeros(H), u_prev=[1.0])
    for bad in (
        dict(horizon_steps=0),
        dict(dt_s=0.0),
        dict(state_weights=(10.0, -1.0, 5.0)),
        dict(input_weights=(1.0,)),
        dict(min_speed_mps=2.0),
        dict(max_omega_radps=float("nan")),
        dict(input_weights=(0.0, 1.0), input_rate_weights=(0.0, 0.0)),
    ):
        with pytest.raises(ConfigError):
            MpcConfig(**bad)
