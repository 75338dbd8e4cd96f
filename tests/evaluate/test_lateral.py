"""Lateral path-tracking error and repeat-to-repeat deviation on known shapes."""

import numpy as np
import pytest
from evaluate_synth import circle_loop, poses_from_xy, straight

from virtr.core import path as P
from virtr.core.errors import ConfigError, InputError
from virtr.evaluate.lateral import LateralConfig, lateral_error, repeat_deviation


def test_known_left_offset_is_plus_0p2():
    teach = straight(20.0, 201)
    repeat = teach[5:-5] + [0.0, 0.2]
    r = lateral_error(teach, repeat)
    np.testing.assert_allclose(r.lateral_m, 0.2, atol=1e-9)
    np.testing.assert_allclose(r.arc_length_m, repeat[:, 0], atol=1e-9)
    assert r.stats.rmse == pytest.approx(0.2, abs=1e-9)
    assert r.stats.count == len(repeat) and r.num_before_start == r.num_after_end == 0
    right = lateral_error(teach, teach + [0.0, -0.3])
    np.testing.assert_allclose(right.lateral_m, -0.3, atol=1e-9)


def test_accepts_poses_and_3d_points():
    teach = straight(10.0, 101)
    r_pose = lateral_error(poses_from_xy(teach), poses_from_xy(teach[10:90] + [0.0, 0.2]))
    xyz = np.column_stack([teach[10:90] + [0.0, 0.2], np.full(80, 3.0)])
    r_xyz = lateral_error(np.column_stack([teach, np.zeros(101)]), xyz)
    np.testing.assert_allclose(r_pose.lateral_m, 0.2, atol=1e-9)
    np.testing.assert_allclose(r_xyz.lateral_m, r_pose.lateral_m, atol=1e-12)


def test_samples_beyond_the_ends_are_excluded():
    teach = straight(10.0, 11)
    repeat = np.column_stack([np.linspace(-2.0, 12.0, 141), np.full(141, 0.1)])
    r = lateral_error(teach, repeat)
    assert r.num_before_start == 20 and r.num_after_end == 20
    assert np.all((r.position_m[:, 0] >= 0.0) & (r.position_m[:, 0] <= 10.0))
    np.testing.assert_allclose(r.lateral_m, 0.1, atol=1e-9)
    kept = lateral_error(teach, repeat, LateralConfig(exclude_beyond_ends=False))
    assert kept.stats.count == 141 and kept.stats.max_abs > 1.9


def test_loop_whose_start_and_end_coincide():
    """A 20 m circle driven counter-clockwise, with a known offset that differs at the start
    (+0.1 m left) and at the end (-0.1 m right): samples at the shared start/end point must go
    to the start early in the run and to the end late in it, never swapped."""
    teach = circle_loop(20.0, 2001)
    t = np.linspace(0.0, 2.0 * np.pi, 3000)
    offset = 0.1 * np.cos(t / 2.0)  # +0.1 at the start, -0.1 at the end, 0 half way
    radius = 20.0 - offset  # left of counter-clockwise travel is towards the centre
    repeat = np.column_stack([radius * np.cos(t), radius * np.sin(t)])
    r = lateral_error(teach, repeat)
    # Only the very first / last sample may fall just beyond an end chord's perpendicular.
    assert r.stats.count >= 2998 and r.num_before_start + r.num_after_end == 3000 - r.stats.count
    assert set(range(1, 2999)) <= set(r.sample_index.tolist())
    np.testing.assert_allclose(r.lateral_m, offset[r.sample_index], atol=3e-5)  # sagitta 2.5e-5
    L = P.arc_length(teach)
    assert r.arc_length_m[0] < 0.05 and r.arc_length_m[-1] > L - 0.05  # samples 4.2 cm apart
    assert np.all(np.diff(r.arc_length_m) > 0)  # progress is monotone
    assert r.teach_length_m == pytest.approx(L, abs=1e-9)
    assert r.driven_length_m == pytest.approx(P.arc_length(repeat), abs=1e-9)


def test_loop_whose_end_runs_past_its_start_close_beside_it():
    """A spiral loop: the last 2 m run 0.3 m outside the first 2 m. A repeat 0.2 m left
    (inside) of it is, at the end, nearer to the START of the path (0.1 m) than to the end
    (0.2 m): plain nearest-point association gets the end wrong, progress-monotone does not."""
    th = np.linspace(0.0, 2.0 * np.pi + 0.1, 3001)
    radius = 20.0 + 0.3 * th / (2.0 * np.pi)
    teach = np.column_stack([radius * np.cos(th), radius * np.sin(th)])
    h = P.headings_rad(teach)
    repeat = teach + 0.2 * np.column_stack([-np.sin(h), np.cos(h)])  # 0.2 m to the left
    r = lateral_error(teach, repeat[1:-1])
    np.testing.assert_allclose(r.lateral_m, 0.2, atol=2e-3)
    assert np.all(np.diff(r.arc_length_m) > 0)
    naive = LateralConfig(start_window_m=None, ahead_window_m=1e9, behind_window_m=1e9)
    wrong = lateral_error(teach, repeat[1:-1], naive)
    assert np.abs(wrong.lateral_m - 0.2).max() > 0.2  # the end samples snapped to the start


def test_loop_overshooting_its_end_is_cut_at_the_end():
    teach = circle_loop(10.0, 1001)
    t = np.linspace(0.0, 2.0 * np.pi + 0.3, 1000)  # 3 m past the end, over the start again
    repeat = np.column_stack([10.2 * np.cos(t), 10.2 * np.sin(t)])
    r = lateral_error(teach, repeat)
    assert r.num_after_end > 0
    assert r.arc_length_m.max() <= P.arc_length(teach) + 1e-9
    np.testing.assert_allclose(r.lateral_m, -0.2, atol=1e-4)
    # Plain nearest-point association would have sent the overshoot to the start.
    assert np.all(np.diff(r.arc_length_m) >= -1e-9)


def test_figure_eight_crossing_keeps_progress():
    """At the crossing of a figure eight both branches are equally near; the window keeps
    each sample on its own branch."""
    t = np.linspace(0.0, 2.0 * np.pi, 4001)
    teach = np.column_stack([10.0 * np.sin(t), 5.0 * np.sin(2.0 * t)])
    repeat = teach[::3] + [0.0, 0.0]
    r = lateral_error(teach, repeat)
    np.testing.assert_allclose(r.lateral_m, 0.0, atol=1e-9)
    np.testing.assert_allclose(r.arc_length_m, P.cumulative_arc_length(teach)[::3], atol=1e-6)


def test_relock_after_a_data_gap_and_off_path_samples():
    teach = straight(100.0, 1001)
    repeat = np.concatenate([teach[:100], teach[700:]]) + [0.0, 0.05]  # a 60 m gap
    r = lateral_error(teach, repeat)
    np.testing.assert_allclose(r.lateral_m, 0.05, atol=1e-9)
    np.testing.assert_allclose(r.arc_length_m, repeat[:, 0], atol=1e-9)
    wild = repeat.copy()
    wild[50] = [5.0, 30.0]
    r2 = lateral_error(teach, wild, LateralConfig(max_distance_m=1.0))
    assert r2.num_off_path == 1 and 50 not in r2.sample_index
    np.testing.assert_allclose(r2.lateral_m, 0.05, atol=1e-9)


def test_bad_inputs():
    teach = straight()
    with pytest.raises(InputError):
        lateral_error(teach[:1], teach)
    with pytest.raises(InputError):
        lateral_error(teach, np.zeros((3, 5)))
    with pytest.raises(InputError, match="no repeat sample"):
        lateral_error(teach, np.array([[-5.0, 0.0], [-4.0, 0.0]]))
    with pytest.raises(ConfigError):
        LateralConfig(ahead_window_m=-1.0)


def test_repeat_deviation_of_two_offset_repeats(rng):
    teach = circle_loop(15.0, 1501)
    t = np.linspace(0.0, 2.0 * np.pi, 2000)
    la = 0.05 * np.sin(3 * t) + rng.normal(0.0, 0.005, len(t))
    lb = -0.1 + 0.0 * t
    mk = lambda lat: np.column_stack([(15.0 - lat) * np.cos(t), (15.0 - lat) * np.sin(t)])  # noqa: E731
    a = lateral_error(teach, mk(la), route="loop", name="a")
    b = lateral_error(teach, mk(lb), route="loop", name="b")
    d = repeat_deviation(a, b, spacing_m=0.25)
    s_true = t * 15.0
    np.testing.assert_allclose(d.lateral_b_m, -0.1, atol=5e-5)  # polygon sagitta 3.3e-5 m
    np.testing.assert_allclose(
        d.deviation_m, -0.1 - np.interp(d.arc_length_m, s_true, la), atol=2e-3
    )
    assert d.stats.mean == pytest.approx(-0.1 - la.mean(), abs=2e-3)
    assert np.allclose(np.diff(d.arc_length_m), 0.25)
    assert (d.route, d.name_a, d.name_b) == ("loop", "a", "b")


def test_repeat_deviation_skips_gaps_and_refuses_mixed_routes():
    teach = straight(50.0, 501)
    a = lateral_error(teach, teach + [0.0, 0.1], route="r1")
    b_xy = np.concatenate([teach[:200], teach[300:]]) + [0.0, -0.1]  # 10 m hole
    b = lateral_error(teach, b_xy, route="r1")
    d = repeat_deviation(a, b, spacing_m=0.5, max_gap_m=1.0)
    assert not np.any((d.arc_length_m > 20.5) & (d.arc_length_m < 29.5))
    np.testing.assert_allclose(d.deviation_m, -0.2, atol=1e-9)
    other = lateral_error(teach, teach, route="r2")
    with pytest.raises(InputError, match="different routes"):
        repeat_deviation(a, other)
    moved = lateral_error(teach + [1.0, 0.0], teach, route="r1")
    with pytest.raises(InputError, match="different teach paths"):
        repeat_deviation(a, moved)
