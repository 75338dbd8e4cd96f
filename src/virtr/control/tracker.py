"""The path tracker the repeat loop calls every control tick.

Per tick, with the robot's *estimated* pose (x, y, yaw in the path's frame, usually the map):

1. project the pose on the path inside a window around the last progress (so a loop whose end
   lies near its start, or a path that crosses itself, is followed in order), and keep the
   progress monotone;
2. stop for good once the robot is near the end in arc length and within the goal tolerances;
3. build the horizon reference by advancing along the path at the scheduled speed;
4. solve the MPC and return its first command (zero if the solve failed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from virtr.control.mpc import MpcConfig, MpcSolution, UnicycleMpc
from virtr.control.speed import SpeedConfig, SpeedSchedule, path_xy
from virtr.core import path as P
from virtr.core.errors import ConfigError, InputError
from virtr.core.path import wrap_angle

HEADING_SOURCES = ("travel", "path")


@dataclass(frozen=True)
class TrackerConfig:
    """Parameters of the path tracker (the MPC and speed schedule have their own configs)."""

    goal_tolerance_m: float = 0.2
    """The route is complete when the robot is this close (xy) to the path's end, metres."""
    goal_heading_tolerance_rad: float = 0.1
    """... and its heading is within this of the path's final heading, radians."""
    goal_search_m: float = 1.0
    """The goal test runs only when less than this arc length remains, metres (a loop's start
    lies next to its end)."""
    goal_arrive_m: float = 0.05
    """... and the progress has come this close to the end in arc length, metres (so the robot
    stops at the end rather than on the edge of the tolerance)."""
    search_ahead_m: float = 5.0
    """Progress is searched at most this far ahead of the last progress, metres."""
    search_back_m: float = 1.0
    """... and this far behind it, metres (progress itself never decreases)."""
    spacing_m: float = 0.05
    """The path is resampled to this arc-length step, metres."""
    heading_source: str = "travel"
    """Reference heading: ``"travel"`` = direction of the xy polyline (what a unicycle can
    follow), ``"path"`` = the yaw given with the path ((N, 3) or (N, 4, 4) input only)."""
    command_delay_s: float = 0.0
    """How long after it is given a command takes hold, seconds (the command held until the
    next tick, the base's velocity loop and inertia). The MPC then plans from the pose that
    the last command will have reached by then (an arc, :func:`unicycle_pose_after`), so that
    a turn is begun in time instead of late and wide. It uses the commands, not a measured
    velocity, so noise in the odometry's velocity does not reach the plan. The reported
    lateral and heading errors stay those of the given pose. 0: plan from the given pose.
    This is the base's own lag once the command is applied; the delay before it is applied
    is compensated separately (``RepeatConfig.compute_latency_s``, the robot node's
    ``actuation_delay_s``). Off by default: in the twin, 0.1 s lowered the corrected dome
    repeat's max error at its sharpest corner (25.0-26.7 to 24.4 cm, two runs) but raised
    parking's slightly (default error model 6.5 to 7.2 cm, estimated RMSE 1.2 to 1.4 cm): the
    twin's Warthog answers a yaw-rate step within ~0.07 s. A base slower than that gains."""

    def __post_init__(self) -> None:
        for f in (
            "goal_tolerance_m",
            "goal_heading_tolerance_rad",
            "goal_search_m",
            "goal_arrive_m",
            "search_ahead_m",
            "spacing_m",
        ):
            v = getattr(self, f)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"TrackerConfig.{f} must be finite and > 0, got {v!r}")
        if not (np.isfinite(self.search_back_m) and self.search_back_m >= 0):
            raise ConfigError(
                f"TrackerConfig.search_back_m must be >= 0, got {self.search_back_m!r}"
            )
        if not (np.isfinite(self.command_delay_s) and 0.0 <= self.command_delay_s <= 1.0):
            raise ConfigError(
                f"TrackerConfig.command_delay_s must be in [0, 1] s, got {self.command_delay_s!r}"
            )
        if self.heading_source not in HEADING_SOURCES:
            raise ConfigError(
                f"TrackerConfig.heading_source must be one of {HEADING_SOURCES}, "
                f"got {self.heading_source!r}"
            )


@dataclass(frozen=True)
class TrackerCommand:
    """What the tracker asks of the robot this tick.

    Attributes:
        v_mps: forward speed command, m/s (0 when done or not ok).
        omega_radps: yaw-rate command, rad/s (0 when done or not ok).
        arc_length_m: progress along the path (xy arc length from its start), metres.
        lateral_error_m: signed cross-track error, + = robot left of the path, metres.
        heading_error_rad: robot yaw minus the path's heading at the projection, wrapped.
        done: the route is complete (latched); the command is zero.
        ok: the MPC solved (True when done).
        status: ``"tracking"``, ``"done"`` or the MPC's failure status.
        solve_time_s: MPC wall time this tick, seconds (0 when not solved).
        solution: the MPC's solution (None when done).
    """

    v_mps: float
    omega_radps: float
    arc_length_m: float
    lateral_error_m: float
    heading_error_rad: float
    done: bool
    ok: bool
    status: str
    solve_time_s: float
    solution: MpcSolution | None = None


def unicycle_pose_after(pose_xyyaw: np.ndarray, u: np.ndarray, duration_s: float) -> np.ndarray:
    """(3,) pose (x [m], y [m], yaw [rad]) reached from ``pose_xyyaw`` (3,) by holding the
    command ``u`` = (v [m/s], omega [rad/s]) for ``duration_s`` seconds (an exact arc).

    Example:
        >>> p = unicycle_pose_after(np.zeros(3), np.array([1.0, np.pi / 2]), 1.0)
        >>> np.round(p, 3).tolist()  # a quarter circle of radius 2 / pi
        [0.637, 0.637, 1.571]
    """
    x, y, yaw = (float(a) for a in pose_xyyaw)
    v, w = float(u[0]), float(u[1])
    dyaw = w * duration_s
    if abs(dyaw) < 1e-9:  # straight (the arc's limit)
        d = v * duration_s
        return np.array([x + d * np.cos(yaw), y + d * np.sin(yaw), float(wrap_angle(yaw))])
    r = v / w
    return np.array(
        [
            x + r * (np.sin(yaw + dyaw) - np.sin(yaw)),
            y - r * (np.cos(yaw + dyaw) - np.cos(yaw)),
            float(wrap_angle(yaw + dyaw)),
        ]
    )


def _as_xy_yaw(path: object) -> tuple[np.ndarray, np.ndarray | None]:
    """(N, 2) xy and (N,) yaw (or None) of a path given as xy, x-y-yaw, poses or TeachPath."""
    T = getattr(path, "T_map_base", None)
    p = np.asarray(T if T is not None else path, dtype=np.float64)
    xy = path_xy(p)
    if p.ndim == 3:
        yaw = np.arctan2(p[:, 1, 0], p[:, 0, 0])
    elif p.shape[1] == 3:
        yaw = p[:, 2]
    else:
        yaw = None
    return xy, yaw


class PathTracker:
    """Track a taught path with the unicycle MPC, from estimated poses.

    Args:
        path: the path in the frame of the poses given to :meth:`update`: (N, 2) xy, (N, 3)
            x-y-yaw, (N, 4, 4) poses ``T_map_base`` or a :class:`virtr.core.types.TeachPath`;
            metres and radians, N >= 2 distinct points.
        mpc_config, speed_config, config: the stages' configs (defaults when None).

    Example:
        >>> import numpy as np
        >>> line = np.stack([np.linspace(0.0, 10.0, 101), np.zeros(101)], 1)
        >>> tracker = PathTracker(line)
        >>> cmd = tracker.update(np.array([0.0, 0.1, 0.0]))
        >>> cmd.ok, cmd.done, round(cmd.lateral_error_m, 3)
        (True, False, 0.1)
        >>> bool(cmd.v_mps > 0 and cmd.omega_radps < 0)
        True
    """

    def __init__(
        self,
        path: object,
        mpc_config: MpcConfig | None = None,
        speed_config: SpeedConfig | None = None,
        config: TrackerConfig | None = None,
    ) -> None:
        self.config = c = config or TrackerConfig()
        xy, yaw = _as_xy_yaw(path)
        s_in = P.cumulative_arc_length(xy)
        keep = np.concatenate([[True], np.diff(s_in) > 1e-9])
        xy, s_in = xy[keep], s_in[keep]
        if len(xy) < 2:
            raise InputError("path has zero length; give at least two distinct points")
        self.xy_m = P.resample(xy, c.spacing_m)
        self.s_m = P.cumulative_arc_length(self.xy_m)
        self.length_m = float(self.s_m[-1])
        if c.heading_source == "path":
            if yaw is None:
                raise InputError('heading_source="path" needs an (N, 3) or (N, 4, 4) path')
            self._yaw_unwrapped = np.interp(self.s_m, s_in, np.unwrap(yaw[keep]))
        else:
            d = np.diff(self.xy_m, axis=0)
            seg_yaw = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
            s_mid = 0.5 * (self.s_m[:-1] + self.s_m[1:])
            self._yaw_unwrapped = np.interp(self.s_m, s_mid, seg_yaw)
        self.mpc = UnicycleMpc(mpc_config)
        self.speed = SpeedSchedule(self.xy_m, speed_config)
        mc, sc = self.mpc.config, self.speed.config
        if sc.max_omega_radps > mc.max_omega_radps or sc.cruise_speed_mps > mc.max_speed_mps:
            raise ConfigError(
                f"SpeedConfig (cruise {sc.cruise_speed_mps} m/s, omega {sc.max_omega_radps} "
                f"rad/s) must stay within MpcConfig's bounds ({mc.max_speed_mps} m/s, "
                f"{mc.max_omega_radps} rad/s)"
            )
        self.reset()

    def reset(self, start_arc_length_m: float = 0.0) -> None:
        """Start over (robot at rest) with progress ``start_arc_length_m`` metres."""
        self.progress_m = float(np.clip(start_arc_length_m, 0.0, self.length_m))
        self.done = False
        self._u_prev = np.zeros(2)

    @property
    def end_xyyaw(self) -> np.ndarray:
        """(3,) goal pose: the path's last point and final heading (m, m, rad)."""
        return np.array([*self.xy_m[-1], wrap_angle(self._yaw_unwrapped[-1])])

    def pose_at(self, s_m: np.ndarray) -> np.ndarray:
        """(M, 3) path poses (x, y, yaw) at arc lengths (M,) in metres, clamped to the path."""
        s = np.clip(np.asarray(s_m, dtype=np.float64), 0.0, self.length_m)
        return np.stack(
            [
                np.interp(s, self.s_m, self.xy_m[:, 0]),
                np.interp(s, self.s_m, self.xy_m[:, 1]),
                np.interp(s, self.s_m, self._yaw_unwrapped),
            ],
            axis=-1,
        )

    def _project(self, xy: np.ndarray) -> tuple[float, float]:
        """(arc length [m], signed lateral [m]) of xy on the path window around the progress."""
        c = self.config
        lo = max(0, int(np.searchsorted(self.s_m, self.progress_m - c.search_back_m)) - 1)
        hi = min(
            len(self.s_m), int(np.searchsorted(self.s_m, self.progress_m + c.search_ahead_m)) + 2
        )
        cp = P.closest_points(self.xy_m[lo:hi], xy[None])
        return float(self.s_m[lo] + cp.arc_length_m[0]), float(cp.lateral_m[0])

    def _reference(self, s0: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Horizon reference from arc length s0: poses (H+1, 3), v_ref (H,), omega_ref (H,)."""
        mc = self.mpc.config
        H, dt = mc.horizon_steps, mc.dt_s
        s = np.empty(H + 1)
        s[0] = s0
        for k in range(H):  # advance at the scheduled speed (midpoint rule)
            v0 = self.speed.at(s[k])
            s[k + 1] = min(self.length_m, s[k] + dt * self.speed.at(s[k] + 0.5 * dt * v0))
        ref = self.pose_at(s)
        v_ref = np.diff(s) / dt
        omega_ref = np.diff(ref[:, 2]) / dt
        ref[:, 2] = wrap_angle(ref[:, 2])
        return ref, v_ref, omega_ref

    def update(self, pose_xyyaw: np.ndarray) -> TrackerCommand:
        """One control tick from the estimated pose (3,) = (x [m], y [m], yaw [rad]).

        Raises:
            InputError: the pose is not 3 finite numbers.
        """
        x = np.asarray(pose_xyyaw, dtype=np.float64).reshape(-1)
        if x.shape != (3,) or not np.all(np.isfinite(x)):
            raise InputError(f"pose must be 3 finite numbers (x, y, yaw), got {pose_xyyaw!r}")
        c = self.config
        s_proj, lateral = self._project(x[:2])
        self.progress_m = max(self.progress_m, s_proj)
        heading_err = float(wrap_angle(x[2] - self._yaw_unwrapped_at(s_proj)))
        end = self.end_xyyaw
        remaining = self.length_m - self.progress_m
        if not self.done and remaining < c.goal_search_m:
            arrived = remaining < c.goal_arrive_m
            near = np.hypot(*(x[:2] - end[:2])) < c.goal_tolerance_m
            aligned = abs(wrap_angle(x[2] - end[2])) < c.goal_heading_tolerance_rad
            self.done = bool(arrived and near and aligned)
        if self.done:
            self._u_prev = np.zeros(2)
            return TrackerCommand(
                0.0, 0.0, self.progress_m, lateral, heading_err, True, True, "done", 0.0, None
            )
        x_plan, s_plan = x, self.progress_m
        if c.command_delay_s > 0:  # plan from where the last command will have taken it
            x_plan = unicycle_pose_after(x, self._u_prev, c.command_delay_s)
            s_plan = max(self.progress_m, self._project(x_plan[:2])[0])
        ref, v_ref, omega_ref = self._reference(s_plan)
        sol = self.mpc.solve(x_plan, ref, v_ref, omega_ref, u_prev=self._u_prev)
        self._u_prev = np.array([sol.v_mps, sol.omega_radps])
        return TrackerCommand(
            sol.v_mps,
            sol.omega_radps,
            self.progress_m,
            lateral,
            heading_err,
            False,
            sol.ok,
            "tracking" if sol.ok else sol.status,
            sol.solve_time_s,
            sol,
        )

    def _yaw_unwrapped_at(self, s_m: float) -> float:
        return float(np.interp(s_m, self.s_m, self._yaw_unwrapped))
