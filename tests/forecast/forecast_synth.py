"""A seeded synthetic route for the forecast tests: a structured stretch, then a corridor.

The world is a triangle mesh: flat ground 220 x 80 m; along x in [-10, 45] boxes of several
sizes scattered on both sides of the path and walls across it (well conditioned); along x in
[75, 220] two long parallel walls 5 m either side of the path (a corridor: the scan does not
see motion along it). The path runs along +x from 0 to 140 m at axle height. Submaps are
area-weighted samples of the same mesh (a perfect "reconstruction") cut every 5 m, 30 m
around the vertex, voxelised at 0.9 m, with normals. Built in well under a second.
"""

from __future__ import annotations

import numpy as np

from virtr.core import se3
from virtr.core.types import Submap
from virtr.localize.chain import TeachVertices
from virtr.localize.preprocess import estimate_normals, voxel_downsample

LENGTH_M = 140.0
STRUCTURED_M = (0.0, 40.0)
"""Arc-length range of the structured stretch, metres."""
CORRIDOR_M = (85.0, 140.0)
"""Arc-length range inside the corridor (its walls span x = 75..220 m), metres."""
AXLE_Z_M = 0.3


def _box(lo, hi) -> tuple[np.ndarray, np.ndarray]:
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    v = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0],
                  [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]], float)  # fmt: skip
    f = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                  [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]])  # fmt: skip
    return v, f


def world_mesh(seed: int = 0):
    """The synthetic world as a ``WorldMesh`` (labels 0)."""
    from virtr.world.model import WorldMesh

    rng = np.random.default_rng(seed)
    parts = [_box((-40.0, -40.0, -0.1), (180.0, 40.0, 0.0))]  # ground: its top face at z = 0
    for _ in range(14):  # scattered blocks beside the structured stretch
        x = rng.uniform(-10.0, 45.0)
        y = rng.choice([-1.0, 1.0]) * rng.uniform(4.0, 15.0)
        sx, sy, h = rng.uniform(1.0, 6.0), rng.uniform(1.0, 6.0), rng.uniform(1.5, 6.0)
        parts.append(_box((x, y, 0.0), (x + sx, y + sy, h)))
    parts.append(_box((-12.0, -20.0, 0.0), (-11.0, 20.0, 4.0)))  # a wall across, behind
    parts.append(_box((48.0, -20.0, 0.0), (49.0, -3.0, 4.0)))  # and ahead, beside the path
    parts.append(_box((75.0, 5.0, 0.0), (220.0, 5.5, 3.0)))  # the corridor
    parts.append(_box((75.0, -5.5, 0.0), (220.0, -5.0, 3.0)))
    v, f, n = [], [], 0
    for pv, pf in parts:
        v.append(pv)
        f.append(pf + n)
        n += len(pv)
    V, F = np.concatenate(v), np.concatenate(f).astype(np.int32)
    return WorldMesh(V, F, np.zeros((len(V), 3), np.uint8), np.zeros(len(F), np.uint8))


def sample_mesh(mesh, spacing_m: float = 0.3, seed: int = 0) -> np.ndarray:
    """(N, 3) points area-weighted on the mesh's triangles, about ``spacing_m`` apart."""
    rng = np.random.default_rng(seed)
    tri = mesh.vertices_m[mesh.triangles]  # (F, 3, 3)
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    n = rng.poisson(area / spacing_m**2)
    k = np.repeat(np.arange(len(tri)), n)
    a, b = rng.random(len(k)), rng.random(len(k))
    flip = a + b > 1
    a[flip], b[flip] = 1 - a[flip], 1 - b[flip]
    t = tri[k]
    return t[:, 0] + a[:, None] * (t[:, 1] - t[:, 0]) + b[:, None] * (t[:, 2] - t[:, 0])


def teach_route(spacing_m: float = 0.3, submap_every_m: float = 5.0):
    """(TeachVertices, submap source) of the straight route through the world."""
    x = np.arange(0.0, LENGTH_M + 1e-9, spacing_m)
    T = np.stack([se3.pose_from_xyz_yaw(float(xi), 0.0, AXLE_Z_M, 0.0) for xi in x])
    sub_every = max(1, round(submap_every_m / spacing_m))
    submap_index = (np.arange(len(x)) // sub_every) * sub_every
    V = TeachVertices.straight(T, submap_index)
    cloud = sample_mesh(world_mesh())
    cache: dict[int, Submap] = {}

    def submaps(vid: int) -> Submap:
        if vid not in cache:
            Tv = T[vid]
            d = cloud - Tv[:3, 3]
            keep = (np.hypot(d[:, 0], d[:, 1]) <= 30.0) & (d[:, 2] >= -5.0) & (d[:, 2] <= 15.0)
            p = se3.inverse(Tv)[:3, :3] @ d[keep].T
            p = p.T[voxel_downsample(p.T, 0.9)]
            normals, _ = estimate_normals(p)
            cache[vid] = Submap(vid, Tv, p.astype(np.float32), normals.astype(np.float32), 0.9)
        return cache[vid]

    return V, submaps
