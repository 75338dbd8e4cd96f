"""``campus``: curbed roads between large buildings, ~150 x 100 m (after a university campus).

A ring road and a U-shaped inner road carry the ~460 m default loop along their centre line;
sidewalks with lamp posts line the roads 4 m from the centre line behind 15 cm curbs; large
buildings fill the blocks; a small car park and trees fill gaps.
"""

from __future__ import annotations

import numpy as np

from virtr.world.model import GeoOrigin
from virtr.world.presets._common import UidCounter, lamps_along, parking_row
from virtr.world.routes import rounded_polygon
from virtr.world.scene import Building, Paint, Region, SceneDescription, SnowSpec, TerrainSpec, Tree

GEO = GeoOrigin(lat_deg=43.66290, lon_deg=-79.39570, alt_m=75.0)
EXTENT = (-85.0, -60.0, 85.0, 60.0)
ROAD_W, WALK_W = 8.0, 14.0


def _dashes(uid: UidCounter, line: np.ndarray, dash: float = 3.0, gap: float = 3.0) -> list:
    out = []
    for a, b in zip(line[:-1], line[1:], strict=True):
        L = float(np.linalg.norm(b - a))
        t = (b - a) / L
        for s in np.arange(6.0, L - 6.0 - dash, dash + gap):
            p, q = a + t * s, a + t * (s + dash)
            out.append(Paint(uid(), tuple(p), tuple(q), 0.12, (225, 190, 60)))
    return out


def scene(seed: int) -> SceneDescription:
    """The campus scene for a seed (parked cars, tree sizes and texture vary)."""
    rng = np.random.default_rng([seed, 303])
    uid = UidCounter()
    ring = np.array([[-62, -42], [62, -42], [62, 40], [-62, 40], [-62, -42]], float)
    u_road = np.array([[20, 40], [20, 8], [-20, 8], [-20, 40]], float)
    spurs = [np.array([[62, 0], [96, 0]], float), np.array([[-62, 0], [-96, 0]], float),
             np.array([[0, -42], [0, -71]], float)]  # fmt: skip
    roads = [ring, u_road, *spurs]
    regions = [Region("strip", "concrete", None, path_xy_m=tuple(map(tuple, r)), width_m=WALK_W)
               for r in roads]  # fmt: skip
    regions += [Region("strip", "asphalt", 0.0, path_xy_m=tuple(map(tuple, r)), width_m=ROAD_W)
                for r in roads]  # fmt: skip
    regions.append(Region("rect", "asphalt", 0.0, center_xy_m=(22.0, -17.0), size_xy_m=(9.0, 28.0)))
    corners = [(-62, -42), (62, -42), (62, 40), (20, 40), (20, 8), (-20, 8), (-20, 40), (-62, 40)]
    route = rounded_polygon(corners, 6.0, closed=True)
    objects: list = []
    for r in roads:
        objects += _dashes(uid, r)
    buildings = [
        ((-41.0, -17.0), (24.0, 30.0), 20.0, (140, 150, 160), "glass"),
        ((-41.0, 17.0), (24.0, 26.0), 14.0, (160, 84, 62), "windows"),
        ((0.0, -16.0), (30.0, 26.0), 24.0, (120, 132, 145), "glass"),
        ((0.0, 24.0), (22.0, 14.0), 10.0, (190, 178, 150), "windows"),
        ((41.0, -17.0), (22.0, 28.0), 16.0, (180, 170, 160), "windows"),
        ((42.0, 18.0), (24.0, 24.0), 22.0, (110, 125, 140), "glass"),
        ((-50.0, 54.0), (30.0, 12.0), 12.0, (170, 96, 72), "windows"),
        ((0.0, 54.5), (40.0, 12.0), 16.0, (185, 180, 170), "windows"),
        ((50.0, 54.0), (26.0, 12.0), 9.0, (150, 80, 66), "windows"),
        ((-45.0, -55.0), (30.0, 10.0), 9.0, (175, 165, 140), "windows"),
        ((30.0, -55.0), (30.0, 10.0), 12.0, (130, 140, 150), "glass"),
        ((77.0, -25.0), (14.0, 30.0), 14.0, (165, 150, 130), "windows"),
        ((77.0, 25.0), (14.0, 30.0), 10.0, (150, 90, 75), "windows"),
        ((-77.0, -25.0), (14.0, 30.0), 18.0, (125, 135, 150), "glass"),
        ((-77.0, 25.0), (14.0, 30.0), 11.0, (185, 175, 155), "windows"),
    ]
    for c, s, h, rgb, style in buildings:
        objects.append(Building(uid(), c, s, h, 0.0, rgb, style))
    cars, paint, free = parking_row(uid, rng, (22.0, -29.0), (0.0, 1.0), 9, 2.6, 5.0, 0.0, 0.7)
    objects += cars + paint
    for y in (-28.0, -20.0, -12.0, -4.0):
        xy = (-22.0, y + float(rng.uniform(-1, 1)))
        trunk_h, crown_r = float(rng.uniform(1.8, 2.4)), float(rng.uniform(2.0, 2.8))
        objects.append(Tree(uid(), xy, 0.22, trunk_h, crown_r, 2.8))
    for x in (-55.0, -35.0, 35.0, 55.0):
        objects.append(Tree(uid(), (x, 46.5 + float(rng.uniform(-0.3, 0.3))), 0.2, 2.0, 1.6, 2.2))
    objects += lamps_along(uid, route, 20.0, 5.5, [(route, 5.0)] + [(r, 5.0) for r in roads])
    terrain = TerrainSpec(
        base_z_m=0.0, grade_xy=(-0.003, 0.004), roughness_m=0.008, roughness_scale_m=3.0,
        default_material="grass", default_offset_m=0.15, regions=tuple(regions),
        snow=SnowSpec(0.0, 0.0, 12.0, seed), seed=seed,
    )  # fmt: skip
    return SceneDescription(
        name="campus", seed=seed, geo_origin=GEO, extent_xy_m=EXTENT, terrain=terrain,
        objects=tuple(objects), route_xy_m=route, route_closed=True, free_car_slots=tuple(free),
        notes={"site": "campus roads between large buildings, ~150 x 100 m"},
    )  # fmt: skip
