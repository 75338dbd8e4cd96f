"""A map-correcting experience: a route re-taught in the metric frame of a first repeat.

A VirT&R repeat localizes against a reconstruction that is bent relative to the world, one
strain about the robot at a time, and is left with the bend's higher orders over each scan
(~10 cm, up to ~30 cm where every feature is far). A first pass sees the whole route with a
metric LiDAR; ``virtr correct`` takes what it saw and re-teaches the route in that metric frame:

1. the run's metric map (``virtr repeat --record-map``: its scans in the odometry frame) is
   aligned rigidly to the teach map with the run's own localizations (the chordal mean of
   ``T_map_base_est @ inv(T_odom_base_est)`` over the accepted scans), and an affine map
   between the two paths (the map's scale and tilt as the pass saw them) starts the fit;
2. the displacement field that bends it onto the reconstruction is fitted over the whole route
   (:func:`~virtr.correct.fit.fit_field`: each feature displaced where it is, an affine map of
   the whole route free, local strain and bending under priors);
3. the taught path is taken back through the field: each pose lands where the reconstruction's
   geometry (its walls, kerbs, marks) says it lies in the metric frame, its heading turned by
   the field's local rotation;
4. the new route holds that path, the metric map as its cloud and a teach map built from them
   (``map_source: lidar``): later repeats localize metrically against what the robot saw and
   follow the corrected path. ``correction.json`` records the field, the fit and the estimated
   distortion per 25 m stretch.

In the twin the route also gets ``SITE/truth/routes/<name>/teach_path_true.csv``: the original
taught path mapped into the world, so a repeat of the corrected route is scored against where
the route truly lies and starts there. The correction itself never reads the truth.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from virtr.core import se3
from virtr.core.config import config_to_dict
from virtr.core.errors import ConfigError, DataError, InputError
from virtr.core.types import TeachPath
from virtr.correct.field import DisplacementField
from virtr.correct.fit import FieldFit, FieldFitConfig, fit_field
from virtr.graph.config import AssociationConfig

CORRECTION_FILE = "correction.json"
"""What ``virtr correct`` writes beside the corrected route's teach path."""
CORRECTION_FORMAT = "virtr.correction/1"
STRETCH_M = 25.0
"""Length of the stretches the distortion is reported over, metres."""


@dataclass(frozen=True)
class CorrectionConfig:
    """How a route is corrected from a first pass."""

    fit: FieldFitConfig = field(default_factory=FieldFitConfig)
    """The displacement field and its fit."""
    source_voxel_m: float = 0.3
    """Voxel the metric map is thinned to for the fit, metres."""
    target_voxel_m: float = 0.6
    """Voxel the reconstruction is thinned to for the fit, metres (its centroids average a
    drone map's ~10 cm noise, which would otherwise shrink the fitted displacement)."""
    target_normal_neighbours: int = 20
    """Neighbours of the reconstruction's normal estimate."""
    corridor_m: float = 50.0
    """Reconstruction kept within this distance of the taught path, metres."""
    map_error_sigma_m: float = 0.10
    """The corrected map's error relative to the world that no scan sees, metres, declared in
    its teach map (a floor under the repeat's ``map_error_sigma_m``): what the field leaves
    (on the twin's realistic dome and parking maps, the corrected path lay 7-8 cm rms from
    where the taught path truly lies)."""
    observed_within_m: float = 10.0
    """A pose whose nearest structure seen by the pass (a pair of the fit on a wall, kerb or
    trunk) lies farther than this, metres, has its correction interpolated by the field's
    priors rather than observed; such stretches are flagged (one grid spacing by default:
    beyond it no node next to the pose is pinned by what is near it)."""
    min_accepted_fraction: float = 0.5
    """Fewest of the run's scans with an accepted localization (the rigid alignment's data)."""
    association: AssociationConfig = field(
        default_factory=lambda: AssociationConfig(voxel_size_m=0.3)
    )
    """Vertices and submaps of the corrected route (an LT&R map's 0.3 m frame voxel)."""

    def __post_init__(self) -> None:
        if not self.map_error_sigma_m >= 0:
            raise ConfigError("CorrectionConfig.map_error_sigma_m must be >= 0")
        for name in ("source_voxel_m", "target_voxel_m", "corridor_m", "observed_within_m"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"CorrectionConfig.{name} must be > 0, got {getattr(self, name)}")
        if self.target_normal_neighbours < 3:
            raise ConfigError("CorrectionConfig.target_normal_neighbours must be >= 3")
        if not 0.0 < self.min_accepted_fraction <= 1.0:
            raise ConfigError("CorrectionConfig.min_accepted_fraction must be in (0, 1]")


@dataclass(frozen=True)
class CorrectionResult:
    """What :func:`correct_route` made.

    Attributes:
        route_dir: ``SITE/routes/<name>``.
        teach_path: the corrected path (the metric frame).
        fit: the field and its fit.
        figures: JSON-ready summary (also in ``correction.json``).
        files: name -> path of each file written.
    """

    route_dir: Path
    teach_path: TeachPath
    fit: FieldFit
    figures: dict
    files: dict


def map_from_odom(T_map_base: np.ndarray, T_odom_base: np.ndarray) -> np.ndarray:
    """(4, 4) rigid ``T_map_odom`` that best explains pairs of (K, 4, 4) localizations and
    odometry poses: the chordal mean of the rotations, the median of the translations."""
    T = np.asarray(T_map_base) @ se3.inverse(np.asarray(T_odom_base))
    U, _s, Vt = np.linalg.svd(T[:, :3, :3].sum(axis=0))
    R = U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))]) @ Vt
    out = np.eye(4)
    out[:3, :3] = R
    out[:3, 3] = np.median(T[:, :3, 3], axis=0)
    return out


AFFINE_SPAN_M = 3.0
"""Spread of the pass's path (rms, metres) below which :func:`affine_from_pass` holds a
direction's gradient at zero rather than fitting it: a straight route spans only its own
direction, and across it the positions' centimetres of noise would set a gradient of tens of
per cent."""


def affine_from_pass(metric_m: np.ndarray, map_m: np.ndarray) -> np.ndarray:
    """(3, 3) affine displacement ``M @ [x, y, 1]`` taking (K, 3) metric robot positions to
    (K, 3) localized ones: the pass's own view of the map's scale and tilt.

    Least squares with a ridge on the gradient: along a direction in which the positions
    spread by s (rms, metres) the fitted gradient shrinks by ``s^2 / (s^2 + AFFINE_SPAN_M^2)``,
    so the directions a path does not span (a straight route's across-track) get none.
    """
    c = metric_m[:, :2].mean(axis=0)
    X = np.column_stack([metric_m[:, :2] - c, np.ones(len(metric_m))])
    ridge = np.diag([AFFINE_SPAN_M**2, AFFINE_SPAN_M**2, 0.0]) * len(X)
    G = np.linalg.solve(X.T @ X + ridge, X.T @ (map_m - metric_m)).T  # d = G @ [x - c, 1]
    return np.column_stack([G[:, :2], G[:, 2] - G[:, :2] @ c])


def corrected_path(path_map: TeachPath, fld: DisplacementField) -> TeachPath:
    """The taught path (map frame) taken back through the field into the metric frame."""
    T = path_map.T_map_base
    e = fld.inverse(T[:, :3, 3])
    dyaw = fld.heading_offset_rad(e, np.asarray(se3.yaw_of(T)))
    out = T.copy()
    c, s = np.cos(dyaw), np.sin(dyaw)
    Rz = np.zeros((len(T), 3, 3))
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = c, -s, s, c, 1.0
    out[:, :3, :3] = Rz @ T[:, :3, :3]
    out[:, :3, 3] = e
    return TeachPath(path_map.stamps_ns.copy(), out)


def structure_distance_m(path_metric: TeachPath, structure_m: np.ndarray) -> np.ndarray:
    """(N,) horizontal distance from each pose of the corrected path to the nearest of the
    (S, 3) structure points that observed the field (:attr:`FieldFit.structure_m`, the same
    metric frame), metres; inf where there are none."""
    from scipy.spatial import cKDTree

    xy = path_metric.T_map_base[:, :2, 3]
    if len(structure_m) == 0:
        return np.full(len(xy), np.inf)
    return cKDTree(np.asarray(structure_m)[:, :2]).query(xy)[0]


def distortion_stretches(
    path_map: TeachPath,
    path_metric: TeachPath,
    fld: DisplacementField,
    near_m: np.ndarray | None = None,
    observed_within_m: float = 10.0,
) -> list[dict]:
    """Per :data:`STRETCH_M` of the taught path: how far the correction moved it (lateral +
    left, along, up; metres, mean and largest), the field's local scale - 1 there and, given
    each pose's (N,) distance to the nearest structure (:func:`structure_distance_m`), its
    median and largest over the stretch (metres) and whether the correction there is
    ``interpolated`` (some pose has none within ``observed_within_m``: there the priors, not
    the scans, set it)."""
    from virtr.core.path import cumulative_arc_length

    Tm, Te = path_map.T_map_base, path_metric.T_map_base
    near = None if near_m is None else np.asarray(near_m, dtype=np.float64)
    s = cumulative_arc_length(Tm[:, :2, 3])
    yaw = np.asarray(se3.yaw_of(Tm))
    d = Tm[:, :3, 3] - Te[:, :3, 3]  # what the field adds at the corrected pose
    lateral = -np.sin(yaw) * d[:, 0] + np.cos(yaw) * d[:, 1]
    along = np.cos(yaw) * d[:, 0] + np.sin(yaw) * d[:, 1]
    J = fld.jacobian_xy(Te[:, :3, 3])
    scale = 0.5 * (J[:, 0, 0] + J[:, 1, 1])
    out = []
    for lo in np.arange(0.0, max(s[-1], 1e-9), STRETCH_M):
        m = (s >= lo) & (s < lo + STRETCH_M)
        if not m.any():
            continue
        row = {
            "from_m": round(float(lo), 1),
            "to_m": round(float(min(lo + STRETCH_M, s[-1])), 1),
            "lateral_shift_m": round(float(lateral[m].mean()), 4),
            "lateral_shift_max_m": round(float(np.abs(lateral[m]).max()), 4),
            "along_shift_m": round(float(along[m].mean()), 4),
            "vertical_shift_m": round(float(d[m, 2].mean()), 4),
            "scale_minus_1": round(float(scale[m].mean()), 5),
        }
        if near is not None:
            row["structure_distance_m"] = round(float(np.median(near[m])), 2)
            row["structure_distance_max_m"] = round(float(near[m].max()), 2)
            row["interpolated"] = bool(near[m].max() > observed_within_m)
        out.append(row)
    return out


def _read_run(site: Path, route: str, run_id: str) -> tuple[dict, np.ndarray]:
    """The run's log arrays and its metric map (odometry frame), once the run is checked:
    complete, recorded with ``--record-map``, and made on the route's teach path as it is."""
    from virtr.io.ply import read_cloud_ply
    from virtr.io.provenance import require_fresh
    from virtr.repeat.record import METRIC_MAP, RUN_ID, runs_dir

    if not RUN_ID.match(run_id):
        raise InputError(f"invalid run id {run_id!r}: a run folder's name (letters, digits, _.-)")
    run = runs_dir(site, route) / run_id
    if not (run / "log.npz").is_file() or not (run / "summary.json").is_file():
        raise DataError(
            f"{run} holds no repeat run (no log.npz); list the route's runs with "
            f"`ls {runs_dir(site, route)}`"
        )
    if not (run / METRIC_MAP).is_file():
        raise DataError(
            f"run {run_id} recorded no metric map ({run / METRIC_MAP}); repeat the route with "
            f"`virtr repeat --site {site} --route {route} --record-map` and correct from that run"
        )
    summary = json.loads((run / "summary.json").read_text())
    # a pass on an older teach path or reconstruction is not aligned with this one
    rebuild = f"virtr repeat --site {site} --route {route} --record-map"
    require_fresh(site, summary.get("derived_from"), f"run {run_id}", rebuild, route)
    if not summary.get("completed"):
        raise DataError(
            f"run {run_id} did not complete the route ({summary.get('stop_reason', '?')}): its "
            "map does not cover it; correct from a completed run"
        )
    with np.load(run / "log.npz") as z:
        log = {k: z[k] for k in ("accepted", "T_map_base_est", "T_odom_base_est") if k in z}
    if "T_odom_base_est" not in log:
        raise DataError(f"run {run_id}'s log has no odometry poses; it predates --record-map")
    points, _n, _c = read_cloud_ply(run / METRIC_MAP)
    return log, points


def correct_route(
    site_dir: str | os.PathLike[str],
    route: str,
    run_id: str,
    name: str | None = None,
    config: CorrectionConfig | None = None,
    overwrite: bool = False,
) -> CorrectionResult:
    """Re-teach ``route`` in the metric frame of its repeat ``run_id`` (module recipe).

    Args:
        name: the corrected route's name (default ``<route>-corrected``).
        overwrite: replace an existing route of that name (its old folder is kept in
            ``SITE/backups/``).

    Raises:
        InputError: a bad name, the route itself, or an existing route without ``overwrite``.
        DataError: no such run, a run without a metric map or that did not complete, a route
            that is not a reconstruction's, or a fit that does not pair up.
    """
    from virtr.core.path import cumulative_arc_length
    from virtr.evaluate.runs import weak_stretches_m
    from virtr.graph.cloud import corridor_mask, estimate_normals, voxelize
    from virtr.io.atomic import write_json
    from virtr.io.backup import keep_replaced
    from virtr.io.ply import read_cloud_ply
    from virtr.repeat.truthframe import teach_to_truth, true_teach_path_file
    from virtr.teach.lidar_route import write_lidar_route
    from virtr.teach.pathfile import read_teach_path, read_teach_path_meta
    from virtr.teach.pilot import route_dir

    cfg = config or CorrectionConfig()
    site = Path(site_dir)
    name = name or f"{route}-corrected"
    out = route_dir(site, name)
    if name == route:
        raise InputError(f"the corrected route needs a name other than {route!r}; give --name")
    src_dir = route_dir(site, route)
    if not (src_dir / "teach_path.csv").is_file():
        raise DataError(f"route {route!r} has no teach path ({src_dir}); teach it first")
    meta = read_teach_path_meta(src_dir / "teach_path.csv")
    if meta.get("provenance", {}).get("map_source") == "lidar":
        raise DataError(
            f"route {route!r} was taught by LiDAR: its map is metric already, nothing to correct"
        )
    if out.exists() and not overwrite:
        raise InputError(f"route {name!r} exists ({out}); give --overwrite to replace it")
    log, metric_odom = _read_run(site, route, run_id)
    ok = np.asarray(log["accepted"], dtype=bool)
    if ok.mean() < cfg.min_accepted_fraction:
        raise DataError(
            f"run {run_id} accepted {100 * ok.mean():.0f} % of its localizations, fewer than "
            f"{100 * cfg.min_accepted_fraction:.0f} %: too few to align its map"
        )
    T_map_odom = map_from_odom(log["T_map_base_est"][ok], log["T_odom_base_est"][ok])
    metric = metric_odom @ T_map_odom[:3, :3].T + T_map_odom[:3, 3]
    robot_metric = (T_map_odom @ log["T_odom_base_est"][ok])[:, :3, 3]
    guess = affine_from_pass(robot_metric, log["T_map_base_est"][ok][:, :3, 3])
    path_map = read_teach_path(src_dir / "teach_path.csv")
    recon, _n, _c = read_cloud_ply(site / "recon" / "cloud.ply")
    recon = recon[corridor_mask(recon, path_map.xy_m, cfg.corridor_m)]
    target = voxelize(recon, cfg.target_voxel_m)
    fit = fit_field(
        voxelize(metric, cfg.source_voxel_m),
        target,
        estimate_normals(target, cfg.target_normal_neighbours),
        cfg.fit,
        initial_affine=guess,
    )
    path_metric = corrected_path(path_map, fit.field)
    moved = np.linalg.norm(path_map.T_map_base[:, :2, 3] - path_metric.T_map_base[:, :2, 3], axis=1)
    figures = {
        "corrected_from": {"route": route, "run": run_id},
        "metric_map_points": int(len(metric)),
        "fit": {
            "residual_rms_m": fit.residual_rms_m,
            "inlier_fraction": fit.inlier_fraction,
            "horizontal_fraction": fit.horizontal_fraction,
            "iterations": fit.iterations,
            "nodes": fit.field.grid.num_nodes,
        },
        "path_moved_m": {"median": float(np.median(moved)), "max": float(moved.max())},
    }
    near = structure_distance_m(path_metric, fit.structure_m)
    figures["distortion"] = distortion_stretches(
        path_map, path_metric, fit.field, near, cfg.observed_within_m
    )
    far = near > cfg.observed_within_m
    s_m = cumulative_arc_length(path_map.T_map_base[:, :2, 3])
    figures["interpolated"] = {  # where no structure the pass saw pins the correction
        "observed_within_m": cfg.observed_within_m,
        "length_m": round(float(np.sum(np.diff(s_m)[far[1:]])), 1),
        "stretches_m": [list(r) for r in weak_stretches_m(far.astype(int), s_m)],
    }
    provenance = {
        "created_by": "virtr.correct.correct_route",
        "map_source": "lidar",
        "corrected_from": {"route": route, "run": run_id},
        "config": config_to_dict(cfg),
        "figures": {k: figures[k] for k in ("metric_map_points", "path_moved_m")},
    }
    mapping = teach_to_truth(site, "recon")
    true = None  # the twin: where the taught route lies in the world
    if mapping.mapping is not None:
        true = TeachPath(path_map.stamps_ns.copy(), _poses_in_truth(mapping, path_map))
    old = [out, true_teach_path_file(site, name).parent]
    with keep_replaced(site, f"correct-{name}", [p for p in old if p.exists()]):
        files, report = write_lidar_route(
            site,
            name,
            path_metric,
            metric,
            cfg.association,
            provenance,
            ("teach_path", "truth"),
            true_path=true,
            true_what=f"twin truth: route {route!r}'s taught path mapped into the world",
            metadata={
                "corrected_from": {"route": route, "run": run_id},
                "map_error_sigma_m": cfg.map_error_sigma_m,
            },
        )
        files["correction"] = out / CORRECTION_FILE
        figures["teach_map"] = report.to_dict()
        write_json(
            files["correction"],
            {
                "format": CORRECTION_FORMAT,
                **figures,
                "T_map_odom": T_map_odom.tolist(),
                "field": fit.field.to_dict(),
            },
        )
    return CorrectionResult(out, path_metric, fit, figures, files)


def _poses_in_truth(mapping: object, path: TeachPath) -> np.ndarray:
    """(N, 4, 4) level poses (x, y, z, yaw) of a map-frame path in the world (twin only)."""
    xyyaw = mapping.poses_xy_yaw(path.T_map_base)  # type: ignore[attr-defined]
    z = mapping.points(path.T_map_base[:, :3, 3])[:, 2]  # type: ignore[attr-defined]
    return np.stack(
        [se3.pose_from_xyz_yaw(x, y, zz, yaw) for (x, y, yaw), zz in zip(xyyaw, z, strict=True)]
    )


def load_correction(route_dir_: str | os.PathLike[str]) -> dict:
    """The ``correction.json`` of a corrected route, with its field as a
    :class:`~virtr.correct.field.DisplacementField` under ``"field"``.

    Raises:
        DataError: none there, or another format.
    """
    f = Path(route_dir_) / CORRECTION_FILE
    if not f.is_file():
        raise DataError(f"{f} does not exist: the route was not made by `virtr correct`")
    d = _read_correction(f)
    d["field"] = DisplacementField.from_dict(d["field"])
    return d


def _read_correction(f: Path) -> dict:
    """The JSON of a ``correction.json``.

    Raises:
        DataError: unreadable, or not a correction.
    """
    try:
        d = json.loads(f.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise DataError(
            f"{f}: {exc}; correct the route again (virtr correct --overwrite)"
        ) from None
    if not isinstance(d, dict) or d.get("format") != CORRECTION_FORMAT:
        raise DataError(f"{f} is not a correction; correct the route again")
    return d


def correction_status(route_dir_: str | os.PathLike[str]) -> dict | None:
    """What ``virtr route show`` says of a corrected route: where it was corrected from, how
    far the path moved, the fit's residual and the stretches whose correction is interpolated
    (``correction.json`` without its field); None for a route ``virtr correct`` did not make;
    ``{"unreadable": why}`` for a ``correction.json`` that cannot be read as one (the rest of
    what ``route show`` says still holds).
    """
    f = Path(route_dir_) / CORRECTION_FILE
    if not f.is_file():
        return None
    try:
        d = _read_correction(f)
    except DataError as exc:
        return {"unreadable": str(exc)}
    fit = d.get("fit", {})
    return {
        "corrected_from": d.get("corrected_from"),
        "path_moved_m": d.get("path_moved_m"),
        "residual_rms_m": fit.get("residual_rms_m"),
        "horizontal_fraction": fit.get("horizontal_fraction"),
        "interpolated": d.get("interpolated"),
    }
