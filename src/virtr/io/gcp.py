"""Ground control points in OpenDroneMap's ``gcp_list.txt`` format, read and converted to WGS84.

The format (https://docs.opendronemap.org/gcp/): the first line is the projection of the
coordinates (``WGS84 UTM 11N``, ``EPSG:32611`` or a PROJ string), then one line per image
observation of a point::

    easting northing height px_x px_y image_name [gcp_name [extra ...]]

separated by tabs or spaces; ``#`` starts a comment. Pixel coordinates are in the photo as
stored (origin at the top-left corner, x right, y down). Observations with the same
``gcp_name`` (or, without names, the same easting / northing / height) are one point. A height
of exactly 0 on every point means "unknown" (ODM's convention when only a map was surveyed):
:attr:`GcpList.heights_known` is then False.

Example:
    >>> import tempfile, pathlib
    >>> f = pathlib.Path(tempfile.mkdtemp()) / "gcp_list.txt"
    >>> _ = f.write_text("WGS84 UTM 11N\\n"
    ...                  "235269.88 3811198.11 0 1804.7 1146.9 IMG_0037.jpg gcp02\\n"
    ...                  "235269.88 3811198.11 0 294.8 513.2 IMG_0121.jpg gcp02\\n")
    >>> g = read_gcp_list(f)
    >>> g.crs, [p.name for p in g.points], len(g.points[0].observations), g.heights_known
    ('EPSG:32611', ['gcp02'], 2, False)
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from virtr.core.errors import DataError, InputError
from virtr.io.odm import _parse_crs_line

MIN_FIELDS = 6


@dataclass(frozen=True)
class GcpObservation:
    """One image observation of a ground control point.

    Attributes:
        image: photo file name as written in the list (matched against the model's names).
        px: (2,) pixel position (x right, y down, origin at the image's top-left corner).
        line: 1-based line number in the file (for messages).
    """

    image: str
    px: np.ndarray
    line: int


@dataclass(frozen=True)
class GroundControlPoint:
    """A surveyed ground point and where it appears in the photos.

    Attributes:
        name: the point's name (the 7th column, or ``gcp@E,N`` without one).
        projected_m: (3,) easting, northing, height in the list's CRS, metres.
        observations: the photos it was marked in.
    """

    name: str
    projected_m: np.ndarray
    observations: tuple[GcpObservation, ...]


@dataclass(frozen=True)
class GcpList:
    """The contents of a ``gcp_list.txt``.

    Attributes:
        path: the file read.
        crs: ``EPSG:...`` or PROJ string of the coordinates.
        points: the control points in order of first appearance.
        heights_known: False when every height is exactly 0 (unknown heights).
    """

    path: Path
    crs: str
    points: tuple[GroundControlPoint, ...]
    heights_known: bool

    def by_name(self) -> dict[str, GroundControlPoint]:
        """The points keyed by name."""
        return {p.name: p for p in self.points}

    def wgs84_llh(self) -> np.ndarray:
        """(N, 3) WGS84 (lat_deg, lon_deg, ellipsoidal height m) of :attr:`points` (pyproj).

        With unknown heights the height column (0) passes through as 0 m.

        Raises:
            DataError: the CRS is unknown to PROJ or a point cannot be converted.
        """
        from pyproj import CRS, Transformer

        try:
            src = CRS.from_user_input(self.crs)
        except Exception as exc:  # pyproj.exceptions.CRSError
            raise DataError(
                f"{self.path}: unknown projection {self.crs!r} ({exc}); write e.g. "
                "'WGS84 UTM 11N' or 'EPSG:32611' on the first line"
            ) from None
        p = np.array([g.projected_m for g in self.points], dtype=np.float64).reshape(-1, 3)
        tr = Transformer.from_crs(src, CRS.from_epsg(4979), always_xy=True)
        if src.is_geographic:
            llh = p[:, [1, 0, 2]].copy()
        else:
            lon, lat, h = tr.transform(p[:, 0], p[:, 1], p[:, 2])
            llh = np.stack([lat, lon, h], axis=1)
        bad = ~np.all(np.isfinite(llh), axis=1) | (np.abs(llh[:, 0]) > 90)
        if bad.any():
            names = ", ".join(g.name for g, b in zip(self.points, bad, strict=True) if b)
            raise DataError(
                f"{self.path}: points {names} cannot be converted from {src.name} to WGS84; "
                "the projection line does not match the coordinates (check the UTM zone)"
            )
        return llh


def _fail(path: Path, line: int, what: str) -> DataError:
    return DataError(
        f"{path}:{line}: {what}; each row must be 'easting northing height px_x px_y "
        "image_name [gcp_name]' (OpenDroneMap gcp_list.txt)"
    )


def read_gcp_list(path: str | os.PathLike[str]) -> GcpList:
    """Read an OpenDroneMap ``gcp_list.txt`` (see the module docstring).

    Raises:
        DataError: the file is missing, empty, has an unreadable projection line or a
            malformed row (the message names the line), or one point is given two
            different coordinates.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"GCP file {path} does not exist; give the path of a gcp_list.txt")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f"cannot read {path} ({exc}); it must be a UTF-8 text file") from None
    rows = [(i + 1, ln.split("#", 1)[0].strip()) for i, ln in enumerate(text.splitlines())]
    rows = [(i, ln) for i, ln in rows if ln]
    if not rows:
        raise DataError(f"{path} is empty; its first line must be the projection")
    crs = _parse_crs_line(rows[0][1], path)
    coords: dict[str, np.ndarray] = {}
    obs: dict[str, list[GcpObservation]] = {}
    for line, text_row in rows[1:]:
        f = text_row.split()
        if len(f) < MIN_FIELDS:
            raise _fail(path, line, f"{len(f)} fields, need at least {MIN_FIELDS}")
        try:
            vals = [float(v) for v in f[:5]]
        except ValueError:
            raise _fail(path, line, f"non-numeric coordinates in {' '.join(f[:5])!r}") from None
        if not all(math.isfinite(v) for v in vals):
            raise _fail(path, line, "coordinates must be finite")
        if vals[3] < 0 or vals[4] < 0:
            raise _fail(path, line, f"negative pixel position ({vals[3]}, {vals[4]})")
        enh = np.array(vals[:3])
        name = f[6] if len(f) > 6 else f"gcp@{vals[0]:.3f},{vals[1]:.3f},{vals[2]:.3f}"
        if name in coords and np.abs(coords[name] - enh).max() > 1e-3:
            raise _fail(
                path,
                line,
                f"point {name} has coordinates {enh.tolist()} here but "
                f"{coords[name].tolist()} on an earlier row; give each point one position",
            )
        coords.setdefault(name, enh)
        obs.setdefault(name, []).append(GcpObservation(f[5], np.array(vals[3:5]), line))
    if not coords:
        raise DataError(f"{path} lists no ground control points below its projection line")
    points = tuple(GroundControlPoint(n, coords[n], tuple(obs[n])) for n in coords)
    known = any(p.projected_m[2] != 0.0 for p in points)
    return GcpList(path, crs, points, known)


def check_names(gcps: GcpList, names: tuple[str, ...] | list[str]) -> tuple[str, ...]:
    """The given point names, each checked to exist in ``gcps``.

    Raises:
        InputError: a name is not in the list (the message lists the known names).
    """
    known = gcps.by_name()
    missing = [n for n in names if n not in known]
    if missing:
        raise InputError(
            f"GCP names {', '.join(missing)} are not in {gcps.path}; its points are "
            + ", ".join(known)
        )
    return tuple(names)
