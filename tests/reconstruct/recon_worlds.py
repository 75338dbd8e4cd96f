"""Small synthetic worlds for the model-backend and accuracy tests (seeded, a few k triangles).

``shed_world``: a flat 40 x 40 m ground grid (1 m cells, noise colours), a closed shed (four
walls and a roof, 8 x 8 x 4 m, centred at the origin) with a floor inside it at z = 0.3 m,
and a straight default route along y = -12 m.
"""

from __future__ import annotations

import numpy as np

from virtr.core.labels import SemanticLabel
from virtr.world.model import GeoOrigin, Heightfield, World, WorldMesh
from virtr.world.primitives import box_surface, grid_faces

SHED_HALF_M = 4.0
FLOOR_Z_M = 0.3
ROUTE_Y_M = -12.0


def _grid(x0: float, y0: float, size: float, cells: int, z: float) -> tuple[np.ndarray, ...]:
    xs = np.linspace(x0, x0 + size, cells + 1)
    A, B = np.meshgrid(xs, np.linspace(y0, y0 + size, cells + 1), indexing="ij")
    V = np.column_stack([A.ravel(), B.ravel(), np.full(A.size, z)])
    return V, grid_faces(cells, cells)  # faces up: dP/da x dP/db = +x cross +y = +z


def shed_world(seed: int = 0, half_m: float = 20.0) -> World:
    """The shed world (see the module docstring)."""
    rng = np.random.default_rng(seed)
    Vg, Fg = _grid(-half_m, -half_m, 2 * half_m, int(2 * half_m), 0.0)
    Vf, Ff = _grid(-SHED_HALF_M + 0.5, -SHED_HALF_M + 0.5, 2 * SHED_HALF_M - 1.0, 7, FLOOR_Z_M)
    Vs, Fs, *_ = box_surface((0.0, 0.0), (SHED_HALF_M, SHED_HALF_M), 0.0, 0.0, 4.0, 1.0)
    parts = [
        (Vg, Fg, SemanticLabel.GROUND),
        (Vf, Ff, SemanticLabel.UNKNOWN),
        (Vs, Fs, SemanticLabel.BUILDING),
    ]
    V, F, L, base = [], [], [], 0
    for v, f, lab in parts:
        V.append(v)
        F.append(f + base)
        L.append(np.full(len(f), lab, np.uint8))
        base += len(v)
    V = np.concatenate(V)
    mesh = WorldMesh(
        V,
        np.concatenate(F).astype(np.int32),
        rng.integers(40, 220, (len(V), 3)).astype(np.uint8),
        np.concatenate(L),
    )
    n = int(2 * half_m / 0.5) + 1
    g = np.zeros((n, n))
    hf = Heightfield(np.array([-half_m, -half_m]), 0.5, g, g.copy())
    route = np.column_stack([np.linspace(-15, 15, 31), np.full(31, ROUTE_Y_M)])
    e = np.array([-half_m, -half_m, half_m, half_m]) * 0.9
    return World("shed", seed, mesh, hf, GeoOrigin(43.78, -79.47, 150.0), e, route)
