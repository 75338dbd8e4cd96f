"""``virtr sweep``: the repeat error as a function of the reconstruction's error model."""

from __future__ import annotations

import argparse
import time

from virtr.cli.common import ERROR_PRESET_NAMES, bounded_float, bounded_int, path_arg

MAX_GRID_POINTS = 1000
"""Most grid points of one sweep (each is a reconstruction, a teach and its repeats)."""
FIELD_BOUNDS = {
    "noise_sigma_m": (0.0, 10.0),
    "drift_amplitude_m": (0.0, 100.0),
    "drift_wavelength_m": (0.0, 100_000.0),
    "hole_radius_m": (0.0, 100.0),
    "point_spacing_m": (0.02, 10.0),
    "dsm_resolution_m": (0.02, 10.0),
}
"""Ranges (inclusive, metres) of the grid's length fields beyond the model backend's own
checks: a 1e308 m noise is valid for it but no map; finer than 2 cm samples >15 M points."""
MAX_FIELD_MAGNITUDE = 1e6
"""Any other field's values stay within +-this."""


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``sweep`` to the top-level parser."""
    from virtr.cli.experiment_cmd import (
        MAX_REPEATS,
        MAX_WORKERS,
        ROUTE_LENGTH,
        add_engine_options,
        add_force_teach_option,
    )

    p = sub.add_parser(
        "sweep",
        help="map-quality sweep: the repeat's true lateral RMSE over a grid of map error models",
        description=(
            "How good must the drone map be for <= 10 cm on this route? For every point of "
            "the grid over the model reconstruction's error model (noise, scale error, drift "
            "amplitude, ...: the parameters of `virtr reconstruct --backend model`), "
            "reconstruct the twin with those errors, teach the route over it and repeat it in "
            "the true world. The world and the LT&R baseline are made once and shared. Writes "
            "OUT/sweep/: sweep.csv/.md (true lateral RMSE per point), threshold.csv/.md (where "
            "the RMSE crosses the threshold), heatmap.png and report.md/.html. An interrupted "
            "sweep resumes where it stopped."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--out", type=path_arg, required=True, help="sweep folder")
    p.add_argument("--preset", default="parking", help="world preset")
    p.add_argument(
        "--route",
        default="default",
        help="'default' (the preset's default route) or a CSV of x,y waypoints in metres",
    )
    p.add_argument(
        "--route-length",
        type=ROUTE_LENGTH,
        default=None,
        help="teach only the first metres of the route (None: all of it)",
    )
    p.add_argument(
        "--grid",
        nargs="+",
        required=True,
        metavar="AXIS=V1,V2,...",
        help="axes: noise (noise_sigma_m, m), scale (scale_error, relative), drift "
        "(drift_amplitude_m, m), wavelength, holes, floaters, or any ModelBackendConfig field",
    )
    p.add_argument(
        "--repeats", type=bounded_int(1, MAX_REPEATS), default=1, help="repeats per grid point"
    )
    p.add_argument(
        "--error-preset",
        choices=ERROR_PRESET_NAMES,
        default="ideal",
        help="error preset the grid's values are set over",
    )
    p.add_argument(
        "--threshold",
        type=bounded_float(0.0, 10.0, "m", lo_open=True),
        default=0.10,
        help="lateral RMSE, m",
    )
    p.add_argument(
        "--threshold-axis", default=None, help="axis of the threshold surface (default: longest)"
    )
    p.add_argument("--no-ltr", action="store_true", help="skip the LT&R baseline")
    add_force_teach_option(p)
    p.add_argument("--lidar", default="os1-128", help="LiDAR model preset of teach and repeat")
    p.add_argument("--seed", type=int, default=0, help="seed of world, maps, pilot and repeats")
    p.add_argument(
        "--workers",
        type=bounded_int(1, MAX_WORKERS),
        default=2,
        help="parallel repeat processes (local engine)",
    )
    add_engine_options(p)
    p.set_defaults(func=run_sweep_cmd)


def _route(arg: str) -> tuple[tuple[float, float], ...]:
    """The waypoints of ``--route`` (empty: the preset's default route)."""
    if arg == "default":
        return ()
    from virtr.teach.waypoints import read_waypoints

    return tuple((float(x), float(y)) for x, y in read_waypoints(arg))


def run_sweep_cmd(args: argparse.Namespace) -> int:
    """Parse -> SweepConfig -> run_sweep -> write_sweep -> print the tables."""
    from virtr.cli.experiment_cmd import (
        check_experiment_inputs,
        check_resumable_out,
        progress_bar,
    )
    from virtr.core.config import replace_checked
    from virtr.core.errors import ConfigError
    from virtr.experiment.engine import make_engine
    from virtr.experiment.runner import ExperimentConfig, experiment_settings
    from virtr.experiment.sweep import SweepConfig, parse_grid, run_sweep
    from virtr.experiment.sweep_outputs import write_sweep
    from virtr.repeat.loop import RepeatConfig

    ex = ExperimentConfig(
        presets=(args.preset,),
        repeats=(args.repeats,),
        ltr=not args.no_ltr,
        teach_force=args.force_teach,
        error_preset=args.error_preset,
        route_xy_m=_route(args.route),
        route_length_m=args.route_length,
        workers=args.workers,
        seed=args.seed,
        repeat=replace_checked(RepeatConfig(), lidar_preset=args.lidar),
    )
    cfg = SweepConfig(grid=parse_grid(args.grid), experiment=ex, threshold_m=args.threshold)
    if args.threshold_axis is not None and args.threshold_axis not in [a for a, _ in cfg.grid]:
        raise ConfigError(f"--threshold-axis {args.threshold_axis!r} is not a --grid axis")
    check_grid(cfg, args.error_preset)
    check_experiment_inputs(args, ex.presets, args.repeats)
    if ex.route_xy_m:
        from virtr.cli.common import check_waypoints_inside
        from virtr.world.builder import WorldConfig
        from virtr.world.presets import build_scene

        x0, y0, x1, y1 = build_scene(args.preset, args.seed).extent_xy_m
        m = WorldConfig().margin_m
        check_waypoints_inside(ex.route_xy_m, (x0 - m, y0 - m, x1 + m, y1 + m))
    check_resumable_out(args.out, "sweep_config.json", experiment_settings(cfg), "sweep")
    t0 = time.perf_counter()
    engine = make_engine(args.engine, args.workers, args.ray_address)
    try:
        results, ltr = run_sweep(args.out, cfg, engine, progress=progress_bar)
    finally:
        engine.close()
    report = write_sweep(args.out, cfg, results, ltr, args.threshold_axis)
    print((report.parent / "sweep.md").read_text())
    print((report.parent / "threshold.md").read_text())
    print(f"report: {report} ({(time.perf_counter() - t0) / 60:.1f} min)")
    return 0


def check_grid(cfg: object, error_preset: str) -> None:
    """Every value of every axis finite and valid for the model backend, every point too, and
    at most MAX_GRID_POINTS points: refused before the world is built.

    Raises:
        ConfigError: names the axis and value (``--grid noise=-1: ...``).
    """
    import math

    from virtr.core.errors import ConfigError
    from virtr.reconstruct.error_presets import error_preset as preset

    grid = cfg.grid  # type: ignore[attr-defined]
    n = math.prod(len(v) for _, v in grid)
    if n > MAX_GRID_POINTS:
        raise ConfigError(
            f"--grid has {n} points (at most {MAX_GRID_POINTS}: each is a reconstruction, a "
            "teach and its repeats); give fewer values per axis"
        )

    def check(overrides: dict[str, float], what: str) -> None:
        try:
            preset(error_preset, **overrides)
        except ConfigError as exc:
            why = str(exc).removeprefix("invalid ModelBackendConfig: ")
            raise ConfigError(f"--grid {what}: {why}") from None
        except (TypeError, ValueError):
            raise ConfigError(f"--grid {what}: that field does not take a number") from None

    for axis, values in grid:
        field = cfg.field_of(axis)  # type: ignore[attr-defined]
        for v in values:
            if not math.isfinite(v):
                raise ConfigError(f"--grid {axis}={v}: give finite numbers")
            lo, hi = FIELD_BOUNDS.get(field, (-MAX_FIELD_MAGNITUDE, MAX_FIELD_MAGNITUDE))
            if not lo <= v <= hi:
                raise ConfigError(
                    f"--grid {axis}={v:g} is outside the allowed range {lo:g} <= x <= {hi:g}"
                )
            check({field: v}, f"{axis}={v:g}")
    for point in cfg.points:  # type: ignore[attr-defined]
        values = dict(zip((cfg.field_of(a) for a, _ in grid), point, strict=True))  # type: ignore[attr-defined]
        check(values, "point " + cfg.point_name(point))  # type: ignore[attr-defined]
