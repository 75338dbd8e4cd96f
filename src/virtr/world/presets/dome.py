"""``dome``: a geodesic dome in a fenced compound on gentle grass slopes (after the Mars Dome).

The ~290 m default loop follows a gravel track with tight 3 m turns, a slalom through bollards
on the south leg, and one deliberate tight passage on the north leg: a gate pillar whose face is
``TIGHT_CLEARANCE_M`` from the Warthog's side (centre-line distance 0.69 m + clearance).
Snow patches lie on the grass; trees stand clear of the track.
"""

from __future__ import annotations

import numpy as np

from virtr.core.path import closest_points
from virtr.world.model import GeoOrigin
from virtr.world.presets._common import UidCounter, scatter_trees
from virtr.world.routes import add_slalom, rounded_polygon
from virtr.world.scene import (
    Block,
    Dome,
    Fence,
    Pole,
    Region,
    SceneDescription,
    SnowSpec,
    TerrainSpec,
)  # fmt: skip
from virtr.world.terrain import distance_to_polyline

GEO = GeoOrigin(lat_deg=43.78220, lon_deg=-79.46520, alt_m=156.0)
EXTENT = (-45.0, -40.0, 45.0, 40.0)
WARTHOG_HALF_WIDTH_M = 0.69
TIGHT_CLEARANCE_M = 0.18
DOME_C, DOME_R = (0.0, 2.0), 12.0


def scene(seed: int) -> SceneDescription:
    """The dome scene for a seed (trees, terrain bumps' texture and snow patches vary)."""
    rng = np.random.default_rng([seed, 202])
    uid = UidCounter()
    corners = [(33, -29), (33, -8), (21, -8), (21, 8), (33, 8), (33, 29), (-33, 29),
               (-33, 7), (-21, 7), (-21, -7), (-33, -7), (-33, -29)]  # fmt: skip
    radii = [4, 3, 3, 3, 3, 4, 4, 3, 3, 3, 3, 4]
    base = rounded_polygon(corners, radii, closed=True)
    # slalom on the south leg (travel east), x = -21 .. 21, y = -29
    s0, s1 = closest_points(base, np.array([[-21.0, -29.0], [21.0, -29.0]])).arc_length_m
    route, gates = add_slalom(base, float(s0), float(s1), 2.0, 14.0)
    objects: list = [Dome(uid(), DOME_C, DOME_R)]
    objects.append(Block(uid(), (0.0, DOME_C[1] - DOME_R - 1.0), (3.0, 3.0), 2.6, 0.0,
                         (200, 198, 190), "building"))  # fmt: skip
    for g in gates:
        objects.append(Pole(uid(), (float(g[0]), float(g[1])), 0.1, 1.0, False))
    # the tight gate pillar, north leg (travel west), on the right (north) side
    ph = 0.3
    py = 29.0 + WARTHOG_HALF_WIDTH_M + TIGHT_CLEARANCE_M + ph
    objects.append(Block(uid(), (0.0, py), (2 * ph, 2 * ph), 1.3, 0.0, (160, 158, 150), "pole"))
    fence_lines = [
        ((-41.0, -36.0), (41.0, -36.0), (41.0, 36.0), (-41.0, 36.0), (-41.0, -36.0)),
        ((0.0, py + ph + 0.15), (0.0, 36.0)),
        ((-14.0, -14.0), (-8.0, -19.0), (0.0, -21.0)),
    ]
    for line in fence_lines:
        objects.append(Fence(uid(), line, 1.8, 0.06))
    keep = [(route, 3.0), (np.array([DOME_C]), DOME_R + 1.5)]
    keep += [(np.asarray(line), 0.8) for line in fence_lines]
    objects += scatter_trees(uid, rng, (-52.0, -48.0, 52.0, 48.0), 26, keep, 6.0)
    terrain = TerrainSpec(
        base_z_m=0.0, grade_xy=(0.01, 0.005),
        bumps=((-25.0, 20.0, 15.0, 0.8), (25.0, -15.0, 18.0, -0.6), (30.0, 25.0, 12.0, 0.5)),
        roughness_m=0.03, roughness_scale_m=4.0, default_material="grass",
        regions=(
            Region("strip", "gravel", None, path_xy_m=tuple(map(tuple, route[::8])), width_m=3.2),
            Region("disc", "concrete", None, center_xy_m=DOME_C, radius_m=DOME_R + 2.0),
        ),
        snow=SnowSpec(0.2, 0.04, 10.0, seed), seed=seed,
    )  # fmt: skip
    tight = _tight_point(route, (0.0, py), ph)
    notes = {
        "site": "geodesic dome in a fenced compound, gentle slopes, grass and snow patches",
        "tight_point": tight,
        "slalom_gates": int(len(gates)),
        "warthog_half_width_m": WARTHOG_HALF_WIDTH_M,
    }
    return SceneDescription(
        name="dome", seed=seed, geo_origin=GEO, extent_xy_m=EXTENT, terrain=terrain,
        objects=tuple(objects), route_xy_m=route, route_closed=True, notes=notes,
    )  # fmt: skip


def _tight_point(route: np.ndarray, centre: tuple[float, float], half: float) -> dict:
    """Where the route passes the pillar: arc length, xy, centre-line distance and clearance."""
    c = np.asarray(centre)
    face = np.array([[c[0] + u, c[1] - half] for u in np.linspace(-half, half, 61)])
    d = distance_to_polyline(route, face)
    k = int(np.argmin(d))
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(route, axis=0), axis=1))])
    i = int(np.argmin(np.linalg.norm(route - face[k], axis=1)))
    return {
        "arc_length_m": float(s[i]),
        "xy_m": [float(route[i, 0]), float(route[i, 1])],
        "obstacle": "gate pillar 0.6 x 0.6 x 1.3 m (label pole)",
        "centre_line_distance_m": float(d[k]),
        "clearance_m": float(d[k] - WARTHOG_HALF_WIDTH_M),
    }
