"""Pinhole camera: FOV, project / unproject, ray directions, pixel-centre convention."""

from __future__ import annotations

import math

import numpy as np
import pytest

from virtr.core.errors import InputError
from virtr.sensors.camera import PinholeCamera


def test_from_fov_matches_the_field_of_view_and_centres_the_principal_point():
    cam = PinholeCamera.from_fov(84.0, 960, 540)
    assert cam.hfov_deg == pytest.approx(84.0, abs=1e-9)
    assert cam.fx == pytest.approx(480.0 / math.tan(math.radians(42.0)), rel=1e-12)
    assert cam.fy == cam.fx
    assert (cam.cx, cam.cy) == (480.0, 270.0)
    # 16:9 at 84 deg horizontal: tan(v / 2) = tan(42 deg) * 540 / 960.
    expect_v = math.degrees(2 * math.atan(math.tan(math.radians(42.0)) * 540 / 960))
    assert cam.vfov_deg == pytest.approx(expect_v, abs=1e-9)
    assert cam.focal_length_35mm == pytest.approx(36.0 * cam.fx / 960, rel=1e-12)


def test_project_unproject_round_trip():
    rng = np.random.default_rng(3)
    cam = PinholeCamera(640, 480, 500.0, 510.0, 321.5, 238.25)
    p = np.column_stack(
        [rng.uniform(-5, 5, 200), rng.uniform(-4, 4, 200), rng.uniform(0.5, 60, 200)]
    )
    uv = cam.project(p)
    assert np.allclose(cam.unproject(uv, p[:, 2]), p, atol=1e-9)
    uv2 = rng.uniform([0, 0], [640, 480], size=(100, 2))
    assert np.allclose(cam.project(cam.unproject(uv2, 7.0)), uv2, atol=1e-9)


def test_rays_pass_through_pixel_centres_and_are_unit():
    cam = PinholeCamera.from_fov(70.0, 16, 9)
    d = cam.ray_directions()
    assert d.shape == (9, 16, 3)
    assert np.allclose(np.linalg.norm(d, axis=-1), 1.0, atol=1e-12)
    # Pixel (column i, row j) is centred at (i + 0.5, j + 0.5) (COLMAP convention).
    uv = cam.project(d.reshape(-1, 3)).reshape(9, 16, 2)
    assert np.allclose(uv[2, 5], [5.5, 2.5], atol=1e-9)
    assert np.allclose(uv, cam.pixel_centers(), atol=1e-9)
    # The principal point looks along +z; +u is +x (right), +v is +y (down).
    assert np.allclose(cam.ray_directions(np.array([[cam.cx, cam.cy]])), [[0, 0, 1]])
    right_down = cam.ray_directions(np.array([[cam.cx + 3, cam.cy + 2]]))[0]
    assert right_down[0] > 0 and right_down[1] > 0


def test_points_behind_the_camera_project_to_nan_and_in_image():
    cam = PinholeCamera.from_fov(84.0, 96, 54)
    uv = cam.project(np.array([[0.0, 0.0, -1.0], [0.0, 0.0, 2.0], [100.0, 0.0, 1.0]]))
    assert np.all(np.isnan(uv[0]))
    assert cam.in_image(uv).tolist() == [False, True, False]


def test_scaled_keeps_the_field_of_view_and_dict_round_trip():
    cam = PinholeCamera.from_fov(84.0, 960, 540)
    small = cam.scaled(0.1)
    assert (small.width_px, small.height_px) == (96, 54)
    assert small.hfov_deg == pytest.approx(84.0, abs=1e-9)
    assert PinholeCamera.from_dict(cam.to_dict()) == cam
    assert cam.to_dict()["model"] == "PINHOLE"


@pytest.mark.parametrize(
    "args",
    [(0, 10, 5.0, 5.0, 0.0, 0.0), (10, 10, 0.0, 5.0, 5.0, 5.0), (10, 10, 5.0, math.nan, 5.0, 5.0)],
)
def test_invalid_intrinsics_raise(args):
    with pytest.raises(InputError):
        PinholeCamera(*args)


def test_invalid_fov_raises():
    with pytest.raises(InputError, match="field of view"):
        PinholeCamera.from_fov(180.0, 10, 10)


def test_opencv_camera_matches_opencv_and_inverts_its_distortion():
    import cv2

    from virtr.sensors.camera import OpenCVCamera

    pin = PinholeCamera(960, 540, 544.0, 543.0, 478.1, 276.5)
    cam = OpenCVCamera(pin, k1=-0.11, k2=0.03, p1=-9e-5, p2=-3e-4)
    rng = np.random.default_rng(5)
    p = np.column_stack([rng.uniform(-8, 8, 300), rng.uniform(-4, 4, 300), np.full(300, 9.0)])
    dist = np.array([cam.k1, cam.k2, cam.p1, cam.p2])
    uv_cv = cv2.projectPoints(p, np.zeros(3), np.zeros(3), pin.K, dist)[0].reshape(-1, 2)
    assert np.allclose(cam.project(p), uv_cv, atol=1e-8)
    # every pixel centre's ray projects back onto that pixel centre
    rays = cam.ray_directions()
    assert rays.shape == (540, 960, 3)
    back = cam.project(rays.reshape(-1, 3) * 5.0)
    assert np.abs(back - pin.pixel_centers().reshape(-1, 2)).max() < 1e-8
    # barrel: the corner ray points further out than the pinhole's
    assert abs(rays[0, 0, 0] / rays[0, 0, 2]) > abs(
        pin.ray_directions()[0, 0, 0] / pin.ray_directions()[0, 0, 2]
    )
    assert OpenCVCamera.from_dict(cam.to_dict()) == cam
    assert cam.to_dict()["model"] == "OPENCV" and PinholeCamera.from_dict(cam.to_dict()) == pin
    zero = OpenCVCamera(pin)
    assert np.allclose(zero.ray_directions(), pin.ray_directions(), atol=1e-15)


def test_opencv_camera_refuses_a_lens_that_folds_over():
    from virtr.sensors.camera import OpenCVCamera

    cam = OpenCVCamera(PinholeCamera.from_fov(84.0, 96, 54), k1=-0.4)
    with pytest.raises(InputError, match="folds over"):
        cam.ray_directions()
    with pytest.raises(InputError, match="finite"):
        OpenCVCamera(PinholeCamera.from_fov(84.0, 96, 54), k1=float("inf"))
