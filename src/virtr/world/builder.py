"""Turn a :class:`~virtr.world.scene.SceneDescription` into a :class:`~virtr.world.model.World`.

The recipe: evaluate the terrain on a regular grid (ground mesh, textured by material noise,
labelled by material / curb / snow), add every object's parts and the ground markers, then
rasterise the terrain and the objects' footprints into the heightfield.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from virtr.core.config import config_to_dict
from virtr.core.errors import ConfigError, DataError
from virtr.core.labels import SemanticLabel
from virtr.core.path import arc_length
from virtr.world.model import Heightfield, World, WorldMesh
from virtr.world.objects import Footprint, ObjectContext, Part, object_geometry
from virtr.world.primitives import grid_faces
from virtr.world.scene import SceneDescription
from virtr.world.scene_json import scene_from_dict, scene_to_dict
from virtr.world.terrain import CURB_RGB, MATERIAL_NAMES, MATERIALS, TerrainField


@dataclass(frozen=True)
class WorldConfig:
    """Resolution of a generated world (the scene itself comes from the preset and seed)."""

    ground_spacing_m: float = 0.35
    """Vertex spacing of the textured ground grid, metres."""
    heightfield_resolution_m: float = 0.2
    """Cell size of the drivable heightfield, metres."""
    margin_m: float = 10.0
    """Ground and heightfield extend this far beyond the world extent, metres."""
    facade_cell_m: float = 0.4
    """Subdivision of building facades and roofs, metres."""
    object_cell_m: float = 0.3
    """Subdivision of cars, fences, blocks and trunks, metres."""
    dome_cell_m: float = 0.4
    """Subdivision of domes, metres."""
    crown_subdivisions: int = 2
    """Icosphere subdivisions of tree crowns (2 = 320 triangles)."""

    def __post_init__(self) -> None:
        for name in ("ground_spacing_m", "heightfield_resolution_m", "facade_cell_m",
                     "object_cell_m", "dome_cell_m"):  # fmt: skip
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"WorldConfig.{name} must be a positive number, got {v}")
        if not (math.isfinite(self.margin_m) and self.margin_m >= 0):
            raise ConfigError(f"WorldConfig.margin_m must be >= 0, got {self.margin_m}")
        if not 0 <= self.crown_subdivisions <= 4:
            raise ConfigError("WorldConfig.crown_subdivisions must be in 0..4")


MARKER_RGB = {"white": (240, 240, 236), "orange": (245, 130, 30)}


def _context(scene: SceneDescription, tf: TerrainField, cfg: WorldConfig) -> ObjectContext:
    return ObjectContext(
        height_bare=lambda xy: tf.height(xy, snow=False),
        facade_cell_m=cfg.facade_cell_m,
        object_cell_m=cfg.object_cell_m,
        dome_cell_m=cfg.dome_cell_m,
        crown_subdivisions=cfg.crown_subdivisions,
        seed=scene.seed,
    )


def _ground_part(scene: SceneDescription, tf: TerrainField, cfg: WorldConfig) -> Part:
    x0, y0, x1, y1 = (
        np.asarray(scene.extent_xy_m, dtype=np.float64) + np.array([-1, -1, 1, 1]) * cfg.margin_m
    )
    s = cfg.ground_spacing_m
    nx = int(math.ceil((x1 - x0) / s)) + 1
    ny = int(math.ceil((y1 - y0) / s)) + 1
    X, Y = np.meshgrid(x0 + s * np.arange(nx), y0 + s * np.arange(ny), indexing="ij")
    xy = np.column_stack([X.ravel(), Y.ravel()])
    t = tf.evaluate(xy)
    col = tf.colors(xy, t)
    # curbs: vertices on the high side of an offset step
    off_g = t.offset_m.reshape(nx, ny)
    lo = off_g.copy()
    lo[1:] = np.minimum(lo[1:], off_g[:-1])
    lo[:-1] = np.minimum(lo[:-1], off_g[1:])
    lo[:, 1:] = np.minimum(lo[:, 1:], off_g[:, :-1])
    lo[:, :-1] = np.minimum(lo[:, :-1], off_g[:, 1:])
    curb_v = ((off_g - lo) > 0.04).ravel() & ~t.snow
    col[curb_v] = CURB_RGB * (0.92 + 0.08 * (col[curb_v].mean(axis=1, keepdims=True) / 128.0))
    f = grid_faces(nx - 1, ny - 1)
    # labels from the material and snow at quad centres (both triangles of a quad share them)
    qc = np.column_stack([(X[:-1, :-1] + s / 2).ravel(), (Y[:-1, :-1] + s / 2).ravel()])
    tq = tf.evaluate(qc)
    mat_label = np.array([int(MATERIALS[m].label) for m in MATERIAL_NAMES], dtype=np.uint8)
    lab_q = mat_label[tq.material]
    lab_q[tq.snow] = SemanticLabel.SNOW
    labels = np.concatenate([lab_q, lab_q])
    off = t.offset_m[f]
    curb_f = (off.max(axis=1) - off.min(axis=1)) > 0.04
    labels[curb_f & (labels != SemanticLabel.SNOW)] = SemanticLabel.CURB
    verts = np.column_stack([xy, t.z_m])
    return Part(verts, f, col, labels)


def marker_part(
    tf: TerrainField, markers: tuple, yaws_rad: list | None = None, color: str = "white"
) -> Part | None:
    """Flat squares (yawed like the route), 1 cm above the (snowy) ground, label MARKING.

    Returns None when there are no markers.
    """
    if not markers:
        return None
    rgb = np.asarray(MARKER_RGB.get(color, MARKER_RGB["white"]), dtype=np.float64)
    verts, faces = [], []
    for k, m in enumerate(markers):
        c = np.asarray(m.position_m, dtype=np.float64)[:2]
        yaw = float(yaws_rad[k]) if yaws_rad is not None and k < len(yaws_rad) else 0.0
        h = m.size_m / 2
        ca, sa = math.cos(yaw), math.sin(yaw)
        loc = np.array([[-h, -h], [h, -h], [h, h], [-h, h]])
        xy = loc @ np.array([[ca, sa], [-sa, ca]]) + c
        z = tf.height(xy) + 0.01
        verts.append(np.column_stack([xy, z]))
        faces.append(np.array([[0, 1, 2], [0, 2, 3]]) + 4 * k)
    v = np.concatenate(verts)
    return Part(v, np.concatenate(faces), np.tile(rgb, (len(v), 1)),
                np.full(2 * len(markers), SemanticLabel.MARKING, dtype=np.uint8))  # fmt: skip


def _rasterise(
    hf_ground: np.ndarray, origin: np.ndarray, res: float, fps: list[Footprint]
) -> np.ndarray:
    surf = hf_ground.copy()
    H, W = surf.shape
    for fp in fps:
        kind, cx, cy = fp[0], fp[1], fp[2]
        if kind == "rect":
            hx, hy, yaw = max(fp[3], 0.72 * res), max(fp[4], 0.72 * res), fp[5]
            rad = math.hypot(hx, hy)
        elif kind == "disc":
            rad = max(fp[3], 0.72 * res)
        else:
            rad = fp[3]
        c0 = max(0, int(math.floor((cx - rad - origin[0]) / res)))
        c1 = min(W, int(math.ceil((cx + rad - origin[0]) / res)) + 1)
        r0 = max(0, int(math.floor((cy - rad - origin[1]) / res)))
        r1 = min(H, int(math.ceil((cy + rad - origin[1]) / res)) + 1)
        if c0 >= c1 or r0 >= r1:
            continue
        gx, gy = np.meshgrid(
            origin[0] + res * np.arange(c0, c1), origin[1] + res * np.arange(r0, r1)
        )
        dx, dy = gx - cx, gy - cy
        if kind == "rect":
            ca, sa = math.cos(yaw), math.sin(yaw)
            inside = (np.abs(dx * ca + dy * sa) <= hx) & (np.abs(-dx * sa + dy * ca) <= hy)
            top = np.where(inside, fp[6], -np.inf)
        elif kind == "disc":
            top = np.where(dx * dx + dy * dy <= rad * rad, fp[4], -np.inf)
        elif kind == "dome":
            d2 = dx * dx + dy * dy
            top = np.where(d2 <= rad * rad, fp[4] + np.sqrt(np.maximum(rad * rad - d2, 0)), -np.inf)
        else:  # ellipsoid crown: (cx, cy, r, zc, rz)
            q = 1.0 - (dx * dx + dy * dy) / (rad * rad)
            top = np.where(q >= 0, fp[4] + fp[5] * np.sqrt(np.maximum(q, 0)), -np.inf)
        sl = surf[r0:r1, c0:c1]
        np.maximum(sl, top, out=sl)
    return surf


def build_heightfield(scene: SceneDescription, config: WorldConfig | None = None,
                      footprints: list[Footprint] | None = None) -> Heightfield:  # fmt: skip
    """The drivable heightfield of a scene (ground incl. curbs and snow; surface incl. objects).

    It covers the extent plus ``config.margin_m`` with cells of ``heightfield_resolution_m``.
    """
    cfg = config or WorldConfig()
    tf = TerrainField(scene.terrain, scene.extent_xy_m)
    if footprints is None:
        ctx = _context(scene, tf, cfg)
        footprints = [fp for o in scene.objects for fp in object_geometry(o, ctx)[1]]
    x0, y0, x1, y1 = np.asarray(scene.extent_xy_m, dtype=np.float64)
    m, r = cfg.margin_m, cfg.heightfield_resolution_m
    origin = np.array([x0 - m, y0 - m])
    W = int(math.floor((x1 - x0 + 2 * m) / r + 1e-9)) + 1
    H = int(math.floor((y1 - y0 + 2 * m) / r + 1e-9)) + 1
    gx, gy = np.meshgrid(origin[0] + r * np.arange(W), origin[1] + r * np.arange(H))
    ground = tf.height(np.column_stack([gx.ravel(), gy.ravel()])).reshape(H, W)
    surface = _rasterise(ground, origin, r, footprints)
    return Heightfield(
        origin_xy_m=origin, resolution_m=float(r), ground_z_m=ground, surface_z_m=surface
    )


def append_parts(mesh: WorldMesh, parts: list[Part]) -> WorldMesh:
    """The mesh with extra parts appended (existing triangles keep their indices)."""
    tri = mesh.triangles.astype(np.int64)
    base = Part(mesh.vertices_m, tri, mesh.vertex_colors.astype(np.float64), mesh.triangle_labels)
    return _concat([base, *parts])


def scene_of(world: World) -> SceneDescription:
    """The scene description a world was built from (kept in ``world.metadata["scene"]``).

    Raises:
        DataError: the world carries no scene description (not built by virtr.world).
    """
    d = world.metadata.get("scene")
    if not isinstance(d, dict):
        raise DataError(
            f"world {world.name!r} has no scene description in its metadata, so it cannot be "
            "changed or rebuilt; generate it with virtr.world.build_world"
        )
    return scene_from_dict(d)


def config_of(world: World) -> WorldConfig:
    """The :class:`WorldConfig` a world was built with (defaults if not recorded)."""
    d = world.metadata.get("config") or {}
    names = {f.name for f in dataclasses.fields(WorldConfig)}
    return WorldConfig(**{k: v for k, v in d.items() if k in names})


def _concat(parts: list[Part]) -> WorldMesh:
    offs = np.cumsum([0] + [len(p.vertices_m) for p in parts])
    v = np.concatenate([p.vertices_m for p in parts])
    f = np.concatenate([p.triangles + o for p, o in zip(parts, offs[:-1], strict=True)])
    c = np.concatenate([p.colors for p in parts])
    lab = np.concatenate([p.labels for p in parts])
    area2 = np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    keep = area2 > 1e-10
    return WorldMesh(
        vertices_m=v.astype(np.float64),
        triangles=f[keep].astype(np.int32),
        vertex_colors=np.clip(np.rint(c), 0, 255).astype(np.uint8),
        triangle_labels=lab[keep].astype(np.uint8),
    )


def build_from_scene(scene: SceneDescription, config: WorldConfig | None = None) -> World:
    """Build the complete world (mesh, heightfield, metadata) of a scene description."""
    cfg = config or WorldConfig()
    tf = TerrainField(scene.terrain, scene.extent_xy_m)
    ctx = _context(scene, tf, cfg)
    parts = [_ground_part(scene, tf, cfg)]
    fps: list[Footprint] = []
    for o in scene.objects:
        p, fp = object_geometry(o, ctx)
        parts.extend(p)
        fps.extend(fp)
    mp = marker_part(
        tf,
        scene.markers,
        scene.notes.get("marker_yaw_rad"),
        scene.notes.get("marker_color", "white"),
    )
    if mp is not None:
        parts.append(mp)
    mesh = _concat(parts)
    hf = build_heightfield(scene, cfg, footprints=fps)
    return assemble_world(scene, mesh, hf, cfg)


def assemble_world(
    scene: SceneDescription, mesh: WorldMesh, hf: Heightfield, cfg: WorldConfig
) -> World:
    """A :class:`World` from its parts, with metadata (counts, route length, scene, config)."""
    counts = Counter(o.kind for o in scene.objects)
    lab_counts = np.bincount(mesh.triangle_labels, minlength=len(SemanticLabel))
    route = np.asarray(scene.route_xy_m, dtype=np.float64)
    metadata = {
        "object_counts": {k: int(v) for k, v in sorted(counts.items())},
        "route_length_m": arc_length(route),
        "route_closed": bool(scene.route_closed),
        "num_vertices": int(len(mesh.vertices_m)),
        "num_triangles": int(mesh.num_triangles),
        "label_triangle_counts": {
            SemanticLabel(i).name.lower(): int(n) for i, n in enumerate(lab_counts) if n
        },
        "notes": scene.notes,
        "config": config_to_dict(cfg),
        "scene": scene_to_dict(scene),
    }
    return World(
        name=scene.name,
        seed=int(scene.seed),
        mesh=mesh,
        heightfield=hf,
        geo_origin=scene.geo_origin,
        extent_xy_m=np.asarray(scene.extent_xy_m, dtype=np.float64),
        default_route_xy_m=route,
        markers=tuple(scene.markers),
        pedestrians=tuple(scene.pedestrians),
        changes=dict(scene.changes),
        metadata=metadata,
    )
