"""Drive a route in the twin's ground-truth world and record it as a ROS 2 bag.

Per control tick (20 Hz) the recipe is: read the true pose, ask the path follower for (v, omega),
advance the physics; whenever a LiDAR sweep completes, cast it along the true trajectory of that
sweep (so it is motion-distorted like a real one) and write it with odometry and TF; the base's
wheel odometry (50 Hz) goes to its Clearpath topic as it is sampled.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from virtr.core import path as P
from virtr.core import se3
from virtr.core.errors import InputError
from virtr.sensors.wheel_odometry import WHEEL_ODOM_TOPIC, WheelOdometryConfig
from virtr.sim.follower import FollowerConfig, PurePursuit
from virtr.world.model import World

LIDAR_FRAME = "os_sensor"
SCAN_TOPIC = "/ouster/points"
ODOM_TOPIC = "/ground_truth/odom"
WHEEL_ODOM_FRAME = "odom"


@dataclass(frozen=True)
class DriveConfig:
    """How to drive and record a route in the twin."""

    lidar_preset: str = "os1-128"
    """LiDAR model preset (see ``virtr.sensors.lidar_config``)."""
    storage: str = "mcap"
    """ROS 2 bag storage plugin: ``mcap`` or ``sqlite3``."""
    control_rate_hz: float = 20.0
    """Rate of path-follower commands and of recorded odometry/TF, Hz."""
    max_distance_m: float | None = None
    """Stop after driving this far along the route (None: the whole route), m."""
    max_duration_s: float | None = None
    """Stop after this much simulated time (None: route length / 0.3 m/s + 60 s), s."""
    record_lidar: bool = True
    """Cast and record LiDAR sweeps (off: odometry and TF only)."""
    lidar_every: int = 1
    """Record every Nth sweep (1: all, at the sensor's rate; an OS1-128 sweep is ~2.3 MB)."""
    seed: int = 0
    """Seed of sensor noise and physics."""
    follower: FollowerConfig = field(default_factory=FollowerConfig)
    """The pure-pursuit path follower."""
    wheel_odometry: WheelOdometryConfig | None = field(default_factory=WheelOdometryConfig)
    """The base's wheel odometry, recorded on ``/warthog_velocity_controller/odom`` (None: not
    recorded)."""


@dataclass(frozen=True)
class DriveResult:
    """What a drive did.

    Attributes:
        stamps_ns: (N,) times of the recorded poses (control rate), ns.
        T_map_base: (N, 4, 4) ground-truth poses.
        commands: (N, 2) commanded (v [m/s], omega [rad/s]) at those times.
        wheels_in_contact: (N,) wheels touching the terrain at those times.
        num_scans: LiDAR sweeps recorded.
        points_per_scan: (num_scans,) returns per sweep.
        completed: the follower reached the end of the route.
        wall_time_s: computer time of the drive, s.
    """

    stamps_ns: np.ndarray
    T_map_base: np.ndarray
    commands: np.ndarray
    wheels_in_contact: np.ndarray
    num_scans: int
    points_per_scan: np.ndarray
    completed: bool
    wall_time_s: float

    def figures(self, route_xy_m: np.ndarray) -> dict:
        """JSON-ready summary figures; cross-track error against ``route_xy_m`` (N, 2)."""
        xy = self.T_map_base[:, :2, 3]
        lat = P.signed_lateral_distance(route_xy_m, xy)
        duration = float((self.stamps_ns[-1] - self.stamps_ns[0]) * 1e-9)
        return {
            "distance_m": P.arc_length(xy) if len(xy) > 1 else 0.0,
            "duration_s": duration,
            "completed": self.completed,
            "num_poses": len(self.stamps_ns),
            "num_scans": self.num_scans,
            "mean_points_per_scan": float(np.mean(self.points_per_scan)) if self.num_scans else 0.0,
            "mean_wheels_in_contact": float(np.mean(self.wheels_in_contact)),
            "cross_track_rmse_m": float(np.sqrt(np.mean(lat**2))),
            "cross_track_max_m": float(np.max(np.abs(lat))),
            "real_time_factor": duration / max(self.wall_time_s, 1e-9),
        }


def check_route_in_world(world: World, route_xy_m: np.ndarray) -> None:
    """Raise InputError naming the first route point outside the world's terrain."""
    route = np.asarray(route_xy_m, dtype=np.float64)
    if route.ndim != 2 or route.shape[1] < 2 or len(route) < 2:
        raise InputError(f"a route needs at least 2 (x, y) waypoints, got shape {route.shape}")
    if not np.all(np.isfinite(route)):
        raise InputError("the route contains NaN or inf waypoints")
    dense = P.resample(route[:, :2], 0.5)
    inside = world.heightfield.contains(dense)
    if not np.all(inside):
        i = int(np.argmin(inside))
        s = P.cumulative_arc_length(dense)[i]
        e = world.heightfield.extent_xy_m
        raise InputError(
            f"the route leaves the world at ({dense[i, 0]:.1f}, {dense[i, 1]:.1f}) m, "
            f"{s:.1f} m along it; the terrain spans x {e[0]:.1f}..{e[2]:.1f}, "
            f"y {e[1]:.1f}..{e[3]:.1f} m: move the waypoints inside"
        )


def drive_route(
    world: World, route_xy_m: np.ndarray, bag_path: Path, config: DriveConfig | None = None
) -> DriveResult:
    """Drive ``route_xy_m`` (N, 2, map frame) in ``world`` and record a ROS 2 bag at ``bag_path``.

    The bag holds ``/ouster/points`` (PointCloud2 in ``os_sensor``), ``/ground_truth/odom``
    (Odometry map -> base_link), ``/warthog_velocity_controller/odom`` (the base's wheel
    odometry, Odometry odom -> base_link, 50 Hz, with ``config.wheel_odometry``), ``/tf`` (map
    -> base_link) and ``/tf_static`` (base_link -> os_sensor). It is written atomically: on
    error no bag is left behind.
    """
    from virtr.io.rosbag import BagWriter
    from virtr.sim.twin import TwinRobot

    cfg = config or DriveConfig()
    check_route_in_world(world, route_xy_m)
    if cfg.control_rate_hz <= 0:
        raise InputError("control_rate_hz must be > 0")
    follower = PurePursuit(route_xy_m, cfg.follower)
    lidar = cfg.lidar_preset if cfg.record_lidar else None
    robot = TwinRobot(
        world, lidar, lidar_every=cfg.lidar_every, seed=cfg.seed, wheel_odometry=cfg.wheel_odometry
    )
    robot.reset_on_route(follower.route_xy_m)
    T_base_lidar = robot.T_base_lidar
    dt = 1.0 / cfg.control_rate_hz
    max_t = cfg.max_duration_s or (follower.length_m / 0.3 + 60.0)
    max_d = cfg.max_distance_m if cfg.max_distance_m is not None else np.inf

    stamps: list[int] = []
    poses: list[np.ndarray] = []
    cmds: list[tuple[float, float]] = []
    contacts: list[int] = []
    points_per_scan: list[int] = []
    start = time.perf_counter()
    with BagWriter(bag_path, storage=cfg.storage) as bag:
        bag.write_tf(0, [("base_link", LIDAR_FRAME, T_base_lidar)], static=True)
        while True:
            T, stamp_ns = robot.T_map_base, robot.stamp_ns
            stamps.append(stamp_ns)
            poses.append(T)
            contacts.append(robot.sim.wheels_in_contact())
            v, w = follower.command(T[0, 3], T[1, 3], float(se3.yaw_of(T)))
            cmds.append((v, w))
            v_lin, w_yaw = robot.sim.body_twist
            bag.write_odometry(
                ODOM_TOPIC, stamp_ns, "map", "base_link", T, [v_lin, 0, 0, 0, 0, w_yaw]
            )
            bag.write_tf(stamp_ns, [("map", "base_link", T)])
            for w_odom in robot.wheel_odometry_samples():  # up to now
                bag.write_odometry(
                    WHEEL_ODOM_TOPIC,
                    w_odom.stamp_ns,
                    WHEEL_ODOM_FRAME,
                    "base_link",
                    w_odom.T_odom_base,
                    w_odom.twist_base,
                )
            if follower.done or robot.time_s >= max_t or follower.progress_m >= max_d:
                break
            for scan in robot.step(v, w, dt):
                bag.write_scan(SCAN_TOPIC, LIDAR_FRAME, scan)
                points_per_scan.append(scan.num_points)
    wall = time.perf_counter() - start
    return DriveResult(
        stamps_ns=np.array(stamps, dtype=np.int64),
        T_map_base=np.stack(poses),
        commands=np.array(cmds),
        wheels_in_contact=np.array(contacts),
        num_scans=len(points_per_scan),
        points_per_scan=np.array(points_per_scan, dtype=np.int64),
        completed=follower.done,
        wall_time_s=wall,
    )
