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
