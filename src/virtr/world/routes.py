"""Route construction for presets: polygons with rounded corners, slalom sections.

Routes are (N, 2) map-frame xy polylines in metres, densely sampled (default 0.25 m), so a
follower can use them as waypoints directly. A closed route repeats its first point at the end.

Example:
    >>> import numpy as np
    >>> sq = rounded_polygon([(0, 0), (10, 0), (10, 10), (0, 10)], radius_m=2.0)
    >>> from virtr.core.path import arc_length
    >>> round(arc_length(sq), 1)  # 40 - 8 * 2 + 2 * pi * 2
    36.6
"""

from __future__ import annotations

import math

import numpy as np

from virtr.core.errors import ConfigError
from virtr.core.path import cumulative_arc_length, resample

ROUTE_SPACING_M = 0.25


def _arc(corner: np.ndarray, d_in: np.ndarray, d_out: np.ndarray, r: float) -> np.ndarray:
    cross = d_in[0] * d_out[1] - d_in[1] * d_out[0]
    theta = math.atan2(abs(cross), float(d_in @ d_out))
    if theta < 1e-6 or r <= 0:
        return corner[None]
    t = r * math.tan(theta / 2)
    a = corner - d_in * t
    sgn = 1.0 if cross > 0 else -1.0
    n_in = sgn * np.array([-d_in[1], d_in[0]])
    centre = a + n_in * r
    start = math.atan2(a[1] - centre[1], a[0] - centre[0])
    n = max(4, int(math.ceil(theta * r / 0.05)))
    ang = start + sgn * np.linspace(0.0, theta, n + 1)
    return np.column_stack([centre[0] + r * np.cos(ang), centre[1] + r * np.sin(ang)])


def rounded_polygon(
    corners_xy_m: list | np.ndarray,
    radius_m: float | list[float],
    closed: bool = True,
    spacing_m: float = ROUTE_SPACING_M,
) -> np.ndarray:
    """Polyline through corners with circular fillets of the given radii.

    A closed route starts and ends at the middle of the edge from corner 0 to corner 1; an open
    one starts at corner 0 and ends at the last corner (which get no fillet).

    Raises:
        ConfigError: a fillet does not fit on its edges.
    """
    c = np.asarray(corners_xy_m, dtype=np.float64)
    n = len(c)
    radii = np.broadcast_to(np.asarray(radius_m, dtype=np.float64), (n,))
    pieces: list[np.ndarray] = []
    idx = list(range(1, n)) + [0] if closed else list(range(1, n - 1))
    for i in idx:
        p, q, nx = c[i - 1], c[i], c[(i + 1) % n]
        d_in = (q - p) / np.linalg.norm(q - p)
        d_out = (nx - q) / np.linalg.norm(nx - q)
        ang = math.atan2(abs(d_in[0] * d_out[1] - d_in[1] * d_out[0]), float(d_in @ d_out))
        need = radii[i] * math.tan(ang / 2)
        if need > 0.5 * min(np.linalg.norm(q - p), np.linalg.norm(nx - q)) + 1e-9:
            raise ConfigError(f"corner {i} radius {radii[i]} m does not fit its edges")
        pieces.append(_arc(q, d_in, d_out, float(radii[i])))
    if closed:
        mid = (c[0] + c[1]) / 2
        pts = np.vstack([mid[None], *pieces, mid[None]])
    else:
        pts = np.vstack([c[:1], *pieces, c[-1:]])
    return resample(pts, spacing_m)


def add_slalom(
    route_xy_m: np.ndarray,
    s_start_m: float,
    s_end_m: float,
    amplitude_m: float,
    wavelength_m: float,
    spacing_m: float = ROUTE_SPACING_M,
) -> tuple[np.ndarray, np.ndarray]:
    """Weave a route sideways by A sin(2 pi (s - s0) / lambda) between two arc lengths.

    The amplitude ramps in and out smoothly over half a wavelength, so the heading stays
    continuous; lay the slalom on a straight stretch.

    Returns:
        route (M, 2), and (K, 2) xy of the slalom gates: points on the original line at the
        full-amplitude peaks, which the route passes at ``amplitude_m`` on alternating sides.
    """
    r = np.asarray(route_xy_m, dtype=np.float64)
    s = cumulative_arc_length(r)
    d = np.gradient(r, axis=0)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    nrm = np.column_stack([-d[:, 1], d[:, 0]])
    u = s - s_start_m
    L = s_end_m - s_start_m
    ramp = wavelength_m / 2
    env = np.clip(np.minimum(u, L - u) / ramp, 0.0, 1.0)
    env = env * env * (3 - 2 * env)
    inside = (u >= 0) & (u <= L)
    off = np.where(inside, amplitude_m * env * np.sin(2 * np.pi * u / wavelength_m), 0.0)
    out = resample(r + off[:, None] * nrm, spacing_m)
    peaks = s_start_m + wavelength_m * (0.25 + 0.5 * np.arange(int(2 * L / wavelength_m) + 1))
    peaks = peaks[(peaks - s_start_m >= ramp) & (s_end_m - peaks >= ramp)]
    gates = np.column_stack([np.interp(peaks, s, r[:, 0]), np.interp(peaks, s, r[:, 1])])
    return out, gates


def point_at(route_xy_m: np.ndarray, s_m: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """Points on the route at arc lengths ``s_m`` and the unit tangent of their segment.

    Returns:
        xy (..., 2) metres and tangent (..., 2).
    """
    r = np.asarray(route_xy_m, dtype=np.float64)
    s = cumulative_arc_length(r)
    q = np.clip(np.asarray(s_m, dtype=np.float64), 0.0, s[-1])
    i = np.clip(np.searchsorted(s, q, side="right") - 1, 0, len(r) - 2)
    seg = r[i + 1] - r[i]
    L = np.maximum(np.linalg.norm(seg, axis=-1), 1e-12)
    t = seg / L[..., None]
    xy = r[i] + t * (q - s[i])[..., None]
    return xy, t
