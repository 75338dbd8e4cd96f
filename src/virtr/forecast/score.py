"""How well a forecast predicted a repeat: hit and false-alarm rates per stretch.

A stretch is *weak in the repeat* when it overlaps one of the run's stretches of weak
localization as the evaluation defines them (:func:`virtr.evaluate.runs.weak_stretches_m`:
scans driven without an accepted registration, dead reckoning or lost, merged, at least
0.5 m long). A repeat the supervisor stopped while it was not localized (e.g. on the open
field, within its first metre) also shows the place it stopped at as weak, however short the
stretch it could drive there: the evaluation reports such a run as not completed. Only the
stretches the repeat drove are scored: those it covered for at least half their length, and
the one it stopped in when its weak localization lies there.

Example:
    >>> import numpy as np
    >>> from virtr.forecast.localizability import Stretch
    >>> def st(i, q):
    ...     return Stretch(i, 5.0 * i, 5.0 * i + 5, q, (), 5, 0, 1.0, 1.0, 0.0,
    ...                    np.zeros((0, 2)), np.zeros(0))
    >>> s = score_stretches([st(0, "good"), st(1, "weak"), st(2, "weak")], [(6.0, 9.0)], 15.0)
    >>> s.hits, s.misses, s.false_alarms, s.correct_good
    (1, 0, 1, 1)
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from virtr.core.errors import DataError
from virtr.forecast.localizability import Stretch


@dataclass(frozen=True)
class ForecastScore:
    """Confusion counts of forecast-weak against repeat-weak stretches.

    Attributes:
        scored: stretches the repeat drove. hits: weak in both. misses: weak in the repeat
            only. false_alarms: forecast weak, good in the repeat. correct_good: good in both.
        repeat_weak_m: the repeat's weak intervals (start, end), teach arc length, m.
        reached_m: how far along the teach path the repeat got, m.
        near: flagged stretches, good in the repeat, within the matching tolerance of one of
            its weak intervals (counted neither as hits nor as false alarms; 0 when strict).
    """

    scored: int
    hits: int
    misses: int
    false_alarms: int
    correct_good: int
    repeat_weak_m: tuple[tuple[float, float], ...]
    reached_m: float
    near: int = 0

    @property
    def hit_rate(self) -> float | None:
        """Share of the repeat's weak stretches the forecast flagged (None: there were none)."""
        n = self.hits + self.misses
        return self.hits / n if n else None

    @property
    def false_alarm_rate(self) -> float | None:
        """Share of the repeat's good stretches the forecast flagged (None: there were none)."""
        n = self.false_alarms + self.correct_good
        return self.false_alarms / n if n else None

    @property
    def false_discovery_rate(self) -> float | None:
        """Share of the flagged (scored) stretches that the repeat drove well (None: none)."""
        n = self.hits + self.false_alarms
        return self.false_alarms / n if n else None


def score_stretches(
    stretches: Sequence[Stretch],
    repeat_weak_m: Sequence[tuple[float, float]],
    reached_m: float,
    tolerance_m: float = 0.0,
) -> ForecastScore:
    """Score forecast stretches against a repeat's weak intervals (module docstring).

    Args:
        stretches: the forecast's stretches.
        repeat_weak_m: (start, end) teach arc lengths of the repeat's weak localization, m.
        reached_m: the farthest teach arc length the repeat reached, m.
        tolerance_m: matching tolerance along the route, m: a repeat-weak stretch also counts
            as flagged when a flagged stretch lies within this of its weak interval, and a
            flagged stretch within this of a weak interval is no false alarm (0: strict).
    """
    weak_iv = [(float(a), float(b)) for a, b in repeat_weak_m if float(a) <= reached_m]
    tol = float(tolerance_m)

    def touches(a: float, b: float, lo: float, hi: float) -> bool:
        return a < hi and (b > lo or (a == b and a >= lo))

    scored = [
        s
        for s in stretches
        if min(s.end_m, reached_m) - s.start_m >= 0.5 * (s.end_m - s.start_m)
        or (s.start_m <= reached_m and any(touches(a, b, s.start_m, s.end_m) for a, b in weak_iv))
    ]
    flagged = [s for s in scored if s.weak]
    counts = {"h": 0, "m": 0, "f": 0, "c": 0, "n": 0}
    for s in scored:
        mine = [(a, b) for a, b in weak_iv if touches(a, b, s.start_m, s.end_m)]
        if mine:
            near = s.weak or any(
                touches(a - tol, b + tol, f.start_m, f.end_m) for a, b in mine for f in flagged
            )
            counts["h" if near else "m"] += 1
        elif (
            s.weak
            and tol > 0
            and any(touches(a - tol, b + tol, s.start_m, s.end_m) for a, b in weak_iv)
        ):
            counts["n"] += 1  # flagged next to a weak interval: neither hit nor false alarm
        else:
            counts["f" if s.weak else "c"] += 1
    return ForecastScore(len(scored), counts["h"], counts["m"], counts["f"], counts["c"],
                         tuple(weak_iv), float(reached_m), counts["n"])  # fmt: skip


def run_weak_stretches(run_dir: str | os.PathLike[str]) -> tuple[list[tuple[float, float]], float]:
    """The repeat's weak intervals (m, the evaluation's definition, plus where the supervisor
    stopped it while not localized) and how far along the teach path it got (m).

    Raises:
        DataError: the run folder has no readable log.npz or summary.json (re-run the repeat).
    """
    import json

    from virtr.evaluate.runs import weak_stretches_m

    log, summ = Path(run_dir) / "log.npz", Path(run_dir) / "summary.json"
    try:
        with np.load(log) as z:
            status, arc = z["status"], z["arc_length_m"].astype(np.float64)
        summary = json.loads(summ.read_text())
    except (OSError, KeyError, ValueError) as exc:
        raise DataError(f"cannot read {log} / {summ} ({exc}); re-run `virtr repeat`") from None
    if len(arc) == 0:
        return [], 0.0
    weak = weak_stretches_m(status, arc)
    stopped = not summary.get("completed") and not str(summary.get("stop_reason", "")).startswith(
        "timeout"
    )
    if stopped and status[-1] != 0:  # stopped for want of localization: weak where it stood
        k = len(status) - 1
        while k > 0 and status[k - 1] != 0:
            k -= 1
        a, b = float(arc[k]), float(arc[-1])
        if not any(x <= b and y >= a for x, y in weak):
            weak.append((round(a, 1), round(b, 1)))
    return weak, float(np.max(arc))
