"""nerfstudio exports: the dataparser transform that maps the COLMAP frame into nerfstudio's.

``dataparser_transforms.json`` (written next to ``config.yml`` in every nerfstudio output
folder) holds ``transform`` (3x4 [R | t]) and ``scale`` s with::

    p_ns = s * (R @ p_colmap + t)        so        p_colmap = R.T @ (p_ns / s - t)

Recent nerfstudio folds ns-process-data's ``applied_transform`` (the y/z axis swap of
transforms.json) into ``transform``, so its inverse lands in the frame of the COLMAP model that
nerfstudio was trained on. Only ``ns-export pointcloud --save-world-frame`` applies the inverse
itself; meshes (poisson, tsdf, marching cubes) and plain point cloud exports are in p_ns.

Example:
    >>> import numpy as np
    >>> S = ns_to_colmap_matrix(np.hstack([np.eye(3), [[1.0], [2.0], [3.0]]]), 0.5)
    >>> bool(np.allclose(S @ [0.5, 1.0, 1.5, 1.0], [0.0, 0.0, 0.0, 1.0]))
    True
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from virtr.core.errors import DataError

DATAPARSER_FILE = "dataparser_transforms.json"


@dataclass(frozen=True)
class DataparserTransform:
    """The transform of one nerfstudio run: ``transform`` (3, 4), ``scale`` s, its file."""

    transform: np.ndarray
    scale: float
    path: Path

    @property
    def T_colmap_ns(self) -> np.ndarray:
        """(4, 4) similarity mapping nerfstudio coordinates to the COLMAP frame."""
        return ns_to_colmap_matrix(self.transform, self.scale)


def ns_to_colmap_matrix(transform: np.ndarray, scale: float) -> np.ndarray:
    """(4, 4) similarity p_colmap = R^T (p_ns / s - t) of a (3, 4) [R | t] and scale s."""
    T = np.asarray(transform, dtype=np.float64)
    R, t = T[:3, :3], T[:3, 3]
    S = np.eye(4)
    S[:3, :3] = R.T / scale
    S[:3, 3] = -R.T @ t
    return S


def find_dataparser_transforms(path: str | os.PathLike[str]) -> Path:
    """The dataparser_transforms.json of a nerfstudio output folder (searched up to 3 levels
    down: outputs/<exp>/<method>/<timestamp>/), or ``path`` itself when it is that file.

    Raises:
        DataError: none or several found.
    """
    p = Path(path)
    if p.is_file():
        return p
    if not p.is_dir():
        raise DataError(
            f"nerfstudio export {p} does not exist; give the output folder or its {DATAPARSER_FILE}"
        )
    found = sorted(
        {
            *p.glob(DATAPARSER_FILE),
            *p.glob(f"*/{DATAPARSER_FILE}"),
            *p.glob(f"*/*/{DATAPARSER_FILE}"),
            *p.glob(f"*/*/*/{DATAPARSER_FILE}"),
        }
    )
    if not found:
        raise DataError(
            f"no {DATAPARSER_FILE} under {p}; give the nerfstudio output folder "
            "(the one holding config.yml) or the file itself"
        )
    if len(found) > 1:
        raise DataError(
            f"several {DATAPARSER_FILE} under {p} ({', '.join(map(str, found))}); "
            "give the one of the run that made the export"
        )
    return found[0]


def read_dataparser_transforms(path: str | os.PathLike[str]) -> DataparserTransform:
    """Read a nerfstudio ``dataparser_transforms.json`` (or find it in an output folder).

    Raises:
        DataError: missing, not JSON, or without a 3x4 ``transform`` and positive ``scale``.
    """
    p = find_dataparser_transforms(path)
    try:
        doc = json.loads(p.read_text())
        T = np.asarray(doc["transform"], dtype=np.float64)
        s = float(doc["scale"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise DataError(
            f"cannot read {p}: {type(exc).__name__}: {exc}; it must hold "
            "'transform' (3x4) and 'scale' as nerfstudio writes them"
        ) from None
    if T.shape == (4, 4):
        T = T[:3]
    if T.shape != (3, 4) or not np.all(np.isfinite(T)) or not (np.isfinite(s) and s > 0):
        raise DataError(
            f"{p}: 'transform' must be 3x4 finite and 'scale' > 0, got shape "
            f"{T.shape} and scale {s}"
        )
    R = T[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-5) or np.linalg.det(R) < 0:
        raise DataError(f"{p}: the 3x3 part of 'transform' is not a rotation")
    return DataparserTransform(T, s, p)
