"""Site folders for the SfM tests, built in tmp from the real Seneca photos (never copied
into the repository)."""

import shutil
from pathlib import Path

import pytest

from shared_data import SHARED_DATA

SENECA = SHARED_DATA / "aerial" / "seneca" / "images"

needs_seneca = pytest.mark.skipif(not SENECA.is_dir(), reason="shared Seneca photos not found")


def copy_photos(dst: Path, names, strip_exif: bool = False, size_px: int | None = None) -> Path:
    """Copy Seneca photos into dst/images, optionally re-encoded without EXIF / downsized."""
    from PIL import Image

    images = dst / "images"
    images.mkdir(parents=True, exist_ok=True)
    for n in names:
        if not strip_exif and size_px is None:
            shutil.copyfile(SENECA / n, images / n)
            continue
        with Image.open(SENECA / n) as im:
            im = im.convert("RGB")
            if size_px:
                im.thumbnail((size_px, size_px))
            im.save(images / n, "JPEG", quality=92)  # no exif= argument: EXIF dropped
    return dst
