"""Georegistration by the real COPR ground control points (41 photos without GPS, 10 GCPs with
unknown heights): the full SfM run takes ~6 min on 2 idle cores, so it is marked slow."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from shared_data import SHARED_DATA
from virtr.reconstruct import SfmConfig, run_sfm

COPR = SHARED_DATA / "aerial" / "copr"
pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not (COPR / "gcp_list.txt").is_file(), reason="COPR data not found"),
]


def test_copr_georegisters_by_its_gcps(tmp_path):
    site = tmp_path / "copr"
    shutil.copytree(COPR / "images", site / "images")
    r = run_sfm(site, SfmConfig(gcp_file=str(COPR / "gcp_list.txt")))
    assert r.images_registered >= 36, r.summary()
    assert r.alignment == "gcp" and r.scale_known
    pts = {p["name"]: p for p in r.gcp["points"]}
    # every point marked in >= 2 registered photos is triangulated to sub-pixel agreement
    multi = [p for p in pts.values() if p["method"] == "triangulated"]
    assert len(multi) == 9 and max(p["reprojection_px"] for p in multi) < 2.0
    # gcp00's only mark is gcp04's pixel in IMG_0031 (a copied mark in the file)
    assert pts["gcp00"]["role"] == "skipped" and "copied" in pts["gcp00"]["reason"]
    assert "IMG_0031.jpg" in pts["gcp04"]["reason"]
    # the surveyed coordinates (handheld GPS averages) are good to ~1-2 m only: the fit keeps
    # the consistent ones and reports honest leave-one-out residuals
    assert r.gcp["loo_rms_m"] < 2.0
    assert 3.5 < r.scale < 5.5  # metres per COLMAP unit of this model
    assert np.isfinite(r.gcp["control_rms_m"])
    # ... and the self-check marks the georegistration: the fit rests on a minority of points
    checks = {c["name"]: c for c in r.selfcheck["checks"]}
    assert r.selfcheck["failed"] and checks["gcp_checkpoints"]["status"] == "fail"
    assert checks["focal_vs_prior"]["status"] == "pass"  # nadir survey: focal held at EXIF
