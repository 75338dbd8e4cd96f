"""``parking``: a paved lot of ~100 x 80 m with buildings around (modelled on UTIAS Parking).

Three double rows of perpendicular stalls and two edge rows hold seeded parked cars; lamp posts
stand on curbed islands at the row ends and along the sidewalk ring; the lot is 15 cm below the
sidewalk (curbs). The default route is a ~350 m serpentine loop through the four aisles,
>= 6 m from every car.
"""

from __future__ import annotations

import numpy as np

from virtr.world.model import GeoOrigin
from virtr.world.presets._common import UidCounter, lamps_along, parking_row, scatter_trees
from virtr.world.routes import rounded_polygon
from virtr.world.scene import Building, Pole, Region, SceneDescription, SnowSpec, TerrainSpec

GEO = GeoOrigin(lat_deg=43.78270, lon_deg=-79.46610, alt_m=155.0)
EXTENT = (-72.0, -62.0, 72.0, 62.0)
BAND_Y = (-22.5, 0.0, 22.5)
STALL_W, STALL_D = 2.6, 5.0
BAND_X0, N_BAND = -22.1, 17


def scene(seed: int) -> SceneDescription:
    """The parking scene for a seed (car occupancy, colours, jitter and trees vary)."""
    rng = np.random.default_rng([seed, 101])
    uid = UidCounter()
    objects: list = []
    free: list = []
    regions = [
        Region("rect", material="concrete", size_xy_m=(110.0, 90.0)),
        Region("rect", material="asphalt", offset_m=0.0, size_xy_m=(100.0, 80.0)),
    ]
    for yc in BAND_Y:
        for sgn, nose in ((-1.0, np.pi / 2), (1.0, -np.pi / 2)):
            cars, paint, fr = parking_row(
                uid, rng, (BAND_X0, yc + sgn * STALL_D / 2), (1.0, 0.0), N_BAND, STALL_W,
                STALL_D, nose, 0.8,
            )  # fmt: skip
            objects += cars + paint
            free += fr
        for xe in (-1.0, 1.0):
            xi = xe * (abs(BAND_X0) + 1.5)
            regions.append(Region("rect", "grass", 0.15, (xi, yc), (2.0, 9.0)))
            objects.append(Pole(uid(), (xi, yc), 0.12, 7.0, True))
    for xs, nose in ((47.0, 0.0), (-47.0, np.pi)):
        cars, paint, fr = parking_row(
            uid, rng, (xs, -29.9), (0.0, 1.0), 23, STALL_W, STALL_D, nose, 0.6
        )
        objects += cars + paint
        free += fr
    corners = [(-34, -33.75), (28, -33.75), (28, -11.25), (-28, -11.25), (-28, 11.25),
               (28, 11.25), (28, 33.75), (-34, 33.75)]  # fmt: skip
    route = rounded_polygon(corners, 6.0, closed=True)
    ring = np.array([[-52.5, -42.5], [52.5, -42.5], [52.5, 42.5], [-52.5, 42.5], [-52.5, -42.5]])
    objects += lamps_along(uid, ring, 15.0, 0.0, [(route, 6.0)])
    buildings = [
        ((-30.0, 55.0), (36.0, 14.0), 12.0, (150, 78, 60), "windows"),
        ((15.0, 55.5), (30.0, 15.0), 18.0, (150, 160, 170), "glass"),
        ((52.0, 55.0), (24.0, 12.0), 8.0, (196, 186, 160), "windows"),
        ((-35.0, -55.0), (28.0, 14.0), 9.0, (190, 180, 150), "windows"),
        ((5.0, -55.5), (34.0, 13.0), 14.0, (120, 125, 135), "glass"),
        ((45.0, -55.0), (22.0, 12.0), 7.0, (165, 90, 70), "windows"),
        ((63.0, 10.0), (14.0, 40.0), 10.0, (175, 170, 160), "windows"),
        ((-63.0, -15.0), (14.0, 30.0), 16.0, (140, 150, 160), "glass"),
        ((-63.0, 30.0), (14.0, 20.0), 8.0, (185, 120, 90), "windows"),
    ]
    for c, s, h, rgb, style in buildings:
        objects.append(Building(uid(), c, s, h, float(rng.uniform(-0.01, 0.01)), rgb, style))
    box_lines = [np.array([[-55, -45], [55, -45], [55, 45], [-55, 45], [-55, -45]], float)]
    for b in objects:
        if b.kind == "building":
            cx, cy = b.center_xy_m
            hx, hy = b.size_xy_m[0] / 2 + 1, b.size_xy_m[1] / 2 + 1
            box_lines.append(np.array([[cx - hx, cy - hy], [cx + hx, cy - hy], [cx + hx, cy + hy],
                                       [cx - hx, cy + hy], [cx - hx, cy - hy]]))  # fmt: skip
    inside = (EXTENT[0], EXTENT[1], EXTENT[2], EXTENT[3])
    keep = [(line, 0.5) for line in box_lines] + [(route, 5.0)]
    trees = scatter_trees(uid, rng, inside, 40, keep)
    # trees stay outside the sidewalk ring
    trees = [t for t in trees if abs(t.center_xy_m[0]) > 58 or abs(t.center_xy_m[1]) > 48]
    objects += trees[:12]
    terrain = TerrainSpec(
        base_z_m=0.0, grade_xy=(0.004, -0.003), roughness_m=0.01, roughness_scale_m=3.0,
        default_material="grass", default_offset_m=0.15, regions=tuple(regions),
        snow=SnowSpec(0.0, 0.0, 12.0, seed), seed=seed,
    )  # fmt: skip
    return SceneDescription(
        name="parking", seed=seed, geo_origin=GEO, extent_xy_m=EXTENT, terrain=terrain,
        objects=tuple(objects), route_xy_m=route, route_closed=True,
        free_car_slots=tuple(free), notes={"site": "paved parking lot, ~100 x 80 m"},
    )  # fmt: skip
