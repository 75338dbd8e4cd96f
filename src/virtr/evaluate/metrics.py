"""The pure evaluation core in one place: arrays in, a saveable :class:`Result` out.

No file I/O, plotting or CLI here (only :meth:`Result.save` / :meth:`Result.load`); those
wrap it, as in evo. The pieces live in small modules and are re-exported:

- :mod:`virtr.evaluate.pose_error`: :func:`ape`, :func:`rpe` (evo's definitions),
  :func:`align_trajectory`; :mod:`virtr.evaluate.sync`: :func:`associate_by_time`.
- :mod:`virtr.evaluate.lateral`: :func:`lateral_error` against a teach path,
  :func:`repeat_deviation` between two repeats.
- :mod:`virtr.evaluate.markers`: :func:`marker_error`, the paper's measured error.
- :mod:`virtr.evaluate.stats`: :class:`Stats`, :func:`compute_stats`.
- :mod:`virtr.evaluate.result`: :class:`Result`, the JSON round trip.

Example:
    >>> import numpy as np
    >>> teach = np.column_stack([np.linspace(0.0, 20.0, 201), np.zeros(201)])
    >>> lat = lateral_error(teach, teach + [0.0, 0.2], route="line")
    >>> round(lat.stats.rmse, 9), lat.stats.count
    (0.2, 201)
"""

from virtr.evaluate.lateral import (
    LateralConfig,
    LateralErrorResult,
    RepeatDeviationResult,
    lateral_error,
    repeat_deviation,
    teach_polyline,
)
from virtr.evaluate.markers import MarkerErrorResult, marker_error
from virtr.evaluate.pose_error import (
    Alignment,
    PoseErrorResult,
    PoseRelation,
    align_trajectory,
    ape,
    rpe,
    rpe_pairs,
)
from virtr.evaluate.result import RESULT_FORMAT, Result
from virtr.evaluate.stats import EVO_STATISTICS, Stats, compute_stats
from virtr.evaluate.sync import associate_by_time

__all__ = [
    "EVO_STATISTICS",
    "RESULT_FORMAT",
    "Alignment",
    "LateralConfig",
    "LateralErrorResult",
    "MarkerErrorResult",
    "PoseErrorResult",
    "PoseRelation",
    "RepeatDeviationResult",
    "Result",
    "Stats",
    "align_trajectory",
    "ape",
    "associate_by_time",
    "compute_stats",
    "lateral_error",
    "marker_error",
    "repeat_deviation",
    "rpe",
    "rpe_pairs",
    "teach_polyline",
]
