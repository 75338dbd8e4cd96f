"""Camera priors, the focal-length policy and GPS position priors for bundle adjustment."""

from __future__ import annotations

import numpy as np
import pytest
from gcp_scene import F, H, W, make_scene

from virtr.core.errors import ConfigError
from virtr.reconstruct import SfmConfig
from virtr.reconstruct.intrinsics import finish_focal_policy, mapping_refinement, off_nadir_deg
from virtr.reconstruct.priors import prior_covariance, write_position_priors
from virtr.reconstruct.sfm_georegister import apply_sim3


def test_mapping_holds_the_focal_length_when_a_prior_exists():
    exif = {1: {"source": "sensor_database"}}
    guess = {1: {"source": "colmap_default"}}
    calib = {1: {"source": "camera_file"}}
    auto = SfmConfig()
    assert mapping_refinement(exif, True, auto) == (False, True)
    assert mapping_refinement(exif, True, SfmConfig(focal_policy="refine")) == (True, True)
    assert mapping_refinement(guess, True, auto) == (True, True)  # nothing to hold it at
    assert mapping_refinement(calib, True, auto) == (False, False)
    assert mapping_refinement(calib, True, SfmConfig(refine_intrinsics=True)) == (False, True)
    assert mapping_refinement(exif, False, auto) == (False, False)  # ideal twin pinhole
    with pytest.raises(ConfigError):
        SfmConfig(focal_policy="free")


def test_nadir_survey_holds_the_focal_length_oblique_one_frees_it(tmp_path):
    sc = make_scene(tmp_path, seed=3)
    apply_sim3(sc.rec, np.linalg.inv(sc.S_model_site))
    assert off_nadir_deg(sc.rec, np.array([0.0, 0.0, 1.0])).max() < 10.0
    priors = {1: {"source": "sensor_database", "focal_prior_px": F}}
    held = finish_focal_policy(sc.rec, priors, SfmConfig(), focal_refined=False)
    assert held["action"].startswith("held at the prior") and held["oblique_share"] == 0.0
    assert held["cameras"][0]["focal_change_pct"] == pytest.approx(0.0, abs=1e-9)
    # with a 1 deg "oblique" limit every photo counts as oblique: a final BA frees the focal
    cfg = SfmConfig(oblique_angle_deg=1.0, oblique_min_share=0.2)
    freed = finish_focal_policy(sc.rec, priors, cfg, focal_refined=False)
    assert freed["action"].startswith("refined in a final bundle adjustment")
    assert abs(freed["cameras"][0]["focal_change_pct"]) < 0.5  # exact data: stays at the truth


@pytest.mark.parametrize("free", [True, False])
def test_the_final_bundle_adjustment_frees_the_principal_point_only_if_asked(tmp_path, free):
    sc = make_scene(tmp_path, seed=3)
    apply_sim3(sc.rec, np.linalg.inv(sc.S_model_site))
    priors = {1: {"source": "sensor_database", "focal_prior_px": F}}
    cfg = SfmConfig(oblique_angle_deg=1.0, oblique_min_share=0.2, refine_principal_point=free)
    finish_focal_policy(sc.rec, priors, cfg, focal_refined=False)
    cam = sc.rec.cameras[1]
    shift_px = np.hypot(cam.principal_point_x - W / 2, cam.principal_point_y - H / 2)
    if free:  # moved by the keypoints' 0.3 px noise, kept near the true centre
        assert 1e-6 < shift_px < 3.0
    else:
        assert shift_px == 0.0


def test_gps_priors_are_written_in_the_site_frame_with_their_sigma(tmp_path):
    import pycolmap

    db_path = tmp_path / "database.db"
    db = pycolmap.Database.open(db_path)
    cam = pycolmap.Camera.create_from_model_id(1, pycolmap.CameraModelId.SIMPLE_RADIAL, F, 40, 30)
    cid = db.write_camera(cam)
    for k in range(3):
        db.write_image(pycolmap.Image(name=f"p{k}.jpg", camera_id=cid))
    db.close()
    enu = {"p0.jpg": np.array([1.0, 2.0, 30.0]), "p2.jpg": np.array([-4.0, 0.5, 31.0])}
    sig = write_position_priors(db_path, tmp_path, enu, SfmConfig(gps_prior_sigma_m=2.5))
    assert sig == {"p0.jpg": 2.5, "p2.jpg": 2.5}
    db = pycolmap.Database.open(db_path)
    names = {im.image_id: im.name for im in db.read_all_images()}
    priors = {names[p.corr_data_id.id]: p for p in db.read_all_pose_priors()}
    db.close()
    assert set(priors) == {"p0.jpg", "p2.jpg"}
    p = priors["p2.jpg"]
    assert p.coordinate_system == pycolmap.PosePriorCoordinateSystem.CARTESIAN
    np.testing.assert_allclose(p.position, [-4.0, 0.5, 31.0])
    np.testing.assert_allclose(p.position_covariance, prior_covariance(2.5, 2.0))
