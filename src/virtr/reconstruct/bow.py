"""How much a model is bowed, from its nadir cameras' tilt: a self-check without ground truth.

A stabilised drone gimbal holds a nadir camera vertical to a fraction of a degree, whatever
the ground below does. In a model bent into a dome or a bowl (a wrong focal length or lens
model on a nadir block, issue 12) "down" turns with the position, so the nadir cameras lean
radially, by more the farther from the block's centre: a bow of height ``b`` over radius
``R`` leans them by ``2 b r / R^2`` at radius ``r``. Fitting that slope ``k`` (radians per
metre) to the cameras' radial lean gives the bow ``b = k R^2 / 2``.

On the twin's realistic parking survey (``benchmarks/bench_realistic_survey.py``) this read
the bow at 50 m from the block's centre to within 2 cm of the truth on seven reconstructions,
from 0.01 m to 2.9 m (-0.21 vs -0.21 m, -0.06 vs -0.07, +0.80 vs +0.79, -2.90 vs -2.88).

Example:
    >>> import numpy as np
    >>> xy = np.stack(np.meshgrid(np.linspace(-60, 60, 7), np.linspace(-40, 40, 5)), -1)
    >>> c = np.c_[xy.reshape(-1, 2), np.full(35, 20.0)]
    >>> k = 2e-4  # radians per metre: a bow of k R^2 / 2
    >>> d = np.c_[k * c[:, :2], -np.ones(35)]
    >>> d /= np.linalg.norm(d, axis=1, keepdims=True)
    >>> b = nadir_bow(c, d)
    >>> round(b.slope_per_m / k, 3), b.photos
    (1.0, 35)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MIN_PHOTOS = 10
"""Fewest nadir photos the bow is fitted from."""
MIN_RADIUS_M = 15.0
"""Smallest block (90th percentile of the photos' distance from its centre), metres."""
NADIR_DEG = 10.0
"""A photo is nadir when its gimbal pitch (else its model orientation) is this close to
straight down, degrees."""


@dataclass(frozen=True)
class Bow:
    """The fitted bow of a nadir block.

    Attributes:
        bow_m: height of the bow over ``radius_m`` (``slope_per_m * radius_m**2 / 2``),
            metres; + when the cameras lean outward from the centre, - inward.
        slope_per_m: radial lean per metre from the centre, radians per metre.
        radius_m: the block's radius (90th percentile of the photos' distance), metres.
        photos: nadir photos used.
    """

    bow_m: float
    slope_per_m: float
    radius_m: float
    photos: int


def nadir_bow(
    centres_m: np.ndarray, directions: np.ndarray, gimbal_pitch_deg: np.ndarray | None = None
) -> Bow | None:
    """The bow of the (N, 3) camera centres' block from their (N, 3) unit viewing directions
    (site frame, z up, metres); None with too few nadir photos or too small a block.

    Args:
        gimbal_pitch_deg: (N,) XMP gimbal pitch per photo (-90 = straight down; NaN: none):
            the photos whose pitch is within ``NADIR_DEG`` of -90 are used, and only they (a
            camera without a stabilised gimbal does not hang vertical). None: every photo
            whose model orientation is that close to nadir (synthetic data, tests).
    """
    C = np.asarray(centres_m, dtype=np.float64).reshape(-1, 3)
    D = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    if gimbal_pitch_deg is None:
        nadir = np.degrees(np.arccos(np.clip(-D[:, 2], -1.0, 1.0))) < NADIR_DEG
    else:
        pitch = np.asarray(gimbal_pitch_deg, dtype=np.float64).reshape(-1)
        nadir = np.isfinite(pitch) & (np.abs(pitch + 90.0) < NADIR_DEG)
    if nadir.sum() < MIN_PHOTOS:
        return None
    xy = C[nadir, :2] - C[nadir, :2].mean(axis=0)
    r = np.linalg.norm(xy, axis=1)
    radius = float(np.percentile(r, 90))
    if radius < MIN_RADIUS_M:
        return None
    lean = np.einsum("ij,ij->i", D[nadir, :2], xy / np.maximum(r, 1e-9)[:, None])
    k = float(np.sum(lean * r) / np.sum(r * r))
    return Bow(k * radius**2 / 2.0, k, radius, int(nadir.sum()))
