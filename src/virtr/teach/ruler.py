"""Ground marks beside a route: driving alongside them, and the virtual ruler.

The paper's pilot drove alongside painted marks at a set lateral offset, and the offset of the
taught path at each mark is what the repeat is later compared with. Here the pilot steers so
that each mark ends up ``offset`` to its side (:func:`marker_following_shift`), and
:func:`virtual_ruler` measures, for every mark, the signed lateral distance of the mark from
the path actually driven at the closest approach (+ = mark to the LEFT of travel), in
simulation: the "virtual ruler". :func:`write_virtual_ruler` saves it as
``SITE/routes/<name>/virtual_ruler.csv``::

    marker_id,x_m,y_m,arc_length_m,stamp_ns,offset_m,commanded_offset_m,error_m,beyond_end
    0,12.5,-21.5,5.0,5100000000,1.0012,1.0,0.0012,0

``arc_length_m`` and ``stamp_ns`` are those of the closest point of the driven path;
``beyond_end`` = 1 when that point is the path's first or last sample (the mark lies beyond an
end and its offset is not a lateral one); ``commanded_offset_m``/``error_m`` are empty when the
pilot did not follow the marks.

Example:
    >>> import numpy as np
    >>> path = np.column_stack([np.linspace(0, 20, 401), np.zeros(401)])
    >>> r = virtual_ruler(path, np.arange(401) * 50_000_000, np.array([7]),
    ...                   np.array([[10.0, 1.2]]), commanded_offset_m=1.0)
    >>> round(float(r.offset_m[0]), 3), round(float(r.error_m[0]), 3)
    (1.2, 0.2)
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from virtr.core import path as P
from virtr.core.errors import DataError, InputError
from virtr.io.atomic import atomic_open


@dataclass(frozen=True)
class VirtualRuler:
    """Offsets of the marks from a driven path.

    Attributes:
        marker_id: (M,) int ids.
        xy_m: (M, 2) mark positions, map frame.
        arc_length_m: (M,) arc length of the closest point along the driven path, metres.
        stamp_ns: (M,) time of the closest approach (interpolated between samples), ns.
        offset_m: (M,) signed lateral distance of the mark from the path, + left, metres.
        commanded_offset_m: the offset the pilot aimed for, or None (marks not followed).
        beyond_end: (M,) bool the closest point is an end of the path.
    """

    marker_id: np.ndarray
    xy_m: np.ndarray
    arc_length_m: np.ndarray
    stamp_ns: np.ndarray
    offset_m: np.ndarray
    commanded_offset_m: float | None
    beyond_end: np.ndarray

    @property
    def error_m(self) -> np.ndarray:
        """(M,) offset minus the commanded offset (NaN when none was commanded), metres."""
        c = np.nan if self.commanded_offset_m is None else self.commanded_offset_m
        return self.offset_m - c

    def figures(self) -> dict:
        """JSON-ready summary: count, RMS and max |error| over marks not beyond an end."""
        e = self.error_m[~self.beyond_end]
        out: dict = {"num_marks": len(self.marker_id), "num_beyond_end": int(self.beyond_end.sum())}
        if self.commanded_offset_m is not None and len(e):
            out["offset_error_rms_m"] = float(np.sqrt(np.mean(e**2)))
            out["offset_error_max_m"] = float(np.max(np.abs(e)))
        return out


def load_marks(
    site_dir: str | os.PathLike[str],
    marks: str | os.PathLike[str] | np.ndarray | None,
    latlon: bool = False,
) -> tuple[np.ndarray, np.ndarray] | None:
    """(ids (M,), xy (M, 2)) of the marks, or None when there are none.

    Args:
        marks: a CSV/GeoJSON file (:mod:`virtr.teach.waypoints`), an (M, 2|3) array of map
            positions, or None for the twin's ``SITE/truth`` markers (None when the site has
            no ground-truth world or it has no markers).
    """
    from virtr.teach.waypoints import read_points

    if marks is None:
        if not (Path(site_dir) / "truth" / "world.json").is_file():
            return None
        from virtr.teach.pilot import truth_meta
        from virtr.world.scene_json import marker_from_dict

        markers = [marker_from_dict(d) for d in truth_meta(site_dir).get("markers", [])]
        if not markers:
            return None
        ids = np.array([m.marker_id for m in markers], dtype=np.int64)
        xy = np.array([np.asarray(m.position_m)[:2] for m in markers], dtype=np.float64)
        return ids, xy
    if isinstance(marks, str | os.PathLike):
        xy, ids = read_points(marks, site_dir, latlon)
        return (np.arange(len(xy)) if ids is None else ids.astype(np.int64)), xy
    a = np.asarray(marks, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] not in (2, 3) or not len(a) or not np.all(np.isfinite(a)):
        raise InputError(f"marks must be a finite (M, 2) or (M, 3) array, got shape {a.shape}")
    return np.arange(len(a)), a[:, :2]


def marker_following_shift(
    guide_xy_m: np.ndarray, marks_xy_m: np.ndarray, offset_m: float, max_shift_m: float = 3.0
) -> np.ndarray:
    """(N,) lateral shift (+ left) of each guide point that puts each mark ``offset_m`` to the
    robot's left (negative: right) when driving the shifted guide.

    At a mark with lateral offset ``l`` from the guide the shift is ``l - offset_m``; between
    marks it is interpolated linearly in arc length, beyond the first/last mark held.

    Raises:
        InputError: a mark needs a shift larger than ``max_shift_m`` (it is not beside the
            route, or the offset is wrong).
    """
    cp = P.closest_points(guide_xy_m, marks_xy_m)
    need = cp.lateral_m - offset_m
    far = np.abs(need) > max_shift_m
    if np.any(far):
        i = int(np.argmax(far))
        raise InputError(
            f"mark {i} at ({marks_xy_m[i, 0]:.1f}, {marks_xy_m[i, 1]:.1f}) m is "
            f"{cp.lateral_m[i]:+.2f} m from the route: driving with it at {offset_m:+.2f} m needs "
            f"a {need[i]:+.2f} m shift (> {max_shift_m} m); check the marks, route or offset"
        )
    order = np.argsort(cp.arc_length_m, kind="stable")
    s_guide = P.cumulative_arc_length(guide_xy_m)
    return np.interp(s_guide, cp.arc_length_m[order], need[order])


def shift_path(xy_m: np.ndarray, shift_m: np.ndarray) -> np.ndarray:
    """(N, 2) polyline moved ``shift_m`` (N,) along its left normal at each point."""
    h = P.headings_rad(xy_m)
    n = np.column_stack([-np.sin(h), np.cos(h)])
    return np.asarray(xy_m, dtype=np.float64)[:, :2] + shift_m[:, None] * n


def virtual_ruler(
    driven_xy_m: np.ndarray,
    stamps_ns: np.ndarray,
    marker_id: np.ndarray,
    marks_xy_m: np.ndarray,
    commanded_offset_m: float | None = None,
) -> VirtualRuler:
    """Measure each mark's signed lateral distance from the driven path (N, 2) at (N,) stamps."""
    xy = np.asarray(driven_xy_m, dtype=np.float64)[:, :2]
    cp = P.closest_points(xy, marks_xy_m)
    s = P.cumulative_arc_length(xy)
    t = np.interp(cp.arc_length_m, s, np.asarray(stamps_ns, dtype=np.float64))
    ends = (cp.arc_length_m <= 1e-9) | (cp.arc_length_m >= s[-1] - 1e-9)
    return VirtualRuler(
        marker_id=np.asarray(marker_id, dtype=np.int64),
        xy_m=np.asarray(marks_xy_m, dtype=np.float64)[:, :2],
        arc_length_m=cp.arc_length_m,
        stamp_ns=np.round(t).astype(np.int64),
        offset_m=cp.lateral_m,
        commanded_offset_m=None if commanded_offset_m is None else float(commanded_offset_m),
        beyond_end=ends,
    )


RULER_HEADER = (
    "marker_id,x_m,y_m,arc_length_m,stamp_ns,offset_m,commanded_offset_m,error_m,beyond_end"
)


def write_virtual_ruler(path: str | os.PathLike[str], ruler: VirtualRuler) -> Path:
    """Write the virtual ruler CSV (module docstring) atomically."""
    c = "" if ruler.commanded_offset_m is None else f"{ruler.commanded_offset_m:.6f}"
    with atomic_open(path, "w") as f:
        f.write(RULER_HEADER + "\n")
        for k in range(len(ruler.marker_id)):
            e = "" if ruler.commanded_offset_m is None else f"{ruler.error_m[k]:.6f}"
            f.write(
                f"{ruler.marker_id[k]},{ruler.xy_m[k, 0]:.6f},{ruler.xy_m[k, 1]:.6f},"
                f"{ruler.arc_length_m[k]:.6f},{ruler.stamp_ns[k]},{ruler.offset_m[k]:.6f},"
                f"{c},{e},{int(ruler.beyond_end[k])}\n"
            )
    return Path(path)


def read_virtual_ruler(path: str | os.PathLike[str]) -> VirtualRuler:
    """Read a virtual ruler CSV written by :func:`write_virtual_ruler`."""
    p = Path(path)
    try:
        lines = p.read_text().splitlines()
    except OSError as exc:
        raise DataError(f"cannot read {p}: {exc}") from None
    if not lines or lines[0].strip() != RULER_HEADER:
        raise DataError(f"{p} line 1: not a virtual ruler file (header {RULER_HEADER})")
    rows = []
    for i, line in enumerate(lines[1:], start=2):
        f = line.split(",")
        if len(f) != 9:
            raise DataError(f"{p} line {i}: expected 9 fields, got {len(f)}")
        rows.append(f)
    if not rows:
        raise DataError(f"{p} holds no marks")
    col = list(zip(*rows, strict=True))
    cmd = col[6][0]
    return VirtualRuler(
        marker_id=np.array(col[0], dtype=np.int64),
        xy_m=np.column_stack([np.array(col[1], float), np.array(col[2], float)]),
        arc_length_m=np.array(col[3], float),
        stamp_ns=np.array(col[4], dtype=np.int64),
        offset_m=np.array(col[5], float),
        commanded_offset_m=float(cmd) if cmd else None,
        beyond_end=np.array(col[8], dtype=int).astype(bool),
    )
