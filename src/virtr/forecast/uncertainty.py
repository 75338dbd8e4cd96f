"""Expected lateral uncertainty of a registration, from its Gauss-Newton Hessian.

Frames: base_link (the registration's source frame, REP-103), map. Units: metres.
"""

from __future__ import annotations

import math

import numpy as np

from virtr.core import se3


def lateral_directions_base(T_map_vertex: np.ndarray) -> np.ndarray:
    """(N, 3) unit normal of the path (left of travel, in the ground plane) in each vertex's
    base_link frame, from the path's tangent (central differences of the (N, 4, 4) poses)."""
    p = T_map_vertex[:, :2, 3]
    t = np.gradient(p, axis=0) if len(p) > 1 else np.array([[1.0, 0.0]])
    norm = np.linalg.norm(t, axis=1)
    yaw = np.asarray(se3.yaw_of(T_map_vertex)).reshape(-1)
    t = np.where(norm[:, None] > 1e-9, t / np.maximum(norm, 1e-12)[:, None],
                 np.column_stack([np.cos(yaw), np.sin(yaw)]))  # fmt: skip
    l_map = np.column_stack([-t[:, 1], t[:, 0], np.zeros(len(t))])
    return np.einsum("nji,nj->ni", T_map_vertex[:, :3, :3], l_map)


def lateral_sigma_m(
    hessian: np.ndarray, num_matched: int, residual_m: float, lateral_base: np.ndarray
) -> float:
    """Expected 1-sigma (m) of the registration along ``lateral_base`` (3,) in base_link.

    ``hessian`` (6, 6) is the Gauss-Newton information per matched point (translation,
    rotation), so the pose covariance is ``residual^2 (num_matched H)^-1``; the marginal
    translation block is projected on the lateral unit vector. An unobserved direction (an
    eigenvalue ~0 relative to the largest) gives inf.
    """
    H = np.asarray(hessian, dtype=np.float64) * max(int(num_matched), 1)
    lam, V = np.linalg.eigh(H)
    if not np.all(np.isfinite(lam)) or lam[-1] <= 0:
        return math.inf
    ok = lam > lam[-1] * 1e-12
    a = np.r_[lateral_base, np.zeros(3)] @ V  # the lateral direction in the eigenbasis
    if np.any(np.abs(a[~ok]) > 1e-6):
        return math.inf
    var = float(np.sum(a[ok] ** 2 / lam[ok])) * residual_m**2
    return math.sqrt(max(var, 0.0))
