"""Analytic ray casting against upright cylinders (moving pedestrians), in numpy.

A pedestrian is a closed vertical cylinder standing on the ground: axis along map +z through
``center_xy_m``, from ``base_z_m`` up to ``base_z_m + height_m``. The side wall and the top
disc are hit; the bottom disc rests on the ground and is never visible.

Example:
    >>> import numpy as np
    >>> t, n = ray_cylinder(np.zeros((1, 3)), np.array([[1.0, 0, 0]]), np.array([[5.0, 0]]),
    ...                     np.array([-1.0]), 0.25, 1.75)
    >>> float(t[0]), n[0].tolist()
    (4.75, [-1.0, 0.0, 0.0])
"""

from __future__ import annotations

import numpy as np


def ray_cylinder(
    origins_m: np.ndarray,
    directions: np.ndarray,
    center_xy_m: np.ndarray,
    base_z_m: np.ndarray,
    radius_m: float,
    height_m: float,
) -> tuple[np.ndarray, np.ndarray]:
    """First hit of M rays, each against its own upright cylinder (all in one frame).

    Args:
        origins_m: (M, 3) ray origins, metres.
        directions: (M, 3) unit ray directions.
        center_xy_m: (M, 2) xy of the cylinder axis for each ray, metres.
        base_z_m: (M,) z of the cylinder's bottom for each ray, metres.
        radius_m: cylinder radius, metres.
        height_m: cylinder height, metres.

    Returns:
        t_m: (M,) float64 distance to the first hit along the ray, inf for a miss. A ray that
            starts inside the cylinder misses (the sensor cannot be inside a person).
        normal: (M, 3) float64 outward unit normal at the hit (zeros for a miss).
    """
    o = np.asarray(origins_m, dtype=np.float64)
    d = np.asarray(directions, dtype=np.float64)
    rel = o[:, :2] - center_xy_m
    top = base_z_m + height_m
    a = d[:, 0] ** 2 + d[:, 1] ** 2
    b = rel[:, 0] * d[:, 0] + rel[:, 1] * d[:, 1]
    c = rel[:, 0] ** 2 + rel[:, 1] ** 2 - radius_m**2
    disc = b * b - a * c
    outside = c > 0.0
    with np.errstate(invalid="ignore", divide="ignore"):
        t_side = (-b - np.sqrt(np.maximum(disc, 0.0))) / a
        z_side = o[:, 2] + t_side * d[:, 2]
        side_ok = (
            outside
            & (a > 1e-12)
            & (disc >= 0.0)
            & (t_side > 0.0)
            & (z_side >= base_z_m)
            & (z_side <= top)
        )
        t_top = (top - o[:, 2]) / d[:, 2]
        hit_xy = rel + t_top[:, None] * d[:, :2]
        top_ok = (
            (o[:, 2] > top)
            & (d[:, 2] < 0.0)
            & (hit_xy[:, 0] ** 2 + hit_xy[:, 1] ** 2 <= radius_m**2)
        )
    t = np.full(len(o), np.inf)
    normal = np.zeros((len(o), 3))
    t[side_ok] = t_side[side_ok]
    normal[side_ok, :2] = (rel[side_ok] + t_side[side_ok, None] * d[side_ok, :2]) / radius_m
    # The top disc is only reachable from above, where the side wall cannot be hit first.
    use_top = top_ok & (t_top < t)
    t[use_top] = t_top[use_top]
    normal[use_top] = (0.0, 0.0, 1.0)
    return t, normal


def candidate_columns(
    center_lidar_m: np.ndarray, column_dir_xy: np.ndarray, bound_radius_m: float
) -> np.ndarray:
    """Columns whose vertical half-plane of beams can touch a sphere around a cylinder.

    All beams of a column share one azimuth in the lidar frame, so they lie in the vertical
    half-plane through the lidar z axis at that azimuth. A column can hit the cylinder only if
    that half-plane comes within ``bound_radius_m`` of the centre of its bounding sphere.

    Args:
        center_lidar_m: (K, 3) centre of the bounding sphere in the lidar frame of each column.
        column_dir_xy: (K, 2) unit xy direction of each column in the lidar frame.
        bound_radius_m: radius of the bounding sphere, metres.

    Returns:
        (C,) int64 indices of the candidate columns.
    """
    cx, cy = center_lidar_m[:, 0], center_lidar_m[:, 1]
    along = cx * column_dir_xy[:, 0] + cy * column_dir_xy[:, 1]
    across = np.abs(cx * column_dir_xy[:, 1] - cy * column_dir_xy[:, 0])
    dist = np.where(along >= 0.0, across, np.hypot(cx, cy))
    return np.flatnonzero(dist <= bound_radius_m)
