"""Evaluate a route's repeats from its run folders (the I/O around the pure metric core).

For every run in ``SITE/runs/<route>/``:

- T&R-estimated lateral error: the robot's own estimates ``T_map_base_est`` against the teach
  path, both in the teach map's frame (the paper's "T&R-estimated");
- measured lateral error (twin only): the true poses against the teach path mapped into the
  true world (exactly through ``SITE/truth/recon_mapping.json`` for the ``model`` backend,
  identity for an LT&R map);
- marker error: at each ground marking, the repeat's offset (true path, true marks) minus the
  teach's offset (teach path, marks in the teach map's frame), pooled over repeats;
- repeat-to-repeat deviation between consecutive runs.

A run folder that is partial (no summary or log), of another route, or of another teach map
is refused with a message naming it: tables never silently mix routes.
"""

from __future__ import annotations

import contextlib
import json
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from virtr.core.errors import DataError, InputError
from virtr.evaluate.lateral import (
    LateralErrorResult,
    NoOverlapError,
    NoSampleBesideError,
    lateral_error,
    repeat_deviation,
)
from virtr.evaluate.markers import MarkerErrorResult, marker_error

MODALITY = {"recon": "VirT&R", "lidar": "LT&R"}
CORRECTED_MODALITY = "VirT&R corrected"
"""A route re-taught by ``virtr correct`` from a VirT&R repeat (its map is a pass's LiDAR)."""


@dataclass(frozen=True)
class RunData:
    """One run folder's log (teach map frame for estimates, world frame for truth)."""

    run_id: str
    summary: dict[str, Any]
    T_map_base_est: np.ndarray
    T_world_base_true: np.ndarray | None
    status: np.ndarray
    arc_length_m: np.ndarray


@dataclass(frozen=True)
class RouteEvaluation:
    """All metrics of one route's repeats.

    Attributes:
        route: route name. modality: ``VirT&R`` or ``LT&R``. label: route label for tables.
        teach_length_m: teach path length, metres.
        runs: the runs evaluated.
        estimated, measured: lateral-error results per run (measured empty without truth).
        markers: marker error over all runs, or None (no markings).
        deviations: repeat-to-repeat results of consecutive runs.
        health: per-run localization figures (localized share, lost scans, stop reasons).
    """

    route: str
    modality: str
    label: str
    teach_length_m: float
    runs: tuple[RunData, ...]
    estimated: tuple[LateralErrorResult, ...]
    measured: tuple[LateralErrorResult, ...]
    markers: MarkerErrorResult | None
    deviations: tuple[Any, ...]
    health: dict[str, Any]

    def trust_gap_cm(self) -> float | None:
        """Estimated minus measured pooled RMSE, cm (how far to trust the robot's estimate)."""
        if not self.measured:
            return None
        return _pooled_rmse_cm(self.estimated) - _pooled_rmse_cm(self.measured)

    def band95_pct(self) -> float | None:
        """Share of scans, over all runs, whose true lateral error lay in the robot's own 95 %
        band (the runs' ``lateral_band95_coverage``), per cent; None when no run has it."""
        got = [
            (r.summary["lateral_band95_coverage"], len(r.status))
            for r in self.runs
            if r.summary.get("lateral_band95_coverage") is not None
        ]
        if not got:
            return None
        return 100.0 * sum(c * n for c, n in got) / sum(n for _, n in got)


def _pooled_rmse_cm(results: tuple[LateralErrorResult, ...]) -> float:
    e = np.concatenate([r.lateral_m for r in results])
    return float(np.sqrt(np.mean(e**2)) * 100)


def load_run(run_dir: str | os.PathLike[str], route: str) -> RunData:
    """Read a run folder of ``route`` (DataError when partial or of another route)."""
    d = Path(run_dir)
    s_path, log_path = d / "summary.json", d / "log.npz"
    if not s_path.is_file() or not log_path.is_file():
        raise DataError(f"run {d} is partial (no summary.json or log.npz); delete it or re-run")
    try:
        summary = json.loads(s_path.read_text())
        with np.load(log_path) as z:
            est = z["T_map_base_est"]
            true = z.get("T_world_base_true")
            status = z["status"]
            arc = z["arc_length_m"].astype(np.float64)
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:
        raise DataError(f"run {d} is unreadable ({exc}); delete it or re-run") from None
    if summary.get("route") != route:
        raise DataError(
            f"run {d} belongs to route {summary.get('route')!r}, not {route!r}; move it to "
            f"SITE/runs/{summary.get('route')}/"
        )
    if len(est) == 0:
        raise DataError(f"run {d} has an empty log")
    return RunData(d.name, summary, est, true, status, arc)


def weak_stretches_m(
    status: np.ndarray, arc_length_m: np.ndarray, min_length_m: float = 0.5
) -> list[tuple[float, float]]:
    """(start, end) teach arc lengths, m, of the stretches driven without an accepted
    localization (dead reckoning or lost), merged, at least ``min_length_m`` long."""
    weak = np.asarray(status) != 0
    out: list[tuple[float, float]] = []
    k, n = 0, len(weak)
    while k < n:
        if not weak[k]:
            k += 1
            continue
        j = k
        while j + 1 < n and weak[j + 1]:
            j += 1
        a, b = float(arc_length_m[k]), float(arc_length_m[j])
        if out and a - out[-1][1] < min_length_m:
            out[-1] = (out[-1][0], b)
        else:
            out.append((a, b))
        k = j + 1
    return [(round(a, 1), round(b, 1)) for a, b in out if b - a >= min_length_m]


def _beside(
    teach: np.ndarray, repeats: list[tuple[str, np.ndarray]], label: str
) -> tuple[LateralErrorResult, ...]:
    """Lateral errors of the repeats that have samples beside the teach path (a run stopped
    before the path's start has none: it is left out here, its health says it stopped)."""
    out = []
    for run_id, T in repeats:
        with contextlib.suppress(NoSampleBesideError):
            out.append(lateral_error(teach, T, route=label, name=run_id))
    return tuple(out)


def _teach_path(site: Path, route: str) -> tuple[np.ndarray, str, dict]:
    from virtr.teach.pathfile import read_teach_path, read_teach_path_meta

    f = site / "routes" / route / "teach_path.csv"
    if not f.is_file():
        raise DataError(f"route {route!r} has no teach path at {f}; teach it first")
    meta = read_teach_path_meta(f)
    source = meta.get("provenance", {}).get("map_source", "recon")
    return read_teach_path(f).T_map_base, source, meta


def _marks(site: Path) -> tuple[np.ndarray, np.ndarray] | None:
    from virtr.teach.ruler import load_marks

    try:
        return load_marks(site, None)
    except (DataError, InputError):
        return None


def evaluate_route(
    site_dir: str | os.PathLike[str],
    route: str,
    label: str | None = None,
    require_markers: bool = False,
) -> RouteEvaluation:
    """Evaluate every run of ``route`` (module docstring).

    Raises:
        DataError: no teach path, no runs, or a partial / foreign run folder.
        InputError: ``require_markers`` and the site has no ground markings.
    """
    from virtr.io.provenance import require_fresh
    from virtr.repeat.truthframe import teach_path_in_truth, teach_to_truth, true_teach_path_file
    from virtr.teach.ruler import virtual_ruler

    site = Path(site_dir)
    T_teach, source, meta = _teach_path(site, route)
    corrected = "corrected_from" in meta.get("provenance", {})
    runs_root = site / "runs" / route
    dirs = (
        sorted(p for p in runs_root.iterdir() if p.is_dir() and not p.name.startswith("."))
        if runs_root.is_dir()
        else []
    )
    if not dirs:
        raise DataError(f"route {route!r} has no runs under {runs_root}; run `virtr repeat` first")
    runs = tuple(load_run(d, route) for d in dirs)
    for r in runs:  # a run of an older teach path (or recon) is not scored against this one
        require_fresh(site, r.summary.get("derived_from"), f"run {runs_root / r.run_id}",
                      f"virtr repeat --site {site} --route {route}` (after moving the old "
                      f"run out of {runs_root}", route)  # fmt: skip
    sources = {r.summary.get("map_source", source) for r in runs}
    if sources != {source}:
        raise DataError(
            f"runs of {route!r} were made with teach maps {sorted(sources)}, the "
            f"route's teach path is {source!r}: re-run them on this map"
        )
    label = label or route
    truth = teach_to_truth(site, source)
    teach_true_xy = teach_path_in_truth(site, route, T_teach, source)
    est = _beside(T_teach, [(r.run_id, r.T_map_base_est) for r in runs], label)
    meas = _beside(
        teach_true_xy,
        [(r.run_id, r.T_world_base_true) for r in runs if r.T_world_base_true is not None],
        label,
    )
    marks = _marks(site)
    if marks is None and require_markers:
        raise InputError(f"site {site} has no ground markings; marker evaluation needs them")
    mk = None
    reached: dict[str, int] = {}
    if marks is not None and meas:
        ids, xy_true = marks
        xyz = np.column_stack([xy_true, np.zeros(len(xy_true))])
        if true_teach_path_file(site, route).is_file():  # LT&R: a ruler at the real teach
            path_xy, marks_xy = teach_true_xy, xy_true
        elif truth.mapping is not None:  # VirT&R: the marks as they lie in the reconstruction
            path_xy = T_teach[:, :2, 3]
            marks_xy = truth.mapping.truth_to_recon(xyz)[:, :2]  # type: ignore[attr-defined]
        else:
            path_xy, marks_xy = T_teach[:, :2, 3], xy_true
        stamps = np.arange(len(path_xy), dtype=np.int64)
        teach_r = virtual_ruler(path_xy, stamps, ids, marks_xy)
        keep = ~teach_r.beyond_end
        offs = []
        for r in runs:
            if r.T_world_base_true is None:
                continue
            xy = r.T_world_base_true[:, :2, 3]
            rr = virtual_ruler(xy, np.arange(len(xy), dtype=np.int64), ids, xy_true)
            offs.append(np.where(rr.beyond_end, np.nan, rr.offset_m)[keep])
            reached[r.run_id] = int(np.isfinite(offs[-1]).sum())
        # a repeat stopped before the first marking measures none: no marker error then
        if keep.any() and any(reached.values()):
            mk = marker_error(
                teach_r.offset_m[keep],
                np.array(offs),
                ids[keep],
                [r.run_id for r in runs if r.T_world_base_true is not None],
                route=label,
            )
    base = meas if meas else est
    devs = []
    for a, b in zip(base[:-1], base[1:], strict=True):
        # one of them stopped before the other began: nothing to compare
        with contextlib.suppress(NoOverlapError):
            devs.append(repeat_deviation(a, b))
    health = {
        r.run_id: {
            "completed": bool(r.summary.get("completed")),
            "stop_reason": r.summary.get("stop_reason", ""),
            "localized_fraction": float(np.mean(r.status == 0)),
            "lost_scans": int(np.sum(r.status == 2)),
            "dead_reckoning_scans": int(np.sum(r.status == 1)),
            "weak_localization_m": weak_stretches_m(r.status, r.arc_length_m),
            "localization_rejected": r.summary.get("localization_rejected", {}),
            "markings_reached": reached.get(r.run_id),
        }
        for r in runs
    }
    length = float(np.linalg.norm(np.diff(T_teach[:, :2, 3], axis=0), axis=1).sum())
    return RouteEvaluation(
        route,
        CORRECTED_MODALITY if corrected else MODALITY.get(source, source),
        label,
        length,
        runs,
        est,
        meas,
        mk,
        tuple(devs),
        health,
    )
