"""``virtr demo``: the built-in default job, end to end on one preset.

Until the reconstruction, teach and repeat stages exist, the demo builds a ground-truth world,
writes its preview, and drives the start of its default route in the twin, recording a ROS 2
bag of LiDAR, odometry and TF.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from virtr.cli.common import non_negative_float, write_summary


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``demo`` to the top-level parser."""
    p = sub.add_parser(
        "demo",
        help="run the built-in demo: world -> preview -> twin drive with LiDAR -> ROS 2 bag",
        description=(
            "Build the PRESET world into OUT/site, write OUT/site/preview.png, then drive the "
            "first DISTANCE metres of its default route with the OS1-128 model and record "
            "OUT/drive (ROS 2 bag, MCAP; every Nth sweep). Writes OUT/summary.json."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--out", type=Path, default=Path("demo_out"), help="output folder")
    p.add_argument("--preset", default="parking", help="world preset")
    p.add_argument("--seed", type=int, default=0, help="seed of world, sensors and physics")
    p.add_argument(
        "--distance",
        type=non_negative_float,
        default=20.0,
        help="metres of the default route to drive (0: the whole route)",
    )
    p.add_argument(
        "--lidar-every",
        type=int,
        default=5,
        help="record every Nth 10 Hz LiDAR sweep (1: all; each OS1-128 sweep is ~2.3 MB)",
    )
    p.set_defaults(func=run_demo)


def run_demo(args: argparse.Namespace) -> int:
    """World -> preview -> drive; prints each stage's figures and writes OUT/summary.json."""
    import shutil

    from virtr.sim.drive import DriveConfig, drive_route
    from virtr.world.presets import build_world
    from virtr.world.preview import render_preview
    from virtr.world.store import save_world

    out: Path = args.out
    site = out / "site"
    t = time.perf_counter()
    world = build_world(args.preset, seed=args.seed)
    save_world(world, site)
    t_world = time.perf_counter() - t
    render_preview(world, site / "preview.png")
    print(
        f"[1/2] world '{args.preset}' (seed {args.seed}): {world.mesh.num_triangles:,} "
        f"triangles in {t_world:.1f} s -> {site}/truth, preview {site}/preview.png"
    )
    bag = out / "drive"
    if bag.exists():
        shutil.rmtree(bag)
    cfg = DriveConfig(
        max_distance_m=args.distance or None, lidar_every=args.lidar_every, seed=args.seed
    )
    result = drive_route(world, world.default_route_xy_m, bag, cfg)
    drive = result.figures(world.default_route_xy_m)
    write_summary(bag, "sim drive", drive, cfg)
    print(
        f"[2/2] drove {drive['distance_m']:.1f} m in {drive['duration_s']:.1f} s of sim time "
        f"({drive['real_time_factor']:.1f}x real time): {drive['num_scans']} LiDAR sweeps of "
        f"~{drive['mean_points_per_scan']:,.0f} points, {drive['mean_wheels_in_contact']:.2f}/4 "
        f"wheels in contact, follower cross-track RMSE {drive['cross_track_rmse_m'] * 100:.1f} cm"
        f" -> {bag}"
    )
    figures = {
        "preset": args.preset,
        "seed": args.seed,
        "world_triangles": world.mesh.num_triangles,
        "world_seconds": t_world,
        "drive": drive,
        "site": str(site),
        "bag": str(bag),
    }
    write_summary(out, "demo", figures)
    print(f"summary: {out / 'summary.json'}")
    return 0
