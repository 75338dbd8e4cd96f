"""GNSS and barometer readings of the survey drone: what the EXIF GPS and the XMP altitudes say.

Horizontal position = truth + a slowly varying bias + white noise per fix. The bias is a
first-order Gauss-Markov process per axis (east, north), stationary from the first photo:
``b[k+1] = phi b[k] + sqrt(1 - phi^2) sigma w[k]`` with ``phi = exp(-dt / tau)`` over the photo
timestamps, so its autocorrelation at lag ``dt`` is ``exp(-dt / tau)`` (seconds to minutes:
what a standalone receiver shows under a slowly changing satellite geometry and atmosphere).

Altitude comes from the barometer, as on DJI drones: the absolute altitude (EXIF GPSAltitude,
XMP AbsoluteAltitude) is the truth + a constant offset + a drift; the relative altitude (XMP
RelativeAltitude) is the height above the take-off point + the same drift. The drift is a
Gauss-Markov process that starts at zero at take-off (the barometer is zeroed there).

Example:
    >>> import numpy as np
    >>> from virtr.survey.realism import CameraRealism
    >>> t = np.arange(0.0, 3600.0, 4.0)
    >>> g = simulate_gnss(t, np.zeros((len(t), 3)), 0.0, CameraRealism(seed=1))
    >>> 1.0 < float(np.sqrt(np.mean(np.sum(g.error_xy_m ** 2, axis=1)))) < 3.0
    True
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from virtr.core.errors import InputError
from virtr.survey.realism import CameraRealism

GNSS_STREAM, BARO_STREAM = 101, 102
"""Sub-streams of the realism seed used for the GNSS and the barometer draws."""


@dataclass(frozen=True)
class GnssReadings:
    """What the drone's receivers report at each photo (map frame = site ENU, metres).

    Attributes:
        xyz_m: (N, 3) reported position: east / north with the GNSS error, up = barometric
            absolute altitude (truth + offset + drift).
        relative_altitude_m: (N,) barometric height above the take-off point.
        error_xy_m: (N, 2) horizontal error (reported - true), metres.
        bias_xy_m: (N, 2) the slowly varying part of ``error_xy_m``.
        baro_drift_m: (N,) barometric drift (without the absolute offset), metres.
    """

    xyz_m: np.ndarray
    relative_altitude_m: np.ndarray
    error_xy_m: np.ndarray
    bias_xy_m: np.ndarray
    baro_drift_m: np.ndarray


def gauss_markov(
    rng: np.random.Generator,
    stamps_s: np.ndarray,
    sigma: float,
    tau_s: float,
    dims: int,
    start_at_zero: bool = False,
) -> np.ndarray:
    """(N, dims) first-order Gauss-Markov samples at increasing (N,) times, seconds.

    Stationary standard deviation ``sigma`` per dimension, correlation time ``tau_s``; starts
    from its stationary distribution, or from zero with ``start_at_zero``.
    """
    t = np.asarray(stamps_s, dtype=np.float64)
    n = len(t)
    out = np.zeros((n, dims))
    if n == 0 or sigma == 0:
        return out
    w = rng.standard_normal((n, dims))
    out[0] = 0.0 if start_at_zero else sigma * w[0]
    phi = np.exp(-np.diff(t) / tau_s)
    for k in range(1, n):
        out[k] = phi[k - 1] * out[k - 1] + np.sqrt(1.0 - phi[k - 1] ** 2) * sigma * w[k]
    return out


def simulate_gnss(
    stamps_s: np.ndarray, xyz_true_m: np.ndarray, takeoff_z_m: float, realism: CameraRealism
) -> GnssReadings:
    """GNSS and barometer readings along a flight.

    Args:
        stamps_s: (N,) photo times, seconds, non-decreasing.
        xyz_true_m: (N, 3) true camera positions, map frame (site ENU), metres.
        takeoff_z_m: map height of the take-off point (where the barometer reads 0), metres.
        realism: error sizes and seed.

    Raises:
        InputError: shapes do not match or times decrease.
    """
    t = np.asarray(stamps_s, dtype=np.float64).reshape(-1)
    p = np.asarray(xyz_true_m, dtype=np.float64)
    if p.shape != (len(t), 3) or (len(t) > 1 and np.any(np.diff(t) < 0)):
        raise InputError("need (N,) non-decreasing stamps and (N, 3) positions")
    r = realism
    rng = np.random.default_rng([r.seed, GNSS_STREAM])
    bias = gauss_markov(rng, t, r.gps_bias_m / np.sqrt(2.0), r.gps_bias_time_constant_s, 2)
    noise = rng.standard_normal((len(t), 2)) * (r.gps_noise_m / np.sqrt(2.0))
    brng = np.random.default_rng([r.seed, BARO_STREAM])
    drift = gauss_markov(brng, t, r.baro_drift_m, r.baro_time_constant_s, 1, True)[:, 0]
    err = bias + noise
    xyz = p.copy()
    xyz[:, :2] += err
    xyz[:, 2] += r.baro_offset_m + drift
    rel = p[:, 2] - float(takeoff_z_m) + drift
    return GnssReadings(xyz, rel, err, bias, drift)
