"""Small synthetic worlds for the survey tests: a colour-noise ground grid plus a few boxes."""

from __future__ import annotations

import numpy as np

from virtr.core.labels import SemanticLabel
from virtr.world.model import GeoOrigin, Heightfield, World, WorldMesh

BOX_CORNERS = np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], float)
"""Unit-cube corners, index = x + 2 y + 4 z."""

BOX_TRIS = np.array(
    [
        t
        for q in [
            (0, 2, 3, 1),
            (4, 5, 7, 6),
            (0, 1, 5, 4),
            (2, 6, 7, 3),
            (0, 4, 6, 2),
            (1, 3, 7, 5),
        ]
        for t in ((q[0], q[1], q[2]), (q[0], q[2], q[3]))
    ]
)


def ground_grid(half_m: float = 30.0, cells: int = 60, seed: int = 0, z_m: float = 0.0):
    """(V, F, colours) of a flat square grid in z = z_m with random per-vertex colours."""
    rng = np.random.default_rng(seed)
    xs = np.linspace(-half_m, half_m, cells + 1)
    X, Y = np.meshgrid(xs, xs)
    V = np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, z_m)])
    a = (np.arange(cells)[:, None] * (cells + 1) + np.arange(cells)[None, :]).ravel()
    F = np.concatenate(
        [np.stack([a, a + 1, a + cells + 2], 1), np.stack([a, a + cells + 2, a + cells + 1], 1)]
    )
    C = rng.integers(40, 220, size=(len(V), 3)).astype(np.uint8)
    return V, F.astype(np.int32), C


def box_world(
    boxes: list[tuple[tuple[float, float, float], tuple[float, float, float]]] | None = None,
    half_m: float = 30.0,
    cells: int = 60,
    seed: int = 0,
    box_rgb: tuple[int, int, int] = (250, 250, 250),
) -> World:
    """A World: noise-coloured ground of side 2 * half_m plus axis-aligned boxes (min, size)."""
    if boxes is None:
        boxes = [((-8.0, -6.0, 0.0), (4.0, 3.0, 5.0)), ((6.0, 4.0, 0.0), (3.0, 5.0, 3.0))]
    V, F, C = ground_grid(half_m, cells, seed)
    Vs, Fs, Cs = [V], [F], [C]
    labels = [np.full(len(F), SemanticLabel.GROUND, np.uint8)]
    base = len(V)
    for lo, size in boxes:
        Vs.append(np.asarray(lo) + BOX_CORNERS * np.asarray(size))
        Fs.append(BOX_TRIS + base)
        Cs.append(np.tile(np.asarray(box_rgb, np.uint8), (8, 1)))
        labels.append(np.full(12, SemanticLabel.BUILDING, np.uint8))
        base += 8
    mesh = WorldMesh(
        np.concatenate(Vs),
        np.concatenate(Fs).astype(np.int32),
        np.concatenate(Cs),
        np.concatenate(labels),
    )
    hf = Heightfield(np.array([-half_m, -half_m]), 2 * half_m, np.zeros((2, 2)), np.zeros((2, 2)))
    route = np.array([[-20.0, -15.0], [20.0, -15.0], [20.0, 15.0]])
    return World(
        name="synthetic",
        seed=seed,
        mesh=mesh,
        heightfield=hf,
        geo_origin=GeoOrigin(43.7827, -79.4661, 155.0),
        extent_xy_m=np.array([-half_m, -half_m, half_m, half_m]) * 0.8,
        default_route_xy_m=route,
    )
