"""Synthetic worlds for the LiDAR tests: flat ground, walls at known distances, a closed room."""

from __future__ import annotations

import numpy as np

from virtr.core.labels import SemanticLabel
from virtr.world.model import GeoOrigin, Heightfield, Pedestrian, World, WorldMesh


def quad(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two triangles (vertices (4, 3), triangles (2, 3)) of a planar quad given in order."""
    return np.asarray(corners, dtype=np.float64), np.array([[0, 1, 2], [0, 2, 3]])


def make_mesh(parts: list[tuple[np.ndarray, SemanticLabel]]) -> WorldMesh:
    """A WorldMesh from quads, each with one label."""
    verts, tris, labels = [], [], []
    for corners, label in parts:
        v, t = quad(corners)
        tris.append(t + sum(len(x) for x in verts))
        verts.append(v)
        labels.append(np.full(2, label, dtype=np.uint8))
    V = np.concatenate(verts)
    return WorldMesh(
        V, np.concatenate(tris).astype(np.int32), np.zeros((len(V), 3), np.uint8),
        np.concatenate(labels),
    )  # fmt: skip


def ground(half_m: float = 60.0, z_m: float = 0.0, cx: float = 0.0) -> tuple:
    """A square ground quad at height z, centred at (cx, 0)."""
    h = half_m
    c = [[cx - h, -h, z_m], [cx + h, -h, z_m], [cx + h, h, z_m], [cx - h, h, z_m]]
    return np.array(c), SemanticLabel.GROUND


def wall_x(x_m: float, half_y_m: float = 40.0, z0: float = -1.0, z1: float = 40.0) -> tuple:
    """A vertical wall in the plane x = x_m, facing -x."""
    c = [[x_m, -half_y_m, z0], [x_m, half_y_m, z0], [x_m, half_y_m, z1], [x_m, -half_y_m, z1]]
    return np.array(c), SemanticLabel.BUILDING


def flat_world(mesh: WorldMesh, pedestrians: tuple[Pedestrian, ...] = ()) -> World:
    """A World around ``mesh`` with a flat heightfield at z = 0 and the given pedestrians."""
    hf = Heightfield(np.array([-100.0, -100.0]), 10.0, np.zeros((21, 21)), np.zeros((21, 21)))
    return World(
        name="test",
        seed=0,
        mesh=mesh,
        heightfield=hf,
        geo_origin=GeoOrigin(43.0, -79.0, 100.0),
        extent_xy_m=np.array([-100.0, -100.0, 100.0, 100.0]),
        default_route_xy_m=np.array([[0.0, 0.0], [10.0, 0.0]]),
        pedestrians=pedestrians,
    )


def pose(x: float = 0.0, y: float = 0.0, z: float = 1.0) -> np.ndarray:
    """T_map_lidar: identity rotation at (x, y, z)."""
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def room_mesh_box(h: float = 20.0) -> WorldMesh:
    """A closed 2h-sided box around the origin: every ray hits something."""
    c = np.array([[x, y, z] for z in (-h, h) for y in (-h, h) for x in (-h, h)])
    quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    return make_mesh([(c[list(q)], SemanticLabel.BUILDING) for q in quads])
