"""Low scan rates and sharp turns on real hand-held scans: virtr's odometry against KISS-ICP,
and the replay's held-out errors.

Data: the 40 BALM scans of ../shared/data/lidar/balm_realworld (a spinning LiDAR carried by
hand, 2 Hz, 17.3 m, turns of up to 43 degrees between scans; reference poses from a
LiDAR-inertial odometry in ``alidarPose.csv``), and variants of them
(``tests/repeat/balm_variants.py``):

- ``1 Hz``: every 2nd scan (turns of up to 60 degrees between scans);
- ``sharp turns``: each scan seen from the LiDAR turned about its z by an extra seeded yaw
  that changes by 20-40 degrees per scan (at 2 Hz up to 68 degrees between scans with the
  recorded turns), the reference poses turned with it; at 2 Hz and on the 1 Hz subsample;
- ``extreme``: the 2 Hz sharp-turn scans subsampled to 1 Hz (two steps per scan: extra turns
  of 0-80 degrees), beyond the +-45 degree yaw search: where it stops working.

Part 1, odometry: virtr's odometry for recorded scans (``RECORDED_ESTIMATOR.odometry``: yaw
search on a refusal), the same without the yaw search, and KISS-ICP 1.x (its defaults, and
the settings of ``bench_repeat.py``: 40 m range, 0.4 m voxel), each over the whole sequence;
ATE = RMSE of the position error after an SE(3) alignment of the estimate to the reference
(``virtr.evaluate.metrics.ape``); a refused scan has no estimate and is left out of virtr's
ATE (the count is printed). No per-point times in these scans: no deskew for either.

Part 2, replay (``virtr.repeat.replay.replay_scans`` with its defaults unless named): the
held-out scans' translation error against the reference (median / p95 / max) and rotation
median, the scans the teach's and the repeat's odometry refused, and the teach scans the yaw
search recovered.

Run: ``python benchmarks/bench_replay_low_rate.py [--only odometry|replay] [--seed 0]``
(minutes on 2 cores; times inflate when other processes share the CPUs).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

_TESTS = Path(__file__).resolve().parents[1] / "tests"
sys.path[:0] = [str(_TESTS), str(_TESTS / "repeat")]


def path_length_m(T: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(T[:, :3, 3], axis=0), axis=1).sum())


def ate_m(T_ref: np.ndarray, T_est: np.ndarray) -> float:
    """RMSE of the position error after an SE(3) (Umeyama) alignment, metres."""
    from virtr.evaluate.metrics import ape

    return float(ape(T_ref, T_est, "translation_part", "se3").stats.rmse)


def virtr_odometry(scans, yaw_search: bool):
    """(kept (K,) indices, T_odom_lidar (K, 4, 4), per-scan seconds)."""
    from virtr.localize.odometry import LidarOdometry
    from virtr.repeat.replay import RECORDED_ESTIMATOR

    cfg = RECORDED_ESTIMATOR.odometry.with_period_of([s.stamp_ns for s in scans])
    if not yaw_search:
        cfg = replace(cfg, yaw_search_deg=())
    odo = LidarOdometry(cfg)
    kept, poses, secs = [], [], []
    for k, s in enumerate(scans):
        t0 = time.perf_counter()
        r = odo.register_scan(s.points_lidar_m, s.stamp_ns)
        secs.append(time.perf_counter() - t0)
        if r.ok:
            kept.append(k)
            poses.append(r.T_odom_base)
    return np.asarray(kept), np.stack(poses), np.asarray(secs)


def kiss_icp(scans, max_range_m: float | None, min_range_m: float, voxel_m: float | None):
    """KISS-ICP poses of every scan (lidar frame) and per-scan seconds."""
    from kiss_icp.config import KISSConfig
    from kiss_icp.kiss_icp import KissICP

    cfg = KISSConfig()
    if max_range_m is not None:
        cfg.data.max_range = max_range_m
    cfg.data.min_range = min_range_m
    cfg.data.deskew = False  # no per-point times in these scans
    cfg.mapping.voxel_size = voxel_m if voxel_m is not None else cfg.data.max_range / 100.0
    cfg.registration.max_num_threads = 2
    odo = KissICP(cfg)
    poses, secs = [], []
    for s in scans:
        t0 = time.perf_counter()
        odo.register_frame(np.asarray(s.points_lidar_m, np.float64), np.zeros(0))
        secs.append(time.perf_counter() - t0)
        poses.append(odo.last_pose.copy())
    return np.stack(poses), np.asarray(secs)


def odometry_rows(name: str, scans, T_ref: np.ndarray) -> None:
    n = len(scans)
    print(f"\n{name}: {n} scans, reference path {path_length_m(T_ref):.1f} m")
    print(f"  {'method':<36} {'ATE m':>7} {'est. path m':>11} {'used':>6} {'ms/scan':>8}")

    def row(method: str, ate: float, length: float, used: int, secs) -> None:
        ms = np.median(secs) * 1e3
        print(f"  {method:<36} {ate:7.3f} {length:11.1f} {used:>3}/{n:<2} {ms:8.0f}")

    for yaw in (True, False):
        kept, T_est, secs = virtr_odometry(scans, yaw)
        label = "virtr (yaw search)" if yaw else "virtr (no yaw search)"
        row(label, ate_m(T_ref[kept], T_est), path_length_m(T_est), len(kept), secs)
    for label, args in (
        ("KISS-ICP defaults (100 m, 1.0 m vox)", (None, 0.0, None)),
        ("KISS-ICP (40 m, 0.4 m voxel)", (40.0, 1.0, 0.4)),
    ):
        T_est, secs = kiss_icp(scans, *args)
        row(label, ate_m(T_ref, T_est), path_length_m(T_est), n, secs)


def replay_row(name: str, scans, T_ref: np.ndarray, **config) -> None:
    from virtr.core.errors import InputError
    from virtr.repeat.replay import ReplayConfig, replay_scans

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as out:
        try:
            cfg = ReplayConfig(**config)
            f = replay_scans(scans, out, reference_T_world_base=T_ref, config=cfg).figures
        except InputError as exc:
            print(f"  {name:<33} stopped: {exc}")
            return
    e = [f[f"translation_error_m_{k}"] * 100 for k in ("median", "p95", "max")]
    print(
        f"  {name:<33} {f['teach_scans']:>3}/{f['repeat_scans']:<3} "
        f"{e[0]:6.1f} {e[1]:6.1f} {e[2]:6.1f} {f['rotation_error_deg_median']:6.2f} "
        f"{f['localized_fraction'] * 100:5.0f} {f['teach_refused']:>4} "
        f"{f['repeat_odometry_refused']:>4} {f['teach_yaw_search_recovered']:>4} "
        f"{time.perf_counter() - t0:6.1f}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0, help="seed of the sharp-turn yaws")
    ap.add_argument("--only", choices=("odometry", "replay"), default=None, help="one part")
    args = ap.parse_args()
    from balm_variants import (
        have_balm,
        load_balm_scans,
        sharp_turn_yaws_deg,
        subsample,
        with_sharp_turns,
    )

    if not have_balm():
        print("BALM scans not in ../shared/data/lidar/balm_realworld: nothing to run")
        return
    load = os.getloadavg()[0]
    print(f"load average {load:.2f} on {os.cpu_count()} CPUs" + (" (times inflate)" * (load > 1)))
    scans, T = load_balm_scans()
    one_hz = subsample(scans, T, 2)
    sharp = with_sharp_turns(scans, T, sharp_turn_yaws_deg(len(scans), 40.0, args.seed))
    sharp_1hz = with_sharp_turns(*one_hz, sharp_turn_yaws_deg(len(one_hz[0]), 40.0, args.seed))
    extreme = subsample(*sharp, 2)  # two 2 Hz steps per scan: extra turns of 0-80 degrees

    if args.only in (None, "odometry"):
        print("\n== odometry, ATE after SE(3) alignment")
        odometry_rows("BALM 2 Hz", scans, T)
        odometry_rows("BALM 1 Hz (every 2nd scan)", *one_hz)
        odometry_rows(f"BALM 2 Hz, sharp turns (seed {args.seed})", *sharp)
        odometry_rows(f"BALM 1 Hz, sharp turns (seed {args.seed})", *sharp_1hz)
    if args.only == "odometry":
        return

    print("\n== replay: held-out translation error (cm) vs the reference")
    print(
        f"  {'case':<33} {'T/R':>7} {'median':>6} {'p95':>6} {'max':>6} {'rot°':>6} "
        f"{'loc%':>5} {'tRef':>4} {'rRef':>4} {'yaw':>4} {'s':>6}"
    )
    replay_row("2 Hz, every 2nd teaches", scans, T)
    replay_row("1 Hz, every 2nd teaches", *one_hz)
    replay_row("1 Hz, first half teaches", *one_hz, split="time")
    replay_row("sharp 2 Hz, every 2nd", *sharp)
    replay_row("sharp 2 Hz, first half", *sharp, split="time")
    replay_row("sharp 1 Hz, every 2nd", *sharp_1hz)
    replay_row("sharp 1 Hz, first half", *sharp_1hz, split="time")
    replay_row("extreme 1 Hz (0-80°), every 2nd", *extreme)
    print(
        "  (T/R: teach / held-out scans; loc%: held-out scans localized; tRef, rRef: scans the "
        "teach's, the repeat's odometry refused (skipped); yaw: teach scans the yaw search "
        "recovered)"
    )


if __name__ == "__main__":
    main()
