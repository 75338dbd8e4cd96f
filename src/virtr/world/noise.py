"""Seeded, vectorised value noise for procedural textures and terrain.

Lattice values come from an integer hash of the cell index and the seed, so the noise is
defined on the whole plane without tables and is identical on every platform.

Example:
    >>> import numpy as np
    >>> xy = np.array([[0.3, 1.7], [10.0, -4.2]])
    >>> a = fbm2(xy, seed=3, scale_m=2.0)
    >>> bool(np.all(a == fbm2(xy, seed=3, scale_m=2.0)) and np.all(np.abs(a) <= 1.0))
    True
"""

from __future__ import annotations

import numpy as np

_M1 = np.uint64(0xFF51AFD7ED558CCD)
_M2 = np.uint64(0xC4CEB9FE1A85EC53)
_PX = np.uint64(0x9E3779B97F4A7C15)
_PY = np.uint64(0xC2B2AE3D27D4EB4F)
_PS = np.uint64(0x165667B19E3779F9)
_S33 = np.uint64(33)
_S11 = np.uint64(11)


def hash_uniform(ix: np.ndarray, iy: np.ndarray, seed: int) -> np.ndarray:
    """Uniform values in [0, 1) from integer lattice coordinates (any shape) and a seed."""
    with np.errstate(over="ignore"):
        h = (
            np.asarray(ix, dtype=np.int64).astype(np.uint64) * _PX
            ^ np.asarray(iy, dtype=np.int64).astype(np.uint64) * _PY
            ^ np.uint64(seed & 0xFFFFFFFF) * _PS
        )
        h ^= h >> _S33
        h *= _M1
        h ^= h >> _S33
        h *= _M2
        h ^= h >> _S33
    return (h >> _S11).astype(np.float64) / float(2**53)


def value_noise2(xy: np.ndarray, seed: int) -> np.ndarray:
    """(N,) smooth value noise in [-1, 1] at (N, 2) points, lattice spacing 1 (unitless)."""
    xy = np.asarray(xy, dtype=np.float64)
    f = np.floor(xy)
    i = f.astype(np.int64)
    t = xy - f
    t = t * t * (3.0 - 2.0 * t)
    ix, iy = i[:, 0], i[:, 1]
    v00 = hash_uniform(ix, iy, seed)
    v10 = hash_uniform(ix + 1, iy, seed)
    v01 = hash_uniform(ix, iy + 1, seed)
    v11 = hash_uniform(ix + 1, iy + 1, seed)
    tx, ty = t[:, 0], t[:, 1]
    v = (1 - ty) * ((1 - tx) * v00 + tx * v10) + ty * ((1 - tx) * v01 + tx * v11)
    return 2.0 * v - 1.0


def fbm2(
    xy_m: np.ndarray,
    seed: int,
    scale_m: float,
    octaves: int = 4,
    persistence: float = 0.5,
) -> np.ndarray:
    """Multi-octave (fractal) value noise in [-1, 1].

    Args:
        xy_m: (N, 2) query points, metres.
        seed: noise seed; each octave uses a derived seed.
        scale_m: feature size of the coarsest octave, metres; each octave halves it.
        octaves: number of octaves (>= 1).
        persistence: amplitude ratio between successive octaves.

    Returns:
        (N,) float64 values, normalised so that |value| <= 1.
    """
    xy = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2) / float(scale_m)
    total = np.zeros(len(xy))
    amp, norm = 1.0, 0.0
    for k in range(max(1, int(octaves))):
        total += amp * value_noise2(xy * (2.0**k) + 17.31 * k, seed * 7919 + 104729 * k + 1)
        norm += amp
        amp *= persistence
    return total / norm


def speckle(points_m: np.ndarray, seed: int, quantum_m: float = 1.0 / 64.0) -> np.ndarray:
    """(N,) white noise in [0, 1): one independent value per point of (N, 2) or (N, 3) points.

    Points are quantised to ``quantum_m`` before hashing, so distinct mesh vertices (spaced
    much more than a quantum apart) get independent values and the same point always gets
    the same value. On per-vertex colours this is the finest texture a mesh can carry.
    """
    p = np.asarray(points_m, dtype=np.float64)
    p = p.reshape(len(p), -1)
    q = np.rint(p / float(quantum_m)).astype(np.int64)
    h = hash_uniform(q[:, 0], q[:, 1], seed)
    if q.shape[1] > 2:
        h = hash_uniform(q[:, 2], (h * 2.0**31).astype(np.int64), seed + 1)
    return h


def smoothstep(lo: float, hi: float, x: np.ndarray) -> np.ndarray:
    """Hermite step from 0 (x <= lo) to 1 (x >= hi)."""
    t = np.clip((np.asarray(x, dtype=np.float64) - lo) / (hi - lo), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def ridges(xy_m: np.ndarray, seed: int, scale_m: float, width: float = 0.04) -> np.ndarray:
    """(N,) crack-like network in [0, 1]: 1 on the zero set of fbm noise, 0 away from it.

    ``width`` is the half-width in noise units (~ a fraction of ``scale_m``).
    """
    n = fbm2(xy_m, seed, scale_m, octaves=3, persistence=0.45)
    return np.exp(-((n / width) ** 2))
