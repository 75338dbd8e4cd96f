"""The realistic drone survey: lens distortion in the render, GNSS statistics, EXIF + DJI XMP,
photo effects (vignetting, noise, exposure, motion blur), seeding and the SfM marker."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from survey_worlds import box_world

from virtr.core.errors import ConfigError
from virtr.core.geo import geodetic_to_enu
from virtr.io.exif import read_dji_xmp, read_focal, read_gps
from virtr.sensors.camera import OpenCVCamera, PinholeCamera
from virtr.survey import SurveyConfig, SurveyRenderer, run_survey
from virtr.survey.attitude import wrap_deg
from virtr.survey.config import RenderConfig
from virtr.survey.gnss import simulate_gnss
from virtr.survey.photo import MID_GREY, develop, line_kernel, motion_blur_px
from virtr.survey.realism import IDEAL, CameraRealism
from virtr.survey.run import exact_intrinsics, read_true_camera
from virtr.survey.xmp import DJI_NS, DJI_TAGS
from virtr.world.model import World, WorldMesh

SMALL = dict(width_px=160, height_px=90)
NOMINAL = PinholeCamera.from_fov(84.0, 320, 180)


@pytest.fixture(scope="module")
def world() -> World:
    return box_world()


@pytest.fixture(scope="module")
def drone_site(tmp_path_factory, world):
    site = tmp_path_factory.mktemp("drone") / "site"
    cfg = SurveyConfig(density=0.05, realism=CameraRealism(seed=7), **SMALL)
    return site, run_survey(site, cfg, world=world)


def marker_mesh(xy_m: np.ndarray, half_m: float = 0.12) -> WorldMesh:
    """A dark 40 x 40 m ground with white squares (2 * half_m wide) centred at (K, 2) xy."""
    V = [[-20.0, -20, 0], [20, -20, 0], [20, 20, 0], [-20, 20, 0]]
    F = [[0, 1, 2], [0, 2, 3]]
    C = [[20, 20, 20]] * 4
    for x, y in xy_m:
        k = len(V)
        V += [[x - half_m, y - half_m, 0.01], [x + half_m, y - half_m, 0.01],
              [x + half_m, y + half_m, 0.01], [x - half_m, y + half_m, 0.01]]  # fmt: skip
        F += [[k, k + 1, k + 2], [k, k + 2, k + 3]]
        C += [[255, 255, 255]] * 4
    return WorldMesh(
        np.array(V), np.array(F, np.int32), np.array(C, np.uint8), np.ones(len(F), np.uint8)
    )


def test_rendered_grid_points_land_where_the_distortion_model_puts_them():
    """Marker centres in a render by the true (distorted) camera sit at the OpenCV projection
    of their 3D centres to 0.5 px; a pinhole projection misses the outer ones by pixels."""
    import cv2

    cam = CameraRealism().true_camera(NOMINAL)
    gx, gy = np.meshgrid(np.linspace(-9.0, 9.0, 9), np.linspace(-4.6, 4.6, 5))
    xy = np.column_stack([gx.ravel(), gy.ravel()])
    renderer = SurveyRenderer(marker_mesh(xy), RenderConfig(ambient=1.0))
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # nadir, image right = +x, image down = -y
    T[2, 3] = 10.0
    # 4 x 4 supersampled (the renderer casts one ray per pixel), box-filtered back to 320 x 180
    p = cam.pinhole
    hi_pin = PinholeCamera(4 * p.width_px, 4 * p.height_px, 4 * p.fx, 4 * p.fy, 4 * p.cx, 4 * p.cy)
    hi = OpenCVCamera(hi_pin, cam.k1, cam.k2, cam.p1, cam.p2)
    img = renderer.render(hi, T)[..., 0].astype(float)
    img = img.reshape(p.height_px, 4, p.width_px, 4).mean(axis=(1, 3)) - 20.0
    n, labels = cv2.connectedComponents((img > 10).astype(np.uint8))
    V, U = np.mgrid[0 : p.height_px, 0 : p.width_px] + 0.5  # pixel centres (COLMAP)
    found = np.array([
        [np.sum(img * U * (labels == k)), np.sum(img * V * (labels == k))]
        / np.sum(img * (labels == k)) for k in range(1, n)
    ])  # fmt: skip
    pts_cam = np.column_stack([xy[:, 0], -xy[:, 1], np.full(len(xy), 10.0 - 0.01)])
    dist = np.array([cam.k1, cam.k2, cam.p1, cam.p2])
    uv_cv = cv2.projectPoints(pts_cam, np.zeros(3), np.zeros(3), p.K, dist)[0].reshape(-1, 2)
    assert np.allclose(cam.project(pts_cam), uv_cv, atol=1e-6)  # our model is OpenCV's
    inside = (uv_cv[:, 0] > 6) & (uv_cv[:, 0] < 314) & (uv_cv[:, 1] > 6) & (uv_cv[:, 1] < 174)
    assert inside.sum() >= 30
    d = np.linalg.norm(uv_cv[inside][:, None] - found[None], axis=2)
    err = d.min(axis=1)
    assert err.max() < 0.5 and np.median(err) < 0.2, err
    # the distortion is real: the pinhole projection of the outer markers is pixels away
    pin = p.project(pts_cam[inside])
    assert np.linalg.norm(pin - uv_cv[inside], axis=1).max() > 5.0


def test_gnss_error_statistics_over_a_seeded_flight():
    r = CameraRealism()
    t = np.arange(0.0, 2400.0, 4.0)  # a 40 min flight, a fix every 4 s (parking at 0.05)
    truth = np.column_stack([np.zeros((len(t), 2)), np.full(len(t), 20.0)])
    rms, lag1, lag_far = [], [], []
    for seed in range(6):
        g = simulate_gnss(t, truth, 0.0, CameraRealism(seed=seed))
        e = g.error_xy_m
        rms.append(np.sqrt(np.mean(np.sum(e**2, axis=1))))
        ec = e - e.mean(axis=0)
        ac = [np.sum(ec[:-k] * ec[k:]) / np.sum(ec**2) for k in (1, 150)]  # 4 s, 600 s
        lag1.append(ac[0])
        lag_far.append(ac[1])
        white = e - g.bias_xy_m
        assert np.std(white) == pytest.approx(r.gps_noise_m / np.sqrt(2), rel=0.15)
        # barometer: absolute altitude offset, relative altitude zeroed at take-off
        assert np.mean(g.xyz_m[:, 2] - 20.0) == pytest.approx(r.baro_offset_m, abs=1.5)
        assert g.relative_altitude_m[0] == pytest.approx(20.0, abs=1e-12)
        assert np.abs(g.relative_altitude_m - 20.0).max() < 4 * r.baro_drift_m
    assert all(1.0 <= x <= 3.0 for x in rms), rms  # the configured 1-3 m band
    assert np.mean(rms) == pytest.approx(r.gps_horizontal_rms_m, rel=0.3)
    # a slowly varying bias, not white noise: the error 4 s later is nearly the same
    # (expected bias^2 / (bias^2 + noise^2) = 0.93), 600 s later largely forgotten
    assert min(lag1) > 0.75
    assert np.mean(lag_far) < 0.5 * np.mean(lag1)
    again = simulate_gnss(t, truth, 0.0, CameraRealism(seed=0))
    first = simulate_gnss(t, truth, 0.0, CameraRealism(seed=0))
    assert np.array_equal(again.xyz_m, first.xyz_m)


def _xmp_tags(path) -> dict[str, float]:
    """DJI tags parsed straight from the JPEG's XMP packet (APP1, Adobe XMP header)."""
    data = path.read_bytes()
    start = data.index(b"<x:xmpmeta")
    end = data.index(b"</x:xmpmeta>") + len(b"</x:xmpmeta>")
    root = ET.fromstring(data[start:end].decode("utf-8"))
    desc = root.find(".//{http://www.w3.org/1999/02/22-rdf-syntax-ns#}Description")
    return {k.split("}")[1]: float(v) for k, v in desc.attrib.items() if k.startswith("{" + DJI_NS)}


def test_exif_carries_nominal_values_and_noisy_gps_and_xmp_the_dji_tags(drone_site, world):
    site, res = drone_site
    truth = json.loads((site / "truth" / "survey_cameras.json").read_text())
    nominal, true = truth["nominal_camera"], truth["camera"]
    assert true["model"] == "OPENCV" and true["k1"] == pytest.approx(-0.11)
    assert true["fx"] == pytest.approx(nominal["fx"] * 1.02, rel=1e-12)
    assert read_true_camera(site / "truth" / "survey_cameras.json").k2 == pytest.approx(0.03)
    o = world.geo_origin
    rows = truth["images"]
    takeoff = rows[0]["T_map_cam"][2][3] - rows[0]["height_agl_m"]
    errs = []
    for r in rows[::5]:
        p = site / "images" / r["name"]
        assert read_focal(p).focal_px == pytest.approx(nominal["fx"], abs=1e-3)  # not the truth
        lat, lon, alt = read_gps(p)
        enu = geodetic_to_enu(np.array([[lat, lon, alt]]), o.lat_deg, o.lon_deg, o.alt_m)[0]
        T = np.asarray(r["T_map_cam"])
        assert np.allclose(enu - T[:3, 3], r["gps_error_enu_m"], atol=0.01)
        errs.append(np.hypot(*r["gps_error_enu_m"][:2]))
        tags = _xmp_tags(p)
        assert set(tags) == set(DJI_TAGS)
        read = read_dji_xmp(p)  # the reader SfM uses sees the same tags
        assert all(read[k] == pytest.approx(v, abs=1e-9) for k, v in tags.items())
        assert tags["AbsoluteAltitude"] == pytest.approx(alt, abs=0.006)
        drift = r["gps_error_enu_m"][2] - CameraRealism().baro_offset_m
        assert tags["RelativeAltitude"] == pytest.approx(T[2, 3] - takeoff + drift, abs=0.006)
        yaw, pitch, roll = r["gimbal_ypr_deg"]
        assert tags["GimbalPitchDegree"] == pytest.approx(pitch, abs=0.5)
        assert tags["GimbalRollDegree"] == pytest.approx(roll, abs=0.5)
        assert abs(wrap_deg(tags["GimbalYawDegree"] - yaw)) < 8.0  # compass bias + noise
        if r["pass"] == "nadir":
            assert tags["GimbalPitchDegree"] == pytest.approx(-90.0, abs=2.0)
    assert 0.05 < np.mean(errs) < 6.0  # GPS is off, by metres, not centimetres
    assert res.figures["realism"] == {"name": "drone", "seed": 7, "exact_intrinsics": False}


def test_photo_effects_are_present_and_measurable():
    flat = np.full((90, 160, 3), 150.0, np.float32)
    rng = np.random.default_rng
    only = dict(IDEAL.__dict__, name="custom")

    def real(**kw) -> CameraRealism:
        return CameraRealism(**dict(only, **kw))

    # vignetting: the corners get `vignetting_corner` of the centre's linear light
    img = develop(flat, real(vignetting_corner=0.7), rng(0), (80.0, 45.0)).astype(float)
    lin = (img / 255.0) ** 2.2
    assert lin[0, 0].mean() / lin[45, 80].mean() == pytest.approx(0.7, abs=0.03)
    # sensor noise: read + shot noise, about the predicted DN standard deviation
    img = develop(flat, real(read_noise_dn=2.0, shot_noise_dn_at_white=4.0), rng(0), (80, 45))
    s_lin = np.sqrt(2.0**2 + 4.0**2 * ((150 / 255) ** 2.2))  # DN of the linear signal
    slope = (1 / 2.2) * (150 / 255) ** (1 - 2.2)  # d display / d linear at the grey
    assert img.std() == pytest.approx(s_lin * slope, rel=0.2)
    # auto-exposure: full strength meters the mean to 18 % grey; jitter changes photos
    info: dict = {}
    img = develop(flat, real(auto_exposure_strength=1.0), rng(0), (80, 45), info=info)
    assert ((img / 255.0) ** 2.2).mean() == pytest.approx(MID_GREY, rel=0.02)
    evs = []
    for k in range(40):
        develop(flat, real(exposure_jitter_ev=0.15), rng(k), (80, 45), info=info)
        evs.append(info["exposure_ev"])
    assert np.std(evs) == pytest.approx(0.15, rel=0.3)
    # motion blur: f v t / Z pixels along the motion; a line kernel smooths along it only
    R = np.diag([1.0, -1.0, -1.0])
    assert motion_blur_px(np.array([10.0, 0, 0]), R, 500.0, 20.0, 0.01) == pytest.approx([2.5, 0])
    k = line_kernel(np.array([4.0, 0.0]))
    assert k.sum() == pytest.approx(1.0) and np.count_nonzero(k.sum(axis=1)) <= 2
    tex = rng(1).uniform(0, 255, (90, 160, 3)).astype(np.float32)
    out = develop(tex, real(), rng(0), (80, 45), np.array([4.0, 0.0])).astype(float)
    dx, dy = np.abs(np.diff(out, axis=1)).mean(), np.abs(np.diff(out, axis=0)).mean()
    assert dx < 0.5 * dy


def test_same_seed_same_bytes_other_seed_other_photos(tmp_path, world, drone_site):
    site, _ = drone_site
    again = tmp_path / "again"
    run_survey(again, SurveyConfig(density=0.05, realism=CameraRealism(seed=7), **SMALL),
               world=world)  # fmt: skip
    other = tmp_path / "other"
    run_survey(other, SurveyConfig(density=0.05, realism=CameraRealism(seed=8), **SMALL),
               world=world)  # fmt: skip
    names = sorted(p.name for p in (site / "images").glob("*.jpg"))
    assert names and all(
        (site / "images" / n).read_bytes() == (again / "images" / n).read_bytes() for n in names
    )
    assert sum(
        (site / "images" / n).read_bytes() != (other / "images" / n).read_bytes() for n in names
    ) == len(names)
    a = json.loads((site / "truth" / "survey_cameras.json").read_text())
    assert a["realism"]["seed"] == 7


def test_ideal_survey_is_exact_and_sfm_holds_only_its_intrinsics(tmp_path, world, drone_site):
    from virtr.reconstruct.config import SfmConfig
    from virtr.reconstruct.sfm import refine_intrinsics

    site = tmp_path / "ideal"
    res = run_survey(site, SurveyConfig(density=0.05, realism=IDEAL, **SMALL), world=world)
    truth = json.loads((site / "truth" / "survey_cameras.json").read_text())
    assert truth["camera"] == truth["nominal_camera"] and truth["camera"]["model"] == "PINHOLE"
    assert res.figures["gps_horizontal_error_rms_m"] == 0.0
    assert exact_intrinsics(site / "images") and not refine_intrinsics(site / "images", SfmConfig())
    drone = drone_site[0] / "images"
    assert not exact_intrinsics(drone) and refine_intrinsics(drone, SfmConfig())
    assert not exact_intrinsics(tmp_path)  # real photos: no summary
    legacy = tmp_path / "legacy"
    legacy.mkdir()
    (legacy / "survey_summary.json").write_text(json.dumps({"generator": "virtr survey"}))
    assert exact_intrinsics(legacy)  # surveys from before realism were all ideal


def test_realism_presets_and_bad_values():
    assert CameraRealism.preset("ideal", seed=3).seed == 3
    assert CameraRealism.preset("drone") == CameraRealism()
    with pytest.raises(ConfigError, match="ideal, drone"):
        CameraRealism.preset("phantom")
    with pytest.raises(ConfigError, match="vignetting_corner"):
        CameraRealism(vignetting_corner=0.0)
    with pytest.raises(ConfigError, match="finite"):
        CameraRealism(k1=float("nan"))
    assert IDEAL.true_camera(NOMINAL) is NOMINAL
