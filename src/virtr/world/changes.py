"""Repeat-day changes: what differs between the teach-day world and the day of a repeat.

The changes edit the world's scene description (cars moved / added / removed, snow, grown
vegetation, walking pedestrians) and rebuild the world, recording every edit in
``World.changes``. Moved and added cars keep ``route_clearance_m`` from the default route.

Example:
    >>> from virtr.world.builder import WorldConfig
    >>> from virtr.world.presets import build_world
    >>> cfg = WorldConfig(ground_spacing_m=2.0, heightfield_resolution_m=0.5, facade_cell_m=2.0)
    >>> w = build_world("grassy", config=cfg)
    >>> r = apply_repeat_day(w, RepeatDayConfig(pedestrians=2, snow_fraction=0.3), seed=1)
    >>> len(r.pedestrians), r.changes["snow"]["fraction"]
    (2, 0.3)
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from virtr.core.config import config_to_dict
from virtr.core.errors import ConfigError
from virtr.world.builder import WorldConfig, build_from_scene, config_of, scene_of
from virtr.world.model import Pedestrian, World
from virtr.world.routes import point_at
from virtr.world.scene import Car, SnowSpec
from virtr.world.terrain import distance_to_polyline


@dataclass(frozen=True)
class RepeatDayConfig:
    """Which changes to apply on the repeat day (all off by default)."""

    cars_moved_fraction: float = 0.0
    """Share of the parked cars that are moved, 0..1."""
    car_max_displacement_m: float = 1.0
    """Largest displacement of a moved car, metres."""
    cars_added: int = 0
    """Cars parked in empty stalls (or free ground when no stall is left)."""
    cars_removed: int = 0
    """Parked cars that have left."""
    pedestrians: int = 0
    """People walking back and forth beside the route (not in the mesh)."""
    snow_fraction: float = 0.0
    """Share of the ground covered by snow, 0..1 (0 keeps the teach-day snow)."""
    snow_depth_m: float = 0.05
    """Depth of the snow where it lies, metres."""
    vegetation_scale: float = 1.0
    """Growth factor of tree crowns (radius and height), > 0."""
    route_clearance_m: float = 1.5
    """Smallest distance from the route centre line to a moved or added car, metres."""

    def __post_init__(self) -> None:
        checks = [
            (0.0 <= self.cars_moved_fraction <= 1.0, "cars_moved_fraction must be in [0, 1]"),
            (self.car_max_displacement_m >= 0, "car_max_displacement_m must be >= 0"),
            (self.cars_added >= 0 and self.cars_removed >= 0, "car counts must be >= 0"),
            (self.pedestrians >= 0, "pedestrians must be >= 0"),
            (0.0 <= self.snow_fraction <= 1.0, "snow_fraction must be in [0, 1]"),
            (self.snow_depth_m >= 0, "snow_depth_m must be >= 0"),
            (self.vegetation_scale > 0 and math.isfinite(self.vegetation_scale),
             "vegetation_scale must be > 0"),
            (self.route_clearance_m >= 0, "route_clearance_m must be >= 0"),
        ]  # fmt: skip
        for ok, msg in checks:
            if not ok:
                raise ConfigError(f"RepeatDayConfig: {msg}")


def _car_points(xy: np.ndarray, yaw: float, length: float, width: float, pad: float) -> np.ndarray:
    """(15, 2) points spread over a car's (padded) footprint."""
    u, v = np.meshgrid(np.linspace(-1, 1, 5), np.linspace(-1, 1, 3))
    loc = np.column_stack([u.ravel() * (length / 2 + pad), v.ravel() * (width / 2 + pad)])
    c, s = math.cos(yaw), math.sin(yaw)
    return loc @ np.array([[c, s], [-s, c]]) + xy


def _inside_cars(pts: np.ndarray, cars: list[Car], skip_uid: int) -> bool:
    for o in cars:
        if o.uid == skip_uid:
            continue
        d = pts - np.asarray(o.center_xy_m)
        if np.min(np.einsum("ij,ij->i", d, d)) > 36.0:
            continue
        c, s = math.cos(o.yaw_rad), math.sin(o.yaw_rad)
        lx, ly = d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c
        if np.any((np.abs(lx) <= o.length_m / 2) & (np.abs(ly) <= o.width_m / 2)):
            return True
    return False


def _car_ok(car: Car, cars: list[Car], route: np.ndarray, clear: float, world: World) -> bool:
    xy = np.asarray(car.center_xy_m)
    pts = _car_points(xy, car.yaw_rad, car.length_m, car.width_m, 0.0)
    if np.min(distance_to_polyline(route, pts)) < clear:
        return False
    if _inside_cars(_car_points(xy, car.yaw_rad, car.length_m, car.width_m, 0.1), cars, car.uid):
        return False
    return bool(np.all(world.heightfield.contains(pts)))


def _free_ground(world: World, pts: np.ndarray) -> bool:
    hf = world.heightfield
    return bool(np.all(hf.sample(pts, "surface") - hf.sample(pts, "ground") < 0.05))


def apply_repeat_day(
    world: World,
    changes: RepeatDayConfig,
    seed: int = 0,
    config: WorldConfig | None = None,
) -> World:
    """The world as found on a repeat day: edit its scene description and rebuild it.

    Args:
        world: a world built by :func:`virtr.world.build_world` (teach day).
        changes: what to change.
        seed: seed of the changes (which cars, where, pedestrians' paths).
        config: resolution of the rebuilt world; defaults to the one ``world`` was built with.

    Returns:
        The changed world; ``changes`` records removed / moved / added cars (uids and poses),
        pedestrians, snow and vegetation growth.
    """
    scene = scene_of(world)
    rng = np.random.default_rng([int(seed), 5150])
    route = np.asarray(scene.route_xy_m, dtype=np.float64)
    clear = changes.route_clearance_m
    objects = list(scene.objects)
    cars = [o for o in objects if o.kind == "car"]
    record: dict = {"seed": int(seed), "config": config_to_dict(changes)}

    # removed cars
    n_rm = min(changes.cars_removed, len(cars))
    rm = (
        set(int(cars[i].uid) for i in rng.choice(len(cars), n_rm, replace=False)) if n_rm else set()
    )
    cars = [c for c in cars if c.uid not in rm]
    record["cars_removed"] = sorted(rm)

    # moved cars
    n_mv = int(round(changes.cars_moved_fraction * len(cars)))
    moved = []
    for i in sorted(rng.choice(len(cars), n_mv, replace=False).tolist()) if n_mv else []:
        car = cars[i]
        for _ in range(40):
            ang = rng.uniform(0, 2 * np.pi)
            mag = rng.uniform(0.3, 1.0) * changes.car_max_displacement_m
            dyaw = rng.uniform(-0.08, 0.08)
            xy = np.asarray(car.center_xy_m) + mag * np.array([math.cos(ang), math.sin(ang)])
            cand = dataclasses.replace(car, center_xy_m=(float(xy[0]), float(xy[1])),
                                       yaw_rad=float(car.yaw_rad + dyaw))  # fmt: skip
            if _car_ok(cand, cars, route, clear, world):
                moved.append({"uid": int(car.uid), "from_xy_m": list(car.center_xy_m),
                              "to_xy_m": list(cand.center_xy_m), "displacement_m": float(mag),
                              "yaw_change_rad": float(dyaw)})  # fmt: skip
                cars[i] = cand
                break
    record["cars_moved"] = moved
    record["cars_moved_requested"] = n_mv

    # added cars: empty stalls first, then free ground
    uid = scene.next_uid()
    added: list[dict] = []
    slots = list(scene.free_car_slots)
    order = rng.permutation(len(slots)).tolist()
    used = set()
    for k in order:
        if len(added) >= changes.cars_added:
            break
        x, y, yaw = slots[k]
        cand = Car(uid, (float(x), float(y)), float(yaw), _color(rng))
        if _car_ok(cand, cars, route, clear, world) and _free_ground(
            world, _car_points(np.array([x, y]), yaw, 4.5, 1.8, 0.2)
        ):
            cars.append(cand)
            added.append({"uid": uid, "xy_m": [x, y], "yaw_rad": yaw, "where": "stall"})
            used.add(k)
            uid += 1
    e = np.asarray(scene.extent_xy_m)
    tries = 0
    while len(added) < changes.cars_added and tries < 400:
        tries += 1
        xy = rng.uniform(e[:2], e[2:])
        yaw = float(rng.uniform(-np.pi, np.pi))
        cand = Car(uid, (float(xy[0]), float(xy[1])), yaw, _color(rng))
        pts = _car_points(xy, yaw, 4.5, 1.8, 0.5)
        if np.min(distance_to_polyline(route, pts)) < max(clear, 3.0):
            continue
        if _free_ground(world, pts) and _car_ok(cand, cars, route, clear, world):
            cars.append(cand)
            added.append({"uid": uid, "xy_m": [float(xy[0]), float(xy[1])], "yaw_rad": yaw,
                          "where": "free ground"})  # fmt: skip
            uid += 1
    record["cars_added"] = added
    record["cars_added_requested"] = int(changes.cars_added)
    free = tuple(s for k, s in enumerate(slots) if k not in used)

    # vegetation growth
    others = [o for o in objects if o.kind != "car"]
    if changes.vegetation_scale != 1.0:
        f = changes.vegetation_scale
        others = [
            dataclasses.replace(o, crown_radius_m=o.crown_radius_m * f,
                                crown_half_height_m=o.crown_half_height_m * f)
            if o.kind == "tree" else o
            for o in others
        ]  # fmt: skip
    record["vegetation_scale"] = float(changes.vegetation_scale)
    record["trees_scaled"] = (
        sum(o.kind == "tree" for o in others) if changes.vegetation_scale != 1 else 0
    )

    # snow: a lower threshold of the same pattern, so teach-day patches stay covered
    terrain = scene.terrain
    if changes.snow_fraction > 0:
        old = terrain.snow
        snow = SnowSpec(max(changes.snow_fraction, old.fraction),
                        max(changes.snow_depth_m, old.depth_m), old.scale_m, old.seed)  # fmt: skip
        terrain = dataclasses.replace(terrain, snow=snow)
    record["snow"] = dataclasses.asdict(terrain.snow)

    # pedestrians walking beside the route
    peds = []
    L = float(np.sum(np.linalg.norm(np.diff(route, axis=0), axis=1)))
    for _ in range(changes.pedestrians):
        for _try in range(30):
            s0 = rng.uniform(0, max(L - 20.0, 1.0))
            s = np.linspace(s0, s0 + rng.uniform(8.0, 20.0), 6)
            xy, t = point_at(route, s)
            lat = rng.choice([-1.0, 1.0]) * rng.uniform(2.5, 4.5)
            path = xy + lat * np.column_stack([-t[:, 1], t[:, 0]])
            if _free_ground(world, path) and np.min(distance_to_polyline(route, path)) > 2.0:
                peds.append(Pedestrian(path, float(rng.uniform(0.9, 1.5)), 0.25, 1.75,
                                       float(rng.uniform(0.0, 30.0))))  # fmt: skip
                break
    record["pedestrians"] = len(peds)
    if scene.changes:
        record["previous"] = scene.changes

    # keep the scene order (so an empty change rebuilds the same mesh); new cars go last
    by_uid = {o.uid: o for o in others + cars}
    kept = [by_uid[o.uid] for o in objects if o.uid in by_uid]
    kept_uids = {o.uid for o in kept}
    new_objects = kept + [c for c in cars if c.uid not in kept_uids]
    new_scene = dataclasses.replace(
        scene,
        objects=tuple(new_objects),
        terrain=terrain,
        free_car_slots=free,
        pedestrians=tuple(scene.pedestrians) + tuple(peds),
        changes=record,
    )
    return build_from_scene(new_scene, config or config_of(world))


def _color(rng: np.random.Generator) -> tuple[int, int, int]:
    from virtr.world.presets._common import CAR_COLORS

    return CAR_COLORS[int(rng.integers(0, len(CAR_COLORS)))]
