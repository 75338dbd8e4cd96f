"""``virtr world``: generate a ground-truth world of the twin into a site folder."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from virtr.cli.common import non_negative_float, positive_float, write_summary


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``world`` to the top-level parser."""
    p = sub.add_parser(
        "world",
        help="generate a procedural ground-truth world (mesh, heightfield, route) into SITE/truth",
        description=(
            "Generate a seeded procedural world modelled on the paper's sites and write "
            "SITE/truth/world.ply (coloured, labelled mesh), heightfield.npz, world.json and "
            "SITE/site.json; with --repeat-day NAME, write a changed copy of SITE's world for a "
            "repeat day under SITE/truth/repeat_day/NAME/. Writes summary.json beside them."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--preset", default="parking", help="parking, dome, campus or grassy")
    p.add_argument("--out", "--site", dest="site", type=Path, required=True, help="site folder")
    p.add_argument("--seed", type=int, default=0, help="seed of all randomness of the world")
    p.add_argument(
        "--preview",
        nargs="?",
        const="",
        default=None,
        metavar="PNG",
        help="also write a top-down PNG with the default route (default path SITE/preview.png)",
    )
    g = p.add_argument_group("resolution")
    g.add_argument(
        "--ground-spacing",
        type=positive_float,
        default=0.35,
        help="vertex spacing of the textured ground mesh, metres",
    )
    g.add_argument(
        "--heightfield-resolution",
        type=positive_float,
        default=0.2,
        help="cell size of the drivable heightfield, metres",
    )
    m = p.add_argument_group("ground markings (the paper's evaluation marks)")
    m.add_argument(
        "--markers-offset",
        type=float,
        default=None,
        help="place marks beside the default route at this signed lateral offset, "
        "metres (+ left of travel); off unless given",
    )
    m.add_argument(
        "--markers-spacing",
        type=positive_float,
        default=20.0,
        help="arc-length spacing of the marks, metres",
    )
    m.add_argument(
        "--markers-size",
        type=positive_float,
        default=0.3,
        help="edge length of a square mark, metres",
    )
    r = p.add_argument_group("repeat-day changes (with --repeat-day NAME; SITE must hold a world)")
    r.add_argument(
        "--repeat-day",
        metavar="NAME",
        default=None,
        help="write a changed copy of SITE's world to SITE/truth/repeat_day/NAME",
    )
    r.add_argument(
        "--cars-moved",
        type=non_negative_float,
        default=0.0,
        help="share of parked cars moved, 0..1",
    )
    r.add_argument(
        "--car-displacement",
        type=non_negative_float,
        default=1.0,
        help="largest displacement of a moved car, metres",
    )
    r.add_argument("--cars-added", type=int, default=0, help="cars added, count")
    r.add_argument("--cars-removed", type=int, default=0, help="cars removed, count")
    r.add_argument(
        "--pedestrians", type=int, default=0, help="people walking beside the route, count"
    )
    r.add_argument(
        "--snow",
        type=non_negative_float,
        default=0.0,
        help="share of the ground covered by snow, 0..1",
    )
    r.add_argument(
        "--snow-depth", type=non_negative_float, default=0.05, help="depth of the snow, metres"
    )
    r.add_argument(
        "--vegetation-growth",
        type=positive_float,
        default=1.0,
        help="growth factor of tree crowns (1 = unchanged)",
    )
    p.set_defaults(func=run_world)


def run_world(args: argparse.Namespace) -> int:
    """Parse -> WorldConfig / RepeatDayConfig -> build -> save -> summary.json."""
    from virtr.world.builder import WorldConfig
    from virtr.world.changes import RepeatDayConfig, apply_repeat_day
    from virtr.world.markers import place_markers
    from virtr.world.presets import build_world
    from virtr.world.preview import render_preview
    from virtr.world.store import load_world, save_world

    site: Path = args.site
    t0 = time.perf_counter()
    cfg = None
    if args.repeat_day is not None:
        cfg = RepeatDayConfig(
            cars_moved_fraction=args.cars_moved,
            car_max_displacement_m=args.car_displacement,
            cars_added=args.cars_added,
            cars_removed=args.cars_removed,
            pedestrians=args.pedestrians,
            snow_fraction=args.snow,
            snow_depth_m=args.snow_depth,
            vegetation_scale=args.vegetation_growth,
        )
        world = apply_repeat_day(load_world(site), cfg, seed=args.seed)
        out = save_world(world, site, variant=args.repeat_day)
    else:
        cfg = WorldConfig(
            ground_spacing_m=args.ground_spacing,
            heightfield_resolution_m=args.heightfield_resolution,
        )
        world = build_world(args.preset, seed=args.seed, config=cfg)
        if args.markers_offset is not None:
            world = place_markers(
                world,
                lateral_offset_m=args.markers_offset,
                spacing_m=args.markers_spacing,
                size_m=args.markers_size,
            )
        out = save_world(world, site)
    seconds = time.perf_counter() - t0
    figures = {
        "preset": world.name,
        "seed": world.seed,
        "triangles": world.mesh.num_triangles,
        "vertices": len(world.mesh.vertices_m),
        "heightfield_shape": list(world.heightfield.shape),
        "extent_xy_m": world.extent_xy_m,
        "markers": len(world.markers),
        "pedestrians": len(world.pedestrians),
        "changes": world.changes,
        "metadata": world.metadata,
        "seconds": seconds,
    }
    if args.preview is not None:
        png = Path(args.preview) if args.preview else out.parent / "preview.png"
        if args.repeat_day is not None and not args.preview:
            png = out / "preview.png"
        render_preview(world, png)
        figures["preview"] = str(png)
    write_summary(out, "world", figures, cfg)
    print(
        f"world '{world.name}' seed {world.seed}: {world.mesh.num_triangles:,} triangles, "
        f"{len(world.markers)} markers, {len(world.pedestrians)} pedestrians in {seconds:.1f} s "
        f"-> {out}"
    )
    return 0
