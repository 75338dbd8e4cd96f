"""Calibrated camera files: OpenCV (YAML from ``cv::FileStorage`` or JSON) and COLMAP
``cameras.txt``, read into one COLMAP camera model.

Accepted forms:

* OpenCV YAML / JSON with ``camera_matrix`` (3x3: fx 0 cx / 0 fy cy / 0 0 1, as an
  ``!!opencv-matrix`` with ``data`` or a nested list), ``distortion_coefficients`` (k1 k2 p1 p2
  [k3]; also ``dist_coeffs``), ``image_width`` and ``image_height``;
* JSON with flat keys ``width height fx fy cx cy`` and optional ``k1 k2 p1 p2 k3``;
* COLMAP ``cameras.txt``: the first camera line ``CAMERA_ID MODEL WIDTH HEIGHT PARAMS...``.

Example:
    >>> import tempfile, pathlib, json
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "cam.json"
    >>> _ = p.write_text(json.dumps({"width": 4000, "height": 2250, "fx": 2340, "fy": 2340,
    ...                              "cx": 2000, "cy": 1125, "k1": -0.01}))
    >>> c = read_camera_file(p)
    >>> c.model, c.params[:4].tolist(), float(c.params[4])
    ('OPENCV', [2340.0, 2340.0, 2000.0, 1125.0], -0.01)
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from virtr.core.errors import DataError

COLMAP_MODELS = {
    "SIMPLE_PINHOLE": 3,
    "PINHOLE": 4,
    "SIMPLE_RADIAL": 4,
    "RADIAL": 5,
    "OPENCV": 8,
    "FULL_OPENCV": 12,
}
"""COLMAP camera models accepted from cameras.txt and their parameter counts."""


@dataclass(frozen=True)
class CalibratedCamera:
    """A calibrated camera in COLMAP's terms.

    Attributes:
        model: COLMAP model name (see COLMAP_MODELS).
        width_px: image width the calibration is for, pixels.
        height_px: image height, pixels.
        params: COLMAP parameter vector of the model (focal lengths and principal point in
            pixels, distortion coefficients dimensionless).
        path: the file read.
    """

    model: str
    width_px: int
    height_px: int
    params: np.ndarray
    path: Path

    def scaled_to(self, width_px: int, height_px: int) -> np.ndarray:
        """The parameters for photos of another size (a resized copy): focal lengths and
        principal point scale with the width ratio.

        Raises:
            DataError: the aspect ratio differs (a crop, not a resize).
        """
        s = width_px / self.width_px
        if abs(height_px - s * self.height_px) > max(2.0, 0.01 * height_px):
            raise DataError(
                f"{self.path} is for {self.width_px}x{self.height_px} photos, these are "
                f"{width_px}x{height_px} (not a resize); calibrate at this size"
            )
        p = self.params.copy()
        n_lin = {"SIMPLE_PINHOLE": 3, "SIMPLE_RADIAL": 3, "RADIAL": 3}.get(self.model, 4)
        p[:n_lin] *= s
        return p


def _opencv(d: dict, path: Path) -> CalibratedCamera:
    K = np.asarray(d["camera_matrix"], dtype=np.float64).reshape(3, 3)
    dist = np.asarray(
        d.get("distortion_coefficients", d.get("dist_coeffs", [])), dtype=np.float64
    ).reshape(-1)
    dist = np.concatenate([dist, np.zeros(max(0, 5 - len(dist)))])
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    if dist[4] != 0.0 or len(dist) > 5:
        full = np.concatenate([dist, np.zeros(max(0, 8 - len(dist)))])[:8]
        k1, k2, p1, p2, k3, k4, k5, k6 = full
        params = np.array([fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6])
        model = "FULL_OPENCV"
    else:
        params = np.array([fx, fy, cx, cy, *dist[:4]])
        model = "OPENCV"
    return CalibratedCamera(model, int(d["image_width"]), int(d["image_height"]), params, path)


def _opencv_yaml(text: str) -> dict:
    """The keys of a cv::FileStorage YAML we need (its !!opencv-matrix tags defeat PyYAML)."""
    out: dict = {}
    for key in ("camera_matrix", "distortion_coefficients", "dist_coeffs"):
        m = re.search(rf"^{key}\s*:.*?data\s*:\s*\[([^\]]*)\]", text, re.S | re.M)
        if m:
            out[key] = [float(v) for v in m.group(1).replace("\n", " ").split(",") if v.strip()]
    for key in ("image_width", "image_height"):
        m = re.search(rf"^{key}\s*:\s*(\d+)", text, re.M)
        if m:
            out[key] = int(m.group(1))
    return out


def _colmap_txt(text: str, path: Path) -> CalibratedCamera:
    for line in text.splitlines():
        f = line.split()
        if not f or f[0].startswith("#"):
            continue
        if len(f) < 5 or f[1] not in COLMAP_MODELS:
            raise DataError(
                f"{path}: camera line {line!r} is not 'ID MODEL WIDTH HEIGHT PARAMS' with a "
                f"model among {', '.join(COLMAP_MODELS)}"
            )
        params = np.array([float(v) for v in f[4:]])
        if len(params) != COLMAP_MODELS[f[1]]:
            raise DataError(
                f"{path}: {f[1]} takes {COLMAP_MODELS[f[1]]} parameters, got {len(params)}"
            )
        return CalibratedCamera(f[1], int(f[2]), int(f[3]), params, path)
    raise DataError(f"{path} holds no camera line")


def read_camera_file(path: str | os.PathLike[str]) -> CalibratedCamera:
    """Read a calibrated camera (see the module docstring for the accepted forms).

    Raises:
        DataError: missing file, unknown form, missing keys or bad numbers (the message says
            what the file needs).
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"camera file {path} does not exist")
    text = path.read_text(encoding="utf-8-sig", errors="replace")
    need = (
        f"{path}: expected an OpenCV calibration (camera_matrix, distortion_coefficients, "
        "image_width, image_height), a JSON with width height fx fy cx cy [k1 k2 p1 p2], or a "
        "COLMAP cameras.txt"
    )
    try:
        if path.suffix.lower() == ".txt":
            cam = _colmap_txt(text, path)
        else:
            d = json.loads(text) if path.suffix.lower() == ".json" else _opencv_yaml(text)
            if "camera_matrix" in d:
                cam = _opencv(d, path)
            elif {"width", "height", "fx", "fy", "cx", "cy"} <= set(d):
                dist = [float(d.get(k, 0.0)) for k in ("k1", "k2", "p1", "p2")]
                if float(d.get("k3", 0.0)):
                    raise DataError(f"{path}: give k3 in the camera_matrix form (FULL_OPENCV)")
                p = [float(d[k]) for k in ("fx", "fy", "cx", "cy")] + dist
                w, h = int(d["width"]), int(d["height"])
                cam = CalibratedCamera("OPENCV", w, h, np.array(p), path)
            else:
                raise DataError(need)
    except (KeyError, ValueError, TypeError) as exc:
        raise DataError(f"{need} ({exc})") from None
    if not (np.all(np.isfinite(cam.params)) and cam.params[0] > 0 and cam.width_px > 0):
        raise DataError(f"{path}: the focal length and image size must be positive and finite")
    return cam
