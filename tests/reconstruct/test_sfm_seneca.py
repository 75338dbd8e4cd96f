"""SfM + GPS georegistration on the 14 real Seneca aerial photos (Canon, two flight lines)."""

import json

import numpy as np
import pytest

from conftest import SENECA, copy_photos, needs_seneca
from virtr.reconstruct import SfmConfig, run_sfm

pytestmark = needs_seneca


@pytest.fixture(scope="module")
def seneca(tmp_path_factory):
    site = copy_photos(tmp_path_factory.mktemp("seneca"), sorted(p.name for p in SENECA.iterdir()))
    return site, run_sfm(site, SfmConfig(max_image_size_px=1600, max_num_features=4096))


def test_seneca_registers_and_georegisters(seneca):
    site, r = seneca
    assert r.images_total == 14
    assert r.images_registered >= 12, r.summary()
    assert len(r.components[0]) >= 8  # the largest connected component on its own
    assert 0.0 < r.mean_reprojection_error_px < 1.5
    assert r.num_points3D > 3000
    assert r.alignment == "gps" and r.scale_known and r.georegistered
    assert r.gps_rms_m < 10.0 and r.gps_max_m < 15.0
    assert len(r.gps_residuals_m) == r.images_registered
    assert r.elapsed_s < 300


def test_seneca_uses_gps_priors_holds_the_focal_and_passes_its_self_check(seneca):
    """Issue 12: GPS enters bundle adjustment as priors, the nadir survey's focal length is
    held at its EXIF prior (both Canon cameras' photos), the self-check reports and passes."""
    _, r = seneca
    assert r.images_registered == 14, r.summary()
    assert r.gps_priors["used"] and r.gps_priors["images"] == 14
    assert r.intrinsics["action"].startswith("held at the prior")
    assert all(c["source"] == "focal_plane_resolution" for c in r.intrinsics["cameras"])
    checks = {c["name"]: c for c in r.selfcheck["checks"]}
    assert not r.selfcheck["failed"], r.summary()
    assert checks["focal_vs_prior"]["value"] < 0.5
    assert checks["reprojection"]["status"] == "pass"
    assert checks["height_vs_gps_altitude"]["status"] in ("pass", "warn")


def test_seneca_model_is_metric_z_up_in_the_site_frame(seneca):
    import pycolmap

    site, r = seneca
    rec = pycolmap.Reconstruction(str(site / "sfm"))
    assert rec.num_reg_images() == r.images_registered
    centres = np.array([im.projection_center() for im in rec.images.values()])
    assert np.abs(centres[:, :2].mean(axis=0)).max() < 30.0  # origin = GPS centroid
    # nadir camera: optical axis (camera +z) points down in the z-up site frame
    down = [im.cam_from_world().rotation.matrix()[2] @ [0, 0, -1] for im in rec.images.values()]
    assert np.median(down) > 0.9
    pts = np.array([p.xyz for p in rec.points3D.values()])
    height = np.median(centres[:, 2]) - np.median(pts[:, 2])
    assert 40.0 < height < 400.0  # a plausible flying height above ground, metres
    doc = json.loads((site / "site.json").read_text())
    assert {"lat_deg", "lon_deg", "alt_m"} <= set(doc["geo_origin"])
    report = json.loads((site / "sfm" / "report.json").read_text())
    assert report["images_registered"] == r.images_registered
    T = np.array(json.loads((site / "sfm" / "T_site_sfm.json").read_text())["T_site_sfm"])
    assert np.isclose(np.cbrt(np.linalg.det(T[:3, :3])), r.scale)
