"""Where imported coordinates live, and the exact chain that takes them to the site ENU frame.

A :class:`FrameChain` is a list of steps applied in order to (N, 3) float64 file coordinates:

* ``similarity``: p <- S[:3, :3] p + S[:3, 3] (nerfstudio -> COLMAP, COLMAP -> site, offsets);
* ``crs``: projected/geographic CRS -> WGS84 (pyproj, EPSG:4979) -> site ENU
  (:mod:`virtr.core.geo`, exact via ECEF). The vertical coordinate is taken as the ellipsoidal
  height unless the CRS is compound with a vertical datum, which pyproj converts when its geoid
  grid is installed.

Example:
    >>> import numpy as np
    >>> S = np.eye(4); S[:3, 3] = [1.0, 2.0, 3.0]
    >>> FrameChain((("similarity", S),), "shifted").apply(np.zeros((1, 3))).tolist()
    [[1.0, 2.0, 3.0]]
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from virtr.core.errors import DataError, InputError
from virtr.core.geo import geodetic_to_enu
from virtr.io.site import site_geo_origin

if TYPE_CHECKING:
    from virtr.reconstruct.import_backend import ImportSource

_OPTIONS_HINT = (
    "pass its frame: --crs EPSG:<code> [--offset E N U] (ImportSource(crs=...)), --frame site "
    "[--offset E N U] when it is already in site ENU, --nerfstudio DIR for a nerfstudio export, "
    "or --odm DIR for an OpenDroneMap project"
)


@dataclass(frozen=True)
class FrameChain:
    """File coordinates -> site ENU metres: ``steps`` applied in order, and a description.

    Steps are ``("similarity", (4, 4) array)`` or ``("crs", (crs, lat0_deg, lon0_deg,
    alt0_m))`` where the origin is the site's geo origin.
    """

    steps: tuple[tuple[str, Any], ...]
    description: str

    def apply(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) site ENU metres of (N, 3) file coordinates."""
        p = np.asarray(points, dtype=np.float64)
        for kind, arg in self.steps:
            p = p @ arg[:3, :3].T + arg[:3, 3] if kind == "similarity" else _crs_to_enu(p, *arg)
        return p

    def rotate_normals(self, normals: np.ndarray, at: np.ndarray) -> np.ndarray:
        """(N, 3) float32 normals turned by the chain's local rotation at the point ``at``
        (exact for similarities; for a CRS the rotation at ``at``: grid convergence)."""
        at = np.asarray(at, dtype=np.float64)
        h = 1.0
        probe = np.vstack([at + h * np.eye(3), at - h * np.eye(3)])
        q = self.apply(probe)
        J = (q[:3] - q[3:]).T / (2.0 * h)  # columns: d p_site / d p_file
        U, _, Vt = np.linalg.svd(J)
        R = U @ Vt
        if np.linalg.det(R) < 0:  # mirror (left-handed file frame): keep it, normals follow
            R = U @ np.diag([1.0, 1.0, -1.0]) @ Vt
        n = np.asarray(normals, dtype=np.float64) @ R.T
        return n.astype(np.float32)

    def to_dict(self) -> dict[str, Any]:
        out = []
        for kind, arg in self.steps:
            out.append({"similarity": arg} if kind == "similarity" else {"crs": arg[0]})
        return {"description": self.description, "steps": out}


def _crs_to_enu(p: np.ndarray, crs: str, lat0: float, lon0: float, alt0: float) -> np.ndarray:
    from pyproj import CRS, Transformer

    try:
        src = CRS.from_user_input(crs)
    except Exception as exc:  # pyproj.exceptions.CRSError
        raise InputError(f"unknown CRS {crs!r}: {exc}; give e.g. EPSG:32617") from None
    tr = Transformer.from_crs(src, CRS.from_epsg(4979), always_xy=True)
    lon, lat, h = tr.transform(p[:, 0], p[:, 1], p[:, 2])
    llh = np.stack([lat, lon, h], axis=1)
    if not np.all(np.isfinite(llh)):
        bad = int((~np.all(np.isfinite(llh), axis=1)).sum())
        raise InputError(
            f"{bad} points cannot be converted from {src.name} to WGS84; the CRS "
            "is wrong for these coordinates (check --crs and --offset)"
        )
    return geodetic_to_enu(llh, lat0, lon0, alt0)


def translation(offset_m: Any) -> np.ndarray:
    """(4, 4) translation by a (3,) offset."""
    S = np.eye(4)
    S[:3, 3] = np.asarray(offset_m, dtype=np.float64).reshape(3)
    return S


def check_similarity(S: np.ndarray, where: str) -> np.ndarray:
    """``S`` as a (4, 4) float64 similarity [[s R, t], [0, 1]] (s > 0, R a rotation)."""
    S = np.asarray(S, dtype=np.float64)
    if S.shape == (3, 4):
        S = np.vstack([S, [0.0, 0.0, 0.0, 1.0]])
    if S.shape != (4, 4) or not np.all(np.isfinite(S)):
        raise DataError(f"{where}: expected a finite 4x4 (or 3x4) matrix, got shape {S.shape}")
    if not np.allclose(S[3], [0.0, 0.0, 0.0, 1.0]):
        raise DataError(f"{where}: the last row of a similarity must be 0 0 0 1")
    det = np.linalg.det(S[:3, :3])
    if not det > 0:
        raise DataError(
            f"{where}: the 3x3 part has det {det:.3g}; a similarity needs s R, s > 0, det R = +1"
        )
    R = S[:3, :3] / np.cbrt(det)
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-6):
        raise DataError(
            f"{where}: the 3x3 part is not a scaled rotation (shear or anisotropic "
            "scale); give a similarity s R"
        )
    return S


_MATRIX_KEYS = ("T_site_colmap", "T_site_sfm", "T_site_model", "sim3", "matrix", "transform", "S")


def read_similarity(path: str | os.PathLike[str]) -> np.ndarray:
    """A (4, 4) site-from-COLMAP similarity from a file: JSON (a bare 4x4/3x4 list, a dict
    with one of the keys T_site_colmap, T_site_sfm, T_site_model, sim3, matrix, transform, S,
    or with scale + rotation (3x3) + translation (3)), or whitespace text of 12/16 numbers.

    Raises:
        DataError: missing, unreadable, or not a similarity.
    """
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise DataError(f"cannot read the similarity file {p}: {exc}") from None
    try:
        doc: Any = json.loads(text)
    except json.JSONDecodeError:
        try:
            doc = np.array(text.split(), dtype=np.float64).reshape(-1, 4)
        except ValueError:
            raise DataError(f"{p} is neither JSON nor 12/16 numbers of a 4x4 matrix") from None
    if isinstance(doc, dict):
        key = next((k for k in _MATRIX_KEYS if k in doc), None)
        if key is not None:
            doc = doc[key]
        elif {"scale", "rotation", "translation"} <= set(doc):
            M = np.eye(4)
            M[:3, :3] = float(doc["scale"]) * np.asarray(doc["rotation"], dtype=np.float64)
            M[:3, 3] = np.asarray(doc["translation"], dtype=np.float64)
            doc = M
        else:
            raise DataError(
                f"{p}: no similarity found; expected one of the keys "
                f"{', '.join(_MATRIX_KEYS)} or scale/rotation/translation"
            )
    try:
        M = np.asarray(doc, dtype=np.float64)
    except (TypeError, ValueError):
        raise DataError(f"{p}: the similarity is not a numeric matrix") from None
    return check_similarity(M, str(p))


# -- which chain for which file ------------------------------------------------------------


def _colmap_to_site(site: Path, source: ImportSource) -> tuple[tuple, str]:
    if source.colmap_to_site is not None:
        S = read_similarity(source.colmap_to_site)
        return (("similarity", S),), f"COLMAP -> site by {source.colmap_to_site}"
    if (site / "sfm" / "T_site_sfm.json").is_file():
        return (), "COLMAP frame = site frame (virtr's georegistered SITE/sfm model)"
    raise InputError(
        "the COLMAP frame is not linked to the site: pass colmap_to_site=FILE (--sim3 FILE, a 4x4 "
        "site-from-COLMAP similarity), or run virtr's SfM (SITE/sfm) and train nerfstudio on it"
    )


def _ns_cloud_in_world(points: np.ndarray, T_colmap_ns: np.ndarray, where: Path) -> bool:
    """Is a nerfstudio cloud in the COLMAP ('world') frame? Compare its extent under both
    hypotheses with nerfstudio's unit scene box."""
    s = 1.0 / np.cbrt(np.linalg.det(T_colmap_ns[:3, :3]))  # the dataparser scale
    ext = float(np.linalg.norm(np.percentile(points, 95, 0) - np.percentile(points, 5, 0)))
    if abs(np.log10(s)) < 0.5 or not ext > 0:
        raise InputError(
            f"cannot tell whether {where} was exported with --save-world-frame (dataparser "
            f"scale {s:.3g} is too close to 1); pass ns_cloud_world_frame=True or False "
            "(--ns-world-frame / --ns-scaled-frame)"
        )
    # extent in nerfstudio units: ext if the file is in p_ns, s * ext if it is in COLMAP's
    return abs(np.log10(s * ext)) < abs(np.log10(ext))


def file_chain(
    site: Path, source: ImportSource, path: Path, kind: str, file_crs: str | None, pts
) -> FrameChain:
    """The chain from ``path``'s coordinates to site ENU ("cloud" or "mesh" ``kind``)."""
    from virtr.io.odm import find_odm_coords, read_odm_coords

    frame = source.frame
    odm_coords = find_odm_coords(source.odm) if source.odm is not None else None
    if frame == "auto":
        if source.nerfstudio is not None:
            frame = "nerfstudio"
        elif source.odm is not None or find_odm_coords(path) is not None:
            frame = "odm"
        elif source.crs is not None or file_crs is not None:
            frame = "crs"
        else:
            raise InputError(f"{path} carries no CRS and no frame was given; {_OPTIONS_HINT}")
    offset = () if source.offset_m is None else (("similarity", translation(source.offset_m)),)
    origin = None

    def crs_step(crs: str) -> tuple:
        nonlocal origin
        origin = origin or site_geo_origin(site)
        return (("crs", (crs, *origin)),)

    if frame == "site":
        return FrameChain(offset, "site ENU" + (" + offset" if offset else ""))
    if frame == "crs":
        crs = source.crs or file_crs
        if crs is None:
            raise InputError(f"{path} carries no CRS; pass --crs EPSG:<code> (ImportSource.crs)")
        return FrameChain(offset + crs_step(crs), "CRS -> WGS84 -> site ENU")
    if frame == "colmap":
        steps, how = _colmap_to_site(site, source)
        return FrameChain(offset + steps, how)
    if frame == "nerfstudio":
        from virtr.io.nerfstudio import read_dataparser_transforms

        if source.nerfstudio is None:
            raise InputError("frame 'nerfstudio' needs the export folder: --nerfstudio DIR")
        dp = read_dataparser_transforms(source.nerfstudio)
        steps, how = _colmap_to_site(site, source)
        in_world = False
        if kind == "cloud":
            in_world = source.ns_cloud_world_frame
            if in_world is None:
                in_world = _ns_cloud_in_world(pts, dp.T_colmap_ns, path)
        ns = () if in_world else (("similarity", dp.T_colmap_ns),)
        desc = (
            "COLMAP frame (--save-world-frame)"
            if in_world
            else f"nerfstudio frame (inverse of {dp.path})"
        ) + f"; {how}"
        return FrameChain(offset + ns + steps, desc)
    # odm
    coords_file = odm_coords or find_odm_coords(path)
    if kind == "cloud" and path.suffix.lower() in (".las", ".laz") and (source.crs or file_crs):
        return FrameChain(offset + crs_step(source.crs or file_crs), "ODM LAS CRS -> site ENU")
    if coords_file is None:
        raise InputError(
            f"{path}: no odm_georeferencing/coords.txt found for this ODM product; "
            "pass --odm PROJECT or --crs EPSG:<code> --offset E N U"
        )
    g = read_odm_coords(coords_file)
    is_las = path.suffix.lower() in (".las", ".laz")  # full coordinates: no offset
    steps = offset + (() if is_las else (("similarity", translation(g.offset_m)),))
    return FrameChain(steps + crs_step(source.crs or g.crs), f"ODM offset + {g.crs} -> site ENU")
