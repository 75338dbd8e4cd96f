"""Camera metadata: calibrated camera files, the sensor-width table, DJI XMP, GPS accuracy."""

from __future__ import annotations

import json

import numpy as np
import pytest

from virtr.core.errors import DataError
from virtr.io.camera_calib import read_camera_file
from virtr.io.exif import (
    read_dji_xmp,
    read_focal,
    read_gps_accuracy,
    sensor_width_mm,
    write_jpeg,
)

OPENCV_YAML = """%YAML:1.0
---
image_width: 4000
image_height: 2250
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 2340.5, 0., 2010.2, 0., 2338.9, 1130.7, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.012, 0.034, 0.0001, -0.0002, 0. ]
"""


def test_opencv_yaml_json_and_colmap_cameras(tmp_path):
    y = tmp_path / "cam.yaml"
    y.write_text(OPENCV_YAML)
    c = read_camera_file(y)
    assert c.model == "OPENCV" and (c.width_px, c.height_px) == (4000, 2250)
    want = [2340.5, 2338.9, 2010.2, 1130.7, -0.012, 0.034, 1e-4, -2e-4]
    np.testing.assert_allclose(c.params, want)
    # a copy resized by 2: focal lengths and principal point halve, distortion stays
    np.testing.assert_allclose(c.scaled_to(2000, 1125)[:4], [1170.25, 1169.45, 1005.1, 565.35])
    assert c.scaled_to(2000, 1125)[4] == -0.012
    with pytest.raises(DataError, match="not a resize"):
        c.scaled_to(2000, 2000)
    j = tmp_path / "cam.json"
    j.write_text(json.dumps({"camera_matrix": [[1000, 0, 500], [0, 1000, 400], [0, 0, 1]],
                             "dist_coeffs": [0.1, 0, 0, 0, 0.01], "image_width": 1000,
                             "image_height": 800}))  # fmt: skip
    assert read_camera_file(j).model == "FULL_OPENCV"
    t = tmp_path / "cameras.txt"
    t.write_text("# Camera list\n1 SIMPLE_RADIAL 2136 1424 2873.4 1068 712 -0.12\n")
    c = read_camera_file(t)
    assert c.model == "SIMPLE_RADIAL" and c.scaled_to(1068, 712)[0] == pytest.approx(1436.7)
    assert c.scaled_to(1068, 712)[3] == -0.12


@pytest.mark.parametrize(
    ("name", "text", "match"),
    [
        ("a.json", "{}", "expected an OpenCV"),
        ("a.txt", "1 FISHEYE 10 10 1 2 3\n", "model among"),
        ("a.txt", "1 PINHOLE 10 10 1 2 3\n", "takes 4 parameters"),
        ("a.json", '{"width": 10, "height": 10, "fx": -1, "fy": 1, "cx": 5, "cy": 5}', "positive"),
    ],
)
def test_bad_camera_files_say_what_they_need(tmp_path, name, text, match):
    p = tmp_path / name
    p.write_text(text)
    with pytest.raises(DataError, match=match):
        read_camera_file(p)


def test_sensor_table_gives_the_focal_length_without_focal_plane_resolution(tmp_path):
    from PIL import Image
    from PIL.TiffImagePlugin import IFDRational

    assert sensor_width_mm("DJI", "FC300S") == 6.16
    assert sensor_width_mm("Canon", "PowerShot ELPH 300 HS") == 6.16  # model without make
    assert sensor_width_mm("Nobody", "X1") is None
    exif = Image.Exif()
    exif[0x010F], exif[0x0110] = "DJI", "FC300S"
    exif.get_ifd(0x8769)[0x920A] = IFDRational(361, 100)  # FocalLength 3.61 mm only
    p = tmp_path / "dji.jpg"
    Image.fromarray(np.zeros((225, 400, 3), np.uint8)).save(p, exif=exif)
    f = read_focal(p)
    assert f.source == "sensor_database" and f.sensor_width_mm == 6.16
    assert f.focal_px == pytest.approx(3.61 / 6.16 * 400)  # issue 12's FC300S: ~2340 px at 4000


def test_dji_xmp_and_gps_accuracy_round_trip(tmp_path):
    from virtr.survey.xmp import dji_xmp_packet

    tags = {"RelativeAltitude": 40.1, "AbsoluteAltitude": 116.56, "GimbalPitchDegree": -89.9,
            "FlightYawDegree": 12.3}  # fmt: skip
    p = write_jpeg(tmp_path / "a.jpg", np.zeros((8, 16, 3), np.uint8), gps=(43.5, -79.25, 160.0),
                   xmp=dji_xmp_packet(tags), gps_h_error_m=1.8)  # fmt: skip
    assert read_dji_xmp(p) == pytest.approx(tags)
    assert read_gps_accuracy(p) == pytest.approx(1.8)
    q = write_jpeg(tmp_path / "b.jpg", np.zeros((8, 16, 3), np.uint8), gps=(43.5, -79.25, 1.0))
    assert read_dji_xmp(q) == {} and read_gps_accuracy(q) is None
    elem = tmp_path / "c.jpg"
    elem.write_bytes(b"\xff\xd8<x:xmpmeta><drone-dji:RelativeAltitude>+12.5</drone-dji:"
                     b"RelativeAltitude></x:xmpmeta>")  # fmt: skip
    assert read_dji_xmp(elem) == {"RelativeAltitude": 12.5}
