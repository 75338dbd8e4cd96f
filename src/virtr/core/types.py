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
