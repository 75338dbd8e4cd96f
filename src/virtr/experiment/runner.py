"""The paper's experiment in the twin, end to end, resumable.

For each preset, in ``OUT/<preset>/`` (a site folder):

1. world: the preset's ground-truth world with ground markings beside its default route;
2. reconstruction (backend ``model`` by default; ``sfm``/``mvs`` survey the site first);
3. virtual teach: the waypoint pilot over the RECONSTRUCTION, driving beside the markings
   (route ``virtr``), then its teach map from the reconstruction cloud;
4. LT&R teach: the route driven by LiDAR in the true world (route ``ltr``), the baseline;
5. repeats of both on repeat days (moved cars, pedestrians), in parallel worker processes;
6. evaluation: Table I / II, plots, one HTML report in ``OUT/evaluation``.

Each finished stage is recorded in ``OUT/<preset>/experiment.json``; a rerun skips what is done
(a repeat is done when its run folder exists), so an interrupted experiment resumes.

A stage or repeat that fails with a virtr error (e.g. the LT&R teach on a feature-poor site,
where the LiDAR odometry refuses sweep after sweep) does not end the experiment: the failure
and its reason go into ``experiment.json`` (key ``_failed``) and the report's notes, what
depends on it is skipped, and everything else runs (a rerun tries the failed parts again).
"""

from __future__ import annotations

import json
import multiprocessing
import os
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from virtr.core.config import config_to_dict
from virtr.core.errors import ConfigError, DataError, VirtrError
from virtr.io.atomic import write_json
from virtr.repeat.loop import RepeatConfig

VIRTUAL_ROUTE = "virtr"
LTR_ROUTE = "ltr"
FAILED = "_failed"
"""Key of ``experiment.json`` that holds what failed and why."""

Progress = Callable[[str, int, int], None]
"""Called as ``progress(what, done, total)`` when a step advances."""


def _no_progress(what: str, done: int, total: int) -> None:
    """The do-nothing progress side channel."""


@dataclass(frozen=True)
class ExperimentConfig:
    """What to run (the defaults are a reduced experiment; :data:`PAPER` is the full one)."""

    presets: tuple[str, ...] = ("parking",)
    """World presets (one site, two routes each)."""
    repeats: tuple[int, ...] = (2,)
    """Repeats of each route per preset (same length as ``presets``)."""
    ltr: bool = True
    """Also teach and repeat the LT&R baseline."""
    backend: str = "model"
    """Reconstruction backend: ``model`` (fast error model), ``sfm`` or ``mvs``."""
    route_length_m: float | None = None
    """Teach only the first metres of the default route (None: all of it), m."""
    marker_offset_m: float = 1.0
    """The pilot drives with the markings this far to its left, m (the markers sit there)."""
    marker_spacing_m: float = 10.0
    """Ground markings every this many metres along the route, m."""
    workers: int = 2
    """Parallel repeat processes."""
    seed: int = 0
    """Seed of worlds, reconstruction, pilot; repeat k of a route uses seed + 1 + k."""
    repeat: RepeatConfig = field(default_factory=RepeatConfig)
    """Repeat options (LiDAR, repeat-day changes, estimator, controller)."""

    def __post_init__(self) -> None:
        if len(self.repeats) != len(self.presets) or min(self.repeats, default=0) < 1:
            raise ConfigError("give one repeat count >= 1 per preset")
        if self.workers < 1:
            raise ConfigError("workers must be >= 1")
        if self.backend not in ("model", "sfm", "mvs"):
            raise ConfigError(f"backend must be model, sfm or mvs, got {self.backend!r}")


PAPER = ExperimentConfig(presets=("parking", "dome", "campus", "grassy"), repeats=(10, 10, 10, 5))
"""The paper's scale: four routes, 10, 10, 10 and 5 repeats of each modality."""


@dataclass
class _Stages:
    path: Path
    done: dict[str, Any]

    @classmethod
    def load(cls, site: Path) -> _Stages:
        p = site / "experiment.json"
        return cls(p, json.loads(p.read_text()) if p.is_file() else {})

    def mark(self, stage: str, figures: dict[str, Any] | None = None) -> None:
        self.done[stage] = figures or {}
        self.done.get(FAILED, {}).pop(stage, None)
        write_json(self.path, self.done)

    def fail(self, what: str, reason: str) -> None:
        self.done.setdefault(FAILED, {})[what] = reason
        write_json(self.path, self.done)

    @property
    def failed(self) -> dict[str, str]:
        """What failed (stage, or ``route/run-id``) -> why."""
        return dict(self.done.get(FAILED, {}))


def _world(site: Path, preset: str, cfg: ExperimentConfig) -> dict:
    from virtr.core import path as P
    from virtr.world import build_world, place_markers, save_world

    world = build_world(preset, cfg.seed)
    route = world.default_route_xy_m
    if cfg.route_length_m is not None:
        dense = P.resample(route, 0.5)
        route = dense[P.cumulative_arc_length(dense) <= cfg.route_length_m]
    world = place_markers(world, cfg.marker_offset_m, cfg.marker_spacing_m, route_xy_m=route)
    save_world(world, site)
    return {"route_length_m": float(P.arc_length(route)), "markers": len(world.markers)}


def _route_xy(site: Path, cfg: ExperimentConfig):  # noqa: ANN202 (ndarray)
    import numpy as np

    from virtr.core import path as P
    from virtr.teach.pilot import truth_meta

    route = np.asarray(truth_meta(site)["default_route_xy_m"], float).reshape(-1, 2)
    if cfg.route_length_m is not None:
        dense = P.resample(route, 0.5)
        route = dense[P.cumulative_arc_length(dense) <= cfg.route_length_m]
    return route


def _reconstruct(site: Path, cfg: ExperimentConfig) -> dict:
    if cfg.backend == "model":
        from virtr.reconstruct.model_backend import run_model_backend

        return run_model_backend(site, seed=cfg.seed).figures
    from virtr.reconstruct.mvs import run_mvs
    from virtr.reconstruct.sfm import run_sfm
    from virtr.survey.run import SurveyConfig, run_survey

    run_survey(site, SurveyConfig())
    run_sfm(site)
    if cfg.backend == "mvs":
        run_mvs(site)
    return {"backend": cfg.backend}


def _virtual_teach(site: Path, cfg: ExperimentConfig) -> dict:
    from virtr.teach.pilot import PilotConfig, teach_route
    from virtr.teach.route_map import build_route_map

    res = teach_route(
        site,
        VIRTUAL_ROUTE,
        _route_xy(site, cfg),
        PilotConfig(marker_offset_m=cfg.marker_offset_m, seed=cfg.seed),
    )
    report = build_route_map(site, VIRTUAL_ROUTE)
    return {**res.figures, "teach_map": report.to_dict()}


def _ltr_teach(site: Path, cfg: ExperimentConfig) -> dict:
    from virtr.teach.lidar_teach import LidarTeachConfig, teach_route_lidar
    from virtr.teach.pilot import PilotConfig

    lcfg = LidarTeachConfig(pilot=PilotConfig(seed=cfg.seed), lidar_preset=cfg.repeat.lidar_preset)
    return teach_route_lidar(site, LTR_ROUTE, _route_xy(site, cfg), lcfg).figures


def _one_repeat(site: str, route: str, run_id: str, rcfg: RepeatConfig) -> dict:
    """Worker: one repeat (its own process; returns the summary)."""
    from virtr.repeat.loop import run_repeat

    return run_repeat(site, route, rcfg, run_id=run_id).summary


def _repeats(
    site: Path, routes: list[str], n: int, cfg: ExperimentConfig, st: _Stages, progress: Progress
) -> None:
    import dataclasses

    jobs = []
    for route in routes:
        for k in range(n):
            run_id = f"repeat-{k + 1:03d}"
            if not (site / "runs" / route / run_id / "summary.json").is_file():
                rc = dataclasses.replace(cfg.repeat, seed=cfg.seed + 1 + k)
                jobs.append((str(site), route, run_id, rc))
    total, done = len(jobs), 0
    progress(f"{site.name}: repeats", done, total)
    if not jobs:
        return

    def finished(job: tuple, error: VirtrError | None) -> None:
        nonlocal done
        name = f"{job[1]}/{job[2]}"
        if error is None:
            st.mark(name, {})
        else:
            st.fail(name, f"{type(error).__name__}: {error}")
        done += 1
        progress(f"{site.name}: repeats", done, total)

    if cfg.workers == 1:
        for j in jobs:
            try:
                _one_repeat(*j)
                finished(j, None)
            except VirtrError as e:
                finished(j, e)
        return
    # spawn, not fork: the parent has OpenMP/BLAS threads that a forked child would deadlock on
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(cfg.workers, total), mp_context=ctx) as pool:
        futures = {pool.submit(_one_repeat, *j): j for j in jobs}
        for f in as_completed(futures):
            try:
                f.result()
                finished(futures[f], None)
            except VirtrError as e:
                finished(futures[f], e)


_NEEDS = {
    "reconstruction": ("world",),
    "virtual_teach": ("world", "reconstruction"),
    "ltr_teach": ("world",),
}
"""The stages each stage builds on (a failed one skips those after it)."""
_ROUTE_STAGE = {VIRTUAL_ROUTE: "virtual_teach", LTR_ROUTE: "ltr_teach"}


def run_experiment(
    out_dir: str | os.PathLike[str],
    config: ExperimentConfig | None = None,
    progress: Progress = _no_progress,
) -> Path:
    """Run (or resume) the experiment (module recipe); returns the report's path."""
    from virtr.evaluate.outputs import write_evaluation
    from virtr.evaluate.runs import evaluate_route

    cfg = config or ExperimentConfig()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "experiment_config.json", config_to_dict(cfg))
    evaluations, notes = [], []
    for preset, n in zip(cfg.presets, cfg.repeats, strict=True):
        site = out / preset
        site.mkdir(parents=True, exist_ok=True)
        st = _Stages.load(site)
        steps: list[tuple[str, Callable[..., dict], tuple]] = [
            ("world", _world, (site, preset, cfg)),
            ("reconstruction", _reconstruct, (site, cfg)),
            ("virtual_teach", _virtual_teach, (site, cfg)),
        ]
        if cfg.ltr:
            steps.append(("ltr_teach", _ltr_teach, (site, cfg)))
        for k, (name, fn, fargs) in enumerate(steps):
            progress(f"{preset}: {name}", k, len(steps))
            if name in st.done or any(d not in st.done for d in _NEEDS.get(name, ())):
                continue
            t0 = time.perf_counter()
            try:
                figures = fn(*fargs)
            except VirtrError as e:
                st.fail(name, f"{type(e).__name__}: {e}")
                continue
            st.mark(name, {"wall_s": time.perf_counter() - t0, **_jsonable(figures)})
        progress(f"{preset}: teach", len(steps), len(steps))
        routes = [VIRTUAL_ROUTE] + ([LTR_ROUTE] if cfg.ltr else [])
        routes = [r for r in routes if _ROUTE_STAGE[r] in st.done]
        _repeats(site, routes, n, cfg, st, progress)
        for route in routes:
            try:
                evaluations.append(evaluate_route(site, route, label=preset))
            except VirtrError as e:  # e.g. every repeat of the route failed
                st.fail(f"{route}/evaluation", f"{type(e).__name__}: {e}")
        notes += [f"{preset} {what} FAILED: {why}" for what, why in st.failed.items()]
    if not evaluations:
        raise DataError(
            "the experiment has nothing to evaluate: " + "; ".join(notes or ["no routes"])
        )
    return write_evaluation(evaluations, out / "evaluation", title="virtr experiment", notes=notes)


def _jsonable(d: dict) -> dict:
    return json.loads(json.dumps(d, default=lambda o: getattr(o, "tolist", lambda: str(o))()))
