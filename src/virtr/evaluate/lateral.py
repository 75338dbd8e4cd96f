"""Lateral path-tracking error of repeats against the teach path, and repeat-to-repeat spread.

Everything is planar, in the map frame's xy plane (REP-103: x forward, y left, z up): the
teach path is the polyline of its positions, the lateral error of a repeat sample is its
signed distance to that polyline, positive to the LEFT of the direction of travel
(:func:`virtr.core.path.closest_points`), and its arc length is that of its foot point along
the teach polyline (xy, metres, 0 at the teach start).

Association is progress-monotone, as a repeat follows the route from its start: the first
sample is searched near the start of the teach path, every later one in a window around the
previous sample's arc length (``behind_window_m`` back, ``ahead_window_m`` ahead), widened to
the whole path ahead when nothing in the window is within ``relock_distance_m`` (a data gap).
A loop whose end lies on its start is therefore split correctly: early samples go to the
start, late ones to the end. Samples before the start or past the end (their foot is an end
point and they lie beyond it) are excluded, as their distance is not a lateral one.

Example:
    >>> import numpy as np
    >>> teach = np.column_stack([np.linspace(0.0, 10.0, 11), np.zeros(11)])
    >>> repeat = np.column_stack([np.linspace(-1.0, 11.0, 25), np.full(25, 0.2)])
    >>> r = lateral_error(teach, repeat)
    >>> r.num_before_start, r.num_after_end, round(r.stats.rmse, 9), round(r.stats.mean, 9)
    (2, 2, 0.2, 0.2)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from virtr.core import path as P
from virtr.core.config import config_to_dict
from virtr.core.errors import ConfigError, InputError
from virtr.evaluate.result import Result
from virtr.evaluate.stats import Stats, compute_stats


class NoOverlapError(InputError):
    """Two repeats share no stretch of the route to compare (e.g. one stopped early)."""


class NoSampleBesideError(InputError):
    """No sample of a repeat lies beside the teach path (e.g. it stopped before the start)."""


@dataclass(frozen=True)
class LateralConfig:
    """How repeat samples are associated with the teach path.

    Example:
        >>> LateralConfig(max_distance_m=1.0).ahead_window_m
        5.0
    """

    start_window_m: float | None = 10.0
    """The first repeat sample is searched within this arc length of the teach start, metres
    (a repeat starts where the teach did); None searches the whole path."""
    ahead_window_m: float = 5.0
    """Later samples are searched up to this far ahead of the previous sample's arc length,
    metres (more than the robot drives between two samples)."""
    behind_window_m: float = 2.0
    """... and this far behind it, metres (the robot may stop, jitter or back up a little)."""
    relock_distance_m: float = 2.0
    """When the closest point in the window is farther than this, metres, the sample is
    searched again over the whole path ahead of the window's start (recovers after a gap)."""
    exclude_beyond_ends: bool = True
    """Drop samples before the teach start or past its end (their distance is not lateral)."""
    max_distance_m: float | None = None
    """Drop samples farther than this from the path, metres (counted as off path); None keeps
    all. Off-path samples do not move the association window."""

    def __post_init__(self) -> None:
        for name in ("ahead_window_m", "behind_window_m", "relock_distance_m"):
            if not getattr(self, name) >= 0:
                raise ConfigError(f"LateralConfig.{name} must be >= 0, got {getattr(self, name)}")
        for name in ("start_window_m", "max_distance_m"):
            v = getattr(self, name)
            if v is not None and not v > 0:
                raise ConfigError(f"LateralConfig.{name} must be > 0 or None, got {v}")


@dataclass(frozen=True, eq=False)
class LateralErrorResult(Result):
    """Signed lateral error of one repeat against the teach path (map frame, xy).

    Attributes:
        lateral_m: (M,) signed lateral error of the kept samples, + left of travel, metres.
        arc_length_m: (M,) arc length of each kept sample's foot along the teach path, metres.
        sample_index: (M,) int64 index of each kept sample in the repeat given.
        position_m: (M, 2) xy of the kept samples, map frame, metres.
        teach_xy_m: (N, 2) the teach polyline used (consecutive duplicates removed), metres.
        teach_length_m: length of the teach polyline (xy), metres.
        driven_length_m: length of the repeat polyline over all samples (xy), metres.
        num_samples: number of repeat samples given (K).
        num_before_start: samples excluded before the teach start.
        num_after_end: samples excluded past the teach end.
        num_off_path: samples excluded by ``max_distance_m``.
        stats: statistics of ``lateral_m`` (metres).
        config: the :class:`LateralConfig` used, as a dict.
        route: route name, if known.
        name: label of the repeat (run id).

    Example:
        >>> import numpy as np
        >>> teach = np.column_stack([np.linspace(0.0, 10.0, 11), np.zeros(11)])
        >>> r = lateral_error(teach, teach[1:-1] + [0.0, -0.1], route="line", name="run1")
        >>> np.round(r.lateral_m, 9).tolist()[:3], r.route, round(r.stats.max_abs, 9)
        ([-0.1, -0.1, -0.1], 'line', 0.1)
    """

    lateral_m: np.ndarray
    arc_length_m: np.ndarray
    sample_index: np.ndarray
    position_m: np.ndarray
    teach_xy_m: np.ndarray
    teach_length_m: float
    driven_length_m: float
    num_samples: int
    num_before_start: int
    num_after_end: int
    num_off_path: int
    stats: Stats
    config: dict[str, Any] = field(default_factory=dict)
    route: str = ""
    name: str = ""

    def errors_m(self) -> np.ndarray:
        """(M,) signed lateral errors, metres."""
        return self.lateral_m


def _xy(a: np.ndarray, what: str) -> np.ndarray:
    """(K, 2) xy of (K, 4, 4) poses or (K, 2|3) points."""
    a = np.asarray(a, dtype=np.float64)
    if a.ndim == 3 and a.shape[1:] == (4, 4):
        xy = a[:, :2, 3]
    elif a.ndim == 2 and a.shape[1] in (2, 3):
        xy = a[:, :2]
    else:
        raise InputError(f"{what} must be (K, 4, 4) poses or (K, 2|3) points, got {a.shape}")
    if not np.all(np.isfinite(xy)):
        raise InputError(f"{what} contains NaN or inf; drop those samples first")
    return np.ascontiguousarray(xy)


def teach_polyline(teach: np.ndarray) -> np.ndarray:
    """(N, 2) xy of a teach path ((N, 4, 4) or (N, 2|3)) without consecutive duplicates.

    Raises:
        InputError: a bad shape, NaN, or fewer than 2 distinct points.
    """
    xy = _xy(teach, "teach path")
    keep = np.concatenate([[True], np.linalg.norm(np.diff(xy, axis=0), axis=1) > 1e-9])
    xy = xy[keep]
    if len(xy) < 2:
        raise InputError("the teach path has fewer than 2 distinct points; give the taught path")
    return xy


def _nearest(
    xy: np.ndarray, s: np.ndarray, lo: int, hi: int, q: np.ndarray
) -> tuple[np.ndarray, ...]:
    """(segment, arc length, lateral, distance, unclamped segment fraction), each (B,), of the
    (B, 2) points q on the sub-polyline ``xy[lo : hi + 1]``; segments and arc lengths refer to
    the whole path."""
    cp = P.closest_points(xy[lo : hi + 1], q)
    i = lo + cp.segment
    d = xy[i + 1] - xy[i]
    t_raw = np.einsum("ij,ij->i", q - xy[i], d) / np.einsum("ij,ij->i", d, d)
    return i, s[lo] + cp.arc_length_m, cp.lateral_m, cp.distance_m, t_raw


_BLOCK = 64  # samples associated together in one window (bounded by ahead_window_m of travel)


def lateral_error(
    teach: np.ndarray,
    repeat: np.ndarray,
    config: LateralConfig | None = None,
    route: str = "",
    name: str = "",
) -> LateralErrorResult:
    """Signed lateral error of repeat samples against a teach path (see the module docstring).

    Samples are associated in blocks of consecutive samples whose travel is at most
    ``ahead_window_m``; a block's window reaches ``behind_window_m`` behind the previous
    block's last sample and ``ahead_window_m`` plus the block's travel ahead of it.

    Args:
        teach: (N, 4, 4) teach poses ``T_map_base`` or (N, 2|3) positions, map frame, metres.
        repeat: (K, 4, 4) repeat poses or (K, 2|3) positions in the same frame, in time order.
        config: association options (:class:`LateralConfig`).
        route, name: labels kept in the result.

    Raises:
        InputError: bad shapes or NaN, or no sample left after the exclusions.
    """
    cfg = config or LateralConfig()
    xy = teach_polyline(teach)
    q = _xy(repeat, "repeat")
    if len(q) == 0:
        raise InputError("the repeat has no samples")
    s = P.cumulative_arc_length(xy)
    end = len(xy) - 1
    driven = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
    seg, arc, lat, dist, t_raw = (np.zeros(len(q), dtype=np.int64), *np.zeros((4, len(q))))
    off = np.zeros(len(q), bool)
    s_prev: float | None = None
    k0 = 0
    while k0 < len(q):
        if s_prev is None:  # the first sample alone, near the start of the route
            k1 = k0 + 1
            w = s[-1] if cfg.start_window_m is None else cfg.start_window_m
            lo, hi = 0, int(np.searchsorted(s, w, side="left"))
        else:
            reach = int(np.searchsorted(driven, driven[k0] + cfg.ahead_window_m, side="right"))
            k1 = min(k0 + _BLOCK, max(reach, k0 + 1), len(q))
            travel = driven[k1 - 1] - driven[k0]
            lo = int(np.searchsorted(s, s_prev - cfg.behind_window_m, side="right")) - 1
            hi = int(np.searchsorted(s, s_prev + cfg.ahead_window_m + travel, side="left"))
        lo = min(max(lo, 0), end - 1)
        hi = min(max(hi, lo + 1), end)
        blk = slice(k0, k1)
        found = _nearest(xy, s, lo, hi, q[blk])
        for arr, v in zip((seg, arc, lat, dist, t_raw), found, strict=True):
            arr[blk] = v
        far = k0 + np.flatnonzero(dist[blk] > cfg.relock_distance_m)
        if len(far) and hi < end:  # lost in the window (a gap): search all the path ahead
            wide = _nearest(xy, s, lo, end, q[far])
            mask = wide[3] < dist[far]
            for arr, v in zip((seg, arc, lat, dist, t_raw), wide, strict=True):
                arr[far[mask]] = v[mask]
        if cfg.max_distance_m is not None:
            off[blk] = dist[blk] > cfg.max_distance_m
        on = k0 + np.flatnonzero(~off[blk])
        if len(on):
            s_prev = float(arc[on[-1]])
        k0 = k1
    before = ~off & (seg == 0) & (t_raw < 0.0)
    after = ~off & (seg == end - 1) & (t_raw > 1.0)
    keep = ~off
    if cfg.exclude_beyond_ends:
        keep &= ~before & ~after
    idx = np.flatnonzero(keep)
    if len(idx) == 0:
        raise NoSampleBesideError(
            f"no repeat sample lies beside the teach path ({int(before.sum())} before its "
            f"start, {int(after.sum())} past its end, {int(off.sum())} off path); check that "
            "both are in the same map frame and that the repeat follows this route"
        )
    return LateralErrorResult(
        lateral_m=lat[idx],
        arc_length_m=arc[idx],
        sample_index=idx.astype(np.int64),
        position_m=q[idx],
        teach_xy_m=xy,
        teach_length_m=float(s[-1]),
        driven_length_m=float(driven[-1]),
        num_samples=len(q),
        num_before_start=int(before.sum()) if cfg.exclude_beyond_ends else 0,
        num_after_end=int(after.sum()) if cfg.exclude_beyond_ends else 0,
        num_off_path=int(off.sum()),
        stats=compute_stats(lat[idx], "lateral error"),
        config=config_to_dict(cfg),
        route=route,
        name=name,
    )


@dataclass(frozen=True, eq=False)
class RepeatDeviationResult(Result):
    """Lateral distance between two repeats of one route, along the teach path.

    Attributes:
        arc_length_m: (G,) teach arc lengths of the common grid, metres.
        deviation_m: (G,) ``lateral_b - lateral_a``: how far repeat b ran to the left (+) of
            repeat a at each arc length, metres.
        lateral_a_m: (G,) repeat a's signed lateral error resampled on the grid, metres.
        lateral_b_m: (G,) repeat b's, metres.
        stats: statistics of ``deviation_m`` (metres).
        spacing_m: grid spacing, metres.
        route: route name.
        name_a, name_b: labels of the two repeats.

    Example:
        >>> import numpy as np
        >>> teach = np.column_stack([np.linspace(0.0, 10.0, 101), np.zeros(101)])
        >>> a = lateral_error(teach, teach + [0.0, 0.1])
        >>> b = lateral_error(teach, teach + [0.0, -0.05])
        >>> d = repeat_deviation(a, b, spacing_m=0.5)
        >>> len(d.arc_length_m), round(d.stats.mean, 9), round(d.stats.max_abs, 9)
        (21, -0.15, 0.15)
    """

    arc_length_m: np.ndarray
    deviation_m: np.ndarray
    lateral_a_m: np.ndarray
    lateral_b_m: np.ndarray
    stats: Stats
    spacing_m: float
    route: str = ""
    name_a: str = ""
    name_b: str = ""

    def errors_m(self) -> np.ndarray:
        """(G,) signed repeat-to-repeat deviations, metres."""
        return self.deviation_m


def _profile(r: LateralErrorResult) -> tuple[np.ndarray, np.ndarray]:
    """Strictly increasing arc lengths and the mean lateral error at each."""
    su, inv = np.unique(r.arc_length_m, return_inverse=True)
    lat = np.bincount(inv, weights=r.lateral_m) / np.bincount(inv)
    return su, lat


def _bracket_gap(su: np.ndarray, g: np.ndarray) -> np.ndarray:
    """(G,) distance between the samples on either side of each grid point (0 on a sample)."""
    if len(su) == 1:
        return np.zeros_like(g)
    j = np.clip(np.searchsorted(su, g, side="left"), 1, len(su) - 1)
    on_sample = np.isclose(su[j], g, atol=1e-9) | np.isclose(su[j - 1], g, atol=1e-9)
    return np.where(on_sample, 0.0, su[j] - su[j - 1])


def repeat_deviation(
    a: LateralErrorResult,
    b: LateralErrorResult,
    spacing_m: float = 0.1,
    max_gap_m: float = 1.0,
) -> RepeatDeviationResult:
    """Repeat-to-repeat lateral deviation of two lateral-error results of the same route.

    Both are resampled on a common teach-arc-length grid (``spacing_m`` apart, over the
    stretch both cover; linear interpolation, duplicates averaged) and differenced. Grid
    points where either repeat has no samples within ``max_gap_m`` (a data gap, or a
    stretch excluded) are left out.

    Raises:
        InputError: the results come from different routes or teach paths, or a bad spacing.
        NoOverlapError: the repeats share no stretch of the route (e.g. one stopped early).
    """
    if not spacing_m > 0 or not max_gap_m > 0:
        raise InputError(f"spacing_m and max_gap_m must be > 0, got {spacing_m}, {max_gap_m}")
    if a.route and b.route and a.route != b.route:
        raise InputError(
            f"repeats of different routes ({a.route!r} vs {b.route!r}) cannot be compared; "
            "give two repeats of one route"
        )
    same = a.teach_xy_m.shape == b.teach_xy_m.shape and np.allclose(
        a.teach_xy_m, b.teach_xy_m, atol=1e-9
    )
    if not same:
        raise InputError(
            "the two results were computed against different teach paths; compute both "
            "against the same teach path"
        )
    sa, la = _profile(a)
    sb, lb = _profile(b)
    lo, hi = max(sa[0], sb[0]), min(sa[-1], sb[-1])
    if hi < lo:
        raise NoOverlapError(
            f"the repeats cover disjoint stretches of the route ([{sa[0]:.1f}, {sa[-1]:.1f}] "
            f"and [{sb[0]:.1f}, {sb[-1]:.1f}] m); nothing to compare"
        )
    g = np.arange(np.ceil(lo / spacing_m - 1e-9), np.floor(hi / spacing_m + 1e-9) + 1) * spacing_m
    g = g[(g >= lo - 1e-9) & (g <= hi + 1e-9)]
    ok = (_bracket_gap(sa, g) <= max_gap_m) & (_bracket_gap(sb, g) <= max_gap_m)
    g = g[ok]
    if len(g) == 0:
        raise NoOverlapError(f"no grid point has samples of both repeats within {max_gap_m} m")
    ya, yb = np.interp(g, sa, la), np.interp(g, sb, lb)
    dev = yb - ya
    return RepeatDeviationResult(
        arc_length_m=g,
        deviation_m=dev,
        lateral_a_m=ya,
        lateral_b_m=yb,
        stats=compute_stats(dev, "repeat-to-repeat deviation"),
        spacing_m=float(spacing_m),
        route=a.route or b.route,
        name_a=a.name,
        name_b=b.name,
    )
