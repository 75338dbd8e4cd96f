"""Ground control targets in the twin survey: laid out on open ground, photographed as checker
squares, marked where they appear, surveyed with an RTK rover's error, and a georegistration
by them that recovers the site frame from the true cameras."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from survey_worlds import box_world

from virtr.core.errors import ConfigError, InputError
from virtr.core.geo import geodetic_to_enu
from virtr.io.gcp import read_gcp_list
from virtr.survey import SurveyConfig, run_survey
from virtr.survey.gcp import (
    GcpTargetConfig,
    open_ground_test,
    place_targets,
    target_part,
    utm_crs,
)
from virtr.survey.realism import CameraRealism
from virtr.survey.run import read_true_camera
from virtr.world.model import Heightfield

BOXES = [((-8.0, -6.0, 0.0), (4.0, 3.0, 5.0)), ((6.0, 4.0, 0.0), (3.0, 5.0, 3.0))]
GCP = GcpTargetConfig(count=5)


def world_with_surface():
    """:func:`box_world` whose heightfield's top surface holds the boxes (0.5 m raster)."""
    w = box_world(BOXES)
    xs = np.arange(-30.0, 30.0 + 1e-9, 0.5)
    X, Y = np.meshgrid(xs, xs, indexing="ij")
    top = np.zeros_like(X)
    for (x0, y0, _), (sx, sy, sz) in BOXES:
        inside = (np.abs(X - x0 - sx / 2) <= sx / 2) & (np.abs(Y - y0 - sy / 2) <= sy / 2)
        top[inside] = sz
    hf = Heightfield(np.array([-30.0, -30.0]), 0.5, np.zeros_like(X), top)
    return dataclasses.replace(w, heightfield=hf)


@pytest.fixture(scope="module")
def gcp_site(tmp_path_factory):
    world = world_with_surface()
    site = tmp_path_factory.mktemp("gcp") / "site"
    cfg = SurveyConfig(density=0.1, realism=CameraRealism(seed=7), width_px=480, height_px=270,
                       gcp=GCP)  # fmt: skip
    res = run_survey(site, cfg, world=world)
    truth = json.loads((site / "truth" / "gcp_targets.json").read_text())
    cams = json.loads((site / "truth" / "survey_cameras.json").read_text())
    return site, world, res, truth, cams


def test_targets_are_spread_over_open_ground(gcp_site):
    _site, world, res, truth, _cams = gcp_site
    xyz = np.array([t["true_m"] for t in truth["targets"]])
    assert len(xyz) == 5 and res.figures["gcp"]["targets"] == 5
    # nothing stands within the clearance (1.5 m) of any target: boxes are 1.5 m away or more
    for (x0, y0, _), (sx, sy, _) in BOXES:
        dx = np.maximum(np.maximum(x0 - xyz[:, 0], xyz[:, 0] - (x0 + sx)), 0.0)
        dy = np.maximum(np.maximum(y0 - xyz[:, 1], xyz[:, 1] - (y0 + sy)), 0.0)
        assert np.hypot(dx, dy).min() >= GCP.clearance_m - 0.5  # the raster's half cell
    # farthest-point spread over the 48 m extent inset by 10 %: centre, then the corners
    d = np.linalg.norm(xyz[:, None, :2] - xyz[None, :, :2], axis=2)
    assert d[np.triu_indices(5, 1)].min() >= 15.0
    assert np.abs(xyz[:, 2] - 0.01).max() < 1e-3  # 1 cm above the flat ground mesh


def test_each_mark_is_the_true_centre_in_a_photo_that_shows_the_checker(gcp_site):
    site, _world, _res, truth, cams = gcp_site
    from PIL import Image

    cam = read_true_camera(site / "truth" / "survey_cameras.json")
    poses = {c["name"]: np.asarray(c["T_map_cam"]) for c in cams["images"]}
    true = {t["name"]: np.asarray(t["true_m"]) for t in truth["targets"]}
    gcps = read_gcp_list(site / "images" / "gcp_list.txt")
    assert gcps.heights_known and gcps.crs == utm_crs(43.7827, -79.4661) == "EPSG:32617"
    assert [len(p.observations) for p in gcps.points] == [GCP.photos_per_target] * 5
    err = []
    for p in gcps.points:
        for o in p.observations:
            T = poses[o.image]
            uv = cam.project((true[p.name] - T[:3, 3]) @ T[:3, :3])[0]
            err.append(o.px - uv)
            img = np.asarray(Image.open(site / "images" / o.image).convert("L"), dtype=float)
            u, v = np.round(o.px).astype(int)
            win = img[v - 3 : v + 4, u - 3 : u + 4]
            assert win.max() - win.min() > 100, (p.name, o.image)  # dark and light quarters
    err = np.linalg.norm(np.array(err), axis=1)
    # the clicks (0.5 px per axis, 0.59 px median distance) snapped to the checkers' centres
    # in the photos as written: unaliased 15-25 px targets, blur, noise, JPEG (0.61 -> 0.42 px
    # median when measured)
    assert np.median(err) < 0.5 and err.max() < 1.2


def _checker(centre_xy: tuple[float, float], half_px: float = 10.0, shape=(60, 80)) -> np.ndarray:
    """(H, W) uint8 grey 2 x 2 checker centred at a sub-pixel point (pixel centres at
    i + 0.5), 4 x 4 supersampled, on mid grey."""
    import cv2

    H, W = shape
    ss = 4
    v, u = np.mgrid[0 : H * ss, 0 : W * ss]
    x = (u + 0.5) / ss - centre_xy[0]
    y = (v + 0.5) / ss - centre_xy[1]
    on = (np.abs(x) < half_px) & (np.abs(y) < half_px)
    img = np.where(on, np.where((x > 0) ^ (y > 0), 235.0, 25.0), 128.0)
    img = cv2.resize(img, (W, H), interpolation=cv2.INTER_AREA)
    return np.clip(cv2.GaussianBlur(img, (0, 0), 0.7), 0, 255).astype(np.uint8)


def test_snap_moves_a_click_to_the_checker_centre_and_leaves_a_lost_one():
    from virtr.survey.gcp import GcpMark, snap_marks

    centre = np.array([40.3, 29.7])
    gray = _checker(tuple(centre))
    clicks = [GcpMark(0, "a.jpg", centre + d, 20.0) for d in ([1.0, -0.8], [-0.6, 0.9], [0, 0])]
    for m in snap_marks(gray, clicks, 2.0):
        assert np.linalg.norm(m.px - centre) < 0.2, m.px  # clicks 1.1-1.3 px off
    # on flat grey there is no saddle to find: the click stays as made
    flat = np.full((60, 80), 128, np.uint8)
    far = GcpMark(0, "a.jpg", np.array([20.5, 20.5]), 20.0)
    assert np.allclose(snap_marks(flat, [far], 2.0)[0].px, far.px, atol=2.0)
    # a click 3 px off is beyond max_shift_px = 1: it stays as clicked
    off = GcpMark(0, "a.jpg", centre + [3.0, 0.0], 20.0)
    assert np.allclose(snap_marks(gray, [off], 1.0)[0].px, off.px)


def test_coordinates_are_the_rover_survey_of_the_centres(gcp_site):
    _site, world, _res, truth, _cams = gcp_site
    gcps = read_gcp_list(_site / "images" / "gcp_list.txt")
    o = world.geo_origin
    enu = geodetic_to_enu(gcps.wgs84_llh(), o.lat_deg, o.lon_deg, o.alt_m)
    surveyed = np.array([t["surveyed_m"] for t in truth["targets"]])
    true = np.array([t["true_m"] for t in truth["targets"]])
    assert np.abs(enu - surveyed).max() < 2e-3  # the UTM round trip, to the file's mm
    e = surveyed - true
    assert np.abs(e[:, :2]).max() < 4 * GCP.horizontal_sigma_m
    assert np.abs(e[:, 2]).max() < 4 * GCP.vertical_sigma_m
    assert np.abs(e).max() > 1e-3  # the survey error is there


def test_the_targets_georegister_a_model_of_the_true_cameras_into_the_site_frame(gcp_site):
    """The marks, the UTM coordinates and the GCP triangulation agree on pixel and frame
    conventions: a model made of the true cameras (the site frame) is left where it is."""
    import pycolmap

    from virtr.core.sim3 import apply_similarity
    from virtr.reconstruct.gcp import GcpOptions, georegister_by_gcps

    site, world, _res, _truth, cams = gcp_site
    cam = read_true_camera(site / "truth" / "survey_cameras.json")
    rec = pycolmap.Reconstruction()
    params = [cam.fx, cam.fy, cam.cx, cam.cy, cam.k1, cam.k2, cam.p1, cam.p2]
    rec.add_camera_with_trivial_rig(
        pycolmap.Camera(
            model="OPENCV", width=cam.width_px, height=cam.height_px, params=params, camera_id=1
        )  # fmt: skip
    )
    for k, c in enumerate(cams["images"]):
        T = np.asarray(c["T_map_cam"])
        R = T[:3, :3].T
        im = pycolmap.Image(name=c["name"], camera_id=1, image_id=k + 1)
        rec.add_image_with_trivial_frame(
            im, pycolmap.Rigid3d(pycolmap.Rotation3d(R), -R @ T[:3, 3])
        )
    g = np.arange(-24.0, 24.1, 2.0)
    for x in g:  # the flat ground the model levels itself by
        for y in g:
            rec.add_point3D(np.array([x, y, 0.0]), pycolmap.Track())
    gcps = read_gcp_list(site / "images" / "gcp_list.txt")
    S, rep = georegister_by_gcps(rec, gcps, world.geo_origin, GcpOptions(heights="known"))
    assert rep.fit == "sim3" and all(p.role == "control" for p in rep.points)
    probe = np.array([[30.0, 30.0, 0.0], [-30.0, 20.0, 5.0]])
    assert np.abs(apply_similarity(S, probe) - probe).max() < 0.08
    # leave-one-out: the rover's 2 / 3 cm and the marks' 0.5 px
    assert rep.loo_rms_m < 0.08 and rep.loo_vertical_rms_m < 0.12
    assert np.isfinite([p.loo_vertical_m for p in rep.points]).all()


def test_placement_refuses_too_many_targets_and_bad_configs():
    closed = open_ground_test(lambda xy: np.zeros(len(xy)), lambda xy: np.ones(len(xy)), 1.0)
    with pytest.raises(InputError, match="open spots"):
        place_targets(np.array([0.0, 0.0, 20.0, 20.0]), closed, GcpTargetConfig(count=3))
    assert place_targets(np.array([0.0, 0.0, 20.0, 20.0]), closed, GcpTargetConfig()).shape == (
        0,
        2,
    )
    for bad in ({"count": -1}, {"size_m": 0.0}, {"photos_per_target": 0}, {"inset_fraction": 0.5}):
        with pytest.raises(ConfigError):
            GcpTargetConfig(**bad)


def test_target_part_is_a_checker_one_centimetre_up():
    part = target_part(np.array([[1.0, 2.0, 3.0]]), 0.8)
    assert part.triangles.shape == (8, 3) and part.vertices_m.shape == (16, 3)
    assert np.allclose(part.vertices_m[:, 2], 3.01)
    assert np.allclose(part.vertices_m[:, :2].min(axis=0), [0.6, 1.6])
    assert np.allclose(part.vertices_m[:, :2].max(axis=0), [1.4, 2.4])
    # diagonal quarters share a colour, neighbours differ
    q = part.colors[::4, 0]
    assert q[0] == q[2] and q[1] == q[3] and q[0] != q[1]
