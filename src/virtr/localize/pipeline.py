"""The repeat-time estimator: LiDAR odometry, then localization against the teach map.

Per scan: odometry registers the scan to its local map (predict, deskew, preprocess,
register, update); the localization chain composes the odometry increment onto its trunk-relative
pose and registers the same preprocessed cloud to the trunk's submap. A scan the odometry
cannot use (empty, non-finite, out of order) is not localized either: the estimate
dead-reckons on the odometry's prediction and says so.

With wheel odometry (:meth:`RepeatEstimator.add_wheel_odometry`: the base's odometry messages,
as a robot has them), the odometry predicts with the wheel increments instead of constant
velocity, corrects only the pose directions a scan observes, and the health allows longer
dead reckoning. Without it nothing changes.

This is what runs on a robot: scans and the teach map in, ``T_trunk_base`` out.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from virtr.core.types import Scan
from virtr.localize import icp_kernel, sweep_kernels, voxel_map
from virtr.localize.chain import (
    ChainConfig,
    ChainEstimate,
    LocalizationChain,
    SubmapSource,
    TeachVertices,
)
from virtr.localize.odometry import LidarOdometry, OdometryConfig, Refusal
from virtr.localize.wheel_prior import WheelTrack


@dataclass(frozen=True)
class EstimatorConfig:
    """Odometry and localization options of the repeat estimator."""

    odometry: OdometryConfig = field(default_factory=OdometryConfig)
    """LiDAR odometry (preprocessing, local map, registration)."""
    chain: ChainConfig = field(default_factory=ChainConfig)
    """Localization chain (trunk search, submap registration, health)."""


@dataclass(frozen=True)
class EstimatorOutput:
    """One scan's result.

    Attributes:
        chain: the localization chain's estimate (teach-map frame).
        odometry_ok: the odometry used the scan.
        odometry_reason: why not (empty when it did).
        T_odom_base: (4, 4) odometry pose.
        twist_base: (6,) body twist (m/s, rad/s) of the odometry's velocity model: extrapolate
            ``chain.T_map_base @ se3.exp(twist_base * dt)`` to a time ``dt`` after the scan.
        num_points_in: points in the scan as received.
        num_points_used: points after preprocessing (0 when unusable).
        odometry_s: computer time of the odometry step, s.
        total_s: computer time of the whole scan, s.
        odometry_refusal: why the odometry did not use the scan, typed (None when it did).
        odometry_prior: the initial guess its registration was accepted from
            (:attr:`~virtr.localize.odometry.OdometryResult.prior`).
        points_base_m: (M, 3) the scan's preprocessed (deskewed, thinned) points in
            base_link at the scan's stamp, metres; None when the odometry refused it.
    """

    chain: ChainEstimate
    odometry_ok: bool
    odometry_reason: str
    T_odom_base: np.ndarray
    twist_base: np.ndarray
    num_points_in: int
    num_points_used: int
    odometry_s: float
    total_s: float
    odometry_refusal: Refusal | None = None
    odometry_prior: str = ""
    points_base_m: np.ndarray | None = None


class RepeatEstimator:
    """Odometry + localization chain over a teach map (module docstring).

    Args:
        vertices: the teach vertices of the route.
        submaps: returns a submap by submap vertex id.
        T_base_lidar: (4, 4) mounting of the LiDAR on base_link.
        config: odometry and chain options.
    """

    def __init__(
        self,
        vertices: TeachVertices,
        submaps: SubmapSource,
        T_base_lidar: np.ndarray,
        config: EstimatorConfig | None = None,
    ) -> None:
        self.config = config or EstimatorConfig()
        for kernels in (icp_kernel, sweep_kernels, voxel_map):
            kernels.warm_up()  # the compiled kernels now, not in the first scan's time
        self.odometry = LidarOdometry(self.config.odometry, T_base_lidar)
        self.chain = LocalizationChain(vertices, submaps, self.config.chain)
        self.wheel: WheelTrack | None = None
        """The wheel odometry received so far (None: none, constant-velocity prior)."""

    def add_wheel_odometry(self, stamp_ns: int, T_wodom_base: np.ndarray) -> None:
        """Receive one wheel-odometry message: base_link's (4, 4) pose in the base's own odom
        frame at ``stamp_ns`` (ns, the scans' clock). Feed them in time order, at least up to
        each scan's end before :meth:`process`; from the first one on, the odometry uses them
        as its motion prior."""
        if self.wheel is None:
            self.wheel = WheelTrack()
            self.odometry.wheel = self.wheel
            self.chain.health.wheel_odometry = True
        self.wheel.add(stamp_ns, T_wodom_base)

    def start(self, trunk_index: int = 0, T_trunk_base: np.ndarray | None = None) -> None:
        """Begin at a teach vertex with an operator's hint (default: on the vertex itself)."""
        self.chain.initialize(trunk_index, np.eye(4) if T_trunk_base is None else T_trunk_base)

    def prefetch(self) -> bool:
        """Spend idle time: one bounded step (~10 ms) of preparing an upcoming submap.

        See :meth:`LocalizationChain.prefetch`; the estimates do not depend on it. Returns
        False when there is nothing left to prepare.
        """
        return self.chain.prefetch()

    def process(self, scan: Scan) -> EstimatorOutput:
        """Estimate the robot's pose from one scan (see module docstring)."""
        t0 = time.perf_counter()
        odo = self.odometry.register_scan(scan.points_lidar_m, scan.stamp_ns, scan.time_offset_s)
        t1 = time.perf_counter()
        cloud = odo.cloud if odo.ok else None
        est = self.chain.update(scan.stamp_ns, odo.T_odom_base, cloud)
        return EstimatorOutput(
            chain=est,
            odometry_ok=bool(odo.ok),
            odometry_reason=odo.reason or "",
            T_odom_base=odo.T_odom_base,
            twist_base=self.odometry.twist_base,
            num_points_in=scan.num_points,
            num_points_used=len(odo.cloud.points_m) if odo.ok and odo.cloud is not None else 0,
            odometry_s=t1 - t0,
            total_s=time.perf_counter() - t0,
            odometry_refusal=odo.refusal,
            odometry_prior=odo.prior,
            points_base_m=cloud.points_m if cloud is not None else None,
        )
