"""EXIF GPS / focal length: round trip on written JPEGs, real Canon photos, corrupt files."""

from __future__ import annotations

import numpy as np
import pytest

from shared_data import SHARED_DATA
from virtr.core.errors import DataError
from virtr.io.exif import read_focal, read_gps, write_jpeg

SENECA = SHARED_DATA / "aerial" / "seneca" / "images"


def _image(seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 255, (27, 48, 3), dtype=np.uint8)


@pytest.mark.parametrize(
    "gps",
    [
        (43.7827123, -79.4661987, 175.25),
        (-33.8567844, 151.2152967, -3.456),
        (0.0, 0.0, 0.0),
        (89.9999999, 179.9999999, 8848.861),
    ],
)
def test_gps_round_trip_within_1e6_deg_and_1_cm(tmp_path, gps):
    p = write_jpeg(tmp_path / "a.jpg", _image(), gps=gps, focal_px=26.657)
    lat, lon, alt = read_gps(p)
    assert abs(lat - gps[0]) < 1e-8 and abs(lon - gps[1]) < 1e-8  # spec: 1e-6 deg
    assert abs(alt - gps[2]) < 1e-3  # spec: 1 cm


def test_focal_and_tags_round_trip(tmp_path):
    from PIL import Image

    p = write_jpeg(
        tmp_path / "b.jpg",
        _image(1),
        gps=(1.0, 2.0, 3.0),
        focal_px=26.657,
        datetime_original="2024:06:01 14:00:07",
        subsec_ms=400,
        make="virtr",
        model="virtr twin",
    )
    f = read_focal(p)
    assert (f.width_px, f.height_px) == (48, 27)
    assert f.focal_px == pytest.approx(26.657, abs=1e-4)
    assert f.focal_length_35mm == round(36 * 26.657 / 48)
    with Image.open(p) as im:
        exif = im.getexif()
        ex = exif.get_ifd(0x8769)
    assert (exif[271], exif[272]) == ("virtr", "virtr twin")
    assert ex[0x9003] == "2024:06:01 14:00:07" and ex[0x9291] == "400"
    assert (ex[0xA002], ex[0xA003]) == (48, 27)


def test_photo_without_gps_gives_none(tmp_path):
    p = write_jpeg(tmp_path / "c.jpg", _image())
    assert read_gps(p) is None
    assert read_focal(p).focal_px is None


def test_corrupt_or_missing_file_raises_data_error_naming_it(tmp_path):
    bad = tmp_path / "broken.jpg"
    bad.write_bytes(b"\xff\xd8\xff\xe0 not really a jpeg" + bytes(50))
    with pytest.raises(DataError, match="broken.jpg"):
        read_gps(bad)
    with pytest.raises(DataError, match="nothere.jpg"):
        read_focal(tmp_path / "nothere.jpg")


@pytest.mark.skipif(not SENECA.is_dir(), reason="real aerial photos not available")
def test_real_canon_photos(tmp_path):
    photos = sorted(SENECA.glob("*.jpg"))
    assert len(photos) == 14
    llh = np.array([read_gps(p) for p in photos], dtype=float)
    # Seneca County, Ohio: north, west; two flight lines a few hundred metres long.
    assert np.all((llh[:, 0] > 41.0) & (llh[:, 0] < 41.1))
    assert np.all((llh[:, 1] > -83.4) & (llh[:, 1] < -83.2))
    assert np.all(np.isfinite(llh[:, 2]))
    first = read_gps(photos[0])
    assert first[0] == pytest.approx(41.0 + 2 / 60 + 4.81488 / 3600, abs=1e-9)
    assert first[1] == pytest.approx(-(83.0 + 18 / 60 + 20.611080022383884 / 3600), abs=1e-9)
    # Cut inside the EXIF header: a DataError naming the file.
    cut = tmp_path / "cut_IMG.jpg"
    cut.write_bytes(photos[0].read_bytes()[:3000])
    with pytest.raises(DataError, match="cut_IMG.jpg"):
        read_gps(cut)
    f = read_focal(photos[0])
    assert f.focal_length_mm == pytest.approx(4.3)
    # FocalPlaneXResolution refers to the 4000 px sensor width; the photo is 3240 px wide.
    assert f.focal_px == pytest.approx(4.3 * 16393.44262295082 / 25.4 * 3240 / 4000, rel=1e-6)
