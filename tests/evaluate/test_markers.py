"""Marker error (repeat offset - teach offset) per marking and pooled."""

import numpy as np
import pytest

from virtr.core.errors import InputError
from virtr.evaluate.markers import marker_error


def test_marker_error_hand_computed():
    teach = [1.00, 0.80, 1.20]
    measured = [[1.10, 0.75, 1.20], [0.95, np.nan, 1.40]]
    r = marker_error(teach, measured, marker_ids=[11, 12, 13], repeat_names=["r1", "r2"])
    np.testing.assert_allclose(r.error_m[0], [0.10, -0.05, 0.0], atol=1e-12)
    np.testing.assert_allclose(r.error_m[1, [0, 2]], [-0.05, 0.20], atol=1e-12)
    assert np.isnan(r.error_m[1, 1])
    # pooled: 0.10 -0.05 0 -0.05 0.20 -> sse = .01 + .0025 + 0 + .0025 + .04 = .055
    assert r.stats.count == 5
    assert r.stats.sse == pytest.approx(0.055, abs=1e-12)
    assert r.stats.rmse == pytest.approx(np.sqrt(0.011), abs=1e-12)
    assert r.stats.mean == pytest.approx(0.04, abs=1e-12)
    assert r.stats.max_abs == pytest.approx(0.20, abs=1e-12)
    m0, m1, m2 = r.per_marker
    assert m0.count == 2 and m0.mean == pytest.approx(0.025, abs=1e-12)
    assert m1.count == 1 and m1.max_abs == pytest.approx(0.05, abs=1e-12)
    assert m2.rmse == pytest.approx(np.sqrt(0.02), abs=1e-12)
    assert r.per_repeat[1].count == 2
    assert r.marker_ids == ("11", "12", "13") and r.repeat_names == ("r1", "r2")
    np.testing.assert_allclose(np.sort(r.errors_m()), [-0.05, -0.05, 0.0, 0.1, 0.2], atol=1e-12)


def test_marker_not_measured_by_anyone_has_no_stats():
    r = marker_error([0.5, 0.5], [[0.6, np.nan], [0.4, np.nan]])
    assert r.per_marker[1] is None and r.per_marker[0].count == 2
    single = marker_error([0.5, 0.5], [0.6, 0.7])  # one repeat as a 1-D array
    assert single.error_m.shape == (1, 2)


@pytest.mark.parametrize(
    ("teach", "measured", "kw"),
    [
        ([0.5, 0.5], [[0.6, 0.6, 0.6]], {}),
        ([0.5, np.nan], [[0.6, 0.6]], {}),
        ([0.5, 0.5], [[np.nan, np.nan]], {}),
        ([0.5, 0.5], [[np.inf, 0.5]], {}),
        ([0.5, 0.5], [[0.6, 0.6]], {"marker_ids": ["a", "a"]}),
        ([0.5, 0.5], [[0.6, 0.6]], {"repeat_names": ["a", "b"]}),
    ],
)
def test_marker_error_refuses_bad_input(teach, measured, kw):
    with pytest.raises(InputError):
        marker_error(teach, measured, **kw)
