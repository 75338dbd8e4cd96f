"""The paper's experiment in the twin, end to end, resumable.

For each preset, in ``OUT/<preset>/`` (a site folder):

1. world: the preset's ground-truth world with ground markings beside its default route;
2. reconstruction (backend ``model`` by default; ``sfm``/``mvs`` survey the site first);
3. virtual teach: the waypoint pilot over the RECONSTRUCTION, driving beside the markings
   (route ``virtr``), then its teach map from the reconstruction cloud;
4. LT&R teach: the route driven by LiDAR in the true world (route ``ltr``), the baseline;
5. with ``corrected``, a map-correcting experience (:mod:`virtr.correct`): the VirT&R route's
   first repeat records its metric map (``first_pass``), the route is corrected from it
   (``correction``: route ``virtr-corrected``) and repeated like the others;
6. repeats of every route on repeat days (moved cars, pedestrians);
7. evaluation: Table I / II, plots, one HTML report in ``OUT/evaluation``.

Stages and repeats run on an engine (:mod:`virtr.experiment.engine`): ``local`` (stages here,
repeats in parallel worker processes) or ``ray`` (each one a Ray task); with the same seeds
both write the same files. Each stage runs as a batch over all presets, then all repeats.

Each finished stage is recorded in ``OUT/<preset>/experiment.json``; a rerun skips what is done
(a repeat is done when its run folder exists), so an interrupted experiment resumes.

A stage or repeat that fails with a virtr error (e.g. the LT&R teach on a feature-poor site,
where the LiDAR odometry refuses sweep after sweep) does not end the experiment: the failure
and its reason go into ``experiment.json`` (key ``_failed``) and the report's notes, what
depends on it is skipped, and everything else runs (a rerun tries the failed parts again).
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from virtr.core.config import config_to_dict
from virtr.core.errors import ConfigError, DataError, VirtrError
from virtr.experiment.engine import Engine, Job, Outcome, StageProgress
from virtr.io.atomic import write_json
from virtr.repeat import RECORD_MAP_VOXEL_M
from virtr.repeat.loop import RepeatConfig

VIRTUAL_ROUTE = "virtr"
LTR_ROUTE = "ltr"
CORRECTED_ROUTE = "virtr-corrected"
FIRST_PASS_RUN = "repeat-001"
"""The VirT&R repeat that records the metric map the route is corrected from (the first of
the route's repeats, with its seed: the corrected route's repeats are then paired with the
others')."""
FAILED = "_failed"
"""Key of ``experiment.json`` that holds what failed and why."""

Progress = Callable[[str, int, int, str], None]
"""Called as ``progress(what, done, total, detail)`` when a batch advances (``detail``: km
driven and an ETA, or "")."""


def _no_progress(what: str, done: int, total: int, detail: str = "") -> None:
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
    virtual: bool = True
    """Reconstruct, teach and repeat VirT&R (False: only the LT&R baseline, e.g. to run a
    baseline's repeats on another machine)."""
    corrected: bool = False
    """Also correct the VirT&R route from its first repeat and repeat the corrected route
    (``virtr repeat --record-map`` then ``virtr correct``: Table II's ``VirT&R corrected``)."""
    backend: str = "model"
    """Reconstruction backend: ``model`` (fast error model), ``sfm`` or ``mvs``."""
    error_preset: str = "ideal"
    """Error preset of the ``model`` backend (``ideal``, ``photogrammetry``,
    ``photogrammetry-simple-radial``, ``nerf``:
    :mod:`virtr.reconstruct.error_presets`, each measured); the demo uses photogrammetry."""
    route_xy_m: tuple[tuple[float, float], ...] = ()
    """Waypoints (x, y) of the route in the world frame, m (empty: the preset's default route)."""
    route_length_m: float | None = None
    """Teach only the first metres of the route (None: all of it), m."""
    teach_force: bool = False
    """Teach the virtual route even where the drivability checks on the reconstruction refuse
    it (``virtr teach --force``; a sweep's noisy maps look steep or cluttered)."""
    marker_offset_m: float = 1.0
    """The pilot drives with the markings this far to its left, m (the markers sit there)."""
    marker_spacing_m: float = 10.0
    """Ground markings every this many metres along the route, m."""
    recon_overrides: tuple[tuple[str, float], ...] = ()
    """Fields of the model backend's error model set over the error preset, as (name, value)
    pairs, e.g. ``(("noise_sigma_m", 0.1),)`` (``virtr sweep``'s grid points)."""
    workers: int = 2
    """Parallel repeat processes of the local engine."""
    seed: int = 0
    """Seed of worlds, reconstruction, pilot; repeat k of a route uses seed + 1 + k."""
    repeat: RepeatConfig = field(default_factory=RepeatConfig)
    """Repeat options (LiDAR, repeat-day changes, estimator, controller)."""

    def __post_init__(self) -> None:
        if len(self.repeats) != len(self.presets) or min(self.repeats, default=0) < 1:
            raise ConfigError("give one repeat count >= 1 per preset")
        if self.route_xy_m and (
            len(self.route_xy_m) < 2 or any(len(p) != 2 for p in self.route_xy_m)
        ):
            raise ConfigError("route_xy_m needs at least two (x, y) waypoints, or none")
        if self.workers < 1:
            raise ConfigError("workers must be >= 1")
        if not (self.virtual or self.ltr):
            raise ConfigError("nothing to run: keep VirT&R (virtual) or LT&R (ltr), or both")
        if self.corrected and not self.virtual:
            raise ConfigError("corrected corrects the VirT&R route: keep VirT&R (virtual)")
        if self.backend not in ("model", "sfm", "mvs"):
            raise ConfigError(f"backend must be model, sfm or mvs, got {self.backend!r}")
        from virtr.reconstruct.error_presets import ERROR_PRESETS

        if self.error_preset not in ERROR_PRESETS:
            raise ConfigError(
                f"error_preset must be one of {', '.join(ERROR_PRESETS)}, got {self.error_preset!r}"
            )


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
    import numpy as np

    from virtr.core import path as P
    from virtr.world import build_world, place_markers, save_world

    world = build_world(preset, cfg.seed)
    route = np.asarray(cfg.route_xy_m, float) if cfg.route_xy_m else world.default_route_xy_m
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

    if cfg.route_xy_m:
        route = np.asarray(cfg.route_xy_m, float)
    else:
        route = np.asarray(truth_meta(site)["default_route_xy_m"], float).reshape(-1, 2)
    if cfg.route_length_m is not None:
        dense = P.resample(route, 0.5)
        route = dense[P.cumulative_arc_length(dense) <= cfg.route_length_m]
    return route


def _reconstruct(site: Path, cfg: ExperimentConfig) -> dict:
    if cfg.backend == "model":
        from virtr.reconstruct.error_presets import error_preset
        from virtr.reconstruct.model_backend import run_model_backend

        model = error_preset(cfg.error_preset, **dict(cfg.recon_overrides))
        return run_model_backend(site, model, seed=cfg.seed).figures
    from virtr.reconstruct.mvs import run_mvs
    from virtr.reconstruct.sfm import run_sfm
    from virtr.survey.run import SurveyConfig, run_survey

    run_survey(site, SurveyConfig())
    run_sfm(site)
    if cfg.backend == "mvs":
        run_mvs(site)
    return {"backend": cfg.backend}


def _virtual_teach(site: Path, cfg: ExperimentConfig) -> dict:
    from virtr.teach.pilot import NotDrivableError, PilotConfig, teach_route
    from virtr.teach.route_map import build_route_map

    try:
        res = teach_route(
            site,
            VIRTUAL_ROUTE,
            _route_xy(site, cfg),
            PilotConfig(marker_offset_m=cfg.marker_offset_m, seed=cfg.seed),
            force=cfg.teach_force,
        )
    except NotDrivableError as e:  # say how to force it here
        raise NotDrivableError(
            f"{e}\n(in `virtr experiment`, `demo` or `sweep`: --force-teach)"
        ) from None
    report = build_route_map(site, VIRTUAL_ROUTE)
    return {**res.figures, "teach_map": report.to_dict()}


def _ltr_teach(site: Path, cfg: ExperimentConfig) -> dict:
    from virtr.teach.lidar_teach import LidarTeachConfig, teach_route_lidar
    from virtr.teach.pilot import PilotConfig

    lcfg = LidarTeachConfig(pilot=PilotConfig(seed=cfg.seed), lidar_preset=cfg.repeat.lidar_preset)
    return teach_route_lidar(site, LTR_ROUTE, _route_xy(site, cfg), lcfg).figures


def _correction(site: Path) -> dict:
    """The VirT&R route corrected from its first pass (route :data:`CORRECTED_ROUTE`; the
    first pass is stage ``first_pass``: the route's repeat :data:`FIRST_PASS_RUN`, recording
    its metric map)."""
    from virtr.correct.route import correct_route

    res = correct_route(site, VIRTUAL_ROUTE, FIRST_PASS_RUN, CORRECTED_ROUTE, overwrite=True)
    return res.figures


def _repeat_config(cfg: ExperimentConfig, k: int) -> RepeatConfig:
    """The options of a route's repeat ``k`` (0-based): the experiment's, seed ``seed + 1 + k``."""
    return dataclasses.replace(cfg.repeat, seed=cfg.seed + 1 + k)


def _one_repeat(site: str | Path, route: str, run_id: str, rcfg: RepeatConfig) -> dict:
    """One repeat (in whichever worker the engine chose); returns its summary."""
    from virtr.repeat.loop import run_repeat

    return run_repeat(site, route, rcfg, run_id=run_id).summary


_NEEDS = {
    "reconstruction": ("world",),
    "virtual_teach": ("world", "reconstruction"),
    "ltr_teach": ("world",),
    "first_pass": ("world", "reconstruction", "virtual_teach"),
    "correction": ("world", "reconstruction", "virtual_teach", "first_pass"),
}
"""The stages each stage builds on (a failed one skips those after it)."""
_ROUTE_STAGE = {
    VIRTUAL_ROUTE: "virtual_teach",
    LTR_ROUTE: "ltr_teach",
    CORRECTED_ROUTE: "correction",
}
STAGES = ("world", "reconstruction", "virtual_teach", "ltr_teach", "first_pass", "correction")
"""The stages in the order they run."""


@dataclass
class SitePlan:
    """What to run in one site folder.

    Attributes:
        site: the site folder (``OUT/<preset>``).
        preset: its world preset.
        cfg: the configuration of its stages and repeats.
        stages: the stages to run there (a subset of :data:`STAGES`, in that order).
        routes: the routes to repeat there, when their teach stage is done.
        repeats: repeats of each route.
    """

    site: Path
    preset: str
    cfg: ExperimentConfig
    stages: tuple[str, ...] = STAGES
    routes: tuple[str, ...] = (VIRTUAL_ROUTE, LTR_ROUTE)
    repeats: int = 1
    state: _Stages = field(init=False)

    def __post_init__(self) -> None:
        self.site.mkdir(parents=True, exist_ok=True)
        self.state = _Stages.load(self.site)

    def stage_job(self, name: str) -> Job | None:
        """The job of stage ``name``, or None when it is done or what it needs is not."""
        st = self.state.done
        if name not in self.stages or name in st or any(d not in st for d in _NEEDS.get(name, ())):
            return None
        if name == "first_pass":  # a repeat: on Ray its run folder and graph rows come back
            rc = dataclasses.replace(
                _repeat_config(self.cfg, 0), record_map_voxel_m=RECORD_MAP_VOXEL_M
            )
            args = (VIRTUAL_ROUTE, FIRST_PASS_RUN, rc)
            return Job(
                name,
                self.site,
                _one_repeat,
                args,
                VIRTUAL_ROUTE,
                FIRST_PASS_RUN,
                self.route_length_m,
            )
        if name == "correction":  # reads the first pass's run folder
            first = f"{VIRTUAL_ROUTE}/{FIRST_PASS_RUN}"
            return Job(name, self.site, _correction, (), reads=(first,))
        fn, args = {
            "world": (_world, (self.preset, self.cfg)),
            "reconstruction": (_reconstruct, (self.cfg,)),
            "virtual_teach": (_virtual_teach, (self.cfg,)),
            "ltr_teach": (_ltr_teach, (self.cfg,)),
        }[name]
        return Job(name, self.site, fn, args)

    @property
    def route_length_m(self) -> float:
        """The route's length as the world stage recorded it, metres (0 before it ran)."""
        return float(self.state.done.get("world", {}).get("route_length_m", 0.0))

    def ready_routes(self) -> list[str]:
        """The routes whose teach stage is done."""
        return [r for r in self.routes if _ROUTE_STAGE[r] in self.state.done]

    def repeat_jobs(self) -> list[Job]:
        """The repeats of the taught routes whose run folder is not complete yet."""
        length_m = self.route_length_m
        jobs = []
        for route in self.ready_routes():
            for k in range(self.repeats):
                run_id = f"repeat-{k + 1:03d}"
                if not (self.site / "runs" / route / run_id / "summary.json").is_file():
                    rc = _repeat_config(self.cfg, k)
                    key = f"{route}/{run_id}"
                    jobs.append(
                        Job(
                            key,
                            self.site,
                            _one_repeat,
                            (route, run_id, rc),
                            route,
                            run_id,
                            length_m,
                        )
                    )
        return jobs


def run_plans(plans: Sequence[SitePlan], engine: Engine, progress: Progress = _no_progress) -> None:
    """Run the plans' stages (one batch per stage over all sites), then all their repeats."""
    by_site = {p.site: p for p in plans}

    def run_batch(what: str, jobs: list[Job]) -> None:
        bar = StageProgress(jobs)
        progress(what, 0, bar.total, bar.detail())
        if not jobs:
            return

        def finished(job: Job, outcome: Outcome) -> None:
            st = by_site[job.site].state
            if outcome.ok and job.is_repeat:
                st.mark(job.key, {})
            elif outcome.ok:
                st.mark(job.key, {"wall_s": outcome.wall_s, **_jsonable(outcome.figures)})
            else:
                st.fail(job.key, outcome.error or "failed")
            bar.advance(job, outcome)
            progress(what, bar.done, bar.total, bar.detail())

        engine.run(jobs, finished)

    for name in STAGES:
        jobs = [j for p in plans if (j := p.stage_job(name)) is not None]
        if jobs:
            run_batch(name, jobs)
    run_batch("repeats", [j for p in plans for j in p.repeat_jobs()])


def experiment_routes(cfg: ExperimentConfig) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The routes an experiment repeats and the stages it runs (in :data:`STAGES` order)."""
    routes = (
        ((VIRTUAL_ROUTE,) if cfg.virtual else ())
        + ((LTR_ROUTE,) if cfg.ltr else ())
        + ((CORRECTED_ROUTE,) if cfg.corrected else ())
    )
    needed = {"world"} | {s for r in routes for s in (_ROUTE_STAGE[r], *_NEEDS[_ROUTE_STAGE[r]])}
    return routes, tuple(s for s in STAGES if s in needed)


def experiment_settings(cfg) -> dict:  # noqa: ANN001 (ExperimentConfig | SweepConfig)
    """What ``OUT/experiment_config.json`` (``sweep_config.json`` for a ``SweepConfig``, whose
    ``experiment`` holds the preset) records, and a resumed run must match: the config, and
    the values its error preset stands for, so that a preset refitted under the same name is
    not resumed over maps made with its earlier values."""
    from virtr.reconstruct.error_presets import error_preset

    name = getattr(cfg, "experiment", cfg).error_preset
    return {**config_to_dict(cfg), "error_preset_values": config_to_dict(error_preset(name))}


def run_experiment(
    out_dir: str | os.PathLike[str],
    config: ExperimentConfig | None = None,
    progress: Progress = _no_progress,
    engine: Engine | None = None,
) -> Path:
    """Run (or resume) the experiment (module recipe); returns the report's path.

    Args:
        engine: where stages and repeats run (None: the local engine with ``workers``).
    """
    from virtr.evaluate.outputs import write_evaluation
    from virtr.evaluate.runs import evaluate_route
    from virtr.experiment.local_engine import LocalEngine

    cfg = config or ExperimentConfig()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "experiment_config.json", experiment_settings(cfg))
    routes, stages = experiment_routes(cfg)
    plans = [
        SitePlan(out / preset, preset, cfg, stages, routes, n)
        for preset, n in zip(cfg.presets, cfg.repeats, strict=True)
    ]
    run_plans(plans, engine or LocalEngine(cfg.workers), progress)
    evaluations, notes = [], []
    for plan in plans:
        for route in plan.ready_routes():
            try:
                evaluations.append(evaluate_route(plan.site, route, label=plan.preset))
            except VirtrError as e:  # e.g. every repeat of the route failed
                plan.state.fail(f"{route}/evaluation", f"{type(e).__name__}: {e}")
        notes += [f"{plan.preset} {what} FAILED: {why}" for what, why in plan.state.failed.items()]
        notes += _partial_teach_notes(plan)
    if not evaluations:
        raise DataError(
            "the experiment has nothing to evaluate: " + "; ".join(notes or ["no routes"])
        )
    return write_evaluation(evaluations, out / "evaluation", title="virtr experiment", notes=notes)


def _partial_teach_notes(plan: SitePlan) -> list[str]:
    """A note when the virtual teach stopped short of the route (``--force-teach`` keeps the
    part it drove): every VirT&R figure is then over that part only."""
    teach = plan.state.done.get("virtual_teach", {})
    if teach.get("completed", True):
        return []
    return [
        f"{plan.preset} virtual teach stopped after {teach.get('length_m', 0.0):.0f} m of the "
        f"{plan.route_length_m:.0f} m route (forced over a map its checks refused): the VirT&R "
        "routes are that part only"
    ]


def _jsonable(d: dict) -> dict:
    return json.loads(json.dumps(d, default=lambda o: getattr(o, "tolist", lambda: str(o))()))
