"""Write an evaluation: Table I and II (Markdown, CSV, JSON), plots, one HTML report, JSON.

``write_evaluation(evaluations, out_dir)`` writes into ``out_dir``:
``table_ii.{md,csv,json}``, ``table_i.{md,csv,json}``, ``<route>_error_map.png`` (Fig. 5),
``<route>_error_along_path.png``, ``<route>_markers.png`` (Fig. 4, with markings),
``evaluation.json`` (every figure's numbers) and ``report.html`` (self-contained).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from virtr.evaluate.runs import RouteEvaluation
from virtr.io.atomic import write_json

TIRE_HALF_WIDTH_CM = 12.0
"""Half the Warthog's 24 cm tire width: the band drawn on error-along-path plots."""


def tables(evaluations: Sequence[RouteEvaluation]) -> tuple[Any, Any]:
    """(Table II, Table I) of the evaluations (one row per modality and route label)."""
    from virtr.evaluate.tables import (
        TABLE_II_COLUMNS,
        table_i,
        table_i_row,
        table_ii,
        table_ii_row,
    )

    rows_ii, rows_i = [], []
    for ev in evaluations:
        done = sum(bool(h["completed"]) for h in ev.health.values())
        completed = f"{done}/{len(ev.health)}"
        if not ev.measured and not ev.estimated:  # every repeat stopped before the start
            rows_ii.append(
                {c.key: None for c in TABLE_II_COLUMNS}
                | {"modality": ev.modality, "route": ev.label, "completed": completed}
            )
            rows_i.append(
                {
                    "route": ev.label,
                    "teach_distance_m": ev.teach_length_m,
                    "repeats": len(ev.runs),
                    "km_driven": 0.0,
                    "modality": ev.modality,
                }
            )
            continue
        row = table_ii_row(
            ev.modality,
            measured=list(ev.measured),
            estimated=list(ev.estimated),
            route=ev.label,
            completed=completed,
            band95_pct=ev.band95_pct(),
        )
        rows_ii.append(row)
        r1 = table_i_row(list(ev.measured or ev.estimated), route=ev.label)
        rows_i.append({**r1, "modality": ev.modality})
    return table_ii(rows_ii), table_i(
        [{k: v for k, v in r.items() if k != "modality"} for r in _merge_i(rows_i)]
    )


def _merge_i(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One Table I row per route label: repeats and km summed over modalities."""
    out: dict[str, dict[str, Any]] = {}
    for r in rows:
        o = out.setdefault(r["route"], {**r, "repeats": 0, "km_driven": 0.0})
        o["repeats"] += r["repeats"]
        o["km_driven"] += r["km_driven"]
        o["teach_distance_m"] = max(o["teach_distance_m"], r["teach_distance_m"])
    return list(out.values())


def write_evaluation(
    evaluations: Sequence[RouteEvaluation],
    out_dir: str | os.PathLike[str],
    title: str = "",
    notes: Sequence[str] = (),
) -> Path:
    """Write tables, plots, JSON and the HTML report (module docstring); returns report.html.

    ``notes`` (e.g. what failed and was left out) head the report's notes and evaluation.json.
    """
    from virtr.evaluate.plots import plot_error_along_path, plot_marker_errors, plot_route_error
    from virtr.evaluate.report import ReportFigure, write_report

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t2, t1 = tables(evaluations)
    for t, name in ((t2, "table_ii"), (t1, "table_i")):
        for fmt in ("md", "csv", "json"):
            t.write(out / f"{name}.{fmt}", fmt)
    figures: list[ReportFigure] = []
    data: dict[str, Any] = {"table_ii": t2.records(), "table_i": t1.records(), "routes": {}}
    for ev in evaluations:
        tag = f"{ev.route}"
        main = ev.measured or ev.estimated
        kind = "measured" if ev.measured else "T&R-estimated"
        png = plot_route_error(
            main[0],
            out / f"{tag}_error_map.png",
            title=f"{ev.modality} {ev.label}: {kind} lateral error, {main[0].name}",
        )
        figures.append(
            ReportFigure(
                f"{ev.modality} {ev.label}: route coloured by {kind} lateral error (Fig. 5)", png
            )
        )
        png = plot_error_along_path(
            list(main),
            path=out / f"{tag}_error_along_path.png",
            title=f"{ev.modality} {ev.label}: {kind} error along the path",
            band_cm=TIRE_HALF_WIDTH_CM,
        )
        figures.append(
            ReportFigure(
                f"{ev.modality} {ev.label}: {kind} lateral error along the "
                "path, all repeats (dashed: half a tire width)",
                png,
            )
        )
        if ev.markers is not None:
            png = plot_marker_errors(ev.markers, out / f"{tag}_markers.png")
            figures.append(
                ReportFigure(
                    f"{ev.modality} {ev.label}: error at each ground "
                    "marking over the repeats (Fig. 4)",
                    png,
                )
            )
        data["routes"][ev.route] = {
            "modality": ev.modality,
            "label": ev.label,
            "teach_length_m": ev.teach_length_m,
            "estimated": [r.to_dict() | {"teach_xy_m": None} for r in ev.estimated],
            "measured": [r.to_dict() | {"teach_xy_m": None} for r in ev.measured],
            "markers": None if ev.markers is None else ev.markers.to_dict(),
            "repeat_to_repeat": [d.stats.to_dict() for d in ev.deviations],
            "trust_gap_cm": ev.trust_gap_cm(),
            "health": ev.health,
        }
    data["notes"] = list(notes)
    write_json(out / "evaluation.json", data)
    notes = [
        *notes,
        "T&R-estimated: the robot's own pose estimates against the teach path (teach map "
        "frame). Measured: the twin's true poses against the teach path mapped into the true "
        "world. The gap between them says how far to trust the robot's own estimate.",
    ]
    for ev in evaluations:
        for k, v in ev.health.items():
            if v["completed"] and not v["lost_scans"] and not v["weak_localization_m"]:
                continue
            where = ", ".join(f"{a:.0f}-{b:.0f} m" for a, b in v["weak_localization_m"])
            notes.append(
                f"{ev.modality} {ev.label} {k}: "
                f"{'completed' if v['completed'] else 'NOT completed'}"
                f" ({v['stop_reason'] or 'no stop'}); localized "
                f"{v['localized_fraction'] * 100:.0f} % of scans, {v['lost_scans']} lost"
                + (f"; weak localization (no accepted registration) along {where}" if where else "")
                + (
                    f"; reached {v['markings_reached']} markings"
                    if v.get("markings_reached") is not None and not v["completed"]
                    else ""
                )
                + (f"; why: {v['localization_rejected']}" if v["localization_rejected"] else "")
            )
    return write_report(
        out / "report.html", title or "virtr evaluation", (t2, t1), figures, notes=notes
    )
