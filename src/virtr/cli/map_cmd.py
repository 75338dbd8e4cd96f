"""``virtr map`` (path association into a teach map) and ``virtr route list|show|delete|export``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from virtr.cli.common import (
    bounded_float,
    bounded_int,
    check_output_dir,
    check_site_dir,
    output_dir,
    path_arg,
    refuse_foreign_output,
    refuse_output_over_inputs,
    require_route_map,
    site_inputs,
    write_summary,
)
from virtr.core.errors import DataError

MAX_RADIUS_M = 200.0
"""Largest submap radius: beyond any LiDAR's useful range (OS1-128: 120 m)."""
MAX_SPACING_M = 1000.0
"""Largest vertex or submap spacing, metres."""
MAX_Z_M = 1000.0
"""Largest |z| of a submap's bottom or top relative to its vertex, metres."""
MAX_VOXEL_M = 10.0
"""Largest submap voxel, metres (a submap of 10 m voxels has a handful of points)."""


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``map`` and ``route`` to the top-level parser."""
    p = sub.add_parser(
        "map",
        help="path association: vertices + cylindrical submaps of SITE/recon -> pose graph",
        description=(
            "Compound the taught path of SITE/routes/ROUTE into vertices (every 0.3 m or 10 "
            "deg) and submaps (every 1.5 m or 30 deg: a cylinder of radius 30 m, z -5..+15 m, "
            "cut from SITE/recon/cloud.ply, voxelized, with normals) and store them in "
            "SITE/routes/ROUTE/graph.sqlite (replaced atomically). With --far-radius, a submap "
            "with no horizontal structure within its radius (an open field) is extended with "
            "the cloud's distant structure (trees, walls), and the repeat then keeps LiDAR "
            "returns to that range. Writes summary.json there."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    spacing = bounded_float(0.0, MAX_SPACING_M, "m", lo_open=True)
    angle = bounded_float(0.0, 180.0, "deg", lo_open=True)
    z = bounded_float(-MAX_Z_M, MAX_Z_M, "m")
    p.add_argument("--site", type=path_arg, required=True, help="site folder")
    p.add_argument("--route", required=True, help="route name (taught with `virtr teach`)")
    p.add_argument("--vertex-spacing", type=spacing, default=0.3, help="metres")
    p.add_argument("--vertex-angle", type=angle, default=10.0, help="degrees")
    p.add_argument("--submap-spacing", type=spacing, default=1.5, help="metres")
    p.add_argument("--submap-angle", type=angle, default=30.0, help="degrees")
    p.add_argument(
        "--radius",
        type=bounded_float(0.0, MAX_RADIUS_M, "m", lo_open=True),
        default=30.0,
        help=f"submap radius, metres (at most {MAX_RADIUS_M:g})",
    )
    p.add_argument(
        "--far-radius",
        type=bounded_float(0.0, MAX_RADIUS_M, "m"),
        default=0.0,
        help="radius to which feature-poor submaps (an open field) take the cloud's distant "
        "structure, metres (90 for an OS1-128, about its reach on trees and walls; 0: never "
        "extend)",
    )
    p.add_argument(
        "--drop-floaters",
        action="store_true",
        help="leave out voxels holding under a quarter of the median cloud points per voxel (a "
        "reconstruction's floaters; also a nadir survey's sparse walls)",
    )
    p.add_argument("--z-min", type=z, default=-5.0, help="submap bottom rel. vertex, m")
    p.add_argument("--z-max", type=z, default=15.0, help="submap top rel. vertex, m")
    p.add_argument(
        "--voxel",
        type=bounded_float(0.0, MAX_VOXEL_M, "m"),
        default=0.9,
        help="submap voxel size, metres (0.9 as the reference implementation; 0: full res)",
    )
    p.add_argument(
        "--max-points",
        type=bounded_int(1, 2_000_000_000),
        default=100_000_000,
        help="refuse a map estimated (before any submap is cut) to hold more points in all",
    )
    p.add_argument(
        "--allow-empty", action="store_true", help="keep empty submaps instead of failing"
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="build the map even if the reconstruction failed its self-check",
    )
    p.set_defaults(func=run_map)

    r = sub.add_parser("route", help="list, show, delete or export a site's routes")
    rsub = r.add_subparsers(dest="route_command", metavar="ROUTECOMMAND", required=True)
    ls = rsub.add_parser("list", help="the site's routes, one per line")
    ls.add_argument("--site", type=path_arg, required=True, help="site folder")
    ls.set_defaults(func=run_route_list)
    sh = rsub.add_parser(
        "show", help="a route's map as JSON (vertices, submaps, parameters, forecast)"
    )
    sh.add_argument("--site", type=path_arg, required=True, help="site folder")
    sh.add_argument("--route", required=True, help="route name")
    sh.set_defaults(func=run_route_show)
    de = rsub.add_parser("delete", help="delete a route folder (path, map, runs)")
    de.add_argument("--site", type=path_arg, required=True, help="site folder")
    de.add_argument("--route", required=True, help="route name")
    de.set_defaults(func=run_route_delete)
    ex = rsub.add_parser(
        "export", help="export a teach map to MCAP (Foxglove/RViz) and its path to GeoJSON"
    )
    ex.add_argument("--site", type=path_arg, required=True, help="site folder")
    ex.add_argument("--route", required=True, help="route name")
    ex.add_argument(
        "--out",
        type=path_arg,
        required=True,
        help="output folder (created; a previous export of this route there is replaced)",
    )
    ex.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an OUT folder that holds other files (kept until the new one is complete)",
    )
    ex.set_defaults(func=run_route_export)


def run_map(args: argparse.Namespace) -> int:
    """Teach path + recon cloud -> graph.sqlite + summary.json."""
    from virtr.graph import AssociationConfig
    from virtr.graph.routes import route_graph_path
    from virtr.reconstruct.selfcheck import require_trusted
    from virtr.teach.route_map import build_route_map

    site = check_site_dir(args.site)
    check_output_dir(route_graph_path(site, args.route).parent, "--route")
    if not args.z_min < args.z_max:
        from virtr.core.errors import InputError

        raise InputError(f"--z-min ({args.z_min:g} m) must be below --z-max ({args.z_max:g} m)")
    for w in require_trusted(site, force=args.force):
        print(f"warning: {w}")
    cfg = AssociationConfig(
        vertex_spacing_m=args.vertex_spacing,
        vertex_angle_deg=args.vertex_angle,
        submap_spacing_m=args.submap_spacing,
        submap_angle_deg=args.submap_angle,
        crop_radius_m=args.radius,
        far_radius_m=args.far_radius,
        drop_floaters=args.drop_floaters,
        crop_z_min_m=args.z_min,
        crop_z_max_m=args.z_max,
        voxel_size_m=args.voxel,
        allow_empty_submaps=args.allow_empty,
        max_map_points=args.max_points,
    )
    report = build_route_map(site, args.route, cfg)
    figures: dict[str, Any] = report.to_dict()
    write_summary(route_graph_path(site, args.route).parent, "map", figures, cfg)
    print(report.summary())
    return 0


def run_route_list(args: argparse.Namespace) -> int:
    """Print the site's route names."""
    import sys

    from virtr.graph import list_routes

    site = check_site_dir(args.site)
    names = list_routes(site)
    for name in names:
        print(name)
    if not names:
        print(
            f"no routes in {site} yet; teach one with `virtr teach --site {site} --route NAME`",
            file=sys.stderr,
        )
    return 0


def run_route_show(args: argparse.Namespace) -> int:
    """Print a route's facts as JSON."""
    import sys

    from virtr.graph import route_info
    from virtr.io.provenance import teach_map_stale_reason

    site = check_site_dir(args.site)
    info = _read_map(site, args.route, route_info)
    from virtr.teach.route_map import recon_cloud_sha256

    current = recon_cloud_sha256(site)
    if info.get("has_map") and current is not None:
        info["map_matches_current_recon"] = current == info.get("cloud_sha256")
    if info.get("has_map"):  # the teach path or recon changed since the map: say so, and how
        info["stale"] = teach_map_stale_reason(site, args.route, info)
        if info["stale"]:
            info["map_matches_current_recon"] = False
            print(f"warning: {info['stale']}", file=sys.stderr)
    from virtr.forecast.outputs import forecast_status

    info["forecast"] = forecast_status(site, args.route)  # dict, or "not run"
    from virtr.correct.route import correction_status
    from virtr.teach.pilot import route_dir

    info["correction"] = correction_status(route_dir(site, args.route))  # None: not corrected
    print(json.dumps(info, indent=2, default=str))
    return 0


def run_route_delete(args: argparse.Namespace) -> int:
    """Delete a route folder."""
    from virtr.graph import delete_route

    print(f"deleted {delete_route(check_site_dir(args.site), args.route)}")
    return 0


def _read_map(site: Path, route: str, read, *more):
    """``read(site, route, *more)``, with a corrupt graph.sqlite turned into one line that
    names the file and the command that rebuilds it."""
    import sqlite3

    try:
        return read(site, route, *more)
    except sqlite3.DatabaseError as exc:
        from virtr.graph.routes import route_graph_path

        raise DataError(
            f"{route_graph_path(site, route)} is corrupt ({exc}); rebuild it with `virtr map "
            f"--site {site} --route {route}` (its repeat runs stay in SITE/runs)"
        ) from None


def run_route_export(args: argparse.Namespace) -> int:
    """MCAP of the teach map + GeoJSON of its path into OUT (complete or not at all)."""
    from virtr.io.site import site_geo_origin_or_none

    site = check_site_dir(args.site)
    db = require_route_map(site, args.route)
    _require_fresh(site, args.route)
    out = check_output_dir(args.out)
    refuse_output_over_inputs(out, *site_inputs(site), db.parent)
    inputs = {"site": site.absolute(), "route": args.route}
    refuse_foreign_output(out, "route export", args.overwrite, **inputs)
    origin = site_geo_origin_or_none(site)
    with output_dir(out) as tmp:
        counts, geojson = _read_map(site, args.route, _export, db, tmp, origin)
        figures: dict[str, Any] = {"mcap": str(out / "teach_map"), "messages": counts}
        if geojson:
            figures["geojson"] = str(out / "path.geojson")
        write_summary(tmp, "route export", figures, inputs=inputs)
    print(f"exported {sum(counts.values())} messages -> {out}")
    return 0


def _require_fresh(site: Path, route: str) -> None:
    """Refuse a teach map whose teach path or reconstruction changed since (io.provenance)."""
    from virtr.graph import route_info
    from virtr.io.provenance import require_fresh_teach_map

    require_fresh_teach_map(site, route, _read_map(site, route, route_info))


def _export(site: Path, route: str, db: Path, tmp: Path, origin) -> tuple[dict[str, int], bool]:
    from virtr.graph import export_geojson, export_mcap

    counts = export_mcap(db, tmp / "teach_map", geo_origin=origin)
    if origin is not None:
        export_geojson(db, tmp / "path.geojson", origin)
    return counts, origin is not None
