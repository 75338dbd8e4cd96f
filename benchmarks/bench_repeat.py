"""Per-scan cost of the repeat estimator on twin OS1-128 scans, with KISS-ICP as the peer.

Recipe: build a world; drive a stretch of its default route twice in the twin (teach day, then
a repeat day with moved cars and pedestrians), casting OS1-128 1024 x 10 Hz scans; build an LT&R
teach map from the teach pass's odometry; then time, per repeat scan, preprocessing + odometry
+ localization (virtr's RepeatEstimator), and run KISS-ICP's odometry on the same repeat scans
in the same process. Prints latency percentiles and the drift of both odometries against the
truth (final translation error / distance, and the RMS of 1 m relative errors).

    python benchmarks/bench_repeat.py [--preset parking] [--metres 40] [--lidar os1-128]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from virtr.core import path as P
from virtr.core import se3
from virtr.core.types import TeachPath


def drive(world, route_xy, metres: float, lidar: str, seed: int):
    """Scans and the true T_map_base at each scan's end along the first ``metres`` of a route."""
    from virtr.sim.follower import FollowerConfig, PurePursuit
    from virtr.sim.twin import TwinRobot

    dense = P.resample(route_xy, 0.5)
    wp = dense[P.cumulative_arc_length(dense) <= metres]
    robot = TwinRobot(world, lidar, seed=seed)
    robot.reset_on_route(wp)
    follower = PurePursuit(wp, FollowerConfig())
    scans, truth = [], []
    while not follower.done and robot.time_s < metres / 0.3 + 30:
        T = robot.T_map_base
        v, w = follower.command(T[0, 3], T[1, 3], float(se3.yaw_of(T)))
        for s in robot.step(v, w, 0.05):
            scans.append(s)
            truth.append(robot.true_pose_at(s.stamp_ns))
    return scans, np.stack(truth), robot.T_base_lidar


def drift(T_est: np.ndarray, T_true: np.ndarray) -> tuple[float, float]:
    """(final error / distance in %, RMS of the translation error over 1 m segments in cm)."""
    A = se3.inverse(T_true[0]) @ T_true
    B = se3.inverse(T_est[0]) @ T_est
    dist = P.cumulative_arc_length(A[:, :2, 3])
    final = np.linalg.norm(A[-1, :3, 3] - B[-1, :3, 3]) / max(dist[-1], 1e-9) * 100
    errs = []
    for i in range(len(A)):
        j = int(np.searchsorted(dist, dist[i] + 1.0))
        if j >= len(A):
            break
        dA, dB = se3.relative(A[i], A[j]), se3.relative(B[i], B[j])
        errs.append(np.linalg.norm(se3.relative(dA, dB)[:3, 3]))
    return float(final), float(np.sqrt(np.mean(np.square(errs))) * 100) if errs else float("nan")


def kiss_icp(scans, period_s: float) -> tuple[np.ndarray, np.ndarray]:
    """KISS-ICP poses (lidar frame) and per-scan seconds on the same scans."""
    from kiss_icp.config import KISSConfig
    from kiss_icp.kiss_icp import KissICP

    cfg = KISSConfig()
    cfg.data.max_range = 40.0
    cfg.data.min_range = 1.0
    cfg.mapping.voxel_size = 40.0 / 100.0
    cfg.registration.max_num_threads = 2
    odo = KissICP(cfg)
    poses, times = [], []
    for s in scans:
        pts = np.asarray(s.points_lidar_m, dtype=np.float64)
        ts = np.asarray(s.time_offset_s, dtype=np.float64) / period_s
        t0 = time.perf_counter()
        odo.register_frame(pts, ts)
        times.append(time.perf_counter() - t0)
        poses.append(odo.last_pose.copy())
    return np.stack(poses), np.array(times)


def pct(a: np.ndarray) -> str:
    a = np.asarray(a) * 1e3
    return (
        f"median {np.median(a):6.1f} ms  p90 {np.percentile(a, 90):6.1f}  p99 "
        f"{np.percentile(a, 99):6.1f}  max {a.max():6.1f}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--preset", default="parking")
    ap.add_argument("--metres", type=float, default=40.0)
    ap.add_argument("--lidar", default="os1-128")
    ap.add_argument("--no-peer", action="store_true", help="skip KISS-ICP")
    args = ap.parse_args()

    from virtr.graph.association import build_teach_map
    from virtr.graph.config import AssociationConfig
    from virtr.graph.store import GraphStore
    from virtr.localize.chain import TeachVertices
    from virtr.localize.odometry import LidarOdometry, OdometryConfig
    from virtr.localize.odometry_map import OdometryMap
    from virtr.localize.pipeline import RepeatEstimator
    from virtr.world import RepeatDayConfig, apply_repeat_day, build_world

    world = build_world(args.preset, 0)
    route = world.default_route_xy_m
    t0 = time.perf_counter()
    teach_scans, teach_true, T_bl = drive(world, route, args.metres, args.lidar, seed=0)
    day = apply_repeat_day(world, RepeatDayConfig(cars_moved_fraction=0.2, pedestrians=3), 1)
    rep_scans, rep_true, _ = drive(day, route, args.metres, args.lidar, seed=1)
    n_pts = np.array([s.num_points for s in rep_scans])
    print(
        f"{args.preset}: {len(teach_scans)} teach + {len(rep_scans)} repeat scans of "
        f"{args.lidar} ({np.median(n_pts):.0f} points median) in {time.perf_counter() - t0:.0f} s"
    )

    # LT&R teach map from the teach pass's odometry (anchored at the true start pose)
    odo = LidarOdometry(OdometryConfig(), T_bl)
    mapper = OdometryMap(0.1)
    T_teach = []
    for s in teach_scans:
        r = odo.register_scan(s.points_lidar_m, s.stamp_ns, s.time_offset_s)
        T = teach_true[0] @ r.T_odom_base
        T_teach.append(T)
        mapper.add(r.cloud.points_m, T)
    with tempfile.TemporaryDirectory() as tmp:
        db = Path(tmp) / "graph.sqlite"
        path = TeachPath(np.array([s.stamp_ns for s in teach_scans]), np.stack(T_teach))
        build_teach_map(path, mapper.points_map_m(), db, AssociationConfig(voxel_size_m=0.3))
        with GraphStore.open(db) as g:
            V = TeachVertices.from_vertices(g.vertices("teach"))
            est = RepeatEstimator(V, g.submap, T_bl)
            est.start(0, se3.relative(V.T_map_vertex[0], rep_true[0]))
            outs = [est.process(s) for s in rep_scans]
    total = np.array([o.total_s for o in outs])
    odo_s = np.array([o.odometry_s for o in outs])
    loc_s = np.array([o.chain.localize_s for o in outs])
    T_loc = np.stack([o.chain.T_map_base for o in outs])
    err = np.linalg.norm(T_loc[:, :2, 3] - rep_true[:, :2, 3], axis=1)
    acc = np.mean([o.chain.accepted for o in outs])
    T_odo = np.stack([o.T_odom_base for o in outs])
    print("virtr per scan (this 2-core machine):")
    print(f"  preprocess + odometry : {pct(odo_s)}")
    print(f"  localization          : {pct(loc_s)}")
    print(f"  total                 : {pct(total)}   (bar: median <= 25, p99 <= 100 ms)")
    print(
        f"  localization accepted {acc * 100:.0f} %, xy error vs truth: median "
        f"{np.median(err) * 100:.1f} cm, p95 {np.percentile(err, 95) * 100:.1f} cm"
    )
    if args.no_peer:
        return
    period = 0.1
    T_kiss, t_kiss = kiss_icp(rep_scans, period)
    d_v = drift(T_odo, rep_true)
    d_k = drift(T_kiss @ se3.inverse(T_bl), rep_true)
    print(f"KISS-ICP odometry       : {pct(t_kiss)}")
    print(
        f"odometry time ratio virtr / KISS-ICP (median): {np.median(odo_s) / np.median(t_kiss):.2f}"
    )
    print(
        f"odometry drift: virtr {d_v[0]:.2f} % final, {d_v[1]:.1f} cm RMS per 1 m; "
        f"KISS-ICP {d_k[0]:.2f} % final, {d_k[1]:.1f} cm RMS per 1 m"
    )


if __name__ == "__main__":
    main()
