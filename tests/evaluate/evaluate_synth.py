"""Seeded synthetic routes for the evaluation tests (imported by the test modules)."""

from __future__ import annotations

import numpy as np


def circle_loop(radius_m: float = 20.0, n: int = 2001) -> np.ndarray:
    """(n, 2) counter-clockwise circle whose last point equals its first (a closed loop)."""
    t = np.linspace(0.0, 2.0 * np.pi, n)
    return np.column_stack([radius_m * np.cos(t), radius_m * np.sin(t)])


def straight(length_m: float = 20.0, n: int = 201) -> np.ndarray:
    """(n, 2) straight line along +x from the origin."""
    return np.column_stack([np.linspace(0.0, length_m, n), np.zeros(n)])


def poses_from_xy(xy: np.ndarray) -> np.ndarray:
    """(N, 4, 4) poses at the points, heading along the polyline."""
    from virtr.core import path as P
    from virtr.core import se3

    h = P.headings_rad(xy)
    return np.stack([se3.pose_from_xyz_yaw(x, y, 0.0, a) for (x, y), a in zip(xy, h, strict=True)])
