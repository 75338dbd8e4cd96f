"""LT&R teach: drive a route on the site with the LiDAR on and build its teach map from odometry.

This is the paper's baseline (ordinary LiDAR Teach and Repeat). In the twin the "site" is the
ground-truth world: a pilot drives the route (pure pursuit along the planned waypoints, the same
planner as the virtual pilot), every LiDAR sweep goes through the robot's own LiDAR odometry,
and the teach path and the map come from the odometry, never from the truth. The odometry frame
is anchored at the route's surveyed start pose (in the twin: where the robot was placed), so the
map lives in the site's frame like a virtual teach map. Recipe of :func:`teach_route_lidar`:

1. waypoints and plan as for the virtual pilot (:mod:`virtr.teach.pilot`);
2. drive it in the twin; per sweep: odometry -> pose at the sweep's time, cloud (base_link);
3. the teach path is the odometry path; the map cloud is the odometry clouds in the map frame,
   thinned on a voxel grid as it grows;
4. save ``SITE/routes/<name>/teach_path.csv`` (+ sidecar), ``lidar_map.ply`` and the teach map
   ``graph.sqlite`` (vertices 0.3 m / 10 deg, submaps 1.5 m / 30 deg) with map_source ``lidar``.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from virtr.core import se3
from virtr.core.config import config_to_dict
from virtr.core.errors import ConfigError, DataError, SimulationError
from virtr.core.path import arc_length
from virtr.core.types import TeachPath
from virtr.graph.config import AssociationConfig
from virtr.io.provenance import record as provenance_record
from virtr.localize.odometry import LidarOdometry, OdometryConfig
from virtr.localize.odometry_map import OdometryMap
from virtr.teach.pilot import PilotConfig, _plan, _waypoints, route_dir


@dataclass(frozen=True)
class LidarTeachConfig:
    """How the LT&R teach drives and maps."""

    pilot: PilotConfig = field(default_factory=PilotConfig)
    """Planning (turn radius, wander) and driving (cruise speed) of the pilot."""
    lidar_preset: str = "os1-128"
    """LiDAR model preset."""
    odometry: OdometryConfig = field(default_factory=OdometryConfig)
    """The robot's LiDAR odometry."""
    association: AssociationConfig = field(
        default_factory=lambda: AssociationConfig(voxel_size_m=0.3)
    )
    """Vertices and submaps (LT&R submaps keep the 0.3 m frame voxel)."""
    map_voxel_m: float = 0.1
    """Voxel of the accumulated odometry map cloud, metres."""
    control_rate_hz: float = 20.0
    """Pilot command rate, Hz."""
    max_refused_in_a_row: int = 4
    """Sweeps the odometry may refuse in a row (each is left out of the map) before the teach
    is aborted (0.5 s at 10 Hz: the teach path's readers refuse a longer gap, see
    :func:`_check_odometry_path`)."""
    max_length_ratio: float = 1.25
    """Longest odometry path, as a multiple of the route the pilot drove, before the teach is
    refused as lost (an odometry that slides on a featureless field adds length)."""

    def __post_init__(self) -> None:
        if not self.max_length_ratio >= 1.0:
            raise ConfigError(
                f"LidarTeachConfig.max_length_ratio must be >= 1, got {self.max_length_ratio}"
            )


@dataclass(frozen=True)
class LidarTeachResult:
    """What :func:`teach_route_lidar` made.

    Attributes:
        route_dir: ``SITE/routes/<name>``.
        teach_path: the odometry path (teach map frame).
        true_path: (K, 4, 4) true poses at the same stamps (twin truth, for evaluation).
        figures: JSON-ready summary (length, scans, odometry drift against the truth).
        files: name -> path of each file written.
    """

    route_dir: Path
    teach_path: TeachPath
    true_path: np.ndarray
    figures: dict
    files: dict


LOST = "LT&R teach: the LiDAR odometry lost track, nothing was written"


def _check_odometry_samples(stamps_ns: np.ndarray, T_map_base: np.ndarray, first: int) -> None:
    """Refuse odometry poses the teach path's readers would refuse (a jump faster than the
    robot, a hole): the odometry lost track.

    Args:
        stamps_ns: (K,) stamps of consecutive accepted sweeps, ns.
        T_map_base: (K, 4, 4) their odometry poses (map frame).
        first: the sweep number of the first of them (for the message).

    Raises:
        SimulationError: what is wrong and where, from the readers' checks.
    """
    from virtr.teach.pathfile import PathCheckConfig, check_samples

    try:  # the limits read_teach_path applies to the file
        check_samples(
            "odometry path",
            np.asarray(stamps_ns, dtype=np.int64),
            np.asarray(T_map_base),
            range(first, first + len(stamps_ns)),
            PathCheckConfig(),
            unit="sweep",
        )
    except DataError as e:
        raise SimulationError(f"{LOST} ({e})") from None


def _check_odometry_length(length_m: float, route_length_m: float, max_length_ratio: float) -> None:
    """Refuse an odometry path far longer than the route driven (an odometry that slides on a
    featureless field adds length).

    Raises:
        SimulationError: the lengths and the limit.
    """
    if length_m > max_length_ratio * route_length_m:
        raise SimulationError(
            f"{LOST} (its path is {length_m:.0f} m long for a {route_length_m:.0f} m route, "
            f"more than max_length_ratio = {max_length_ratio} times; the scene has too little "
            "structure for the odometry)"
        )


def _check_odometry_path(teach: TeachPath, route_length_m: float, max_length_ratio: float) -> float:
    """Refuse an odometry path that the teach path's readers would refuse, or one far longer
    than the route driven: both mean the odometry lost track, and nothing is written.

    Args:
        teach: the odometry path (map frame), one pose per accepted sweep.
        route_length_m: length of the route the pilot followed, m.
        max_length_ratio: :attr:`LidarTeachConfig.max_length_ratio`.

    Returns:
        The odometry path's length, m.

    Raises:
        SimulationError: what is wrong and where, from the readers' checks.
    """
    _check_odometry_samples(teach.stamps_ns, teach.T_map_base, 0)
    length_m = arc_length(teach.xy_m)
    _check_odometry_length(length_m, route_length_m, max_length_ratio)
    return length_m


def teach_route_lidar(
    site_dir: str | os.PathLike[str],
    route_name: str,
    waypoints: np.ndarray | str | os.PathLike[str] | None = None,
    config: LidarTeachConfig | None = None,
    latlon: bool = False,
) -> LidarTeachResult:
    """Teach ``route_name`` by LiDAR in the site's ground-truth world (module recipe).

    Raises:
        InputError: bad waypoints. DataError: no ground-truth world.
        SimulationError: the drive failed or the odometry lost track.
    """
    from virtr.sim.follower import FollowerConfig, PurePursuit
    from virtr.sim.twin import TwinRobot
    from virtr.teach.lidar_route import write_lidar_route
    from virtr.world.store import load_world

    cfg = config or LidarTeachConfig()
    pc = cfg.pilot
    site = Path(site_dir)
    out = route_dir(site, route_name)
    wp, wp_source = _waypoints(site, waypoints, latlon)
    _guide, planned = _plan(wp, None, pc)
    world = load_world(site)
    robot = TwinRobot(world, cfg.lidar_preset, seed=pc.seed)
    robot.reset_on_route(planned)
    T_map_odom = robot.T_map_base  # the surveyed start pose anchors the odometry frame
    odometry = LidarOdometry(cfg.odometry, robot.T_base_lidar)
    fcfg = FollowerConfig(cruise_speed_mps=pc.cruise_speed_mps, lookahead_m=pc.lookahead_m)
    follower = PurePursuit(planned, fcfg)
    dt = 1.0 / cfg.control_rate_hz
    max_t = pc.max_duration_s or (follower.length_m / 0.3 + 60.0)
    stamps, T_est, T_true, failures, in_a_row, driven_m = [], [], [], 0, 0, 0.0
    mapper = OdometryMap(cfg.map_voxel_m)
    wall0 = time.perf_counter()
    while robot.time_s < max_t and not follower.done:
        T = robot.T_map_base
        v, w = follower.command(T[0, 3], T[1, 3], float(se3.yaw_of(T)))
        for scan in robot.step(v, w, dt):
            res = odometry.register_scan(scan.points_lidar_m, scan.stamp_ns, scan.time_offset_s)
            if not res.ok:  # a refused sweep is left out of the map; many in a row abort
                failures += 1
                in_a_row += 1
                if in_a_row > cfg.max_refused_in_a_row:
                    raise SimulationError(
                        f"LT&R teach: the odometry refused {in_a_row} sweeps in a row at "
                        f"t = {robot.time_s:.1f} s, last: {res.reason}"
                    )
                continue
            in_a_row = 0
            T_map_base = T_map_odom @ res.T_odom_base
            if T_est:  # lost track now: stop here rather than drive the rest of the route
                _check_odometry_samples(
                    np.array([stamps[-1], scan.stamp_ns]),
                    np.stack([T_est[-1], T_map_base]),
                    len(stamps) - 1,
                )
                driven_m += float(np.linalg.norm(T_map_base[:2, 3] - T_est[-1][:2, 3]))
                _check_odometry_length(driven_m, follower.length_m, cfg.max_length_ratio)
            stamps.append(scan.stamp_ns)
            T_est.append(T_map_base)
            T_true.append(robot.T_map_base)
            mapper.add(res.cloud.points_m, T_map_base)
    if not follower.done:
        raise SimulationError(f"LT&R teach: the pilot did not finish within {max_t:.0f} s")
    teach = TeachPath(np.asarray(stamps, dtype=np.int64), np.stack(T_est))
    length = _check_odometry_path(teach, follower.length_m, cfg.max_length_ratio)
    cloud = mapper.points_map_m()
    true = np.stack(T_true)
    err = np.linalg.norm(teach.T_map_base[:, :2, 3] - true[:, :2, 3], axis=1)
    figures = {
        "length_m": length,
        "num_scans": len(stamps),
        "odometry_failures": failures,
        "map_points": int(len(cloud)),
        "odometry_drift_final_m": float(err[-1]),
        "odometry_drift_max_m": float(err.max()),
        "odometry_drift_percent": float(100 * err[-1] / max(length, 1e-9)),
        "wall_time_s": time.perf_counter() - wall0,
    }
    provenance = {
        "created_by": "virtr.teach.teach_route_lidar",
        "map_source": "lidar",
        "waypoints": wp_source,
        "config": config_to_dict(cfg),
        "figures": figures,
        "derived_from": provenance_record(site, ("truth",)),
    }
    files, report = write_lidar_route(
        site,
        route_name,
        teach,
        cloud,
        cfg.association,
        provenance,
        ("teach_path", "truth"),
        true_path=TeachPath(teach.stamps_ns, true),
        true_what="twin truth: where the LT&R teach pass really drove",
    )
    figures["teach_map"] = report.to_dict()
    return LidarTeachResult(out, teach, true, figures, files)


def teach_route_from_scans(
    site_dir: str | os.PathLike[str],
    route_name: str,
    scans: list,
    T_base_lidar: np.ndarray | None = None,
    T_map_start: np.ndarray | None = None,
    config: LidarTeachConfig | None = None,
) -> dict:
    """LT&R teach from recorded scans (a drive on the real site): teach path, map, teach map.

    Args:
        scans: the drive's :class:`~virtr.core.types.Scan` objects in time order.
        T_base_lidar: (4, 4) LiDAR mounting (identity: the path is the LiDAR's).
        T_map_start: (4, 4) the first scan's base pose in the site frame (surveyed start);
            identity puts the route's start at the site origin.

    Returns:
        JSON-ready figures (length, scans, map points, teach map report).
    """
    from virtr.localize.odometry_map import map_from_scans
    from virtr.teach.lidar_route import write_lidar_route

    cfg = config or LidarTeachConfig()
    site = Path(site_dir)
    route_dir(site, route_name)  # a bad name is refused before the odometry runs
    T0 = np.eye(4) if T_map_start is None else se3.validate_pose(T_map_start, "T_map_start")
    T_bl = np.eye(4) if T_base_lidar is None else T_base_lidar
    odo_cfg = cfg.odometry.with_period_of([s.stamp_ns for s in scans], default_s=0.1)
    odo = LidarOdometry(odo_cfg, T_bl)
    stamps, T_odom, cloud_odom = map_from_scans(scans, odo, cfg.map_voxel_m)
    teach = TeachPath(stamps, T0 @ T_odom)
    cloud = cloud_odom @ T0[:3, :3].T + T0[:3, 3]
    length = arc_length(teach.xy_m)
    figures: dict = {"length_m": length, "num_scans": len(scans), "map_points": len(cloud)}
    prov = {
        "created_by": "virtr.teach.teach_route_from_scans",
        "map_source": "lidar",
        "config": config_to_dict(cfg),
        "figures": figures,
    }
    _files, report = write_lidar_route(
        site, route_name, teach, cloud, cfg.association, prov, ("teach_path",)
    )
    figures["teach_map"] = report.to_dict()
    return figures
