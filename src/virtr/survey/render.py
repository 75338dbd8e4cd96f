"""Photographs of the ground-truth mesh: ray casting with per-vertex colours and soft shading.

One ray per pixel centre is cast with Open3D's tensor ``RaycastingScene`` (Embree). A hit's
albedo interpolates the three vertex colours of the hit triangle with the barycentric
coordinates Embree reports (``primitive_uvs = (u, v)``: point = (1 - u - v) p0 + u p1 + v p2),
and is lit by ``ambient + (1 - ambient) * max(0, n . sun)`` with the triangle normal turned
towards the camera (two-sided), so shadowed faces keep their texture. Missed rays get a sky
gradient from the horizon colour (at and below the horizon) to the zenith colour. No cast
shadows, no anti-aliasing.

As in :mod:`virtr.sensors.raycast`, the mesh is shifted by its bounding-box centre before it
goes to Embree (float32), and ray origins are shifted the same way.

Example:
    >>> import numpy as np
    >>> from virtr.world.model import WorldMesh
    >>> from virtr.sensors.camera import PinholeCamera
    >>> from virtr.survey.config import RenderConfig
    >>> v = np.array([[-50.0, -50, 0], [50, -50, 0], [50, 50, 0], [-50, 50, 0]])
    >>> mesh = WorldMesh(v, np.array([[0, 1, 2], [0, 2, 3]], np.int32),
    ...                  np.full((4, 3), 200, np.uint8), np.ones(2, np.uint8))
    >>> r = SurveyRenderer(mesh, RenderConfig(ambient=1.0))
    >>> T = np.eye(4); T[:3, :3] = np.diag([1.0, -1.0, -1.0]); T[2, 3] = 10.0  # looks down
    >>> img = r.render(PinholeCamera.from_fov(60.0, 8, 6), T)
    >>> img.shape, int(img[3, 4, 0])
    ((6, 8, 3), 200)
"""

from __future__ import annotations

import math

import numpy as np

from virtr.core.errors import InputError
from virtr.core.se3 import validate_pose
from virtr.sensors.camera import OpenCVCamera, PinholeCamera
from virtr.sensors.raycast import validate_mesh
from virtr.survey.config import RenderConfig
from virtr.world.model import WorldMesh

Camera = PinholeCamera | OpenCVCamera
"""Cameras the renderer takes: one ray per pixel centre from ``camera.ray_directions()``, so
an :class:`OpenCVCamera` renders its lens distortion exactly (each distorted pixel's own ray,
the explicit inverse map; no resampling of a pinhole image)."""

INVALID_PRIMITIVE = 0xFFFFFFFF
"""Open3D's primitive id of a ray that hits nothing."""


class SurveyRenderer:
    """Renders RGB photographs of a :class:`WorldMesh` from camera poses.

    Args:
        mesh: the ground-truth mesh (map frame, metres, uint8 vertex colours).
        config: lighting and sky colours.
        num_threads: Embree threads, 0 for all cores.

    Raises:
        InputError: the mesh is empty or malformed.
    """

    def __init__(
        self, mesh: WorldMesh, config: RenderConfig | None = None, num_threads: int = 0
    ) -> None:
        import open3d as o3d

        validate_mesh(mesh)
        self.config = config or RenderConfig()
        v = np.asarray(mesh.vertices_m, dtype=np.float64)
        self.offset_m: np.ndarray = (v.min(axis=0) + v.max(axis=0)) / 2.0
        """(3,) float64 map-frame point subtracted from everything handed to Embree."""
        tri = np.ascontiguousarray(mesh.triangles, dtype=np.uint32)
        self._o3c = o3d.core
        self._scene = o3d.t.geometry.RaycastingScene(nthreads=int(num_threads))
        self._scene.add_triangles(
            o3d.core.Tensor(np.ascontiguousarray(v - self.offset_m, dtype=np.float32)),
            o3d.core.Tensor(tri),
        )
        # Per-triangle corner colours, (F, 9) uint8 = 3 corners x RGB, for one cheap gather.
        col = np.asarray(mesh.vertex_colors, dtype=np.uint8)
        self._tri_rgb = np.ascontiguousarray(col[tri.astype(np.intp)].reshape(-1, 9))
        c = self.config
        az, el = math.radians(c.sun_azimuth_deg), math.radians(c.sun_elevation_deg)
        self.sun_dir_map = np.array(
            [math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)], np.float32
        )
        """(3,) unit vector towards the sun in the map frame."""
        self._dirs_cache: tuple[Camera, np.ndarray] | None = None

    def _camera_dirs(self, camera: Camera) -> np.ndarray:
        if self._dirs_cache is None or self._dirs_cache[0] != camera:
            d = camera.ray_directions().reshape(-1, 3).astype(np.float32)
            self._dirs_cache = (camera, d)
        return self._dirs_cache[1]

    def sky(self, dirs_map: np.ndarray) -> np.ndarray:
        """(N, 3) float32 sky colours (0..255) for (N, 3) unit ray directions in the map frame."""
        c = self.config
        t = np.sqrt(np.clip(dirs_map[:, 2], 0.0, 1.0))[:, None]
        hz = np.asarray(c.sky_horizon_rgb, np.float32)
        return hz + t * (np.asarray(c.sky_zenith_rgb, np.float32) - hz)

    def render(
        self, camera: Camera, T_map_cam: np.ndarray, return_depth: bool = False
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Render one photograph.

        Args:
            camera: intrinsics (image size W x H), pinhole or with lens distortion.
            T_map_cam: (4, 4) camera pose, OpenCV/COLMAP camera frame (x right, y down,
                z forward) to the map frame.
            return_depth: also return the distance along each pixel's ray.

        Returns:
            (H, W, 3) uint8 RGB image; with ``return_depth`` also (H, W) float32 ray length
            to the hit in metres (inf where the ray sees sky).
        """
        out, depth = self.render_float(camera, T_map_cam)
        out += np.float32(0.5)  # rounds in the uint8 cast below
        img = np.clip(out, 0, 255).astype(np.uint8)
        return (img, depth) if return_depth else img

    def render_float(self, camera: Camera, T_map_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(H, W, 3) float32 radiance on the 8-bit display scale (unrounded, unclipped) and
        (H, W) float32 ray length to the hit, metres (inf for sky); see :meth:`render`."""
        T = validate_pose(T_map_cam, "T_map_cam")
        if T.ndim != 2:
            raise InputError("render takes one (4, 4) pose; loop over a trajectory")
        d_cam = self._camera_dirs(camera)
        R = T[:3, :3].astype(np.float32)
        n = len(d_cam)
        rays = np.empty((n, 6), dtype=np.float32)
        rays[:, :3] = (T[:3, 3] - self.offset_m).astype(np.float32)
        for k in range(3):  # rotate to the map frame; faster than an (N, 3) @ (3, 3) matmul
            rays[:, 3 + k] = d_cam[:, 0] * R[k, 0] + d_cam[:, 1] * R[k, 1] + d_cam[:, 2] * R[k, 2]
        ans = self._scene.cast_rays(self._o3c.Tensor.from_numpy(rays))
        prim = ans["primitive_ids"].numpy()
        hit = prim != INVALID_PRIMITIVE
        dirs = rays[:, 3:]
        # Work on every pixel (misses read triangle 0) and paint the sky over misses after:
        # cheaper than boolean-mask copies when most rays hit.
        corners = np.take(self._tri_rgb, np.where(hit, prim, 0).astype(np.intp), axis=0)
        uv = ans["primitive_uvs"].numpy()
        u, v = uv[:, 0], uv[:, 1]
        w0 = 1.0 - u - v
        normal = ans["primitive_normals"].numpy()
        facing = normal[:, 0] * dirs[:, 0] + normal[:, 1] * dirs[:, 1] + normal[:, 2] * dirs[:, 2]
        sun = self.sun_dir_map
        lam = normal[:, 0] * sun[0] + normal[:, 1] * sun[1] + normal[:, 2] * sun[2]
        lam = np.maximum(np.where(facing > 0, -lam, lam), 0.0)
        a = np.float32(self.config.ambient)
        shade = a + (1.0 - a) * lam
        out = np.empty((n, 3), dtype=np.float32)
        for ch in range(3):
            out[:, ch] = w0 * corners[:, ch] + u * corners[:, 3 + ch] + v * corners[:, 6 + ch]
        out *= shade[:, None]
        if not np.all(hit):
            out[~hit] = self.sky(dirs[~hit])
        hw = (camera.height_px, camera.width_px)
        return out.reshape(*hw, 3), ans["t_hit"].numpy().reshape(hw)
