"""Tests of planar path geometry with known shapes."""

import numpy as np
import pytest

from virtr.core import path as P
from virtr.core.errors import InputError


def circle(radius: float, n: int = 2001, ccw: bool = True) -> np.ndarray:
    t = np.linspace(0, 2 * np.pi, n)
    if not ccw:
        t = -t
    return np.stack([radius * np.cos(t), radius * np.sin(t)], axis=1)


def test_arc_length_of_known_shapes():
    assert P.arc_length(np.array([[0, 0], [3, 4]])) == pytest.approx(5.0, abs=1e-12)
    assert P.arc_length(circle(10.0)) == pytest.approx(2 * np.pi * 10.0, rel=1e-5)
    s = P.cumulative_arc_length(np.array([[0, 0, 0], [1, 0, 0], [1, 0, 2]]))
    np.testing.assert_allclose(s, [0, 1, 3])


def test_resample_spacing_and_endpoints():
    line = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 5.0]])
    r = P.resample(line, 0.3)
    np.testing.assert_allclose(r[0], line[0])
    np.testing.assert_allclose(r[-1], line[-1])
    gaps = np.diff(P.cumulative_arc_length(r))
    # Every gap is 0.3 m along the path; a gap that cuts the corner is shorter in 2-D.
    assert np.all(gaps <= 0.3 + 1e-9)
    assert np.sum(np.abs(gaps - 0.3) > 1e-9) <= 2
    with pytest.raises(InputError):
        P.resample(line, 0.0)


def test_lateral_distance_sign_on_straight_line():
    line = np.array([[0.0, 0.0], [10.0, 0.0]])
    q = np.array([[5.0, 2.0], [5.0, -1.5], [5.0, 0.0]])
    np.testing.assert_allclose(P.signed_lateral_distance(line, q), [2.0, -1.5, 0.0], atol=1e-12)
    # Reversing travel flips the sign (REP-103: + is left of travel).
    np.testing.assert_allclose(P.signed_lateral_distance(line[::-1], q), [-2.0, 1.5, 0.0])


@pytest.mark.parametrize("ccw, inside_sign", [(True, 1.0), (False, -1.0)])
def test_lateral_distance_on_circle(ccw, inside_sign):
    c = circle(10.0, ccw=ccw)
    rng = np.random.default_rng(0)
    ang = rng.uniform(0, 2 * np.pi, 100)
    r = rng.uniform(7.0, 13.0, 100)
    q = np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1)
    lat = P.signed_lateral_distance(c, q)
    # Counter-clockwise travel has the centre on the left.
    np.testing.assert_allclose(lat, inside_sign * (10.0 - r), atol=2e-4)


def test_closest_point_and_arc_length():
    L = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0]])
    cp = P.closest_points(L, np.array([[2.0, 1.0], [5.0, 3.0], [-1.0, 0.5]]))
    np.testing.assert_allclose(cp.point_m, [[2, 0], [4, 3], [0, 0]], atol=1e-12)
    np.testing.assert_allclose(cp.arc_length_m, [2.0, 7.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(cp.lateral_m, [1.0, -1.0, np.sqrt(1.25)], atol=1e-12)
    np.testing.assert_array_equal(cp.segment, [0, 1, 0])


def test_duplicate_points_are_ignored():
    L = np.array([[0.0, 0.0], [0.0, 0.0], [10.0, 0.0], [10.0, 0.0]])
    np.testing.assert_allclose(P.signed_lateral_distance(L, [[3.0, 1.0]]), [1.0])
    assert len(P.resample(L, 1.0)) == 11


def test_headings_and_curvature():
    c = circle(5.0, n=721)
    k = P.curvature_per_m(c)
    np.testing.assert_allclose(k[1:-1], 0.2, rtol=1e-3)
    h = P.headings_rad(np.array([[0, 0], [1, 1], [1, 2]]))
    np.testing.assert_allclose(h, [np.pi / 4, np.pi / 2, np.pi / 2])


@pytest.mark.parametrize(
    "bad", [np.zeros((1, 2)), np.zeros((3, 4)), np.array([[0, 0], [np.nan, 1.0]])]
)
def test_bad_paths_rejected(bad):
    with pytest.raises(InputError):
        P.arc_length(bad)


def test_zero_length_path_rejected():
    with pytest.raises(InputError, match="zero length"):
        P.closest_points(np.zeros((3, 2)), np.array([[1.0, 1.0]]))
