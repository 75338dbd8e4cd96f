"""``virtr map`` (path association into a teach map) and ``virtr route list|show|delete|export``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from virtr.cli.common import non_negative_float, positive_float, write_summary
from virtr.core.errors import DataError


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``map`` and ``route`` to the top-level parser."""
    p = sub.add_parser(
        "map",
        help="path association: vertices + cylindrical submaps of SITE/recon -> pose graph",
        description=(
            "Compound the taught path of SITE/routes/ROUTE into vertices (every 0.3 m or 10 "
            "deg) and submaps (every 1.5 m or 30 deg: a cylinder of radius 30 m, z -5..+15 m, "
            "cut from SITE/recon/cloud.ply, voxelized, with normals) and store them in "
            "SITE/routes/ROUTE/graph.sqlite (replaced atomically). Writes summary.json there."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--site", type=Path, required=True, help="site folder")
    p.add_argument("--route", required=True, help="route name (taught with `virtr teach`)")
    p.add_argument("--vertex-spacing", type=positive_float, default=0.3, help="metres")
    p.add_argument("--vertex-angle", type=positive_float, default=10.0, help="degrees")
    p.add_argument("--submap-spacing", type=positive_float, default=1.5, help="metres")
    p.add_argument("--submap-angle", type=positive_float, default=30.0, help="degrees")
    p.add_argument("--radius", type=positive_float, default=30.0, help="submap radius, metres")
    p.add_argument("--z-min", type=float, default=-5.0, help="submap bottom rel. vertex, m")
    p.add_argument("--z-max", type=float, default=15.0, help="submap top rel. vertex, m")
    p.add_argument(
        "--voxel",
        type=non_negative_float,
        default=0.9,
        help="submap voxel size, metres (0.9 as the reference implementation; 0: full res)",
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
    ls.add_argument("--site", type=Path, required=True, help="site folder")
    ls.set_defaults(func=run_route_list)
    sh = rsub.add_parser(
        "show", help="a route's map as JSON (vertices, submaps, parameters, forecast)"
    )
    sh.add_argument("--site", type=Path, required=True, help="site folder")
    sh.add_argument("--route", required=True, help="route name")
    sh.set_defaults(func=run_route_show)
    de = rsub.add_parser("delete", help="delete a route folder (path, map, runs)")
    de.add_argument("--site", type=Path, required=True, help="site folder")
    de.add_argument("--route", required=True, help="route name")
    de.set_defaults(func=run_route_delete)
    ex = rsub.add_parser(
        "export", help="export a teach map to MCAP (Foxglove/RViz) and its path to GeoJSON"
    )
    ex.add_argument("--site", type=Path, required=True, help="site folder")
    ex.add_argument("--route", required=True, help="route name")
    ex.add_argument("--out", type=Path, required=True, help="output folder (created)")
    ex.set_defaults(func=run_route_export)


def run_map(args: argparse.Namespace) -> int:
    """Teach path + recon cloud -> graph.sqlite + summary.json."""
    from virtr.graph import AssociationConfig
    from virtr.graph.routes import route_graph_path
    from virtr.reconstruct.selfcheck import require_trusted
    from virtr.teach.route_map import build_route_map

    site: Path = args.site
    for w in require_trusted(site, force=args.force):
        print(f"warning: {w}")
    cfg = AssociationConfig(
        vertex_spacing_m=args.vertex_spacing,
        vertex_angle_deg=args.vertex_angle,
        submap_spacing_m=args.submap_spacing,
        submap_angle_deg=args.submap_angle,
        crop_radius_m=args.radius,
        crop_z_min_m=args.z_min,
        crop_z_max_m=args.z_max,
        voxel_size_m=args.voxel,
        allow_empty_submaps=args.allow_empty,
    )
    report = build_route_map(site, args.route, cfg)
    figures: dict[str, Any] = report.to_dict()
    write_summary(route_graph_path(site, args.route).parent, "map", figures, cfg)
    print(report.summary())
    return 0


def run_route_list(args: argparse.Namespace) -> int:
    """Print the site's route names."""
    from virtr.graph import list_routes

    for name in list_routes(args.site):
        print(name)
    return 0


def run_route_show(args: argparse.Namespace) -> int:
    """Print a route's facts as JSON."""
    from virtr.graph import route_info

    info = route_info(args.site, args.route)
    recon_json = args.site / "recon" / "recon.json"
    if info.get("has_map") and recon_json.is_file():
        current = json.loads(recon_json.read_text()).get("sha256", {}).get("cloud.ply")
        info["map_matches_current_recon"] = current == info.get("cloud_sha256")
    from virtr.forecast.outputs import forecast_status

    info["forecast"] = forecast_status(args.site, args.route)  # dict, or "not run"
    print(json.dumps(info, indent=2, default=str))
    return 0


def run_route_delete(args: argparse.Namespace) -> int:
    """Delete a route folder."""
    from virtr.graph import delete_route

    print(f"deleted {delete_route(args.site, args.route)}")
    return 0


def run_route_export(args: argparse.Namespace) -> int:
    """MCAP of the teach map + GeoJSON of its path into OUT; summary.json there."""
    from virtr.graph import export_geojson, export_mcap
    from virtr.graph.routes import route_graph_path

    db = route_graph_path(args.site, args.route)
    if not db.is_file():
        raise DataError(f"route {args.route!r} has no map yet; run `virtr map` first")
    from virtr.io.site import site_geo_origin_or_none

    origin = site_geo_origin_or_none(args.site)
    args.out.mkdir(parents=True, exist_ok=True)
    counts = export_mcap(db, args.out / "teach_map", geo_origin=origin)
    figures: dict[str, Any] = {"mcap": str(args.out / "teach_map"), "messages": counts}
    if origin is not None:
        figures["geojson"] = str(export_geojson(db, args.out / "path.geojson", origin))
    write_summary(args.out, "route export", figures)
    print(f"exported {sum(counts.values())} messages -> {args.out}")
    return 0
