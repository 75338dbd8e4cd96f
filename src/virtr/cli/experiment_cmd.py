"""``virtr experiment``: the paper's experiment in the twin, end to end, resumable."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from virtr.cli.common import (
    ERROR_PRESET_NAMES,
    MAX_SEED,
    bounded_float,
    bounded_int,
    check_output_dir,
    path_arg,
)

MAX_REPEATS = 1000
"""Most repeats of a route per preset (or per sweep point)."""
DEFAULT_REPEATS = 2
"""Repeats of each route of ``virtr experiment`` without --paper or --repeats."""
MAX_WORKERS = 256
"""Most parallel repeat processes of the local engine."""
ROUTE_LENGTH = bounded_float(5.0, 100_000.0, "m")
"""argparse type of ``--route-length``: a route shorter than 5 m leaves no teach path."""


def add_experiment_options(
    p: argparse.ArgumentParser,
    repeats: int | None,
    workers: int,
    route_length: float | None = None,
    error_preset: str = "ideal",
    correct: bool = False,
) -> None:
    """Options shared by ``experiment`` and ``demo``."""
    p.add_argument(
        "--error-preset",
        choices=ERROR_PRESET_NAMES,
        default=error_preset,
        help="error preset of the model reconstruction (virtr.reconstruct.error_presets)",
    )
    p.add_argument(
        "--repeats",
        type=bounded_int(1, MAX_REPEATS),
        default=repeats,
        help="repeats of each route" + (f" (default {repeats})" if repeats else ""),
    )
    p.add_argument(
        "--route-length",
        type=ROUTE_LENGTH,
        default=route_length,
        help="teach only the first metres of each default route (None: all of it)",
    )
    p.add_argument("--no-ltr", action="store_true", help="skip the LT&R baseline")
    add_force_teach_option(p)
    p.add_argument(
        "--correct",
        action=argparse.BooleanOptionalAction,
        default=correct,
        help="also correct the VirT&R route from its first repeat (recorded with --record-map; "
        "`virtr correct`) and repeat the corrected route: Table II's 'VirT&R corrected'",
    )
    p.add_argument(
        "--workers",
        type=bounded_int(1, MAX_WORKERS),
        default=workers,
        help="parallel repeat processes (local engine)",
    )
    p.add_argument("--lidar", default="os1-128", help="LiDAR model preset of teach and repeat")
    p.add_argument("--seed", type=int, default=0, help="seed of worlds, pilot and repeats")


def add_force_teach_option(p: argparse.ArgumentParser) -> None:
    """``--force-teach`` (``experiment``, ``demo`` and ``sweep``)."""
    p.add_argument(
        "--force-teach",
        action="store_true",
        help="teach over maps the drivability check refuses (noise that looks like slope or "
        "obstacles; `virtr teach --force`) instead of counting the teach as failed",
    )


def add_engine_options(p: argparse.ArgumentParser) -> None:
    """``--engine`` and ``--ray-address`` (``experiment`` and ``sweep``)."""
    p.add_argument(
        "--engine",
        choices=("local", "ray"),
        default="local",
        help="where stages and repeats run: this machine's processes, or Ray tasks "
        "(pip install 'virtr[cluster]'; same results)",
    )
    p.add_argument(
        "--ray-address",
        default=None,
        help="an existing Ray cluster (auto or HOST:PORT); default: a local Ray instance",
    )


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``experiment`` to the top-level parser."""
    p = sub.add_parser(
        "experiment",
        help="the paper's experiment: world -> recon -> virtual + LT&R teach -> repeats -> report",
        description=(
            "For each preset: ground-truth world with ground markings, reconstruction, virtual "
            "teach beside the markings over the reconstruction + teach map, LT&R teach by LiDAR "
            "in the true world, N repeats of each on repeat days (in parallel processes, or as "
            "Ray tasks with --engine ray: same results), then Table I / II, plots and an HTML "
            "report in OUT/evaluation. An interrupted run "
            "resumes where it stopped. --paper runs the paper's scale (four routes, 10, 10, 10 "
            "and 5 repeats, about 24 km of driving; with --preset, some of them)."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--out", type=path_arg, required=True, help="experiment folder (one site each)")
    p.add_argument(
        "--preset", action="append", default=None, help="world preset (repeatable; default parking)"
    )
    p.add_argument(
        "--backend", choices=("model", "sfm", "mvs"), default="model", help="reconstruction"
    )
    p.add_argument(
        "--paper",
        action="store_true",
        help="the paper's four routes and repeats (10, 10, 10, 5); with --preset, only those "
        "of its routes (each with the paper's repeats); not with --repeats",
    )
    add_experiment_options(p, repeats=None, workers=2)
    p.add_argument(
        "--no-virtr",
        action="store_true",
        help="skip VirT&R (reconstruction, virtual teach, its repeats): only the LT&R baseline",
    )
    add_engine_options(p)
    p.set_defaults(func=run_experiment_cmd)


def progress_bar(what: str, done: int, total: int, detail: str = "") -> None:
    """A one-line text progress bar on stderr (``detail``: km driven, ETA)."""
    width = 24
    fill = int(width * done / total) if total else width
    end = "\n" if done >= total else "\r"
    bar = f"[{'#' * fill}{'.' * (width - fill)}] {done}/{total}"
    sys.stderr.write(f"  {what:<28} {bar} {detail:<28}{end}")
    sys.stderr.flush()


def experiment_config(args: argparse.Namespace, presets: tuple[str, ...], repeats: tuple[int, ...]):  # noqa: ANN201
    """An ExperimentConfig from the shared options.

    Raises:
        InputError: ``--correct`` with ``--no-virtr``.
    """
    from virtr.core.config import replace_checked
    from virtr.core.errors import InputError
    from virtr.experiment.runner import ExperimentConfig
    from virtr.repeat.loop import RepeatConfig

    if args.correct and getattr(args, "no_virtr", False):
        raise InputError("--correct corrects the VirT&R route: drop --no-virtr, or --correct")
    return ExperimentConfig(
        presets=presets,
        repeats=repeats,
        ltr=not args.no_ltr,
        virtual=not getattr(args, "no_virtr", False),
        corrected=args.correct,
        teach_force=args.force_teach,
        backend=getattr(args, "backend", "model"),
        error_preset=getattr(args, "error_preset", "ideal"),
        route_length_m=args.route_length,
        workers=args.workers,
        seed=args.seed,
        repeat=replace_checked(RepeatConfig(), lidar_preset=args.lidar),
    )


def run_experiment_cmd(args: argparse.Namespace) -> int:
    """Parse -> ExperimentConfig -> run_experiment -> print Table II."""
    from virtr.core.errors import InputError
    from virtr.experiment.engine import make_engine
    from virtr.experiment.runner import PAPER, experiment_settings, run_experiment

    if args.paper:
        if args.repeats is not None:
            raise InputError(
                f"--paper runs the paper's repeats ({', '.join(map(str, PAPER.repeats))} per "
                "route); drop --repeats, or --paper"
            )
        presets, repeats = paper_subset(args.preset)
        cfg = experiment_config(args, presets, repeats)
    else:
        presets = tuple(args.preset or ["parking"])
        repeats = DEFAULT_REPEATS if args.repeats is None else args.repeats
        cfg = experiment_config(args, presets, tuple(repeats for _ in presets))
    check_experiment_inputs(args, cfg.presets, max(cfg.repeats))
    check_resumable_out(args.out, "experiment_config.json", experiment_settings(cfg), "experiment")
    t0 = time.perf_counter()
    engine = make_engine(args.engine, args.workers, args.ray_address)
    try:
        report = run_experiment(args.out, cfg, progress=progress_bar, engine=engine)
    finally:
        engine.close()
    print_results(args.out)
    print(f"report: {report} ({(time.perf_counter() - t0) / 60:.1f} min)")
    return 0


def paper_subset(presets: list[str] | None) -> tuple[tuple[str, ...], tuple[int, ...]]:
    """The paper's presets and repeats, or those of the ``--preset`` ones (in the paper's order).

    Raises:
        InputError: a preset is not one of the paper's.
    """
    from virtr.core.errors import InputError
    from virtr.experiment.runner import PAPER

    if presets and len(set(presets)) != len(presets):
        raise InputError("a --preset is given twice; give each preset once")
    wanted = set(presets or PAPER.presets)
    if unknown := sorted(wanted - set(PAPER.presets)):
        raise InputError(
            f"--paper runs the paper's routes ({', '.join(PAPER.presets)}); {', '.join(unknown)} "
            "is not one of them: drop that --preset, or --paper"
        )
    pairs = [(p, n) for p, n in zip(PAPER.presets, PAPER.repeats, strict=True) if p in wanted]
    return tuple(p for p, _ in pairs), tuple(n for _, n in pairs)


def print_results(out: Path) -> None:
    """Print an experiment's Table II and what failed (from OUT/evaluation)."""
    import json

    ev = out / "evaluation"
    print((ev / "table_ii.md").read_text())
    for note in json.loads((ev / "evaluation.json").read_text()).get("notes", []):
        print(f"note: {note}")


def check_experiment_inputs(
    args: argparse.Namespace, presets: tuple[str, ...], repeats: int
) -> None:
    """Presets (known, distinct), LiDAR, seeds and the Ray address, before anything is built.

    Raises:
        InputError, ConfigError: the option to fix is named.
    """
    import re

    from virtr.cli.common import check_lidar_preset
    from virtr.core.errors import InputError
    from virtr.world import PRESETS

    for name in presets:
        if name not in PRESETS:
            raise InputError(
                f"unknown world preset {name!r}; give --preset one of {', '.join(PRESETS)}"
            )
    if len(set(presets)) != len(presets):
        raise InputError("a --preset is given twice; give each preset once")
    check_lidar_preset(args.lidar)
    if args.seed + repeats > MAX_SEED:
        raise InputError(
            f"--seed {args.seed} with {repeats} repeats runs past the largest seed {MAX_SEED} "
            "(repeat k uses seed + 1 + k); give a smaller --seed"
        )
    address = getattr(args, "ray_address", None)
    if address is not None and not re.fullmatch(
        r"auto|(ray://)?[A-Za-z0-9_.-]+:[0-9]{1,5}", address
    ):
        raise InputError(
            f"--ray-address {address!r} is not 'auto' or HOST:PORT (e.g. 10.0.0.5:6379)"
        )
    if address not in (None, "auto") and getattr(args, "engine", "local") == "ray":
        import socket

        host, _, port = address.removeprefix("ray://").rpartition(":")
        try:
            socket.create_connection((host, int(port)), timeout=3.0).close()
        except (OSError, ValueError) as exc:
            raise InputError(
                f"--ray-address {address}: nothing answers there ({exc}); start the cluster "
                "(`ray start --head`) or give its address, or leave --ray-address out"
            ) from None


def _settings(d: object) -> object:
    """A config dict as JSON sees it, without ``workers`` (how many processes run it does not
    change what it makes)."""
    import json

    def drop(o: object) -> object:
        if isinstance(o, dict):
            return {k: drop(v) for k, v in o.items() if k != "workers"}
        if isinstance(o, list):
            return [drop(v) for v in o]
        return o

    return drop(json.loads(json.dumps(d, default=str)))


def check_resumable_out(
    out: Path, marker: str, config: dict, command: str, *, foreign_message: str | None = None
) -> Path:
    """Check OUT of a resumable run (experiment, sweep, demo) before anything is written.

    OUT may be new, empty, or an earlier run of ``command`` with the same settings (its
    ``marker`` file holds them, ``--workers`` aside): it resumes. Any other folder, and an
    earlier run with other settings (resuming would mix their results), is refused.

    Raises:
        InputError: empty path or a file in the way. DataError: OUT is not resumable, or is
            not writable.
    """
    import json

    from virtr.core.errors import DataError

    out = check_output_dir(out)
    if not (out.is_dir() and any(out.iterdir())):
        return out
    if not (out / marker).is_file():
        raise DataError(
            foreign_message
            or f"--out {out} holds files that no virtr {command} wrote; give a new folder "
            "with --out"
        )
    try:
        old = json.loads((out / marker).read_text())
    except (OSError, ValueError):
        old = None
    new = _settings(config)
    if not isinstance(old, dict) or _settings(old) != new:
        keys = sorted(
            k for k in set(new) | set(old if isinstance(old, dict) else {})
            if not isinstance(old, dict) or _settings(old).get(k) != new.get(k)
        )  # fmt: skip
        raise DataError(
            f"--out {out} holds a virtr {command} made with other settings "
            f"({', '.join(keys[:6]) or 'unreadable ' + marker}); resuming would mix their "
            "results: rerun with the same options, or give a new --out"
        )
    return out
