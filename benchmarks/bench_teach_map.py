"""Teach-map build on a synthetic 10-million-point site: time, peak memory, submap load time.

Targets (issue 4): a 463 m route builds in <= 20 s with <= 2 GB peak memory, time grows
linearly with route length, and loading one submap by vertex id takes <= 5 ms (median).
Each build runs in its own subprocess so its peak RSS (getrusage maxrss, which includes
making the synthetic cloud) is its own.

Usage: python benchmarks/bench_teach_map.py [--points N] [--lengths 100 200 463] [--seed S]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def synthetic_cloud(n_points: int, seed: int) -> np.ndarray:
    """(n, 3) float64: 80% a noisy ground plane over 200 x 200 m, 20% on the faces of 60 boxes."""
    rng = np.random.default_rng(seed)
    n_ground = int(0.8 * n_points)
    ground = np.empty((n_ground, 3))
    ground[:, :2] = rng.uniform(-100.0, 100.0, (n_ground, 2))
    ground[:, 2] = rng.normal(0.0, 0.02, n_ground)
    n_box = n_points - n_ground
    centres = rng.uniform(-90.0, 90.0, (60, 2))
    size = rng.uniform([2.0, 2.0, 1.5], [12.0, 12.0, 8.0], (60, 3))
    which = rng.integers(0, 60, n_box)
    u = rng.uniform(-0.5, 0.5, (n_box, 3))
    face = rng.integers(0, 5, n_box)  # +-x, +-y walls and the roof
    axis = np.where(face < 4, face // 2, 2)
    u[np.arange(n_box), axis] = np.where((face % 2 == 0) | (face == 4), 0.5, -0.5)
    boxes = u * size[which]
    boxes[:, :2] += centres[which]
    boxes[:, 2] += size[which, 2] / 2
    return np.concatenate([ground, boxes])


def synthetic_path(length_m: float, step_m: float = 0.05):
    """A smooth loop (wiggly ellipse within +-85 m) cut to ``length_m``, 20 Hz at 1 m/s."""
    from virtr.core import se3
    from virtr.core.types import TeachPath

    t = np.linspace(0.0, 4 * np.pi, 200_001)
    xy = np.column_stack([70 * np.cos(t) + 12 * np.cos(3 * t), 55 * np.sin(t) + 10 * np.sin(2 * t)])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    q = np.arange(0.0, length_m + 1e-9, step_m)
    p = np.column_stack([np.interp(q, s, xy[:, 0]), np.interp(q, s, xy[:, 1])])
    d = np.gradient(p, axis=0)
    yaw = np.arctan2(d[:, 1], d[:, 0])
    T = np.array([se3.pose_from_xyz_yaw(x, y, 0.0, a) for (x, y), a in zip(p, yaw, strict=True)])
    return TeachPath((np.arange(len(q)) * 50_000_000).astype(np.int64), T)


def child(length_m: float, n_points: int, seed: int, db: str) -> None:
    from virtr.graph import build_teach_map

    t0 = time.perf_counter()
    cloud = synthetic_cloud(n_points, seed)
    path = synthetic_path(length_m)
    gen_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    rep = build_teach_map(path, cloud, db, cloud_sha256="0" * 64, site="bench")
    build_s = time.perf_counter() - t0
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(
        json.dumps(
            {
                "gen_s": gen_s,
                "build_s": build_s,
                "maxrss_mb": rss_mb,
                "vertices": rep.num_vertices,
                "submaps": rep.num_submaps,
                "pps": rep.points_per_submap,
                "length_m": rep.route_length_m,
            }
        )
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--points", type=int, default=10_000_000)
    ap.add_argument("--lengths", type=float, nargs="+", default=[100.0, 200.0, 463.0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--loads", type=int, default=1000, help="submap loads for the median")
    ap.add_argument("--child", type=float, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--db", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child is not None:
        child(args.child, args.points, args.seed, args.db)
        return
    tmp = Path(tempfile.mkdtemp(prefix="bench_teach_map."))
    print(f"synthetic cloud: {args.points:,} points over 200 x 200 m (seed {args.seed})")
    print(
        f"{'route_m':>8}{'vertices':>10}{'submaps':>9}{'pts min/med/max':>22}"
        f"{'build_s':>9}{'peak_MB':>9}{'cloud_gen_s':>12}"
    )
    rows = []
    for L in args.lengths:
        db = tmp / f"r{int(L)}" / "graph.sqlite"
        cmd = [
            sys.executable,
            __file__,
            "--child",
            str(L),
            "--points",
            str(args.points),
            "--seed",
            str(args.seed),
            "--db",
            str(db),
        ]
        r = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
        rows.append((L, r, db))
        pps = "/".join(str(x) for x in r["pps"])
        print(
            f"{r['length_m']:>8.1f}{r['vertices']:>10}{r['submaps']:>9}{pps:>22}"
            f"{r['build_s']:>9.2f}{r['maxrss_mb']:>9.0f}{r['gen_s']:>12.2f}"
        )
    if len(rows) >= 2:
        L = np.array([r[1]["length_m"] for r in rows])
        t = np.array([r[1]["build_s"] for r in rows])
        b, a = np.polyfit(L, t, 1)
        resid = np.abs(t - (a + b * L)).max()
        print(f"time ~ {a:.2f} s + {1000 * b:.1f} ms/m (max residual {resid:.2f} s)")

    from virtr.graph import GraphStore

    with GraphStore.open(rows[-1][2]) as g:
        ids = g.submap_vertex_ids()
        rng = np.random.default_rng(args.seed)
        pick = rng.choice(ids, args.loads)
        dt = []
        for vid in pick:
            t0 = time.perf_counter()
            g.submap(int(vid))
            dt.append(time.perf_counter() - t0)
    dt_ms = 1000 * np.array(dt)
    print(
        f"submap load by vertex id ({args.loads} random, {rows[-1][0]:.0f} m route): median "
        f"{np.median(dt_ms):.2f} ms, p95 {np.percentile(dt_ms, 95):.2f} ms, "
        f"max {dt_ms.max():.2f} ms; db {rows[-1][2].stat().st_size / 1e6:.1f} MB"
    )
    import shutil

    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
