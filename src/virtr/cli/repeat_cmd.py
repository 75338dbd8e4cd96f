"""``virtr repeat``: repeat a taught route in the twin, closed loop, N times."""

from __future__ import annotations

import argparse
from pathlib import Path

from virtr.cli.common import (
    MAX_SEED,
    bounded_float,
    bounded_int,
    check_output_dir,
    check_site_dir,
    path_arg,
    require_route_map,
    seed_int,
    write_summary,
)
from virtr.repeat import RECORD_MAP_VOXEL_M

MAX_CRUISE_MPS = 1.5
"""The MPC's speed bound (VT&R3: |v| <= 1.5 m/s); a cruise above it is refused."""
MAX_REPEATS = 1000
"""Most repeats one command runs."""


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``repeat`` to the top-level parser."""
    p = sub.add_parser(
        "repeat",
        help="repeat a taught route in the twin: LiDAR localization against its submaps + MPC",
        description=(
            "Closed-loop repeat in the digital twin: the MuJoCo Warthog and the LiDAR model run "
            "in the site's ground-truth world on a repeat day (moved cars, pedestrians), while "
            "the robot localizes every scan against the route's teach map (virtual or LT&R) and "
            "an MPC keeps it on the taught path; a safety supervisor stops it when localization "
            "is lost, the path is left or the solver fails. Each repeat is a run folder "
            "SITE/runs/ROUTE/RUN-ID (log.npz, config.json, summary.json) and is appended to the "
            "route's pose graph."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--site", type=path_arg, required=True, help="site folder with SITE/truth")
    p.add_argument(
        "--route", required=True, help="route name (with SITE/routes/ROUTE/graph.sqlite)"
    )
    p.add_argument(
        "--repeats",
        type=bounded_int(1, MAX_REPEATS),
        default=1,
        help="number of repeats (seeds seed..)",
    )
    p.add_argument("--seed", type=seed_int, default=0, help="seed of the first repeat")
    p.add_argument(
        "--repeat-day",
        default=None,
        help="a saved repeat-day world (virtr world --repeat-day NAME); default: changes below",
    )
    p.add_argument(
        "--cars-moved",
        type=bounded_float(0.0, 1.0),
        default=0.2,
        help="share of parked cars moved, 0-1",
    )
    p.add_argument(
        "--pedestrians",
        type=bounded_int(0, 1000),
        default=3,
        help="people walking beside the route",
    )
    p.add_argument("--no-changes", action="store_true", help="repeat in the teach-day world")
    p.add_argument("--lidar", default="os1-128", help="LiDAR model preset")
    p.add_argument(
        "--cruise",
        type=bounded_float(0.0, MAX_CRUISE_MPS, "m/s", lo_open=True),
        default=1.0,
        help=f"cruise speed, m/s (at most the MPC's bound, {MAX_CRUISE_MPS:g})",
    )
    p.add_argument(
        "--max-duration",
        type=bounded_float(0.0, 1e6, "s", lo_open=True),
        default=None,
        help="simulated time limit, s",
    )
    p.add_argument(
        "--engine",
        choices=("point_to_plane", "gicp", "vgicp"),
        default="point_to_plane",
        help="registration engine of odometry and localization",
    )
    p.add_argument(
        "--compute-latency",
        type=bounded_float(0.0, 10.0, "s"),
        default=None,
        help="s from the end of a sweep until its command acts (default: one LiDAR period, "
        "0.1; 0: an instant robot)",
    )
    p.add_argument(
        "--command-delay",
        type=bounded_float(0.0, 1.0, "s"),
        default=None,
        help="s a command takes to hold once given (the base's lag): the MPC plans from where "
        "the last command will have taken the robot (default: TrackerConfig's)",
    )
    p.add_argument(
        "--lidar-in-process",
        action="store_true",
        help="cast the LiDAR in this process (slower; the same scans)",
    )
    p.add_argument(
        "--wheel-odometry",
        action="store_true",
        help="the Warthog's wheel odometry as the motion prior (default: constant velocity); "
        "with it the odometry corrects only the pose directions a scan observes",
    )
    p.add_argument(
        "--localization",
        choices=("auto", "deformable", "metric", "rigid"),
        default="auto",
        help="deformable: the map's local strain is estimated with the pose and localizations "
        "are fused with the odometry (for drone maps); metric: rigid registration fused with "
        "the odometry (LiDAR maps, near-metric reconstructions); rigid: the paper's "
        "registration; auto: metric for a LiDAR map or a reconstruction whose declared error "
        "model strains it by < 0.5 %%, else deformable (the run summary says which and why)",
    )
    p.add_argument(
        "--map-sigma",
        type=bounded_float(0.0, 10.0, "m"),
        default=None,
        help="the map's local error that no scan can see, m: widens the robot's reported "
        "lateral uncertainty (default 0.05; ~0.10-0.15 for a typical drone map)",
    )
    p.add_argument(
        "--strain-sigma",
        type=bounded_float(0.0, 0.2, "", lo_open=True),
        default=None,
        help="deformable localization: the map's expected local strain (0.01 = 1 %%) that "
        "starts its prior (default 0.03, then learnt along the route)",
    )
    add_record_map_option(p)
    p.add_argument("--no-graph", action="store_true", help="do not append the run to the graph")
    p.set_defaults(func=run_repeat_cmd)


def add_record_map_option(p: argparse.ArgumentParser) -> None:
    """``--record-map`` of ``virtr repeat`` and ``virtr robot repeat``."""
    p.add_argument(
        "--record-map",
        action="store_true",
        help=f"also save the scans' points in the odometry frame ({RECORD_MAP_VOXEL_M:g} m "
        "voxels) as the run's metric_map.ply: the first pass that `virtr correct` fits the "
        "reconstruction to",
    )


def run_repeat_cmd(args: argparse.Namespace) -> int:
    """Parse -> RepeatConfig -> run_repeat x N -> summaries."""
    from virtr.core.config import replace_checked
    from virtr.core.errors import InputError
    from virtr.repeat.loop import RepeatConfig, run_repeat
    from virtr.sensors.wheel_odometry import WheelOdometryConfig
    from virtr.world.changes import RepeatDayConfig

    if args.repeats < 1:
        raise InputError(f"--repeats must be >= 1, got {args.repeats}")
    if args.seed + args.repeats - 1 > MAX_SEED:
        raise InputError(
            f"--seed {args.seed} with --repeats {args.repeats} runs past the largest seed "
            f"{MAX_SEED}; give a smaller --seed"
        )
    if args.repeat_day is not None:  # its changes are the saved day's: nothing to apply
        given = [
            f"--{k.replace('_', '-')}"
            for k, default in (("no_changes", False), ("cars_moved", 0.2), ("pedestrians", 3))
            if getattr(args, k) != default
        ]
        if given:
            raise InputError(
                f"--repeat-day {args.repeat_day} repeats in that saved world, so {', '.join(given)}"
                " would be ignored; drop them, or drop --repeat-day to apply them to the "
                "teach-day world"
            )
    site = _check_inputs(args)

    base = RepeatConfig()
    est = base.estimator
    chain = est.chain
    if args.map_sigma is not None:
        chain = replace_checked(chain, map_error_sigma_m=args.map_sigma)
    if args.strain_sigma is not None:
        chain = replace_checked(
            chain, deformation=replace_checked(chain.deformation, strain_sigma=args.strain_sigma)
        )
    est = replace_checked(est, chain=chain)
    est = replace_checked(
        est,
        odometry=replace_checked(
            est.odometry,
            registration=replace_checked(est.odometry.registration, engine=args.engine),
        ),
        chain=replace_checked(
            est.chain, registration=replace_checked(est.chain.registration, engine=args.engine)
        ),
    )
    changes = RepeatDayConfig(
        cars_moved_fraction=0.0 if args.no_changes else args.cars_moved,
        pedestrians=0 if args.no_changes else args.pedestrians,
    )
    rows = []
    for k in range(args.repeats):
        cfg = replace_checked(
            base,
            lidar_preset=args.lidar,
            repeat_day=args.repeat_day,
            changes=changes,
            seed=args.seed + k,
            max_duration_s=args.max_duration,
            append_to_graph=not args.no_graph,
            compute_latency_s=base.compute_latency_s
            if args.compute_latency is None
            else args.compute_latency,
            lidar_process=not args.lidar_in_process,
            wheel_odometry=WheelOdometryConfig() if args.wheel_odometry else None,
            estimator=est,
            localization=args.localization,
            speed=replace_checked(base.speed, cruise_speed_mps=args.cruise),
            tracker=base.tracker
            if args.command_delay is None
            else replace_checked(base.tracker, command_delay_s=args.command_delay),
            record_map_voxel_m=RECORD_MAP_VOXEL_M if args.record_map else None,
        )
        res = run_repeat(site, args.route, cfg)
        s = res.summary
        true = s.get("true_lateral_rmse_m")
        state = "completed" if res.completed else "NOT completed: " + s["stop_reason"]
        print(
            f"{res.run_id}: {state}"
            f" ({s['localization']['mode']} localization)"
            f"; {s['duration_s']:.0f} s, localized {s['localized_fraction'] * 100:.0f} %, "
            f"lateral RMSE est {s['estimated_lateral_rmse_m'] * 100:.1f} cm"
            + (f", true {true * 100:.1f} cm" if true is not None else "")
            + (
                f", inside its own 95 % band {s['lateral_band95_coverage'] * 100:.0f} %"
                if s.get("lateral_band95_coverage") is not None
                else ""
            )
            + f", {s['real_time_factor']:.1f}x real time -> {res.run_dir}"
        )
        rows.append({"run_id": res.run_id, **s})
    write_summary(site / "runs" / args.route, "repeat", {"runs": rows})
    failed = [r["run_id"] for r in rows if not r["completed"]]
    if failed:
        import sys

        print(
            f"virtr repeat: {len(failed)} of {len(rows)} repeats did not complete the route "
            f"({', '.join(failed)}); see each run's summary.json for why",
            file=sys.stderr,
        )
    return 2 if failed else 0


def _check_inputs(args: argparse.Namespace) -> Path:
    """Everything that can be checked before the first simulated second: the site, the
    route's map, the repeat day, the LiDAR preset and that the run folder can be written."""
    from virtr.core.errors import DataError

    site = check_site_dir(args.site)
    require_route_map(site, args.route)
    if not (site / "truth" / "world.json").is_file():
        raise DataError(
            f"{site} has no ground-truth world (SITE/truth): `virtr repeat` runs in the twin; "
            "on recorded scans use `virtr replay`"
        )
    if args.repeat_day is not None:
        from virtr.world.store import missing_repeat_day, world_dir

        if not (world_dir(site, args.repeat_day) / "world.json").is_file():
            raise DataError(missing_repeat_day(site, args.repeat_day))
    from virtr.sensors.lidar_config import lidar_preset

    lidar_preset(args.lidar)
    check_output_dir(site / "runs" / args.route, "--site")
    return site
