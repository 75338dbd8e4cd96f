"""Turn a waypoint polyline into a smooth, curvature-bounded route for the pilot.

Recipe of :func:`plan_route`:

1. drop repeated waypoints (and, if ``simplify_tol_m`` > 0, simplify with Douglas-Peucker, for
   noisy dense polylines);
2. round each corner sharper than the bound with a circular arc of radius
   ``min_turn_radius_m`` tangent to both legs (a fillet that does not fit in half of each
   leg is shrunk, its radius falls below the bound, and step 3 restores the bound);
3. drive a kinematic unicycle along that reference, ``step_m`` at a time, with curvature =
   reference curvature + feedback on lateral and heading error, clamped to
   ``1 / min_turn_radius_m``: the result's curvature is bounded by construction and equals the
   fillet path wherever the fillets fit.

Example:
    >>> import numpy as np
    >>> from virtr.core import path as P
    >>> wp = np.array([[0.0, 0.0], [20.0, 0.0], [20.0, 20.0]])
    >>> route = plan_route(wp, min_turn_radius_m=3.0)
    >>> bool(P.curvature_per_m(route)[1:-1].max() <= 1 / 3.0 + 1e-3)
    True
"""

from __future__ import annotations

import numpy as np

from virtr.core import path as P
from virtr.core.errors import InputError


def _dedupe(xy: np.ndarray) -> np.ndarray:
    keep = np.concatenate([[True], np.linalg.norm(np.diff(xy, axis=0), axis=1) > 1e-6])
    return xy[keep]


def simplify(xy_m: np.ndarray, tol_m: float) -> np.ndarray:
    """Douglas-Peucker simplification of an (N, 2) polyline; ends kept."""
    xy = np.asarray(xy_m, dtype=np.float64)
    keep = np.zeros(len(xy), dtype=bool)
    keep[[0, -1]] = True
    stack = [(0, len(xy) - 1)]
    while stack:
        i, j = stack.pop()
        if j <= i + 1:
            continue
        a, b = xy[i], xy[j]
        d = b - a
        L = np.linalg.norm(d)
        seg = xy[i + 1 : j] - a
        if L < 1e-12:
            dist = np.linalg.norm(seg, axis=1)
        else:
            dist = np.abs(d[0] * seg[:, 1] - d[1] * seg[:, 0]) / L
        k = int(np.argmax(dist))
        if dist[k] > tol_m:
            m = i + 1 + k
            keep[m] = True
            stack += [(i, m), (m, j)]
    return xy[keep]


def fillet(xy_m: np.ndarray, radius_m: float, step_m: float = 0.1) -> np.ndarray:
    """Round each interior corner of an (N, 2) polyline with a tangent arc of ``radius_m``.

    Corners whose discrete curvature (turn angle / mean adjacent leg) is already <= 1 /
    ``radius_m`` are kept as they are (dense, smooth polylines pass unchanged). A fillet is shrunk
    to fit into half of each adjacent leg (its radius is then smaller).

    Returns:
        (M, 2) densely sampled polyline (points about ``step_m`` apart along the arcs).
    """
    xy = _dedupe(np.asarray(xy_m, dtype=np.float64))
    if len(xy) < 3:
        return xy
    out = [xy[0]]
    for i in range(1, len(xy) - 1):
        a, b, c = xy[i - 1], xy[i], xy[i + 1]
        u, w = b - a, c - b
        la, lb = np.linalg.norm(u), np.linalg.norm(w)
        u, w = u / la, w / lb
        turn = np.arctan2(u[0] * w[1] - u[1] * w[0], u @ w)
        if abs(turn) < 1e-6 or abs(turn) / (0.5 * (la + lb)) <= 1.0 / radius_m:
            out.append(b)  # straight, or already no sharper than the bound: keep the vertex
            continue
        # Tangent length of the fillet; at most half of each leg (the other half is the
        # neighbouring corner's).
        t = min(radius_m * np.tan(abs(turn) / 2), 0.5 * la, 0.5 * lb)
        r = t / np.tan(abs(turn) / 2)
        p0 = b - u * t
        normal = np.array([-u[1], u[0]]) * np.sign(turn)
        centre = p0 + normal * r
        n_arc = max(2, int(np.ceil(r * abs(turn) / step_m)) + 1)
        ang0 = np.arctan2(p0[1] - centre[1], p0[0] - centre[0])
        ang = ang0 + np.linspace(0.0, turn, n_arc)
        out.extend(centre + r * np.column_stack([np.cos(ang), np.sin(ang)]))
    out.append(xy[-1])
    return _dedupe(np.array(out))


def _curvature_signed(xy: np.ndarray) -> np.ndarray:
    k = P.curvature_per_m(xy)
    d = np.diff(xy, axis=0)
    cross = np.zeros(len(xy))
    cross[1:-1] = d[:-1, 0] * d[1:, 1] - d[:-1, 1] * d[1:, 0]
    return k * np.sign(cross)


def bounded_curvature_track(
    reference_xy_m: np.ndarray,
    max_curvature_per_m: float,
    step_m: float = 0.1,
    gain_length_m: float = 2.0,
) -> np.ndarray:
    """Path of a kinematic unicycle following ``reference_xy_m`` with |curvature| bounded.

    Curvature = reference curvature - (e_lat / l^2) - (2 / l) sin(e_heading), l =
    ``gain_length_m`` (critically damped in arc length), clamped to ``max_curvature_per_m``.

    Returns:
        (M, 2) points ``step_m`` apart, starting at the reference's start with its heading
        and ending at the point closest to the reference's end.
    """
    ref = P.resample(_dedupe(np.asarray(reference_xy_m, float)), step_m)
    s_ref = P.cumulative_arc_length(ref)
    kappa_ref = _curvature_signed(ref)
    head_ref = P.headings_rad(ref)
    L = s_ref[-1]
    x, y = ref[0]
    th = head_ref[0]
    pts = [(x, y)]
    progress = 0.0
    k_e, k_th = 1.0 / gain_length_m**2, 2.0 / gain_length_m
    for _ in range(int(3 * L / step_m) + 100):
        lo = int(np.searchsorted(s_ref, progress - 1.0))
        hi = int(np.searchsorted(s_ref, progress + 5.0)) + 2
        window = ref[lo:hi]
        if len(window) < 2:
            break
        cp = P.closest_points(window, np.array([[x, y]]))
        progress = max(progress, float(s_ref[lo] + cp.arc_length_m[0]))
        if progress >= L - 1e-6 or (L - progress < step_m and cp.distance_m[0] < step_m):
            break
        # Heading of the reference segment holding the projection (exact for the polyline)
        # and its curvature (mean of its end vertices), so arcs are tracked without bias.
        j = min(lo + int(cp.segment[0]), len(ref) - 2)
        e_th = P.wrap_angle(th - head_ref[j])
        k_ff = 0.5 * (kappa_ref[j] + kappa_ref[j + 1])
        kappa = k_ff - k_e * cp.lateral_m[0] - k_th * np.sin(e_th)
        kappa = float(np.clip(kappa, -max_curvature_per_m, max_curvature_per_m))
        # Exact arc of curvature kappa over step_m.
        if abs(kappa) < 1e-9:
            x, y = x + step_m * np.cos(th), y + step_m * np.sin(th)
        else:
            th1 = th + kappa * step_m
            x += (np.sin(th1) - np.sin(th)) / kappa
            y -= (np.cos(th1) - np.cos(th)) / kappa
            th = th1
        pts.append((x, y))
    return np.array(pts)


def plan_route(
    waypoints_xy_m: np.ndarray,
    min_turn_radius_m: float = 2.0,
    simplify_tol_m: float = 0.0,
    step_m: float = 0.1,
) -> np.ndarray:
    """(M, 2) smooth route through ``waypoints_xy_m`` (N, 2, map frame) with curvature
    <= 1 / ``min_turn_radius_m`` (see the module docstring), points ``step_m`` apart."""
    wp = np.asarray(waypoints_xy_m, dtype=np.float64)
    if wp.ndim != 2 or wp.shape[1] < 2 or not np.all(np.isfinite(wp)):
        raise InputError(f"waypoints must be finite (N, 2) metres, got shape {wp.shape}")
    wp = _dedupe(wp[:, :2])
    if len(wp) < 2:
        raise InputError("a route needs at least 2 distinct waypoints")
    if not min_turn_radius_m > 0:
        raise InputError(f"min_turn_radius_m must be > 0, got {min_turn_radius_m}")
    if simplify_tol_m > 0:
        wp = simplify(wp, simplify_tol_m)
    ref = fillet(wp, min_turn_radius_m, step_m / 2)
    return bounded_curvature_track(ref, 1.0 / min_turn_radius_m, step_m)
