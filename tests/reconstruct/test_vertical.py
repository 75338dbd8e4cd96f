"""The map's absolute height (issue 12 item 3): a common barometric offset of every photo's
altitude (the realistic twin survey's 12 m) leaves the heights above the ground unchanged, so
the height checks pass; an independent take-off altitude shows it (``ground_altitude``) and
the GPS georegistration takes it off. Seeded synthetic nadir survey at 60 m (gcp_scene)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from gcp_scene import ORIGIN, make_scene

from virtr.core.errors import ConfigError
from virtr.core.geo import enu_to_geodetic
from virtr.io.atomic import write_json
from virtr.reconstruct.config import SfmConfig
from virtr.reconstruct.photos import scan_photos
from virtr.reconstruct.selfcheck import check_site
from virtr.reconstruct.sfm_georegister import apply_sim3, camera_centres, georegister
from virtr.reconstruct.vertical import TakeoffReference, barometer_offset, takeoff_reference

BARO_M = 12.0
"""The barometer's offset of every photo's altitude (EXIF GPSAltitude, XMP AbsoluteAltitude)."""

ALT0 = 150.0
"""Altitude of the site's origin, on the ground (the take-off point's altitude), metres."""


def _site(
    tmp_path,
    baro_m: float = BARO_M,
    abs_extra_m: float = 0.0,
    shift_m: float = 0.0,
    drift_m: np.ndarray | None = None,
):
    """SITE with site.json, photos (EXIF GPS with the barometer's offset, DJI XMP
    RelativeAltitude 60 m, AbsoluteAltitude + abs_extra_m; ``drift_m``: a per-photo drift of
    the barometer on all three altitudes) and the scene's model: in its own frame (returned)
    and, in SITE/sfm, in the site frame lifted by ``shift_m`` (as a fit to the offset
    altitudes leaves it)."""
    from virtr.io.exif import write_jpeg
    from virtr.survey.xmp import dji_xmp_packet

    tmp_path.mkdir(parents=True, exist_ok=True)
    sc = make_scene(tmp_path, seed=7)
    site = tmp_path / "site"
    (site / "images").mkdir(parents=True)
    origin = (ORIGIN[0], ORIGIN[1], ALT0)
    write_json(site / "site.json", {"geo_origin": dict(zip(("lat_deg", "lon_deg", "alt_m"),
                                                           origin, strict=True))})  # fmt: skip
    model = sc.rec
    site_rec = type(model)(model)
    apply_sim3(site_rec, np.linalg.inv(sc.S_model_site))
    centres = camera_centres(site_rec)
    for k, (name, c) in enumerate(centres.items()):
        lat, lon, alt = enu_to_geodetic(c[None], *origin)[0]
        d = 0.0 if drift_m is None else float(drift_m[k])
        tags = {"RelativeAltitude": float(c[2]) + d,
                "AbsoluteAltitude": alt + baro_m + abs_extra_m + d}  # fmt: skip
        write_jpeg(site / "images" / name, np.zeros((8, 16, 3), np.uint8),
                   gps=(lat, lon, alt + baro_m + d), xmp=dji_xmp_packet(tags))  # fmt: skip
    lift = np.eye(4)
    lift[2, 3] = shift_m
    apply_sim3(site_rec, lift)
    (site / "sfm").mkdir()
    site_rec.write(str(site / "sfm"))
    write_json(site / "sfm" / "report.json", {"scale_known": True, "alignment": "gps"})
    return site, model


def test_the_offset_is_invisible_without_a_reference_and_flagged_with_one(tmp_path):
    site, _ = _site(tmp_path, shift_m=BARO_M)  # the map 12 m too high, like the twin's
    c = {x.name: x for x in check_site(site, write=False).checks}
    assert c["height_vs_relative_altitude"].status == "pass"  # heights above ground: fine
    assert c["ground_altitude"].status == "skip"
    assert "no independent height reference" in c["ground_altitude"].message
    r = check_site(site, takeoff_alt_m=ALT0)
    c = {x.name: x for x in r.checks}
    assert r.failed and c["ground_altitude"].status == "fail", c["ground_altitude"].message
    assert c["ground_altitude"].value == pytest.approx(BARO_M, abs=0.3)
    assert "+12.0 m" in c["ground_altitude"].message
    # a map at the right height passes against the same reference
    site2, _ = _site(tmp_path / "ok", shift_m=0.0)
    c = {x.name: x for x in check_site(site2, takeoff_alt_m=ALT0).checks}
    assert c["ground_altitude"].status == "pass" and c["ground_altitude"].value < 0.3


def test_the_take_off_check_reports_the_barometer_drift_it_cannot_place(tmp_path):
    # a barometer drifting 0-0.6 m over the flight: the model (fitted to the drifting
    # altitudes) sits at their mean drift, which the take-off check cannot see; it says so
    drift = np.linspace(0.0, 0.6, 15)
    site, _ = _site(tmp_path, shift_m=BARO_M + float(drift.mean()), drift_m=drift)
    c = {x.name: x for x in check_site(site, takeoff_alt_m=ALT0).checks}["ground_altitude"]
    sd = 1.4826 * np.median(np.abs(drift - np.median(drift)))
    assert f"drifts {sd:.2f} m (robust sd)" in c.message, c.message
    assert c.value == pytest.approx(BARO_M, abs=0.3)  # the offset is still found
    site2, _ = _site(tmp_path / "steady", shift_m=0.0)
    c2 = {x.name: x for x in check_site(site2, takeoff_alt_m=ALT0).checks}["ground_altitude"]
    assert "drifts 0.00 m" in c2.message, c2.message


def test_on_a_map_placed_by_gcps_with_heights_the_barometer_drift_is_not_its_height(tmp_path):
    drift = np.linspace(0.0, 0.6, 15)
    site, _ = _site(tmp_path, shift_m=0.0, drift_m=drift)  # the GCPs put it at the right height
    gcp = {"heights_known": True, "loo_vertical_rms_m": 0.031, "loo_rms_m": 0.04, "points": []}
    write_json(site / "sfm" / "report.json", {"scale_known": True, "alignment": "gcp", "gcp": gcp})
    c = {x.name: x for x in check_site(site, takeoff_alt_m=ALT0).checks}["ground_altitude"]
    assert c.status == "pass" and "comes from the GCPs' heights" in c.message, c.message
    assert "leave-one-out vertical RMS 3 cm" in c.message and "uncertain" not in c.message
    # after a GCP bundle adjustment its checkpoints, not the similarity's leave-one-out, say it
    ba = {"checkpoint_rms_after_m": {"horizontal": 0.02, "vertical": 0.024}}
    rep = {"scale_known": True, "alignment": "gcp", "gcp": {**gcp, "bundle_adjustment": ba}}
    write_json(site / "sfm" / "report.json", rep)
    c = {x.name: x for x in check_site(site, takeoff_alt_m=ALT0).checks}["ground_altitude"]
    assert "checkpoints' vertical RMS 2 cm after the GCP bundle adjustment" in c.message
    # GCPs without heights leave the height to the photos: the old caveat stays
    gcp["heights_known"] = False
    write_json(site / "sfm" / "report.json", {"scale_known": True, "alignment": "gcp", "gcp": gcp})
    c = {x.name: x for x in check_site(site, takeoff_alt_m=ALT0).checks}["ground_altitude"]
    assert "uncertain by up to" in c.message, c.message


def test_exif_and_dji_altitudes_that_disagree_warn_without_a_reference(tmp_path):
    site, _ = _site(tmp_path, abs_extra_m=8.0)
    c = {x.name: x for x in check_site(site, write=False).checks}
    assert c["ground_altitude"].status == "warn"
    assert c["ground_altitude"].value == pytest.approx(8.0, abs=0.05)


def test_georegistration_takes_the_barometer_offset_off(tmp_path):
    site, model = _site(tmp_path)
    photos = scan_photos(site / "images")
    warnings: list[str] = []
    cfg = SfmConfig(takeoff_altitude_m=ALT0)
    rec = type(model)(model)
    align = georegister(site, rec, photos, cfg, warnings)
    z = np.array([c[2] for c in camera_centres(rec).values()])
    assert align["vertical"]["offset_m"] == pytest.approx(BARO_M, abs=0.05)
    assert np.median(z) == pytest.approx(60.0, abs=0.2)  # the true flying height over z = 0
    assert align["gps_rms_m"] < 0.3  # residuals against the corrected altitudes
    assert align["gps_fit"] == {
        "method": "ols",
        "why": "too few photos with EXIF capture times for GLS",
    }  # these photos carry no DateTimeOriginal
    # without a reference the map sits 12 m high (and nothing in the photos says so)
    rec = type(model)(model)
    align = georegister(site, rec, photos, SfmConfig(), [])
    assert align["vertical"] is None
    z = np.array([c[2] for c in camera_centres(rec).values()])
    assert np.median(z) == pytest.approx(60.0 + BARO_M, abs=0.2)


def test_takeoff_reference_sources(tmp_path):
    from virtr.survey.run import GENERATOR, SUMMARY_FILE

    assert takeoff_reference(tmp_path) is None
    (tmp_path / SUMMARY_FILE).write_text(json.dumps({"generator": GENERATOR,
                                                     "takeoff": {"alt_m": 155.5}}))  # fmt: skip
    ref = takeoff_reference(tmp_path)
    assert ref.alt_m == 155.5 and ref.source.startswith("survey_summary.json")
    assert takeoff_reference(tmp_path, 140.0).alt_m == 140.0  # the option wins
    (tmp_path / SUMMARY_FILE).write_text(json.dumps({"generator": "other",
                                                     "takeoff": {"alt_m": 1.0}}))  # fmt: skip
    assert takeoff_reference(tmp_path) is None
    with pytest.raises(ConfigError, match="finite"):
        takeoff_reference(tmp_path, float("nan"))
    meta = {"a": {"gps_alt_m": 170.0}, "b": {"relative_altitude_m": 3.0}}
    assert barometer_offset(meta, TakeoffReference(0.0, "x")) is None  # too few photos
