"""Benchmark of the LiDAR model: milliseconds per OS1-128 scan (median of repeated scans).

Uses the ``parking`` world from ``virtr.world.presets`` when it exists, otherwise a comparable
synthetic site of about one million triangles (bumpy ground grid plus boxes). Prints the time
of a static scan, of a scan taken while moving (per-column poses), and a breakdown into ray
generation, Embree cast and post-processing.

Run: ``python benchmarks/bench_lidar.py [--repeats 20] [--preset os1-128] [--synthetic]
[--pedestrians N]``
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def synthetic_site(seed: int = 0, ground_cells: int = 670, boxes: int = 1500):
    """A ~1 M triangle site of 150 x 150 m: a bumpy ground grid and random boxes (WorldMesh)."""
    from virtr.core.labels import SemanticLabel
    from virtr.world.model import WorldMesh

    rng = np.random.default_rng(seed)
    n = ground_cells
    xs = np.linspace(-75.0, 75.0, n + 1)
    X, Y = np.meshgrid(xs, xs)
    Z = 0.15 * np.sin(X / 6.0) * np.cos(Y / 9.0)
    V = [np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])]
    a = (np.arange(n)[:, None] * (n + 1) + np.arange(n)[None, :]).ravel()
    F = [
        np.concatenate([np.stack([a, a + 1, a + n + 2], 1), np.stack([a, a + n + 2, a + n + 1], 1)])
    ]
    labels = [np.full(len(F[0]), SemanticLabel.GROUND, np.uint8)]
    corners = np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], float)
    quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    box_tris = np.array([t for q in quads for t in ((q[0], q[1], q[2]), (q[0], q[2], q[3]))])
    base = len(V[0])
    for _ in range(boxes):
        size = rng.uniform([0.5, 0.5, 0.5], [6.0, 6.0, 8.0])
        pos = rng.uniform([-70, -70, 0], [70, 70, 0])
        # Keep a clear 8 x 8 m yard around the sensor at the origin.
        if np.all((pos[:2] < 4.0) & (pos[:2] + size[:2] > -4.0)):
            continue
        V.append(pos + corners * size)
        F.append(box_tris + base)
        labels.append(np.full(12, SemanticLabel.BUILDING, np.uint8))
        base += 8
    V, F = np.concatenate(V), np.concatenate(F).astype(np.int32)
    return WorldMesh(V, F, np.zeros((len(V), 3), np.uint8), np.concatenate(labels))


def load_world(synthetic: bool, pedestrians: int):
    """The parking preset if available (else the synthetic site); returns (world, name)."""
    try:
        from virtr.world.presets import build_world  # type: ignore[import-not-found]
    except ImportError:
        synthetic = True
    if synthetic:
        return synthetic_site(), "synthetic ~1M triangles"
    world = build_world("parking")
    if pedestrians:
        from virtr.world.changes import RepeatDayConfig, apply_repeat_day

        world = apply_repeat_day(world, RepeatDayConfig(pedestrians=pedestrians), seed=1)
        return world, f"parking preset, repeat day with {len(world.pedestrians)} pedestrians"
    return world, "parking preset"


def start_pose(world) -> np.ndarray:
    """A pose 1 m above the ground near the middle of the world (or its route start)."""
    from virtr.world.model import World

    T = np.eye(4)
    if isinstance(world, World):
        xy = np.asarray(world.default_route_xy_m[0], dtype=float)
        T[:2, 3] = xy
        T[2, 3] = float(world.heightfield.sample(xy[None], "ground")[0]) + 1.0
    else:
        T[2, 3] = 1.0
    return T


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--preset", default="os1-128")
    parser.add_argument("--synthetic", action="store_true", help="use the synthetic site")
    parser.add_argument("--pedestrians", type=int, default=0, help="repeat-day pedestrians")
    args = parser.parse_args()

    from virtr.sensors import LidarModel

    world, name = load_world(args.synthetic, args.pedestrians)
    mesh = getattr(world, "mesh", world)
    t0 = time.perf_counter()
    lidar = LidarModel(world, args.preset)
    build_s = time.perf_counter() - t0
    print(f"world: {name}, {mesh.num_triangles:,} triangles; scene build {build_s * 1e3:.0f} ms")
    print(f"preset {args.preset}: {lidar.config.num_rays:,} rays per scan")

    T0 = start_pose(world)
    rng = np.random.default_rng(0)

    def moving(t_s: np.ndarray) -> np.ndarray:
        T = np.repeat(T0[None], len(t_s), axis=0)
        T[:, 0, 3] += 1.5 * t_s
        yaw = 0.5 * t_s
        T[:, 0, 0], T[:, 0, 1] = np.cos(yaw), -np.sin(yaw)
        T[:, 1, 0], T[:, 1, 1] = np.sin(yaw), np.cos(yaw)
        return T

    def timed(fn) -> float:
        fn()  # warm-up
        ts = []
        for _ in range(args.repeats):
            t = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t)
        best.append(float(np.min(ts) * 1e3))
        return float(np.median(ts) * 1e3)

    best: list[float] = []
    load = os.getloadavg()[0]
    if load > 0.5:
        print(f"warning: load average {load:.2f}; other processes share the CPUs, times inflate")

    n_pts = lidar.scan_static(T0, 0.0, 0, rng).num_points
    ms_static = timed(lambda: lidar.scan_static(T0, 0.0, 0, rng))
    ms_moving = timed(lambda: lidar.scan(moving, 0.0, 0, rng))
    ms_fill = timed(lambda: lidar._fill_rays(None, moving(lidar.column_time_offsets_s)))
    ms_cast = timed(lambda: lidar._raycaster.cast_buffer(lidar._rays))
    print(f"returns per scan: {n_pts:,}")
    n = args.repeats
    print(f"static scan : {ms_static:6.1f} ms/scan (median of {n}; best {best[0]:.1f})")
    print(f"moving scan : {ms_moving:6.1f} ms/scan (median of {n}; best {best[1]:.1f})")
    print(f"  ray generation (moving) {ms_fill:5.1f} ms, Embree cast {ms_cast:5.1f} ms, ")
    print(f"  post-processing ~{ms_moving - ms_fill - ms_cast:5.1f} ms")


if __name__ == "__main__":
    main()
