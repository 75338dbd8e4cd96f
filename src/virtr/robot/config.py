"""Configuration of the live repeat node: topics, link timing and the repeat's stages."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from virtr.control.mpc import MpcConfig
from virtr.control.speed import SpeedConfig
from virtr.control.supervisor import SupervisorConfig
from virtr.control.tracker import TrackerConfig
from virtr.core.errors import ConfigError, InputError
from virtr.io.ros2dds.config import DdsConfig
from virtr.io.ros2dds.names import resolve_topic
from virtr.localize.pipeline import EstimatorConfig
from virtr.repeat.map_trust import MODES

CMD_TYPES = {"twist": "geometry_msgs/msg/Twist", "twist-stamped": "geometry_msgs/msg/TwistStamped"}
"""``--cmd-type`` -> message type of the command topic."""
TF_MODES = ("map-base", "map-odom", "off")
"""What the node puts on /tf: map -> base_link, map -> odom (needs wheel odometry), nothing."""


@dataclass(frozen=True)
class RobotTopics:
    """Topics and frames of the robot (relative names get the namespace)."""

    namespace: str = "/"
    """ROS namespace of the robot (Clearpath: e.g. /w200_0000)."""
    points: str = "/ouster/points"
    """LiDAR clouds (sensor_msgs/PointCloud2; the Ouster driver's default topic)."""
    odom: str | None = None
    """Wheel odometry (nav_msgs/Odometry odom -> base_link), or None: not used."""
    cmd: str = "cmd_vel"
    """Where the velocity commands go."""
    cmd_type: str = "twist-stamped"
    """``twist-stamped`` (geometry_msgs/TwistStamped: a Warthog on Jazzy) or ``twist``."""
    base_frame: str = "base_link"
    """The robot's base frame (the pose estimated and commanded)."""
    map_frame: str = "map"
    """Frame of the teach map on /tf and in the published poses."""
    odom_frame: str = "odom"
    """Frame of the wheel odometry (parent of base_link on the robot's own /tf)."""
    tf_mode: str = "map-base"
    """:data:`TF_MODES`; on a robot whose base_link already has a parent use ``map-odom``."""
    truth: str | None = "/ground_truth/odom"
    """The twin's true pose (logged for evaluation only; absent on a robot), or None."""
    status: str = "/virtr/status"
    """The node's status (std_msgs/String, JSON)."""
    pose: str = "/virtr/odom"
    """The estimated pose (nav_msgs/Odometry map -> base_link)."""
    path: str = "/virtr/teach_path"
    """The teach path (nav_msgs/Path, transient local)."""
    submap: str = "/virtr/submap"
    """The submap in use (PointCloud2, map frame)."""
    aligned_scan: str = "/virtr/aligned_scan"
    """The scan placed by the estimate (PointCloud2, map frame, thinned)."""

    def __post_init__(self) -> None:
        if self.cmd_type not in CMD_TYPES:
            raise ConfigError(f"cmd_type must be one of {sorted(CMD_TYPES)}, got {self.cmd_type!r}")
        if self.tf_mode not in TF_MODES:
            raise ConfigError(f"tf_mode must be one of {TF_MODES}, got {self.tf_mode!r}")
        if self.tf_mode == "map-odom" and self.odom is None:
            raise ConfigError("tf_mode 'map-odom' needs the wheel odometry: give --odom-topic")
        for name in (
            "points",
            "odom",
            "cmd",
            "truth",
            "status",
            "pose",
            "path",
            "submap",
            "aligned_scan",
        ):
            topic = getattr(self, name)
            if topic is not None:  # malformed names fail here, not in the command process
                try:
                    resolve_topic(topic, self.namespace)
                except InputError as exc:
                    raise ConfigError(f"RobotTopics.{name}: {exc}") from None


@dataclass(frozen=True)
class RobotRepeatConfig:
    """One live repeat of a route."""

    topics: RobotTopics = field(default_factory=RobotTopics)
    """Topics and frames."""
    domain_id: int = 0
    """DDS domain (ROS_DOMAIN_ID)."""
    dds: DdsConfig | None = None
    """Cyclone DDS settings (None: DdsConfig(), or the user's CYCLONEDDS_URI when set)."""
    use_sim_time: bool = False
    """Take the time from /clock (the twin) instead of the wall clock (a robot)."""
    control_rate_hz: float = 20.0
    """Rate at which the command is published, Hz."""
    command_realtime_priority: int | None = None
    """Run the command process with this SCHED_FIFO priority (1-99; needs root or
    CAP_SYS_NICE, else it runs normally and the summary says so); None: normal priority."""
    max_scan_gap_s: float = 0.3
    """No cloud for this long (node clock): zero command, localization counted as lost (the
    supervisor stops the run once lost longer than its limit), s."""
    max_cloud_age_s: float = 0.5
    """A cloud older than this (stamp to now) is dropped, not processed late, s."""
    clock_hold_s: float = 0.25
    """Sim time: /clock silent this long (wall s): zero command (the simulator stalled)."""
    clock_stop_s: float = 1.0
    """Sim time: /clock silent this long (wall s): the run stops (the simulator is gone)."""
    actuation_delay_s: float = 0.0
    """Extra extrapolation of the estimate beyond 'now': from publishing a command to the
    moment it acts, s (0: a base that obeys at once; the lockstep twin: its latency)."""
    max_lag_s: float = 0.4
    """The estimate is extrapolated at most this far past the cloud's stamp, s."""
    startup_timeout_s: float = 60.0
    """Wait this long (wall s) for the first cloud and the LiDAR extrinsic before giving up."""
    T_base_lidar: tuple[float, ...] | None = None
    """The LiDAR's mounting as 16 numbers (row-major 4x4, base_frame <- cloud frame); None:
    from /tf_static."""
    max_duration_s: float | None = None
    """Give up after this long (node clock) since the first cloud (None: route length /
    0.4 m/s + 60 s), s."""
    append_to_graph: bool = True
    """Add the run's repeat vertices and edges to the route's pose graph."""
    repeat_vertex_spacing_m: float = 0.3
    """Spacing of repeat vertices along the estimated path, metres."""
    record_bag: str | None = None
    """Record what the node received and sent into this ROS 2 bag folder (MCAP; must not
    exist), or None."""
    record_map_voxel_m: float | None = None
    """Save the scans' points in the odometry frame on a voxel grid of this size (metres) as
    the run's ``metric_map.ply``, the first pass ``virtr correct`` fits (as ``virtr repeat
    --record-map``); None: none."""
    aligned_scan_every: int = 8
    """Publish every Nth point of the aligned scan (0: do not publish it)."""
    localization: str = "auto"
    """How localization treats the teach map, as ``virtr repeat`` (:mod:`virtr.repeat.map_trust`):
    ``auto`` (per map), ``deformable``, ``metric`` or ``rigid``."""
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    """Odometry and localization (its chain deformable; ``localization`` sets it up per map)."""
    mpc: MpcConfig = field(default_factory=MpcConfig)
    """The MPC path tracker."""
    speed: SpeedConfig = field(default_factory=SpeedConfig)
    """The speed schedule."""
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    """Path progress and completion."""
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)
    """The safety supervisor."""

    def __post_init__(self) -> None:
        if self.localization not in MODES:
            raise ConfigError(
                f"localization {self.localization!r} unknown; use one of {', '.join(MODES)}"
            )
        for f in ("control_rate_hz", "max_scan_gap_s", "max_cloud_age_s", "clock_hold_s"):
            if not getattr(self, f) > 0:
                raise ConfigError(f"RobotRepeatConfig.{f} must be > 0, got {getattr(self, f)}")
        if self.record_map_voxel_m is not None and not 0.01 <= self.record_map_voxel_m <= 2.0:
            raise ConfigError(
                f"record_map_voxel_m must be in [0.01, 2] m or None, got {self.record_map_voxel_m}"
            )
        if self.clock_stop_s < self.clock_hold_s:
            raise ConfigError("RobotRepeatConfig.clock_stop_s must be >= clock_hold_s")
        if not 0.0 <= self.actuation_delay_s <= 1.0:
            raise ConfigError(
                f"actuation_delay_s must be in [0, 1] s, got {self.actuation_delay_s}"
            )
        if self.T_base_lidar is not None:
            T = np.asarray(self.T_base_lidar, dtype=np.float64)
            if T.shape != (16,) or not np.allclose(T[12:], [0, 0, 0, 1]):
                raise ConfigError("T_base_lidar must be 16 numbers of a 4x4 pose, last row 0 0 0 1")
