"""Tests of the speed schedule on lines and tight curves."""

import numpy as np
import pytest

from virtr.control.speed import SpeedConfig, SpeedSchedule, speed_schedule
from virtr.core.errors import ConfigError, InputError


def line(length_m: float = 20.0, n: int = 401) -> np.ndarray:
    return np.stack([np.linspace(0.0, length_m, n), np.zeros(n)], 1)


def straight_arc_straight(radius_m: float) -> tuple[np.ndarray, float, float]:
    """(N, 2) 10 m straight, a 90-degree left arc of ``radius_m``, 10 m straight; arc s range."""
    a = np.stack([np.linspace(0.0, 10.0, 201), np.zeros(201)], 1)
    th = np.linspace(-np.pi / 2, 0.0, 200)[1:]
    arc = np.stack([10.0 + radius_m * np.cos(th), radius_m + radius_m * np.sin(th)], 1)
    b = np.stack([np.full(200, 10.0 + radius_m), radius_m + np.linspace(0.0, 10.0, 201)[1:]], 1)
    return np.vstack([a, arc, b]), 10.0, 10.0 + np.pi / 2 * radius_m


def test_straight_line_cruise_and_ramps():
    c = SpeedConfig()
    sched = SpeedSchedule(line(), c)
    assert sched.v_mps[0] == pytest.approx(c.start_speed_mps, abs=1e-9)
    assert sched.v_mps[-1] == pytest.approx(c.crawl_speed_mps, abs=1e-9)
    assert sched.at(10.0) == pytest.approx(c.cruise_speed_mps, abs=1e-9)
    s = sched.s_m
    start, end = s < c.start_ramp_m, s > s[-1] - c.end_ramp_m
    assert np.all(np.diff(sched.v_mps[start]) >= -1e-12)  # speeds up over the start ramp
    assert np.all(np.diff(sched.v_mps[end]) <= 1e-12)  # slows over the end ramp
    assert sched.at(s[-1] - 0.2) < 0.2  # a crawl in the last 0.2 m
    assert np.all(sched.v_mps >= c.min_speed_mps - 1e-12)
    assert np.all(sched.v_mps <= c.cruise_speed_mps + 1e-12)


def test_slows_in_a_tight_curve_and_before_it():
    c = SpeedConfig()
    path, s_in, s_out = straight_arc_straight(radius_m=1.0)
    sched = SpeedSchedule(path, c)
    mid = 0.5 * (s_in + s_out)
    limit = c.omega_fraction * c.max_omega_radps / 1.0  # 0.4 m/s at kappa = 1 / m
    assert sched.at(mid) <= limit + 1e-6
    assert sched.at(s_in) <= limit + 0.02  # the limit holds from the start of the curve
    assert sched.at(mid) >= c.min_speed_mps
    assert sched.at(5.0) == pytest.approx(c.cruise_speed_mps, abs=1e-9)
    # Deceleration-limited: already slower half a metre before the arc.
    assert sched.at(s_in - 0.5) < c.cruise_speed_mps - 0.1
    # A gentle 10 m radius curve needs no slowdown (0.8 * 0.5 * 10 = 4 m/s, sqrt(5) m/s).
    gentle, g_in, g_out = straight_arc_straight(radius_m=10.0)
    assert SpeedSchedule(gentle, c).at(0.5 * (g_in + g_out)) == pytest.approx(1.0, abs=1e-9)


def test_acceleration_limits_hold_on_the_grid():
    c = SpeedConfig()
    path, _, _ = straight_arc_straight(radius_m=1.5)
    sched = SpeedSchedule(path, c)
    s = np.arange(0.0, sched.length_m, 0.05)
    v = sched.at(s)
    dv2_ds = np.diff(v * v) / np.diff(s)
    assert np.all(dv2_ds <= 2 * c.max_accel_mps2 + 0.05)
    assert np.all(dv2_ds >= -2 * c.max_decel_mps2 - 0.05)


def test_input_forms_agree_and_at_clamps():
    xy = straight_arc_straight(2.0)[0]
    yaw = np.zeros(len(xy))
    T = np.tile(np.eye(4), (len(xy), 1, 1))
    T[:, :2, 3] = xy
    v2 = speed_schedule(xy)
    np.testing.assert_allclose(speed_schedule(np.column_stack([xy, yaw])), v2, atol=1e-12)
    np.testing.assert_allclose(speed_schedule(T), v2, atol=1e-12)
    sched = SpeedSchedule(xy)
    np.testing.assert_allclose(sched.at(sched.s_m), sched.v_mps, atol=1e-12)
    assert sched.at(-5.0) == sched.at(0.0)
    assert sched.at(1e6) == sched.at(sched.length_m)
    assert isinstance(sched.at(1.0), float) and sched.at(np.array([1.0, 2.0])).shape == (2,)


def test_bad_paths_and_configs_raise_typed_errors():
    with pytest.raises(InputError):
        SpeedSchedule(np.array([[0.0, 0.0]]))
    with pytest.raises(InputError):
        SpeedSchedule(np.array([[0.0, 0.0], [np.nan, 1.0]]))
    with pytest.raises(InputError):
        SpeedSchedule(np.zeros((5, 4)))
    with pytest.raises(InputError):
        SpeedSchedule(np.zeros((3, 2)))  # zero length
    for bad in (
        dict(cruise_speed_mps=0.0),
        dict(min_speed_mps=-0.1),
        dict(crawl_speed_mps=2.0),
        dict(omega_fraction=1.5),
        dict(end_ramp_m=-1.0),
    ):
        with pytest.raises(ConfigError):
            SpeedConfig(**bad)
