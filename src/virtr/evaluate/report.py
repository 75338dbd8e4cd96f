"""One self-contained HTML evaluation report: tables, PNG figures inline, CSS inline.

The file loads nothing from anywhere: figures are embedded as base64 ``data:`` images, the
style sheet is inline, and there are no links, scripts or fonts to fetch, so it opens the same
offline, attached to an e-mail or archived with a run. It is written atomically.

Example:
    >>> import tempfile, pathlib
    >>> from virtr.evaluate.tables import Column, Table
    >>> t = Table("Routes", (Column("route", "Route"),), ({"route": "parking"},))
    >>> f = pathlib.Path(tempfile.mkdtemp()) / "report.html"
    >>> _ = Report("Evaluation", tables=(t,), summary={"repeats": 3}).write(f)
    >>> text = f.read_text()
    >>> "<td>parking</td>" in text, "://" in text
    (True, False)
"""

from __future__ import annotations

import base64
import html
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from virtr.core.errors import InputError
from virtr.evaluate.tables import Table

_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

_CSS = """
body { font-family: sans-serif; margin: 2em auto; max-width: 60em; color: #222; }
h1 { font-size: 1.6em; border-bottom: 2px solid #444; padding-bottom: .2em; }
h2 { font-size: 1.2em; margin-top: 1.6em; }
table { border-collapse: collapse; margin: .8em 0; }
caption { font-weight: bold; text-align: left; padding: .3em 0; }
th, td { border: 1px solid #bbb; padding: .25em .6em; }
th { background: #eee; }
td { text-align: right; font-variant-numeric: tabular-nums; }
td:first-child { text-align: left; }
figure { margin: 1em 0; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: .9em; color: #555; }
dl { display: grid; grid-template-columns: max-content auto; gap: .2em 1em; }
dt { font-weight: bold; }
dd { margin: 0; }
.notes { color: #444; }
"""


@dataclass(frozen=True)
class ReportFigure:
    """A PNG figure with its caption.

    Example:
        >>> try:
        ...     ReportFigure("empty", b"not a png")
        ... except InputError as exc:
        ...     print(str(exc)[:30])
        figure 'empty' is not PNG data
    """

    caption: str
    png: bytes

    def __post_init__(self) -> None:
        if not isinstance(self.png, bytes | bytearray) or not bytes(self.png[:8]) == _PNG_MAGIC:
            raise InputError(
                f"figure {self.caption!r} is not PNG data; pass the bytes a plots function returns"
            )


@dataclass(frozen=True)
class Report:
    """Contents of an evaluation report.

    Attributes:
        title: the page title and heading.
        tables: :class:`~virtr.evaluate.tables.Table` objects, in order.
        figures: :class:`ReportFigure` (or ``(caption, png_bytes)`` pairs), in order.
        summary: key facts shown as a list at the top (site, route, config, seed, ...).
        notes: free-text paragraphs shown at the end.

    Example:
        >>> "<h1>Run 7</h1>" in Report("Run 7", notes=("all good",)).to_html()
        True
    """

    title: str
    tables: Sequence[Table] = ()
    figures: Sequence[ReportFigure | tuple[str, bytes]] = ()
    summary: Mapping[str, Any] = field(default_factory=dict)
    notes: Sequence[str] = ()

    def _figures(self) -> list[ReportFigure]:
        return [f if isinstance(f, ReportFigure) else ReportFigure(*f) for f in self.figures]

    def to_html(self) -> str:
        """The whole page as one string (UTF-8, no external resources)."""
        e = html.escape
        parts = [
            "<!DOCTYPE html>",
            '<html lang="en"><head><meta charset="utf-8">',
            f"<title>{e(self.title)}</title><style>{_CSS}</style></head><body>",
            f"<h1>{e(self.title)}</h1>",
        ]
        if self.summary:
            items = "".join(
                f"<dt>{e(str(k))}</dt><dd>{e(str(v))}</dd>" for k, v in self.summary.items()
            )
            parts.append(f"<dl>{items}</dl>")
        if self.tables:
            parts.append("<h2>Tables</h2>")
            parts += [t.to_html() for t in self.tables]
        figs = self._figures()
        if figs:
            parts.append("<h2>Figures</h2>")
            for f in figs:
                b64 = base64.b64encode(bytes(f.png)).decode("ascii")
                parts.append(
                    f'<figure><img alt="{e(f.caption)}" src="data:image/png;base64,{b64}">'
                    f"<figcaption>{e(f.caption)}</figcaption></figure>"
                )
        if self.notes:
            parts.append('<h2>Notes</h2><div class="notes">')
            parts += [f"<p>{e(n)}</p>" for n in self.notes]
            parts.append("</div>")
        parts.append("</body></html>")
        return "\n".join(parts) + "\n"

    def write(self, path: str | os.PathLike[str]) -> Path:
        """Write :meth:`to_html` to ``path`` atomically; returns the path."""
        from virtr.io.atomic import atomic_open

        page = self.to_html()
        with atomic_open(path, "wb") as f:
            f.write(page.encode("utf-8"))
        return Path(path)


def write_report(
    path: str | os.PathLike[str],
    title: str,
    tables: Sequence[Table] = (),
    figures: Sequence[ReportFigure | tuple[str, bytes]] = (),
    summary: Mapping[str, Any] | None = None,
    notes: Sequence[str] = (),
) -> Path:
    """Build a :class:`Report` and write it to ``path`` atomically (one call)."""
    return Report(title, tuple(tables), tuple(figures), dict(summary or {}), tuple(notes)).write(
        path
    )
