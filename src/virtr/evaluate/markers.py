"""Marker error, the paper's measured path-tracking error.

Ground markings are laid beside the route. For each marking i the teach offset ``o_teach[i]``
is read in simulation with the virtual ruler (:func:`virtr.teach.ruler.virtual_ruler`, the
signed lateral distance of the marking from the taught path, metres, + = marking to the LEFT
of travel); on site, each repeat r's offset ``o[r, i]`` at that marking is measured the same
way (tape measure from the tire track). The error is ``e[r, i] = o[r, i] - o_teach[i]``, metres;
a marking a repeat did not measure is NaN and is left out of every statistic.

Example:
    >>> import numpy as np
    >>> r = marker_error([1.0, 1.2], [[1.1, 1.0], [0.9, np.nan]], marker_ids=["a", "b"])
    >>> np.round(r.error_m, 6).tolist()[0], r.stats.count, round(r.stats.max_abs, 6)
    ([0.1, -0.2], 3, 0.2)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from virtr.core.errors import InputError
from virtr.evaluate.result import Result
from virtr.evaluate.stats import Stats, compute_stats


@dataclass(frozen=True, eq=False)
class MarkerErrorResult(Result):
    """Per-marking and pooled error of repeats' measured offsets against the teach's.

    Attributes:
        marker_ids: (M,) names of the markings.
        repeat_names: (R,) names of the repeats.
        teach_offset_m: (M,) teach offset at each marking (virtual ruler), metres.
        repeat_offset_m: (R, M) measured offsets, metres; NaN = not measured.
        error_m: (R, M) ``repeat_offset_m - teach_offset_m``, metres; NaN = not measured.
        per_marker: (M,) statistics of each marking's errors over the repeats (None for a
            marking no repeat measured).
        per_repeat: (R,) statistics of each repeat's errors over the markings (None for a
            repeat that measured none).
        stats: statistics of all measured errors pooled, metres.
        route: route name, if known.

    Example:
        >>> r = marker_error([0.5, 0.5], [[0.6, 0.4], [0.7, 0.5]], repeat_names=["r1", "r2"])
        >>> round(r.per_marker[0].mean, 6), round(r.per_repeat[1].rmse, 6), r.marker_ids
        (0.15, 0.141421, ('0', '1'))
    """

    marker_ids: tuple[str, ...]
    repeat_names: tuple[str, ...]
    teach_offset_m: np.ndarray
    repeat_offset_m: np.ndarray
    error_m: np.ndarray
    per_marker: tuple[Stats | None, ...]
    per_repeat: tuple[Stats | None, ...]
    stats: Stats
    route: str = ""

    def errors_m(self) -> np.ndarray:
        """(K,) all measured errors pooled (repeat-major), metres."""
        e = self.error_m.ravel()
        return e[np.isfinite(e)]


def _names(given: Sequence[object] | None, n: int, what: str) -> tuple[str, ...]:
    if given is None:
        return tuple(str(i) for i in range(n))
    names = tuple(str(x) for x in given)
    if len(names) != n or len(set(names)) != n:
        raise InputError(f"{what} must be {n} distinct names, got {list(names)}")
    return names


def marker_error(
    teach_offset_m: Sequence[float] | np.ndarray,
    repeat_offset_m: Sequence[Sequence[float]] | np.ndarray,
    marker_ids: Sequence[object] | None = None,
    repeat_names: Sequence[object] | None = None,
    route: str = "",
) -> MarkerErrorResult:
    """Marker error of R repeats at M markings (see the module docstring).

    Args:
        teach_offset_m: (M,) finite teach offsets, metres.
        repeat_offset_m: (R, M) measured offsets, metres (an (M,) array is one repeat); NaN
            where a repeat did not measure a marking.
        marker_ids: M distinct names (default "0".."M-1").
        repeat_names: R distinct names (default "0".."R-1").

    Raises:
        InputError: shapes that disagree, a non-finite teach offset, inf, or no measurement.
    """
    t = np.asarray(teach_offset_m, dtype=np.float64)
    o = np.asarray(repeat_offset_m, dtype=np.float64)
    if o.ndim == 1:
        o = o[None]
    if t.ndim != 1 or len(t) == 0 or o.ndim != 2 or o.shape[1] != len(t):
        raise InputError(
            f"teach offsets must be (M,) and repeat offsets (R, M), got {t.shape} and {o.shape}"
        )
    if not np.all(np.isfinite(t)):
        raise InputError("every marking needs a finite teach offset (virtual ruler reading)")
    if np.any(np.isinf(o)):
        raise InputError("repeat offsets contain inf; use NaN for a marking not measured")
    e = o - t[None, :]
    seen = np.isfinite(e)
    if not np.any(seen):
        raise InputError("no repeat measured any marking; give at least one offset")
    per_marker = tuple(
        compute_stats(e[seen[:, i], i]) if np.any(seen[:, i]) else None for i in range(e.shape[1])
    )
    per_repeat = tuple(
        compute_stats(e[r, seen[r]]) if np.any(seen[r]) else None for r in range(e.shape[0])
    )
    return MarkerErrorResult(
        marker_ids=_names(marker_ids, len(t), "marker_ids"),
        repeat_names=_names(repeat_names, len(o), "repeat_names"),
        teach_offset_m=t,
        repeat_offset_m=o,
        error_m=e,
        per_marker=per_marker,
        per_repeat=per_repeat,
        stats=compute_stats(e[seen], "marker errors"),
        route=route,
    )
