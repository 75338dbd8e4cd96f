"""``virtr export gazebo``: the site as a Gazebo world (SDF + meshes)."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``export`` (with its formats) to the top-level parser."""
    p = sub.add_parser(
        "export",
        help="export a site for other tools (gazebo)",
        description="Export a site's reconstruction for other tools.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    fmt = p.add_subparsers(dest="export_format", metavar="FORMAT", required=True)
    g = fmt.add_parser(
        "gazebo",
        help="an SDF world of SITE/recon for Gazebo (gz-sim or classic)",
        description=(
            "Write OUT/world.sdf with the reconstruction's mesh as visual (textured with the "
            "orthophoto), a simplified collision mesh and ENU spherical coordinates at the "
            "site's geo origin (site.json), so that a route driven in Gazebo and recorded in a "
            "ROS 2 bag imports back in the site frame. Without a reconstructed mesh the DSM is "
            "meshed. Writes OUT/summary.json."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    g.add_argument("--site", type=Path, required=True, help="site folder with SITE/recon")
    g.add_argument("--out", type=Path, default=None, help="output folder (SITE/export/gazebo)")
    g.add_argument("--world-name", default="virtr_site", help="SDF world name")
    g.add_argument(
        "--visual-triangles", type=int, default=1_000_000, help="decimate the visual above this"
    )
    g.add_argument(
        "--collision-triangles", type=int, default=50_000, help="triangles of the collision mesh"
    )
    g.set_defaults(func=run_export_gazebo)


def run_export_gazebo(args: argparse.Namespace) -> int:
    """Parse -> GazeboExportConfig -> load SITE/recon -> write_gazebo_world -> summary."""
    from virtr.cli.common import write_summary
    from virtr.io.gazebo import GazeboExportConfig, grid_mesh, write_gazebo_world
    from virtr.io.orthophoto import load_orthophoto
    from virtr.io.site import site_geo_origin
    from virtr.reconstruct.products import load_recon

    cfg = GazeboExportConfig(world_name=args.world_name,
                             visual_max_triangles=args.visual_triangles,
                             collision_max_triangles=args.collision_triangles)  # fmt: skip
    geo = site_geo_origin(args.site)
    recon = load_recon(args.site)
    if recon.recon.mesh is not None:
        v, f, source = recon.recon.mesh.vertices_m, recon.recon.mesh.triangles, "mesh.ply"
    else:
        hf = recon.heightfield
        v, f = grid_mesh(hf.origin_xy_m, hf.resolution_m, hf.surface_z_m)
        source = "heightfield.npz (DSM grid)"
    out = args.out or Path(args.site) / "export" / "gazebo"
    write_gazebo_world(out, v, f, geo, load_orthophoto(Path(args.site) / "recon"), cfg)
    figures = {"source": source, "source_triangles": len(f), "geo_origin": list(geo)}
    write_summary(out, "export gazebo", figures, cfg)
    print(f"Gazebo world -> {out / 'world.sdf'} (from {source}, {len(f):,} triangles)")
    return 0
