"""The live repeat over DDS against the twin served as a ROS 2 robot, two processes on loopback.

The site is the smallest that localizes: a coarse parking world and a 9 m LT&R teach with
the lighter OS1-64 (512 columns); the twin runs at top speed in lockstep (``virtr sim serve
--top-speed --lockstep``), the node on sim time in this process.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from virtr.core import path as P
from virtr.io.ros2dds import qos
from virtr.io.ros2dds.config import DdsConfig
from virtr.io.ros2dds.messages import stamp_ns_of, twist_of
from virtr.io.ros2dds.node import DdsNode
from virtr.robot.config import RobotRepeatConfig
from virtr.robot.repeat_node import run_robot_repeat

LIDAR = "os1-64-512"
ROUTE_M = 9.0


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    from virtr.teach.lidar_teach import LidarTeachConfig, teach_route_lidar
    from virtr.world import WorldConfig, build_world, save_world

    site = tmp_path_factory.mktemp("robot") / "site"
    cfg = WorldConfig(ground_spacing_m=2.0, heightfield_resolution_m=0.25, facade_cell_m=2.0)
    world = build_world("parking", 0, cfg)
    save_world(world, site)
    dense = P.resample(world.default_route_xy_m, 0.5)
    wp = dense[P.cumulative_arc_length(dense) <= ROUTE_M]
    teach_route_lidar(site, "short", wp, LidarTeachConfig(lidar_preset=LIDAR))
    return site


def _serve(site: Path, domain_id: int, *extra: str, realtime: bool = False) -> subprocess.Popen:
    argv = [sys.executable, "-m", "virtr.cli.main", "sim", "serve", "--site", str(site)]
    argv += ["--route", "short", "--lidar", LIDAR, "--loopback"]
    argv += [] if realtime else ["--top-speed"]
    argv += ["--domain-id", str(domain_id), "--no-wheel-odometry", *extra]
    return subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _config(domain_id: int, **kw) -> RobotRepeatConfig:
    return RobotRepeatConfig(
        domain_id=domain_id,
        dds=DdsConfig(loopback_only=True),
        use_sim_time=True,
        actuation_delay_s=0.1,  # the lockstep twin's compute latency: as `virtr repeat`
        startup_timeout_s=60.0,
        **kw,
    )


class _CmdListener:
    """Every command on cmd_vel: (wall monotonic s, sim stamp s, v, omega)."""

    def __init__(self, domain_id: int) -> None:
        self.rows: list[tuple[float, float, float, float]] = []
        self.node = DdsNode(domain_id, config=DdsConfig(loopback_only=True))
        self.node.subscribe("cmd_vel", "geometry_msgs/msg/TwistStamped", qos.DEFAULT, self._on)

    def _on(self, msg, info) -> None:
        v, w = twist_of(msg)
        self.rows.append((info.received_monotonic_s, stamp_ns_of(msg.header) * 1e-9, v, w))

    def array(self) -> np.ndarray:
        return np.array(self.rows, dtype=np.float64).reshape(-1, 4)


def test_live_repeat_over_dds_completes_and_writes_a_run(site, domain_id, tmp_path) -> None:
    twin = _serve(site, domain_id, "--lockstep")
    bag = tmp_path / "live"
    try:
        cfg = _config(domain_id, record_bag=str(bag), record_map_voxel_m=0.2)
        res = run_robot_repeat(site, "short", cfg, run_id="dds-e2e")
    finally:
        out, _ = twin.communicate(timeout=60)
    assert twin.returncode == 0, out
    assert "ended: node completed" in out
    s = res.summary
    assert res.completed, s["stop_reason"]
    assert s["true_lateral_rmse_m"] < 0.05  # the in-process repeat of this route: ~0.5 cm
    assert s["localized_fraction"] > 0.95
    link = s["link"]
    assert link["clouds_used"] == s["num_scans"] >= 0.9 * ROUTE_M / 0.1 / 1.0
    assert link["clouds_dropped_late"] == 0 and link["cloud_decode_errors"] == 0
    with np.load(res.run_dir / "log.npz") as z:
        assert z["T_world_base_true"].shape == (s["num_scans"], 4, 4)
        assert np.all(np.diff(z["stamp_ns"]) > 0)  # the clouds' stamps, in order
        T_odom = z["T_odom_base_est"]
    # the first pass `virtr correct` needs: the scans in the odometry frame, which the
    # odometry's own poses carry along the route
    from virtr.io.ply import read_cloud_ply

    metric, _, _ = read_cloud_ply(res.run_dir / "metric_map.ply")
    assert len(metric) > 10_000
    travelled = np.linalg.norm(T_odom[-1, :2, 3] - T_odom[0, :2, 3])
    assert travelled > 0.7 * ROUTE_M
    saved = json.loads((res.run_dir / "summary.json").read_text())
    assert saved["source"] == "dds" and saved["completed"]
    from virtr.graph.store import GraphStore

    with GraphStore.open(site / "routes" / "short" / "graph.sqlite") as g:
        assert "dds-e2e" in [r["run_id"] for r in g.runs()]
    from virtr.io.rosbag import read_bag_topics, read_scans

    topics = read_bag_topics(bag)  # what it received and sent, for replay and evaluate
    n = s["num_scans"]
    assert topics["/ouster/points"] == ("sensor_msgs/msg/PointCloud2", n)
    assert topics["/cmd_vel"] == ("geometry_msgs/msg/TwistStamped", n)
    assert topics["/virtr/odom"] == ("nav_msgs/msg/Odometry", n)
    assert s["bag"]["dropped"] == 0
    assert len(read_scans(bag, "/ouster/points")[0][1]["x"]) > 1000


def _node_thread(site: Path, cfg: RobotRepeatConfig, run_id: str) -> tuple[threading.Thread, dict]:
    box: dict = {}

    def run() -> None:
        try:
            box["res"] = run_robot_repeat(site, "short", cfg, run_id=run_id)
        except BaseException as exc:  # the test reports it
            box["exc"] = exc

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t, box


def test_killing_the_twin_mid_route_zeroes_the_commands_within_half_a_second(
    site, domain_id
) -> None:
    cmds = _CmdListener(domain_id)
    twin = _serve(site, domain_id, "--lockstep")
    node, box = _node_thread(site, _config(domain_id, append_to_graph=False), "dds-kill")
    try:
        end = time.monotonic() + 90
        while time.monotonic() < end:  # until the robot drives at cruise, 3 s into the route
            a = cmds.array()
            if len(a) and a[-1, 1] > 3.0 and a[-1, 2] > 0.3:
                break
            time.sleep(0.05)
        t_kill = time.monotonic()
        twin.kill()
        twin.wait(timeout=10)
        node.join(timeout=30)
    finally:
        twin.kill()
        cmds.node.close()
    assert "exc" not in box, box.get("exc")
    res = box["res"]
    a = cmds.array()
    assert np.any(a[a[:, 0] < t_kill, 2] > 0.3), "the robot was driving before the kill"
    late = a[a[:, 0] > t_kill + 0.5]
    assert len(late) >= 3 and np.all(late[:, 2:] == 0.0), late[:5]  # zeros from 0.5 s on
    first_zero = a[(a[:, 0] > t_kill) & (a[:, 2] == 0.0), 0].min()
    assert first_zero - t_kill < 0.5
    assert not res.completed and "/clock" in res.stop_reason
    assert (
        "simulator is gone" in json.loads((res.run_dir / "summary.json").read_text())["stop_reason"]
    )


def test_two_seconds_without_clouds_stop_the_robot(site, domain_id) -> None:
    cmds = _CmdListener(domain_id)
    twin = _serve(site, domain_id, "--lockstep", "--silence", "3.0", "2.0")
    try:
        res = run_robot_repeat(
            site, "short", _config(domain_id, append_to_graph=False), run_id="dds-silent"
        )
        out, _ = twin.communicate(timeout=60)
    finally:
        twin.kill()
        cmds.node.close()
    silenced = int(re.search(r"\((\d+) silenced\)", out).group(1))
    assert silenced >= 10, out  # >= 1 s of clouds withheld before the node gave up
    a = cmds.array()
    assert np.any((a[:, 1] < 3.0) & (a[:, 2] > 0.3)), "driving before the silence"
    after = a[a[:, 1] > 3.0 + 0.3 + 0.15]  # max_scan_gap + a control period after it began
    assert len(after) > 0 and np.all(after[:, 2:] == 0.0)
    assert not res.completed
    assert "lost" in res.stop_reason and "no cloud" in res.stop_reason
    assert res.summary["lidar_gaps_s"], "the gap is logged"


@pytest.mark.slow
def test_live_lidar_teach_while_a_joystick_drives_the_twin(site, domain_id) -> None:
    from virtr.graph.store import GraphStore
    from virtr.io.ros2dds.messages import pose_to_matrix, twist_stamped
    from virtr.robot.config import RobotTopics
    from virtr.robot.teach_node import RobotTeachConfig, run_robot_teach

    twin = _serve(site, domain_id, "--max-duration", "10", "--keep-running", realtime=True)
    joy = DdsNode(domain_id, config=DdsConfig(loopback_only=True))
    truth: list[np.ndarray] = []
    joy.subscribe(
        "/ground_truth/odom",
        "nav_msgs/msg/Odometry",
        qos.TF,
        lambda m, _i: truth.append(pose_to_matrix(m.pose.pose)),
    )
    pub = joy.publisher("cmd_vel", "geometry_msgs/msg/TwistStamped", qos.DEFAULT)
    cfg = RobotTeachConfig(
        topics=RobotTopics(),
        domain_id=domain_id,
        dds=DdsConfig(loopback_only=True),
        end_after_silence_s=2.0,
    )
    box: dict = {}

    def teach() -> None:
        try:
            box["fig"] = run_robot_teach(site, "live", cfg)
        except BaseException as exc:
            box["exc"] = exc

    t = threading.Thread(target=teach, daemon=True)
    t.start()
    try:
        end = time.monotonic() + 60
        while time.monotonic() < end and twin.poll() is None:  # the operator's joystick
            pub.publish(twist_stamped(0, "base_link", 0.8, 0.0))
            time.sleep(0.05)
        t.join(timeout=120)
    finally:
        twin.kill()
        joy.close()
    assert "exc" not in box, box.get("exc")
    fig = box["fig"]
    true_m = P.arc_length(np.stack(truth)[:, :2, 3])
    assert true_m > 2.0
    assert fig["length_m"] == pytest.approx(true_m, abs=0.3)
    with GraphStore.open(site / "routes" / "live" / "graph.sqlite") as g:
        assert g.metadata["map_source"] == "lidar" and len(g.vertices("teach")) > true_m / 0.3 * 0.7
