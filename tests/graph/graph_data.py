"""Seeded synthetic teach paths and clouds for the graph tests (and the kill-test children)."""

from __future__ import annotations

import numpy as np

from virtr.core import se3
from virtr.core.types import TeachPath


def line_path(length_m: float = 20.0, step_m: float = 0.05, y_m: float = 0.0) -> TeachPath:
    """Straight drive along +x from (0, y), one sample per ``step_m`` (20 Hz at 1 m/s)."""
    x = np.arange(0.0, length_m + 1e-9, step_m)
    T = np.array([se3.pose_from_xyz_yaw(xi, y_m, 0.0, 0.0) for xi in x])
    return TeachPath((np.arange(len(x)) * 50_000_000).astype(np.int64), T)


def circle_path(radius_m: float, turns: float = 1.0, step_rad: float = 0.005) -> TeachPath:
    """Counter-clockwise circle about the origin, heading tangent, starting at (r, 0)."""
    a = np.arange(0.0, 2 * np.pi * turns, step_rad)
    T = np.array(
        [
            se3.pose_from_xyz_yaw(radius_m * np.cos(t), radius_m * np.sin(t), 0.0, t + np.pi / 2)
            for t in a
        ]
    )
    return TeachPath((np.arange(len(a)) * 50_000_000).astype(np.int64), T)


def poses_path(T: np.ndarray) -> TeachPath:
    """A TeachPath of given (N, 4, 4) poses at 20 Hz."""
    return TeachPath((np.arange(len(T)) * 50_000_000).astype(np.int64), np.asarray(T))


def ground_cloud(
    x_range: tuple[float, float] = (-40.0, 60.0),
    y_range: tuple[float, float] = (-40.0, 40.0),
    spacing_m: float = 0.5,
    seed: int = 0,
    jitter_m: float = 0.1,
) -> np.ndarray:
    """(M, 3) jittered grid on the plane z = 0 (metres, map frame)."""
    rng = np.random.default_rng(seed)
    gx, gy = np.meshgrid(np.arange(*x_range, spacing_m), np.arange(*y_range, spacing_m))
    xy = np.column_stack([gx.ravel(), gy.ravel()]) + rng.uniform(-jitter_m, jitter_m, (gx.size, 2))
    return np.column_stack([xy, np.zeros(len(xy))])


def box_cloud(seed: int = 0, n: int = 200_000, half_m: float = 50.0) -> np.ndarray:
    """(n, 3) uniform random points in [-half, half]^2 x [-10, 20] m."""
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-half_m, half_m, (n, 2)), rng.uniform(-10.0, 20.0, n)])
