"""Shared data types passed between stages."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from virtr.core.errors import InputError


@dataclass(frozen=True)
class Scan:
    """One LiDAR sweep.

    Attributes:
        stamp_ns: time of the start of the sweep, nanoseconds.
        points_lidar_m: (N, 3) float32 hit points in the lidar frame at the moment each was
            measured (a sweep taken while moving is distorted like a real one), metres.
        time_offset_s: (N,) float32 time of each point after ``stamp_ns``, seconds.
        ring: (N,) uint16 beam index, 0 = lowest beam.
        intensity: (N,) float32 return intensity (unitless, 0..1).
        label: (N,) uint8 semantic label of the hit (:class:`SemanticLabel`) or None. Ground
            truth, for evaluation only: the estimator must never read it.
    """

    stamp_ns: int
    points_lidar_m: np.ndarray
    time_offset_s: np.ndarray
    ring: np.ndarray
    intensity: np.ndarray
    label: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.points_lidar_m)
        if np.shape(self.points_lidar_m) != (n, 3):
            raise InputError(f"points_lidar_m must be (N, 3), got {np.shape(self.points_lidar_m)}")
        for name in ("time_offset_s", "ring", "intensity"):
            if len(getattr(self, name)) != n:
                raise InputError(f"Scan.{name} must have one entry per point ({n})")
        if self.label is not None and len(self.label) != n:
            raise InputError(f"Scan.label must have one entry per point ({n})")

    @property
    def num_points(self) -> int:
        """Number of returns in the sweep."""
        return len(self.points_lidar_m)


@dataclass(frozen=True)
class TeachPath:
    """A taught path: timed poses of the robot's base in the map frame.

    On disk it is the paper's format, the absolute start pose ``T_map_r0`` plus one relative
    transform ``T_r(k-1)_rk`` per later sample (20 Hz by default); in memory it is compounded.

    Attributes:
        stamps_ns: (N,) int64 strictly increasing sample times, nanoseconds.
        T_map_base: (N, 4, 4) float64 poses of base_link in the map frame.
    """

    stamps_ns: np.ndarray
    T_map_base: np.ndarray

    def __post_init__(self) -> None:
        from virtr.core.se3 import validate_pose

        n = len(self.stamps_ns)
        if n < 2 or np.shape(self.T_map_base) != (n, 4, 4):
            raise InputError(
                f"a teach path needs N >= 2 stamps and (N, 4, 4) poses, got {n} stamps and "
                f"poses of shape {np.shape(self.T_map_base)}"
            )
        validate_pose(self.T_map_base, "teach path pose")
        d = np.diff(np.asarray(self.stamps_ns, dtype=np.int64))
        if np.any(d <= 0):
            i = int(np.argmax(d <= 0)) + 1
            raise InputError(f"teach path time does not increase at sample {i}; sort or fix it")

    @classmethod
    def from_relative(
        cls, stamps_ns: np.ndarray, T_map_r0: np.ndarray, T_prev_curr: np.ndarray
    ) -> TeachPath:
        """Compound a start pose (4, 4) and (N-1, 4, 4) relative transforms into a path."""
        rel = np.asarray(T_prev_curr, dtype=np.float64)
        poses = np.empty((len(rel) + 1, 4, 4))
        poses[0] = T_map_r0
        for k in range(len(rel)):
            poses[k + 1] = poses[k] @ rel[k]
        return cls(np.asarray(stamps_ns, dtype=np.int64), poses)

    def relative(self) -> np.ndarray:
        """(N-1, 4, 4) relative transforms ``T_r(k-1)_rk`` between consecutive samples."""
        from virtr.core.se3 import relative

        return relative(self.T_map_base[:-1], self.T_map_base[1:])

    @property
    def xy_m(self) -> np.ndarray:
        """(N, 2) positions in the map's xy plane, metres."""
        return self.T_map_base[:, :2, 3]


VERTEX_KINDS = ("teach", "repeat")


@dataclass(frozen=True)
class Vertex:
    """A vertex of the teach-and-repeat pose graph.

    Attributes:
        id: vertex id, unique in its route's graph (teach vertices first, 0..N-1).
        stamp_ns: time of the pose, nanoseconds.
        T_map_vertex: (4, 4) float64 pose of the vertex (the robot's base_link) in the map frame.
        run_id: the run that made it (``"teach"`` for the teach pass, a repeat's run id).
        kind: ``"teach"`` or ``"repeat"``.
        submap_vertex_id: id of the teach vertex whose submap this vertex localizes against
            (itself for a submap vertex), or None (repeat vertices, or no link).
        T_submapvertex_vertex: (4, 4) pose of this vertex in its submap vertex's frame, or None.
        arc_length_m: distance along the teach path from its start, metres (None if unknown).
    """

    id: int
    stamp_ns: int
    T_map_vertex: np.ndarray
    run_id: str = "teach"
    kind: str = "teach"
    submap_vertex_id: int | None = None
    T_submapvertex_vertex: np.ndarray | None = None
    arc_length_m: float | None = None

    def __post_init__(self) -> None:
        from virtr.core.se3 import validate_pose

        validate_pose(self.T_map_vertex, f"vertex {self.id} pose")
        if self.kind not in VERTEX_KINDS:
            raise InputError(f"vertex kind must be one of {VERTEX_KINDS}, got {self.kind!r}")
        if (self.submap_vertex_id is None) != (self.T_submapvertex_vertex is None):
            raise InputError(
                f"vertex {self.id}: give both submap_vertex_id and T_submapvertex_vertex, or none"
            )


@dataclass(frozen=True)
class Submap:
    """Points of the map around one vertex, stored in that vertex's frame.

    Attributes:
        vertex_id: the submap vertex.
        T_map_vertex: (4, 4) float64 pose of that vertex in the map frame.
        points_vertex_m: (K, 3) float32 points in the vertex frame, metres.
        normals_vertex: (K, 3) float32 unit surface normals in the vertex frame (sign
            arbitrary, oriented to +z of the map where defined; point-to-plane ICP ignores it).
        voxel_size_m: voxel edge the points were downsampled with (0 = full resolution).
    """

    vertex_id: int
    T_map_vertex: np.ndarray
    points_vertex_m: np.ndarray
    normals_vertex: np.ndarray
    voxel_size_m: float

    def __post_init__(self) -> None:
        k = len(self.points_vertex_m)
        if np.shape(self.points_vertex_m) != (k, 3) or np.shape(self.normals_vertex) != (k, 3):
            raise InputError(
                f"submap {self.vertex_id}: points and normals must both be (K, 3), got "
                f"{np.shape(self.points_vertex_m)} and {np.shape(self.normals_vertex)}"
            )

    @property
    def num_points(self) -> int:
        """Number of points K."""
        return len(self.points_vertex_m)

    def points_map_m(self) -> np.ndarray:
        """(K, 3) float64 points in the map frame, metres."""
        T = np.asarray(self.T_map_vertex, dtype=np.float64)
        return np.asarray(self.points_vertex_m, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]
