"""Evaluation: pose and path-tracking error metrics, marker error, tables, plots, reports.

The core is pure (arrays in, a saveable :class:`Result` out; :mod:`virtr.evaluate.metrics`);
readers, tables, figures and the HTML report are built around it::

    lat = lateral_error(teach_T_map_base, repeat_T_map_base, route="parking", name="r1")
    lat.save("SITE/runs/parking/r1/lateral.json")
    dev = repeat_deviation(lat, other)                 # repeat-to-repeat, along the path
    mk = marker_error(teach_offsets_m, measured_offsets_m, route="parking")
    t2 = table_ii([table_ii_row("VirT&R", measured=[mk], estimated=[lat])])
    write_report("report.html", "parking", tables=[t2],
                 figures=[("route", plot_route_error(lat))])
    r = ape(T_gt, T_est, "translation_part", "se3")     # evo's APE / RPE

Importing the package is cheap; matplotlib loads only when a figure is drawn.
"""

from __future__ import annotations

import importlib
from typing import Any

from virtr.evaluate import metrics as _metrics  # the pure core: numpy only, cheap

_EXPORTS = {
    **{n: _metrics.__name__ for n in _metrics.__all__},
    "read_tum_trajectory": "virtr.evaluate.trajectory_io",
    "read_kitti_poses": "virtr.evaluate.trajectory_io",
    "Column": "virtr.evaluate.tables",
    "Table": "virtr.evaluate.tables",
    "table_i": "virtr.evaluate.tables",
    "table_i_row": "virtr.evaluate.tables",
    "table_ii": "virtr.evaluate.tables",
    "table_ii_row": "virtr.evaluate.tables",
    "plot_route_error": "virtr.evaluate.plots",
    "plot_marker_errors": "virtr.evaluate.plots",
    "plot_error_along_path": "virtr.evaluate.plots",
    "Report": "virtr.evaluate.report",
    "ReportFigure": "virtr.evaluate.report",
    "write_report": "virtr.evaluate.report",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'virtr.evaluate' has no attribute {name!r}")
