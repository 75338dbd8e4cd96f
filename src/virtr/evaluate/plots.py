"""The paper's evaluation figures as PNG bytes (matplotlib, Agg, no window ever opens).

- :func:`plot_route_error`: the route in the map's xy plane, repeat samples coloured by their
  signed lateral error (cm, colourbar), the teach path underneath (Fig. 5 style).
- :func:`plot_marker_errors`: distribution of the marker error per marking over the repeats,
  box or violin plot with the samples on top (Fig. 4 style).
- :func:`plot_error_along_path`: lateral error (cm) against teach arc length (m), one line per
  repeat.

Each builds a :class:`matplotlib.figure.Figure` on an Agg canvas (never pyplot, so no global
state and no GUI), returns the PNG bytes and, given ``path``, also writes them atomically.
matplotlib is imported inside the functions.

Example:
    >>> import numpy as np
    >>> from virtr.evaluate.lateral import lateral_error
    >>> teach = np.column_stack([np.linspace(0.0, 10.0, 51), np.zeros(51)])
    >>> png = plot_error_along_path([lateral_error(teach, teach + [0.0, 0.1], name="r1")])
    >>> png[:8] == b"\\x89PNG\\r\\n\\x1a\\n"
    True
"""

from __future__ import annotations

import io
import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from virtr.core.errors import InputError
from virtr.evaluate.lateral import LateralErrorResult
from virtr.evaluate.markers import MarkerErrorResult

_DPI = 120


def _figure(width_in: float, height_in: float) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _png(fig: Any, path: str | os.PathLike[str] | None) -> bytes:
    """PNG bytes of ``fig`` (no software tag), also written atomically to ``path``."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    data = buf.getvalue()
    if path is not None:
        from virtr.io.atomic import atomic_open

        with atomic_open(path, "wb") as f:
            f.write(data)
    return data


def plot_route_error(
    result: LateralErrorResult,
    path: str | os.PathLike[str] | None = None,
    title: str | None = None,
    limit_cm: float | None = None,
) -> bytes:
    """Route map coloured by signed lateral error (Fig. 5 style).

    Args:
        result: a :func:`~virtr.evaluate.lateral.lateral_error` result (its teach path and
            kept samples, map frame, metres).
        path: also write the PNG here (atomically).
        title: figure title (default: route and repeat names).
        limit_cm: colour scale +-limit in cm (default: the largest |error|).
    """
    e_cm = 100.0 * np.asarray(result.lateral_m)
    lim = float(limit_cm) if limit_cm else max(float(np.max(np.abs(e_cm))), 1e-3)
    fig = _figure(6.4, 5.2)
    ax = fig.add_subplot()
    t = result.teach_xy_m
    ax.plot(t[:, 0], t[:, 1], color="0.6", lw=1.0, label="teach path", zorder=1)
    ax.plot(t[0, 0], t[0, 1], marker="o", color="k", ms=5, ls="none", label="start", zorder=3)
    sc = ax.scatter(
        result.position_m[:, 0],
        result.position_m[:, 1],
        c=e_cm,
        s=6,
        cmap="coolwarm",
        vmin=-lim,
        vmax=lim,
        zorder=2,
    )
    cb = fig.colorbar(sc, ax=ax)
    cb.set_label("lateral error [cm] (+ left of travel)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or " / ".join(x for x in (result.route, result.name) if x) or "route")
    return _png(fig, path)


def plot_marker_errors(
    result: MarkerErrorResult,
    path: str | os.PathLike[str] | None = None,
    kind: str = "box",
    title: str | None = None,
) -> bytes:
    """Per-marking distribution of the marker error over the repeats, cm (Fig. 4 style).

    Args:
        result: a :func:`~virtr.evaluate.markers.marker_error` result.
        path: also write the PNG here (atomically).
        kind: ``"box"`` or ``"violin"`` (markings with one sample show the sample only).
        title: figure title.

    Raises:
        InputError: an unknown ``kind``.
    """
    if kind not in ("box", "violin"):
        raise InputError(f"kind must be 'box' or 'violin', got {kind!r}")
    e_cm = 100.0 * np.asarray(result.error_m)
    cols = [e_cm[np.isfinite(e_cm[:, i]), i] for i in range(e_cm.shape[1])]
    pos = np.arange(1, len(cols) + 1)
    fig = _figure(max(4.0, 0.5 * len(cols) + 2.0), 4.0)
    ax = fig.add_subplot()
    ax.axhline(0.0, color="0.5", lw=0.8)
    filled = [i for i, c in enumerate(cols) if len(c) >= (2 if kind == "violin" else 1)]
    if filled and kind == "box":
        ax.boxplot([cols[i] for i in filled], positions=pos[filled], widths=0.6, showfliers=False)
    elif filled:
        ax.violinplot(
            [cols[i] for i in filled], positions=pos[filled], widths=0.8, showmedians=True
        )
    rng = np.random.default_rng(0)  # fixed jitter, so a figure is reproducible
    for i, c in enumerate(cols):
        ax.scatter(pos[i] + rng.uniform(-0.12, 0.12, len(c)), c, s=10, color="C1", zorder=3)
    ax.set_xticks(pos, list(result.marker_ids), rotation=45 if len(cols) > 12 else 0)
    ax.set_xlabel("marking")
    ax.set_ylabel("error: repeat - teach offset [cm]")
    ax.set_title(title or f"marker error{' / ' + result.route if result.route else ''}")
    return _png(fig, path)


def plot_error_along_path(
    results: Sequence[LateralErrorResult],
    labels: Sequence[str] | None = None,
    path: str | os.PathLike[str] | None = None,
    title: str | None = None,
    band_cm: float | None = None,
) -> bytes:
    """Signed lateral error (cm) against teach arc length (m), one line per repeat.

    Args:
        results: lateral-error results (repeats of one route, ideally).
        labels: legend labels (default: each result's name, or "repeat i").
        path: also write the PNG here (atomically).
        title: figure title.
        band_cm: draw +-band_cm as dashed lines (e.g. half a tire width).

    Raises:
        InputError: no result, or labels of the wrong length.
    """
    if not results:
        raise InputError("give at least one lateral-error result to plot")
    if labels is not None and len(labels) != len(results):
        raise InputError(f"need {len(results)} labels, got {len(labels)}")
    fig = _figure(7.5, 3.6)
    ax = fig.add_subplot()
    ax.axhline(0.0, color="0.5", lw=0.8)
    if band_cm:
        for y in (-band_cm, band_cm):
            ax.axhline(y, color="0.4", lw=0.8, ls="--")
    for k, r in enumerate(results):
        lab = labels[k] if labels is not None else (r.name or f"repeat {k}")
        order = np.argsort(r.arc_length_m, kind="stable")
        ax.plot(r.arc_length_m[order], 100.0 * r.lateral_m[order], lw=1.0, label=lab)
    ax.set_xlabel("arc length along teach path [m]")
    ax.set_ylabel("lateral error [cm] (+ left)")
    ax.legend(loc="best", fontsize=8)
    route = results[0].route
    ax.set_title(title or f"lateral error along the path{' / ' + route if route else ''}")
    return _png(fig, path)
