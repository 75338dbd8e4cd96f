"""The GCP bundle adjustment: a bowed block bent back onto its control points (which a
similarity cannot do), the model left as SfM made it otherwise, and the rounds that re-admit
the control points the bowed model had rejected."""

from __future__ import annotations

import numpy as np
import pycolmap
import pytest
from gcp_scene import ORIGIN, make_scene

from virtr.core.errors import DataError
from virtr.core.geo import enu_to_geodetic
from virtr.io.atomic import write_json
from virtr.io.gcp import read_gcp_list
from virtr.reconstruct import SfmConfig
from virtr.reconstruct.gcp_ba import GcpAdjustOptions, GcpControl, adjust_to_gcps
from virtr.reconstruct.gcp_site import georegister_site_model
from virtr.reconstruct.sfm_georegister import apply_sim3, camera_centres

BOW_M = 0.6
"""Height the bow adds 30 m from the block's centre (the twin's nadir-only block: 0.85 m at
50 m)."""


def bowed_scene(tmp_path, seed: int = 3):
    """make_scene's model in the site frame, then bowed: cameras and points lifted by
    ``BOW_M (r / 30 m)^2``; the true camera centres and points (by point id)."""
    sc = make_scene(tmp_path, seed=seed)
    rec = sc.rec
    apply_sim3(rec, np.linalg.inv(sc.S_model_site))
    true = camera_centres(rec)
    true_points = {pid: np.array(p.xyz) for pid, p in rec.points3D.items()}
    b = BOW_M / 30.0**2
    for im in rec.images.values():
        frame = rec.frame(im.frame_id)
        T = frame.rig_from_world
        R = T.rotation.matrix()
        c = -R.T @ T.translation
        c = c + [0.0, 0.0, b * (c[0] ** 2 + c[1] ** 2)]
        frame.rig_from_world = pycolmap.Rigid3d(T.rotation, -R @ c)
    for p in rec.points3D.values():
        p.xyz = p.xyz + [0.0, 0.0, b * (p.xyz[0] ** 2 + p.xyz[1] ** 2)]
    return sc, rec, (true, true_points)


def controls_of(sc) -> list[GcpControl]:
    return [
        GcpControl(g.name, sc.gcp_site[int(g.name[3:])],
                   tuple((o.image, o.px) for o in g.observations))
        for g in read_gcp_list(sc.gcp_file).points
    ]  # fmt: skip


def _error_m(rec, truth) -> tuple[float, float]:
    """Largest error of the ground points within the control points' area (beyond it the
    adjustment extrapolates) and of the camera centres after their common offset, metres.
    On flat ground the cameras' common height trades against the focal length and leaves the
    map where it is, so the points are the map's error and the cameras' spread its bow."""
    true, true_points = truth
    now = camera_centres(rec)
    d = np.array([now[n] - true[n] for n in true])
    pts = max(
        float(np.linalg.norm(p.xyz - true_points[i]))
        for i, p in rec.points3D.items()
        if abs(true_points[i][0]) <= 25.0 and abs(true_points[i][1]) <= 20.0  # the GCPs' area
    )
    return pts, float(np.linalg.norm(d - d.mean(axis=0), axis=1).max())


def test_the_adjustment_unbends_a_bowed_block_and_leaves_no_trace(tmp_path):
    sc, rec, true = bowed_scene(tmp_path)
    assert min(_error_m(rec, true)) > 0.25
    n3 = rec.num_points3D()
    n2 = {i: len(im.points2D) for i, im in rec.images.items()}
    fig = adjust_to_gcps(rec, controls_of(sc), GcpAdjustOptions(max_iterations=100))
    assert max(_error_m(rec, true)) < 0.08  # 60 m above the ground, 0.3 px marks
    m = fig["mark_reprojection_px"]
    assert m["before_median"] > 1.5 and m["after_median"] < 0.5
    # the control points and their keypoints leave the model again
    assert rec.num_points3D() == n3
    assert all(len(im.points2D) == n2[i] for i, im in rec.images.items())
    assert abs(fig["focal_change_pct"]["1"]) < 1.0  # the right focal length stays right


def test_too_few_usable_controls_are_refused(tmp_path):
    sc, rec, _true = bowed_scene(tmp_path)
    ctl = controls_of(sc)
    one_view = [GcpControl(c.name, c.site_m, c.marks[:1]) for c in ctl]
    with pytest.raises(DataError, match="needs 3"):
        adjust_to_gcps(rec, ctl[:2] + one_view)


def test_georegistration_rounds_readmit_what_the_bowed_model_rejected(tmp_path):
    sc, rec, true = bowed_scene(tmp_path)
    site = tmp_path / "site"
    site.mkdir()
    write_json(site / "site.json", {"geo_origin": dict(zip(("lat_deg", "lon_deg", "alt_m"),
                                                           ORIGIN, strict=True))})  # fmt: skip
    # the scene's list with the true heights written in (its own has them as 0, unknown)
    llh = enu_to_geodetic(sc.gcp_site, *ORIGIN)
    rows = sc.gcp_file.read_text().splitlines()
    out = [rows[0]]
    for r in rows[1:]:
        f = r.split("\t")
        f[2] = f"{llh[int(f[6][3:]), 2]:.3f}"
        out.append("\t".join(f))
    gcp_file = tmp_path / "gcp_heights.txt"
    gcp_file.write_text("\n".join(out) + "\n")
    cfg = SfmConfig(gcp_file=str(gcp_file), gcp_inlier_threshold_m=0.1)
    warnings: list[str] = []
    align = georegister_site_model(site, rec, cfg, warnings)
    ba = align["gcp"]["bundle_adjustment"]
    assert ba["readmitted"] and len(ba["rounds"]) >= 2, ba
    assert ba["control_rms_after_m"]["vertical"] < 0.05
    assert max(_error_m(rec, true)) < 0.08
    assert not [w for w in warnings if "outlier" in w and any(n in w for n in ba["readmitted"])]
    # without the adjustment the similarity leaves the bow
    (tmp_path / "again").mkdir()
    _sc2, rec2, true2 = bowed_scene(tmp_path / "again")
    cfg2 = SfmConfig(gcp_file=str(gcp_file), gcp_inlier_threshold_m=0.1, gcp_bundle_adjust=False)
    align2 = georegister_site_model(site, rec2, cfg2, [])
    assert "bundle_adjustment" not in align2["gcp"]
    assert min(_error_m(rec2, true2)) > 0.2
