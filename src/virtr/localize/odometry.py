"""LiDAR odometry: each sweep registered to a local voxel map, with a constant-velocity prior.

The per-sweep recipe of :meth:`LidarOdometry.register_scan` (kiss-icp's, with LT&R's
point-to-plane ICP):

1. validate the sweep and its stamp (empty, duplicate or backwards, after a gap);
2. predict the pose: with the wheel odometry's increment when it is given (:attr:`wheel`),
   else with the constant-velocity model;
3. deskew and preprocess the sweep (crop, body removal, voxel, cap) into base_link;
4. register it to the local map, starting from the prediction (then, if that fails, from
   slower-motion priors); with a wheel prior, correct only the directions the sweep observes
   (:mod:`virtr.localize.degeneracy`: on flat ground z, roll, pitch) and keep the wheel
   odometry in the others;
5. update the local map with the registered sweep;
6. update the velocity model (on its first estimate, restart the map from this sweep deskewed
   with it: the sweeps before could not be deskewed).

A sweep that fails any check returns ``ok=False``, the reason and the constant-velocity
prediction as its pose, and never touches the map or the velocity model: the caller must not
drive on silently, it decides what to do with a prediction. Frames: odom (the first sweep's
base_link unless told otherwise), base_link, lidar. Units: m, s, rad; stamps in ns.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from virtr.core.errors import ConfigError, InputError
from virtr.core.se3 import exp, inverse, log, validate_pose
from virtr.localize.degeneracy import DegeneracyConfig, register_observed
from virtr.localize.preprocess import (
    Cloud,
    PreprocessConfig,
    preprocess,
    rotate_points,
    transform_points,
)
from virtr.localize.registration import RegistrationConfig, RegistrationResult, register
from virtr.localize.voxel_map import VoxelMap, VoxelMapConfig
from virtr.localize.wheel_prior import WheelTrack


@dataclass(frozen=True)
class OdometryConfig:
    """Stages and acceptance checks of the LiDAR odometry (defaults: OS1-128 at 10 Hz).

    Example:
        >>> cfg = OdometryConfig(scan_period_s=0.5)  # a 2 Hz sensor
        >>> cfg.max_gap_periods * cfg.scan_period_s  # sweeps further apart are not used, s
        1.5
    """

    preprocess: PreprocessConfig = field(
        default_factory=lambda: PreprocessConfig(estimate_normals=False)
    )
    """Sweep preprocessing. Normals are off by default: the local map estimates the normals of
    the points it inserts against itself, which is faster and better than per sweep."""
    registration: RegistrationConfig = field(default_factory=RegistrationConfig)
    """Scan-to-map registration (engine, LT&R two-stage schedule)."""
    map: VoxelMapConfig = field(default_factory=VoxelMapConfig)
    """The local map (voxel, capacity, lifetimes)."""
    scan_period_s: float = 0.1
    """Nominal time between sweeps, seconds (10 Hz)."""
    max_gap_periods: float = 3.0
    """A sweep arriving more than this many periods after the previous one is not used."""
    min_points: int = 100
    """Fewer points than this after preprocessing and the sweep is not used."""
    min_matched_ratio: float = 0.5
    """A registration pairing a smaller share of the sweep with the map is not accepted."""
    min_inlier_ratio: float = 0.3
    """... nor one where a smaller share of the sweep passes both gates (a sweep of the wrong
    place pairs loosely with much of the map, but fits its planes badly)."""
    max_rmse_ratio: float = 1.5
    """A registration whose point-to-plane rmse exceeds this many times the median of the
    recent accepted ones is taken for a wrong local minimum and not accepted ..."""
    min_inlier_fraction_of_recent: float = 0.85
    """... and so is one whose inlier ratio falls below this fraction of their median (a wrong
    minimum fits fewer points: 0.5-0.7 of the usual on the BALM data, good ones 0.95-1)."""
    rebaseline_after: int = 3
    """After this many registrations in a row refused only for a residual or inlier ratio
    far from the recent ones (the scene changed, e.g. from open ground to buildings), accept a
    converged, well-matched one and restart that history."""
    rmse_history: int = 10
    """Accepted sweeps in those medians."""
    degeneracy: DegeneracyConfig = field(default_factory=DegeneracyConfig)
    """With a wheel-odometry prior: the pose directions a registration counts as observed
    (the others keep the wheel prior). Unused without wheel odometry."""
    fallback_priors: bool = True
    """When the registration from the constant-velocity prediction is not accepted, retry
    from the prediction without its rotation, then from the last pose (swinging, hand-held
    or low-rate sensors, where the turn rate flips between sweeps)."""

    def __post_init__(self) -> None:
        if not self.scan_period_s > 0 or not self.max_gap_periods >= 1.0:
            raise ConfigError("scan_period_s must be > 0 and max_gap_periods >= 1")
        ratios = (self.min_matched_ratio, self.min_inlier_ratio)
        if self.min_points < 6 or not all(0.0 <= r < 1.0 for r in ratios):
            raise ConfigError("min_points must be >= 6 and the minimum ratios in [0, 1)")
        if not self.max_rmse_ratio > 1.0 or self.rmse_history < 1:
            raise ConfigError("max_rmse_ratio must be > 1 and rmse_history >= 1")
        if not 0.0 <= self.min_inlier_fraction_of_recent <= 1.0:
            raise ConfigError("min_inlier_fraction_of_recent must be in [0, 1]")

    def with_period_of(
        self, stamps_ns: Sequence[int] | np.ndarray, default_s: float | None = None
    ) -> OdometryConfig:
        """This config with ``scan_period_s`` the median period of a recording's stamps (ns).

        Args:
            default_s: the period when there are fewer than two stamps (None: an error).

        Raises:
            InputError: stamps that do not increase, or too few without a default.
        """
        dt = np.diff(np.asarray(stamps_ns, dtype=np.int64)) * 1e-9
        if len(dt) == 0:
            if default_s is None:
                raise InputError("a scan period needs at least two scans")
            return replace(self, scan_period_s=float(default_s))
        if not np.all(dt > 0):
            raise InputError("scan stamps must increase; sort the scans or give their stamps")
        return replace(self, scan_period_s=float(np.median(dt)))


@dataclass(frozen=True)
class OdometryResult:
    """One sweep's odometry.

    Attributes:
        T_odom_base: (4, 4) pose of base_link at the sweep's stamp in the odom frame: the
            registered pose when ``ok``, else the constant-velocity prediction.
        ok: the sweep was registered and used.
        reason: why not (empty when ``ok``).
        registration: the scan-to-map :class:`RegistrationResult`, or None (not registered).
        cloud: the deskewed, preprocessed sweep in base_link (reuse it for localization), or
            None when it never got that far.
        stamp_ns: the sweep's stamp, nanoseconds.
        twist_base: (6,) body twist ``(v [m/s], w [rad/s])`` of the velocity model after it.
        num_nonfinite: NaN/inf returns dropped from the sweep.
        timing_s: seconds of computer time per stage run (preprocess, register, map_update, total)
    """

    T_odom_base: np.ndarray
    ok: bool
    reason: str
    registration: RegistrationResult | None
    cloud: Cloud | None
    stamp_ns: int
    twist_base: np.ndarray
    num_nonfinite: int = 0
    timing_s: dict[str, float] = field(default_factory=dict)


class LidarOdometry:
    """Scan-to-local-map LiDAR odometry (module docstring for the recipe).

    Args:
        config: an :class:`OdometryConfig`.
        T_base_lidar: (4, 4) pose of the lidar in base_link.
        T_odom_base_init: (4, 4) pose given to the first sweep (default identity).

    Example:
        >>> import numpy as np
        >>> g, w = np.mgrid[-20:20:0.25, -20:20:0.25], np.mgrid[-12:12:0.2, -1:3:0.2]
        >>> floor, wall = np.c_[g.reshape(2, -1).T, -np.ones(160**2)], w.reshape(2, -1).T
        >>> room = np.concatenate([floor] + [np.insert(wall, i, s * 12.0, axis=1)
        ...                                  for i in (0, 1) for s in (-1, 1)])
        >>> cfg = OdometryConfig(preprocess=PreprocessConfig(body_min_base_m=None,
        ...                      body_max_base_m=None, estimate_normals=False))
        >>> odo = LidarOdometry(cfg, np.eye(4))
        >>> for k in range(5):  # the robot drives +x at 1 m/s: the room moves -x in its frame
        ...     out = odo.register_scan(room - [0.1 * k, 0.0, 0.0], k * 100_000_000)
        >>> out.ok, bool(abs(out.T_odom_base[0, 3] - 0.4) < 0.01)
        (True, True)
    """

    def __init__(
        self,
        config: OdometryConfig | None = None,
        T_base_lidar: np.ndarray | None = None,
        T_odom_base_init: np.ndarray | None = None,
    ) -> None:
        self.config = config or OdometryConfig()
        self.T_base_lidar = validate_pose(
            np.eye(4) if T_base_lidar is None else T_base_lidar, "T_base_lidar"
        ).copy()
        self.map = VoxelMap(self.config.map)
        """The local map in the odom frame."""
        self._T = validate_pose(
            np.eye(4) if T_odom_base_init is None else T_odom_base_init, "T_odom_base_init"
        ).copy()
        self._T_stamp = self._T.copy()
        self._twist = np.zeros(6)
        self._has_twist = False
        self._t_ns: int | None = None  # reference time of the last accepted sweep (its middle)
        self._received_ns: int | None = None  # last sweep received
        self._first_stamp = 0
        self._history: deque[tuple[float, float]] = deque(maxlen=self.config.rmse_history)
        self._relative_refusals = 0
        self.wheel: WheelTrack | None = None
        """The base's wheel odometry (the caller adds its samples), or None: predict with
        constant velocity. Used for a sweep whose times it covers."""

    @property
    def T_odom_base(self) -> np.ndarray:
        """(4, 4) pose of base_link at the stamp of the last accepted sweep."""
        return self._T_stamp.copy()

    @property
    def twist_base(self) -> np.ndarray:
        """(6,) body twist (m/s, rad/s) of the velocity model."""
        return self._twist.copy()

    def predict(self, stamp_ns: int) -> np.ndarray:
        """(4, 4) prediction of the pose at ``stamp_ns``: the last pose composed with the wheel
        odometry's increment when :attr:`wheel` covers the interval, else constant velocity."""
        step = self._wheel_step(stamp_ns)
        if step is not None:
            return self._T @ step
        if self._t_ns is None:  # the first sweep: its stamp is the initial pose's time
            return self._T @ exp(self._twist * ((int(stamp_ns) - self._first_stamp) * 1e-9))
        return self._T @ exp(self._twist * ((int(stamp_ns) - self._t_ns) * 1e-9))

    def _wheel_step(self, stamp_ns: int) -> np.ndarray | None:
        """(4, 4) wheel-odometry motion from the last pose's time to ``stamp_ns``, or None."""
        since = self._first_stamp if self._t_ns is None else self._t_ns
        if self.wheel is None or not self.wheel.covers(since, int(stamp_ns)):
            return None
        return self.wheel.relative(since, int(stamp_ns))

    def register_scan(
        self,
        points_lidar_m: np.ndarray,
        stamp_ns: int,
        time_offset_s: np.ndarray | None = None,
    ) -> OdometryResult:
        """Estimate the pose of one sweep and add it to the local map.

        Args:
            points_lidar_m: (N, 3) returns in the lidar frame (NaN/inf are dropped, counted).
            stamp_ns: the sweep's stamp (start of the sweep), nanoseconds.
            time_offset_s: (N,) time of each return after the stamp, seconds, or None (no
                deskew).

        Returns:
            An :class:`OdometryResult`; when ``ok`` is False its pose is a prediction.

        Raises:
            InputError: points not of shape (N, 3), or time offsets of another length.
        """
        cfg = self.config
        clock = _Stopwatch()
        stamp = int(stamp_ns)
        pts = np.asarray(points_lidar_m)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise InputError(f"points_lidar_m must be (N, 3), got {pts.shape}")

        # 1. Validate the stamp and the sweep.
        if self._received_ns is None:
            self._first_stamp = stamp
        T_pred = self.predict(stamp)
        if self._received_ns is not None and stamp <= self._received_ns:
            why = f"stamp {stamp} ns is not after the previous sweep's ({self._received_ns} ns)"
            return self._reject(
                self.T_odom_base, stamp, f"duplicate or backwards stamp: {why}", clock
            )
        gap_s = None if self._received_ns is None else (stamp - self._received_ns) * 1e-9
        self._received_ns = stamp
        if gap_s is not None and gap_s > cfg.max_gap_periods * cfg.scan_period_s:
            why = f"{gap_s:.3f} s since the previous sweep (> {cfg.max_gap_periods:g} periods)"
            return self._reject(T_pred, stamp, f"gap in the sweeps: {why}; pose predicted", clock)
        if len(pts) == 0:
            return self._reject(T_pred, stamp, "empty sweep; pose predicted", clock)

        # 2.-3. Predict at the middle of the sweep (registering a sweep deskewed to its middle
        #    halves the pose error an error in the velocity causes), deskew and preprocess.
        tau = _middle_s(time_offset_s, len(pts))
        t_ref = stamp + int(round(tau * 1e9))
        T_pred = self.predict(t_ref)
        cloud = preprocess(
            pts, self.T_base_lidar, cfg.preprocess, time_offset_s, self._twist, deskew_to_s=tau
        )
        clock.lap("preprocess")
        if cloud.num_points < cfg.min_points:
            why = (
                f"only {cloud.num_points} points after cleaning ({cloud.num_nonfinite} NaN/inf "
                f"of {cloud.num_input}), need {cfg.min_points}; pose predicted"
            )
            return self._reject(T_pred, stamp, why, clock, cloud, tau=tau)

        # 4. Register to the local map (the first sweep starts it), from the prediction, then
        #    (if that fails) from slower-motion priors.
        target = self.map.target()
        result = None
        T = T_pred
        if target is not None:
            result, why = self._register(cloud, target, t_ref, T_pred)
            if why is not None:
                clock.lap("register")
                if "wrong minimum" in why:
                    self._relative_refusals += 1
                why = f"registration not accepted: {why}; pose predicted"
                return self._reject(T_pred, stamp, why, clock, cloud, result, tau)
            T = result.T_target_source
            if self._relative_refusals >= cfg.rebaseline_after:
                self._history.clear()  # accepted on absolute checks only: a new baseline
            self._relative_refusals = 0
            self._history.append((result.rmse_m, result.inlier_ratio))
        clock.lap("register")

        # 5. Update the local map with the registered sweep.
        self._update_map(cloud, T)
        clock.lap("map_update")

        # 6. Update the velocity model (between the middles of the sweeps).
        first_twist = self._t_ns is not None and not self._has_twist
        if self._t_ns is not None:
            step = self._wheel_step(t_ref)  # with wheel odometry: the wheels' own velocity
            dT = step if step is not None else inverse(self._T) @ T
            self._twist = log(dT) / ((t_ref - self._t_ns) * 1e-9)
            self._has_twist = True
        self._T, self._t_ns = T.copy(), t_ref  # the pose at the sweep's middle
        if first_twist and time_offset_s is not None and cfg.preprocess.deskew:
            # The sweeps so far could not be deskewed: restart the map from this one, now.
            cloud = preprocess(
                pts, self.T_base_lidar, cfg.preprocess, time_offset_s, self._twist, tau
            )
            self.map.clear()
            self._update_map(cloud, T)
        T_stamp, cloud = self._at_stamp(T, cloud, tau)
        self._T_stamp = T_stamp.copy()
        twist = self._twist.copy()
        return OdometryResult(
            T_stamp, True, "", result, cloud, stamp, twist, cloud.num_nonfinite, clock.done()
        )

    def _at_stamp(self, T_ref: np.ndarray, cloud: Cloud, tau: float) -> tuple[np.ndarray, Cloud]:
        """Pose and cloud moved from the sweep's middle back to its stamp (velocity model)."""
        if tau == 0.0:
            return T_ref.copy(), cloud
        T_ref_stamp = exp(self._twist * -tau)  # pose of base(stamp) in base(middle)
        T_stamp_ref = inverse(T_ref_stamp)
        moved = Cloud(
            transform_points(T_stamp_ref, cloud.points_m),
            rotate_points(cloud.normals, T_stamp_ref[:3, :3]),
            cloud.planarity,
            cloud.num_input,
            cloud.num_nonfinite,
        )
        return T_ref @ T_ref_stamp, moved

    def _update_map(self, cloud: Cloud, T_odom_base: np.ndarray) -> None:
        normals = planarity = None
        if self.config.preprocess.estimate_normals:
            normals = rotate_points(cloud.normals, T_odom_base[:3, :3])
            planarity = cloud.planarity
        points = transform_points(T_odom_base, cloud.points_m)
        self.map.update(points, T_odom_base[:3, 3], normals, planarity)

    def _register(self, cloud, target, t_ref: int, T_pred: np.ndarray):
        """(result, None) from the prediction if acceptable; else the acceptable result with
        the most inliers from the fallback priors; else (last result, why not)."""
        cfg = self.config.registration
        if self._wheel_step(t_ref) is not None:  # wheel prior: correct what the sweep observes
            first = register_observed(cloud, target, T_pred, cfg, self.config.degeneracy).result
            return first, self._why_not_accepted(first)
        first = register(cloud, target, T_pred, cfg)
        why = self._why_not_accepted(first)
        if why is None:
            return first, None
        tries = [register(cloud, target, T0, cfg) for T0 in self._priors(t_ref, T_pred)[1:]]
        good = [r for r in tries if self._why_not_accepted(r) is None]
        if good:
            return max(good, key=lambda r: (r.inlier_ratio, -r.rmse_m)), None
        return (tries[-1] if tries else first), why

    def _why_not_accepted(self, res: RegistrationResult) -> str | None:
        """Why a scan-to-map registration must not be used, or None."""
        cfg = self.config
        if not res.converged:
            return (
                f"registration did not converge ({res.iterations} iterations; smallest Hessian "
                f"eigenvalue {float(res.hessian_eigenvalues[0]):.2g}, small in a feature-poor "
                "scene)"
            )
        if res.matched_ratio < cfg.min_matched_ratio:
            return f"matched ratio {res.matched_ratio:.2f} < {cfg.min_matched_ratio:.2f}"
        if res.inlier_ratio < cfg.min_inlier_ratio:
            return f"inlier ratio {res.inlier_ratio:.2f} < {cfg.min_inlier_ratio:.2f}"
        if len(self._history) >= 3 and self._relative_refusals < cfg.rebaseline_after:
            rmse, inliers = np.median(np.asarray(self._history), axis=0)
            if res.rmse_m > cfg.max_rmse_ratio * rmse:
                return (
                    f"residual {res.rmse_m:.3f} m > {cfg.max_rmse_ratio:g} x the recent "
                    f"{rmse:.3f} m (a wrong minimum)"
                )
            if res.inlier_ratio < cfg.min_inlier_fraction_of_recent * inliers:
                return (
                    f"inlier ratio {res.inlier_ratio:.2f} < {cfg.min_inlier_fraction_of_recent:g}"
                    f" x the recent {inliers:.2f} (a wrong minimum)"
                )
        return None

    def _priors(self, stamp: int, T_pred: np.ndarray) -> list[np.ndarray]:
        """Initial guesses in order: constant velocity, then (with ``fallback_priors``) the
        constant translation rate without turning, then no motion at all."""
        if not self.config.fallback_priors or self._t_ns is None:
            return [T_pred]
        dt = (stamp - self._t_ns) * 1e-9
        no_turn = self._T @ exp(np.concatenate([self._twist[:3] * dt, np.zeros(3)]))
        return [T_pred, no_turn, self._T.copy()]

    def _reject(
        self,
        T_pred: np.ndarray,
        stamp: int,
        reason: str,
        clock: _Stopwatch,
        cloud: Cloud | None = None,
        result: RegistrationResult | None = None,
        tau: float = 0.0,
    ) -> OdometryResult:
        n_bad = cloud.num_nonfinite if cloud is not None else 0
        T_pred, cloud = self._at_stamp(T_pred, cloud, tau) if cloud is not None else (T_pred, None)
        twist = self._twist.copy()
        return OdometryResult(
            T_pred, False, reason, result, cloud, stamp, twist, n_bad, clock.done()
        )


def _middle_s(time_offset_s: np.ndarray | None, n: int) -> float:
    """Middle of the sweep's finite time offsets, seconds (0 without them)."""
    if time_offset_s is None or n == 0:
        return 0.0
    t = np.asarray(time_offset_s).reshape(-1)
    if len(t) != n:
        raise InputError(f"time_offset_s has {len(t)} entries for {n} points; give one per point")
    lo, hi = float(np.nanmin(t)), float(np.nanmax(t))
    return 0.5 * (lo + hi) if np.isfinite(lo) and np.isfinite(hi) else 0.0


class _Stopwatch:
    """Computer time of consecutive stages, seconds."""

    def __init__(self) -> None:
        self._t0 = self._last = time.perf_counter()
        self._laps: dict[str, float] = {}

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self._laps[name] = now - self._last
        self._last = now

    def done(self) -> dict[str, float]:
        self._laps["total"] = time.perf_counter() - self._t0
        return self._laps
