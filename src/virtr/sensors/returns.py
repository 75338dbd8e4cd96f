"""Measurement model of one LiDAR return: dropout, range noise and intensity.

All functions are vectorised over N returns and take the geometry of the true hit: its range
(metres), the cosine of its incidence angle (angle between the beam and the surface normal,
0 = head-on) and its surface reflectivity (0..1).

Example:
    >>> import numpy as np
    >>> from virtr.sensors.lidar_config import LidarConfig
    >>> p = dropout_probability(LidarConfig(), np.array([10.0]), np.array([1.0]))
    >>> float(p[0])
    0.0
"""

from __future__ import annotations

import numpy as np

from virtr.sensors.lidar_config import LidarConfig


def reflectivity_table(cfg: LidarConfig) -> np.ndarray:
    """(256,) float32 reflectivity indexed by label value, from ``cfg.label_reflectivity``."""
    table = np.full(256, cfg.default_reflectivity, dtype=np.float32)
    for label, value in cfg.label_reflectivity:
        table[int(label)] = value
    return table


def dropout_probability(cfg: LidarConfig, range_m: np.ndarray, cos_inc: np.ndarray) -> np.ndarray:
    """(N,) probability in [0, 1] that a return is lost.

    Three independent causes combine as ``1 - prod(1 - p_i)``:

    - grazing incidence: ``(1 - cos(theta) / cos(start)) ** exponent`` above the start angle
      (theta = incidence angle), reaching 1 when the beam runs parallel to the surface;
    - weak echo at long range: rising quadratically from 0 at ``range_dropout_start_m`` to
      ``range_dropout_max_prob`` at ``max_range_m``;
    - a constant ``base_dropout_prob``.
    """
    if cfg.grazing_dropout_start_deg < 90.0:
        cos_start = np.float32(np.cos(np.deg2rad(cfg.grazing_dropout_start_deg)))
        g = np.clip(1.0 - cos_inc / cos_start, 0.0, 1.0)
        e = cfg.grazing_dropout_exponent
        p_graze = g * g * g if e == 3.0 else (g * g if e == 2.0 else g**e)  # pow is slow
    else:
        p_graze = np.float32(0.0)
    span = max(cfg.max_range_m - cfg.range_dropout_start_m, 1e-9)
    q = np.clip((range_m - cfg.range_dropout_start_m) / np.float32(span), 0.0, 1.0)
    p_range = cfg.range_dropout_max_prob * q * q
    keep = (1.0 - p_graze) * (1.0 - p_range) * (1.0 - cfg.base_dropout_prob)
    return (1.0 - keep).astype(np.float32, copy=False)


def intensity(
    cfg: LidarConfig,
    range_m: np.ndarray,
    cos_inc: np.ndarray,
    reflectivity: np.ndarray,
    uniform01: np.ndarray,
) -> np.ndarray:
    """(N,) float32 intensity in [0, 1]: Lambertian with an inverse-square-like falloff.

    ``I = reflectivity * cos(incidence) / (1 + (range / reference) ** 2)`` plus zero-mean
    uniform noise of standard deviation ``intensity_noise_std`` (drawn from ``uniform01``, (N,)
    samples of U[0, 1); uniform rather than Gaussian because it is cheaper), clipped to [0, 1].
    """
    s = range_m * np.float32(1.0 / cfg.intensity_reference_range_m)
    out = reflectivity * cos_inc / (1.0 + s * s)
    if cfg.intensity_noise_std > 0:
        half_width = np.float32(cfg.intensity_noise_std * np.sqrt(3.0))
        out += (2.0 * half_width) * (uniform01 - np.float32(0.5))
    return np.clip(out, 0.0, 1.0, out=out).astype(np.float32, copy=False)
