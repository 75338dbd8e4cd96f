"""The scene description of a procedural world: terrain, object list, route.

A preset builds a :class:`SceneDescription`; :func:`virtr.world.builder.build_from_scene` turns
it into a :class:`~virtr.world.model.World`; repeat-day changes edit the description and rebuild.
Everything here is plain data that round-trips through JSON (``virtr.world.scene_json``),
so a saved world can be changed and rebuilt later.

All positions are in the map frame (site ENU, x east, y north, z up), metres; yaw is the
rotation of an object's local x axis from map x, counter-clockwise, radians.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from virtr.core.errors import ConfigError
from virtr.world.model import GeoOrigin, Marker, Pedestrian

XY = tuple[float, float]
RGB = tuple[int, int, int]


# --------------------------------------------------------------------------- terrain


@dataclass(frozen=True)
class Region:
    """An area of the ground with its own material and/or height offset (curbs, roads).

    Attributes:
        shape: ``"rect"`` (center, size, yaw), ``"disc"`` (center, radius) or ``"strip"``
            (polyline ``path_xy_m`` widened to ``width_m``).
        material: ground material name inside (see ``virtr.world.terrain.MATERIALS``), or None
            to keep the material underneath.
        offset_m: height of the ground inside above the terrain base, metres, or None to keep
            the offset underneath. A step between offsets is a curb.
        center_xy_m: centre for rect and disc, metres.
        size_xy_m: full side lengths of a rect along its local x and y, metres.
        yaw_rad: rotation of a rect, radians.
        radius_m: radius of a disc, metres.
        path_xy_m: polyline of a strip, ((x, y), ...) metres.
        width_m: full width of a strip, metres.
    """

    shape: str
    material: str | None = None
    offset_m: float | None = None
    center_xy_m: XY = (0.0, 0.0)
    size_xy_m: XY = (0.0, 0.0)
    yaw_rad: float = 0.0
    radius_m: float = 0.0
    path_xy_m: tuple[XY, ...] = ()
    width_m: float = 0.0


@dataclass(frozen=True)
class SnowSpec:
    """Snow patches: noise-shaped areas where the ground is raised and white (label SNOW).

    Attributes:
        fraction: share of the ground area covered, 0..1.
        depth_m: snow depth where covered, metres.
        scale_m: feature size of the patches, metres.
        seed: seed of the patch pattern.
    """

    fraction: float = 0.0
    depth_m: float = 0.0
    scale_m: float = 12.0
    seed: int = 0


@dataclass(frozen=True)
class TerrainSpec:
    """The bare ground as a function of map xy.

    z(x, y) = base + grade . (x, y) + sum of Gaussian bumps + roughness noise + region offset
    (+ snow depth where snow lies).

    Attributes:
        base_z_m: height at the map origin, metres.
        grade_xy: (dz/dx, dz/dy) plane slope, unitless (0.02 = 2 %).
        bumps: ((x, y, sigma, amplitude), ...) Gaussian hills (amplitude < 0: hollows), metres.
        roughness_m: amplitude of small-scale height noise, metres.
        roughness_scale_m: feature size of that noise, metres.
        default_material: material outside every region.
        default_offset_m: height offset outside every region, metres.
        regions: areas with their own material / offset, later ones on top.
        snow: snow patches.
        seed: seed of the roughness and texture noise.
    """

    base_z_m: float = 0.0
    grade_xy: XY = (0.0, 0.0)
    bumps: tuple[tuple[float, float, float, float], ...] = ()
    roughness_m: float = 0.01
    roughness_scale_m: float = 3.0
    default_material: str = "grass"
    default_offset_m: float = 0.0
    regions: tuple[Region, ...] = ()
    snow: SnowSpec = field(default_factory=SnowSpec)
    seed: int = 0


# --------------------------------------------------------------------------- objects


@dataclass(frozen=True)
class Building:
    """A box building with a windowed facade.

    Attributes:
        uid: unique id within the scene (seeds its texture).
        center_xy_m: footprint centre, metres.
        size_xy_m: footprint side lengths along local x and y, metres.
        height_m: roof height above the lowest ground under the footprint, metres.
        yaw_rad: footprint rotation, radians.
        wall_rgb: facade base colour.
        style: ``"windows"`` (punched windows), ``"glass"`` (ribbon windows) or ``"plain"``.
    """

    kind: ClassVar[str] = "building"
    uid: int
    center_xy_m: XY
    size_xy_m: XY
    height_m: float
    yaw_rad: float = 0.0
    wall_rgb: RGB = (180, 170, 150)
    style: str = "windows"


@dataclass(frozen=True)
class Block:
    """A plain box obstacle (pillar, utility cabinet, container) with a chosen label.

    Attributes:
        uid: unique id within the scene.
        center_xy_m: footprint centre, metres.
        size_xy_m: footprint side lengths along local x and y, metres.
        height_m: height above the ground, metres.
        yaw_rad: rotation, radians.
        rgb: colour.
        label: :class:`~virtr.core.labels.SemanticLabel` name, lower case.
    """

    kind: ClassVar[str] = "block"
    uid: int
    center_xy_m: XY
    size_xy_m: XY
    height_m: float
    yaw_rad: float = 0.0
    rgb: RGB = (150, 150, 145)
    label: str = "pole"


@dataclass(frozen=True)
class Car:
    """A parked car: box body plus cabin; local x points forward.

    Attributes:
        uid: unique id within the scene.
        center_xy_m: centre of the footprint, metres.
        yaw_rad: heading of the car's nose, radians.
        rgb: paint colour.
        length_m: body length, metres.
        width_m: body width, metres.
        height_m: roof height, metres.
    """

    kind: ClassVar[str] = "car"
    uid: int
    center_xy_m: XY
    yaw_rad: float
    rgb: RGB = (160, 160, 165)
    length_m: float = 4.5
    width_m: float = 1.8
    height_m: float = 1.5


@dataclass(frozen=True)
class Tree:
    """A tree: cylindrical trunk and ellipsoidal crown.

    Attributes:
        uid: unique id within the scene (seeds its crown shape and colour).
        center_xy_m: trunk position, metres.
        trunk_radius_m: trunk radius, metres.
        trunk_height_m: height of the crown's underside above ground, metres.
        crown_radius_m: horizontal semi-axis of the crown, metres.
        crown_half_height_m: vertical semi-axis of the crown, metres.
    """

    kind: ClassVar[str] = "tree"
    uid: int
    center_xy_m: XY
    trunk_radius_m: float = 0.2
    trunk_height_m: float = 2.0
    crown_radius_m: float = 2.5
    crown_half_height_m: float = 2.5


@dataclass(frozen=True)
class Pole:
    """A vertical pole (lamp post, bollard, sign post).

    Attributes:
        uid: unique id within the scene.
        center_xy_m: position, metres.
        radius_m: radius, metres.
        height_m: height, metres.
        lamp: whether it carries a lamp arm and head.
    """

    kind: ClassVar[str] = "pole"
    uid: int
    center_xy_m: XY
    radius_m: float = 0.1
    height_m: float = 6.0
    lamp: bool = True


@dataclass(frozen=True)
class Fence:
    """A fence along a polyline: thin panels with posts.

    Attributes:
        uid: unique id within the scene.
        path_xy_m: ((x, y), ...) fence line, metres.
        height_m: height, metres.
        thickness_m: panel thickness, metres.
    """

    kind: ClassVar[str] = "fence"
    uid: int
    path_xy_m: tuple[XY, ...]
    height_m: float = 1.8
    thickness_m: float = 0.06


@dataclass(frozen=True)
class Dome:
    """A hemispherical (geodesic-looking) dome building.

    Attributes:
        uid: unique id within the scene.
        center_xy_m: centre of the base circle, metres.
        radius_m: radius, metres.
    """

    kind: ClassVar[str] = "dome"
    uid: int
    center_xy_m: XY
    radius_m: float = 12.0


@dataclass(frozen=True)
class Paint:
    """A painted line on the ground (parking stall line, lane line), label MARKING.

    Attributes:
        uid: unique id within the scene.
        start_xy_m: start of the centre line, metres.
        end_xy_m: end of the centre line, metres.
        width_m: line width, metres.
        rgb: paint colour.
    """

    kind: ClassVar[str] = "paint"
    uid: int
    start_xy_m: XY
    end_xy_m: XY
    width_m: float = 0.12
    rgb: RGB = (235, 235, 225)


SceneObject = Building | Block | Car | Tree | Pole | Fence | Dome | Paint
OBJECT_TYPES: dict[str, type] = {
    c.kind: c for c in (Building, Block, Car, Tree, Pole, Fence, Dome, Paint)
}


@dataclass(frozen=True)
class SceneDescription:
    """Everything needed to build a world; edited by repeat-day changes.

    Attributes:
        name: preset name.
        seed: seed the preset was generated with.
        geo_origin: WGS84 origin of the map frame.
        extent_xy_m: (xmin, ymin, xmax, ymax) of the modelled area, metres.
        terrain: the ground.
        objects: buildings, cars, trees, poles, fences, domes, paint.
        route_xy_m: (N, 2) default route in the map frame, metres.
        route_closed: whether the route is a loop (its last point equals its first).
        free_car_slots: ((x, y, yaw), ...) empty parking stalls cars may be added to.
        markers: ground markers placed along the route.
        pedestrians: moving people (not in the mesh).
        changes: record of repeat-day changes applied so far.
        notes: preset facts for the metadata (e.g. the dome's tight point).
    """

    name: str
    seed: int
    geo_origin: GeoOrigin
    extent_xy_m: tuple[float, float, float, float]
    terrain: TerrainSpec
    objects: tuple[Any, ...]
    route_xy_m: np.ndarray
    route_closed: bool = True
    free_car_slots: tuple[tuple[float, float, float], ...] = ()
    markers: tuple[Marker, ...] = ()
    pedestrians: tuple[Pedestrian, ...] = ()
    changes: dict = field(default_factory=dict)
    notes: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        e = np.asarray(self.extent_xy_m, dtype=np.float64)
        if e.shape != (4,) or not np.all(np.isfinite(e)) or e[2] <= e[0] or e[3] <= e[1]:
            raise ConfigError(
                f"world extent must be (xmin, ymin, xmax, ymax) with xmax > xmin and "
                f"ymax > ymin, got {tuple(np.asarray(self.extent_xy_m).tolist())}; "
                "give a positive, finite extent in metres"
            )

    def objects_of(self, kind: str) -> list[Any]:
        """Objects of one kind (``"car"``, ``"tree"``, ...) in scene order."""
        return [o for o in self.objects if o.kind == kind]

    def next_uid(self) -> int:
        """A uid not used by any object yet."""
        return 1 + max((o.uid for o in self.objects), default=0)
