"""LiDAR odometry: each sweep registered to a local voxel map, with a constant-velocity prior.

The per-sweep recipe of :meth:`LidarOdometry.register_scan` (kiss-icp's, with LT&R's
point-to-plane ICP):

1. validate the sweep and its stamp (empty, duplicate or backwards, after a gap);
2. predict the pose: with the wheel odometry's increment when it is given (:attr:`wheel`),
   else with the constant-velocity model;
3. deskew and preprocess the sweep (crop, body removal, voxel, cap) into base_link;
4. register it to the local map, starting from the prediction (then, if that fails, from
   slower-motion priors, then, with ``yaw_search_deg``, from the prediction turned by each
   of several yaw offsets: a sharp turn a low scan rate left unpredicted); with a wheel
   prior, correct only the directions the sweep observes (:mod:`virtr.localize.degeneracy`:
   on flat ground z, roll, pitch) and keep the wheel odometry in the others;
5. update the local map with the registered sweep;
6. update the velocity model (on its first estimate, restart the map from this sweep deskewed
   with it: the sweeps before could not be deskewed).

A sweep that fails any check returns ``ok=False``, the reason (a :class:`Refusal` and a
message) and the constant-velocity prediction as its pose, and never touches the map or the
velocity model: the caller must not drive on silently, it decides what to do with a
prediction. Frames: odom (the first sweep's base_link unless told otherwise), base_link,
lidar. Units: m, s, rad; stamps in ns.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from enum import StrEnum

import numpy as np

from virtr.core.errors import ConfigError, InputError
from virtr.core.se3 import (
    exp,
    inverse,
    log,
    pose_from_xyz_yaw,
    rotation_angle,
    validate_pose,
)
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

_SAME_FIT_INLIER_RATIO = 0.02
"""Accepted registrations from different priors whose inlier ratios differ by less than this
are taken for the same minimum (the earlier prior's is kept)."""


class Refusal(StrEnum):
    """Why the odometry did not use a sweep (:attr:`OdometryResult.refusal`).

    Example:
        >>> Refusal("wrong_minimum") is Refusal.WRONG_MINIMUM
        True
    """

    BAD_STAMP = "bad_stamp"
    """The stamp is not after the previous sweep's (duplicate or backwards)."""
    GAP = "gap"
    """Too long since the previous sweep (``max_gap_periods``)."""
    EMPTY = "empty"
    """No returns."""
    TOO_FEW_POINTS = "too_few_points"
    """Fewer than ``min_points`` after preprocessing."""
    NOT_CONVERGED = "not_converged"
    """The registration did not converge."""
    FEW_MATCHES = "few_matches"
    """Too small a share of the sweep paired with the map (``min_matched_ratio``)."""
    FEW_INLIERS = "few_inliers"
    """Too small a share passed both gates (``min_inlier_ratio``)."""
    WRONG_MINIMUM = "wrong_minimum"
    """Residual or inlier ratio far from the recent accepted ones (``max_rmse_ratio``,
    ``min_inlier_fraction_of_recent``)."""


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
    yaw_search_deg: tuple[float, ...] = ()
    """When no prior above gives an accepted registration, retry from the constant-velocity
    prediction and the no-turn prior, each turned about base_link's z by these yaw offsets
    (degrees), the smallest magnitude first (+a and -a together), and keep the first accepted
    one (within a magnitude, the one with the most inliers; same acceptance checks). Only a
    refused sweep pays for it, at most two registrations per offset; but the first three
    registered sweeps (no recent residuals yet to tell a wrong minimum by) try every prior and
    keep the best. Empty: off (the twin's 10 Hz robot never turns 15 degrees between sweeps;
    hand-held scans at 1-2 Hz turn up to 40)."""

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
        if not all(math.isfinite(a) and 0.0 < abs(a) <= 180.0 for a in self.yaw_search_deg):
            raise ConfigError(
                "yaw_search_deg must hold non-zero offsets within +-180 degrees, got "
                f"{self.yaw_search_deg}"
            )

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
        reason: why not, in words (empty when ``ok``).
        registration: the scan-to-map :class:`RegistrationResult`, or None (not registered).
        cloud: the deskewed, preprocessed sweep in base_link (reuse it for localization), or
            None when it never got that far.
        stamp_ns: the sweep's stamp, nanoseconds.
        twist_base: (6,) body twist ``(v [m/s], w [rad/s])`` of the velocity model after it.
        num_nonfinite: NaN/inf returns dropped from the sweep.
        timing_s: seconds of computer time per stage run (preprocess, register, map_update, total)
        refusal: why not, typed (None when ``ok``).
        prior: the initial guess of the accepted registration: ``prediction``, ``no_turn``,
            ``last_pose`` or a yaw-search one such as ``yaw-30``; empty when the sweep was not
            registered (the first, or refused).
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
    refusal: Refusal | None = None
    prior: str = ""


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
            why = f"duplicate or backwards stamp: {why}"
            return self._reject(self.T_odom_base, stamp, Refusal.BAD_STAMP, why, clock)
        gap_s = None if self._received_ns is None else (stamp - self._received_ns) * 1e-9
        self._received_ns = stamp
        if gap_s is not None and gap_s > cfg.max_gap_periods * cfg.scan_period_s:
            why = f"{gap_s:.3f} s since the previous sweep (> {cfg.max_gap_periods:g} periods)"
            why = f"gap in the sweeps: {why}; pose predicted"
            return self._reject(T_pred, stamp, Refusal.GAP, why, clock)
        if len(pts) == 0:
            return self._reject(T_pred, stamp, Refusal.EMPTY, "empty sweep; pose predicted", clock)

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
            return self._reject(T_pred, stamp, Refusal.TOO_FEW_POINTS, why, clock, cloud, tau=tau)

        # 4. Register to the local map (the first sweep starts it), from the prediction, then
        #    (if that fails) from slower-motion priors, then from turned ones.
        target = self.map.target()
        result = None
        prior = ""
        T = T_pred
        if target is not None:
            result, prior, refused = self._register(cloud, target, t_ref, T_pred)
            if refused is not None:
                clock.lap("register")
                kind, why = refused
                if kind is Refusal.WRONG_MINIMUM:
                    self._relative_refusals += 1
                why = f"registration not accepted: {why}; pose predicted"
                return self._reject(T_pred, stamp, kind, why, clock, cloud, result, tau)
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
            T_stamp,
            True,
            "",
            result,
            cloud,
            stamp,
            twist,
            cloud.num_nonfinite,
            clock.done(),
            prior=prior,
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

    def _register(
        self, cloud, target, t_ref: int, T_pred: np.ndarray
    ) -> tuple[RegistrationResult, str, tuple[Refusal, str] | None]:
        """(result, its prior's name, None) from the first group of priors
        (:meth:`_prior_groups`) that gives an acceptable result, the one with the most inliers
        in that group; else (a refused result, "", (refusal, why) of the prediction's).

        With the yaw search on, a sweep registered before the relative checks have a history
        (the first three) tries every group and keeps the best acceptable result: without
        recent residuals to compare with, a wrong minimum from a badly turned prior passes the
        absolute checks (on BALM turned 33 degrees: 1.5 m off, inlier ratio 0.72 against 0.94).
        """
        cfg = self.config.registration
        if self._wheel_step(t_ref) is not None:  # wheel prior: correct what the sweep observes
            first = register_observed(cloud, target, T_pred, cfg, self.config.degeneracy).result
            why = self._why_not_accepted(first)
            return first, "" if why is not None else "prediction", why
        every_group = bool(self.config.yaw_search_deg) and len(self._history) < 3
        picks: list[tuple[str, RegistrationResult]] = []  # per group, its best accepted one
        why_pred = None
        for k, group in enumerate(self._prior_groups(t_ref, T_pred)):
            tries = [(name, register(cloud, target, T0, cfg)) for name, T0 in group]
            verdicts = [self._why_not_accepted(r) for _, r in tries]
            why_pred = verdicts[0] if k == 0 else why_pred
            good = [nr for nr, why in zip(tries, verdicts, strict=True) if why is None]
            if good:
                picks.append(max(good, key=lambda nr: (nr[1].inlier_ratio, -nr[1].rmse_m)))
                if not every_group:
                    break
        if picks:  # a later group's only if it fits clearly better, not the same minimum
            top = max(r.inlier_ratio for _, r in picks) - _SAME_FIT_INLIER_RATIO
            name, best = next((name, r) for name, r in picks if r.inlier_ratio >= top)
            return best, name, None
        assert why_pred is not None
        return tries[-1][1], "", why_pred

    def _why_not_accepted(self, res: RegistrationResult) -> tuple[Refusal, str] | None:
        """Why a scan-to-map registration must not be used (kind, words), or None."""
        cfg = self.config
        if not res.converged:
            return Refusal.NOT_CONVERGED, (
                f"registration did not converge ({res.iterations} iterations; smallest Hessian "
                f"eigenvalue {float(res.hessian_eigenvalues[0]):.2g}, small in a feature-poor "
                "scene)"
            )
        if res.matched_ratio < cfg.min_matched_ratio:
            why = f"matched ratio {res.matched_ratio:.2f} < {cfg.min_matched_ratio:.2f}"
            return Refusal.FEW_MATCHES, why
        if res.inlier_ratio < cfg.min_inlier_ratio:
            why = f"inlier ratio {res.inlier_ratio:.2f} < {cfg.min_inlier_ratio:.2f}"
            return Refusal.FEW_INLIERS, why
        if len(self._history) >= 3 and self._relative_refusals < cfg.rebaseline_after:
            rmse, inliers = np.median(np.asarray(self._history), axis=0)
            if res.rmse_m > cfg.max_rmse_ratio * rmse:
                return Refusal.WRONG_MINIMUM, (
                    f"residual {res.rmse_m:.3f} m > {cfg.max_rmse_ratio:g} x the recent "
                    f"{rmse:.3f} m (a wrong minimum)"
                )
            if res.inlier_ratio < cfg.min_inlier_fraction_of_recent * inliers:
                return Refusal.WRONG_MINIMUM, (
                    f"inlier ratio {res.inlier_ratio:.2f} < {cfg.min_inlier_fraction_of_recent:g}"
                    f" x the recent {inliers:.2f} (a wrong minimum)"
                )
        return None

    def _prior_groups(self, stamp: int, T_pred: np.ndarray) -> list[list[tuple[str, np.ndarray]]]:
        """Named initial guesses in groups, tried in order: the constant-velocity prediction;
        (with ``fallback_priors``) the constant translation rate without turning and no motion
        at all; (with ``yaw_search_deg``) the prediction and the no-turn prior turned about
        base_link's z, one group per offset magnitude (+a and -a together) from the smallest,
        leaving out a guess within half the smallest offset of one tried before."""
        groups = [[("prediction", T_pred)]]
        if self._t_ns is None:
            return groups
        cfg = self.config
        dt = (stamp - self._t_ns) * 1e-9
        no_turn = self._T @ exp(np.concatenate([self._twist[:3] * dt, np.zeros(3)]))
        if cfg.fallback_priors:
            groups.append([("no_turn", no_turn), ("last_pose", self._T.copy())])
        if not cfg.yaw_search_deg:
            return groups
        sizes = sorted({abs(a) for a in cfg.yaw_search_deg})
        tried = [T_pred, no_turn]
        centres = (("yaw", T_pred), ("no_turn_yaw", no_turn))
        for size in sizes:
            group = []
            for name, C in centres:
                for a in (a for a in cfg.yaw_search_deg if abs(a) == size):
                    T0 = C @ pose_from_xyz_yaw(0.0, 0.0, 0.0, math.radians(a))
                    turns = [rotation_angle(inverse(T)[:3, :3] @ T0[:3, :3]) for T in tried]
                    if min(turns) >= math.radians(sizes[0] / 2):
                        group.append((f"{name}{a:+g}", T0))
                        tried.append(T0)
            groups.append(group)
        return groups

    def _reject(
        self,
        T_pred: np.ndarray,
        stamp: int,
        refusal: Refusal,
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
            T_pred, False, reason, result, cloud, stamp, twist, n_bad, clock.done(), refusal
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
