"""An orthophoto PNG with its world file (``SITE/recon/orthophoto.png`` + ``.pgw``).

The world file holds, one per line: pixel size x, two rotation terms (0), -pixel size y, and
the map-frame x, y of the CENTRE of pixel (0, 0) (the top-left, north-up) in metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from virtr.core.errors import DataError


@dataclass(frozen=True)
class Orthophoto:
    """An orthophoto in memory.

    Attributes:
        png: the file's bytes (served or copied as they are).
        rgba: (H, W, 4) uint8, row 0 = north; alpha 0 = no data.
        x0_m, y_top_m: map xy of the centre of pixel (0, 0), metres; res_m: pixel size, metres.
    """

    png: bytes
    rgba: np.ndarray
    x0_m: float
    y_top_m: float
    res_m: float

    def georef(self) -> dict:
        """JSON-ready georeference: ``x0_m``, ``y_top_m``, ``res_m``, ``width``, ``height``."""
        H, W = self.rgba.shape[:2]
        return {"x0_m": self.x0_m, "y_top_m": self.y_top_m, "res_m": self.res_m,
                "width": W, "height": H}  # fmt: skip

    def uv(self, xy_m: np.ndarray) -> np.ndarray:
        """(N, 2) OpenGL texture coordinates (u right, v up, 0..1 over the image's outer
        edges) of map points (N, 2)."""
        H, W = self.rgba.shape[:2]
        u = (xy_m[:, 0] - (self.x0_m - self.res_m / 2)) / (W * self.res_m)
        v = 1.0 - (self.y_top_m + self.res_m / 2 - xy_m[:, 1]) / (H * self.res_m)
        return np.column_stack([u, v])


def load_orthophoto(recon_dir: str | Path) -> Orthophoto | None:
    """The orthophoto of a recon folder, or None when it has none.

    Raises:
        DataError: the PNG or its world file is unreadable.
    """
    from PIL import Image

    recon_dir = Path(recon_dir)
    png, pgw = recon_dir / "orthophoto.png", recon_dir / "orthophoto.pgw"
    if not (png.is_file() and pgw.is_file()):
        return None
    try:
        data = png.read_bytes()
        with Image.open(png) as im:
            rgba = np.asarray(im.convert("RGBA"))
        res, _, _, _, x0, y_top = (float(t) for t in pgw.read_text().split())
    except (OSError, ValueError) as exc:
        raise DataError(f"cannot read {png} / {pgw}: {exc}; rerun `virtr reconstruct`") from None
    return Orthophoto(data, rgba, x0, y_top, res)
