"""OpenDroneMap project outputs: where the georeferenced products are and their UTM offset.

ODM writes ``odm_georeferencing/odm_georeferenced_model.laz`` in full projected coordinates
(its CRS in the LAS header) and ``odm_texturing/odm_textured_model_geo.obj`` (and
``odm_filterpoints/point_cloud.ply``) in coordinates offset by a local origin. That origin is
in ``odm_georeferencing/coords.txt`` (older ODM: ``odm_georeferencing_model_geo.txt``): first
line the datum and UTM zone (``WGS84 UTM 17N``; also accepted: an ``EPSG:...`` code or a PROJ
string), second line the easting and northing offset (an optional third value: up)::

    projected (E, N, U) = file (x, y, z) + (offset_e, offset_n, offset_u)

Example:
    >>> import tempfile, pathlib
    >>> f = pathlib.Path(tempfile.mkdtemp()) / "coords.txt"
    >>> _ = f.write_text("WGS84 UTM 17N\\n630000 4833000\\n")
    >>> g = read_odm_coords(f)
    >>> g.crs, g.offset_m.tolist()
    ('EPSG:32617', [630000.0, 4833000.0, 0.0])
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from virtr.core.errors import DataError

COORDS_FILES = (
    "odm_georeferencing/coords.txt",
    "odm_georeferencing/odm_georeferencing_model_geo.txt",
)
ODM_CLOUD = "odm_georeferencing/odm_georeferenced_model.laz"
ODM_MESHES = (
    "odm_texturing/odm_textured_model_geo.obj",
    "odm_texturing_25d/odm_textured_model_geo.obj",
)


@dataclass(frozen=True)
class OdmGeoref:
    """The local origin of an ODM project: ``crs`` (``EPSG:...`` or PROJ string), offset (3,)."""

    crs: str
    offset_m: np.ndarray
    path: Path


def _parse_crs_line(line: str, path: Path) -> str:
    s = line.strip()
    m = re.fullmatch(r"(?:WGS\s*-?\s*84\s+)?UTM\s+(\d{1,2})\s*([NS])", s, flags=re.IGNORECASE)
    if m:
        zone = int(m.group(1))
        if not 1 <= zone <= 60:
            raise DataError(f"{path}: UTM zone {zone} is outside 1-60")
        return f"EPSG:{(32600 if m.group(2).upper() == 'N' else 32700) + zone}"
    if re.fullmatch(r"EPSG:\d+", s, flags=re.IGNORECASE) or s.startswith("+proj"):
        return s
    raise DataError(
        f"{path}: cannot read the CRS line {s!r}; expected e.g. 'WGS84 UTM 17N', "
        "'EPSG:32617' or a PROJ string; pass --crs instead"
    )


def read_odm_coords(path: str | os.PathLike[str]) -> OdmGeoref:
    """Read an ODM ``coords.txt`` / ``odm_georeferencing_model_geo.txt`` (see module doc).

    Raises:
        DataError: missing or malformed.
    """
    p = Path(path)
    try:
        lines = [ln for ln in p.read_text().splitlines() if ln.strip()]
    except OSError as exc:
        raise DataError(f"cannot read ODM georeferencing file {p}: {exc}") from None
    if len(lines) < 2:
        raise DataError(
            f"{p}: expected a CRS line and an offset line (E N [U]); re-run ODM's "
            "georeferencing or pass --crs and --offset"
        )
    crs = _parse_crs_line(lines[0], p)
    try:
        vals = [float(v) for v in lines[1].replace(",", " ").split()]
    except ValueError:
        raise DataError(f"{p}: the offset line {lines[1]!r} is not numbers E N [U]") from None
    if len(vals) not in (2, 3) or not np.all(np.isfinite(vals)):
        raise DataError(f"{p}: the offset line {lines[1]!r} must hold 2 or 3 finite numbers")
    return OdmGeoref(crs, np.array([*vals, 0.0][:3], dtype=np.float64), p)


def find_odm_coords(project_or_file: str | os.PathLike[str]) -> Path | None:
    """The coords file of an ODM project folder, or of the project holding a product file
    (``.../odm_texturing/x.obj`` -> ``.../odm_georeferencing/coords.txt``); None if absent."""
    p = Path(project_or_file)
    for root in ([p] if p.is_dir() else []) + [p.parent.parent]:
        for rel in COORDS_FILES:
            if (root / rel).is_file():
                return root / rel
    return None


def odm_products(project: str | os.PathLike[str]) -> tuple[Path | None, Path | None]:
    """(georeferenced LAZ, textured geo OBJ) of an ODM project folder, None where absent."""
    root = Path(project)
    cloud = root / ODM_CLOUD
    mesh = next((root / m for m in ODM_MESHES if (root / m).is_file()), None)
    return (cloud if cloud.is_file() else None), mesh
