"""Similarity (Sim(3)) alignment of an SfM model to GPS camera centres, pure numpy.

Similarities are 4x4 matrices (:mod:`virtr.core.sim3`, whose functions are re-exported here).
``T_site_sfm`` maps points of COLMAP's arbitrary model frame into the site's map frame (local
ENU, metres, z up, REP-103).

Example:
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> src = rng.normal(size=(10, 3))
    >>> S = similarity_matrix(2.0, np.eye(3), np.array([1.0, 2.0, 3.0]))
    >>> fit = fit_sim3_ransac(src, apply_similarity(S, src), inlier_threshold_m=0.1)
    >>> bool(np.allclose(fit.S_dst_src, S, atol=1e-9))
    True
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from virtr.core.errors import DataError, InputError
from virtr.core.sim3 import (
    apply_similarity,
    decompose_similarity,
    similarity_matrix,
    umeyama_sim3,
)

__all__ = [  # the Sim(3) helpers of virtr.core.sim3 are part of the georegistration API
    "Sim3Fit",
    "apply_similarity",
    "decompose_similarity",
    "fit_sim3_ransac",
    "similarity_matrix",
    "umeyama_sim3",
]


@dataclass(frozen=True)
class Sim3Fit:
    """A robust similarity fit and its residuals.

    Attributes:
        S_dst_src: (4, 4) similarity, ``dst ~ s R src + t``.
        scale: the similarity's scale factor (dst units per src unit).
        residuals_m: (N,) distances ``|S src_i - dst_i|`` in destination units (metres).
        inliers: (N,) bool, the points the final least-squares fit used.
    """

    S_dst_src: np.ndarray
    scale: float
    residuals_m: np.ndarray
    inliers: np.ndarray


def _samples(n: int, max_trials: int, rng: np.random.Generator):
    if n * (n - 1) * (n - 2) // 6 <= max_trials:
        yield from itertools.combinations(range(n), 3)
        return
    for _ in range(max_trials):
        yield tuple(rng.choice(n, size=3, replace=False))


def fit_sim3_ransac(
    src: np.ndarray,
    dst: np.ndarray,
    inlier_threshold_m: float,
    max_trials: int = 2000,
    seed: int = 0,
) -> Sim3Fit:
    """Robust similarity from correspondences: 3-point RANSAC, then least squares on inliers.

    Every triple is tried when there are few enough (so small sets are deterministic); else
    ``max_trials`` random triples from a generator seeded with ``seed``. The consensus set is
    refit and re-thresholded until it stops changing.

    Args:
        src: (N, 3) source points (e.g. camera centres in the SfM model frame).
        dst: (N, 3) destination points (e.g. GPS camera centres in site ENU, metres).
        inlier_threshold_m: largest residual (destination units) of an inlier.
        max_trials: cap on sampled triples.
        seed: seed of the sampler.

    Raises:
        InputError: fewer than 3 correspondences, bad shapes or threshold.
        DataError: no non-degenerate triple was found, or fewer than 3 inliers.
    """
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 3 or len(src) < 3:
        raise InputError(f"need two (N>=3, 3) arrays of equal shape, got {src.shape}, {dst.shape}")
    if not inlier_threshold_m > 0.0:
        raise InputError("inlier_threshold_m must be > 0 metres")
    rng = np.random.default_rng(seed)
    best: tuple[int, float, np.ndarray] | None = None
    for idx in _samples(len(src), max_trials, rng):
        try:
            S = umeyama_sim3(src[list(idx)], dst[list(idx)])
        except InputError:
            continue
        res = np.linalg.norm(apply_similarity(S, src) - dst, axis=1)
        inl = res <= inlier_threshold_m
        score = (int(inl.sum()), -float(np.sum(np.minimum(res, inlier_threshold_m) ** 2)))
        if best is None or score > best[:2]:
            best = (score[0], score[1], inl)
    if best is None or best[0] < 3:
        raise DataError(
            "no similarity fits at least 3 camera positions within "
            f"{inlier_threshold_m} m; check the GPS tags or raise gps_inlier_threshold_m"
        )
    inl = best[2]
    for _ in range(20):
        S = umeyama_sim3(src[inl], dst[inl])
        res = np.linalg.norm(apply_similarity(S, src) - dst, axis=1)
        new = res <= inlier_threshold_m
        if new.sum() < 3 or np.array_equal(new, inl):
            break
        inl = new
    scale, _, _ = decompose_similarity(S)
    return Sim3Fit(S_dst_src=S, scale=scale, residuals_m=res, inliers=inl.copy())
