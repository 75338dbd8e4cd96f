"""What a repeat records: one row per scan, a run folder, and repeat vertices in the graph.

The run folder ``SITE/runs/<route>/<run-id>/`` holds

- ``log.npz``: per scan, the fields of :data:`LOG_FIELDS` (estimates in the teach map's frame,
  truth in the world's frame; truth is absent when replaying real scans),
- ``config.json``: the repeat's whole configuration, ``summary.json``: its figures,
- ``metric_map.ply`` (only when the repeat recorded one, ``virtr repeat --record-map``): the
  scans' points in the odometry frame (``T_odom_base_est``), voxel-thinned: a metric map of
  the route as the robot saw it (what :mod:`virtr.correct` fits the reconstruction to),

written into a temporary folder that is renamed into place when complete.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from virtr.core import se3
from virtr.core.errors import InputError
from virtr.core.types import Vertex
from virtr.graph.types import Edge
from virtr.io.atomic import atomic_dir, write_json

STATE_CODES = {"localized": 0, "dead_reckoning": 1, "lost": 2}
"""``status`` codes in log.npz."""

LOG_FIELDS = {
    "stamp_ns": "(K,) int64 scan time since the run's start, ns",
    "trunk_id": "(K,) int64 trunk teach vertex id",
    "T_vertex_base_est": "(K, 4, 4) estimated robot pose in the trunk vertex frame",
    "T_map_base_est": "(K, 4, 4) estimated robot pose in the teach map frame",
    "T_odom_base_est": "(K, 4, 4) the LiDAR odometry's robot pose in its own frame",
    "status": "(K,) int8 localization state (STATE_CODES)",
    "accepted": "(K,) bool this scan's localization was accepted",
    "matched_ratio": "(K,) float32 share of scan points matched to the submap (nan: none)",
    "min_eigenvalue": "(K,) float32 smallest registration Hessian eigenvalue per point",
    "odometry_ok": "(K,) bool the odometry could use the scan",
    "cmd": "(K, 2) float32 commanded (v m/s, omega rad/s) after the supervisor",
    "lateral_error_est_m": "(K,) float32 estimated signed lateral error (+ left)",
    "arc_length_m": "(K,) float32 progress along the teach path",
    "t_estimator_s": "(K,) float32 computer time of odometry + localization, s",
    "t_control_s": "(K,) float32 computer time of the MPC, s",
    "sigma_lateral_m": "(K,) float32 the estimator's own 1-sigma lateral uncertainty, m",
    "strain_map": "(K, 5) float32 estimated map strain (exx, eyy, exy, ezx, ezy), map frame",
    "T_world_base_true": "(K, 4, 4) true robot pose in the twin's world (twin only)",
}

METRIC_MAP = "metric_map.ply"
"""A run's recorded metric map (odometry frame), when it recorded one."""

RUN_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
"""What a run id may be: a plain folder name."""


@dataclass
class RunLog:
    """Rows appended per scan; :meth:`arrays` stacks them for ``log.npz``."""

    rows: dict[str, list[Any]] = field(default_factory=lambda: {k: [] for k in LOG_FIELDS})

    def append(self, **values: Any) -> None:
        """Add one scan's values (every key of LOG_FIELDS; truth may be None)."""
        missing = set(LOG_FIELDS) - set(values)
        if missing:
            raise InputError(f"RunLog.append misses {sorted(missing)}")
        for k in LOG_FIELDS:
            self.rows[k].append(values[k])

    def __len__(self) -> int:
        return len(self.rows["stamp_ns"])

    def arrays(self) -> dict[str, np.ndarray]:
        """The log as arrays (truth left out when it was not recorded)."""
        dtypes = {
            "stamp_ns": np.int64,
            "trunk_id": np.int64,
            "status": np.int8,
            "accepted": bool,
            "odometry_ok": bool,
        }
        out: dict[str, np.ndarray] = {}
        for k, vals in self.rows.items():
            if k == "T_world_base_true" and (not vals or vals[0] is None):
                continue
            if k.startswith("T_"):
                out[k] = np.asarray(vals, dtype=np.float64).reshape(-1, 4, 4)
            elif k == "cmd":
                out[k] = np.asarray(vals, dtype=np.float32).reshape(-1, 2)
            elif k == "strain_map":
                out[k] = np.asarray(vals, dtype=np.float32).reshape(-1, 5)
            else:
                out[k] = np.asarray(vals, dtype=dtypes.get(k, np.float32))
        return out


def runs_dir(site_dir: str | os.PathLike[str], route: str) -> Path:
    """``SITE/runs/<route>``."""
    return Path(site_dir) / "runs" / route


RESERVED_PREFIX = ".reserved-"
"""A run id being recorded is held by an empty folder ``SITE/runs/<route>/.reserved-<id>``
(:func:`reserve_run_id`); listings skip hidden names."""


def new_run_id(site_dir: str | os.PathLike[str], route: str, prefix: str = "repeat") -> str:
    """The next ``<prefix>-NNN`` under ``SITE/runs/<route>`` neither written nor reserved."""
    d = runs_dir(site_dir, route)
    used = {p.name.removeprefix(RESERVED_PREFIX) for p in d.iterdir()} if d.is_dir() else set()
    k = 1
    while f"{prefix}-{k:03d}" in used:
        k += 1
    return f"{prefix}-{k:03d}"


@contextmanager
def reserve_run_id(
    site_dir: str | os.PathLike[str], route: str, prefix: str = "repeat"
) -> Iterator[str]:
    """Hold the next free run id while a run is recorded; yields it.

    Two repeats of one route started together (two shells, a script running several) would
    otherwise both pick the same next id, and the second would fail only when it writes its
    finished run. The id is held by creating its reservation folder (``os.mkdir``: atomic,
    so one process wins and the other takes the next id); the reservation goes when the block
    ends, whether the run was written or not. One left by a killed process only makes later
    runs skip its number.
    """
    d = runs_dir(site_dir, route)
    d.mkdir(parents=True, exist_ok=True)
    while True:
        run_id = new_run_id(site_dir, route, prefix)
        mark = d / f"{RESERVED_PREFIX}{run_id}"
        try:
            os.mkdir(mark)
        except FileExistsError:
            continue  # another process reserved it between the listing and the mkdir
        break
    try:
        yield run_id
    finally:
        with suppress(OSError):
            os.rmdir(mark)


def write_run(
    site_dir: str | os.PathLike[str],
    route: str,
    run_id: str,
    log: RunLog,
    config: dict[str, Any],
    summary: dict[str, Any],
    metric_map_odom_m: np.ndarray | None = None,
) -> Path:
    """Write the run folder atomically; returns its path.

    Args:
        metric_map_odom_m: (P, 3) recorded map points in the odometry frame, metres, written
            as :data:`METRIC_MAP` (None: none recorded).
    """
    if not RUN_ID.match(run_id):
        raise InputError(f"invalid run id {run_id!r}: letters, digits, '_', '.', '-'")
    out = runs_dir(site_dir, route) / run_id
    if out.exists():
        raise InputError(f"run {out} exists already; choose another run id")
    with atomic_dir(out) as tmp:
        arrays = log.arrays()
        with open(tmp / "log.npz", "wb") as f:
            np.savez_compressed(f, **arrays)
        write_json(tmp / "config.json", config)
        write_json(tmp / "summary.json", {"route": route, "run_id": run_id, **summary})
        if metric_map_odom_m is not None:
            from virtr.io.ply import write_cloud_ply

            write_cloud_ply(tmp / METRIC_MAP, np.asarray(metric_map_odom_m, dtype=np.float32))
    return out


def repeat_vertices(
    run_id: str,
    first_id: int,
    log: dict[str, np.ndarray],
    submap_of: dict[int, tuple[int, np.ndarray]],
    spacing_m: float = 0.3,
    angle_deg: float = 10.0,
) -> tuple[list[Vertex], list[Edge]]:
    """Repeat vertices every ``spacing_m`` / ``angle_deg`` of the estimated path, with edges.

    Each vertex links to its trunk's submap vertex; temporal edges join consecutive repeat
    vertices, and a spatial edge joins the trunk teach vertex to each vertex whose scan was
    localized (``T_trunk_repeatvertex`` = the accepted estimate).

    Args:
        log: arrays of :class:`RunLog` (needs stamp_ns, trunk_id, T_vertex_base_est,
            T_map_base_est, accepted).
        submap_of: teach vertex id -> (submap vertex id, T_submapvertex_vertex (4, 4)).
    """
    T = log["T_map_base_est"]
    keep = [0]
    for k in range(1, len(T)):
        d = se3.relative(T[keep[-1]], T[k])
        ang = np.degrees(se3.rotation_angle(d[:3, :3]))
        if np.linalg.norm(d[:3, 3]) >= spacing_m or ang >= angle_deg:
            keep.append(k)
    vertices: list[Vertex] = []
    edges: list[Edge] = []
    for j, k in enumerate(keep):
        trunk = int(log["trunk_id"][k])
        sv, T_sv_trunk = submap_of[trunk]
        T_trunk_v = log["T_vertex_base_est"][k]
        vid = first_id + j
        vertices.append(
            Vertex(vid, int(log["stamp_ns"][k]), T[k], run_id, "repeat", sv, T_sv_trunk @ T_trunk_v)
        )
        if j > 0:
            edges.append(Edge(vid - 1, vid, se3.relative(T[keep[j - 1]], T[k]), "repeat"))
        if bool(log["accepted"][k]):
            edges.append(Edge(trunk, vid, T_trunk_v, "repeat", "spatial"))
    return vertices, edges
