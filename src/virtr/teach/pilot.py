"""The waypoint pilot: virtual teach of a route over the site's reconstruction.

Recipe of :func:`teach_route` (nothing is written until every check has passed, or ``force``):

1. waypoints: given (array or CSV/GeoJSON file), else the twin's default route
   (``SITE/truth``); ground marks: given, else the twin's markers if any;
2. plan like a careful human pilot: a smooth route with curvature <= 1 / min_turn_radius_m
   (:func:`virtr.teach.plan.plan_route`), shifted laterally to drive alongside the marks at
   ``marker_offset_m`` (when set), plus a seeded low-frequency lateral wander;
3. check the planned route's traversability on the RECONSTRUCTION's heightfield (slope,
   clearance, coverage); refuse with InputError listing the reasons unless ``force``;
4. drive it with the MuJoCo Warthog on the reconstruction's heightfield (pure pursuit, cruise
   ~1 m/s), recording base_link's pose at ``rate_hz`` (20 Hz);
5. check the driven path the same way; measure each mark with the virtual ruler;
6. save ``SITE/routes/<name>/teach_path.csv`` (+ ``.json`` sidecar), ``planned_route.csv``
   and ``virtual_ruler.csv`` (when there are marks).
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from virtr.core import path as P
from virtr.core import se3
from virtr.core.config import config_to_dict
from virtr.core.errors import ConfigError, DataError, InputError, SimulationError
from virtr.core.types import TeachPath
from virtr.io.atomic import atomic_open
from virtr.io.provenance import record as provenance_record
from virtr.teach.plan import bounded_curvature_track, plan_route
from virtr.teach.ruler import VirtualRuler
from virtr.teach.traversability import (
    TraversabilityConfig,
    TraversabilityReport,
    check_poses,
    check_route,
)


@dataclass(frozen=True)
class PilotConfig:
    """How the waypoint pilot drives (distances in metres, map frame)."""

    cruise_speed_mps: float = 1.0
    """Forward speed on straight stretches, m/s (slower in tight curves and at the ends)."""
    min_turn_radius_m: float = 2.0
    """Tightest turn of the planned route, metres; its curvature is <= 1 / this."""
    lookahead_m: float = 1.0
    """Pure-pursuit lookahead of the simulated pilot, metres."""
    wander_sigma_m: float = 0.02
    """RMS of the pilot's seeded lateral wander over the route, metres (0 = drive exactly)."""
    wander_length_m: float = 10.0
    """Correlation length of the wander along the route, metres (low frequency)."""
    marker_offset_m: float | None = None
    """Drive alongside the marks with each mark this far to the left (negative: right) of
    base_link, metres; None = follow the waypoints and only measure the marks."""
    rate_hz: float = 20.0
    """Recording (and control) rate of the teach path, Hz (the paper's 20 Hz)."""
    start_stamp_ns: int = 0
    """Stamp of the first recorded pose, ns."""
    max_duration_s: float | None = None
    """Give up after this much simulated time (None: route length / 0.3 m/s + 60 s), s."""
    seed: int = 0
    """Seed of the wander and of the physics."""
    traversability: TraversabilityConfig = field(default_factory=TraversabilityConfig)
    """Limits of the traversability checks before and after driving."""

    def __post_init__(self) -> None:
        for f in ("cruise_speed_mps", "min_turn_radius_m", "lookahead_m", "wander_length_m",
                  "rate_hz"):  # fmt: skip
            v = getattr(self, f)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"PilotConfig.{f} must be finite and > 0, got {v}")
        if not (math.isfinite(self.wander_sigma_m) and self.wander_sigma_m >= 0):
            raise ConfigError(f"PilotConfig.wander_sigma_m must be >= 0, got {self.wander_sigma_m}")


@dataclass(frozen=True)
class TeachResult:
    """What :func:`teach_route` did.

    Attributes:
        route_dir: ``SITE/routes/<name>``.
        teach_path: the recorded path (map frame, ``rate_hz``).
        waypoints_xy_m: (N, 2) waypoints used.
        planned_xy_m: (M, 2) the planned route (smoothed, marks, wander), 0.1 m spacing.
        guide_xy_m: (K, 2) the smoothed waypoint route before marks and wander.
        planned_check, driven_check: traversability of the planned and the driven path.
        ruler: the virtual ruler at the marks, or None.
        completed: the pilot reached the end of the route.
        warnings: tight clearances (reported, not blocking) and issues that ``force`` let
            through.
        figures: JSON-ready summary (lengths, cross-track, curvature over 1 m steps, ruler).
        files: name -> path of each file written.
    """

    route_dir: Path
    teach_path: TeachPath
    waypoints_xy_m: np.ndarray
    planned_xy_m: np.ndarray
    guide_xy_m: np.ndarray
    planned_check: TraversabilityReport
    driven_check: TraversabilityReport
    ruler: VirtualRuler | None
    completed: bool
    warnings: tuple[str, ...]
    figures: dict
    files: dict


class NotDrivableError(InputError):
    """The planned route fails the drivability check on the reconstruction (``force`` teaches
    it anyway)."""


def wander_profile(s_m: np.ndarray, sigma_m: float, length_m: float, seed: int) -> np.ndarray:
    """(N,) seeded smooth lateral wander at arc lengths ``s_m``: Gaussian-filtered white noise
    with correlation length ``length_m``, zero at the start (ramped over ``length_m``), scaled
    so that its RMS over the route is exactly ``sigma_m``."""
    from scipy.ndimage import gaussian_filter1d

    if sigma_m == 0 or len(s_m) < 2:
        return np.zeros(len(s_m))
    step = 0.5
    grid = np.arange(0.0, s_m[-1] + step, step)
    rng = np.random.default_rng(seed)
    pad = int(3 * length_m / step) + 1
    w = gaussian_filter1d(rng.standard_normal(len(grid) + 2 * pad), length_m / step)[pad:-pad]
    w *= np.clip(grid / length_m, 0.0, 1.0)
    w = np.interp(s_m, grid, w)
    rms = float(np.sqrt(np.mean(w**2)))
    return w * (sigma_m / rms) if rms > 0 else w


def truth_meta(site_dir: str | os.PathLike[str]) -> dict:
    """``SITE/truth/world.json`` (default route, markers) without loading the truth mesh."""
    import json

    from virtr.world.scene_json import marker_from_dict

    p = Path(site_dir) / "truth" / "world.json"
    hint = "regenerate the twin with `virtr world --preset PRESET --out SITE --overwrite`"
    try:
        meta = json.loads(p.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DataError(f"cannot read {p}: {exc}; {hint}") from None
    try:  # the fields teach reads, checked here so that a wrong type is one clear line
        if not isinstance(meta, dict):
            raise TypeError(f"it holds a {type(meta).__name__}, not an object")
        route = np.asarray(meta.get("default_route_xy_m", []), dtype=np.float64).reshape(-1, 2)
        if not np.all(np.isfinite(route)):
            raise ValueError("default_route_xy_m is not finite")
        for d in meta.get("markers", []):
            marker_from_dict(d)
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise DataError(f"{p} has a field of the wrong type or shape ({exc}); {hint}") from None
    return meta


def route_dir(site_dir: str | os.PathLike[str], route_name: str) -> Path:
    """``SITE/routes/<route_name>``; the name must be a plain file name."""
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", route_name or ""):
        raise InputError(f"route name {route_name!r} must be letters, digits, '.', '_' or '-'")
    return Path(site_dir) / "routes" / route_name


def _waypoints(site: Path, waypoints: object, latlon: bool) -> tuple[np.ndarray, str]:
    from virtr.teach.waypoints import read_waypoints

    if waypoints is None:
        if not (site / "truth" / "world.json").is_file():
            raise InputError(
                f"no waypoints given and {site} has no ground-truth world with a default route; "
                "give waypoints (an (N, 2) array or a CSV/GeoJSON file)"
            )
        route = np.asarray(truth_meta(site).get("default_route_xy_m", []), float).reshape(-1, 2)
        if len(route) < 2:
            raise InputError(f"{site}/truth has no default route; give waypoints")
        return route, "truth default route"
    if isinstance(waypoints, str | os.PathLike):
        return read_waypoints(waypoints, site, latlon), str(waypoints)
    wp = np.asarray(waypoints, dtype=np.float64)
    if wp.ndim != 2 or wp.shape[1] < 2 or len(wp) < 2 or not np.all(np.isfinite(wp)):
        raise InputError(f"waypoints must be a finite (N, 2) array, N >= 2; got {wp.shape}")
    return wp[:, :2], "array"


OUTSIDE_LIMIT_M = 50.0
"""How far a waypoint may lie outside the reconstruction's extent, metres (even with force)."""


def check_within(xy_m: np.ndarray, extent_xy_m: np.ndarray, what: str) -> None:
    """Refuse points beyond the reconstruction (xmin, ymin, xmax, ymax) + OUTSIDE_LIMIT_M.

    Raises:
        InputError: the first such point, with the extent and how to give points.
    """
    x0, y0, x1, y1 = (float(v) for v in extent_xy_m)
    xy = np.asarray(xy_m, dtype=np.float64)
    with np.errstate(invalid="ignore", over="ignore"):
        dx = np.maximum(np.maximum(x0 - xy[:, 0], xy[:, 0] - x1), 0.0)
        dy = np.maximum(np.maximum(y0 - xy[:, 1], xy[:, 1] - y1), 0.0)
        out = ~(np.hypot(dx, dy) <= OUTSIDE_LIMIT_M)
    if out.any():
        i = int(np.flatnonzero(out)[0])
        raise InputError(
            f"{what} {i + 1} ({xy[i, 0]:.6g}, {xy[i, 1]:.6g}) lies outside the reconstruction "
            f"(x {x0:.1f}..{x1:.1f}, y {y0:.1f}..{y1:.1f} m in the site frame); give points "
            "in the site frame in metres within that area (lat,lon degrees with --latlon)"
        )


def _plan(
    wp: np.ndarray, marks: tuple[np.ndarray, np.ndarray] | None, cfg: PilotConfig
) -> tuple[np.ndarray, np.ndarray]:
    from virtr.teach.ruler import marker_following_shift, shift_path

    guide = plan_route(wp, cfg.min_turn_radius_m)
    s = P.cumulative_arc_length(guide)
    shift = wander_profile(s, cfg.wander_sigma_m, cfg.wander_length_m, cfg.seed)
    if marks is not None and cfg.marker_offset_m is not None:
        shift = shift + marker_following_shift(guide, marks[1], cfg.marker_offset_m)
    if not np.any(shift):
        return guide, guide
    planned = bounded_curvature_track(shift_path(guide, shift), 1.0 / cfg.min_turn_radius_m)
    return guide, planned


STALL_WINDOW_S = 10.0
"""A drive that moves less than STALL_DISTANCE_M in this much simulated time is stuck, s."""
STALL_DISTANCE_M = 0.2
"""See STALL_WINDOW_S, metres."""


def _drive(
    hf: object, planned: np.ndarray, cfg: PilotConfig
) -> tuple[np.ndarray, bool, str | None]:
    """Drive ``planned`` on heightfield ``hf``; (N, 4, 4) poses at rate_hz, done, stop reason."""
    from virtr.sim.follower import FollowerConfig, PurePursuit
    from virtr.sim.physics import WarthogSim

    dt = 1.0 / cfg.rate_hz
    sim = WarthogSim(hf, seed=cfg.seed)  # type: ignore[arg-type]
    n_sub = dt / sim.config.timestep_s
    if abs(n_sub - round(n_sub)) > 1e-6:
        raise ConfigError(
            f"1 / rate_hz = {dt} s is not a whole number of physics steps "
            f"({sim.config.timestep_s} s); choose e.g. 20, 25 or 50 Hz"
        )
    fcfg = FollowerConfig(cruise_speed_mps=cfg.cruise_speed_mps, lookahead_m=cfg.lookahead_m,
                          max_omega_radps=max(0.8, 1.2 * cfg.cruise_speed_mps
                                              / cfg.min_turn_radius_m))  # fmt: skip
    follower = PurePursuit(planned, fcfg)
    heading0 = float(P.headings_rad(follower.route_xy_m[:10])[0])
    sim.reset(float(planned[0, 0]), float(planned[0, 1]), heading0)
    max_t = cfg.max_duration_s or (follower.length_m / 0.3 + 60.0)
    poses, reason = [], None
    every = int(round(STALL_WINDOW_S / dt))
    for k in range(int(math.ceil(max_t / dt)) + 1):
        T = sim.T_map_base
        poses.append(T)
        v, w = follower.command(T[0, 3], T[1, 3], float(se3.yaw_of(T)))
        if follower.done:
            break
        if k >= every and np.hypot(*(T[:2, 3] - poses[k - every][:2, 3])) < STALL_DISTANCE_M:
            reason = (
                f"the robot is stuck at ({T[0, 3]:.1f}, {T[1, 3]:.1f}) m: it moved less than "
                f"{STALL_DISTANCE_M} m in {STALL_WINDOW_S:.0f} s (an obstacle or slope in the way)"
            )
            break
        try:
            sim.step(v, w, dt)
        except SimulationError as exc:
            reason = str(exc)
            break
    else:
        reason = f"the pilot did not reach the end within {max_t:.0f} s of simulated time"
    return np.stack(poses), follower.done, reason


def _curvature_max(xy: np.ndarray, spacing_m: float = 1.0) -> float:
    """Largest discrete curvature of the polyline resampled every ``spacing_m``, 1/m."""
    if P.arc_length(xy) < 3 * spacing_m:
        return 0.0
    return float(P.curvature_per_m(P.resample(xy, spacing_m))[1:-1].max())


def teach_route(
    site_dir: str | os.PathLike[str],
    route_name: str,
    waypoints: np.ndarray | str | os.PathLike[str] | None = None,
    config: PilotConfig | None = None,
    marks: np.ndarray | str | os.PathLike[str] | None = None,
    force: bool = False,
    latlon: bool = False,
    extra_provenance: dict | None = None,
) -> TeachResult:
    """Teach route ``route_name`` of the site by driving the simulated Warthog (module recipe).

    Args:
        site_dir: the site folder; needs ``SITE/recon`` (and ``site.json`` for WGS84 files).
        route_name: folder name under ``SITE/routes``.
        waypoints: (N, 2) map-frame xy, a CSV/GeoJSON file (:mod:`virtr.teach.waypoints`), or
            None for the twin's default route.
        config: pilot settings (seed, wander, marker offset, traversability limits).
        marks: ground marks (file or (M, 2|3) array); None = the twin's markers if any.
        force: save even if a traversability check fails or the drive stops early; the
            problems become ``warnings``.
        latlon: a header-less waypoint/mark CSV holds lat, lon degrees.
        extra_provenance: JSON-ready facts stored with the provenance (e.g. the CLI's request).

    Raises:
        InputError: bad waypoints, or the route cannot be driven (the message lists each
            problem with its arc length and position); nothing is saved.
        DataError: the site has no reconstruction, or a file is unreadable.
        SimulationError: the drive failed although the planned route passed its checks.
    """
    from virtr.reconstruct.products import load_recon
    from virtr.teach.pathfile import write_teach_path
    from virtr.teach.ruler import load_marks, virtual_ruler, write_virtual_ruler

    cfg = config or PilotConfig()
    site = Path(site_dir)
    out = route_dir(site, route_name)
    wp, wp_source = _waypoints(site, waypoints, latlon)
    mk = load_marks(site, marks, latlon)
    if cfg.marker_offset_m is not None and mk is None:
        raise InputError(
            "--marker-offset (marker_offset_m) needs ground marks, and there are none: give "
            "--marks FILE (CSV or GeoJSON), or make the twin with `virtr world --markers-offset`"
        )
    recon = load_recon(site)
    hf, cov = recon.heightfield, recon.coverage
    check_within(wp, hf.extent_xy_m, "waypoint")
    guide, planned = _plan(wp, mk, cfg)
    tcfg = cfg.traversability
    planned_check = check_route(planned, hf, cov, tcfg)
    warnings = [f"planned route: {m}" for m in planned_check.messages()]
    if not planned_check.drivable and not force:
        raise NotDrivableError(
            f"route {route_name!r} cannot be driven over the reconstruction:\n  "
            + "\n  ".join(planned_check.blocking_messages())
            + "\nmove the waypoints, or teach it anyway with `virtr teach --force`"
        )
    T, completed, reason = _drive(hf, planned, cfg)
    if reason is not None:
        if not force:
            raise SimulationError(f"teaching route {route_name!r} failed: {reason}")
        warnings.append(f"drive: {reason}")
    if len(T) < 2:
        raise SimulationError(f"teaching route {route_name!r} recorded fewer than 2 poses")
    period = int(round(1e9 / cfg.rate_hz))
    stamps = cfg.start_stamp_ns + period * np.arange(len(T), dtype=np.int64)
    teach = TeachPath(stamps, T)
    driven_check = check_poses(teach.xy_m, np.asarray(se3.yaw_of(T)), hf, cov, tcfg)
    if not driven_check.drivable and not force:
        raise InputError(
            f"the driven path of route {route_name!r} fails its checks:\n  "
            + "\n  ".join(driven_check.blocking_messages())
            + "\nraise --min-turn-radius, move the waypoints, or save it anyway with --force"
        )
    warnings += [f"driven path: {m}" for m in driven_check.messages()]
    ruler = None
    if mk is not None:
        ruler = virtual_ruler(teach.xy_m, stamps, mk[0], mk[1], cfg.marker_offset_m)
    every = max(1, int(round(cfg.rate_hz / 5)))  # cross-track at 5 Hz keeps this cheap
    lat = P.signed_lateral_distance(guide, teach.xy_m[::every])
    lat_plan = P.signed_lateral_distance(planned, teach.xy_m[::every])
    figures = {
        "length_m": P.arc_length(teach.xy_m),
        "duration_s": float((stamps[-1] - stamps[0]) * 1e-9),
        "num_poses": len(stamps),
        "completed": completed,
        "cross_track_planned_rmse_m": float(np.sqrt(np.mean(lat_plan**2))),
        "cross_track_planned_max_m": float(np.abs(lat_plan).max()),
        "lateral_from_guide_rms_m": float(np.sqrt(np.mean(lat**2))),
        "max_curvature_planned_per_m": _curvature_max(planned),
        "max_curvature_driven_per_m": _curvature_max(teach.xy_m),
        "curvature_limit_per_m": 1.0 / cfg.min_turn_radius_m,
        **({"ruler": ruler.figures()} if ruler is not None else {}),
    }
    provenance = {
        "created_by": "virtr.teach.teach_route",
        "waypoints": wp_source,
        "heightfield": "SITE/recon/heightfield.npz (reconstruction, not truth)",
        "recon_backend": recon.meta.get("backend", "unknown"),
        "config": config_to_dict(cfg),
        "seed": cfg.seed,
        "forced": bool(force),
        "derived_from": provenance_record(
            site, ("recon", "truth") if "truth" in wp_source or marks is None else ("recon",)
        ),
        "warnings": warnings,
        "figures": figures,
        **(extra_provenance or {}),
    }
    files = {"teach_path": out / "teach_path.csv", "sidecar": out / "teach_path.json",
             "planned_route": out / "planned_route.csv"}  # fmt: skip
    write_teach_path(files["teach_path"], teach, site=site.name, provenance=provenance)
    with atomic_open(files["planned_route"], "w") as f:
        f.write("x_m,y_m\n" + "".join(f"{x:.6f},{y:.6f}\n" for x, y in planned))
    if ruler is not None:
        files["virtual_ruler"] = write_virtual_ruler(out / "virtual_ruler.csv", ruler)
    return TeachResult(out, teach, wp, planned, guide, planned_check, driven_check, ruler,
                       completed, tuple(warnings), figures, files)  # fmt: skip
