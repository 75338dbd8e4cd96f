"""``grassy``: flat open grass with almost nothing on it (the paper's "Grassy Loop").

LiDAR localization failed there: a planar ground and a handful of distant trees constrain
neither translation along the ground nor yaw. Keep it feature-poor: the ~250 m rounded-rectangle
loop has no object within 30 m.
"""

from __future__ import annotations

import numpy as np

from virtr.world.model import GeoOrigin
from virtr.world.presets._common import UidCounter
from virtr.world.routes import rounded_polygon
from virtr.world.scene import SceneDescription, SnowSpec, TerrainSpec, Tree

GEO = GeoOrigin(lat_deg=43.77900, lon_deg=-79.46400, alt_m=157.0)
EXTENT = (-70.0, -50.0, 70.0, 50.0)
TREE_XY = ((-75.0, 55.0), (72.0, -56.0), (78.0, 42.0), (-20.0, -58.0))


def scene(seed: int) -> SceneDescription:
    """The grassy scene for a seed (only texture and the trees' sizes vary)."""
    rng = np.random.default_rng([seed, 404])
    uid = UidCounter()
    route = rounded_polygon([(-45, -22.5), (45, -22.5), (45, 22.5), (-45, 22.5)], 10.0)
    trees = [
        Tree(uid(), xy, 0.25, float(rng.uniform(2.0, 2.8)), float(rng.uniform(2.5, 3.5)), 3.0)
        for xy in TREE_XY
    ]
    terrain = TerrainSpec(
        base_z_m=0.0, grade_xy=(0.002, 0.0), roughness_m=0.02, roughness_scale_m=5.0,
        default_material="grass", snow=SnowSpec(0.0, 0.0, 12.0, seed), seed=seed,
    )  # fmt: skip
    return SceneDescription(
        name="grassy", seed=seed, geo_origin=GEO, extent_xy_m=EXTENT, terrain=terrain,
        objects=tuple(trees), route_xy_m=route, route_closed=True,
        notes={"site": "flat open grass, feature-poor (known failure case of LiDAR localization)"},
    )  # fmt: skip
