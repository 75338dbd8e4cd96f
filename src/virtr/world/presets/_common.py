"""Helpers shared by the presets: car palette, parking rows, scattering objects clear of a route."""

from __future__ import annotations

import numpy as np

from virtr.world.scene import Car, Paint, Pole, Tree
from virtr.world.terrain import distance_to_polyline

CAR_COLORS: tuple[tuple[int, int, int], ...] = (
    (235, 235, 232), (180, 182, 186), (40, 40, 44), (110, 112, 118), (30, 50, 95),
    (150, 30, 30), (190, 175, 140), (35, 70, 50), (90, 20, 25), (200, 200, 205),
)  # fmt: skip


class UidCounter:
    """Hands out consecutive object uids, starting at 1."""

    def __init__(self) -> None:
        self._n = 0

    def __call__(self) -> int:
        self._n += 1
        return self._n


def parking_row(
    uid: UidCounter,
    rng: np.random.Generator,
    start_xy_m: tuple[float, float],
    direction_xy: tuple[float, float],
    n_stalls: int,
    stall_width_m: float,
    stall_depth_m: float,
    nose_yaw_rad: float,
    occupancy: float,
    paint_rgb: tuple[int, int, int] = (235, 235, 225),
) -> tuple[list[Car], list[Paint], list[tuple[float, float, float]]]:
    """A row of perpendicular stalls: cars (seeded occupancy), separator lines and free slots.

    ``start_xy_m`` is the middle of the row's first stall edge line; stalls advance along
    ``direction_xy``; cars point their nose at ``nose_yaw_rad`` (into the stall).
    """
    d = np.asarray(direction_xy, dtype=np.float64)
    d /= np.linalg.norm(d)
    a = np.asarray(start_xy_m, dtype=np.float64)
    nose = np.array([np.cos(nose_yaw_rad), np.sin(nose_yaw_rad)])
    cars, paint, free = [], [], []
    for k in range(n_stalls + 1):
        p = a + d * stall_width_m * k
        paint.append(
            Paint(
                uid(),
                tuple(p - nose * stall_depth_m / 2),
                tuple(p + nose * stall_depth_m / 2),
                0.12,
                paint_rgb,
            )  # fmt: skip
        )
    occupied = rng.random(n_stalls) < occupancy
    colors = rng.integers(0, len(CAR_COLORS), n_stalls)
    jit = rng.uniform(-1, 1, (n_stalls, 3)) * [0.15, 0.12, 0.05]
    for k in range(n_stalls):
        c = a + d * stall_width_m * (k + 0.5)
        yaw = nose_yaw_rad + jit[k, 2]
        if occupied[k]:
            xy = c + jit[k, 0] * nose + jit[k, 1] * d
            cars.append(Car(uid(), (float(xy[0]), float(xy[1])), float(yaw), CAR_COLORS[colors[k]]))
        else:
            free.append((float(c[0]), float(c[1]), float(nose_yaw_rad)))
    return cars, paint, free


def scatter_trees(
    uid: UidCounter,
    rng: np.random.Generator,
    box_xy_m: tuple[float, float, float, float],
    count: int,
    keep_clear: list[tuple[np.ndarray, float]],
    min_spacing_m: float = 5.0,
) -> list[Tree]:
    """Up to ``count`` trees in a box, each crown clear of given polylines/points.

    Args:
        keep_clear: (polyline (K, 2), clearance from the crown edge in metres) pairs.
    """
    x0, y0, x1, y1 = box_xy_m
    n = 40 * count + 200
    xy = np.column_stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n)])
    crown = rng.uniform(1.8, 3.2, n)
    ok = np.ones(n, dtype=bool)
    for line, clear in keep_clear:
        ok &= distance_to_polyline(line, xy) > crown + clear
    trees: list[Tree] = []
    placed: list[np.ndarray] = []
    for i in np.flatnonzero(ok):
        if len(trees) >= count:
            break
        if placed and np.min(np.linalg.norm(np.asarray(placed) - xy[i], axis=1)) < min_spacing_m:
            continue
        placed.append(xy[i])
        trunk_r, trunk_h = float(rng.uniform(0.15, 0.3)), float(rng.uniform(1.6, 2.6))
        half_h = float(crown[i] * rng.uniform(0.9, 1.3))
        xy_i = (float(xy[i, 0]), float(xy[i, 1]))
        trees.append(Tree(uid(), xy_i, trunk_r, trunk_h, float(crown[i]), half_h))
    return trees


def lamps_along(
    uid: UidCounter,
    route_xy_m: np.ndarray,
    every_m: float,
    lateral_m: float,
    keep_clear: list[tuple[np.ndarray, float]],
) -> list[Pole]:
    """Lamp posts every ``every_m`` beside a route, alternating sides, kept clear of polylines."""
    from virtr.core.path import arc_length
    from virtr.world.routes import point_at

    s = np.arange(every_m / 2, arc_length(route_xy_m), every_m)
    xy, t = point_at(route_xy_m, s)
    side = np.where(np.arange(len(s)) % 2 == 0, 1.0, -1.0)
    p = xy + side[:, None] * lateral_m * np.column_stack([-t[:, 1], t[:, 0]])
    ok = np.ones(len(p), dtype=bool)
    for line, clear in keep_clear:
        ok &= distance_to_polyline(line, p) > clear
    return [Pole(uid(), (float(x), float(y)), 0.1, 6.0, True) for x, y in p[ok]]
