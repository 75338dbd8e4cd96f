"""Painted ground markers beside a route (the paper's way of measuring path-tracking error).

Example:
    >>> from virtr.world.presets import build_world
    >>> from virtr.world.builder import WorldConfig
    >>> cfg = WorldConfig(ground_spacing_m=2.0, heightfield_resolution_m=1.0)
    >>> w = build_world("grassy", config=cfg)
    >>> w2 = place_markers(w, lateral_offset_m=1.0, spacing_m=50.0)
    >>> len(w2.markers), w2.mesh.num_triangles - w.mesh.num_triangles
    (5, 10)
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from virtr.core.errors import InputError
from virtr.core.path import arc_length
from virtr.world.builder import (
    MARKER_RGB,
    append_parts,
    assemble_world,
    config_of,
    marker_part,
    scene_of,
)
from virtr.world.model import Marker, World
from virtr.world.routes import point_at
from virtr.world.terrain import TerrainField


def place_markers(
    world: World,
    lateral_offset_m: float = 1.0,
    spacing_m: float = 10.0,
    size_m: float = 0.3,
    color: str = "white",
    start_m: float | None = None,
    route_xy_m: np.ndarray | None = None,
    append: bool = False,
) -> World:
    """Place square marks beside a route every ``spacing_m`` metres.

    Each mark is centred ``lateral_offset_m`` from the route (+ to the left of travel, along the
    normal of the route segment it is placed on), lies flat 1 cm above the ground, is aligned
    with the route, and enters the mesh with label MARKING and the world's ``markers``.

    Args:
        world: a world built by :func:`virtr.world.build_world`.
        lateral_offset_m: signed offset from the route, metres.
        spacing_m: arc-length spacing, metres.
        size_m: edge of the square mark, metres.
        color: ``"white"`` or ``"orange"``.
        start_m: arc length of the first mark (default ``spacing_m / 2``).
        route_xy_m: (N, 2) route; defaults to the world's default route.
        append: keep the world's existing markers (ids continue) instead of replacing them.

    Returns:
        A new world; the input is unchanged.
    """
    if not (math.isfinite(spacing_m) and spacing_m > 0):
        raise InputError(f"spacing_m must be > 0, got {spacing_m}")
    if not (math.isfinite(size_m) and size_m > 0) or not math.isfinite(lateral_offset_m):
        raise InputError("size_m must be > 0 and lateral_offset_m finite")
    if color not in MARKER_RGB:
        raise InputError(f"marker color must be one of {sorted(MARKER_RGB)}, got {color!r}")
    scene = scene_of(world)
    route = world.default_route_xy_m if route_xy_m is None else np.asarray(route_xy_m, float)
    L = arc_length(route)
    s = np.arange(spacing_m / 2 if start_m is None else float(start_m), L - 1e-6, spacing_m)
    if len(s) == 0:
        raise InputError(f"no marker fits: route length {L:.1f} m, spacing {spacing_m} m")
    xy, t = point_at(route, s)
    n = np.column_stack([-t[:, 1], t[:, 0]])
    pos = xy + lateral_offset_m * n
    tf = TerrainField(scene.terrain, scene.extent_xy_m)
    z = tf.height(pos) + 0.01
    yaw = np.arctan2(t[:, 1], t[:, 0])
    old = list(scene.markers) if append else []
    old_yaw = list(scene.notes.get("marker_yaw_rad", [])) if append else []
    first = 1 + max((m.marker_id for m in old), default=-1)
    new = [
        Marker(
            first + k,
            np.array([pos[k, 0], pos[k, 1], z[k]]),
            float(s[k]),
            float(lateral_offset_m),
            float(size_m),
        )  # fmt: skip
        for k in range(len(s))
    ]
    notes = dict(scene.notes)
    notes["marker_yaw_rad"] = old_yaw + [float(a) for a in yaw]
    notes["marker_color"] = color
    scene = dataclasses.replace(scene, markers=tuple(old + new), notes=notes)
    part = marker_part(tf, tuple(new), list(yaw), color)
    base = world.mesh
    if not append and world.markers:  # drop the old marker triangles (the last ones added)
        from virtr.world.builder import build_from_scene

        return build_from_scene(scene, config_of(world))
    mesh = append_parts(base, [part]) if part is not None else base
    out = assemble_world(scene, mesh, world.heightfield, config_of(world))
    return dataclasses.replace(out, pedestrians=world.pedestrians, changes=world.changes)
