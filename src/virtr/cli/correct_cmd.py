"""``virtr correct``: re-teach a route in the metric frame of a first repeat (map correction)."""

from __future__ import annotations

import argparse

from virtr.cli.common import bounded_float, check_site_dir, path_arg
from virtr.correct.fit import FieldFitConfig


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``correct`` to the top-level parser."""
    p = sub.add_parser(
        "correct",
        help="map-correcting experience: fit the reconstruction's bend to a first repeat's "
        "metric map and re-teach the route there",
        description=(
            "Take a completed repeat of ROUTE recorded with `virtr repeat --record-map`, fit "
            "the smooth displacement field that bends its metric map (the LiDAR scans in the "
            "odometry frame) onto the reconstruction over the whole route, take the taught "
            "path back through it, and write the result as route NAME: the corrected path, the "
            "metric map as its cloud and a teach map built from them. Later repeats of NAME "
            "localize metrically against what the robot saw and drive where the taught path "
            "lies relative to the reconstruction's own geometry. Writes correction.json (the "
            "field, the fit, the estimated distortion per 25 m) and summary.json there."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--site", type=path_arg, required=True, help="site folder")
    p.add_argument("--route", required=True, help="the taught (reconstruction) route")
    p.add_argument(
        "--run", required=True, help="a completed repeat of it with --record-map (run id)"
    )
    p.add_argument("--name", default=None, help="the corrected route's name; None: ROUTE-corrected")
    p.add_argument(
        "--spacing",
        type=bounded_float(1.0, 100.0, "m"),
        default=10.0,
        help="node spacing of the displacement field, metres",
    )
    p.add_argument(
        "--strain-sigma",
        type=bounded_float(0.0, 0.2, ""),
        default=FieldFitConfig().strain_sigma,
        help="expected local strain of the map beyond one affine map of the whole route "
        "(0.005 = 0.5 %%; 0: no strain prior, only the bend's: for a metric map that sees "
        "structure all along, a map known to bend sharply)",
    )
    p.add_argument("--overwrite", action="store_true", help="replace an existing route NAME")
    p.set_defaults(func=run_correct_cmd)


def run_correct_cmd(args: argparse.Namespace) -> int:
    """Parse -> CorrectionConfig -> correct_route -> print and write its figures."""
    from virtr.cli.common import write_summary
    from virtr.core.config import replace_checked
    from virtr.correct.route import CorrectionConfig, correct_route

    site = check_site_dir(args.site)
    base = CorrectionConfig()
    cfg = replace_checked(
        base,
        fit=replace_checked(
            base.fit, spacing_m=args.spacing, strain_sigma=args.strain_sigma or None
        ),
    )
    res = correct_route(site, args.route, args.run, args.name, cfg, overwrite=args.overwrite)
    f = res.figures
    moved = f["path_moved_m"]
    print(
        f"corrected route {res.route_dir.name!r} from {args.route!r} run {args.run}: field of "
        f"{f['fit']['nodes']} nodes every {args.spacing:g} m, residual "
        f"{100 * f['fit']['residual_rms_m']:.1f} cm rms, {100 * f['fit']['inlier_fraction']:.0f} "
        f"% of the metric map paired; path moved {100 * moved['median']:.0f} cm median, "
        f"{100 * moved['max']:.0f} cm max -> {res.route_dir}"
    )
    for d in f["distortion"]:
        print(
            f"  {d['from_m']:6.1f}-{d['to_m']:6.1f} m: lateral {100 * d['lateral_shift_m']:+6.1f} "
            f"cm (max {100 * d['lateral_shift_max_m']:5.1f}), along "
            f"{100 * d['along_shift_m']:+6.1f} cm, scale {100 * d['scale_minus_1']:+5.2f} %, "
            f"nearest structure {d['structure_distance_max_m']:.0f} m"
            + ("  INTERPOLATED" if d["interpolated"] else "")
        )
    gap = f["interpolated"]
    if gap["stretches_m"]:
        where = ", ".join(f"{a:.0f}-{b:.0f} m" for a, b in gap["stretches_m"])
        print(
            f"  {gap['length_m']:.0f} m of the route ({where}) saw no structure (walls, kerbs, "
            f"trunks) within {gap['observed_within_m']:g} m: the correction there is "
            "interpolated from farther away and may err by more than elsewhere"
        )
    write_summary(
        res.route_dir,
        "correct",
        {k: v for k, v in f.items() if k != "teach_map"},
        config=cfg,
        inputs={"site": str(site), "route": args.route, "run": args.run},
    )
    return 0
