"""A coloured triangle mesh from an oriented, coloured cloud: screened Poisson (Open3D), cropped.

The cloud is thinned to ``voxel_m``, Poisson-reconstructed at octree ``depth``, and cropped
twice: vertices with a Poisson density below the ``density_quantile`` and vertices farther than
``max_distance_m`` from the cloud are removed (Poisson closes the surface far beyond the data;
this keeps the mesh on the cloud's footprint). Far floaters (outside the cloud's robust
bounding box) are left out first. Vertex colours come from the cloud.

Example:
    >>> import numpy as np
    >>> g = np.stack(np.meshgrid(np.linspace(0, 4, 41), np.linspace(0, 4, 41)), -1).reshape(-1, 2)
    >>> pts = np.c_[g, np.zeros(len(g))]
    >>> nrm = np.tile([0.0, 0.0, 1.0], (len(g), 1))
    >>> m = poisson_mesh(pts, nrm, np.full((len(g), 3), 128, np.uint8), voxel_m=0.1, depth=6)
    >>> bool(np.abs(m.vertices_m[:, 2]).max() < 0.05)
    True
"""

from __future__ import annotations

import numpy as np

from virtr.core.errors import InputError
from virtr.reconstruct.products import ReconMesh


def robust_box_mask(points_m: np.ndarray, q: float = 0.2, margin: float = 0.1) -> np.ndarray:
    """(N,) bool: points inside the box of the ``q`` .. ``100 - q`` percentiles per axis,
    grown by ``margin`` of its size (drops far floaters, keeps the site)."""
    lo, hi = np.percentile(points_m, [q, 100.0 - q], axis=0)
    pad = margin * (hi - lo) + 1.0
    return np.all((points_m >= lo - pad) & (points_m <= hi + pad), axis=1)


def poisson_mesh(
    points_m: np.ndarray,
    normals: np.ndarray,
    colors: np.ndarray | None,
    voxel_m: float = 0.1,
    depth: int = 10,
    density_quantile: float = 0.02,
    max_distance_m: float = 0.3,
    num_threads: int = 2,
) -> ReconMesh:
    """Poisson mesh of (N, 3) site-frame points with (N, 3) normals and (N, 3) uint8 colours.

    Raises:
        InputError: fewer than 100 points, or nothing left after cropping.
    """
    import open3d as o3d

    if len(points_m) < 100:
        raise InputError(f"a mesh needs >= 100 points, the cloud has {len(points_m)}")
    pts = np.asarray(points_m, np.float64)
    keep = robust_box_mask(pts)  # far floaters would blow up Poisson's octree
    pts = pts[keep]
    off = pts.mean(axis=0)  # Poisson works in float32 inside
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts - off))
    pcd.normals = o3d.utility.Vector3dVector(np.asarray(normals, np.float64)[keep])
    if colors is not None:
        pcd.colors = o3d.utility.Vector3dVector(np.asarray(colors, np.float64)[keep] / 255.0)
    pcd = pcd.voxel_down_sample(voxel_m)
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        mesh, dens = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(
            pcd, depth=int(depth), n_threads=int(num_threads)
        )
    dens = np.asarray(dens)
    drop = dens < np.quantile(dens, density_quantile) if density_quantile > 0 else dens < -1
    from scipy.spatial import cKDTree

    dist, _ = cKDTree(np.asarray(pcd.points)).query(np.asarray(mesh.vertices), workers=num_threads)
    far = dist > max_distance_m
    mesh.remove_vertices_by_mask(drop | far)
    mesh.remove_unreferenced_vertices()
    if len(mesh.triangles) == 0:
        raise InputError("the Poisson mesh is empty after cropping; raise mesh_max_distance_m")
    verts = np.asarray(mesh.vertices) + off
    cols = None
    if colors is not None and mesh.has_vertex_colors():
        cols = np.clip(np.rint(np.asarray(mesh.vertex_colors) * 255), 0, 255).astype(np.uint8)
    return ReconMesh(verts, np.asarray(mesh.triangles, np.int32), cols)
