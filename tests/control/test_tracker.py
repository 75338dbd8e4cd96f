"""Closed-loop tests of the path tracker with an ideal unicycle plus actuator lag."""

import numpy as np
import pytest
from sim_helpers import LaggedUnicycle, rounded_rectangle

from virtr.control.tracker import PathTracker, TrackerConfig, unicycle_pose_after
from virtr.core import path as P
from virtr.core.errors import ConfigError, InputError
from virtr.core.path import wrap_angle
from virtr.core.types import TeachPath

TICK_S = 0.1


def drive(tracker, start, noise_m=0.0, seed=0, tau_s=0.1, max_s=200.0):
    """Closed loop at 10 Hz from ``start``; returns (commands, true states after each tick)."""
    rng = np.random.default_rng(seed)
    robot = LaggedUnicycle(np.array(start, dtype=float), tau_s=tau_s)
    cmds, states = [], []
    for _ in range(int(max_s / TICK_S)):
        est = robot.state + rng.normal(0.0, [noise_m, noise_m, noise_m / 5])
        cmd = tracker.update(est)
        cmds.append(cmd)
        if cmd.done or not cmd.ok:
            break
        states.append(robot.step(cmd.v_mps, cmd.omega_radps, TICK_S).copy())
    for _ in range(5):  # after done: commands stay zero, the lag settles
        robot.step(0.0, 0.0, TICK_S)
    states.append(robot.state.copy())
    return cmds, np.array(states)


def figure_eight(radius_m: float = 4.0) -> np.ndarray:
    """(N, 2) two tangent circles through the origin, left loop then right loop; crosses itself."""
    t = np.linspace(0.0, 2 * np.pi, 800, endpoint=False)
    left = np.stack([radius_m * np.sin(t), radius_m * (1 - np.cos(t))], 1)
    right = np.stack([radius_m * np.sin(t), -radius_m * (1 - np.cos(t))], 1)
    return np.vstack([left, right, [[0.0, 0.0]]])


def test_closed_loop_on_rounded_rectangle():
    path = rounded_rectangle(20.0, 10.0, radius_m=3.0)
    tracker = PathTracker(path)
    cmds, states = drive(tracker, path[0])
    assert all(c.ok for c in cmds)
    assert cmds[-1].done and cmds[-1].status == "done"
    lateral = np.array([c.lateral_error_m for c in cmds[:-1]])
    true_lateral = P.signed_lateral_distance(path, states[:, :2])
    assert np.sqrt(np.mean(lateral**2)) < 0.03
    assert np.sqrt(np.mean(true_lateral**2)) < 0.03
    progress = np.array([c.arc_length_m for c in cmds])
    assert np.all(np.diff(progress) >= 0) and progress[-1] == pytest.approx(tracker.length_m, 0.01)
    end = tracker.end_xyyaw
    assert np.hypot(*(states[-1, :2] - end[:2])) < 0.2
    assert abs(wrap_angle(states[-1, 2] - end[2])) < 0.1
    assert max(abs(c.v_mps) for c in cmds) <= 1.5 + 1e-9
    assert max(abs(c.omega_radps) for c in cmds) <= 0.5 + 1e-9
    # The default route is a loop: the start is next to the end, yet it did not stop there.
    assert not cmds[0].done and cmds[0].arc_length_m < 0.1
    assert tracker.update(states[-1]).done  # latched, zero command
    assert tracker.update(states[-1]).v_mps == 0.0


def test_start_from_rest_and_noisy_estimates():
    path = rounded_rectangle(20.0, 10.0, radius_m=3.0)
    tracker = PathTracker(path)
    first = tracker.update(path[0])
    assert first.ok and 0.0 < first.v_mps <= 0.3 and abs(first.omega_radps) < 0.05
    tracker.reset()
    cmds, states = drive(tracker, path[0], noise_m=0.01, seed=3)
    assert cmds[-1].done
    true_lateral = P.signed_lateral_distance(path, states[:, :2])
    assert np.sqrt(np.mean(true_lateral**2)) < 0.03
    assert np.hypot(*(states[-1, :2] - tracker.end_xyyaw[:2])) < 0.2


def test_self_crossing_path_is_followed_in_order():
    path = figure_eight()
    tracker = PathTracker(path)
    cmds, states = drive(tracker, [0.0, 0.0, 0.0])
    assert cmds[-1].done and all(c.ok for c in cmds)
    progress = np.array([c.arc_length_m for c in cmds])
    assert np.all(np.diff(progress) >= 0)
    assert np.max(np.diff(progress)) < 0.3  # no jump to another pass through the crossing
    assert np.sqrt(np.mean([c.lateral_error_m**2 for c in cmds])) < 0.03
    # The robot went through both loops: it reached y > 7 m and y < -7 m.
    assert states[:, 1].max() > 7.0 and states[:, 1].min() < -7.0


def test_lateral_error_sign_and_heading_error():
    line = np.stack([np.linspace(0.0, 10.0, 101), np.zeros(101)], 1)
    tracker = PathTracker(line)
    cmd = tracker.update([1.0, 0.2, 0.1])
    expected = P.signed_lateral_distance(line, np.array([[1.0, 0.2]]))[0]
    assert cmd.lateral_error_m == pytest.approx(expected, abs=1e-9) and expected > 0
    assert cmd.heading_error_rad == pytest.approx(0.1, abs=1e-9)
    assert cmd.omega_radps < 0  # left of the path and pointing further left: turn right


def test_pose_and_teach_path_inputs():
    path = rounded_rectangle(20.0, 10.0, radius_m=3.0)[::2]
    T = np.tile(np.eye(4), (len(path), 1, 1))
    c, s = np.cos(path[:, 2]), np.sin(path[:, 2])
    T[:, 0, 0], T[:, 0, 1], T[:, 1, 0], T[:, 1, 1] = c, -s, s, c
    T[:, :2, 3] = path[:, :2]
    teach = TeachPath(np.arange(len(path), dtype=np.int64) * 50_000_000, T)
    for p, cfg in ((T, TrackerConfig(heading_source="path")), (teach, TrackerConfig())):
        tracker = PathTracker(p, config=cfg)
        assert tracker.length_m == pytest.approx(P.arc_length(path[:, :2]), rel=1e-6)
        cmds, states = drive(tracker, path[0], max_s=20.0)
        assert all(c.ok for c in cmds)
        assert np.sqrt(np.mean([c.lateral_error_m**2 for c in cmds])) < 0.03


def test_corridor_exit_is_reported_not_ok():
    line = np.stack([np.linspace(0.0, 10.0, 101), np.zeros(101)], 1)
    cmd = PathTracker(line).update([2.0, 0.7, 0.0])
    assert not cmd.ok and "corridor" in cmd.status and cmd.v_mps == 0.0


def test_bad_inputs_and_configs_raise_typed_errors():
    with pytest.raises(InputError):
        PathTracker(np.array([[0.0, 0.0]]))
    with pytest.raises(InputError):
        PathTracker(np.array([[0.0, 0.0], [1.0, np.nan]]))
    with pytest.raises(InputError):
        PathTracker(np.array([[0.0, 0.0], [0.0, 0.0]]))
    with pytest.raises(InputError):
        PathTracker(np.array([[0.0, 0.0], [1.0, 0.0]]), config=TrackerConfig(heading_source="path"))
    tracker = PathTracker(np.array([[0.0, 0.0], [5.0, 0.0]]))
    with pytest.raises(InputError):
        tracker.update([np.nan, 0.0, 0.0])
    with pytest.raises(InputError):
        tracker.update([0.0, 0.0])
    bad_configs = (
        dict(goal_tolerance_m=0.0),
        dict(heading_source="north"),
        dict(search_back_m=-1),
        dict(command_delay_s=-0.1),
        dict(command_delay_s=float("nan")),
        dict(command_delay_s=2.0),
    )
    for bad in bad_configs:
        with pytest.raises(ConfigError):
            TrackerConfig(**bad)


def test_speed_schedule_must_fit_the_mpc_bounds():
    from virtr.control.mpc import MpcConfig
    from virtr.control.speed import SpeedConfig

    line = np.array([[0.0, 0.0], [5.0, 0.0]])
    with pytest.raises(ConfigError):
        PathTracker(line, MpcConfig(max_omega_radps=0.3), SpeedConfig(max_omega_radps=0.5))
    with pytest.raises(ConfigError):
        PathTracker(line, MpcConfig(max_speed_mps=0.8), SpeedConfig(cruise_speed_mps=1.0))


def test_unicycle_pose_after_holds_the_command_on_an_arc():
    straight = unicycle_pose_after(np.array([1.0, 2.0, np.pi / 2]), np.array([0.5, 0.0]), 2.0)
    assert straight == pytest.approx([1.0, 3.0, np.pi / 2], abs=1e-12)
    # a full turn at 1 m/s, 0.5 rad/s comes back to the start; half of it is 2 r = 4 m across
    full = unicycle_pose_after(np.zeros(3), np.array([1.0, 0.5]), 4 * np.pi)
    assert full == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)
    half = unicycle_pose_after(np.zeros(3), np.array([1.0, 0.5]), 2 * np.pi)
    assert half[:2] == pytest.approx([0.0, 4.0], abs=1e-9)
    assert abs(wrap_angle(half[2] - np.pi)) < 1e-9
    # the arc agrees with a fine midpoint integration, and its yaw comes back wrapped
    x = np.array([0.3, -0.2, 3.0])
    for _ in range(1000):
        th = x[2] + 0.5 * 0.001 * -0.8
        x = x + 0.001 * np.array([1.2 * np.cos(th), 1.2 * np.sin(th), -0.8])
    arc = unicycle_pose_after(np.array([0.3, -0.2, 3.0]), np.array([1.2, -0.8]), 1.0)
    assert arc[:2] == pytest.approx(x[:2], abs=1e-6)
    assert abs(wrap_angle(arc[2] - x[2])) < 1e-9 and -np.pi <= arc[2] < np.pi


def test_command_delay_compensates_a_slow_base_in_turns():
    """A base that answers a command late goes wide in every turn; planning from the pose
    the last command will have reached takes most of that back, and the reported errors stay
    those of the pose the tracker was given."""
    path = rounded_rectangle(20.0, 10.0, radius_m=2.0)
    lateral = {}
    for delay_s in (0.0, 0.25):
        tracker = PathTracker(path, config=TrackerConfig(command_delay_s=delay_s))
        cmds, states = drive(tracker, path[0], tau_s=0.4)
        assert cmds[-1].done and all(c.ok for c in cmds)
        lateral[delay_s] = P.signed_lateral_distance(path, states[:, :2])
        reported = np.array([c.lateral_error_m for c in cmds[:-1]])
        given = P.signed_lateral_distance(path, np.vstack([path[:1, :2], states[:-2, :2]]))
        assert reported == pytest.approx(given, abs=1e-4)  # the given pose's, not the plan's
    rms = {d: float(np.sqrt(np.mean(v**2))) for d, v in lateral.items()}
    peak = {d: float(np.abs(v).max()) for d, v in lateral.items()}
    assert rms[0.25] < 0.7 * rms[0.0] and peak[0.25] < 0.7 * peak[0.0]
    assert peak[0.0] > 0.03  # the lag does show without the compensation
