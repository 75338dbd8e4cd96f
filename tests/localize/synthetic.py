"""Seeded synthetic scenes and LiDAR sweeps for the localize tests and benchmarks.

- :func:`box_room`: points sampled on the six faces of a box room plus a few inner boxes (a
  well-conditioned scene), or :func:`flat_ground` (a degenerate one).
- :func:`synthetic_scene` / :func:`raycast_sweep`: an analytic outdoor scene (flat ground,
  axis-aligned buildings, poles) seen by an OS1-128-like spinning LiDAR (128 beams over
  +-22.5 deg, 1024 columns, 10 Hz), optionally while moving, with range noise: ~60-100 k
  returns per sweep, points in the lidar frame at their own times, like a real sensor.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from virtr.core import se3


def _face_grid(rng, lo, hi, axis, value, spacing):
    """Jittered grid points on the axis-aligned rectangle [lo, hi] at coordinate ``value``."""
    dims = [d for d in range(3) if d != axis]
    u = np.arange(lo[dims[0]], hi[dims[0]], spacing)
    v = np.arange(lo[dims[1]], hi[dims[1]], spacing)
    U, V = np.meshgrid(u, v, indexing="ij")
    p = np.zeros((U.size, 3))
    p[:, dims[0]] = U.ravel() + rng.uniform(0, spacing, U.size)
    p[:, dims[1]] = V.ravel() + rng.uniform(0, spacing, U.size)
    p[:, axis] = value
    return p


def box_surface(rng, lo, hi, spacing=0.2):
    """Points on the six faces of the box [lo, hi] (metres), about ``spacing`` apart."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    faces = [_face_grid(rng, lo, hi, a, v, spacing) for a in range(3) for v in (lo[a], hi[a])]
    return np.concatenate(faces)


def box_room(seed: int = 0, spacing: float = 0.2) -> np.ndarray:
    """(N, 3) points of a 20 x 14 x 4 m room with three inner boxes (no symmetry), metres."""
    rng = np.random.default_rng(seed)
    parts = [
        box_surface(rng, (-10, -7, 0), (10, 7, 4), spacing),
        box_surface(rng, (2, 1, 0), (4, 2.5, 1.5), spacing),
        box_surface(rng, (-6, -5, 0), (-5, -2, 2.5), spacing),
        box_surface(rng, (5, -6, 0), (8, -5.2, 1.0), spacing),
    ]
    return np.concatenate(parts)


def flat_ground(seed: int = 0, half_size_m: float = 15.0, spacing: float = 0.2) -> np.ndarray:
    """(N, 3) points of a flat square of ground at z = 0 (degenerate for registration)."""
    rng = np.random.default_rng(seed)
    lo, hi = (-half_size_m, -half_size_m, 0.0), (half_size_m, half_size_m, 0.0)
    return _face_grid(rng, np.array(lo), np.array(hi), 2, 0.0, spacing)


@dataclass(frozen=True)
class Scene:
    """An analytic world: ground z = 0, boxes (B, 2, 3) [lo, hi], poles (P, 3) x y radius."""

    boxes: np.ndarray
    poles: np.ndarray
    pole_height_m: float = 6.0


def synthetic_scene(seed: int = 0, extent_m: float = 70.0, num_boxes: int = 60) -> Scene:
    """Random buildings and poles around the origin, a clear 16 x 8 m yard in the middle."""
    rng = np.random.default_rng(seed)
    boxes = []
    while len(boxes) < num_boxes:
        size = rng.uniform([2.0, 2.0, 2.0], [14.0, 14.0, 12.0])
        c = rng.uniform(-extent_m, extent_m, 2)
        lo = np.array([c[0], c[1], 0.0])
        hi = lo + size
        if hi[0] > -8 and lo[0] < 8 and hi[1] > -4 and lo[1] < 4:
            continue
        boxes.append([lo, hi])
    poles = np.column_stack([rng.uniform(-40, 40, (40, 2)), rng.uniform(0.1, 0.4, 40)])
    poles = poles[(np.abs(poles[:, 0]) > 9) | (np.abs(poles[:, 1]) > 5)]
    return Scene(np.asarray(boxes), poles)


def _ray_hits(scene: Scene, o: np.ndarray, d: np.ndarray, max_range: float) -> np.ndarray:
    """Distance along unit rays (N, 3) from origins (N, 3) to the first hit (inf: miss)."""
    t = np.full(len(d), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        tg = -o[:, 2] / d[:, 2]
        t = np.where((tg > 0) & (d[:, 2] < 0), tg, t)
        inv = 1.0 / d
        for lo, hi in scene.boxes:
            t1, t2 = (lo - o) * inv, (hi - o) * inv
            tn = np.nanmax(np.minimum(t1, t2), axis=1)
            tf = np.nanmin(np.maximum(t1, t2), axis=1)
            hit = (tf >= tn) & (tn > 0)
            t = np.where(hit & (tn < t), tn, t)
        for x, y, r in scene.poles:
            ox, oy = o[:, 0] - x, o[:, 1] - y
            a = d[:, 0] ** 2 + d[:, 1] ** 2
            b = 2 * (ox * d[:, 0] + oy * d[:, 1])
            c = ox**2 + oy**2 - r * r
            disc = b * b - 4 * a * c
            tc = (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a)
            z = o[:, 2] + tc * d[:, 2]
            hit = (disc > 0) & (tc > 0) & (z >= 0) & (z <= scene.pole_height_m)
            t = np.where(hit & (tc < t), tc, t)
    return np.where(t <= max_range, t, np.inf)


def raycast_sweep(
    scene: Scene,
    T_world_lidar0: np.ndarray,
    twist_lidar: np.ndarray | None = None,
    rng: np.random.Generator | None = None,
    beams: int = 128,
    columns: int = 1024,
    period_s: float = 0.1,
    noise_m: float = 0.02,
    max_range_m: float = 100.0,
) -> tuple[np.ndarray, np.ndarray]:
    """One sweep of an OS1-128-like LiDAR, optionally moving.

    Args:
        scene: the world.
        T_world_lidar0: (4, 4) lidar pose at the sweep's start.
        twist_lidar: (6,) constant body twist ``(v, w)`` of the lidar during the sweep (so the
            pose at time tau is ``T_world_lidar0 @ se3.exp(tau * twist)``), or None (static).
        rng: noise source (seeded), None for no noise.
        beams, columns, period_s: the scan pattern.
        noise_m: standard deviation of the range noise, metres.
        max_range_m: longest return, metres.

    Returns:
        points_lidar_m (N, 3) in the lidar frame at each point's time, time_offset_s (N,).
    """
    el = np.deg2rad(np.linspace(-22.5, 22.5, beams))
    az = -2 * np.pi * np.arange(columns) / columns
    tau = np.arange(columns) * period_s / columns
    d = np.stack(
        [
            np.cos(az)[:, None] * np.cos(el)[None],
            np.sin(az)[:, None] * np.cos(el)[None],
            np.broadcast_to(np.sin(el)[None], (columns, beams)),
        ],
        axis=-1,
    ).reshape(-1, 3)
    times = np.repeat(tau, beams)
    if twist_lidar is None:
        T_cols = np.repeat(np.asarray(T_world_lidar0)[None], columns, axis=0)
    else:
        T_cols = np.asarray(T_world_lidar0) @ se3.exp(tau[:, None] * np.asarray(twist_lidar))
    T_pts = np.repeat(T_cols, beams, axis=0)
    o_w = T_pts[:, :3, 3]
    d_w = np.einsum("nij,nj->ni", T_pts[:, :3, :3], d)
    r = _ray_hits(scene, o_w, d_w, max_range_m)
    ok = np.isfinite(r)
    r = r[ok]
    if rng is not None:
        r = r + rng.normal(0.0, noise_m, len(r))
    return d[ok] * r[:, None], times[ok]


def distance_to_scene(scene: Scene, points_world_m: np.ndarray) -> np.ndarray:
    """(N,) distance of world points to the nearest surface of the scene, metres."""
    p = np.asarray(points_world_m, dtype=np.float64)
    d = np.abs(p[:, 2])  # the ground
    for lo, hi in scene.boxes:
        c, h = (lo + hi) / 2.0, (hi - lo) / 2.0
        q = np.abs(p - c) - h
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
        inside = -np.minimum(q.max(axis=1), 0.0)
        d = np.minimum(d, outside + inside)
    for x, y, r in scene.poles:
        radial = np.abs(np.hypot(p[:, 0] - x, p[:, 1] - y) - r)
        above = np.maximum(p[:, 2] - scene.pole_height_m, 0.0)
        d = np.minimum(d, np.hypot(radial, above))
    return d
