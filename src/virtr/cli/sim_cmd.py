"""``virtr sim drive``: drive a route in the twin and record a ROS 2 bag."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from virtr.cli.common import non_negative_float, positive_float, write_summary
from virtr.core.errors import DataError, InputError


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``sim`` and its sub-subcommands to the top-level parser."""
    p = sub.add_parser("sim", help="simulate the robot in the twin's ground-truth world")
    ssub = p.add_subparsers(dest="sim_command", metavar="SIMCOMMAND", required=True)
    d = ssub.add_parser(
        "drive",
        help="drive a route with a path follower and record LiDAR, odometry and TF as a ROS 2 bag",
        description=(
            "Drive the Warthog (MuJoCo) along a route in SITE/truth's ground-truth world with a "
            "pure-pursuit follower and record /ouster/points (PointCloud2), /ground_truth/odom "
            "(Odometry), /tf and /tf_static into a ROS 2 bag; writes OUT/summary.json."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    d.add_argument("--site", type=Path, required=True, help="site folder made by `virtr world`")
    d.add_argument(
        "--route",
        default="default",
        help="'default' for the world's default route, or a CSV of x,y waypoints in the site "
        "frame (metres, one per line, optional header)",
    )
    d.add_argument("--out", type=Path, required=True, help="bag folder to create (must not exist)")
    d.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap", help="bag storage")
    d.add_argument("--lidar", default="os1-128", help="LiDAR preset (os1-128, os1-64, ...)")
    d.add_argument("--no-lidar", action="store_true", help="record odometry and TF only")
    d.add_argument(
        "--lidar-every",
        type=int,
        default=1,
        help="record every Nth LiDAR sweep (1: all, 10 Hz; ~2.3 MB per OS1-128 sweep)",
    )
    d.add_argument("--speed", type=positive_float, default=1.0, help="cruise speed, m/s")
    d.add_argument(
        "--max-distance",
        type=non_negative_float,
        default=None,
        help="stop after this many metres along the route (default: the whole route)",
    )
    d.add_argument(
        "--max-duration", type=positive_float, default=None, help="stop after this many sim s"
    )
    d.add_argument("--seed", type=int, default=0, help="seed of sensor noise and physics")
    d.set_defaults(func=run_drive)


def load_route(spec: str, world: object) -> np.ndarray:
    """(N, 2) waypoints: the world's default route or a CSV file of x, y in metres."""
    if spec == "default":
        return np.asarray(world.default_route_xy_m, dtype=np.float64)  # type: ignore[attr-defined]
    path = Path(spec)
    if not path.is_file():
        raise DataError(f"route file {path} does not exist; give 'default' or a CSV of x,y")
    try:
        data = np.genfromtxt(path, delimiter=",", dtype=np.float64)
    except ValueError as exc:
        raise DataError(f"cannot parse route file {path}: {exc}") from None
    data = np.atleast_2d(data)
    data = data[~np.all(np.isnan(data), axis=1)]  # a header line parses as NaN
    if data.ndim != 2 or data.shape[1] < 2 or len(data) < 2:
        raise DataError(f"route file {path} must hold at least two lines of x,y in metres")
    if not np.all(np.isfinite(data[:, :2])):
        raise InputError(f"route file {path} has non-numeric or NaN/inf coordinates")
    return data[:, :2]


def run_drive(args: argparse.Namespace) -> int:
    """Parse -> DriveConfig -> drive_route -> summary.json next to the bag."""
    from virtr.sim.drive import DriveConfig, drive_route
    from virtr.sim.follower import FollowerConfig
    from virtr.world.store import load_world

    world = load_world(args.site)
    route = load_route(args.route, world)
    cfg = DriveConfig(
        lidar_preset=args.lidar,
        storage=args.storage,
        max_distance_m=args.max_distance,
        max_duration_s=args.max_duration,
        record_lidar=not args.no_lidar,
        lidar_every=args.lidar_every,
        seed=args.seed,
        follower=FollowerConfig(cruise_speed_mps=args.speed),
    )
    result = drive_route(world, route, args.out, cfg)
    figures = result.figures(route) | {"bag": str(args.out), "storage": args.storage}
    summary = write_summary(args.out, "sim drive", figures, cfg)
    print(
        f"drove {figures['distance_m']:.1f} m in {figures['duration_s']:.1f} s sim "
        f"({figures['real_time_factor']:.1f}x real time), {figures['num_scans']} scans, "
        f"cross-track RMSE {figures['cross_track_rmse_m'] * 100:.1f} cm -> {args.out}, {summary}"
    )
    return 0
