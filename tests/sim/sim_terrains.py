"""Seeded synthetic heightfields for the sim tests (map frame, metres)."""

from __future__ import annotations

import numpy as np

from virtr.world.model import Heightfield

RES_M = 0.25


def _grid(size_x_m: float, size_y_m: float, x0: float, y0: float):
    W, H = int(round(size_x_m / RES_M)) + 1, int(round(size_y_m / RES_M)) + 1
    X, Y = np.meshgrid(x0 + np.arange(W) * RES_M, y0 + np.arange(H) * RES_M)
    return X, Y


def flat(size_m: float = 40.0, z_m: float = 0.0) -> Heightfield:
    """Square flat ground centred on the origin at height ``z_m``."""
    X, _ = _grid(size_m, size_m, -size_m / 2, -size_m / 2)
    z = np.full(X.shape, z_m)
    return Heightfield(np.array([-size_m / 2, -size_m / 2]), RES_M, z, z.copy())


def uneven(seed: int = 0, amplitude_m: float = 0.12, size_m: float = 40.0) -> Heightfield:
    """Smooth random bumps (sum of seeded sinusoids, wavelengths 3-10 m) plus a 1 m offset."""
    rng = np.random.default_rng(seed)
    X, Y = _grid(size_m, size_m, -size_m / 2, -size_m / 2)
    z = np.full(X.shape, 1.0)
    for _ in range(6):
        k = 2 * np.pi / rng.uniform(3.0, 10.0)
        th, ph = rng.uniform(0, 2 * np.pi, 2)
        z += amplitude_m / 3 * np.sin(k * (np.cos(th) * X + np.sin(th) * Y) + ph)
    return Heightfield(np.array([-size_m / 2, -size_m / 2]), RES_M, z, z.copy())


def incline(grade: float, size_m: float = 40.0) -> Heightfield:
    """A uniform incline rising along +x: z = grade * x (grade = rise over run)."""
    X, _ = _grid(size_m, size_m, -size_m / 2, -size_m / 2)
    z = grade * X
    return Heightfield(np.array([-size_m / 2, -size_m / 2]), RES_M, z, z.copy())


def wall(x_wall_m: float = 6.0, height_m: float = 3.0, size_m: float = 40.0) -> Heightfield:
    """Flat ground with a building (a block ``height_m`` tall) covering x >= ``x_wall_m``."""
    xs, _ = _grid(size_m, size_m, -size_m / 2, -size_m / 2)
    ground = np.zeros(xs.shape)
    surface = np.where(xs >= x_wall_m, height_m, 0.0)
    return Heightfield(np.array([-size_m / 2, -size_m / 2]), RES_M, ground, surface)


def terraces() -> Heightfield:
    """An asymmetric test field: a gentle tilt, flat-topped mounds at different heights."""
    X, Y = _grid(30.0, 20.0, 5.0, -7.0)
    z = 0.3 + 0.03 * (X - 5.0) - 0.02 * (Y + 7.0)
    z = np.where((np.abs(X - 12) < 2) & (np.abs(Y - 3) < 2), 1.5, z)
    z = np.where((np.abs(X - 25) < 1.5) & (np.abs(Y + 2) < 2.5), 2.7, z)
    return Heightfield(np.array([5.0, -7.0]), RES_M, z, z.copy())
