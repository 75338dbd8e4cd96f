"""Similarity transforms (Sim(3)) as 4x4 matrices, and their least-squares fit (Umeyama).

A similarity is kept as a 4x4 float64 matrix ``S_<to>_<from> = [[s R, t], [0, 1]]`` so that
``p_to = s R p_from + t`` (``p`` homogeneous). Pure numpy; used by SfM georegistration and by
trajectory alignment in evaluation.

Example:
    >>> import numpy as np
    >>> src = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    >>> S = similarity_matrix(2.0, np.eye(3), np.array([1.0, 2.0, 3.0]))
    >>> bool(np.allclose(umeyama_sim3(src, apply_similarity(S, src)), S))
    True
"""

from __future__ import annotations

import numpy as np

from virtr.core.errors import InputError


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
