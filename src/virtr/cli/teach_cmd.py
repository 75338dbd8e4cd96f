"""``virtr teach``: teach a route by driving the simulated robot over the reconstruction."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from virtr.cli.common import non_negative_float, positive_float, write_summary


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``teach`` to the top-level parser."""
    p = sub.add_parser(
        "teach",
        help="virtual teach: drive the Warthog over SITE/recon along waypoints, record the path",
        description=(
            "Plan a route through the waypoints with a bounded turn radius, check that it is "
            "drivable on the RECONSTRUCTION (slope, clearance to obstacles, reconstructed "
            "area), drive it with the MuJoCo Warthog over the reconstruction's heightfield like "
            "a careful pilot, and record the path at 20 Hz (start pose + relative transforms) "
            "into SITE/routes/ROUTE/. Without --waypoints a twin site's default route is used. "
            "Writes SITE/routes/ROUTE/summary.json."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    # Not required at the parser level so that ``virtr teach drive ...`` (below) parses;
    # run_teach checks them.
    p.add_argument("--site", type=Path, default=None, help="site folder with SITE/recon (required)")
    p.add_argument("--route", default=None, help="route name (folder under SITE/routes) (required)")
    p.add_argument(
        "--waypoints",
        type=Path,
        default=None,
        help="CSV (x,y metres in the site frame, or lat,lon with --latlon) or GeoJSON "
        "(WGS84 lon/lat LineString); default: the twin's default route",
    )
    p.add_argument("--latlon", action="store_true", help="a header-less CSV holds lat,lon deg")
    p.add_argument(
        "--marks",
        type=Path,
        default=None,
        help="ground marks to drive alongside (CSV/GeoJSON); default: the twin's markers",
    )
    p.add_argument(
        "--marker-offset",
        type=float,
        default=None,
        help="drive with the marks at this lateral offset, metres (+ marks on the left)",
    )
    p.add_argument("--speed", type=positive_float, default=1.0, help="cruise speed, m/s")
    p.add_argument(
        "--min-turn-radius", type=positive_float, default=2.0, help="smallest turn radius, m"
    )
    p.add_argument(
        "--wander",
        type=non_negative_float,
        default=0.02,
        help="RMS of the pilot's slow lateral imprecision, metres (0: exact)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the pilot's imprecision")
    p.add_argument(
        "--lidar",
        action="store_true",
        help="LT&R teach (the baseline): drive the route in the twin's ground-truth world with "
        "the LiDAR on and build the teach map from the robot's LiDAR odometry (no "
        "reconstruction needed); writes teach_path.csv, lidar_map.ply and graph.sqlite",
    )
    p.add_argument(
        "--lidar-preset", default="os1-128", help="LiDAR model for --lidar (virtr sim drive --help)"
    )
    p.add_argument(
        "--scans",
        type=Path,
        default=None,
        help="with --lidar: teach from a recorded drive instead of the twin (ROS 2 bag of "
        "PointCloud2, or a folder of PCD/PLY/LAS scans)",
    )
    p.add_argument("--topic", default="/ouster/points", help="PointCloud2 topic for --scans")
    p.add_argument(
        "--start",
        type=float,
        nargs=3,
        default=None,
        metavar=("X", "Y", "YAW_DEG"),
        help="with --scans: the drive's start pose in the site frame (default: the origin)",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="save even if the traversability check fails, or the reconstruction failed its "
        "self-check (problems become warnings)",
    )
    p.set_defaults(func=run_teach, _teach_parser=p)
    from virtr.cli import teach_drive_cmd

    modes = p.add_subparsers(dest="teach_mode", metavar="MODE", required=False,
                             title="interactive mode (optional)")  # fmt: skip
    teach_drive_cmd.register(modes, name="drive")


def run_teach(args: argparse.Namespace) -> int:
    """Parse -> PilotConfig -> teach_route -> SITE/routes/ROUTE/summary.json."""
    missing = [f"--{n}" for n in ("site", "route") if getattr(args, n) is None]
    if missing:
        args._teach_parser.error(f"the following arguments are required: {', '.join(missing)}")
    from virtr.teach.pilot import PilotConfig, teach_route

    cfg = PilotConfig(
        cruise_speed_mps=args.speed,
        min_turn_radius_m=args.min_turn_radius,
        wander_sigma_m=args.wander,
        marker_offset_m=args.marker_offset,
        seed=args.seed,
    )
    if args.lidar:
        return _run_lidar_teach(args, cfg)
    from virtr.reconstruct.selfcheck import require_trusted

    for w in require_trusted(args.site, force=args.force):
        print(f"warning: {w}")
    result = teach_route(
        args.site,
        args.route,
        waypoints=args.waypoints,
        config=cfg,
        marks=args.marks,
        force=args.force,
        latlon=args.latlon,
    )
    for w in result.warnings:
        print(f"warning: {w}")
    write_summary(result.route_dir, "teach", result.figures, cfg)
    f = result.figures
    print(
        f"taught route '{args.route}': {f['length_m']:.1f} m in {f['duration_s']:.0f} s, "
        f"{f['num_poses']} poses at 20 Hz, cross-track to the plan "
        f"{f['cross_track_planned_rmse_m'] * 100:.1f} cm RMS -> {result.route_dir}"
    )
    return 0


def _run_scan_teach(args: argparse.Namespace, cfg: object) -> int:
    import numpy as np

    from virtr.core.se3 import pose_from_xyz_yaw
    from virtr.io.scan_sequence import read_scans
    from virtr.teach.lidar_teach import teach_route_from_scans

    scans = read_scans(args.scans, args.topic)
    T0 = None
    if args.start is not None:
        x, y, yaw = args.start
        T0 = pose_from_xyz_yaw(x, y, 0.0, np.radians(yaw))
    f = teach_route_from_scans(args.site, args.route, scans, T_map_start=T0, config=cfg)  # type: ignore[arg-type]
    from virtr.teach.pilot import route_dir

    write_summary(route_dir(args.site, args.route), "teach", f, cfg)
    tm = f["teach_map"]
    print(
        f"LT&R-taught route '{args.route}' from {len(scans)} recorded scans: {f['length_m']:.1f}"
        f" m; teach map {tm['num_vertices']} vertices, {tm['num_submaps']} submaps"
    )
    return 0


def _run_lidar_teach(args: argparse.Namespace, pilot: object) -> int:
    from virtr.teach.lidar_teach import LidarTeachConfig, teach_route_lidar

    cfg = LidarTeachConfig(pilot=pilot, lidar_preset=args.lidar_preset)  # type: ignore[arg-type]
    if args.scans is not None:  # a recorded drive: the recorded-scan odometry (no body crop)
        from virtr.repeat.replay import RECORDED_ESTIMATOR

        return _run_scan_teach(args, dataclasses.replace(cfg, odometry=RECORDED_ESTIMATOR.odometry))
    result = teach_route_lidar(
        args.site, args.route, waypoints=args.waypoints, config=cfg, latlon=args.latlon
    )
    write_summary(result.route_dir, "teach", result.figures, cfg)
    f = result.figures
    tm = f["teach_map"]
    print(
        f"LT&R-taught route '{args.route}': {f['length_m']:.1f} m, {f['num_scans']} scans, "
        f"odometry drift {f['odometry_drift_final_m'] * 100:.1f} cm at the end; teach map "
        f"{tm['num_vertices']} vertices, {tm['num_submaps']} submaps -> {result.route_dir}"
    )
    return 0
