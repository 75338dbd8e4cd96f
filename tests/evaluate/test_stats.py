"""Stats against hand-computed values."""

import numpy as np
import pytest

from virtr.core.errors import DataError, InputError
from virtr.evaluate.stats import EVO_STATISTICS, Stats, compute_stats


def test_stats_hand_computed():
    e = [0.1, -0.3, 0.2, 0.4]
    s = compute_stats(e)
    assert s.count == 4
    # sum e^2 = 0.01 + 0.09 + 0.04 + 0.16 = 0.30
    assert s.sse == pytest.approx(0.30, abs=1e-15)
    assert s.rmse == pytest.approx(np.sqrt(0.30 / 4), abs=1e-15)
    assert s.mean == pytest.approx(0.1, abs=1e-15)
    # population std: deviations 0, -0.4, 0.1, 0.3 -> var = (0 + .16 + .01 + .09) / 4 = 0.065
    assert s.std == pytest.approx(np.sqrt(0.065), abs=1e-15)
    assert s.median == pytest.approx(0.15, abs=1e-15)
    assert (s.min, s.max, s.max_abs) == (
        pytest.approx(-0.3),
        pytest.approx(0.4),
        pytest.approx(0.4),
    )
    # |e| sorted = 0.1 0.2 0.3 0.4: p50 = 0.25; p90 at rank 2.7 -> 0.3 + 0.7 * 0.1 = 0.37
    assert s.p50_abs == pytest.approx(0.25, abs=1e-15)
    assert s.p90_abs == pytest.approx(0.37, abs=1e-15)
    assert s.p95_abs == pytest.approx(0.385, abs=1e-15)
    assert s.p99_abs == pytest.approx(0.397, abs=1e-15)


def test_stats_single_value_and_scaling():
    s = compute_stats(np.array([-0.05]))
    assert s.count == 1 and s.std == 0.0 and s.rmse == pytest.approx(0.05)
    cm = s.scaled(100.0)
    assert cm.rmse == pytest.approx(5.0, abs=1e-12)
    assert cm.min == pytest.approx(-5.0, abs=1e-12)
    assert cm.sse == pytest.approx(25.0, abs=1e-10)
    assert cm.count == 1
    with pytest.raises(InputError):
        s.scaled(0.0)


def test_stats_round_trip_and_evo_names():
    s = compute_stats([1.0, 2.0, 4.0])
    assert Stats.from_dict(s.to_dict()) == s
    assert tuple(s.evo()) == EVO_STATISTICS
    with pytest.raises(DataError):
        Stats.from_dict({"count": 3})


@pytest.mark.parametrize("bad", [[], [np.nan, 1.0], [[1.0, 2.0]], [np.inf]])
def test_stats_refuses_bad_series(bad):
    with pytest.raises(InputError):
        compute_stats(np.array(bad, dtype=float))
