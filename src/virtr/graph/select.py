"""Choosing vertices along a path and submap vertices among them (greedy, by distance/angle).

Poses are (N, 4, 4) float64 ``T_map_base`` in the map frame; distances are 3-D translation
norms in metres, angles the SO(3) angle of the relative rotation.
"""

from __future__ import annotations

import math

import numpy as np

_TOL = 1e-9  # metres / radians of slack on the thresholds, for floating-point sums


def _angle_rad(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """SO(3) angle of ``R_a^T R_b`` in radians (trace(A^T B) = sum(A * B))."""
    c = (float(np.sum(R_a * R_b)) - 1.0) / 2.0
    return math.acos(min(1.0, max(-1.0, c)))


def greedy_keyframes(
    T_map_x: np.ndarray, spacing_m: float, angle_rad: float, keep_last: bool = False
) -> np.ndarray:
    """Indices of poses kept greedily: the first, then each pose that has moved at least
    ``spacing_m`` or turned at least ``angle_rad`` since the last kept one (1e-9 slack).

    Args:
        T_map_x: (N, 4, 4) poses.
        keep_last: also keep the last pose if it was not kept.

    Returns:
        (K,) int64 increasing indices, K >= 1.
    """
    T = np.asarray(T_map_x, dtype=np.float64)
    s2 = (spacing_m - _TOL) ** 2  # so 6 x 0.05 m counts as 0.3 m despite rounding
    a_min = angle_rad - _TOL
    keep = [0]
    t_last, R_last = T[0, :3, 3], T[0, :3, :3]
    pos = T[:, :3, 3]
    for k in range(1, len(T)):
        d = pos[k] - t_last
        if float(d @ d) >= s2 or _angle_rad(R_last, T[k, :3, :3]) >= a_min:
            keep.append(k)
            t_last, R_last = pos[k], T[k, :3, :3]
    if keep_last and keep[-1] != len(T) - 1:
        keep.append(len(T) - 1)
    return np.asarray(keep, dtype=np.int64)


def link_to_submaps(
    T_map_vertex: np.ndarray, submap_index: np.ndarray, mode: str = "nearest"
) -> np.ndarray:
    """For each vertex, the index (into the vertices) of its submap vertex.

    Args:
        T_map_vertex: (N, 4, 4) vertex poses.
        submap_index: (S,) increasing indices of the submap vertices, starting with 0.
        mode: ``"previous"``: the last submap vertex at or before the vertex; ``"nearest"``:
            whichever of that one and the next is nearer (translation; ties go to the previous).

    Returns:
        (N,) int64 indices into the vertices.
    """
    n = len(T_map_vertex)
    s = np.asarray(submap_index, dtype=np.int64)
    j = np.searchsorted(s, np.arange(n), side="right") - 1
    prev = s[j]
    if mode == "previous" or len(s) == 1:
        return prev
    nxt = s[np.minimum(j + 1, len(s) - 1)]
    pos = np.asarray(T_map_vertex)[:, :3, 3]
    d_prev = np.linalg.norm(pos - pos[prev], axis=1)
    d_next = np.linalg.norm(pos - pos[nxt], axis=1)
    return np.where(d_next < d_prev, nxt, prev)


def ranges_of(mask: np.ndarray) -> list[tuple[int, int]]:
    """Inclusive (first, last) index ranges of the True runs of a (N,) bool mask."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    d = np.diff(m.astype(np.int8))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
    return [(int(a), int(b)) for a, b in zip(starts, ends, strict=True)]
