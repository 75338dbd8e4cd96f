"""``virtr sim drive``: drive a route in the twin and record a ROS 2 bag; ``virtr sim serve``:
the twin as a ROS 2 robot over DDS."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from virtr.cli.common import (
    MAX_DURATION_S,
    bounded_float,
    bounded_int,
    check_lidar_preset,
    check_new_path,
    check_ros_names,
    check_site_dir,
    check_waypoints_inside,
    domain_id_int,
    path_arg,
    refuse_output_over_inputs,
    require_route_map,
    site_inputs,
    write_summary,
)
from virtr.core.errors import DataError, InputError

TOP_SPEED_MPS = 5.0
"""The Warthog's top speed, m/s (as ``virtr teach --speed``)."""
MAX_RATE = 1000.0
"""Largest ``sim serve --rate`` (sim seconds per wall second); faster: ``--top-speed``."""
MAX_ROUTE_M = 100_000.0
"""Largest ``--max-distance``, m."""
_DURATION = bounded_float(0.1, MAX_DURATION_S, "s (one LiDAR sweep at least)")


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
    d.add_argument("--site", type=path_arg, required=True, help="site folder made by `virtr world`")
    d.add_argument(
        "--route",
        default="default",
        help="'default' for the world's default route, or a CSV of x,y waypoints in the site "
        "frame (metres, one per line, optional header)",
    )
    d.add_argument(
        "--out", type=path_arg, required=True, help="bag folder to create (must not exist)"
    )
    d.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap", help="bag storage")
    d.add_argument("--lidar", default="os1-128", help="LiDAR preset (os1-128, os1-64, ...)")
    d.add_argument("--no-lidar", action="store_true", help="record odometry and TF only")
    d.add_argument(
        "--lidar-every",
        type=bounded_int(1, 1000),
        default=1,
        help="record every Nth LiDAR sweep (1: all, 10 Hz; ~2.3 MB per OS1-128 sweep)",
    )
    d.add_argument(
        "--speed",
        type=bounded_float(0.0, TOP_SPEED_MPS, "m/s (the Warthog's top speed)", lo_open=True),
        default=1.0,
        help="cruise speed, m/s",
    )
    d.add_argument(
        "--max-distance",
        type=bounded_float(0.1, MAX_ROUTE_M, "m"),
        default=None,
        help="stop after this many metres along the route (default: the whole route)",
    )
    d.add_argument(
        "--max-duration", type=_DURATION, default=None, help="stop after this many sim s"
    )
    d.add_argument("--seed", type=int, default=0, help="seed of sensor noise and physics")
    d.set_defaults(func=run_drive)
    _register_serve(ssub)


def _register_serve(ssub: argparse._SubParsersAction) -> None:
    s = ssub.add_parser(
        "serve",
        help="run the twin as a ROS 2 robot over DDS (clouds, odometry, /tf_static, /clock)",
        description=(
            "Run the MuJoCo Warthog and the LiDAR model in the site's ground-truth world and speak "
            "ROS 2 like the real robot, with no ROS install (Cyclone DDS): publish the clouds "
            "(/ouster/points, PointCloud2, best effort), the wheel odometry, /tf_static (the "
            "LiDAR's mounting), /clock (sim time) and the true pose on /ground_truth/odom, and "
            "obey the command topic. `virtr robot repeat --use-sim-time` in another process "
            "drives it. Stops on Ctrl-C, after --max-duration, or when the node's run ends."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    s.add_argument("--site", type=path_arg, required=True, help="site folder with SITE/truth")
    s.add_argument(
        "--route",
        default=None,
        help="start at this route's first teach vertex (default: the "
        "start of the world's default route)",
    )
    s.add_argument(
        "--repeat-day", default=None, help="a saved repeat-day world (default: teach day)"
    )
    s.add_argument("--seed", type=int, default=0, help="seed of physics and sensor noise")
    s.add_argument("--lidar", default="os1-128", help="LiDAR preset")
    s.add_argument(
        "--rate",
        type=bounded_float(0.0, MAX_RATE, "x real time", lo_open=True),
        default=1.0,
        help="sim seconds per wall second",
    )
    pace = s.add_mutually_exclusive_group()
    pace.add_argument(
        "--realtime", action="store_true", default=True, help="pace to the wall clock (default)"
    )
    pace.add_argument("--top-speed", action="store_true", help="run as fast as it can (sim time)")
    s.add_argument(
        "--lockstep",
        action="store_true",
        help="with --top-speed: wait for the node's answer to each cloud before its command is "
        "due (reproduces an in-process `virtr repeat`)",
    )
    s.add_argument(
        "--compute-latency",
        type=bounded_float(0.0, 10.0, "s"),
        default=0.1,
        help="lockstep: s from the end of a sweep until its command acts",
    )
    s.add_argument("--domain-id", type=domain_id_int, default=0, help="DDS domain (ROS_DOMAIN_ID)")
    s.add_argument("--namespace", default="/", help="ROS namespace of the robot")
    s.add_argument("--points-topic", default="/ouster/points", help="cloud topic")
    s.add_argument("--cmd-topic", default="cmd_vel", help="command topic the base obeys")
    s.add_argument(
        "--cmd-type",
        choices=("twist", "twist-stamped"),
        default="twist-stamped",
        help="command message type (Jazzy Warthog: TwistStamped)",
    )
    s.add_argument("--no-wheel-odometry", action="store_true", help="do not publish wheel odometry")
    s.add_argument("--max-duration", type=_DURATION, default=None, help="sim s to run")
    s.add_argument(
        "--silence",
        type=bounded_float(0.0, MAX_DURATION_S, "s"),
        nargs=2,
        metavar=("START", "DURATION"),
        default=None,
        help="fault injection: publish no cloud from START for DURATION sim seconds",
    )
    s.add_argument(
        "--loopback", action="store_true", help="DDS on 127.0.0.1 only (both ends on this machine)"
    )
    s.add_argument(
        "--keep-running", action="store_true", help="do not stop when the node's run ends"
    )
    s.set_defaults(func=run_serve)


def load_route(spec: str, world: object) -> np.ndarray:
    """(N, 2) waypoints: the world's default route or a CSV file of x, y in metres."""
    if spec == "default":
        return np.asarray(world.default_route_xy_m, dtype=np.float64)  # type: ignore[attr-defined]
    path = Path(spec)
    if path.is_dir():
        raise InputError(f"--route {path} is a folder; give 'default' or a CSV file of x,y")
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

    site = check_site_dir(args.site)
    check_lidar_preset(args.lidar)
    out = check_new_path(args.out, "--out", "bag folder")
    refuse_output_over_inputs(out, *site_inputs(site))
    if args.route != "default" and not Path(args.route).is_file():
        load_route(args.route, None)  # names what is wrong with the file before the world loads
    world = load_world(site)
    route = load_route(args.route, world)
    check_waypoints_inside(route, world.heightfield.extent_xy_m)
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


def _serve_start(site: Path, route: str | None, world: object) -> tuple[float, float, float]:
    """(x, y, yaw) where the twin starts: a route's first teach vertex, or the default route."""
    from virtr.core import path as P
    from virtr.core import se3

    if route is None:
        dense = P.resample(np.asarray(world.default_route_xy_m, dtype=np.float64)[:, :2], 0.1)
        return float(dense[0, 0]), float(dense[0, 1]), float(P.headings_rad(dense[:20])[0])
    from virtr.repeat.teachmap import open_teach_map
    from virtr.repeat.truthframe import start_pose_in_truth, teach_to_truth

    tmap = open_teach_map(site, route)
    try:
        truth = teach_to_truth(site, tmap.source)
        T = start_pose_in_truth(site, route, tmap.vertices.T_map_vertex[0], truth)
    finally:
        tmap.close()
    return float(T[0, 3]), float(T[1, 3]), float(se3.yaw_of(T))


def run_serve(args: argparse.Namespace) -> int:
    """Parse -> ServeConfig -> serve_twin until stopped -> print its figures."""
    import signal
    import threading

    from virtr.io.ros2dds.config import DdsConfig
    from virtr.io.ros2dds.node import DdsNode
    from virtr.sensors.wheel_odometry import WheelOdometryConfig
    from virtr.sim.serve import ServeConfig, ServeTopics, serve_twin
    from virtr.world.store import load_world

    if args.lockstep and not args.top_speed:
        raise InputError("--lockstep needs --top-speed (a lockstep twin waits for the node)")
    site = check_site_dir(args.site)
    check_lidar_preset(args.lidar)
    check_ros_names(
        args.namespace, {"--points-topic": args.points_topic, "--cmd-topic": args.cmd_topic}, {}
    )
    if args.route is not None:
        require_route_map(site, args.route)
    world = load_world(site, variant=args.repeat_day) if args.repeat_day else load_world(site)
    start = _serve_start(site, args.route, world)
    cfg = ServeConfig(
        lidar_preset=args.lidar,
        seed=args.seed,
        realtime=not args.top_speed,
        rate=args.rate,
        lockstep=args.lockstep,
        compute_latency_s=args.compute_latency,
        wheel_odometry=None if args.no_wheel_odometry else WheelOdometryConfig(),
        max_duration_s=args.max_duration,
        silence_s=tuple(args.silence) if args.silence else None,
        stop_with_node=not args.keep_running,
        topics=ServeTopics(points=args.points_topic, cmd=args.cmd_topic, cmd_type=args.cmd_type),
    )
    stop = threading.Event()

    def on_signal(signum: int, _frame: object) -> None:  # stop; a second signal kills
        stop.set()
        signal.signal(signum, signal.SIG_DFL)

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    dds = DdsConfig(loopback_only=True) if args.loopback else None
    with DdsNode(args.domain_id, args.namespace, dds) as node:
        print(
            f"serving the twin of {args.site} on DDS domain {args.domain_id} "
            f"({'top speed' if args.top_speed else f'{args.rate:g}x real time'}); Ctrl-C stops",
            flush=True,
        )
        fig = serve_twin(world, start, cfg, node, stop)
    print(
        f"served {fig['sim_time_s']:.1f} s sim in {fig['wall_time_s']:.1f} s wall, "
        f"{fig['clouds_published']} clouds ({fig['clouds_silenced']} silenced), "
        f"lockstep timeouts {fig['lockstep_timeouts']}; ended: {fig['end']}"
    )
    return 0
