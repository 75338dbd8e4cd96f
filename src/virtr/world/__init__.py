"""Ground-truth worlds of the digital twin: procedural presets, markers, repeat-day changes.

One call each::

    world = build_world("parking", seed=0)             # mesh, heightfield, route, metadata
    world = place_markers(world, lateral_offset_m=1.0, spacing_m=10.0)
    repeat = apply_repeat_day(world, RepeatDayConfig(cars_moved_fraction=0.2), seed=1)
    save_world(world, "SITE"); world = load_world("SITE")
    render_preview(world, "SITE/truth/preview.png")

Heavy work happens only when these are called; importing the package is cheap.
"""

from virtr.world.builder import WorldConfig, build_from_scene, build_heightfield
from virtr.world.changes import RepeatDayConfig, apply_repeat_day
from virtr.world.markers import place_markers
from virtr.world.model import GeoOrigin, Heightfield, Marker, Pedestrian, World, WorldMesh
from virtr.world.presets import PRESETS, build_scene, build_world
from virtr.world.preview import render_preview
from virtr.world.store import load_world, save_world

__all__ = [
    "PRESETS",
    "GeoOrigin",
    "Heightfield",
    "Marker",
    "Pedestrian",
    "RepeatDayConfig",
    "World",
    "WorldConfig",
    "WorldMesh",
    "apply_repeat_day",
    "build_from_scene",
    "build_heightfield",
    "build_scene",
    "build_world",
    "load_world",
    "place_markers",
    "render_preview",
    "save_world",
]
