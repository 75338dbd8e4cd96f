"""The live run's folder: the same as a twin repeat's, plus the link's own figures.

``SITE/runs/<route>/<run-id>/`` with ``log.npz`` (:data:`virtr.repeat.record.LOG_FIELDS`;
``T_world_base_true`` when the twin's truth topic covered every cloud), ``config.json`` and
``summary.json`` (the figures of ``virtr repeat`` and a ``link`` block: clouds received,
used, dropped; latency; command period jitter), and the repeat vertices in the route's graph,
so ``virtr evaluate`` reads it like any repeat.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from virtr.repeat.loop import _figures  # the figures `virtr repeat` reports, computed alike
from virtr.repeat.record import STATE_CODES, RunLog, repeat_vertices, write_run
from virtr.repeat.teachmap import TeachMap
from virtr.repeat.truthframe import teach_path_in_truth


def append_row(log: RunLog, stamp_ns: int, out: Any, cmd: Any, sent: tuple[float, float]) -> None:
    """One cloud's row (``out``: EstimatorOutput, ``cmd``: TrackerCommand; no truth yet: it is
    filled in from the truth topic when the run is saved)."""
    est = out.chain
    log.append(
        stamp_ns=stamp_ns,
        trunk_id=est.trunk_id,
        T_vertex_base_est=est.T_trunk_base,
        T_map_base_est=est.T_map_base,
        T_odom_base_est=out.T_odom_base,
        status=STATE_CODES[est.state],
        accepted=est.accepted,
        matched_ratio=est.matched_ratio,
        min_eigenvalue=est.min_eigenvalue,
        odometry_ok=out.odometry_ok,
        cmd=sent,
        lateral_error_est_m=cmd.lateral_error_m,
        arc_length_m=cmd.arc_length_m,
        t_estimator_s=out.total_s,
        t_control_s=cmd.solve_time_s,
        sigma_lateral_m=est.sigma_lateral_m,
        strain_map=est.strain_map,
        T_world_base_true=None,
    )


def link_figures(
    received: int,
    used: int,
    replaced: int,
    late: int,
    decode_errors: int,
    latency_s: list[float],
    jitter_s: np.ndarray,
    transport_s: list[float] | None = None,
) -> dict[str, Any]:
    """The link block of summary.json (latency: publish -> estimate and command done;
    transport: publish -> arrival)."""
    lat = np.asarray(latency_s, dtype=np.float64)
    tr = np.asarray(transport_s or [], dtype=np.float64)
    return {
        "clouds_received": received,
        "clouds_used": used,
        "clouds_replaced_by_newer": replaced,
        "clouds_dropped_late": late,
        "cloud_decode_errors": decode_errors,
        "cloud_latency_ms_median": float(np.median(lat) * 1e3) if lat.size else None,
        "cloud_latency_ms_p95": float(np.percentile(lat, 95) * 1e3) if lat.size else None,
        "cloud_transport_ms_median": float(np.median(tr) * 1e3) if tr.size else None,
        "cmd_period_jitter_ms_p99": float(np.percentile(jitter_s, 99) * 1e3)
        if jitter_s.size
        else None,
    }


def save_live_run(
    site: Path,
    route: str,
    run_id: str,
    tmap: TeachMap,
    log: RunLog,
    truth_rows: list[np.ndarray | None],
    config: dict[str, Any],
    summary: dict[str, Any],
    wall_s: float,
    append_to_graph: bool,
    spacing_m: float,
    metric_map_odom_m: np.ndarray | None = None,
) -> tuple[Path, dict[str, Any]]:
    """Write the run folder (truth only if every row has it, the recorded metric map if any)
    and append the repeat vertices."""
    if truth_rows and all(T is not None for T in truth_rows):
        log.rows["T_world_base_true"] = list(truth_rows)
    else:
        log.rows["T_world_base_true"] = [None] * len(log)
        summary["truth"] = "none" if not any(T is not None for T in truth_rows) else "partial"
    arrays = log.arrays()
    V = tmap.vertices
    truth_xy = None
    if "T_world_base_true" in arrays:
        truth_xy = teach_path_in_truth(site, route, V.T_map_vertex, tmap.source)
    summary.update(_figures(arrays, truth_xy, wall_s))
    run_dir = write_run(site, route, run_id, log, config, summary, metric_map_odom_m)
    if append_to_graph:
        submap_of = {
            int(i): (int(s), T)
            for i, s, T in zip(V.ids, V.submap_ids, V.T_submap_vertex, strict=True)
        }
        verts, edges = repeat_vertices(
            run_id, tmap.store.next_vertex_id(), arrays, submap_of, spacing_m
        )
        tmap.store.append_repeat(run_id, verts, edges, renumber=True)
    return run_dir, summary
