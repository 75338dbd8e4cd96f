"""Time association of two timed trajectories, as evo's ``associate_trajectories``.

Example:
    >>> import numpy as np
    >>> ref = np.array([0, 100, 200, 300]) * 1_000_000      # ns
    >>> est = np.array([1, 204, 450]) * 1_000_000
    >>> [a.tolist() for a in associate_by_time(ref, est, max_diff_s=0.01)]
    [[0, 2], [0, 1]]
"""

from __future__ import annotations

import numpy as np

from virtr.core.errors import InputError


def associate_by_time(
    stamps_ref_ns: np.ndarray,
    stamps_est_ns: np.ndarray,
    max_diff_s: float = 0.01,
    offset_est_s: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Match two timed trajectories by nearest timestamp, as evo's ``associate_trajectories``.

    Every pose of the shorter trajectory (the estimate when both are as long) is matched to
    the closest pose of the other within ``max_diff_s``; unmatched poses are dropped. The
    comparison is done in float seconds exactly as evo does it, so that two candidates at
    (nearly) the same distance break the tie the same way and the pairs are evo's.

    Args:
        stamps_ref_ns, stamps_est_ns: (N,) and (M,) int64 stamps, nanoseconds, sorted.
        max_diff_s: largest accepted time difference, seconds.
        offset_est_s: added to the estimate's stamps before matching, seconds.

    Returns:
        ``(i_ref, i_est)``: (K,) int64 indices of the matched poses, in time order.

    Raises:
        InputError: unsorted stamps or no match at all.
    """
    # Seconds as evo has them (a decimal stamp parsed to the nearest float; Python's int / int
    # is correctly rounded), so that near-ties between two candidates break as in evo.
    a = np.array([int(x) / 1_000_000_000 for x in np.asarray(stamps_ref_ns, dtype=np.int64)])
    b = np.array([int(x) / 1_000_000_000 for x in np.asarray(stamps_est_ns, dtype=np.int64)])
    for s, what in ((a, "reference"), (b, "estimate")):
        if s.ndim != 1 or len(s) == 0 or np.any(np.diff(s) < 0):
            raise InputError(f"{what} stamps must be a non-empty sorted (N,) array; sort them")
    est_longer = len(b) > len(a)
    short, long_ = (a, b + offset_est_s) if est_longer else (b, a - offset_est_s)
    tol = float(max_diff_s)
    inside = (short >= long_[0] - tol) & (short <= long_[-1] + tol)
    i2 = np.minimum(np.searchsorted(long_, short, side="right"), len(long_) - 1)
    ub = long_[i2] - short
    lb = np.where(i2 > 0, short - long_[np.maximum(i2 - 1, 0)], np.inf)
    take_ub = (ub <= tol) & (ub < lb)
    take_lb = ~take_ub & (lb <= tol) & (lb <= ub)
    ok = inside & (take_ub | take_lb)
    i_short = np.flatnonzero(ok).astype(np.int64)
    i_long = np.where(take_ub, i2, i2 - 1)[ok].astype(np.int64)
    if len(i_short) == 0:
        raise InputError(
            f"no timestamps match within {max_diff_s} s (time offset {offset_est_s} s); check "
            "that both files use the same clock, or raise max_diff_s / set offset_est_s"
        )
    return (i_short, i_long) if est_longer else (i_long, i_short)
