"""Live HUD figures under the robot: slope, clearance, coverage, and the virtual ruler.

The grids are those of :mod:`virtr.teach.traversability` (same definitions and limits: ground
slope by central differences, signed distance to obstacle cells minus half a cell, coverage
with small holes closed), precomputed once so that one pose costs a few lookups. The saved
route itself is checked by :func:`virtr.teach.traversability.check_poses`.

The ruler is the paper's: the signed lateral offset of the nearest ground mark from the outer
edge of the REAR-RIGHT tyre, in base_link's y (+ = the mark is to the left of the tyre edge).

Example:
    >>> import numpy as np
    >>> from virtr.world.model import Heightfield
    >>> z = np.zeros((41, 81)); s = z.copy(); s[:, 60:] = 3.0     # a wall at x >= 10 m
    >>> probe = TerrainProbe(Heightfield(np.array([-20.0, -10.0]), 0.5, z, s), None)
    >>> r = probe.at(np.array([6.0, 0.0]), 0.0)
    >>> round(r["clearance_m"], 2), r["slope_deg"], r["clearance_warning"]
    (2.75, 0.0, False)
"""

from __future__ import annotations

import numpy as np

from virtr.sim.warthog import WarthogParams
from virtr.teach.traversability import TraversabilityConfig
from virtr.world.model import Heightfield


class TerrainProbe:
    """Slope, clearance and coverage at one robot pose on the reconstruction's grids.

    Args:
        heightfield: the reconstruction's heightfield (map frame, metres).
        coverage: (H, W) bool reconstructed cells, or None (all covered).
        config: traversability limits and the robot footprint.
    """

    def __init__(
        self,
        heightfield: Heightfield,
        coverage: np.ndarray | None,
        config: TraversabilityConfig | None = None,
    ) -> None:
        from scipy import ndimage

        self.config = cfg = config or TraversabilityConfig()
        self.hf = hf = heightfield
        res = hf.resolution_m
        gy, gx = np.gradient(np.asarray(hf.ground_z_m, dtype=np.float64), res)
        self.slope_deg = np.degrees(np.arctan(np.hypot(gx, gy)))
        obstacle = (np.asarray(hf.surface_z_m) - np.asarray(hf.ground_z_m)) > cfg.obstacle_height_m
        if obstacle.any():
            outside = ndimage.distance_transform_edt(~obstacle) * res - res / 2
            inside = ndimage.distance_transform_edt(obstacle) * res - res / 2
            self.dist_m = np.where(obstacle, -np.maximum(inside, 0), np.maximum(outside, 0))
        else:
            self.dist_m = np.full(hf.shape, np.inf)
        if coverage is None:
            self.covered = np.ones(hf.shape, dtype=bool)
        else:
            cov = np.asarray(coverage, dtype=bool)
            k = int(np.ceil(cfg.coverage_hole_m / res))
            if k > 0:
                cov = ndimage.binary_closing(cov, structure=np.ones((k + 1, k + 1)), border_value=1)
            self.covered = cov
        a, b = cfg.footprint_length_m / 2, cfg.footprint_width_m / 2
        step = min(res / 2, 0.25)
        xs = np.linspace(-a, a, max(2, int(np.ceil(2 * a / step)) + 1))
        ys = np.linspace(-b, b, max(2, int(np.ceil(2 * b / step)) + 1))
        gxs, gys = np.meshgrid(xs, ys)
        self._footprint = np.column_stack([gxs.ravel(), gys.ravel()])

    def _lookup(self, grid: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        H, W = self.hf.shape
        c = np.round((xy[..., 0] - self.hf.origin_xy_m[0]) / self.hf.resolution_m).astype(int)
        r = np.round((xy[..., 1] - self.hf.origin_xy_m[1]) / self.hf.resolution_m).astype(int)
        inside = (c >= 0) & (c < W) & (r >= 0) & (r < H)
        return grid[np.clip(r, 0, H - 1), np.clip(c, 0, W - 1)], inside

    def at(self, xy_m: np.ndarray, yaw_rad: float) -> dict:
        """HUD figures at map position (2,) with heading ``yaw_rad``.

        Returns:
            ``slope_deg`` under the centre, ``clearance_m`` footprint-to-obstacle (None: no
            obstacle), ``uncovered`` footprint fraction outside the reconstruction, and the
            ``*_warning`` flags against the config's limits.
        """
        cfg = self.config
        xy = np.asarray(xy_m, dtype=np.float64)[:2]
        c, s = np.cos(yaw_rad), np.sin(yaw_rad)
        fp = xy + self._footprint @ np.array([[c, s], [-s, c]])
        slope, _ = self._lookup(self.slope_deg, xy[None])
        dist, _ = self._lookup(self.dist_m, fp)
        cov, inside = self._lookup(self.covered, fp)
        clearance = float(dist.min())
        uncovered = float(1.0 - (cov & inside).mean())
        return {
            "slope_deg": round(float(slope[0]), 2),
            "clearance_m": None if not np.isfinite(clearance) else round(clearance, 3),
            "uncovered": round(uncovered, 3),
            "slope_warning": bool(slope[0] > cfg.max_slope_deg),
            "clearance_warning": bool(clearance < cfg.clearance_m),
            "coverage_warning": bool(uncovered > 0),
        }


def rear_right_tyre_edge_base_m(params: WarthogParams | None = None) -> np.ndarray:
    """(2,) base_link xy of the outer edge of the rear-right tyre (centre of its contact)."""
    p = params or WarthogParams()
    rr = p.wheel_positions_base_m[3]
    return np.array([rr[0], rr[1] - p.wheel_width_m / 2])


def tyre_ruler(
    T_map_base: np.ndarray,
    marks_xy_m: np.ndarray,
    marker_id: np.ndarray,
    range_m: float,
    tyre_base_m: np.ndarray,
) -> dict | None:
    """The nearest mark to the rear-right tyre and its lateral offset from the tyre's edge.

    Args:
        T_map_base: (4, 4) robot pose.
        marks_xy_m: (M, 2) marks, map frame; marker_id (M,) their ids.
        range_m: only marks within this distance of the tyre count.
        tyre_base_m: (2,) tyre edge in base_link (:func:`rear_right_tyre_edge_base_m`).

    Returns:
        ``{"marker_id", "offset_m" (+ mark left of the tyre edge), "along_m" (+ mark ahead
        of the tyre), "distance_m"}``, or None without a mark in range.
    """
    if len(marks_xy_m) == 0:
        return None
    R, t = T_map_base[:2, :2], T_map_base[:2, 3]
    tyre_map = t + R @ tyre_base_m
    d = np.linalg.norm(marks_xy_m - tyre_map, axis=1)
    k = int(np.argmin(d))
    if d[k] > range_m:
        return None
    rel = R.T @ (marks_xy_m[k] - t) - tyre_base_m
    return {
        "marker_id": int(marker_id[k]),
        "offset_m": round(float(rel[1]), 4),
        "along_m": round(float(rel[0]), 4),
        "distance_m": round(float(d[k]), 3),
    }
