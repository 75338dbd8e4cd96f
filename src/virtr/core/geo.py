"""WGS84 geodetic <-> local ENU (the site's map frame), exact via ECEF, pure numpy.

Example:
    >>> import numpy as np
    >>> o = (43.66, -79.39, 100.0)
    >>> enu = geodetic_to_enu(np.array([[43.66, -79.39, 110.0]]), *o)
    >>> bool(np.allclose(enu, [[0.0, 0.0, 10.0]], atol=1e-6))
    True
"""

from __future__ import annotations

import numpy as np

from virtr.core.errors import InputError

WGS84_A_M = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)


def _check_llh(llh: np.ndarray) -> np.ndarray:
    llh = np.atleast_2d(np.asarray(llh, dtype=np.float64))
    if llh.shape[-1] != 3 or not np.all(np.isfinite(llh)):
        raise InputError(f"expected finite (N, 3) lat_deg, lon_deg, alt_m, got shape {llh.shape}")
    if np.any(np.abs(llh[:, 0]) > 90.0) or np.any(np.abs(llh[:, 1]) > 180.0):
        raise InputError("latitude must be in [-90, 90] and longitude in [-180, 180] degrees")
    return llh


def geodetic_to_ecef(llh: np.ndarray) -> np.ndarray:
    """(N, 3) ECEF metres of (N, 3) WGS84 (lat_deg, lon_deg, alt_m above the ellipsoid)."""
    llh = _check_llh(llh)
    lat, lon, h = np.radians(llh[:, 0]), np.radians(llh[:, 1]), llh[:, 2]
    N = WGS84_A_M / np.sqrt(1.0 - WGS84_E2 * np.sin(lat) ** 2)
    return np.stack(
        [
            (N + h) * np.cos(lat) * np.cos(lon),
            (N + h) * np.cos(lat) * np.sin(lon),
            (N * (1.0 - WGS84_E2) + h) * np.sin(lat),
        ],
        axis=1,
    )


def ecef_to_geodetic(xyz: np.ndarray) -> np.ndarray:
    """(N, 3) WGS84 (lat_deg, lon_deg, alt_m) of (N, 3) ECEF metres (Bowring, then 3 Newton
    refinements: sub-millimetre near the Earth's surface)."""
    xyz = np.atleast_2d(np.asarray(xyz, dtype=np.float64))
    x, y, z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    lon = np.arctan2(y, x)
    p = np.hypot(x, y)
    lat = np.arctan2(z, p * (1.0 - WGS84_E2))
    for _ in range(5):
        N = WGS84_A_M / np.sqrt(1.0 - WGS84_E2 * np.sin(lat) ** 2)
        h = p / np.cos(lat) - N
        lat = np.arctan2(z, p * (1.0 - WGS84_E2 * N / (N + h)))
    N = WGS84_A_M / np.sqrt(1.0 - WGS84_E2 * np.sin(lat) ** 2)
    h = p / np.cos(lat) - N
    return np.stack([np.degrees(lat), np.degrees(lon), h], axis=1)


def _R_enu_ecef(lat_deg: float, lon_deg: float) -> np.ndarray:
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    return np.array([[-so, co, 0.0], [-sl * co, -sl * so, cl], [cl * co, cl * so, sl]])


def geodetic_to_enu(llh: np.ndarray, lat0_deg: float, lon0_deg: float, alt0_m: float) -> np.ndarray:
    """(N, 3) east, north, up metres in the ENU frame at the origin, of (N, 3) WGS84 points."""
    origin = geodetic_to_ecef(np.array([[lat0_deg, lon0_deg, alt0_m]]))[0]
    d = geodetic_to_ecef(llh) - origin
    return d @ _R_enu_ecef(lat0_deg, lon0_deg).T


def enu_to_geodetic(
    enu_m: np.ndarray, lat0_deg: float, lon0_deg: float, alt0_m: float
) -> np.ndarray:
    """(N, 3) WGS84 (lat_deg, lon_deg, alt_m) of (N, 3) ENU metres at the given origin."""
    enu = np.atleast_2d(np.asarray(enu_m, dtype=np.float64))
    if enu.shape[-1] != 3 or not np.all(np.isfinite(enu)):
        raise InputError(f"expected finite (N, 3) ENU metres, got shape {enu.shape}")
    origin = geodetic_to_ecef(np.array([[lat0_deg, lon0_deg, alt0_m]]))[0]
    return ecef_to_geodetic(enu @ _R_enu_ecef(lat0_deg, lon0_deg) + origin)
