"""Nearest-hit ray casting against a static world mesh (Open3D RaycastingScene, Embree).

The scene is built once per mesh. Embree works in float32, so the mesh is shifted by the centre
of its bounding box before it is handed over and ray origins are shifted the same way; this
keeps hit distances accurate to well under a millimetre on sites far from the map origin.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from virtr.core.errors import InputError
from virtr.world.model import WorldMesh

INVALID_TRIANGLE = 0xFFFFFFFF
"""Triangle index reported for a ray that hits nothing."""


@dataclass(frozen=True)
class RayHits:
    """First intersections of a batch of N rays with the mesh.

    Attributes:
        t_hit_m: (N,) float32 distance along each (unit) ray to the first hit, inf for a miss.
        triangle: (N,) uint32 index of the hit triangle, :data:`INVALID_TRIANGLE` for a miss.
        normal_map: (N, 3) float32 unit geometric normal of the hit triangle in the map frame
            (unoriented: its sign follows the triangle winding); zeros for a miss.
    """

    t_hit_m: np.ndarray
    triangle: np.ndarray
    normal_map: np.ndarray


def validate_mesh(mesh: WorldMesh) -> None:
    """Check that a mesh can be ray cast.

    Raises:
        InputError: no triangles, non-finite vertices or triangle indices out of range.
    """
    if mesh.num_triangles == 0 or len(mesh.vertices_m) == 0:
        raise InputError(
            "the world mesh is empty (0 triangles); build the site's world first, e.g. "
            "`virtr world --preset parking --out SITE`"
        )
    if not np.all(np.isfinite(mesh.vertices_m)):
        raise InputError("the world mesh has NaN or inf vertices; clean the mesh first")
    tri = np.asarray(mesh.triangles)
    if tri.min() < 0 or tri.max() >= len(mesh.vertices_m):
        raise InputError(
            f"the world mesh has triangle indices outside [0, {len(mesh.vertices_m) - 1}]; "
            "check the (F, 3) triangles array against the (V, 3) vertices"
        )


class MeshRaycaster:
    """Casts rays given in the map frame against a :class:`WorldMesh`.

    Args:
        mesh: the static world mesh (map frame, metres).
        num_threads: threads Embree casts with (0: all cores). A caster that runs beside other
            work (the twin's LiDAR process) does better with 1: idle TBB workers spin.

    Raises:
        InputError: the mesh is empty or malformed.

    Example:
        >>> import numpy as np
        >>> from virtr.world.model import WorldMesh
        >>> mesh = WorldMesh(np.array([[5.0, -1, -1], [5, 1, -1], [5, 0, 2]]),
        ...                  np.array([[0, 1, 2]], np.int32), np.zeros((3, 3), np.uint8),
        ...                  np.zeros(1, np.uint8))
        >>> rc = MeshRaycaster(mesh)
        >>> hits = rc.cast(np.zeros((1, 3)), np.array([[1.0, 0.0, 0.0]], np.float32))
        >>> round(float(hits.t_hit_m[0]), 4), int(hits.triangle[0])
        (5.0, 0)
    """

    def __init__(self, mesh: WorldMesh, num_threads: int = 0) -> None:
        import open3d as o3d

        validate_mesh(mesh)
        v = np.asarray(mesh.vertices_m, dtype=np.float64)
        self.offset_m: np.ndarray = (v.min(axis=0) + v.max(axis=0)) / 2.0
        """(3,) float64 map-frame point subtracted from everything handed to Embree."""
        self._o3c = o3d.core
        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(
            o3d.core.Tensor(np.ascontiguousarray(v - self.offset_m, dtype=np.float32)),
            o3d.core.Tensor(np.ascontiguousarray(mesh.triangles, dtype=np.uint32)),
        )
        self.num_triangles = mesh.num_triangles
        self.num_threads = int(num_threads)

    def cast_buffer(self, rays: np.ndarray) -> RayHits:
        """Cast rays already packed in the shifted frame.

        Args:
            rays: (N, 6) C-contiguous float32 ``[ox, oy, oz, dx, dy, dz]`` with origins in the
                map frame minus :attr:`offset_m` and unit directions.
        """
        ans = self._scene.cast_rays(self._o3c.Tensor.from_numpy(rays), nthreads=self.num_threads)
        return RayHits(
            t_hit_m=ans["t_hit"].numpy(),
            triangle=ans["primitive_ids"].numpy(),
            normal_map=ans["primitive_normals"].numpy(),
        )

    def cast(self, origins_map_m: np.ndarray, directions_map: np.ndarray) -> RayHits:
        """Cast rays with (N, 3) or (3,) origins and (N, 3) unit directions in the map frame."""
        d = np.asarray(directions_map, dtype=np.float64)
        o = np.broadcast_to(np.asarray(origins_map_m, dtype=np.float64), d.shape)
        if d.ndim != 2 or d.shape[1] != 3:
            raise InputError(f"directions must be (N, 3), got {d.shape}")
        if not (np.all(np.isfinite(o)) and np.all(np.isfinite(d))):
            raise InputError("ray origins or directions contain NaN or inf")
        rays = np.empty((len(d), 6), dtype=np.float32)
        rays[:, :3] = o - self.offset_m
        rays[:, 3:] = d
        return self.cast_buffer(rays)
