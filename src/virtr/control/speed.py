"""Reference speed along a taught path: cruise, start/end ramps, curvature and accel limits.

The schedule is computed on a uniform arc-length grid (``spacing_m``) of the path's xy
polyline (map frame), then read at any arc length by linear interpolation. At each arc length s
the speed is the minimum of

1. the cruise speed;
2. the start ramp ``v_start + (cruise - v_start) s / start_ramp_m``;
3. the end ramp ``v_crawl + (cruise - v_crawl) (L - s) / end_ramp_m`` (a crawl near the end so
   the robot can stop within the goal tolerance);
4. the curvature limits ``sqrt(a_lat_max / |kappa|)`` and ``omega_fraction * omega_max /
   |kappa|``, with |kappa| averaged over ``curvature_window_m`` (one kinked sample does not
   stop the robot) and then dilated by a moving maximum over the same window (the full limit
   holds from the very start of a curve);

then limited to a feasible acceleration/deceleration (a forward and a backward pass of
``v_i^2 <= v_j^2 + 2 a ds``) so the robot slows *before* a curve, and clamped below by the
minimum speed (a zero reference would never advance the horizon).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from virtr.core import path as P
from virtr.core.errors import ConfigError, InputError


@dataclass(frozen=True)
class SpeedConfig:
    """Parameters of the reference speed schedule."""

    cruise_speed_mps: float = 1.0
    """Speed on straight, open sections, m/s (VT&R3's published cruise)."""
    start_speed_mps: float = 0.2
    """Reference speed at the very start of the path, m/s (ramps up to cruise)."""
    start_ramp_m: float = 2.0
    """Distance over which the speed ramps from ``start_speed_mps`` to cruise, metres."""
    crawl_speed_mps: float = 0.1
    """Reference speed at the very end of the path, m/s (the robot then stops at the goal)."""
    end_ramp_m: float = 3.0
    """Distance before the end over which the speed ramps down to the crawl, metres."""
    max_lateral_accel_mps2: float = 0.5
    """Curve limit v^2 |kappa| <= this, m/s^2."""
    max_omega_radps: float = 0.5
    """The controller's yaw-rate bound, rad/s (VT&R3: 0.5); gives v <= f * omega_max / |kappa|."""
    omega_fraction: float = 0.8
    """Fraction f of ``max_omega_radps`` the reference may use, leaving the rest to correct."""
    max_accel_mps2: float = 0.5
    """Largest speed increase along the path, m/s^2 (forward pass)."""
    max_decel_mps2: float = 0.5
    """Largest speed decrease along the path, m/s^2 (backward pass: slow before curves)."""
    min_speed_mps: float = 0.1
    """Floor of the schedule everywhere, m/s (must be > 0 so the reference advances)."""
    curvature_window_m: float = 1.0
    """Width of the moving average, then moving maximum, applied to |curvature|, metres."""
    spacing_m: float = 0.05
    """Arc-length step of the internal grid, metres."""

    def __post_init__(self) -> None:
        for f in (
            "cruise_speed_mps",
            "start_speed_mps",
            "crawl_speed_mps",
            "max_lateral_accel_mps2",
            "max_omega_radps",
            "omega_fraction",
            "max_accel_mps2",
            "max_decel_mps2",
            "min_speed_mps",
            "spacing_m",
        ):
            v = getattr(self, f)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"SpeedConfig.{f} must be finite and > 0, got {v!r}")
        for f in ("start_ramp_m", "end_ramp_m", "curvature_window_m"):
            v = getattr(self, f)
            if not (np.isfinite(v) and v >= 0):
                raise ConfigError(f"SpeedConfig.{f} must be finite and >= 0, got {v!r}")
        if self.omega_fraction > 1.0:
            raise ConfigError(f"SpeedConfig.omega_fraction must be <= 1, got {self.omega_fraction}")
        low = max(self.start_speed_mps, self.crawl_speed_mps, self.min_speed_mps)
        if low > self.cruise_speed_mps:
            raise ConfigError(
                "SpeedConfig: start, crawl and min speeds must not exceed cruise_speed_mps "
                f"({self.cruise_speed_mps} m/s), got {low} m/s"
            )


def path_xy(path: np.ndarray) -> np.ndarray:
    """(N, 2) xy of an (N, 2) xy, (N, 3) x-y-yaw or (N, 4, 4) pose path, checked; metres."""
    p = np.asarray(path, dtype=np.float64)
    if p.ndim == 3 and p.shape[1:] == (4, 4):
        p = p[:, :2, 3]
    elif p.ndim == 2 and p.shape[1] in (2, 3):
        p = p[:, :2]
    else:
        raise InputError(
            f"path must be (N, 2) xy, (N, 3) x-y-yaw or (N, 4, 4) poses, got {p.shape}"
        )
    if len(p) < 2:
        raise InputError(f"path needs at least 2 points, got {len(p)}")
    if not np.all(np.isfinite(p)):
        raise InputError("path contains NaN or inf")
    return p


class SpeedSchedule:
    """Reference speed v_ref(s) along a path.

    Attributes:
        s_m: (N,) arc length (xy) of each input path sample, metres.
        v_mps: (N,) reference speed at each input sample, m/s.
        length_m: total xy length of the path, metres.

    Example:
        >>> import numpy as np
        >>> line = np.stack([np.linspace(0, 20, 201), np.zeros(201)], 1)
        >>> sched = SpeedSchedule(line, SpeedConfig())
        >>> round(float(sched.at(10.0)), 3), round(float(sched.v_mps[-1]), 3)
        (1.0, 0.1)
    """

    def __init__(self, path: np.ndarray, config: SpeedConfig | None = None) -> None:
        self.config = c = config or SpeedConfig()
        xy = path_xy(path)
        self.s_m = P.cumulative_arc_length(xy)
        self.length_m = float(self.s_m[-1])
        if self.length_m <= 1e-9:
            raise InputError("path has zero length; give at least two distinct points")
        grid_xy = P.resample(xy, c.spacing_m)
        self._grid_s = P.cumulative_arc_length(grid_xy)
        kappa = np.abs(P.curvature_per_m(grid_xy))
        n = int(round(c.curvature_window_m / c.spacing_m)) | 1  # odd window, in samples
        if n > 1 and len(kappa) > 2:
            from scipy.ndimage import maximum_filter1d, uniform_filter1d

            # Average (one kinked sample does not stop the robot), then take the largest
            # average within the window (the full limit holds from where a curve begins).
            kappa = maximum_filter1d(uniform_filter1d(kappa, n, mode="nearest"), n, mode="nearest")
        self._grid_kappa = kappa
        self._grid_v = self._profile(self._grid_s, kappa)
        self.v_mps = self.at(self.s_m)

    def _profile(self, s: np.ndarray, kappa: np.ndarray) -> np.ndarray:
        c = self.config
        L = s[-1]
        v = np.full(len(s), c.cruise_speed_mps)
        if c.start_ramp_m > 0:
            v = np.minimum(
                v, c.start_speed_mps + (c.cruise_speed_mps - c.start_speed_mps) * s / c.start_ramp_m
            )
        if c.end_ramp_m > 0:
            v = np.minimum(
                v,
                c.crawl_speed_mps
                + (c.cruise_speed_mps - c.crawl_speed_mps) * (L - s) / c.end_ramp_m,
            )
        v[-1] = min(v[-1], c.crawl_speed_mps)
        k = np.maximum(kappa, 1e-9)
        v = np.minimum(v, np.sqrt(c.max_lateral_accel_mps2 / k))
        v = np.minimum(v, c.omega_fraction * c.max_omega_radps / k)
        v = np.maximum(v, c.min_speed_mps)
        ds = np.diff(s)
        v2 = v * v
        for i in range(1, len(v2)):  # acceleration limit, forward
            v2[i] = min(v2[i], v2[i - 1] + 2.0 * c.max_accel_mps2 * ds[i - 1])
        for i in range(len(v2) - 2, -1, -1):  # deceleration limit, backward
            v2[i] = min(v2[i], v2[i + 1] + 2.0 * c.max_decel_mps2 * ds[i])
        return np.maximum(np.sqrt(v2), c.min_speed_mps)

    @property
    def curvature_per_m(self) -> tuple[np.ndarray, np.ndarray]:
        """(s_m (M,), |kappa| (M,)) of the internal grid, metres and 1/m (smoothed)."""
        return self._grid_s, self._grid_kappa

    def at(self, s_m: np.ndarray | float) -> np.ndarray | float:
        """Reference speed in m/s at arc length(s) ``s_m`` (metres), clamped to [0, length]."""
        out = np.interp(np.clip(s_m, 0.0, self.length_m), self._grid_s, self._grid_v)
        return float(out) if np.ndim(out) == 0 else out


def speed_schedule(path: np.ndarray, config: SpeedConfig | None = None) -> np.ndarray:
    """(N,) reference speed in m/s at each sample of an (N, 2|3) or (N, 4, 4) path."""
    return SpeedSchedule(path, config).v_mps
