"""The paper's tables as data: Table I (routes driven) and Table II (path-tracking error).

A :class:`Table` is a title, named columns and a list of dict rows (JSON-ready values, None
for a missing one); it renders to Markdown, plain text, CSV, JSON and HTML and writes any of
them atomically. Rows are built from metric results, which carry their route: a row never
pools results of different routes (:class:`~virtr.core.errors.InputError`).

- Table I, one row per route: teach distance (m), number of repeats, km driven in repeats.
- Table II, one row per modality x route: T&R-estimated lateral RMSE and max |e| (cm), and
  measured RMSE and max |e| (cm, from ground truth or the markers).

Example:
    >>> import numpy as np
    >>> from virtr.evaluate.markers import marker_error
    >>> m = marker_error([1.0, 1.0], [[1.1, 0.8]], route="parking")
    >>> t = table_ii([table_ii_row("VirT&R", measured=[m])])
    >>> t.rows[0]["route"], round(t.rows[0]["meas_rmse_cm"], 2), t.rows[0]["est_rmse_cm"]
    ('parking', 15.81, None)
"""

from __future__ import annotations

import csv
import html
import io
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from virtr.core.errors import InputError
from virtr.evaluate.stats import compute_stats

MISSING = "-"
"""How a missing value (None) is shown in Markdown, text and HTML (CSV leaves it empty)."""


@dataclass(frozen=True)
class Column:
    """One column: the row key, its header, and the decimals shown for floats.

    Example:
        >>> Column("km_driven", "Driven [km]", 2).decimals
        2
    """

    key: str
    header: str
    decimals: int = 1


@dataclass(frozen=True, eq=False)
class Table:
    """A titled table of dict rows.

    Attributes:
        title: caption.
        columns: the columns, in order.
        rows: one dict per row, keyed by column key (None = missing).

    Example:
        >>> t = Table("demo", (Column("route", "Route"), Column("x_m", "x [m]", 2)),
        ...           ({"route": "a", "x_m": 1.234},))
        >>> print(t.to_markdown())
        | Route | x [m] |
        |---|---:|
        | a | 1.23 |
    """

    title: str
    columns: tuple[Column, ...]
    rows: tuple[dict[str, Any], ...]

    def __post_init__(self) -> None:
        keys = [c.key for c in self.columns]
        for i, r in enumerate(self.rows):
            missing = [k for k in keys if k not in r]
            if missing:
                raise InputError(f"table {self.title!r} row {i} lacks {missing}; give all columns")

    def records(self) -> list[dict[str, Any]]:
        """The rows as a list of dicts (copies), columns in order."""
        return [{c.key: r[c.key] for c in self.columns} for r in self.rows]

    def _cell(self, c: Column, v: Any) -> str:
        if v is None:
            return MISSING
        if isinstance(v, float | np.floating):
            return f"{float(v):.{c.decimals}f}"
        return str(v)

    def _grid(self) -> list[list[str]]:
        return [[self._cell(c, r[c.key]) for c in self.columns] for r in self.rows]

    def to_markdown(self) -> str:
        """GitHub Markdown; text columns left-aligned, numeric ones right-aligned."""
        numeric = [
            all(isinstance(r[c.key], int | float | type(None)) for r in self.rows)
            and any(r[c.key] is not None for r in self.rows)
            for c in self.columns
        ]
        lines = ["| " + " | ".join(c.header for c in self.columns) + " |"]
        lines.append("|" + "|".join("---:" if n else "---" for n in numeric) + "|")
        lines += ["| " + " | ".join(row) + " |" for row in self._grid()]
        return "\n".join(lines)

    def to_text(self) -> str:
        """Plain text: title, then columns padded to a common width."""
        grid = [[c.header for c in self.columns], *self._grid()]
        w = [max(len(row[j]) for row in grid) for j in range(len(self.columns))]
        fmt = ["  ".join(cell.ljust(w[j]) for j, cell in enumerate(row)).rstrip() for row in grid]
        return "\n".join([self.title, *fmt[:1], "  ".join("-" * x for x in w), *fmt[1:]])

    def to_csv(self) -> str:
        """CSV with the column keys as header, full float precision, empty = missing."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow([c.key for c in self.columns])
        for r in self.records():
            w.writerow(
                [
                    "" if v is None else (repr(float(v)) if isinstance(v, float) else v)
                    for v in r.values()
                ]
            )
        return buf.getvalue()

    def to_json(self) -> str:
        """``{"title", "columns": [{key, header}], "rows": [...]}`` as indented JSON."""
        cols = [{"key": c.key, "header": c.header} for c in self.columns]
        return json.dumps(
            {"title": self.title, "columns": cols, "rows": self.records()},
            indent=2,
            allow_nan=False,
        )

    def to_html(self) -> str:
        """An HTML ``<table>`` with a caption (escaped; no styles or links)."""
        head = "".join(f"<th>{html.escape(c.header)}</th>" for c in self.columns)
        body = "".join(
            "<tr>" + "".join(f"<td>{html.escape(x)}</td>" for x in row) + "</tr>"
            for row in self._grid()
        )
        return (
            f"<table><caption>{html.escape(self.title)}</caption><thead><tr>{head}</tr>"
            f"</thead><tbody>{body}</tbody></table>"
        )

    def write(self, path: str | os.PathLike[str], fmt: str | None = None) -> Path:
        """Write atomically as ``fmt`` (md, txt, csv, json, html; default: by suffix)."""
        from virtr.io.atomic import atomic_open

        p = Path(path)
        kind = (fmt or p.suffix.lstrip(".")).lower()
        render = {
            "md": self.to_markdown,
            "txt": self.to_text,
            "csv": self.to_csv,
            "json": self.to_json,
            "html": self.to_html,
        }.get(kind)
        if render is None:
            raise InputError(f"unknown table format {kind!r}; use md, txt, csv, json or html")
        with atomic_open(p, "wb") as f:
            f.write((render() + ("" if kind == "csv" else "\n")).encode("utf-8"))
        return p


def _route_of(results: Sequence[Any], route: str | None, what: str) -> str:
    """The one route all results (and ``route``, if given) name; InputError otherwise."""
    for r in results:
        if not (hasattr(r, "route") and hasattr(r, "errors_m")):
            raise InputError(f"{what}: {type(r).__name__} is not a metric result with errors")
    names = {str(r.route) for r in results if r.route}
    if route:
        names.add(route)
    if len(names) > 1:
        raise InputError(
            f"{what} mixes routes {sorted(names)}; a row summarises one route, build one row "
            "per route"
        )
    if not names:
        raise InputError(f"{what}: no route name; pass route= here or when computing results")
    return names.pop()


def _pooled_cm(results: Sequence[Any]) -> tuple[float | None, float | None]:
    if not results:
        return None, None
    s = compute_stats(np.concatenate([np.asarray(r.errors_m(), float) for r in results]))
    return 100.0 * s.rmse, 100.0 * s.max_abs


TABLE_II_COLUMNS = (
    Column("modality", "Modality"),
    Column("route", "Route"),
    Column("est_rmse_cm", "Est. RMSE [cm]"),
    Column("est_max_cm", "Est. max [cm]"),
    Column("meas_rmse_cm", "Meas. RMSE [cm]"),
    Column("meas_max_cm", "Meas. max [cm]"),
    Column("trust_gap_cm", "Trust gap [cm]"),
    Column("band95_pct", "In 95 % band [%]", 0),
    Column("completed", "Completed"),
)

TABLE_I_COLUMNS = (
    Column("route", "Route"),
    Column("teach_distance_m", "Teach distance [m]"),
    Column("repeats", "Repeats"),
    Column("km_driven", "Driven [km]", 2),
)


def table_ii_row(
    modality: str,
    measured: Sequence[Any] = (),
    estimated: Sequence[Any] = (),
    route: str | None = None,
    completed: str | None = None,
    band95_pct: float | None = None,
) -> dict[str, Any]:
    """One Table II row: errors of all given results pooled, RMSE and max |e| in cm.

    Args:
        modality: e.g. ``"VirT&R"`` or ``"LT&R"``.
        measured: results of the measured error (lateral error against ground truth,
            :class:`~virtr.evaluate.markers.MarkerErrorResult`), any number of repeats.
        estimated: results of the T&R-estimated error (lateral error of the estimated poses).
        route: the route, when the results do not name it.
        completed: repeats that completed the route, e.g. ``"2/2"`` (None: not known). A row
            whose repeats stopped early pools only what they drove: this column says so.
        band95_pct: share of the route where the measured error lay inside the robot's own
            95 % band (estimate +- 1.96 sigma), per cent (None: not known).

    The trust gap is the estimated minus the measured RMSE (cm; negative: the robot thinks
    it is better than it is), when both are given.

    Raises:
        InputError: results of different routes, no route name, or no result at all.
    """
    if not measured and not estimated:
        raise InputError("give measured and/or estimated results for a Table II row")
    name = _route_of([*measured, *estimated], route, f"Table II row {modality!r}")
    er, em = _pooled_cm(estimated)
    mr, mm = _pooled_cm(measured)
    return {
        "modality": str(modality),
        "route": name,
        "est_rmse_cm": er,
        "est_max_cm": em,
        "meas_rmse_cm": mr,
        "meas_max_cm": mm,
        "trust_gap_cm": None if er is None or mr is None else er - mr,
        "band95_pct": band95_pct,
        "completed": completed,
    }


def table_i_row(repeats: Sequence[Any], route: str | None = None) -> dict[str, Any]:
    """One Table I row from the lateral-error results of a route's repeats.

    Raises:
        InputError: no repeat, results of different routes or different teach paths.
    """
    if not repeats:
        raise InputError("give the lateral-error results of at least one repeat")
    name = _route_of(repeats, route, "Table I row")
    lengths = np.array([float(r.teach_length_m) for r in repeats])
    if np.ptp(lengths) > 1e-6 * max(1.0, lengths.max()):
        raise InputError(
            f"route {name!r}: the repeats were evaluated against teach paths of different "
            f"lengths ({lengths.min():.3f} to {lengths.max():.3f} m); use one teach path"
        )
    km = sum(float(r.driven_length_m) for r in repeats) / 1000.0
    return {
        "route": name,
        "teach_distance_m": float(lengths[0]),
        "repeats": len(repeats),
        "km_driven": km,
    }


def _table(
    title: str, columns: tuple[Column, ...], rows: Sequence[Mapping[str, Any]], key: tuple[str, ...]
) -> Table:
    seen: set[tuple[Any, ...]] = set()
    for r in rows:
        k = tuple(r.get(x) for x in key)
        if k in seen:
            raise InputError(f"{title}: two rows for {dict(zip(key, k, strict=True))}; merge them")
        seen.add(k)
    return Table(title, columns, tuple(dict(r) for r in rows))


def table_ii(
    rows: Sequence[Mapping[str, Any]], title: str = "Path-tracking error (lateral)"
) -> Table:
    """Table II from :func:`table_ii_row` rows (one per modality and route)."""
    return _table(title, TABLE_II_COLUMNS, rows, ("modality", "route"))


def table_i(rows: Sequence[Mapping[str, Any]], title: str = "Routes driven") -> Table:
    """Table I from :func:`table_i_row` rows (one per route)."""
    return _table(title, TABLE_I_COLUMNS, rows, ("route",))
