"""The closed-loop repeat in the twin: sensor -> localize -> control -> actuation.

The twin side (MuJoCo Warthog and the LiDAR model in the ground-truth world of the repeat day)
and the robot side (:class:`~virtr.localize.pipeline.RepeatEstimator`, the MPC path tracker and
the safety supervisor) meet only here, and only through what a robot would have: scans in,
(v, omega) commands out, and the teach map. The operator's start hint is "on the route's first
vertex". Per control tick the recipe is:

1. the robot: for each scan whose compute latency has run out (one LiDAR period by default:
   the robot's budget at 10 Hz), (optional fault injection) -> estimator (odometry +
   localization) -> the estimate extrapolated to now -> tracker (MPC) -> supervisor -> the
   new command; log the row;
2. the twin: advance the physics under the current command; the LiDAR model casts each
   completed sweep along the robot's true trajectory (in a child process by default, so it
   runs while the robot works on the previous scan);
3. stop when the route is complete, the supervisor stops the robot, or time runs out.

The run goes to ``SITE/runs/<route>/<run-id>`` and its repeat vertices into the route's graph.
"""

from __future__ import annotations

import os
import re
import time
from collections import Counter, deque
from contextlib import ExitStack
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from virtr.control.mpc import MpcConfig
from virtr.control.speed import SpeedConfig
from virtr.control.supervisor import SafetySupervisor, SupervisorConfig
from virtr.control.tracker import PathTracker, TrackerConfig
from virtr.core import path as P
from virtr.core import se3
from virtr.core.config import config_to_dict
from virtr.core.errors import InputError, SimulationError
from virtr.io.provenance import record as provenance_record
from virtr.localize.deformation import band_coverage, strain_stretches
from virtr.localize.odometry_map import OdometryMap
from virtr.localize.pipeline import EstimatorConfig, RepeatEstimator
from virtr.repeat.faults import NO_FAULTS, ScanFaults
from virtr.repeat.map_trust import MODES, estimator_for_map
from virtr.repeat.record import (
    STATE_CODES,
    RunLog,
    repeat_vertices,
    reserve_run_id,
    write_run,
)
from virtr.repeat.teachmap import TeachMap, open_teach_map
from virtr.repeat.truthframe import start_pose_in_truth, teach_path_in_truth, teach_to_truth
from virtr.sensors.wheel_odometry import WheelOdometryConfig
from virtr.sim.twin import PendingScan, TwinRobot
from virtr.world.changes import RepeatDayConfig


@dataclass(frozen=True)
class RepeatConfig:
    """One repeat of a route in the twin."""

    lidar_preset: str = "os1-128"
    """LiDAR model preset (OS1-128, 1024 x 10 Hz by default)."""
    control_rate_hz: float = 20.0
    """Physics tick at which commands are applied, Hz (commands change when a scan arrives)."""
    repeat_day: str | None = None
    """A saved repeat-day world (``virtr world --repeat-day NAME``); None: ``changes``."""
    changes: RepeatDayConfig = field(
        default_factory=lambda: RepeatDayConfig(cars_moved_fraction=0.2, pedestrians=3)
    )
    """Repeat-day changes applied to the teach-day truth when ``repeat_day`` is None."""
    seed: int = 0
    """Seed of the repeat-day changes, sensor noise and physics."""
    max_duration_s: float | None = None
    """Give up after this much simulated time (None: route length / 0.4 m/s + 30 s), s."""
    start_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Where the operator put the robot relative to the route start: (forward m, left m,
    yaw deg) in the start vertex's frame (the estimator is only told "at the start")."""
    max_scan_gap_s: float = 0.3
    """When the newest scan the robot has used was delivered longer ago than this, the robot
    holds still (localization counts as lost; the supervisor stops the run once it is lost for
    longer than its limit), s."""
    compute_latency_s: float = 0.1
    """From the end of a sweep to the moment the command computed from it acts, s. One LiDAR
    period (the robot's per-scan budget at 10 Hz) by default; 0 is an instant robot. The
    estimate is extrapolated over the latency (delay compensation)."""
    lidar_process: bool = True
    """Cast the LiDAR in a child process while the robot processes the previous scan (same
    scans as in-process; faster on >= 2 cores when the latency is >= one LiDAR period)."""
    append_to_graph: bool = True
    """Add the run's repeat vertices and edges to the route's pose graph."""
    repeat_vertex_spacing_m: float = 0.3
    """Spacing of repeat vertices along the estimated path, metres."""
    wheel_odometry: WheelOdometryConfig | None = None
    """The Warthog's wheel odometry, handed to the estimator as its motion prior (what the
    robot's base publishes; ``virtr repeat --wheel-odometry``); None: none, the LiDAR
    odometry predicts with constant velocity."""
    record_map_voxel_m: float | None = None
    """Record the scans' points in the odometry frame, thinned on a voxel grid of this size
    (metres), as the run's ``metric_map.ply`` (``virtr repeat --record-map``: what
    ``virtr correct`` fits the reconstruction to); None: record none."""
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    """Odometry and localization (its chain deformable; ``localization`` sets it up per map)."""
    localization: str = "auto"
    """How localization treats the teach map (:mod:`virtr.repeat.map_trust`): ``auto`` (per
    map: ``metric`` for LiDAR maps and declared near-metric reconstructions, ``deformable``
    otherwise), ``deformable``, ``metric`` or ``rigid`` (the paper's)."""
    mpc: MpcConfig = field(default_factory=MpcConfig)
    """The MPC path tracker."""
    speed: SpeedConfig = field(default_factory=SpeedConfig)
    """The speed schedule."""
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    """Path progress and completion."""
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)
    """The safety supervisor."""

    def __post_init__(self) -> None:
        if not self.control_rate_hz > 0:
            raise InputError(f"control_rate_hz must be > 0, got {self.control_rate_hz}")
        if self.record_map_voxel_m is not None and not 0.01 <= self.record_map_voxel_m <= 2.0:
            raise InputError(
                f"record_map_voxel_m must be in [0.01, 2] m or None, got {self.record_map_voxel_m}"
            )
        if not 0.0 <= self.compute_latency_s <= 1.0:
            raise InputError(f"compute_latency_s must be in [0, 1] s, got {self.compute_latency_s}")
        if self.localization not in MODES:
            raise InputError(
                f"localization {self.localization!r} unknown; use one of {', '.join(MODES)}"
            )


@dataclass(frozen=True)
class RepeatResult:
    """What a repeat did.

    Attributes:
        run_dir: ``SITE/runs/<route>/<run-id>``.
        run_id: the run's id.
        completed: the route was completed within its end tolerance.
        stop_reason: the supervisor's reason when it stopped the robot, else "".
        summary: the figures written to summary.json.
    """

    run_dir: Path
    run_id: str
    completed: bool
    stop_reason: str
    summary: dict


def _world(site: Path, cfg: RepeatConfig):  # noqa: ANN202 (World, imported lazily)
    from virtr.world.changes import apply_repeat_day
    from virtr.world.store import load_world

    if cfg.repeat_day is not None:
        return load_world(site, variant=cfg.repeat_day)
    return apply_repeat_day(load_world(site), cfg.changes, seed=cfg.seed)


def _path_xyyaw(T: np.ndarray) -> np.ndarray:
    return np.column_stack([T[:, 0, 3], T[:, 1, 3], se3.yaw_of(T)])


def _figures(log: dict[str, np.ndarray], truth_xy: np.ndarray | None, wall_s: float) -> dict:
    stamps = log["stamp_ns"] * 1e-9
    lat_est = log["lateral_error_est_m"].astype(np.float64)
    st = log["status"]
    dur = float(stamps[-1] - stamps[0]) if len(stamps) > 1 else 0.0
    out = {
        "num_scans": int(len(stamps)),
        "duration_s": dur,
        "wall_time_s": wall_s,
        "real_time_factor": dur / wall_s if wall_s > 0 else float("nan"),
        "localized_fraction": float(np.mean(st == STATE_CODES["localized"])),
        "dead_reckoning_scans": int(np.sum(st == STATE_CODES["dead_reckoning"])),
        "lost_scans": int(np.sum(st == STATE_CODES["lost"])),
        "odometry_failures": int(np.sum(~log["odometry_ok"])),
        "matched_ratio_median": float(np.nanmedian(log["matched_ratio"]))
        if np.any(np.isfinite(log["matched_ratio"]))
        else float("nan"),
        "estimated_lateral_rmse_m": float(np.sqrt(np.mean(lat_est**2))),
        "estimated_lateral_max_m": float(np.abs(lat_est).max()),
        "estimator_ms_median": float(np.median(log["t_estimator_s"]) * 1e3),
        "estimator_ms_p99": float(np.percentile(log["t_estimator_s"], 99) * 1e3),
        "mpc_ms_median": float(np.median(log["t_control_s"]) * 1e3),
        "distance_driven_m": float(P.arc_length(log["T_world_base_true"][:, :2, 3]))
        if "T_world_base_true" in log and len(stamps) > 1
        else 0.0,
    }
    sig = log["sigma_lateral_m"].astype(np.float64)
    out["sigma_lateral_median_m"] = float(np.nanmedian(sig)) if np.any(np.isfinite(sig)) else None
    out["map_distortion"] = strain_stretches(log["arc_length_m"], log["strain_map"])
    if truth_xy is not None and "T_world_base_true" in log:
        lat = P.signed_lateral_distance(truth_xy, log["T_world_base_true"][:, :2, 3])
        out["true_lateral_rmse_m"] = float(np.sqrt(np.mean(lat**2)))
        out["true_lateral_max_m"] = float(np.abs(lat).max())
        out["lateral_band95_coverage"] = band_coverage(lat, lat_est, sig)
    return out


def run_repeat(
    site_dir: str | os.PathLike[str],
    route: str,
    config: RepeatConfig | None = None,
    run_id: str | None = None,
    faults: ScanFaults = NO_FAULTS,
) -> RepeatResult:
    """Repeat ``route`` once in the site's twin (module recipe) and save the run.

    Raises:
        DataError: no teach map, a map of another site, a changed reconstruction, no truth.
        SimulationError: the physics failed (the robot left the world).
    """
    cfg = config or RepeatConfig()
    site = Path(site_dir)
    with ExitStack() as stack:
        tmap: TeachMap = open_teach_map(site, route)
        stack.callback(tmap.close)
        if run_id is None:
            run_id = stack.enter_context(reserve_run_id(site, route))
        world = _world(site, cfg)
        truth = teach_to_truth(site, tmap.source)
        V = tmap.vertices
        robot = TwinRobot(
            world,
            cfg.lidar_preset,
            seed=cfg.seed,
            lidar_process=cfg.lidar_process,
            wheel_odometry=cfg.wheel_odometry,
        )
        stack.callback(robot.close)
        fx, fy, fyaw = cfg.start_offset_m
        T_start = start_pose_in_truth(site, route, V.T_map_vertex[0], truth)
        T_start = T_start @ se3.pose_from_xyz_yaw(fx, fy, 0.0, np.radians(fyaw))
        robot.reset(T_start[0, 3], T_start[1, 3], float(se3.yaw_of(T_start)))
        est_cfg, mode, mode_reason = estimator_for_map(
            cfg.estimator, site, tmap.source, tmap.metadata, cfg.localization
        )
        estimator = RepeatEstimator(V, tmap.submap, robot.T_base_lidar, est_cfg)
        estimator.start(0)
        for w_sample in robot.wheel_odometry_samples():  # the base's odometry, as it arrives
            estimator.add_wheel_odometry(w_sample.stamp_ns, w_sample.T_odom_base)
        tracker = PathTracker(_path_xyyaw(V.T_map_vertex), cfg.mpc, cfg.speed, cfg.tracker)
        sup_cfg = cfg.supervisor
        if cfg.wheel_odometry is not None:  # dead reckoning on wheel odometry may last longer
            wheel_s = cfg.estimator.chain.health.max_dead_reckoning_wheel_s
            sup_cfg = replace(
                sup_cfg, max_dead_reckoning_s=max(sup_cfg.max_dead_reckoning_s, wheel_s)
            )
        supervisor = SafetySupervisor(sup_cfg)
        length = float(V.arc_length_m[-1])
        max_t = cfg.max_duration_s or (length / 0.4 + 30.0)
        dt = 1.0 / cfg.control_rate_hz
        max_lag_s = cfg.max_scan_gap_s + cfg.compute_latency_s
        log = RunLog()
        mapper = None if cfg.record_map_voxel_m is None else OdometryMap(cfg.record_map_voxel_m)
        v = w = 0.0
        lat_err, solver_ok, t_scan = 0.0, True, 0.0
        # delivered scans the robot has not used yet: (time due, time delivered, scan)
        inbox: deque[tuple[float, float, PendingScan]] = deque()
        gaps: list[tuple[float, float]] = []
        rejected: Counter[str] = Counter()
        completed, stop_reason = False, ""
        wall0 = time.perf_counter()
        while robot.time_s < max_t and not completed and not stop_reason:
            while inbox and inbox[0][0] <= robot.time_s + 1e-6:
                _, delivered_s, pending = inbox.popleft()
                while not pending.done() and estimator.prefetch():  # idle: prepare submaps
                    pass
                scan = faults.apply(pending.result())
                if scan is None:  # the LiDAR was silent
                    continue
                t_scan = delivered_s
                out = estimator.process(scan)
                est = out.chain
                if mapper is not None and out.points_base_m is not None:
                    mapper.add(out.points_base_m, out.T_odom_base)
                if not est.accepted:
                    why = est.reason if out.odometry_ok else f"odometry: {out.odometry_reason}"
                    rejected[re.sub(r"[-+]?\d[\d.e+-]*", "#", why)[:120]] += 1
                # the estimate is at the scan's stamp: extrapolate it to now for the controller
                lag_s = min(max(robot.time_s - scan.stamp_ns * 1e-9, 0.0), max_lag_s)
                T_now = est.T_map_base @ se3.exp(out.twist_base * lag_s)
                x, y, yaw = T_now[0, 3], T_now[1, 3], se3.yaw_of(T_now)
                cmd = tracker.update(np.array([x, y, yaw], dtype=np.float64))
                # without odometry the estimate only extrapolates: the supervisor counts it as
                # lost (it stops the robot after its limit) rather than trust it
                state = est.state if out.odometry_ok else "lost"
                decision = supervisor.update(robot.time_s, state, cmd.lateral_error_m, cmd.ok)
                v, w = supervisor.filter((cmd.v_mps, cmd.omega_radps))
                lat_err, solver_ok = cmd.lateral_error_m, cmd.ok
                log.append(
                    stamp_ns=scan.stamp_ns,
                    trunk_id=est.trunk_id,
                    T_vertex_base_est=est.T_trunk_base,
                    T_map_base_est=est.T_map_base,
                    T_odom_base_est=out.T_odom_base,
                    status=STATE_CODES[est.state],
                    accepted=est.accepted,
                    matched_ratio=est.matched_ratio,
                    min_eigenvalue=est.min_eigenvalue,
                    odometry_ok=out.odometry_ok,
                    cmd=(v, w),
                    lateral_error_est_m=cmd.lateral_error_m,
                    arc_length_m=cmd.arc_length_m,
                    t_estimator_s=out.total_s,
                    t_control_s=cmd.solve_time_s,
                    sigma_lateral_m=est.sigma_lateral_m,
                    strain_map=est.strain_map,
                    T_world_base_true=pending.T_map_base_true,
                )
                if decision.stop:
                    stop_reason = decision.reason
                    break
                if cmd.done:
                    completed = True
                    break
            if completed or stop_reason:
                break
            if robot.time_s - t_scan > cfg.max_scan_gap_s:  # the LiDAR is silent: hold still
                if not gaps or gaps[-1][1] < t_scan:
                    gaps.append((t_scan, robot.time_s))
                gaps[-1] = (gaps[-1][0], robot.time_s)
                decision = supervisor.update(robot.time_s, "lost", lat_err, solver_ok)
                v = w = 0.0
                if decision.stop:
                    stop_reason = f"{decision.reason} (no LiDAR scan since t = {t_scan:.1f} s)"
                    break
            for pending in robot.step_pending(v, w, dt):
                inbox.append((robot.time_s + cfg.compute_latency_s, robot.time_s, pending))
            for w_sample in robot.wheel_odometry_samples():
                estimator.add_wheel_odometry(w_sample.stamp_ns, w_sample.T_odom_base)
        wall = time.perf_counter() - wall0
        if len(log) == 0:
            raise SimulationError("the repeat received no LiDAR scan; check the LiDAR preset")
        arrays = log.arrays()
        truth_xy = teach_path_in_truth(site, route, V.T_map_vertex, tmap.source)
        summary = {
            "site": site.name,
            "map_source": tmap.source,
            "localization": {"mode": mode, "reason": mode_reason},
            "teach_to_truth": truth.kind,
            "completed": completed,
            "stop_reason": stop_reason or ("" if completed else f"timeout after {max_t:.0f} s"),
            "route_length_m": length,
            "lidar_gaps_s": [[round(a, 2), round(b, 2)] for a, b in gaps],
            "localization_rejected": dict(rejected.most_common()),
            "derived_from": provenance_record(
                site,
                ("teach_path", "truth", *(("recon",) if tmap.source == "recon" else ())),
                route,
            ),
            **_figures(arrays, truth_xy, wall),
        }
        run_dir = write_run(
            site,
            route,
            run_id,
            log,
            config_to_dict(replace(cfg, estimator=est_cfg)),
            summary,
            metric_map_odom_m=None if mapper is None else mapper.points_map_m(),
        )
        if cfg.append_to_graph:
            submap_of = {
                int(i): (int(s), T)
                for i, s, T in zip(V.ids, V.submap_ids, V.T_submap_vertex, strict=True)
            }
            verts, edges = repeat_vertices(
                run_id, tmap.store.next_vertex_id(), arrays, submap_of, cfg.repeat_vertex_spacing_m
            )
            # a parallel repeat of the route may append first: ids are shifted if so
            tmap.store.append_repeat(run_id, verts, edges, renumber=True)
        return RepeatResult(run_dir, run_id, completed, stop_reason, summary)
