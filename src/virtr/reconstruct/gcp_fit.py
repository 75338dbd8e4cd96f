"""The similarity from an SfM model to the site frame from ground control points, with
leave-one-out checkpoint residuals. Pure numpy.

Two fits, chosen by whether the points' heights are known:

* heights known: a robust Sim(3) of the model points onto their site-frame (ENU) positions
  (:func:`virtr.reconstruct.georegister.fit_sim3_ransac`); residuals are 3D, reported as
  horizontal and vertical parts.
* heights unknown (ODM lists with height 0): horizontal constraints alone cannot fix the tilt
  of nearly coplanar ground points (tilting the model by theta moves them horizontally by
  only ``d theta^2 / 2``), so the vertical comes from the ground instead: the model is first
  levelled so that its dominant ground plane (``up_model``) becomes horizontal, then a robust
  2D similarity (scale, yaw, east / north shift) maps the points' xy onto their east / north,
  and z is shifted so that the points' median height is 0 (site heights are relative to the
  control points' ground, not ellipsoidal). Residuals are horizontal.

Example:
    >>> import numpy as np
    >>> from virtr.core.sim3 import apply_similarity, similarity_matrix
    >>> rng = np.random.default_rng(0)
    >>> site = np.c_[rng.uniform(-30, 30, (6, 2)), np.zeros(6)]
    >>> S = similarity_matrix(4.0, np.eye(3), np.array([1.0, 2.0, 3.0]))
    >>> model = apply_similarity(np.linalg.inv(S), site)
    >>> fit = fit_gcp_transform(model, site, False, np.array([0.0, 0.0, 1.0]), 1.0)
    >>> bool(np.allclose(apply_similarity(fit.S_site_model, model), site, atol=1e-9))
    True
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from virtr.core.errors import DataError, InputError
from virtr.core.sim3 import apply_similarity, similarity_matrix
from virtr.reconstruct.georegister import fit_sim3_ransac

MIN_CONTROL = 3
"""Fewest control points a fit uses (2 fix a 2D similarity; a third detects a bad one)."""


@dataclass(frozen=True)
class GcpTransform:
    """A fit of the model onto the control points.

    Attributes:
        S_site_model: (4, 4) similarity, ``p_site = s R p_model + t``.
        scale: s, site metres per model unit.
        horizontal_m: (N,) horizontal residual of each given point, metres.
        vertical_m: (N,) vertical residual, metres (NaN with unknown heights).
        inliers: (N,) bool, the points the final least-squares fit used.
    """

    S_site_model: np.ndarray
    scale: float
    horizontal_m: np.ndarray
    vertical_m: np.ndarray
    inliers: np.ndarray


def level_rotation(up_model: np.ndarray) -> np.ndarray:
    """(3, 3) the smallest rotation taking the unit vector ``up_model`` to +z."""
    u = np.asarray(up_model, dtype=np.float64)
    u = u / np.linalg.norm(u)
    z = np.array([0.0, 0.0, 1.0])
    v, c = np.cross(u, z), float(u @ z)
    if np.linalg.norm(v) < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + K + K @ K / (1.0 + c)


def umeyama_2d(src: np.ndarray, dst: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Least-squares 2D similarity ``dst ~ s R src + t``: (s, (2, 2) R, (2,) t).

    Raises:
        InputError: fewer than 2 points or all source points coincide.
    """
    src, dst = np.asarray(src, np.float64), np.asarray(dst, np.float64)
    if len(src) < 2 or src.shape != dst.shape:
        raise InputError("a 2D similarity needs >= 2 corresponding points")
    ms, md = src.mean(axis=0), dst.mean(axis=0)
    xs, xd = src - ms, dst - md
    var = float((xs**2).sum()) / len(src)
    if var <= 1e-24:
        raise InputError("the control points coincide in the model; cannot fit a similarity")
    U, D, Vt = np.linalg.svd(xd.T @ xs / len(src))
    E = np.diag([1.0, np.sign(np.linalg.det(U) * np.linalg.det(Vt)) or 1.0])
    R = U @ E @ Vt
    s = float(np.trace(np.diag(D) @ E) / var)
    return s, R, md - s * R @ ms


def _fit_level(q: np.ndarray, dst: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """(4, 4) site-from-levelled similarity from the points ``idx`` (xy fit, z from median)."""
    s, R2, t2 = umeyama_2d(q[idx, :2], dst[idx, :2])
    R = np.eye(3)
    R[:2, :2] = R2
    tz = float(np.median(dst[idx, 2]) - s * np.median(q[idx, 2]))
    return similarity_matrix(s, R, np.array([t2[0], t2[1], tz]))


def _fit_unknown_heights(
    model: np.ndarray, dst: np.ndarray, up_model: np.ndarray, threshold_m: float
) -> tuple[np.ndarray, np.ndarray]:
    R_l = level_rotation(up_model)
    q = model @ R_l.T
    n = len(q)
    best = None
    for i, j in itertools.combinations(range(n), 2):  # all pairs: deterministic, n is small
        try:
            S = _fit_level(q, dst, np.array([i, j]))
        except InputError:
            continue
        res = np.linalg.norm(apply_similarity(S, q)[:, :2] - dst[:, :2], axis=1)
        inl = res <= threshold_m
        score = (int(inl.sum()), -float(np.sum(np.minimum(res, threshold_m) ** 2)))
        if best is None or score > best[0]:
            best = (score, inl)
    if best is None or best[0][0] < min(n, MIN_CONTROL):
        raise DataError(
            f"no similarity fits {min(n, MIN_CONTROL)} control points within {threshold_m} m "
            "horizontally; check the GCP marks and coordinates (or the projection line)"
        )
    inl = best[1]
    for _ in range(10):
        S = _fit_level(q, dst, np.flatnonzero(inl))
        res = np.linalg.norm(apply_similarity(S, q)[:, :2] - dst[:, :2], axis=1)
        new = res <= threshold_m
        if new.sum() < min(n, MIN_CONTROL) or np.array_equal(new, inl):
            break
        inl = new
    L = np.eye(4)
    L[:3, :3] = R_l
    return S @ L, inl


def fit_gcp_transform(
    model_xyz: np.ndarray,
    site_xyz: np.ndarray,
    heights_known: bool,
    up_model: np.ndarray,
    inlier_threshold_m: float,
    seed: int = 0,
) -> GcpTransform:
    """Robust similarity of control points from the model frame onto the site frame.

    Args:
        model_xyz: (N, 3) the points triangulated in the model frame.
        site_xyz: (N, 3) their surveyed positions in the site frame (ENU), metres; z is
            ignored when ``heights_known`` is False.
        heights_known: fit in 3D (True) or level by ``up_model`` and fit xy (False).
        up_model: (3,) the model frame's up direction (normal of its ground plane, pointing
            towards the cameras); used only when heights are unknown.
        inlier_threshold_m: largest residual, metres, of a control point the fit keeps.
        seed: seed of the 3D RANSAC sampler.

    Raises:
        InputError: fewer than MIN_CONTROL points or bad shapes.
        DataError: no consistent fit (misplaced marks or coordinates).
    """
    model = np.asarray(model_xyz, dtype=np.float64)
    dst = np.asarray(site_xyz, dtype=np.float64)
    if model.shape != dst.shape or model.ndim != 2 or model.shape[1] != 3:
        raise InputError(f"need two (N, 3) arrays, got {model.shape} and {dst.shape}")
    if len(model) < MIN_CONTROL:
        raise InputError(
            f"georegistration by GCPs needs at least {MIN_CONTROL} triangulated control points, "
            f"got {len(model)}; mark each point in two or more photos, or hold fewer out"
        )
    if heights_known:
        f = fit_sim3_ransac(model, dst, inlier_threshold_m, seed=seed)
        S, inl = f.S_dst_src, f.inliers
    else:
        S, inl = _fit_unknown_heights(model, dst, up_model, inlier_threshold_m)
    d = apply_similarity(S, model) - dst
    vert = d[:, 2] if heights_known else np.full(len(d), np.nan)
    scale = float(np.cbrt(np.linalg.det(S[:3, :3])))
    return GcpTransform(S, scale, np.linalg.norm(d[:, :2], axis=1), vert, inl)


def leave_one_out(
    model_xyz: np.ndarray,
    site_xyz: np.ndarray,
    heights_known: bool,
    up_model: np.ndarray,
    inlier_threshold_m: float,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Checkpoint residuals: each point held out in turn, fit on the others, predicted.

    Returns:
        ((N,) horizontal, (N,) vertical) residuals of each held-out point, metres (vertical
        NaN with unknown heights; both NaN where the others cannot be fitted).
    """
    model = np.asarray(model_xyz, dtype=np.float64)
    dst = np.asarray(site_xyz, dtype=np.float64)
    h = np.full(len(model), np.nan)
    v = np.full(len(model), np.nan)
    for i in range(len(model)):
        keep = np.arange(len(model)) != i
        try:
            f = fit_gcp_transform(
                model[keep], dst[keep], heights_known, up_model, inlier_threshold_m, seed
            )
        except (InputError, DataError):
            continue
        d = apply_similarity(f.S_site_model, model[i : i + 1])[0] - dst[i]
        h[i] = float(np.linalg.norm(d[:2]))
        v[i] = float(d[2]) if heights_known else np.nan
    return h, v
