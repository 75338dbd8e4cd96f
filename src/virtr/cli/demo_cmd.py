"""``virtr demo``: the built-in default job, a reduced paper experiment on one preset.

World with ground markings -> ``model`` reconstruction (error preset ``photogrammetry``, the
measured errors of virtr's SfM + MVS) -> virtual teach beside the markings + teach map -> LT&R
teach by LiDAR -> the map-correcting experience (VirT&R's first repeat records its metric map,
``virtr correct`` re-teaches the route in it; ``--no-correct`` skips it) -> 2 repeats of each
route on a repeat day -> Table II and an HTML report. Rerunning it resumes (finished stages are
kept); ``--fresh`` starts over.
"""

from __future__ import annotations

import argparse
import shutil
import time
from pathlib import Path

from virtr.cli.common import MAX_SEED, check_output_dir, path_arg, write_summary
from virtr.cli.experiment_cmd import (
    add_experiment_options,
    check_experiment_inputs,
    check_resumable_out,
    experiment_config,
    print_results,
    progress_bar,
)


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``demo`` to the top-level parser."""
    p = sub.add_parser(
        "demo",
        help="the built-in demo: a reduced VirT&R vs LT&R experiment on one preset (~6 min)",
        description=(
            "A reduced version of the paper's experiment on PRESET: ground-truth world with "
            "markings, modelled reconstruction, virtual teach over it beside the markings, "
            "teach map, LT&R teach by LiDAR in the true world, the VirT&R route corrected from "
            "its first repeat's metric map (--no-correct skips it), then REPEATS closed-loop "
            "repeats of each in the twin on a repeat day (moved cars, pedestrians). Prints the "
            "Table II-style table and the path of OUT/evaluation/report.html."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument(
        "--out",
        type=path_arg,
        default=Path("demo_out"),
        help="output folder (a new one, or an earlier demo's to resume it)",
    )
    p.add_argument("--preset", default="parking", help="world preset")
    p.add_argument(
        "--fresh",
        action="store_true",
        help="delete OUT first instead of resuming (only an earlier demo's or experiment's OUT)",
    )
    add_experiment_options(
        p, repeats=2, workers=2, route_length=150.0, error_preset="photogrammetry", correct=True
    )
    p.set_defaults(func=run_demo)


def run_demo(args: argparse.Namespace) -> int:
    """Reduced experiment -> Table II on stdout, report path, OUT/summary.json."""
    from virtr.experiment.runner import run_experiment

    _check_inputs(args)
    cfg = experiment_config(args, (args.preset,), (args.repeats,))
    check_experiment_inputs(args, cfg.presets, args.repeats)
    if not args.fresh:  # resuming: only an earlier run with the same settings
        from virtr.experiment.runner import experiment_settings

        check_resumable_out(args.out, "experiment_config.json", experiment_settings(cfg), "demo")
    if args.fresh and args.out.exists():
        shutil.rmtree(args.out)
    t0 = time.perf_counter()
    print(
        f"virtr demo: {args.preset}, {args.repeats} repeats each of VirT&R and LT&R"
        + (", and of VirT&R corrected from VirT&R's first" if args.correct else "")
        + ("" if args.route_length is None else f" over the first {args.route_length:.0f} m")
    )
    report = run_experiment(args.out, cfg, progress=progress_bar)
    print_results(args.out)
    minutes = (time.perf_counter() - t0) / 60
    print(f"report: {report} ({minutes:.1f} min)")
    write_summary(args.out, "demo", {"report": str(report), "minutes": minutes}, cfg)
    return 0


def _check_inputs(args: argparse.Namespace) -> None:
    """The preset, the counts, the seed and OUT, before anything is built or deleted.

    OUT may be new, empty, or an earlier demo's or experiment's (it holds
    ``experiment_config.json``: the demo resumes it, or ``--fresh`` deletes it); any other
    folder is refused, so neither resuming nor ``--fresh`` ever touches someone else's files.
    """
    from virtr.core.errors import DataError, InputError
    from virtr.world import PRESETS

    if args.preset not in PRESETS:
        raise InputError(
            f"unknown world preset {args.preset!r}; give --preset one of {', '.join(PRESETS)}"
        )
    for name in ("repeats", "workers"):
        if getattr(args, name) < 1:
            raise InputError(f"--{name} must be >= 1, got {getattr(args, name)}")
    if not 0 <= args.seed <= MAX_SEED:
        raise InputError(f"--seed must be a whole number 0..{MAX_SEED}, got {args.seed}")
    out = check_output_dir(args.out)
    if out.is_dir() and any(out.iterdir()) and not (out / "experiment_config.json").is_file():
        raise DataError(
            f"--out {out} holds files that no virtr demo wrote; "
            + ("--fresh would delete them; " if args.fresh else "")
            + "give a new folder with --out"
        )
