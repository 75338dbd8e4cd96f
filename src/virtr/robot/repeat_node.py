"""The live repeat: ``virtr repeat``'s estimator, tracker and supervisor on ROS 2 topics.

Per cloud the recipe is the twin loop's (:mod:`virtr.repeat.loop`), on the node's clock:

1. take the newest cloud (older ones not yet processed are dropped, never queued); drop it too
   when it is older than ``max_cloud_age_s``; its stamp, not its arrival, is its time;
2. feed the wheel odometry received so far, then the estimator (odometry + localization);
3. extrapolate the estimate from the cloud's stamp to now (+ ``actuation_delay_s``), track
   (MPC), supervise, and set the command the commander thread sends at the control rate;
4. log the row, publish the pose, /tf, the submap, the aligned scan and the status.

Between clouds the link is watched: no cloud for ``max_scan_gap_s``, or (sim time) no /clock
for ``clock_hold_s``, and the commander sends zero at once while the supervisor counts the
time as lost (it stops the run after its limit); /clock silent for ``clock_stop_s`` stops the
run. The run ends when the route is complete, the supervisor stops it, time runs out, on
Ctrl-C / SIGTERM or on any exception; in every case zero commands go out last and the run
folder is written with the reason.
"""

from __future__ import annotations

import os
import re
import signal
import threading
import time
from collections import Counter
from contextlib import ExitStack
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from virtr.control.supervisor import SafetySupervisor
from virtr.control.tracker import PathTracker
from virtr.core import se3
from virtr.core.config import config_to_dict
from virtr.core.errors import DataError
from virtr.io.ros2dds import messages as M
from virtr.io.ros2dds import qos
from virtr.io.ros2dds.clouds import pointcloud2_to_scan
from virtr.io.ros2dds.codec import decode
from virtr.io.ros2dds.names import resolve_topic
from virtr.localize.odometry_map import OdometryMap
from virtr.localize.pipeline import RepeatEstimator
from virtr.repeat.map_trust import estimator_for_map
from virtr.repeat.record import RunLog, reserve_run_id
from virtr.repeat.teachmap import open_teach_map
from virtr.robot.commander import Commander, CommanderSpec
from virtr.robot.config import CMD_TYPES, RobotRepeatConfig
from virtr.robot.inputs import CloudSlot, NodeClock, StaticTf, TruthTrack, WheelQueue
from virtr.robot.outputs import NodeOutputs
from virtr.robot.record import append_row, link_figures, save_live_run
from virtr.robot.recorder import BagRecorder, NoRecorder


@dataclass(frozen=True)
class RobotRepeatResult:
    """What a live repeat did (as :class:`virtr.repeat.loop.RepeatResult`)."""

    run_dir: Path
    run_id: str
    completed: bool
    stop_reason: str
    summary: dict


class _StopRequestedError(Exception):
    """Ctrl-C / SIGTERM."""


def run_robot_repeat(  # noqa: C901, PLR0915 (one recipe, read top to bottom)
    site_dir: str | os.PathLike[str],
    route: str,
    config: RobotRepeatConfig | None = None,
    run_id: str | None = None,
    node: Any = None,
    stop: threading.Event | None = None,
) -> RobotRepeatResult:
    """Repeat ``route`` on the robot behind the DDS topics (module recipe) and save the run.

    Raises:
        DataError: no teach map; no cloud or extrinsic within ``startup_timeout_s``.
    """
    from virtr.io.ros2dds.node import DdsNode

    cfg = config or RobotRepeatConfig()
    tp = cfg.topics
    site = Path(site_dir)
    stop = stop or threading.Event()
    with ExitStack() as stack:
        tmap = open_teach_map(site, route)
        stack.callback(tmap.close)
        if run_id is None:
            run_id = stack.enter_context(reserve_run_id(site, route, prefix="robot"))
        V = tmap.vertices
        est_cfg, mode, mode_reason = estimator_for_map(
            cfg.estimator, site, tmap.source, tmap.metadata, cfg.localization
        )
        if node is None:
            node = DdsNode(cfg.domain_id, tp.namespace, cfg.dds)
            stack.callback(node.close)
        clock = NodeClock(cfg.use_sim_time)
        slot, tfs, truth, wheel = CloudSlot(clock), StaticTf(), TruthTrack(), WheelQueue()
        if cfg.use_sim_time:
            node.subscribe("/clock", "rosgraph_msgs/msg/Clock", qos.SENSOR_DATA, clock.on_clock)
        node.subscribe("/tf_static", "tf2_msgs/msg/TFMessage", qos.TF_STATIC_LISTENER, tfs.on_tf)
        if tp.truth:
            node.subscribe(tp.truth, "nav_msgs/msg/Odometry", qos.TF, truth.on_truth)
        if tp.odom:
            node.subscribe(tp.odom, "nav_msgs/msg/Odometry", qos.DEFAULT, wheel.on_odom)
        outs = NodeOutputs(node, tp)
        rec = BagRecorder(cfg.record_bag) if cfg.record_bag else NoRecorder()
        stack.callback(rec.close)
        gap_since: list[float | None] = [None]

        def guard() -> str:  # the commander's check, every control period
            if cfg.use_sim_time and clock.stalled_s() > cfg.clock_hold_s:
                return f"no /clock for {clock.stalled_s():.2f} s"
            now, last = clock.now_ns(), slot.last_arrival_ns
            if now is None or last is None:
                return "no cloud yet"
            if (now - last) * 1e-9 > cfg.max_scan_gap_s:
                return f"no cloud for {(now - last) * 1e-9:.2f} s"
            return ""

        commander = Commander(
            CommanderSpec(
                cfg.domain_id,
                tp.namespace,
                cfg.dds,
                tp.cmd,
                tp.cmd_type == "twist-stamped",
                cfg.control_rate_hz,
                tp.base_frame,
                cfg.use_sim_time,
                cfg.max_scan_gap_s,
                cfg.clock_hold_s,
                realtime_priority=cfg.command_realtime_priority,
            )
        )
        commander.start()
        stack.callback(commander.close)
        old = {}

        def on_signal(signum: int, _frame: Any) -> None:
            commander.halt()
            stop.set()
            raise _StopRequestedError(signal.Signals(signum).name)

        if threading.current_thread() is threading.main_thread():
            for s in (signal.SIGINT, signal.SIGTERM):
                old[s] = signal.signal(s, on_signal)
            stack.callback(lambda: [signal.signal(s, h) for s, h in old.items()])

        def on_cloud(payload: Any, info: Any) -> None:
            slot.on_cloud(payload, info)
            commander.note_cloud(slot.last_arrival_ns)

        node.subscribe(
            tp.points, "sensor_msgs/msg/PointCloud2", qos.SENSOR_DATA, on_cloud, raw=True
        )
        outs.teach_path(clock.now_ns() or 0, np.zeros(len(V.ids), np.int64), V.T_map_vertex)

        estimator: RepeatEstimator | None = None
        tracker = PathTracker(
            np.column_stack(
                [V.T_map_vertex[:, 0, 3], V.T_map_vertex[:, 1, 3], se3.yaw_of(V.T_map_vertex)]
            ),
            cfg.mpc,
            cfg.speed,
            cfg.tracker,
        )
        sup_cfg = cfg.supervisor
        if tp.odom:  # dead reckoning on wheel odometry may last longer (as virtr repeat)
            wheel_s = cfg.estimator.chain.health.max_dead_reckoning_wheel_s
            sup_cfg = replace(
                sup_cfg, max_dead_reckoning_s=max(sup_cfg.max_dead_reckoning_s, wheel_s)
            )
        supervisor = SafetySupervisor(sup_cfg)
        length = float(V.arc_length_m[-1])
        max_t = cfg.max_duration_s or (length / 0.4 + 60.0)
        log, truth_stamps = RunLog(), []
        mapper = None if cfg.record_map_voxel_m is None else OdometryMap(cfg.record_map_voxel_m)
        rejected: Counter[str] = Counter()
        gaps: list[list[float]] = []
        latency_s: list[float] = []
        n_late = n_errors = 0
        t0_ns: int | None = None
        lat_err, solver_ok, last_reason = 0.0, True, ""
        completed, stop_reason = False, ""
        wall0 = time.perf_counter()
        startup_end = time.monotonic() + cfg.startup_timeout_s
        try:
            while not completed and not stop_reason:
                if stop.is_set():
                    raise _StopRequestedError("stop requested")
                commander.heartbeat()
                item = slot.take(0.05)
                now_ns = clock.now_ns()
                if cfg.use_sim_time and t0_ns is not None and clock.stalled_s() > cfg.clock_stop_s:
                    stop_reason = (
                        f"the simulation clock (/clock) stopped for {clock.stalled_s():.1f} s "
                        f"> {cfg.clock_stop_s} s: the simulator is gone"
                    )
                    break
                if t0_ns is not None and now_ns is not None:
                    now_s = (now_ns - t0_ns) * 1e-9
                    if now_s > max_t:
                        stop_reason = f"timeout after {max_t:.0f} s"
                        break
                    why = guard()
                    if why:  # the link is down: hold still, count it as lost
                        if gap_since[0] is None:
                            gap_since[0] = now_s
                            gaps.append([now_s, now_s])
                        gaps[-1][1] = now_s
                        decision = supervisor.update(now_s, "lost", lat_err, solver_ok)
                        if decision.stop:
                            commander.halt()
                            stop_reason = f"{decision.reason} ({why})"
                            break
                    else:
                        gap_since[0] = None
                if item is None:
                    if t0_ns is None and time.monotonic() > startup_end:
                        raise DataError(
                            f"no cloud on {tp.points} within {cfg.startup_timeout_s:.0f} s; check "
                            "the topic (--points-topic), the domain id and the network"
                        )
                    continue
                payload, info = item
                try:
                    msg = decode(payload, "sensor_msgs/msg/PointCloud2")
                    scan = pointcloud2_to_scan(msg)
                except DataError as exc:
                    n_errors += 1
                    last_reason = str(exc)
                    continue
                if estimator is None:  # the first cloud: its frame gives the extrinsic
                    T_base_lidar = tfs.wait_for(
                        tp.base_frame, msg.header.frame_id, startup_end, cfg.T_base_lidar
                    )
                    estimator = RepeatEstimator(V, tmap.submap, T_base_lidar, est_cfg)
                    estimator.start(0)
                    t0_ns = scan.stamp_ns
                now_ns = clock.now_ns() or scan.stamp_ns
                age_s = (now_ns - scan.stamp_ns) * 1e-9
                if age_s > cfg.max_cloud_age_s:
                    n_late += 1
                    if n_late >= 20 and len(log) == 0:
                        raise DataError(
                            f"the first {n_late} clouds were all {age_s:.1f} s old on arrival "
                            f"(more than {cfg.max_cloud_age_s} s): the clock that stamps them "
                            "and this computer's differ; sync them (chrony, PTP) or run virtr "
                            "on the robot's computer (or --use-sim-time with /clock)"
                        )
                    outs.status_json({"state": "dropped_late", "scan_stamp_ns": scan.stamp_ns})
                    continue
                rec.raw(
                    resolve_topic(tp.points, tp.namespace),
                    "sensor_msgs/msg/PointCloud2",
                    now_ns,
                    payload,
                )
                for stamp, T_wodom in wheel.drain():
                    estimator.add_wheel_odometry(stamp, T_wodom)
                out = estimator.process(scan)
                est = out.chain
                if mapper is not None and out.points_base_m is not None:
                    mapper.add(out.points_base_m, out.T_odom_base)
                if not est.accepted:
                    last_reason = (
                        est.reason if out.odometry_ok else f"odometry: {out.odometry_reason}"
                    )
                    rejected[re.sub(r"[-+]?\d[\d.e+-]*", "#", last_reason)[:120]] += 1
                now_ns = clock.now_ns() or now_ns
                now_s = (now_ns - t0_ns) * 1e-9
                lag_s = min(
                    max((now_ns - scan.stamp_ns) * 1e-9 + cfg.actuation_delay_s, 0.0), cfg.max_lag_s
                )
                T_now = est.T_map_base @ se3.exp(out.twist_base * lag_s)
                cmd = tracker.update(np.array([T_now[0, 3], T_now[1, 3], se3.yaw_of(T_now)]))
                state = est.state if out.odometry_ok else "lost"
                decision = supervisor.update(now_s, state, cmd.lateral_error_m, cmd.ok)
                v, w = supervisor.filter((cmd.v_mps, cmd.omega_radps))
                if decision.stop or cmd.done:
                    commander.halt()
                v, w = commander.set(v, w)
                sent = (
                    M.twist_stamped(now_ns, tp.base_frame, v, w)
                    if tp.cmd_type == "twist-stamped"
                    else M.twist(v, w)
                )
                rec.message(
                    resolve_topic(tp.cmd, tp.namespace), CMD_TYPES[tp.cmd_type], now_ns, sent
                )
                rec.message(
                    resolve_topic(tp.pose, tp.namespace),
                    "nav_msgs/msg/Odometry",
                    now_ns,
                    M.odometry(scan.stamp_ns, tp.map_frame, tp.base_frame, est.T_map_base),
                )
                latency_s.append(
                    (time.time_ns() - info.source_timestamp_ns) * 1e-9
                )  # publish -> done
                lat_err, solver_ok = cmd.lateral_error_m, cmd.ok
                append_row(log, scan.stamp_ns - t0_ns, out, cmd, (v, w))
                truth_stamps.append(scan.stamp_ns)
                if decision.stop:
                    stop_reason = decision.reason
                completed = bool(cmd.done)
                run_state = "completed" if completed else ("stopped" if stop_reason else "running")
                outs.status_json(
                    {
                        "run_state": run_state,
                        "state": est.state,
                        "scan_stamp_ns": scan.stamp_ns,
                        "cmd": [v, w],
                        "trunk_vertex": est.trunk_id,
                        "lateral_error_m": cmd.lateral_error_m,
                        "distance_left_m": max(tracker.length_m - cmd.arc_length_m, 0.0),
                        "last_refusal": last_reason,
                        "stop_reason": stop_reason,
                    }
                )
                outs.estimate(
                    scan.stamp_ns, est.T_map_base, out.twist_base, est.sigma_lateral_m, wheel.latest
                )
                sub_id = int(V.submap_ids[est.trunk_index])
                outs.submap_in_use(scan.stamp_ns, sub_id, tmap.submap(sub_id))
                outs.aligned_scan(scan, est.T_map_base @ T_base_lidar, cfg.aligned_scan_every)
        except _StopRequestedError as exc:
            stop_reason = f"interrupted ({exc})"
        except BaseException as exc:  # any failure: zero first, then the reason in the summary
            commander.halt()
            if len(log) == 0:
                raise
            stop_reason = f"exception: {type(exc).__name__}: {exc}"
        finally:
            commander.halt()
            slot.closed = True
        wall = time.perf_counter() - wall0
        if len(log) == 0:
            raise DataError(f"the live repeat processed no cloud ({stop_reason or 'no reason'})")
        outs.status_json(
            {"run_state": "completed" if completed else "stopped", "stop_reason": stop_reason}
        )
        commander.close()  # zeros, acks; then its figures are in
        rec.close()
        link_extra = {
            "command_process_realtime": bool(commander.stats.get("realtime", False)),
            "command_holds": commander.stats.get("holds", {}),
        }
        outs.status.wait_for_acks(1.0)  # the twin (lockstep) ends on this status
        time.sleep(0.2)  # let the truth of the last clouds arrive
        truth_rows = [truth.at(s) for s in truth_stamps]
        summary = {
            "site": site.name,
            "map_source": tmap.source,
            "source": "dds",
            "completed": completed,
            "stop_reason": stop_reason,
            "route_length_m": length,
            "lidar_gaps_s": [[round(a, 2), round(b, 2)] for a, b in gaps],
            "localization": {"mode": mode, "reason": mode_reason},
            "localization_rejected": dict(rejected.most_common()),
            "bag": {"path": cfg.record_bag, "messages": dict(rec.counts), "dropped": rec.dropped}
            if cfg.record_bag
            else None,
            "link": link_figures(
                slot.received,
                len(log),
                slot.replaced,
                n_late,
                n_errors,
                latency_s,
                commander.period_jitter_s(),
                slot.transport_s,
            )
            | link_extra,
        }
        run_dir, summary = save_live_run(
            site,
            route,
            run_id,
            tmap,
            log,
            truth_rows,
            config_to_dict(replace(cfg, estimator=est_cfg)),
            summary,
            wall,
            cfg.append_to_graph,
            cfg.repeat_vertex_spacing_m,
            metric_map_odom_m=None if mapper is None else mapper.points_map_m(),
        )
        return RobotRepeatResult(run_dir, run_id, completed, stop_reason, summary)
