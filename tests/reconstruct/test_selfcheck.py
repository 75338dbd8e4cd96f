"""Self-check without ground truth: a reconstruction whose focal length was forced 15 % off
is flagged (required by issue 12), a consistent one passes, teach / map refuse a failed one."""

from __future__ import annotations

import json

import numpy as np
import pytest
from gcp_scene import F, make_scene

from virtr.core.errors import DataError
from virtr.io.atomic import write_json
from virtr.reconstruct.selfcheck import check_site, require_trusted
from virtr.reconstruct.sfm_georegister import apply_sim3


def _site(tmp_path, focal_factor: float = 1.0):
    """The synthetic nadir survey in the site frame as SITE/sfm (prior focal F px); with
    ``focal_factor`` != 1 its focal length is forced to F * factor and held while bundle
    adjustment re-fits poses and points to it (as a drifted / mis-set focal leaves it)."""
    import pycolmap

    sc = make_scene(tmp_path, seed=7)
    rec = sc.rec
    apply_sim3(rec, np.linalg.inv(sc.S_model_site))
    if focal_factor != 1.0:
        cam = rec.cameras[1]
        p = np.array(cam.params)
        p[0] *= focal_factor
        cam.params = p
        ba = pycolmap.BundleAdjustmentOptions()
        ba.refine_focal_length = ba.refine_extra_params = False
        ba.print_summary = False
        pycolmap.bundle_adjustment(rec, ba)
    site = tmp_path / "site"
    (site / "sfm").mkdir(parents=True)
    rec.write(str(site / "sfm"))
    cams = [{"camera_id": 1, "source": "sensor_database", "model": "SIMPLE_RADIAL",
             "focal_prior_px": F, "focal_px": F * focal_factor}]  # fmt: skip
    report = {"scale_known": True, "alignment": "gcp", "intrinsics": {"cameras": cams}}
    write_json(site / "sfm" / "report.json", report)
    return site, rec


def test_focal_forced_15_percent_off_is_flagged_though_reprojection_looks_fine(tmp_path):
    site, rec = _site(tmp_path, focal_factor=1.15)
    r = check_site(site)
    c = {x.name: x for x in r.checks}
    assert r.failed
    assert c["focal_vs_prior"].status == "fail"
    assert c["focal_vs_prior"].value == pytest.approx(15.0, abs=0.1)
    assert c["reprojection"].status == "pass"  # the images alone cannot tell
    doc = json.loads((site / "sfm" / "selfcheck.json").read_text())
    assert doc["failed"] and json.loads((site / "sfm" / "report.json").read_text())["selfcheck"]
    with pytest.raises(DataError, match="failed its self-check.*focal_vs_prior.*--force"):
        require_trusted(site)
    assert "focal_vs_prior" in require_trusted(site, force=True)[0]


def test_a_consistent_reconstruction_passes(tmp_path):
    site, _ = _site(tmp_path)
    r = check_site(site)
    c = {x.name: x for x in r.checks}
    assert not r.failed, r.summary()
    assert c["focal_vs_prior"].status == "pass" and c["focal_vs_prior"].value < 0.01
    assert c["ground_roughness"].status == "pass" and c["ground_roughness"].value < 0.05
    assert c["height_vs_relative_altitude"].status == "skip"  # no DJI XMP in this survey
    assert require_trusted(site) == []


def test_map_and_teach_refuse_a_failed_reconstruction_unless_forced(tmp_path, capsys):
    from virtr.cli.main import main

    site, _ = _site(tmp_path, focal_factor=1.15)
    check_site(site)
    assert main(["map", "--site", str(site), "--route", "r1"]) == 2
    assert "self-check" in capsys.readouterr().err
    assert main(["teach", "--site", str(site), "--route", "r1"]) == 2
    assert "--force" in capsys.readouterr().err
    # forced: the refusal becomes a warning and the command goes on (here to the next error)
    main(["map", "--site", str(site), "--route", "r1", "--force"])
    assert "warning: using a reconstruction that failed" in capsys.readouterr().out


@pytest.mark.parametrize(("rel_alt_m", "yaw_deg", "bad"), [(60.0, 0.0, None),
                         (50.0, 0.0, "height_vs_relative_altitude"),
                         (60.0, 25.0, "gimbal_yaw_vs_orientation")])  # fmt: skip
def test_dji_xmp_heights_and_gimbal_angles_are_checked(tmp_path, rel_alt_m, yaw_deg, bad):
    """The survey flew at 60 m over ground at ~0 m, camera tops to the north, ~nadir."""
    from virtr.io.exif import write_jpeg
    from virtr.survey.xmp import dji_xmp_packet

    site, rec = _site(tmp_path)
    (site / "images").mkdir()
    for im in rec.images.values():
        tags = {"RelativeAltitude": rel_alt_m, "GimbalPitchDegree": -89.0,
                "GimbalYawDegree": yaw_deg}  # fmt: skip
        write_jpeg(site / "images" / im.name, np.zeros((8, 16, 3), np.uint8),
                   xmp=dji_xmp_packet(tags))  # fmt: skip
    c = {x.name: x for x in check_site(site).checks}
    assert c["height_vs_relative_altitude"].status != "skip"
    assert c["gimbal_vs_orientation"].value < 5.0
    for name in ("height_vs_relative_altitude", "gimbal_yaw_vs_orientation"):
        assert (c[name].status == "fail") == (name == bad), c[name].message


def test_gcp_checkpoints_fail_when_the_fit_rejects_most_points():
    from virtr.reconstruct.selfcheck import _gcp_check

    def doc(roles, loo):
        pts = [{"name": f"g{i}", "role": r} for i, r in enumerate(roles)]
        return {"loo_rms_m": loo, "points": pts}

    assert _gcp_check(None).status == "skip"
    assert _gcp_check(doc(["control"] * 6, 0.05)).status == "pass"
    assert _gcp_check(doc(["control"] * 6, 0.40)).status == "warn"
    assert _gcp_check(doc(["control"] * 6, 1.20)).status == "fail"
    bad = _gcp_check(doc(["control"] * 4 + ["outlier"] * 5 + ["skipped"], 0.46))
    assert bad.status == "fail" and "rejected 5 of 9" in bad.message and "g9" in bad.message
