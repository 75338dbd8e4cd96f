"""Mesh helpers shared by viewers and exporters: a grid mesh of a DSM, decimation, colours.

Example:
    >>> import numpy as np
    >>> v, f = grid_mesh(np.array([0.0, 0.0]), 0.5, np.zeros((3, 4)))
    >>> v.shape, f.shape, v[-1].tolist()
    ((12, 3), (12, 3), [1.5, 1.0, 0.0])
    >>> v2, f2, _ = simplify_mesh(v, f, None, 4)
    >>> len(f2) <= 4
    True
"""

from __future__ import annotations

import numpy as np

from virtr.core.errors import InputError


def grid_mesh(
    origin_xy_m: np.ndarray, resolution_m: float, z_m: np.ndarray, stride: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Triangle mesh of a height grid (row r along +y, column c along +x).

    Args:
        origin_xy_m: (2,) map xy of cell (0, 0)'s centre, metres.
        resolution_m: cell size, metres.
        z_m: (H, W) heights, metres.
        stride: keep every ``stride``-th row and column (the last ones always).

    Returns:
        vertices (V, 3) float64 metres, triangles (F, 3) int64, counter-clockwise seen from +z.
    """
    z = np.asarray(z_m, dtype=np.float64)
    if z.ndim != 2 or min(z.shape) < 2 or stride < 1:
        raise InputError(f"grid_mesh needs an (H >= 2, W >= 2) grid and stride >= 1, got {z.shape}")
    H, W = z.shape
    rows = np.unique(np.r_[np.arange(0, H, stride), H - 1])
    cols = np.unique(np.r_[np.arange(0, W, stride), W - 1])
    cc, rr = np.meshgrid(cols, rows)
    x = origin_xy_m[0] + cc * resolution_m
    y = origin_xy_m[1] + rr * resolution_m
    v = np.column_stack([x.ravel(), y.ravel(), z[rr, cc].ravel()])
    h, w = len(rows), len(cols)
    i = np.arange(h * w).reshape(h, w)
    a, b, c, d = i[:-1, :-1].ravel(), i[:-1, 1:].ravel(), i[1:, :-1].ravel(), i[1:, 1:].ravel()
    f = np.concatenate([np.column_stack([a, b, d]), np.column_stack([a, d, c])])
    return v, f.astype(np.int64)


def simplify_mesh(
    vertices_m: np.ndarray,
    triangles: np.ndarray,
    colors: np.ndarray | None,
    max_triangles: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Quadric-error decimation (Open3D) down to at most ``max_triangles``; vertex colours
    (V, 3) uint8 are carried along. A mesh already small enough is returned as it is."""
    f = np.asarray(triangles, dtype=np.int64)
    if len(f) <= max_triangles:
        return np.asarray(vertices_m, np.float64), f, colors
    import open3d as o3d

    m = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(np.asarray(vertices_m, np.float64)),
        o3d.utility.Vector3iVector(f.astype(np.int32)),
    )
    if colors is not None:
        m.vertex_colors = o3d.utility.Vector3dVector(np.asarray(colors, np.float64) / 255.0)
    m = m.simplify_quadric_decimation(int(max_triangles))
    m.remove_unreferenced_vertices()
    v2 = np.asarray(m.vertices)
    f2 = np.asarray(m.triangles, dtype=np.int64)
    c2 = None
    if colors is not None and m.has_vertex_colors():
        c2 = np.clip(np.asarray(m.vertex_colors) * 255.0 + 0.5, 0, 255).astype(np.uint8)
    return v2, f2, c2


def orthophoto_colors(
    xy_m: np.ndarray, rgba: np.ndarray, x0_m: float, y_top_m: float, res_m: float
) -> np.ndarray:
    """(N, 3) uint8 colours of an orthophoto (H, W, 4 RGBA, north up) at map xy (N, 2).

    ``x0_m``, ``y_top_m``: map xy of the centre of pixel (0, 0) (world-file convention);
    pixels without data (alpha 0) give mid grey.
    """
    img = np.asarray(rgba)
    H, W = img.shape[:2]
    c = np.clip(np.round((xy_m[:, 0] - x0_m) / res_m).astype(int), 0, W - 1)
    r = np.clip(np.round((y_top_m - xy_m[:, 1]) / res_m).astype(int), 0, H - 1)
    px = img[r, c]
    out = px[:, :3].astype(np.uint8).copy()
    if img.shape[2] == 4:
        out[px[:, 3] == 0] = 128
    return out
