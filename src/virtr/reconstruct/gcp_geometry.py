"""Geometry of ground control points in an SfM model: multi-view triangulation, a ray onto the
local ground, a robust plane. Pure numpy (+ scipy for the refinement).

Cameras are given as ``cam_from_world`` (3, 4) matrices ``[R | t]`` of the model frame and
observations as normalized image coordinates ``xn`` (2,) (the pixel undistorted through the
camera model: ``xn = (X_cam / Z_cam, Y_cam / Z_cam)``); ``f_px`` turns normalized errors into
pixels for reporting and weighting.

Example:
    >>> import numpy as np
    >>> X = np.array([1.0, 2.0, 0.0])
    >>> P = [np.hstack([np.eye(3), [[-c], [0.0], [10.0]]]) for c in (0.0, 3.0, 6.0)]
    >>> xn = [(p[:, :3] @ X + p[:, 3])[:2] / (p[:, :3] @ X + p[:, 3])[2] for p in P]
    >>> t = triangulate_views(np.array(P), np.array(xn), np.full(3, 1000.0))
    >>> bool(np.allclose(t.xyz, X, atol=1e-9)), float(t.reprojection_px.max()) < 1e-6
    (True, True)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from virtr.core.errors import InputError


@dataclass(frozen=True)
class TriangulatedPoint:
    """A point triangulated from V >= 2 views.

    Attributes:
        xyz: (3,) the point in the model frame.
        reprojection_px: (V,) reprojection error per view, pixels.
        max_angle_deg: largest angle between two of its viewing rays, degrees (a small angle
            means a poorly conditioned depth).
    """

    xyz: np.ndarray
    reprojection_px: np.ndarray
    max_angle_deg: float


def _project(P: np.ndarray, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(V, 2) normalized projections and (V,) depths of point X (3,) in cameras P (V, 3, 4)."""
    pc = P[:, :, :3] @ X + P[:, :, 3]
    return pc[:, :2] / pc[:, 2:3], pc[:, 2]


def camera_centres(P: np.ndarray) -> np.ndarray:
    """(V, 3) centres ``-R^T t`` of cameras P (V, 3, 4)."""
    R, t = P[:, :, :3], P[:, :, 3]
    return -np.einsum("vji,vj->vi", R, t)


def ray_directions(P: np.ndarray, xn: np.ndarray) -> np.ndarray:
    """(V, 3) unit model-frame directions of the rays through normalized points xn (V, 2)."""
    d_cam = np.column_stack([xn, np.ones(len(xn))])
    d = np.einsum("vji,vj->vi", P[:, :, :3], d_cam)
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def triangulate_views(P: np.ndarray, xn: np.ndarray, f_px: np.ndarray) -> TriangulatedPoint:
    """Linear (DLT) triangulation, then Gauss-Newton on the pixel reprojection error.

    Args:
        P: (V, 3, 4) cam_from_world of the views, V >= 2.
        xn: (V, 2) normalized image coordinates of the point in each view.
        f_px: (V,) focal lengths, pixels (weights: every view's error counts in pixels).

    Raises:
        InputError: fewer than 2 views, bad shapes, or the point lies behind a camera.
    """
    P = np.asarray(P, dtype=np.float64)
    xn = np.asarray(xn, dtype=np.float64)
    f_px = np.asarray(f_px, dtype=np.float64).reshape(-1)
    if P.ndim != 3 or P.shape[1:] != (3, 4) or xn.shape != (len(P), 2) or len(f_px) != len(P):
        raise InputError(f"need P (V, 3, 4), xn (V, 2), f_px (V,), got {P.shape}, {xn.shape}")
    if len(P) < 2:
        raise InputError("triangulation needs at least 2 views")
    A = np.concatenate([xn[:, :1] * P[:, 2] - P[:, 0], xn[:, 1:] * P[:, 2] - P[:, 1]])
    A = A / np.linalg.norm(A, axis=1, keepdims=True)
    X_h = np.linalg.svd(A)[2][-1]
    if abs(X_h[3]) < 1e-15:
        raise InputError("the views' rays are parallel: the point is at infinity")
    X = X_h[:3] / X_h[3]
    for _ in range(20):  # Gauss-Newton with a numerical Jacobian (3 parameters)
        r0 = ((_project(P, X)[0] - xn) * f_px[:, None]).ravel()
        J = np.empty((len(r0), 3))
        h = 1e-6 * max(1.0, float(np.linalg.norm(X)))
        for k in range(3):
            dX = np.zeros(3)
            dX[k] = h
            J[:, k] = (((_project(P, X + dX)[0] - xn) * f_px[:, None]).ravel() - r0) / h
        step = np.linalg.lstsq(J, -r0, rcond=None)[0]
        X = X + step
        if np.linalg.norm(step) < 1e-12 * max(1.0, float(np.linalg.norm(X))):
            break
    proj, depth = _project(P, X)
    if np.any(depth <= 0):
        raise InputError("the triangulated point lies behind a camera (mismatched marks?)")
    err = np.linalg.norm((proj - xn) * f_px[:, None], axis=1)
    d = ray_directions(P, xn)
    cos = np.clip(d @ d.T, -1.0, 1.0)
    return TriangulatedPoint(X, err, float(np.degrees(np.arccos(cos.min()))))


@dataclass(frozen=True)
class Plane:
    """A plane ``normal . x = offset`` (unit normal) and the RMS distance of its inliers."""

    normal: np.ndarray
    offset: float
    rms_m: float
    inliers: np.ndarray


def fit_plane(points: np.ndarray) -> Plane:
    """Least-squares plane of (N >= 3, 3) points (SVD of the centred points)."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 3:
        raise InputError(f"a plane needs (N >= 3, 3) points, got {p.shape}")
    c = p.mean(axis=0)
    n = np.linalg.svd(p - c, full_matrices=False)[2][-1]
    d = (p - c) @ n
    return Plane(n, float(n @ c), float(np.sqrt(np.mean(d**2))), np.ones(len(p), bool))


def fit_plane_ransac(
    points: np.ndarray, threshold: float, trials: int = 500, seed: int = 0
) -> Plane:
    """The dominant plane of (N, 3) points: 3-point RANSAC, then least squares on inliers.

    Args:
        points: (N >= 3, 3) points (any unit; ``threshold`` is in the same unit).
        threshold: largest point-plane distance of an inlier.
        trials: sampled triples.
        seed: seed of the sampler.
    """
    p = np.asarray(points, dtype=np.float64)
    if len(p) < 3:
        raise InputError(f"a plane needs at least 3 points, got {len(p)}")
    rng = np.random.default_rng(seed)
    best = None
    for _ in range(trials):
        a, b, c = p[rng.choice(len(p), 3, replace=False)]
        n = np.cross(b - a, c - a)
        if np.linalg.norm(n) < 1e-12:
            continue
        n = n / np.linalg.norm(n)
        inl = np.abs((p - a) @ n) <= threshold
        if best is None or inl.sum() > best.sum():
            best = inl
    if best is None or best.sum() < 3:
        return fit_plane(p)
    plane = fit_plane(p[best])
    inl = np.abs(p @ plane.normal - plane.offset) <= threshold
    plane = fit_plane(p[inl])
    return Plane(plane.normal, plane.offset, plane.rms_m, inl)


def intersect_ray_plane(
    centre: np.ndarray, direction: np.ndarray, plane: Plane
) -> np.ndarray | None:
    """(3,) point where the ray ``centre + lambda direction`` (lambda > 0) meets the plane,
    or None when the ray is parallel to it or points away."""
    den = float(plane.normal @ direction)
    if abs(den) < 1e-9:
        return None
    lam = (plane.offset - float(plane.normal @ centre)) / den
    return None if lam <= 0 else centre + lam * direction
