"""Vectorised triangle-mesh primitives: subdivided boxes, cylinders, ellipsoids, hemispheres.

Every function returns vertices (V, 3) float64 in the map frame (metres) and triangles (F, 3)
int64, counter-clockwise seen from outside, plus surface coordinates for texturing where
useful. Subdivision keeps per-vertex colours able to carry texture detail.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from virtr.world.noise import hash_uniform


def grid_faces(na: int, nb: int) -> np.ndarray:
    """(2 na nb, 3) triangles of a (na + 1) x (nb + 1) vertex grid, index a * (nb + 1) + b.

    With vertex P(a, b), the triangles face along dP/da x dP/db.
    """
    a, b = np.meshgrid(np.arange(na), np.arange(nb), indexing="ij")
    v00 = (a * (nb + 1) + b).ravel()
    v10 = v00 + (nb + 1)
    v11 = v10 + 1
    v01 = v00 + 1
    return np.concatenate(
        [np.stack([v00, v10, v11], 1), np.stack([v00, v11, v01], 1)], axis=0
    ).astype(np.int64)


def _n(length: float, cell: float) -> int:
    return max(1, int(math.ceil(length / max(cell, 1e-6) - 1e-9)))


def box_surface(
    center_xy_m: tuple[float, float],
    half_xy_m: tuple[float, float],
    yaw_rad: float,
    z0_m: float,
    z1_m: float,
    cell_m: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Four walls and a roof of an oriented box (no floor), each face subdivided to ``cell_m``.

    Returns:
        vertices (V, 3), triangles (F, 3), u (V,) metres along the perimeter (walls) or local x
        (roof), v (V,) metres above ``z0_m`` (walls) or local y (roof), roof (V,) bool.
    """
    hx, hy = half_xy_m
    h = z1_m - z0_m
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    R = np.array([[c, -s], [s, c]])
    # walls walked counter-clockwise: start corner, direction (local), length
    walls = [
        ((-hx, -hy), (1.0, 0.0), 2 * hx),
        ((hx, -hy), (0.0, 1.0), 2 * hy),
        ((hx, hy), (-1.0, 0.0), 2 * hx),
        ((-hx, hy), (0.0, -1.0), 2 * hy),
    ]
    verts, faces, us, vs, roofs = [], [], [], [], []
    nv = 0
    u_start = 0.0
    nb = _n(h, cell_m)
    vv = np.linspace(0.0, h, nb + 1)
    for start, d, L in walls:
        na = _n(L, cell_m)
        uu = np.linspace(0.0, L, na + 1)
        A, B = np.meshgrid(uu, vv, indexing="ij")
        lx = start[0] + d[0] * A
        ly = start[1] + d[1] * A
        xy = np.stack([lx.ravel(), ly.ravel()], 1) @ R.T + np.asarray(center_xy_m)
        verts.append(np.column_stack([xy, z0_m + B.ravel()]))
        faces.append(grid_faces(na, nb) + nv)
        us.append(u_start + A.ravel())
        vs.append(B.ravel())
        roofs.append(np.zeros(A.size, dtype=bool))
        nv += A.size
        u_start += L
    na, nb2 = _n(2 * hx, cell_m), _n(2 * hy, cell_m)
    A, B = np.meshgrid(np.linspace(-hx, hx, na + 1), np.linspace(-hy, hy, nb2 + 1), indexing="ij")
    xy = np.stack([A.ravel(), B.ravel()], 1) @ R.T + np.asarray(center_xy_m)
    verts.append(np.column_stack([xy, np.full(A.size, z1_m)]))
    faces.append(grid_faces(na, nb2) + nv)
    us.append(A.ravel())
    vs.append(B.ravel())
    roofs.append(np.ones(A.size, dtype=bool))
    return (
        np.concatenate(verts),
        np.concatenate(faces),
        np.concatenate(us),
        np.concatenate(vs),
        np.concatenate(roofs),
    )


def cylinder_surface(
    center_xy_m: tuple[float, float],
    radius_m: float,
    z0_m: float,
    z1_m: float,
    n_seg: int = 10,
    cell_m: float = 0.5,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Side and top cap of a vertical cylinder.

    Returns:
        vertices (V, 3), triangles (F, 3), u (V,) arc length around (m), v (V,) height above
        ``z0_m`` (m; the cap centre gets the full height).
    """
    nb = _n(z1_m - z0_m, cell_m)
    ang = np.linspace(0.0, 2 * np.pi, n_seg + 1)
    A, B = np.meshgrid(ang, np.linspace(0.0, z1_m - z0_m, nb + 1), indexing="ij")
    cx, cy = center_xy_m
    side = np.column_stack(
        [cx + radius_m * np.cos(A.ravel()), cy + radius_m * np.sin(A.ravel()), z0_m + B.ravel()]
    )
    f_side = grid_faces(n_seg, nb)
    top_ring = np.arange(n_seg + 1) * (nb + 1) + nb
    centre = len(side)
    f_cap = np.stack([top_ring[:-1], top_ring[1:], np.full(n_seg, centre)], 1)
    verts = np.vstack([side, [[cx, cy, z1_m]]])
    u = np.append(A.ravel() * radius_m, 0.0)
    v = np.append(B.ravel(), z1_m - z0_m)
    return verts, np.vstack([f_side, f_cap]), u, v


@functools.lru_cache(maxsize=4)
def _icosphere(subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    t = (1.0 + 5**0.5) / 2.0
    v = np.array(
        [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
         [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]],
        dtype=np.float64,
    )  # fmt: skip
    f = np.array(
        [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
         [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8],
         [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]],
        dtype=np.int64,
    )  # fmt: skip
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    for _ in range(subdivisions):
        edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        uniq, inv = np.unique(edges, axis=0, return_inverse=True)
        mid = v[uniq[:, 0]] + v[uniq[:, 1]]
        mid /= np.linalg.norm(mid, axis=1, keepdims=True)
        m = inv.reshape(3, -1).T + len(v)  # midpoints of edges 01, 12, 20 per face
        v = np.vstack([v, mid])
        a, b, c = f[:, 0], f[:, 1], f[:, 2]
        m01, m12, m20 = m[:, 0], m[:, 1], m[:, 2]
        f = np.concatenate(
            [
                np.stack([a, m01, m20], 1),
                np.stack([b, m12, m01], 1),
                np.stack([c, m20, m12], 1),
                np.stack([m01, m12, m20], 1),
            ]
        )
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    flip = np.einsum("ij,ij->i", n, v[f].mean(axis=1)) < 0
    f[flip] = f[flip][:, ::-1]
    v.setflags(write=False)
    f.setflags(write=False)
    return v, f


def ellipsoid(
    center_m: tuple[float, float, float],
    radii_m: tuple[float, float, float],
    subdivisions: int = 2,
    jitter: float = 0.0,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Icosphere-based ellipsoid with optional seeded radial jitter (lumpy tree crowns).

    Returns:
        vertices (V, 3), triangles (F, 3), unit directions (V, 3) of the vertices.
    """
    v, f = _icosphere(int(subdivisions))
    r = np.ones(len(v))
    if jitter > 0:
        r = 1.0 + jitter * (2.0 * hash_uniform(np.arange(len(v)), np.zeros(len(v)), seed) - 1.0)
    verts = np.asarray(center_m) + v * r[:, None] * np.asarray(radii_m)
    return verts, f.copy(), v.copy()


def hemisphere(
    center_xy_m: tuple[float, float], radius_m: float, z0_m: float, cell_m: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Upper half of a sphere standing on z = ``z0_m``.

    Returns:
        vertices (V, 3), triangles (F, 3), latitude (V,) rad (0 at the base), longitude (V,) rad.
    """
    n_lon = max(12, int(math.ceil(2 * np.pi * radius_m / cell_m)))
    n_lat = max(4, int(math.ceil(0.5 * np.pi * radius_m / cell_m)))
    lon = np.linspace(0.0, 2 * np.pi, n_lon + 1)
    lat = np.linspace(0.0, 0.5 * np.pi, n_lat + 1)
    A, B = np.meshgrid(lon, lat, indexing="ij")
    cx, cy = center_xy_m
    verts = np.column_stack(
        [
            cx + radius_m * np.cos(B.ravel()) * np.cos(A.ravel()),
            cy + radius_m * np.cos(B.ravel()) * np.sin(A.ravel()),
            z0_m + radius_m * np.sin(B.ravel()),
        ]
    )
    return verts, grid_faces(n_lon, n_lat), B.ravel(), A.ravel()


def strip_on_ground(
    start_xy_m: np.ndarray, end_xy_m: np.ndarray, width_m: float, cell_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Flat quad strip (z = 0) from start to end, ``width_m`` wide, subdivided along its length.

    Returns:
        xy (V, 2) vertex positions, triangles (F, 3) facing +z; callers set z on the terrain.
    """
    a = np.asarray(start_xy_m, dtype=np.float64)
    b = np.asarray(end_xy_m, dtype=np.float64)
    d = b - a
    L = float(np.linalg.norm(d))
    t = d / max(L, 1e-12)
    nrm = np.array([-t[1], t[0]])
    na = _n(L, cell_m)
    s = np.linspace(0.0, L, na + 1)
    w = np.array([-width_m / 2.0, width_m / 2.0])
    S, W = np.meshgrid(s, w, indexing="ij")
    xy = a + S.ravel()[:, None] * t + W.ravel()[:, None] * nrm
    return xy, grid_faces(na, 1)
