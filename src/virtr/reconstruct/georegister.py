"""Similarity (Sim(3)) alignment of an SfM model to GPS camera centres, pure numpy.

A similarity is kept as a 4x4 float64 matrix ``S_<to>_<from> = [[s R, t], [0, 1]]`` so that
``p_to = s R p_from + t`` (``p`` homogeneous). ``T_site_sfm`` maps points of COLMAP's arbitrary
model frame into the site's map frame (local ENU, metres, z up, REP-103).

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


def similarity_matrix(scale: float, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(4, 4) similarity ``[[scale R, t], [0, 1]]`` from a scale, (3, 3) rotation, (3,) shift."""
    S = np.eye(4)
    S[:3, :3] = float(scale) * np.asarray(R, dtype=np.float64)
    S[:3, 3] = np.asarray(t, dtype=np.float64)
    return S


def decompose_similarity(S: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """(scale, (3, 3) rotation, (3,) translation) of a (4, 4) similarity."""
    S = np.asarray(S, dtype=np.float64)
    scale = float(np.cbrt(np.linalg.det(S[:3, :3])))
    if not scale > 0.0:
        raise InputError("similarity has a non-positive scale; give s R with s > 0, det R = +1")
    return scale, S[:3, :3] / scale, S[:3, 3].copy()


def apply_similarity(S: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(N, 3) points ``s R p + t`` of (N, 3) points ``p``."""
    points = np.asarray(points, dtype=np.float64)
    return points @ S[:3, :3].T + S[:3, 3]


def umeyama_sim3(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Least-squares similarity ``S_dst_src`` (4, 4) with ``dst ~ s R src + t`` (Umeyama 1991).

    Args:
        src: (N, 3) points in the source frame, N >= 3 and not all collinear.
        dst: (N, 3) corresponding points in the destination frame.

    Raises:
        InputError: shapes differ, fewer than 3 points, or the source points are degenerate
            (coincident or collinear: rotation about the line is then unobservable).
    """
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 3 or len(src) < 3:
        raise InputError(f"need two (N>=3, 3) arrays of equal shape, got {src.shape}, {dst.shape}")
    mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
    xs, xd = src - mu_s, dst - mu_d
    var_s = float((xs**2).sum() / len(src))
    sig = xd.T @ xs / len(src)
    U, D, Vt = np.linalg.svd(sig)
    if var_s <= 0.0 or D[1] <= 1e-12 * max(D[0], 1e-300):
        raise InputError(
            "points are coincident or collinear, so the similarity is ambiguous; "
            "use images from at least two flight lines or a non-straight path"
        )
    E = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0.0:
        E[2, 2] = -1.0
    R = U @ E @ Vt
    scale = float(np.trace(np.diag(D) @ E) / var_s)
    return similarity_matrix(scale, R, mu_d - scale * R @ mu_s)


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
