"""Tests of the safety supervisor: each stop cause, latching, and tolerated short losses."""

import numpy as np
import pytest

from virtr.control.supervisor import SafetySupervisor, SupervisorConfig
from virtr.core.errors import ConfigError, InputError

TICK = 0.1


def run(sup, states, lateral=0.0, solver_ok=True, t0=0.0, odom=None):
    """Feed one tick per state; return the decisions."""
    out = []
    for i, st in enumerate(states):
        lat = lateral[i] if np.ndim(lateral) else lateral
        ok = solver_ok[i] if np.ndim(solver_ok) else solver_ok
        od = None if odom is None else odom[i]
        out.append(sup.update(t0 + i * TICK, st, lat, ok, odometry_m=od))
    return out


def test_short_losses_do_not_stop():
    sup = SafetySupervisor()
    pattern = ["localized"] * 10 + ["lost"] * 6 + ["localized"] * 10  # 0.5 s lost
    decisions = run(sup, pattern * 5)
    assert not any(d.stop for d in decisions)
    assert decisions[-1].reason == "ok"


def test_lost_longer_than_limit_stops_latched():
    sup = SafetySupervisor()
    decisions = run(sup, ["localized"] * 5 + ["lost"] * 13 + ["localized"] * 20)
    first = next(i for i, d in enumerate(decisions) if d.stop)
    assert first == 5 + 11  # lost since t = 0.5 s; 1.1 s > 1.0 s at t = 1.6 s
    assert decisions[first].reason == "localization lost for 1.10 s > 1.0 s"
    assert all(d.stop and d.reason == decisions[first].reason for d in decisions[first:])
    assert sup.filter((1.0, 0.3)) == (0.0, 0.0)
    sup.reset()
    assert not sup.update(10.0, "localized", 0.0, True).stop
    assert sup.filter((1.0, 0.3)) == (1.0, 0.3)


def test_long_dead_reckoning_stops_by_time_and_distance():
    sup = SafetySupervisor()
    d = run(sup, ["dead_reckoning"] * 45 + ["localized"] + ["dead_reckoning"] * 45)
    assert not any(x.stop for x in d)  # 4.4 s each time, reset by one localized tick
    d = run(sup, ["dead_reckoning"] * 52, t0=20.0)
    assert d[-1].stop and "dead reckoning" in d[-1].reason and "> 5.0 s" in d[-1].reason
    # A lost spell inside dead reckoning counts towards the dead-reckoning limit too.
    sup = SafetySupervisor()
    d = run(sup, (["dead_reckoning"] * 8 + ["lost"] * 5) * 4)
    assert d[-1].stop and "dead reckoning" in d[-1].reason
    # Distance limit from odometry.
    sup = SafetySupervisor(SupervisorConfig(max_dead_reckoning_m=2.0))
    odom = np.arange(30) * 0.1  # 1 m/s
    d = run(sup, ["localized"] * 5 + ["dead_reckoning"] * 25, odom=odom)
    first = next(i for i, x in enumerate(d) if x.stop)
    assert first == 5 + 21 and "over 2.10 m > 2.0 m" in d[first].reason


def test_corridor_exit_stops():
    for lat in (0.51, -0.51):
        sup = SafetySupervisor()
        assert not sup.update(0.0, "localized", 0.49 * np.sign(lat), True).stop
        dec = sup.update(0.1, "localized", lat, True)
        assert dec.stop and "outside the corridor" in dec.reason and f"{lat:+.3f}" in dec.reason
        assert sup.update(0.2, "localized", 0.0, True).stop  # latched
    assert SafetySupervisor().update(0.0, "localized", float("nan"), True).stop


def test_solver_failures_stop_after_n_consecutive():
    sup = SafetySupervisor()  # default: the first failure stops
    dec = sup.update(0.0, "localized", 0.0, False)
    assert dec.stop and "MPC solve failed 1 time(s)" in dec.reason
    sup = SafetySupervisor(SupervisorConfig(max_consecutive_solver_failures=3))
    d = run(sup, ["localized"] * 6, solver_ok=[False, False, True, False, False, True])
    assert not any(x.stop for x in d)
    d = run(sup, ["localized"] * 3, solver_ok=[False] * 3, t0=1.0)
    assert [x.stop for x in d] == [False, False, True]


def test_filter_accepts_command_objects():
    class Cmd:
        v_mps, omega_radps = 0.8, -0.1

    sup = SafetySupervisor()
    assert sup.filter(Cmd()) == (0.8, -0.1)
    sup.update(0.0, "localized", 1.0, True)
    assert sup.filter(Cmd()) == (0.0, 0.0)


def test_bad_inputs_and_configs_raise_typed_errors():
    sup = SafetySupervisor()
    with pytest.raises(InputError):
        sup.update(0.0, "confused", 0.0, True)
    sup.update(1.0, "localized", 0.0, True)
    with pytest.raises(InputError):
        sup.update(0.5, "localized", 0.0, True)
    for bad in (
        dict(max_lost_s=0.0),
        dict(corridor_m=-1.0),
        dict(max_consecutive_solver_failures=0),
        dict(max_dead_reckoning_m=0.0),
    ):
        with pytest.raises(ConfigError):
            SupervisorConfig(**bad)
