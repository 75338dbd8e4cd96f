"""Benchmark of the per-scan estimator cost: preprocessing, odometry, one localization.

Per scan, the robot runs :class:`~virtr.localize.odometry.LidarOdometry` (validate, predict,
deskew + preprocess, register to the local map, update the map) and then registers the same
preprocessed cloud to a teach submap (built once, as on a robot). This prints the median and
p99 of each stage in milliseconds, on:

- ``balm``: the 40 real scans of ../shared/data/lidar/balm_realworld (spinning LiDAR, ~85 k
  returns, 2 Hz, no per-point times); the submap is their reference-posed union at 0.9 m;
- ``synthetic``: OS1-128-like sweeps (128 x 1024, ~98 k returns, moving at 1 m/s and
  0.2 rad/s, so deskew runs) of an analytic scene, a Warthog extrinsic, 10 Hz; the submap is
  the union of sweeps along the path at 0.9 m.

The budget is a median <= 25 ms for preprocessing + odometry + localization per OS1-128 scan
on this 2-core machine. Times inflate when other processes share the CPUs (the load average
is printed); compare runs on a quiet machine.

Run: ``python benchmarks/bench_odometry.py [--threads 1 2] [--scans 20] [--only balm|synthetic]``
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "localize"))

STAGES = ("preprocess", "register", "map_update", "odometry", "localize", "total")


def make_configs(threads: int, scan_period_s: float, balm: bool):
    """Odometry and localization configs (defaults, with the thread count; BALM: its rate and
    a coarse first ICP stage for its hand-held 2 Hz swings, and no robot body box)."""
    from virtr.localize.odometry import OdometryConfig
    from virtr.localize.preprocess import PreprocessConfig
    from virtr.localize.registration import LTR_STAGES, IcpStage, RegistrationConfig
    from virtr.localize.voxel_map import VoxelMapConfig

    body = {"body_min_base_m": None, "body_max_base_m": None} if balm else {}
    pre = PreprocessConfig(estimate_normals=False, num_threads=threads, **body)
    stages = ((IcpStage(10, 3.0, 3.0, 2.0),) if balm else ()) + LTR_STAGES
    reg = RegistrationConfig(stages=stages, num_threads=threads)
    odo = OdometryConfig(
        preprocess=pre,
        registration=reg,
        map=VoxelMapConfig(num_threads=threads),
        scan_period_s=scan_period_s,
    )
    return odo, RegistrationConfig(num_threads=threads)


def time_pipeline(scans, stamps_ns, times, T_base_lidar, target, T_map_odom, odo_cfg, loc_cfg):
    """Run odometry + localization over the scans; (S, len(STAGES)) seconds, ok flags and
    (S, 2) ICP iterations. The localization prior is the last localized pose moved by the
    odometry increment, as the localization chain does."""
    from virtr.core import se3
    from virtr.localize.odometry import LidarOdometry
    from virtr.localize.registration import register

    odo = LidarOdometry(odo_cfg, T_base_lidar)
    rows, oks, iters = [], [], []
    T_map_base = T_odom_prev = None
    for pts, stamp, tt in zip(scans, stamps_ns, times, strict=True):
        t0 = time.perf_counter()
        out = odo.register_scan(pts, int(stamp), tt)
        t1 = time.perf_counter()
        loc = None
        if out.cloud is not None:
            if T_map_base is None:
                prior = T_map_odom @ out.T_odom_base
            else:
                prior = T_map_base @ se3.relative(T_odom_prev, out.T_odom_base)
            loc = register(out.cloud, target, prior, loc_cfg)
            T_map_base, T_odom_prev = loc.T_target_source, out.T_odom_base
        t2 = time.perf_counter()
        iters.append([out.registration.iterations if out.registration else 0,
                      loc.iterations if loc else 0])  # fmt: skip
        ts = out.timing_s
        rows.append(
            [ts.get("preprocess", 0.0), ts.get("register", 0.0), ts.get("map_update", 0.0)]
            + [t1 - t0, t2 - t1, t2 - t0]
        )
        oks.append(out.ok)
    return np.asarray(rows), np.asarray(oks), np.asarray(iters)


def report(name: str, rows, oks, iters, warmup: int = 2) -> None:
    """Print median / p99 per stage (ms), skipping the first scans (map start-up)."""
    r = rows[warmup:] * 1e3
    cells = [f"{s} {np.median(r[:, i]):5.1f}/{np.percentile(r[:, i], 99):5.1f}" for i, s in
             enumerate(STAGES)]  # fmt: skip
    it = iters[warmup:].mean(axis=0)
    print(
        f"  {name}: ok {int(oks.sum())}/{len(oks)}, ICP iterations odometry {it[0]:.1f} "
        f"localization {it[1]:.1f}\n    " + " | ".join(cells)
    )


def balm_case(threads: int) -> None:
    from datasets import have_balm, load_balm

    from virtr.core import se3
    from virtr.localize.preprocess import PreprocessConfig, preprocess, transform_points
    from virtr.localize.registration import make_target

    if not have_balm():
        print("balm: data not found, skipped")
        return
    seq = load_balm()
    T_w0 = seq.T_world_lidar[0]
    pre = PreprocessConfig(body_min_base_m=None, body_max_base_m=None, voxel_size_m=0.9)
    parts = [
        transform_points(se3.relative(T_w0, T), preprocess(p, np.eye(4), pre).points_m)
        for p, T in zip(seq.scans_lidar_m, seq.T_world_lidar, strict=True)
    ]
    union = np.concatenate(parts)
    from virtr.localize.preprocess import voxel_downsample

    submap = union[voxel_downsample(union, 0.9)]
    target = make_target(submap, num_neighbors=16, num_threads=threads)
    odo_cfg, loc_cfg = make_configs(threads, 0.5, balm=True)
    times = [None] * len(seq.scans_lidar_m)
    rows, oks, iters = time_pipeline(
        seq.scans_lidar_m, seq.stamps_ns, times, np.eye(4), target, np.eye(4), odo_cfg, loc_cfg
    )
    n = int(np.median([len(p) for p in seq.scans_lidar_m]))
    report(f"balm ({n} pts, {threads} thr)", rows, oks, iters)


def synthetic_case(threads: int, num_scans: int) -> None:
    from synthetic import raycast_sweep, synthetic_scene

    from virtr.core import se3
    from virtr.localize.preprocess import (
        PreprocessConfig,
        preprocess,
        transform_points,
        voxel_downsample,
    )
    from virtr.localize.registration import make_target

    cache = Path("/tmp") / f"virtr_bench_odometry_synthetic_{num_scans}.npz"
    scene = synthetic_scene(0)
    T_base_lidar = np.eye(4)
    T_base_lidar[:3, 3] = (0.2, 0.0, 0.6)
    twist = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.2])  # base_link: 1 m/s, 0.2 rad/s
    T_map_base0 = np.eye(4)
    T_map_base0[2, 3] = 0.3  # wheel axle above the ground
    poses = [T_map_base0 @ se3.exp(twist * 0.1 * k) for k in range(num_scans)]
    twist_lidar = se3.log(se3.inverse(T_base_lidar) @ se3.exp(twist) @ T_base_lidar)
    if cache.is_file():
        data = np.load(cache)
        scans = [data[f"p{k}"] for k in range(num_scans)]
        times = [data[f"t{k}"] for k in range(num_scans)]
    else:
        rng = np.random.default_rng(0)
        out = [raycast_sweep(scene, T @ T_base_lidar, twist_lidar, rng) for T in poses]
        scans = [o[0].astype(np.float32) for o in out]
        times = [o[1].astype(np.float32) for o in out]
        np.savez(cache, **{f"p{k}": s for k, s in enumerate(scans)},
                 **{f"t{k}": t for k, t in enumerate(times)})  # fmt: skip
    pre = PreprocessConfig(voxel_size_m=0.9, max_points=10**6)
    parts = [  # the teach map: deskewed sweeps at their true poses
        transform_points(T, preprocess(p, T_base_lidar, pre, t, twist).points_m)
        for p, t, T in zip(scans[::5], times[::5], poses[::5], strict=True)
    ]
    union = np.concatenate(parts)
    target = make_target(union[voxel_downsample(union, 0.9)], num_neighbors=16)
    odo_cfg, loc_cfg = make_configs(threads, 0.1, balm=False)
    stamps = np.arange(num_scans) * 100_000_000
    rows, oks, iters = time_pipeline(
        scans, stamps, times, T_base_lidar, target, T_map_base0, odo_cfg, loc_cfg
    )
    n = int(np.median([len(p) for p in scans]))
    report(f"synthetic OS1-128 ({n} pts, {threads} thr)", rows, oks, iters)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--scans", type=int, default=20, help="synthetic sweeps")
    parser.add_argument("--only", choices=("balm", "synthetic"), default=None)
    args = parser.parse_args()
    load = os.getloadavg()[0]
    print(f"per-stage ms, median/p99 (load average {load:.2f} on {os.cpu_count()} CPUs)")
    if load > 0.5:
        print("warning: other processes share the CPUs; times inflate")
    for threads in args.threads:
        if args.only in (None, "balm"):
            balm_case(threads)
        if args.only in (None, "synthetic"):
            synthetic_case(threads, args.scans)


if __name__ == "__main__":
    main()
