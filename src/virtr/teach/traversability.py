"""Can the robot drive this route over the reconstruction? Slope, clearance and coverage.

Checked at poses every ``sample_spacing_m`` along the route (:func:`check_route`), on the
reconstruction's heightfield (``SITE/recon/heightfield.npz``, never the truth):

- **slope**: angle of the ground gradient (``ground_z_m``, central differences) under the
  robot's centre, above ``max_slope_deg``;
- **clearance**: distance from the robot's footprint (a ``footprint_length_m`` x
  ``footprint_width_m`` rectangle about base_link, aligned with the heading) to the nearest
  obstacle cell (``surface_z_m - ground_z_m > obstacle_height_m``), below ``clearance_m``.
  Distances are from cell centres minus half a cell (a cell is solid out to its edges);
- **coverage**: part of the footprint over cells without reconstructed points (after closing
  holes smaller than ``coverage_hole_m``) or outside the grid.

Consecutive failing samples of one kind form one :class:`TraversabilityIssue` reported with
the arc length and xy where it starts and its worst value.

Example:
    >>> import numpy as np
    >>> from virtr.world.model import Heightfield
    >>> z = np.zeros((41, 81)); s = z.copy(); s[:, 60:] = 3.0     # a wall at x >= 10 m
    >>> hf = Heightfield(np.array([-20.0, -10.0]), 0.5, z, s)
    >>> rep = check_route(np.array([[-15.0, 0.0], [15.0, 0.0]]), hf, np.ones_like(z, bool))
    >>> rep.issues[0].kind, round(rep.issues[0].start_arc_m)
    ('clearance', 24)
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from virtr.core import path as P
from virtr.core.errors import ConfigError, InputError
from virtr.world.model import Heightfield

KINDS = ("slope", "clearance", "coverage")


@dataclass(frozen=True)
class TraversabilityConfig:
    """Limits of the traversability check (the Clearpath Warthog's footprint by default)."""

    max_slope_deg: float = 20.0
    """Steepest ground slope under the robot, degrees."""
    obstacle_height_m: float = 0.3
    """A cell whose surface is this much above the ground is an obstacle, metres."""
    clearance_m: float = 0.3
    """Smallest allowed distance from the footprint's edge to an obstacle, metres; closer is
    reported as tight (not blocking)."""
    collision_tolerance_m: float = 0.15
    """The route is blocked where the footprint shrunk by this margin on every side holds an
    obstacle cell, metres; overlap of the outer band alone is put down to reconstruction noise
    and DSM cells, and reported as tight."""
    footprint_length_m: float = 1.52
    """Robot length along its x axis, metres (centred on base_link)."""
    footprint_width_m: float = 1.38
    """Robot width along its y axis, metres."""
    coverage_hole_m: float = 1.0
    """Holes in the coverage mask narrower than this are closed (sparse clouds), metres."""
    sample_spacing_m: float = 0.25
    """Spacing of the checked poses along the route, metres."""

    def __post_init__(self) -> None:
        for f in ("max_slope_deg", "obstacle_height_m", "footprint_length_m",
                  "footprint_width_m", "sample_spacing_m"):  # fmt: skip
            if not getattr(self, f) > 0:
                raise ConfigError(f"TraversabilityConfig.{f} must be > 0, got {getattr(self, f)}")
        if self.clearance_m < 0 or self.coverage_hole_m < 0 or self.collision_tolerance_m < 0:
            raise ConfigError("clearance_m, collision_tolerance_m and coverage_hole_m must be >= 0")


@dataclass(frozen=True)
class TraversabilityIssue:
    """One stretch of route that fails a check.

    Attributes:
        kind: ``slope``, ``clearance`` or ``coverage``.
        start_arc_m, end_arc_m: arc length along the route where it starts and ends, metres.
        xy_m: (2,) map-frame position where it starts.
        worst: worst value (slope deg, signed clearance m (< 0: the footprint reaches into
            obstacle cells), uncovered footprint fraction).
        limit: the limit it breaks (same unit).
        blocking: the route cannot be driven here (see :attr:`TraversabilityConfig`).
    """

    kind: str
    start_arc_m: float
    end_arc_m: float
    xy_m: np.ndarray
    worst: float
    limit: float
    blocking: bool = True

    def describe(self) -> str:
        """One line for a person: what, where, how bad."""
        what = {
            "slope": f"ground slope {self.worst:.1f} deg > {self.limit:.1f} deg",
            "clearance": f"clearance {self.worst:.2f} m to an obstacle < {self.limit:.2f} m"
            + ("" if self.blocking else " (tight)"),
            "coverage": f"{100 * self.worst:.0f} % of the footprint outside the reconstruction",
        }[self.kind]
        return (
            f"{what} from {self.start_arc_m:.1f} m to {self.end_arc_m:.1f} m along the route, "
            f"starting at ({self.xy_m[0]:.1f}, {self.xy_m[1]:.1f}) m"
        )

    def to_dict(self) -> dict:
        """JSON-ready form."""
        return {
            "kind": self.kind,
            "start_arc_m": self.start_arc_m,
            "end_arc_m": self.end_arc_m,
            "xy_m": [float(v) for v in self.xy_m],
            "worst": self.worst,
            "limit": self.limit,
            "blocking": self.blocking,
            "message": self.describe(),
        }


@dataclass(frozen=True)
class TraversabilityReport:
    """Result of :func:`check_route`.

    Attributes:
        arc_m: (K,) arc length of the checked poses, metres.
        xy_m: (K, 2) their positions.
        slope_deg: (K,) ground slope under the centre, degrees.
        clearance_m: (K,) footprint-to-obstacle distance, metres (inf: no obstacle).
        uncovered: (K,) fraction of footprint samples outside the reconstruction.
        issues: failing stretches, in route order.
    """

    arc_m: np.ndarray
    xy_m: np.ndarray
    slope_deg: np.ndarray
    clearance_m: np.ndarray
    uncovered: np.ndarray
    issues: tuple[TraversabilityIssue, ...]

    @property
    def ok(self) -> bool:
        """True when no check fails (not even a tight clearance)."""
        return not self.issues

    @property
    def drivable(self) -> bool:
        """True when no issue blocks the route (tight clearances allowed)."""
        return not any(i.blocking for i in self.issues)

    def blocking_messages(self) -> list[str]:
        """One line per blocking issue."""
        return [i.describe() for i in self.issues if i.blocking]

    def messages(self) -> list[str]:
        """One line per issue."""
        return [i.describe() for i in self.issues]


def _footprint_offsets(cfg: TraversabilityConfig, resolution_m: float) -> np.ndarray:
    """(F, 2) base-frame sample points on and inside the footprint rectangle."""
    a, b = cfg.footprint_length_m / 2, cfg.footprint_width_m / 2
    step = min(resolution_m / 2, 0.25)
    xs = np.linspace(-a, a, max(2, int(np.ceil(2 * a / step)) + 1))
    ys = np.linspace(-b, b, max(2, int(np.ceil(2 * b / step)) + 1))
    gx, gy = np.meshgrid(xs, ys)
    return np.column_stack([gx.ravel(), gy.ravel()])


def _grid_lookup(hf: Heightfield, grid: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, ...]:
    H, W = hf.shape
    c = np.round((xy[..., 0] - hf.origin_xy_m[0]) / hf.resolution_m).astype(np.int64)
    r = np.round((xy[..., 1] - hf.origin_xy_m[1]) / hf.resolution_m).astype(np.int64)
    inside = (c >= 0) & (c < W) & (r >= 0) & (r < H)
    return grid[np.clip(r, 0, H - 1), np.clip(c, 0, W - 1)], inside


def _stretches(
    kind: str, bad: np.ndarray, value: np.ndarray, worst_max: bool, limit: float,
    s: np.ndarray, xy: np.ndarray,
) -> list[TraversabilityIssue]:  # fmt: skip
    out = []
    idx = np.flatnonzero(bad)
    if not len(idx):
        return out
    breaks = np.flatnonzero(np.diff(idx) > 1)
    for lo, hi in zip(np.r_[0, breaks + 1], np.r_[breaks, len(idx) - 1], strict=True):
        i0, i1 = idx[lo], idx[hi]
        seg = value[i0 : i1 + 1]
        worst = float(seg.max() if worst_max else seg.min())
        out.append(TraversabilityIssue(kind, float(s[i0]), float(s[i1]), xy[i0].copy(), worst,
                                       float(limit)))  # fmt: skip
    return out


def _clearance_stretches(
    clearance: np.ndarray,
    hit: np.ndarray,
    cfg: TraversabilityConfig,
    s: np.ndarray,
    xy: np.ndarray,
) -> list[TraversabilityIssue]:
    """Blocking stretches (``hit``: an obstacle inside the shrunk footprint), then tight ones."""
    tight = (clearance < cfg.clearance_m) & ~hit
    blocking = _stretches("clearance", hit, clearance, False, cfg.clearance_m, s, xy)
    tights = _stretches("clearance", tight, clearance, False, cfg.clearance_m, s, xy)
    return blocking + [dataclasses.replace(i, blocking=False) for i in tights]


def check_poses(
    xy_m: np.ndarray,
    yaw_rad: np.ndarray,
    heightfield: Heightfield,
    coverage: np.ndarray | None,
    config: TraversabilityConfig | None = None,
) -> TraversabilityReport:
    """Check robot poses (K, 2) xy with (K,) headings (in route order) on a heightfield.

    Args:
        coverage: (H, W) bool cells holding reconstructed points; None = all covered.
    """
    from scipy import ndimage

    cfg = config or TraversabilityConfig()
    xy = np.asarray(xy_m, dtype=np.float64)[:, :2]
    yaw = np.asarray(yaw_rad, dtype=np.float64)
    if len(xy) < 2 or yaw.shape != (len(xy),):
        raise InputError(f"check_poses needs (K, 2) xy and (K,) yaw, K >= 2; got {xy.shape}")
    hf = heightfield
    res = hf.resolution_m
    s = P.cumulative_arc_length(xy)
    # Slope under the centre.
    gy, gx = np.gradient(np.asarray(hf.ground_z_m, dtype=np.float64), res)
    slope_grid = np.degrees(np.arctan(np.hypot(gx, gy)))
    slope, _ = _grid_lookup(hf, slope_grid, xy)
    # Footprint samples in the map frame: (K, F, 2).
    off = _footprint_offsets(cfg, res)
    c, sn = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    fp = np.stack([xy[:, None, 0] + c * off[:, 0] - sn * off[:, 1],
                   xy[:, None, 1] + sn * off[:, 0] + c * off[:, 1]], axis=-1)  # fmt: skip
    # Clearance: distance transform to obstacle cells, minimum over the footprint.
    obstacle = (np.asarray(hf.surface_z_m) - np.asarray(hf.ground_z_m)) > cfg.obstacle_height_m
    if obstacle.any():
        # Signed distance to the obstacle cells' edges: < 0 inside (penetration depth).
        outside = ndimage.distance_transform_edt(~obstacle) * res - res / 2
        inside = ndimage.distance_transform_edt(obstacle) * res - res / 2
        dist = np.where(obstacle, -np.maximum(inside, 0.0), np.maximum(outside, 0.0))
        d_fp, _ = _grid_lookup(hf, dist, fp)
        clearance = d_fp.min(axis=1)
        # Blocked: the footprint shrunk by the tolerance holds an obstacle cell (so a thin
        # fence crossed by the robot blocks, however shallow its signed distance).
        tol = cfg.collision_tolerance_m
        core = (np.abs(off[:, 0]) <= cfg.footprint_length_m / 2 - tol) & (
            np.abs(off[:, 1]) <= cfg.footprint_width_m / 2 - tol
        )
        o_fp, _ = _grid_lookup(hf, obstacle, fp[:, core])
        hit = o_fp.any(axis=1)
    else:
        clearance = np.full(len(xy), np.inf)
        hit = np.zeros(len(xy), dtype=bool)
    # Coverage: footprint samples over covered cells (small holes closed), inside the grid.
    if coverage is None:
        cov = np.ones(hf.shape, dtype=bool)
    else:
        cov = np.asarray(coverage, dtype=bool)
        if cov.shape != hf.shape:
            raise InputError(f"coverage {cov.shape} must match the heightfield {hf.shape}")
        k = int(np.ceil(cfg.coverage_hole_m / res))
        if k > 0:
            cov = ndimage.binary_closing(cov, structure=np.ones((k + 1, k + 1)), border_value=1)
    c_fp, inside = _grid_lookup(hf, cov, fp)
    uncovered = 1.0 - (c_fp & inside).mean(axis=1)
    issues = (
        _stretches("slope", slope > cfg.max_slope_deg, slope, True, cfg.max_slope_deg, s, xy)
        + _clearance_stretches(clearance, hit, cfg, s, xy)
        + _stretches("coverage", uncovered > 0, uncovered, True, 0.0, s, xy)
    )
    issues.sort(key=lambda i: i.start_arc_m)
    return TraversabilityReport(s, xy, slope, clearance, uncovered, tuple(issues))


def check_route(
    route_xy_m: np.ndarray,
    heightfield: Heightfield,
    coverage: np.ndarray | None,
    config: TraversabilityConfig | None = None,
) -> TraversabilityReport:
    """Check a planned (N, 2) route: poses every ``sample_spacing_m``, heading along it."""
    cfg = config or TraversabilityConfig()
    dense = P.resample(np.asarray(route_xy_m, dtype=np.float64)[:, :2], cfg.sample_spacing_m)
    return check_poses(dense, P.headings_rad(dense), heightfield, coverage, cfg)
