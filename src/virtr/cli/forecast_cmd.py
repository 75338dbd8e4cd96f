"""``virtr forecast``: predict a route's localization quality per stretch, before driving."""

from __future__ import annotations

import argparse
from pathlib import Path

from virtr.cli.common import positive_float, write_summary


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``forecast`` to the top-level parser."""
    p = sub.add_parser(
        "forecast",
        help="localizability forecast of a route from its teach map and the reconstruction",
        description=(
            "Before anyone drives: simulate OS1-128 scans from the reconstruction's mesh at the "
            "route's teach vertices (the robot's sensor height, the taught pose), register them "
            "to the submaps as the repeat does (from two opposite seeded start offsets), and "
            "classify each stretch as good or weak (the repeat will rely on odometry there: "
            "smallest Hessian eigenvalue under 1.25x the repeat's threshold, matched ratio <= "
            "0.45, a large expected lateral uncertainty, or a registration that does not come "
            "back). Writes "
            "forecast.json, forecast.geojson (WGS84) and forecast.png (over the orthophoto) "
            "into SITE/routes/ROUTE/forecast/ (atomically) and summary.json there."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--site", type=Path, required=True, help="site folder with SITE/recon")
    p.add_argument("--route", required=True, help="route name (with a teach map: virtr map)")
    p.add_argument(
        "--out", type=Path, default=None, help="output folder (default SITE/routes/ROUTE/forecast)"
    )
    p.add_argument("--stretch", type=positive_float, default=5.0, help="stretch length, metres")
    p.add_argument(
        "--spacing", type=positive_float, default=1.0, help="one simulated scan every this many m"
    )
    p.add_argument(
        "--max-lateral-sigma",
        type=positive_float,
        default=None,
        help="expected lateral 1-sigma above which a scan is weak, metres [0.05]",
    )
    p.add_argument("--lidar", default="os1-128", help="LiDAR model preset of the scans")
    p.add_argument("--seed", type=int, default=0, help="seed of the LiDAR noise and offsets")
    p.set_defaults(func=run_forecast_cmd)


def run_forecast_cmd(args: argparse.Namespace) -> int:
    """Parse -> ForecastConfig -> run_forecast -> write_forecast -> summary."""
    from virtr.core.config import replace_checked
    from virtr.forecast import ForecastConfig, forecast_dir, run_forecast, write_forecast

    cfg = ForecastConfig()
    cfg = replace_checked(
        cfg,
        stretch_length_m=args.stretch,
        sample_spacing_m=args.spacing,
        lidar_preset=args.lidar,
        seed=args.seed,
        max_lateral_sigma_m=args.max_lateral_sigma or cfg.max_lateral_sigma_m,
    )
    f = run_forecast(args.site, args.route, cfg)
    out = args.out or forecast_dir(args.site, args.route)
    write_forecast(f, out, args.site)
    weak = f.weak_stretches()
    figures = {
        "route_length_m": f.route_length_m,
        "num_stretches": len(f.stretches),
        "num_weak_stretches": len(weak),
        "weak_share": f.weak_share,
        "weak_stretches_m": [[s.start_m, s.end_m] for s in weak],
        "seconds": f.seconds,
    }
    write_summary(out, "forecast", figures, cfg)
    where = ", ".join(f"{s.start_m:.0f}-{s.end_m:.0f} m ({'/'.join(s.reasons)})" for s in weak)
    print(
        f"{args.route}: {len(weak)} of {len(f.stretches)} stretches weak "
        f"({f.weak_share * 100:.0f} % of {f.route_length_m:.0f} m)"
        + (f": {where}" if where else "")
        + f" -> {out}"
    )
    return 0
