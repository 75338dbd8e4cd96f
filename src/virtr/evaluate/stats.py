"""Summary statistics of an error series: one :class:`Stats` type used by every metric.

The first seven fields are evo's (``rmse mean median std min max sse``, with the same
definitions: population std, numpy median), so APE/RPE numbers compare one to one with evo.
The rest describe the magnitude ``|e|`` of signed errors such as lateral offsets: its maximum
and its 50/90/95/99th percentiles (numpy's linear interpolation). All values are in the unit of
the input (metres for lateral errors).

Example:
    >>> s = compute_stats([0.1, -0.2, 0.2])
    >>> s.count, round(s.rmse, 6), round(s.max_abs, 6), round(s.mean, 6)
    (3, 0.173205, 0.2, 0.033333)
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from virtr.core.errors import DataError, InputError

EVO_STATISTICS = ("rmse", "mean", "median", "std", "min", "max", "sse")
"""The statistics evo reports, by its names (and ours)."""


@dataclass(frozen=True)
class Stats:
    """Statistics of a 1-D series of errors ``e`` (K finite values, unit of the input).

    Attributes:
        count: K, the number of values.
        rmse: sqrt(mean(e^2)).
        mean: mean(e) (for signed errors: the bias).
        median: median(e).
        std: population standard deviation of e (ddof = 0, as evo).
        min: min(e).
        max: max(e).
        sse: sum(e^2).
        max_abs: max(|e|).
        p50_abs: 50th percentile of |e|.
        p90_abs: 90th percentile of |e|.
        p95_abs: 95th percentile of |e|.
        p99_abs: 99th percentile of |e|.

    Example:
        >>> s = compute_stats([3.0, -4.0])
        >>> round(s.rmse, 6), s.max_abs, s.min, s.p50_abs
        (3.535534, 4.0, -4.0, 3.5)
    """

    count: int
    rmse: float
    mean: float
    median: float
    std: float
    min: float
    max: float
    sse: float
    max_abs: float
    p50_abs: float
    p90_abs: float
    p95_abs: float
    p99_abs: float

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict of all fields."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Stats:
        """Inverse of :meth:`to_dict`.

        Raises:
            DataError: a field is missing (the dict is not a saved Stats).
        """
        names = [f.name for f in dataclasses.fields(cls)]
        missing = [n for n in names if n not in data]
        if missing:
            raise DataError(f"stats record lacks {missing}; it was not written by Stats.to_dict")
        return cls(count=int(data["count"]), **{n: float(data[n]) for n in names if n != "count"})

    def evo(self) -> dict[str, float]:
        """The statistics evo reports, ``{name: value}`` (names in :data:`EVO_STATISTICS`)."""
        return {n: float(getattr(self, n)) for n in EVO_STATISTICS}

    def scaled(self, factor: float) -> Stats:
        """The same statistics for errors multiplied by ``factor > 0`` (e.g. 100: m -> cm)."""
        if not factor > 0:
            raise InputError(f"factor must be > 0 (a unit change), got {factor}")
        f = float(factor)
        return Stats(
            count=self.count,
            **{
                n.name: getattr(self, n.name) * (f * f if n.name == "sse" else f)
                for n in dataclasses.fields(self)
                if n.name != "count"
            },
        )


def compute_stats(errors: np.ndarray | Sequence[float], what: str = "errors") -> Stats:
    """:class:`Stats` of a 1-D series of finite errors.

    Args:
        errors: (K,) errors, K >= 1, any unit (the statistics keep it).
        what: what to call the series in an error message.

    Raises:
        InputError: not 1-D, empty, or NaN/inf present.
    """
    e = np.asarray(errors, dtype=np.float64)
    if e.ndim != 1:
        raise InputError(f"{what} must be a 1-D series, got shape {e.shape}")
    if len(e) == 0:
        raise InputError(
            f"{what} is empty, so there is nothing to summarise; check that the samples overlap "
            "the reference (time association, path ends, markings measured)"
        )
    if not np.all(np.isfinite(e)):
        raise InputError(f"{what} contains NaN or inf; drop the missing values first")
    sq = e * e
    a = np.abs(e)
    p50, p90, p95, p99 = np.percentile(a, [50.0, 90.0, 95.0, 99.0])
    return Stats(
        count=len(e),
        rmse=float(np.sqrt(np.mean(sq))),
        mean=float(np.mean(e)),
        median=float(np.median(e)),
        std=float(np.std(e)),
        min=float(np.min(e)),
        max=float(np.max(e)),
        sse=float(np.sum(sq)),
        max_abs=float(np.max(a)),
        p50_abs=float(p50),
        p90_abs=float(p90),
        p95_abs=float(p95),
        p99_abs=float(p99),
    )
