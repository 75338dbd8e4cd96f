"""``virtr robot``: repeat a taught route on a live ROS 2 robot over DDS (no ROS install)."""

from __future__ import annotations

import argparse
import re

from virtr.cli.common import (
    MAX_DURATION_S,
    bounded_float,
    check_new_path,
    check_output_dir,
    check_output_file,
    check_ros_names,
    check_site_dir,
    domain_id_int,
    path_arg,
    require_route_map,
)
from virtr.cli.repeat_cmd import MAX_CRUISE_MPS, add_record_map_option
from virtr.repeat import RECORD_MAP_VOXEL_M

_DURATION = bounded_float(0.0, MAX_DURATION_S, "s", lo_open=True)
_EXTRINSIC = bounded_float(-100.0, 100.0)
"""An entry of the LiDAR's 4x4 mounting: rotation entries in [-1, 1], a translation in m."""
_START = bounded_float(-1e6, 1e6)
"""x, y (m) and yaw (deg) of a start pose: within 1000 km of the site origin."""


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``robot`` and its subcommands to the top-level parser."""
    p = sub.add_parser("robot", help="live repeat on a ROS 2 robot over DDS (no ROS needed)")
    rsub = p.add_subparsers(dest="robot_command", metavar="ROBOTCOMMAND", required=True)
    r = rsub.add_parser(
        "repeat",
        help="repeat a taught route on the robot behind the ROS 2 topics",
        description=(
            "Run virtr repeat's estimator, MPC path tracker and safety supervisor on live ROS 2 "
            "topics through Cyclone DDS (pip; no ROS install): subscribe to the LiDAR cloud, "
            "/tf_static and optionally the wheel odometry; publish the velocity command at the "
            "control rate, the estimated pose (/tf and nav_msgs/Odometry), the teach path, the "
            "submap in use, the aligned scan and a status topic. Zero commands when the clouds "
            "stop, localization is lost, the path is left, on Ctrl-C/SIGTERM and on any error. "
            "Writes SITE/runs/ROUTE/RUN like `virtr repeat`. Engage the robot's e-stop for a "
            "first dry run (README: On the robot)."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    r.add_argument("--site", type=path_arg, required=True, help="site folder")
    r.add_argument("--route", required=True, help="route with SITE/routes/ROUTE/graph.sqlite")
    r.add_argument("--domain-id", type=domain_id_int, default=0, help="DDS domain (ROS_DOMAIN_ID)")
    r.add_argument("--namespace", default="/", help="the robot's ROS namespace")
    r.add_argument("--points-topic", default="/ouster/points", help="PointCloud2 topic")
    r.add_argument("--odom-topic", default=None, help="wheel odometry (nav_msgs/Odometry)")
    r.add_argument("--cmd-topic", default="cmd_vel", help="velocity command topic")
    r.add_argument(
        "--cmd-type",
        choices=("twist", "twist-stamped"),
        default="twist-stamped",
        help="command message type (Jazzy Warthog: TwistStamped; Humble bases: Twist)",
    )
    r.add_argument("--base-frame", default="base_link", help="the robot's base frame")
    r.add_argument(
        "--tf",
        choices=("map-base", "map-odom", "off"),
        default=None,
        help="what goes on /tf (default: map-odom with --odom-topic, else map-base)",
    )
    r.add_argument(
        "--lidar-extrinsic",
        type=_EXTRINSIC,
        nargs=16,
        default=None,
        metavar="T",
        help="base_frame <- cloud frame as a row-major 4x4 (default: from /tf_static)",
    )
    r.add_argument("--use-sim-time", action="store_true", help="time from /clock (the twin)")
    r.add_argument(
        "--actuation-delay",
        type=bounded_float(0.0, 1.0, "s"),
        default=0.0,
        help="s from publishing a command to its effect (extrapolated over)",
    )
    r.add_argument(
        "--cruise",
        type=bounded_float(0.0, MAX_CRUISE_MPS, "m/s (the MPC's bound)", lo_open=True),
        default=1.0,
        help="cruise speed, m/s",
    )
    r.add_argument(
        "--localization",
        choices=("auto", "deformable", "metric", "rigid"),
        default="auto",
        help="as virtr repeat --localization (auto: per teach map)",
    )
    r.add_argument("--max-duration", type=_DURATION, default=None, help="time limit, s")
    r.add_argument("--no-truth", action="store_true", help="ignore /ground_truth/odom")
    r.add_argument(
        "--realtime-commands",
        action="store_true",
        help="run the command process with SCHED_FIFO priority 20 (root or CAP_SYS_NICE)",
    )
    r.add_argument("--loopback", action="store_true", help="DDS on 127.0.0.1 only")
    r.add_argument(
        "--record",
        type=path_arg,
        default=None,
        metavar="BAG",
        help="also record the clouds, commands and estimates into this ROS 2 bag (MCAP)",
    )
    r.add_argument("--run-id", default=None, help="run folder name (default robot-NNN)")
    add_record_map_option(r)
    r.add_argument("--no-graph", action="store_true", help="do not append the run to the graph")
    r.set_defaults(func=run_robot_repeat_cmd)
    t = rsub.add_parser(
        "teach",
        help="LT&R teach live: record the clouds while you drive with the joystick, build the map",
        description=(
            "Record the robot's LiDAR clouds over DDS while an operator drives the route with "
            "the robot's own joystick (virtr sends no command), until Ctrl-C, --max-duration or "
            "5 s without clouds; then build the LT&R teach path, LiDAR map and teach map of "
            "SITE/routes/ROUTE from the LiDAR odometry (as `virtr teach --lidar --scans`)."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    t.add_argument("--lidar", action="store_true", required=True, help="LT&R teach (required)")
    t.add_argument("--site", type=path_arg, required=True, help="site folder")
    t.add_argument("--route", required=True, help="name of the route to teach")
    t.add_argument("--domain-id", type=domain_id_int, default=0, help="DDS domain (ROS_DOMAIN_ID)")
    t.add_argument("--namespace", default="/", help="the robot's ROS namespace")
    t.add_argument("--points-topic", default="/ouster/points", help="PointCloud2 topic")
    t.add_argument("--base-frame", default="base_link", help="the robot's base frame")
    t.add_argument(
        "--start",
        type=_START,
        nargs=3,
        default=None,
        metavar=("X", "Y", "YAW_DEG"),
        help="the robot's start pose in the site frame (default: the site origin)",
    )
    t.add_argument("--max-duration", type=_DURATION, default=None, help="wall s to record")
    t.add_argument("--loopback", action="store_true", help="DDS on 127.0.0.1 only")
    t.set_defaults(func=run_robot_teach_cmd)
    c = rsub.add_parser(
        "dds-config",
        help="write the Cyclone DDS configuration for a robot (large receive buffer)",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    c.add_argument("--out", type=path_arg, required=True, help="XML file to write")
    c.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    c.add_argument("--loopback", action="store_true", help="127.0.0.1 only")
    c.add_argument("--interface", default=None, help="network interface name")
    c.add_argument(
        "--buffer-mb",
        type=bounded_float(0.0625, 2047.0, "MiB (64 KiB .. the kernel's 2 GiB int limit)"),
        default=32.0,
        help="socket receive buffer, MiB",
    )
    c.set_defaults(func=run_dds_config_cmd)


def run_robot_repeat_cmd(args: argparse.Namespace) -> int:
    """Parse -> RobotRepeatConfig -> run_robot_repeat -> one line."""
    import sys

    from virtr.core.config import replace_checked
    from virtr.io.ros2dds.config import DdsConfig, receive_buffer_limit_bytes
    from virtr.robot.config import RobotRepeatConfig, RobotTopics
    from virtr.robot.repeat_node import run_robot_repeat

    _check_repeat(args)
    topics = RobotTopics(
        namespace=args.namespace,
        points=args.points_topic,
        odom=args.odom_topic,
        cmd=args.cmd_topic,
        cmd_type=args.cmd_type,
        base_frame=args.base_frame,
        tf_mode=args.tf or ("map-odom" if args.odom_topic else "map-base"),
        truth=None if args.no_truth else "/ground_truth/odom",
    )
    base = RobotRepeatConfig()
    cfg = replace_checked(
        base,
        topics=topics,
        domain_id=args.domain_id,
        dds=DdsConfig(loopback_only=True) if args.loopback else None,
        use_sim_time=args.use_sim_time,
        command_realtime_priority=20 if args.realtime_commands else None,
        actuation_delay_s=args.actuation_delay,
        T_base_lidar=tuple(args.lidar_extrinsic) if args.lidar_extrinsic else None,
        max_duration_s=args.max_duration,
        append_to_graph=not args.no_graph,
        record_map_voxel_m=RECORD_MAP_VOXEL_M if args.record_map else None,
        record_bag=str(args.record) if args.record else None,
        localization=args.localization,
        speed=replace_checked(base.speed, cruise_speed_mps=args.cruise),
    )
    limit = receive_buffer_limit_bytes()
    if limit is not None and limit < 16 * 1024 * 1024 and not args.loopback:
        print(
            f"virtr robot: warning: net.core.rmem_max is {limit} bytes, too small for 3 MB "
            "best-effort clouds (some will be lost): sudo sysctl -w net.core.rmem_max=33554432",
            file=sys.stderr,
        )
    res = run_robot_repeat(args.site, args.route, cfg, run_id=args.run_id)
    s = res.summary
    link = s["link"]
    true = s.get("true_lateral_rmse_m")
    state = "completed" if res.completed else "NOT completed: " + s["stop_reason"]
    print(
        f"{res.run_id}: {state}; {s['duration_s']:.0f} s, localized "
        f"{s['localized_fraction'] * 100:.0f} %, lateral RMSE est "
        f"{s['estimated_lateral_rmse_m'] * 100:.1f} cm"
        + (f", true {true * 100:.1f} cm" if true is not None else "")
        + f"; clouds {link['clouds_used']}/{link['clouds_received']} used, latency median "
        f"{link['cloud_latency_ms_median'] or float('nan'):.0f} ms -> {res.run_dir}"
    )
    return 0 if res.completed else 2


def run_robot_teach_cmd(args: argparse.Namespace) -> int:
    """Parse -> RobotTeachConfig -> run_robot_teach -> summary.json of the route."""
    import numpy as np

    from virtr.cli.common import write_summary
    from virtr.core.se3 import pose_from_xyz_yaw
    from virtr.io.ros2dds.config import DdsConfig
    from virtr.robot.config import RobotTopics
    from virtr.robot.teach_node import RobotTeachConfig, run_robot_teach
    from virtr.teach.pilot import route_dir

    _check_teach(args)
    T0 = None
    if args.start is not None:
        x, y, yaw = args.start
        T0 = tuple(pose_from_xyz_yaw(x, y, 0.0, np.radians(yaw)).reshape(-1))
    cfg = RobotTeachConfig(
        topics=RobotTopics(
            namespace=args.namespace, points=args.points_topic, base_frame=args.base_frame
        ),
        domain_id=args.domain_id,
        dds=DdsConfig(loopback_only=True) if args.loopback else None,
        T_map_start=T0,
        max_duration_s=args.max_duration,
    )
    print(f"recording {args.points_topic} on domain {args.domain_id}: drive the route, Ctrl-C ends")
    f = run_robot_teach(args.site, args.route, cfg)
    write_summary(route_dir(args.site, args.route), "robot teach", f, cfg)
    tm = f["teach_map"]
    print(
        f"LT&R-taught route '{args.route}' live from {f['num_scans']} clouds "
        f"({f['recording_ended']}): {f['length_m']:.1f} m; teach map {tm['num_vertices']} "
        f"vertices, {tm['num_submaps']} submaps"
    )
    return 0


def run_dds_config_cmd(args: argparse.Namespace) -> int:
    """Write the Cyclone DDS XML and say how to use it."""
    from virtr.io.atomic import atomic_open
    from virtr.io.ros2dds.config import DdsConfig, cyclone_config_xml

    _check_dds_config(args)
    size = int(args.buffer_mb * 1024 * 1024)
    cfg = DdsConfig(
        receive_buffer_bytes=size,
        require_receive_buffer=True,
        loopback_only=args.loopback,
        interface=args.interface,
    )
    with atomic_open(args.out, "w") as f:
        f.write(cyclone_config_xml(cfg) + "\n")
    print(
        f"wrote {args.out}: export CYCLONEDDS_URI=file://{args.out.resolve()} (ROS nodes and "
        f"virtr robot); the kernel must allow it: sudo sysctl -w net.core.rmem_max={size}"
    )
    return 0


_RUN_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,127}$")


def _check_repeat(args: argparse.Namespace) -> None:
    """Site, route map, names, run folder and bag path, before any DDS or process starts."""
    from virtr.core.errors import InputError
    from virtr.repeat.teachmap import open_teach_map

    site = check_site_dir(args.site)
    require_route_map(site, args.route)
    open_teach_map(site, args.route).close()  # readable, of this site, not stale
    check_ros_names(
        args.namespace,
        {"--points-topic": args.points_topic, "--odom-topic": args.odom_topic,
         "--cmd-topic": args.cmd_topic},
        {"--base-frame": args.base_frame},
    )  # fmt: skip
    runs = site / "runs" / args.route
    if args.run_id is not None:
        if not _RUN_ID.match(args.run_id):
            raise InputError(
                f"--run-id {args.run_id!r} is not a folder name; use letters, digits, '_', '.', "
                "'-' (starting with a letter or digit), e.g. robot-001"
            )
        if (runs / args.run_id).exists():
            raise InputError(
                f"--run-id {args.run_id}: {runs / args.run_id} already exists; give a new "
                "--run-id, or leave it out (the next robot-NNN)"
            )
    check_output_dir(runs, "--site")
    if args.record is not None:
        check_new_path(args.record, "--record", "bag")


def _check_teach(args: argparse.Namespace) -> None:
    """Site, route (new), names and writability, before recording starts."""
    from virtr.core.errors import InputError
    from virtr.graph.routes import route_dir

    site = check_site_dir(args.site)
    folder = route_dir(site, args.route)  # checks the name
    check_ros_names(
        args.namespace, {"--points-topic": args.points_topic}, {"--base-frame": args.base_frame}
    )
    if folder.exists() and any(folder.iterdir()):
        raise InputError(
            f"route {args.route!r} already exists in {site} ({folder}); a live teach never "
            "replaces a taught route: give a new --route name"
        )
    check_output_dir(folder, "--site")


def _check_dds_config(args: argparse.Namespace) -> None:
    """The XML path (never replaces a file without --overwrite) and the interface name."""
    from virtr.core.errors import InputError

    out = check_output_file(args.out)
    if (out.exists() or out.is_symlink()) and not args.overwrite:
        raise InputError(
            f"--out {out} already exists; give a new file, or add --overwrite to replace it"
        )
    if args.interface is not None:
        if args.loopback:
            raise InputError(
                "--interface and --loopback contradict each other (loopback is 127.0.0.1 "
                "only); give one of them"
            )
        if not re.fullmatch(r"[A-Za-z0-9_.:@-]{1,15}", args.interface):
            raise InputError(
                f"--interface {args.interface!r} is not a network interface name (1-15 "
                "letters, digits, '_', '.', ':', '@', '-', e.g. eth0); see `ip link`"
            )
