"""A simple pure-pursuit path follower for driving the twin (not the repeat controller).

It steers the simulated robot along a route from its ground-truth pose, to record data in the
twin. The estimator and the MPC of the repeat never use it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from virtr.core import path as P
from virtr.core.errors import InputError


@dataclass(frozen=True)
class FollowerConfig:
    """Pure-pursuit parameters."""

    cruise_speed_mps: float = 1.0
    """Forward speed on straight sections, m/s."""
    lookahead_m: float = 1.5
    """Distance ahead along the route of the pursued point, m."""
    max_omega_radps: float = 0.8
    """Yaw-rate command limit, rad/s."""
    max_lateral_accel_mps2: float = 0.4
    """Speed is reduced in curves so that v^2 * curvature stays below this, m/s^2."""
    ramp_m: float = 2.0
    """Distance over which speed ramps up at the start and down at the end, m."""
    goal_tolerance_m: float = 0.3
    """The route is complete when the robot is this close to its end, m."""
    spacing_m: float = 0.1
    """Resampling step of the route, m."""
    search_window_m: float = 5.0
    """Progress along the route is searched only this far ahead, so loops are followed, m."""

    def __post_init__(self) -> None:
        for name in ("cruise_speed_mps", "lookahead_m", "max_omega_radps", "spacing_m"):
            if not getattr(self, name) > 0:
                raise InputError(f"FollowerConfig.{name} must be > 0, got {getattr(self, name)}")


class PurePursuit:
    """Pure pursuit on an (N, 2) route in the map frame; keeps monotonic progress.

    Example:
        >>> import numpy as np
        >>> f = PurePursuit(np.array([[0.0, 0.0], [20.0, 0.0]]))
        >>> v, w = f.command(0.5, 0.0, 0.0)
        >>> bool(v > 0 and abs(w) < 1e-9)
        True
    """

    def __init__(self, route_xy_m: np.ndarray, config: FollowerConfig | None = None) -> None:
        self.config = config or FollowerConfig()
        self.route_xy_m = P.resample(
            np.asarray(route_xy_m, dtype=np.float64)[:, :2], self.config.spacing_m
        )
        self.s_m = P.cumulative_arc_length(self.route_xy_m)
        self.length_m = float(self.s_m[-1])
        self.curvature_per_m = P.curvature_per_m(self.route_xy_m)
        self.progress_m = 0.0
        self.done = False

    def _progress(self, xy: np.ndarray) -> float:
        c = self.config
        lo = np.searchsorted(self.s_m, self.progress_m - 0.5)
        hi = np.searchsorted(self.s_m, self.progress_m + c.search_window_m) + 2
        window = self.route_xy_m[lo:hi]
        if len(window) < 2:
            return self.length_m
        cp = P.closest_points(window, xy[None])
        return float(self.s_m[lo] + cp.arc_length_m[0])

    def command(self, x_m: float, y_m: float, yaw_rad: float) -> tuple[float, float]:
        """(v [m/s], omega [rad/s]) for the robot at (x, y, yaw) in the map frame."""
        c = self.config
        xy = np.array([x_m, y_m])
        self.progress_m = max(self.progress_m, self._progress(xy))
        remaining = self.length_m - self.progress_m
        if remaining < c.goal_tolerance_m or (
            remaining < c.lookahead_m
            and np.linalg.norm(xy - self.route_xy_m[-1]) < c.goal_tolerance_m
        ):
            self.done = True
            return 0.0, 0.0
        s_target = min(self.progress_m + c.lookahead_m, self.length_m)
        i = min(int(np.searchsorted(self.s_m, s_target)), len(self.s_m) - 1)
        target = self.route_xy_m[i]
        d = target - xy
        local_y = -np.sin(yaw_rad) * d[0] + np.cos(yaw_rad) * d[1]
        local_x = np.cos(yaw_rad) * d[0] + np.sin(yaw_rad) * d[1]
        L2 = max(local_x**2 + local_y**2, 1e-6)
        kappa = 2.0 * local_y / L2
        # Slow down for the sharpest curvature within the next few metres and near the ends.
        ahead = (self.s_m >= self.progress_m) & (self.s_m <= self.progress_m + 3.0)
        k_max = max(float(self.curvature_per_m[ahead].max(initial=0.0)), abs(kappa))
        v = min(c.cruise_speed_mps, np.sqrt(c.max_lateral_accel_mps2 / max(k_max, 1e-6)))
        ramp = min(1.0, (self.progress_m + 0.3) / c.ramp_m, (remaining + 0.1) / c.ramp_m)
        v = max(0.15, v * ramp)
        if local_x < 0:  # target behind: turn towards it first
            v = 0.1
        omega = float(np.clip(v * kappa, -c.max_omega_radps, c.max_omega_radps))
        return float(v), omega
