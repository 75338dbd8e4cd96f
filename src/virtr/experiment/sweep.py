"""Map-quality sweeps: the repeat's true lateral error as a function of the map's error model.

"How good must my drone map be for <= 10 cm on this route?" A sweep varies the ``model``
reconstruction's error model (noise, scale error, drift amplitude, ... :data:`AXES`) over a grid
and, at every grid point, reconstructs the site with those errors, teaches the route over that
reconstruction and repeats it in the true world. Layout of ``OUT``:

- ``base/``: what every grid point shares, made once: the ground-truth world with its markings,
  and the LT&R baseline (its teach map from the true world's LiDAR and its repeats: the
  reference a map must approach);
- ``points/<name>/``: one site per grid point (the world copied from ``base``, its own
  reconstruction, virtual teach and repeats);
- ``sweep/``: the table, the heat map, the threshold surface and the report
  (:mod:`virtr.experiment.sweep_outputs`).

Every stage and repeat runs on an engine (local or Ray, :mod:`virtr.experiment.engine`); a
rerun skips what is done, as an experiment does.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import os
import shutil
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from virtr.core.errors import ConfigError
from virtr.experiment.engine import Engine
from virtr.experiment.runner import (
    LTR_ROUTE,
    VIRTUAL_ROUTE,
    ExperimentConfig,
    Progress,
    SitePlan,
    _no_progress,
    experiment_settings,
    run_plans,
)

AXES = {
    "noise": "noise_sigma_m",
    "scale": "scale_error",
    "drift": "drift_amplitude_m",
    "wavelength": "drift_wavelength_m",
    "holes": "hole_fraction",
    "floaters": "floater_fraction",
}
"""Short axis names -> fields of :class:`~virtr.reconstruct.model_config.ModelBackendConfig`
(any other numeric field of it may be named directly)."""

BASE = "base"
"""The shared site under ``OUT``."""
_WORLD_FILES = ("truth", "site.json")
"""What the world stage wrote, copied from ``base`` into each grid point's site."""


@dataclass(frozen=True)
class SweepConfig:
    """A grid over the reconstruction's error model, and the experiment at each point."""

    grid: tuple[tuple[str, tuple[float, ...]], ...] = (
        ("noise", (0.05, 0.1, 0.2)),
        ("scale", (0.0, 0.005, 0.01, 0.02)),
        ("drift", (0.05, 0.3)),
    )
    """Axes in order (name from :data:`AXES` or a ModelBackendConfig field, values); the first
    two are the heat map's rows and columns, further ones its panels."""
    experiment: ExperimentConfig = field(
        default_factory=lambda: ExperimentConfig(presets=("parking",), repeats=(1,))
    )
    """The preset (one), repeats per point, route, LiDAR, seed, error preset under the grid."""
    threshold_m: float = 0.10
    """The lateral error the threshold surface is drawn at, m."""

    def __post_init__(self) -> None:
        from virtr.reconstruct.model_config import ModelBackendConfig

        if len(self.experiment.presets) != 1:
            raise ConfigError("a sweep runs on one preset; give one --preset")
        if self.experiment.backend != "model":
            raise ConfigError("a sweep varies the model backend's error model: backend 'model'")
        if not self.grid:
            raise ConfigError("give at least one grid axis, e.g. --grid noise=0.05,0.1")
        known = {f.name for f in dataclasses.fields(ModelBackendConfig)}
        names = [self.field_of(a) for a, _ in self.grid]
        for (axis, values), name in zip(self.grid, names, strict=True):
            if name not in known:
                raise ConfigError(
                    f"unknown grid axis {axis!r}: use {', '.join(AXES)} or a field of "
                    "ModelBackendConfig"
                )
            if not values or len(set(values)) != len(values):
                raise ConfigError(f"grid axis {axis!r} needs distinct values, got {values}")
        if len(set(names)) != len(names):
            raise ConfigError("a grid axis is given twice")
        if not self.threshold_m > 0:
            raise ConfigError(f"threshold must be > 0 m, got {self.threshold_m}")

    @staticmethod
    def field_of(axis: str) -> str:
        """The ModelBackendConfig field an axis name stands for."""
        return AXES.get(axis, axis)

    @property
    def points(self) -> list[tuple[float, ...]]:
        """Every grid point, as values in axis order (the last axis varies fastest)."""
        return list(itertools.product(*(v for _, v in self.grid)))

    def point_name(self, point: Sequence[float]) -> str:
        """The site folder name of a grid point, e.g. ``noise0.05_scale0_drift0.3``."""
        return "_".join(f"{a}{v:g}" for (a, _), v in zip(self.grid, point, strict=True))


def parse_grid(items: Sequence[str]) -> tuple[tuple[str, tuple[float, ...]], ...]:
    """``["noise=0.05,0.1", "scale=0,0.01"]`` -> the grid.

    Raises:
        ConfigError: an item that is not ``name=v1,v2,...`` with numbers.
    """
    out = []
    for item in items:
        name, sep, vals = item.partition("=")
        try:
            values = tuple(float(v) for v in vals.split(",") if v.strip())
        except ValueError:
            values = ()
        if not sep or not name.strip() or not values:
            raise ConfigError(f"grid axis {item!r} must be name=v1,v2,... (e.g. noise=0.05,0.1)")
        out.append((name.strip(), values))
    return tuple(out)


@dataclass(frozen=True)
class PointResult:
    """The repeats of one grid point (figures from their ``summary.json``).

    Attributes:
        values: the point's values in axis order.
        rmse_m: true lateral RMSE over its completed repeats (root of the mean of their
            squared RMSEs), m; None when none completed.
        max_m: the largest true lateral error of its repeats, m; None as above.
        est_rmse_m: the T&R-estimated lateral RMSE (what the robot believed), m.
        completed: repeats that completed / repeats run.
        failed: what failed at this point and why (stage or run -> reason).
    """

    values: tuple[float, ...]
    rmse_m: float | None
    max_m: float | None
    est_rmse_m: float | None
    completed: tuple[int, int]
    failed: dict[str, str]


def _copy_world(base: Path, site: Path) -> None:
    """Put the shared world into a grid point's site and record the world stage as done."""
    from virtr.experiment.runner import _Stages
    from virtr.io.atomic import atomic_dir

    st = _Stages.load(site)
    if "world" in st.done:
        return
    for name in _WORLD_FILES:
        src = base / name
        if src.is_dir():
            with atomic_dir(site / name) as tmp:
                shutil.copytree(src, tmp, dirs_exist_ok=True)
        elif src.is_file():
            shutil.copy2(src, site / name)
    st.mark("world", {**_Stages.load(base).done["world"], "copied_from": str(base)})


def _results(site: Path, route: str, repeats: int, failed: dict[str, str]) -> PointResult:
    """Collect a site's repeats of ``route`` into a :class:`PointResult` (values filled later)."""
    rmse, peak, est, done = [], [], [], 0
    for k in range(repeats):
        p = site / "runs" / route / f"repeat-{k + 1:03d}" / "summary.json"
        if not p.is_file():
            continue
        s = json.loads(p.read_text())
        if s.get("completed") and s.get("true_lateral_rmse_m") is not None:
            done += 1
            rmse.append(s["true_lateral_rmse_m"])
            peak.append(s["true_lateral_max_m"])
            est.append(s["estimated_lateral_rmse_m"])

    def rms(x: list[float]) -> float | None:
        return float(sum(v * v for v in x) / len(x)) ** 0.5 if x else None

    return PointResult(
        (), rms(rmse), max(peak) if peak else None, rms(est), (done, repeats), failed
    )


def run_sweep(
    out_dir: str | os.PathLike[str],
    config: SweepConfig | None = None,
    engine: Engine | None = None,
    progress: Progress = _no_progress,
) -> tuple[list[PointResult], PointResult | None]:
    """Run (or resume) the sweep (module recipe).

    Returns:
        One result per grid point (in :attr:`SweepConfig.points` order) and the LT&R
        baseline's (None without ``ltr``). Write them with
        :func:`virtr.experiment.sweep_outputs.write_sweep`.
    """
    from virtr.experiment.local_engine import LocalEngine
    from virtr.io.atomic import write_json

    cfg = config or SweepConfig()
    ex = cfg.experiment
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "sweep_config.json", experiment_settings(cfg))
    engine = engine or LocalEngine(ex.workers)
    preset, n = ex.presets[0], ex.repeats[0]
    ltr_routes = (LTR_ROUTE,) if ex.ltr else ()
    stages = ("world", "ltr_teach") if ex.ltr else ("world",)
    base = SitePlan(out / BASE, preset, ex, ("world",), (), n)
    run_plans([base], engine, progress)  # the world every point shares
    if "world" not in base.state.done:
        raise ConfigError(f"the sweep's world failed: {base.state.failed.get('world')}")
    base = SitePlan(out / BASE, preset, ex, stages, ltr_routes, n)
    plans = [base]
    for point in cfg.points:
        overrides = tuple(
            (cfg.field_of(a), float(v)) for (a, _), v in zip(cfg.grid, point, strict=True)
        )
        pex = dataclasses.replace(ex, recon_overrides=ex.recon_overrides + overrides)
        site = out / "points" / cfg.point_name(point)
        site.mkdir(parents=True, exist_ok=True)
        _copy_world(base.site, site)
        plans.append(
            SitePlan(site, preset, pex, ("reconstruction", "virtual_teach"), (VIRTUAL_ROUTE,), n)
        )
    run_plans(plans, engine, progress)
    results = [
        dataclasses.replace(_results(p.site, VIRTUAL_ROUTE, n, p.state.failed), values=tuple(point))
        for p, point in zip(plans[1:], cfg.points, strict=True)
    ]
    ltr = _results(base.site, LTR_ROUTE, n, base.state.failed) if ex.ltr else None
    return results, ltr


def result_rows(cfg: SweepConfig, results: Sequence[PointResult]) -> list[dict[str, Any]]:
    """One dict per grid point: the axes' values, RMSE / max / estimated RMSE in cm, completed."""

    def cm(v: float | None) -> float | None:
        return None if v is None else round(v * 100.0, 2)

    rows = []
    for r in results:
        row: dict[str, Any] = {a: v for (a, _), v in zip(cfg.grid, r.values, strict=True)}
        row |= {
            "true_rmse_cm": cm(r.rmse_m),
            "true_max_cm": cm(r.max_m),
            "est_rmse_cm": cm(r.est_rmse_m),
            "completed": f"{r.completed[0]}/{r.completed[1]}",
            "failed": "; ".join(f"{k}: {_one_line(v)}" for k, v in r.failed.items()),
        }
        rows.append(row)
    return rows


def _one_line(reason: str, limit: int = 160) -> str:
    """A failure's reason on one line (a table cell), cut to ``limit`` characters."""
    text = " / ".join(line.strip() for line in reason.splitlines() if line.strip())
    return text if len(text) <= limit else text[: limit - 3] + "..."
