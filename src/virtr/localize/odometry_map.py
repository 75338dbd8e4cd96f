"""The map an LT&R teach pass leaves behind: odometry clouds in the map frame, voxel-thinned.

Clouds are buffered and merged into a voxel grid every ``flush_every`` additions, so memory
stays near (mapped volume / voxel^3) however long the route.

Example:
    >>> import numpy as np
    >>> m = OdometryMap(voxel_size_m=0.5)
    >>> pts = np.random.default_rng(0).uniform(0, 10, (5000, 3))
    >>> m.add(pts, np.eye(4)); m.add(pts, np.eye(4))
    >>> n = len(m.points_map_m()); 0 < n <= 20 * 20 * 20
    True
"""

from __future__ import annotations

import numpy as np

from virtr.core.errors import InputError


def voxel_centroids(points_m: np.ndarray, voxel_size_m: float) -> np.ndarray:
    """(P, 3) float64 centroids of the points in each voxel (small_gicp's C++ voxel grid)."""
    import small_gicp

    p = np.ascontiguousarray(points_m, dtype=np.float64).reshape(-1, 3)
    if len(p) == 0 or voxel_size_m <= 0:
        return p.copy()
    return np.asarray(
        small_gicp.voxelgrid_sampling(p, float(voxel_size_m), num_threads=2).points()[:, :3],
        dtype=np.float64,
    )


class OdometryMap:
    """Accumulates clouds (base_link) at their estimated poses ``T_map_base``.

    Args:
        voxel_size_m: voxel edge of the stored map, metres.
        flush_every: clouds buffered before they are merged into the grid.
    """

    def __init__(self, voxel_size_m: float = 0.1, flush_every: int = 50) -> None:
        if not voxel_size_m > 0 or flush_every < 1:
            raise InputError("OdometryMap needs voxel_size_m > 0 and flush_every >= 1")
        self.voxel_size_m = float(voxel_size_m)
        self._every = int(flush_every)
        self._map = np.zeros((0, 3))
        self._buffer: list[np.ndarray] = []

    def add(self, points_base_m: np.ndarray, T_map_base: np.ndarray) -> None:
        """Add (N, 3) points in base_link seen from pose ``T_map_base`` (4, 4)."""
        p = np.asarray(points_base_m, dtype=np.float64).reshape(-1, 3)
        T = np.asarray(T_map_base, dtype=np.float64)
        self._buffer.append(p @ T[:3, :3].T + T[:3, 3])
        if len(self._buffer) >= self._every:
            self._flush()

    def _flush(self) -> None:
        if self._buffer:
            both = np.concatenate([self._map, *self._buffer])
            self._map = voxel_centroids(both, self.voxel_size_m)
            self._buffer = []

    def points_map_m(self) -> np.ndarray:
        """(M, 3) float64 map points in the map frame, metres."""
        self._flush()
        return self._map.copy()


def map_from_scans(
    scans: list,
    odometry: object,
    voxel_size_m: float = 0.1,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run a LiDAR odometry over recorded scans and accumulate its map.

    Args:
        scans: :class:`~virtr.core.types.Scan` objects in time order (points in the LiDAR
            frame; per-point times are used for deskewing when present).
        odometry: a fresh :class:`~virtr.localize.odometry.LidarOdometry`.
        voxel_size_m: voxel of the map, metres.

    Returns:
        (stamps_ns (K,), T_odom_base (K, 4, 4), map points (M, 3) in the odom frame).

    Raises:
        InputError: a scan the odometry could not use (the map would have a hole or a seam).
    """
    mapper = OdometryMap(voxel_size_m)
    stamps, poses = [], []
    for k, s in enumerate(scans):
        times = s.time_offset_s if np.any(s.time_offset_s) else None
        r = odometry.register_scan(s.points_lidar_m, s.stamp_ns, times)  # type: ignore[attr-defined]
        if not r.ok:
            raise InputError(f"scan {k}: odometry failed ({r.reason}); cannot map")
        stamps.append(s.stamp_ns)
        poses.append(r.T_odom_base)
        mapper.add(r.cloud.points_m, r.T_odom_base)
    return np.asarray(stamps, np.int64), np.stack(poses), mapper.points_map_m()
