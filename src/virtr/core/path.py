"""Planar path geometry on polylines in the map frame.

A path is an (N, 2) or (N, 3) array of points in metres; only x and y enter the lateral
geometry (REP-103: x forward, y left, z up). Signed lateral distance is positive to the LEFT of
the direction of travel.

Example:
    >>> import numpy as np
    >>> line = np.array([[0.0, 0.0], [10.0, 0.0]])
    >>> float(signed_lateral_distance(line, np.array([[5.0, 2.0]]))[0])
    2.0
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from virtr.core.errors import InputError


def wrap_angle(a: np.ndarray | float) -> np.ndarray | float:
    """Angles wrapped to [-pi, pi), radians; works on scalars and arrays."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def _as_path(path: np.ndarray, name: str = "path") -> np.ndarray:
    p = np.asarray(path, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] not in (2, 3) or len(p) < 2:
        raise InputError(f"{name} must be (N, 2) or (N, 3) with N >= 2 points, got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise InputError(f"{name} contains NaN or inf")
    return p


def cumulative_arc_length(path: np.ndarray) -> np.ndarray:
    """(N,) arc length in metres from the first point to each point (3-D if z is given)."""
    p = _as_path(path)
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])


def arc_length(path: np.ndarray) -> float:
    """Total length of the polyline in metres."""
    return float(cumulative_arc_length(path)[-1])


def resample(path: np.ndarray, spacing_m: float) -> np.ndarray:
    """Points evenly spaced by ``spacing_m`` along the polyline, first and last kept.

    Returns:
        (M, D) points, D as in the input; the last gap may be shorter than ``spacing_m``.
    """
    if not spacing_m > 0:
        raise InputError(f"spacing_m must be > 0, got {spacing_m}")
    p = _as_path(path)
    s = cumulative_arc_length(p)
    keep = np.concatenate([[True], np.diff(s) > 1e-12])
    p, s = p[keep], s[keep]
    if len(p) < 2:
        raise InputError("path has zero length; give at least two distinct points")
    q = np.arange(0.0, s[-1], spacing_m)
    if s[-1] - q[-1] > 1e-9:
        q = np.append(q, s[-1])
    return np.stack([np.interp(q, s, p[:, d]) for d in range(p.shape[1])], axis=1)


@dataclass(frozen=True)
class ClosestPoints:
    """Result of projecting query points on a polyline.

    Attributes:
        point_m: (M, 2) closest points on the path (xy, metres).
        segment: (M,) index i of the segment [i, i + 1] holding the closest point.
        arc_length_m: (M,) arc length along the path (xy) of the closest point.
        lateral_m: (M,) signed lateral distance, positive to the left of travel.
        distance_m: (M,) unsigned distance to the path.
    """

    point_m: np.ndarray
    segment: np.ndarray
    arc_length_m: np.ndarray
    lateral_m: np.ndarray
    distance_m: np.ndarray


def closest_points(path: np.ndarray, query: np.ndarray) -> ClosestPoints:
    """Project (M, 2|3) query points onto the xy polyline of ``path`` (N, 2|3).

    The sign of the lateral distance is that of the cross product of the segment direction with
    the offset, so it is positive to the left. At the ends the path is not extended: a point
    beyond the last vertex projects onto it and its sign still follows the last segment.
    """
    p = _as_path(path)[:, :2]
    q = np.atleast_2d(np.asarray(query, dtype=np.float64))
    if q.ndim != 2 or q.shape[1] not in (2, 3):
        raise InputError(f"query must be (M, 2) or (M, 3), got {np.shape(query)}")
    if not np.all(np.isfinite(q)):
        raise InputError("query contains NaN or inf")
    q = q[:, :2]
    a, b = p[:-1], p[1:]
    d = b - a
    L2 = np.einsum("ij,ij->i", d, d)
    seg_ok = L2 > 1e-18
    if not np.any(seg_ok):
        raise InputError("path has zero length; give at least two distinct points")
    a, d, L2 = a[seg_ok], d[seg_ok], L2[seg_ok]
    seg_index = np.flatnonzero(seg_ok)
    s_seg = np.concatenate([[0.0], np.cumsum(np.sqrt(L2))])[:-1]
    best_d2 = np.full(len(q), np.inf)
    best_i = np.zeros(len(q), dtype=np.int64)
    best_t = np.zeros(len(q))
    chunk = max(1, 2_000_000 // max(len(a), 1))
    for lo in range(0, len(q), chunk):
        qq = q[lo : lo + chunk]
        rel = qq[:, None, :] - a[None, :, :]
        t = np.clip(np.einsum("mij,ij->mi", rel, d) / L2, 0.0, 1.0)
        diff = rel - t[..., None] * d
        d2 = np.einsum("mij,mij->mi", diff, diff)
        i = np.argmin(d2, axis=1)
        r = np.arange(len(qq))
        best_d2[lo : lo + chunk] = d2[r, i]
        best_i[lo : lo + chunk] = i
        best_t[lo : lo + chunk] = t[r, i]
    foot = a[best_i] + best_t[:, None] * d[best_i]
    off = q - foot
    cross = d[best_i, 0] * off[:, 1] - d[best_i, 1] * off[:, 0]
    dist = np.sqrt(best_d2)
    sign = np.where(cross >= 0.0, 1.0, -1.0)
    return ClosestPoints(
        point_m=foot,
        segment=seg_index[best_i],
        arc_length_m=s_seg[best_i] + best_t * np.sqrt(L2[best_i]),
        lateral_m=sign * dist,
        distance_m=dist,
    )


def signed_lateral_distance(path: np.ndarray, query: np.ndarray) -> np.ndarray:
    """(M,) signed lateral distance in metres of query points to the path, + to the left."""
    return closest_points(path, query).lateral_m


def headings_rad(path: np.ndarray) -> np.ndarray:
    """(N,) heading of travel at each vertex (segment direction; the last repeats)."""
    p = _as_path(path)[:, :2]
    d = np.diff(p, axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    return np.append(h, h[-1])


def curvature_per_m(path: np.ndarray) -> np.ndarray:
    """(N,) unsigned discrete curvature in 1/m (turning angle over mean adjacent length)."""
    p = _as_path(path)[:, :2]
    k = np.zeros(len(p))
    if len(p) < 3:
        return k
    d0 = p[1:-1] - p[:-2]
    d1 = p[2:] - p[1:-1]
    ang = np.abs(
        np.arctan2(d0[:, 0] * d1[:, 1] - d0[:, 1] * d1[:, 0], np.einsum("ij,ij->i", d0, d1))
    )
    ds = (np.linalg.norm(d0, axis=1) + np.linalg.norm(d1, axis=1)) / 2.0
    k[1:-1] = ang / np.maximum(ds, 1e-9)
    return k
