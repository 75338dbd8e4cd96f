"""Georegistration by ground control points on a synthetic nadir survey with a known Sim(3)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from gcp_scene import ORIGIN, make_scene

from virtr.core.errors import ConfigError, DataError, InputError
from virtr.core.sim3 import apply_similarity, similarity_matrix
from virtr.io.gcp import read_gcp_list
from virtr.reconstruct import SfmConfig
from virtr.reconstruct.gcp import GcpOptions, georegister_by_gcps
from virtr.reconstruct.gcp_fit import fit_gcp_transform, leave_one_out, level_rotation
from virtr.reconstruct.gcp_geometry import triangulate_views
from virtr.reconstruct.photos import GeoOrigin


def _cam_error_m(scene, S) -> float:
    est = {im.image_id: im.projection_center() for im in scene.rec.images.values()}
    est = np.array([est[k + 1] for k in range(len(scene.cam_site))])
    return float(np.abs(apply_similarity(S, est) - scene.cam_site).max())


def test_recovers_the_known_similarity_with_small_loo_residuals(tmp_path):
    sc = make_scene(tmp_path, seed=0, mark_noise_px=0.3)
    S, rep = georegister_by_gcps(
        sc.rec, read_gcp_list(sc.gcp_file), GeoOrigin(*ORIGIN), GcpOptions()
    )
    assert rep.fit == "level_ground+2d_similarity" and not rep.heights_known
    np.testing.assert_allclose(rep.scale, 1 / 0.07, rtol=1e-3)
    # cameras land within 3 cm horizontally (4 cm GSD, 0.3 px marks); z within 5 cm
    assert _cam_error_m(sc, S) < 0.05
    assert all(p.role == "control" for p in rep.points)
    assert rep.loo_rms_m < 0.03 and rep.loo_max_m < 0.05
    single = next(p for p in rep.points if p.name == "gcp00")
    assert single.method == "ray_ground" and single.views == 1
    assert rep.ground_tilt_deg < 0.1


def test_a_misplaced_point_is_an_outlier_and_named_checkpoints_stay_out(tmp_path):
    sc = make_scene(tmp_path, seed=1, bad_gcp=True)
    gcps = read_gcp_list(sc.gcp_file)
    S, rep = georegister_by_gcps(
        sc.rec, gcps, GeoOrigin(*ORIGIN), GcpOptions(checkpoints=("gcp03", "gcp05"))
    )
    roles = {p.name: p for p in rep.points}
    assert roles["gcp01"].role == "outlier"
    assert roles["gcp01"].horizontal_m == pytest.approx(3.0, abs=0.1)
    assert roles["gcp03"].role == roles["gcp05"].role == "checkpoint"
    assert np.isnan(roles["gcp03"].loo_horizontal_m)
    assert rep.checkpoint_rms_m < 0.03 and rep.loo_rms_m < 0.03
    assert _cam_error_m(sc, S) < 0.05


def test_single_view_points_can_be_skipped_and_too_few_controls_raise(tmp_path):
    sc = make_scene(tmp_path, seed=2)
    gcps = read_gcp_list(sc.gcp_file)
    _, rep = georegister_by_gcps(sc.rec, gcps, GeoOrigin(*ORIGIN), GcpOptions(single_view="skip"))
    g0 = next(p for p in rep.points if p.name == "gcp00")
    assert g0.role == "skipped" and "one registered photo" in g0.reason
    names = tuple(p.name for p in gcps.points[:7])
    with pytest.raises(DataError, match="only 2 control points"):
        georegister_by_gcps(sc.rec, gcps, GeoOrigin(*ORIGIN), GcpOptions(checkpoints=names))
    with pytest.raises(InputError, match="not in"):
        georegister_by_gcps(sc.rec, gcps, GeoOrigin(*ORIGIN), GcpOptions(checkpoints=("x",)))
    with pytest.raises(ConfigError):
        SfmConfig(gcp_file="g.txt", gcp_heights="maybe")


def test_known_heights_fit_a_full_sim3_and_loo_is_exact_without_noise():
    rng = np.random.default_rng(3)
    site = rng.uniform(-30, 30, (7, 3))
    S = similarity_matrix(0.2, level_rotation(np.array([0.3, -0.2, 0.9])), np.array([5, 1, 2]))
    model = apply_similarity(np.linalg.inv(S), site)
    fit = fit_gcp_transform(model, site, True, np.zeros(3), 0.5)
    np.testing.assert_allclose(fit.S_site_model, S, atol=1e-9)
    h, v = leave_one_out(model, site, True, np.zeros(3), 0.5)
    assert np.abs(h).max() < 1e-9 and np.abs(v).max() < 1e-9


def test_triangulation_refines_noisy_rays_to_sub_pixel():
    rng = np.random.default_rng(4)
    X = np.array([2.0, -1.0, 0.3])
    P = np.array([np.hstack([np.diag([1, -1, -1.0]), [[-c], [0.0], [50.0]]]) for c in (-8, 0, 8)])
    pc = P[:, :, :3] @ X + P[:, :, 3]
    xn = pc[:, :2] / pc[:, 2:] + rng.normal(0, 0.5 / 1500, (3, 2))
    t = triangulate_views(P, xn, np.full(3, 1500.0))
    assert t.reprojection_px.max() < 1.0 and np.linalg.norm(t.xyz - X) < 0.1
    assert 15 < t.max_angle_deg < 20
    with pytest.raises(InputError, match="at least 2"):
        triangulate_views(P[:1], xn[:1], np.ones(1))


def test_cli_georegisters_an_existing_model_by_gcps(tmp_path, capsys):
    """`virtr reconstruct --backend sfm --reuse-sfm --gcp FILE` on a model with unknown scale."""
    from virtr.cli.main import main
    from virtr.io.atomic import write_json
    from virtr.reconstruct.report import SfmResult

    sc = make_scene(tmp_path, seed=5)
    site = tmp_path / "site"
    (site / "sfm").mkdir(parents=True)
    sc.rec.write(str(site / "sfm"))
    names = tuple(sorted(im.name for im in sc.rec.images.values()))
    none = SfmResult(  # as written by SfM in another folder, then copied here
        sfm_dir=tmp_path / "original" / "sfm", images_total=15, images_registered=15,
        unregistered_images=(), corrupt_images=(), components=(names,),
        mean_reprojection_error_px=0.3,
        num_points3D=sc.rec.num_points3D(), georegistered=False, scale_known=False,
        alignment="none", T_site_sfm=np.eye(4), scale=float("nan"), gps_residuals_m={},
        gps_outliers=(), gps_rms_m=float("nan"), gps_median_m=float("nan"),
        gps_max_m=float("nan"), elapsed_s=1.0, warnings=("SCALE UNKNOWN: no GPS",),
    )  # fmt: skip
    write_json(site / "sfm" / "report.json", none.to_dict())
    argv = ["reconstruct", "--site", str(site), "--backend", "sfm", "--reuse-sfm"]
    code = main([*argv, "--gcp", str(sc.gcp_file), "--gcp-checkpoints", "gcp04"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "leave-one-out RMS" in out and "gcp04: checkpoint" in out
    report = json.loads((site / "sfm" / "report.json").read_text())
    assert report["alignment"] == "gcp" and report["scale_known"]
    assert report["gcp"]["loo_rms_m"] < 0.03
    assert not any(w.startswith("SCALE UNKNOWN") for w in report["warnings"])
    # everything is written into this site, none into the folder the model came from
    assert Path(report["sfm_dir"]) == site / "sfm" and (site / "sfm" / "summary.json").is_file()
    assert not (tmp_path / "original").exists()
    origin = json.loads((site / "site.json").read_text())["geo_origin"]
    assert "ground control points" in origin["source"] and origin["alt_m"] == 0.0
    import pycolmap

    rec = pycolmap.Reconstruction(str(site / "sfm"))
    S = np.array(report["T_site_sfm"])
    # the written model is in the site frame: its cameras sit where the survey put them,
    # shifted by the origin (the GCP centroid, not the scene's origin)
    est = np.array([rec.image(k + 1).projection_center() for k in range(15)])
    off = (est - sc.cam_site)[:, :2]
    assert np.abs(off - off.mean(axis=0)).max() < 0.05
    assert np.isclose(np.cbrt(np.linalg.det(S[:3, :3])), report["scale"])
