"""The ``mvs`` dense backend on a synthetic, exactly known scene (textured plane + 2 m box seen
by four nadir cameras at 15 m, rendered by virtr.survey; poses known, no SfM)."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from mvs_scene import (
    BOX_CENTRE_XY,
    BOX_HALF_M,
    HEIGHT_M,
    camera,
    make_site,
    poses,
    render,
    true_height,
)

from virtr.core.errors import ConfigError, DataError
from virtr.reconstruct.mvs import MvsConfig, read_sfm_model, run_mvs
from virtr.reconstruct.mvs_fusion import VoxelAccumulator, combine_depths, consistency_filter
from virtr.reconstruct.mvs_stereo import (
    View,
    camera_intrinsics,
    choose_pairs,
    load_view,
    pair_depth,
)

FAST = MvsConfig(image_scale=1.0, poisson_depth=7, mesh_voxel_m=0.2)


@pytest.fixture(scope="module")
def scene():
    return render(seed=0)


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    return make_site(tmp_path_factory.mktemp("mvs_site"))


@pytest.fixture(scope="module")
def views(site):
    rec, _ = read_sfm_model(site)
    ims = sorted(rec.images.values(), key=lambda im: im.name)
    xyz = {int(k): np.asarray(p.xyz) for k, p in rec.points3D.items()}
    return [load_view(rec, im, site / "images", FAST) for im in ims], xyz


def _shared(views, xyz, i, j):
    ids = np.intersect1d(views[i].point_ids, views[j].point_ids)
    return np.array([xyz[int(k)] for k in ids])


@pytest.mark.parametrize(("i", "j"), [(0, 1), (1, 0), (1, 3), (0, 2)])
def test_sgbm_depth_matches_the_rendered_truth(scene, views, i, j):
    """Horizontal, mirrored and vertical epipolar layouts all give depth within 0.4 %, over
    more than 68 % of the view: SGBM's unmatched left border is padded off (without the pad
    the valid shares were 0.63-0.78, now 0.71-0.86)."""
    _, depth_true = scene
    vs, xyz = views
    d, info = pair_depth(vs[i], vs[j], _shared(vs, xyz, i, j), FAST)
    ok = (d > 0) & (depth_true[i] > 0)
    rel = np.abs(d[ok] - depth_true[i][ok]) / depth_true[i][ok]
    assert info["valid"] > 0.68, info
    assert np.median(rel) < 0.004, (info, np.median(rel))
    assert np.percentile(rel, 90) < 0.012


def test_pairs_come_from_covisibility(views):
    vs, xyz = views
    choice = choose_pairs(vs, xyz, FAST)
    assert all(len(p) == FAST.pairs_per_view for p in choice.partners)
    assert 3 in choice.partners[1] or 0 in choice.partners[1]  # nearest views
    assert all(i not in nb for i, nb in enumerate(choice.neighbours))
    assert all(5.0 < a < 30.0 for a in choice.angle_deg.values())  # 3-6 m baseline at 15 m


def test_consistency_filter_removes_injected_outliers(scene):
    _, depth_true = scene
    cam = camera()
    K = cam.K - np.array([[0, 0, 0.5], [0, 0, 0.5], [0, 0, 0]])  # OpenCV pixel convention
    vs = []
    for T in poses():
        R = T[:3, :3].T
        vs.append(View("v", K, R, -R @ T[:3, 3], np.zeros((1, 1, 3), np.uint8), np.zeros((1, 1))))
    rng = np.random.default_rng(3)
    d1 = depth_true[1].astype(np.float32).copy()
    bad = (rng.random(d1.shape) < 0.05) & (d1 > 0)
    d1[bad] *= rng.choice([0.9, 1.1], bad.sum())
    others = [(depth_true[j].astype(np.float32), vs[j]) for j in (0, 2, 3)]
    X, idx, count, n_valid = consistency_filter(d1, vs[1], others, 0.01, 2)
    assert n_valid == int((d1 > 0).sum())
    kept_bad = bad.ravel()[idx].sum()
    assert kept_bad <= 0.005 * bad.sum(), kept_bad
    assert len(idx) > 0.6 * (~bad & (d1 > 0)).sum()  # most good pixels survive
    assert np.all(count >= 2)
    err = X[:, 2] - true_height(X[:, :2])
    assert np.median(np.abs(err)) < 0.01  # true depths stay on the surface (box edges aside)


def test_combine_depths_averages_agreeing_and_drops_conflicting():
    a = np.array([[10.0, 10.0, 0.0, 10.0]], np.float32)
    b = np.array([[10.02, 0.0, 12.0, 11.0]], np.float32)
    out = combine_depths([a, b], 0.01)
    assert np.allclose(out, [[10.01, 10.0, 12.0, 0.0]], atol=1e-5)


def test_voxel_merge_is_the_mean_and_independent_of_batching():
    rng = np.random.default_rng(0)
    pts = rng.uniform(0, 1, (5000, 3))
    rgb = rng.integers(0, 255, (5000, 3)).astype(np.uint8)
    results = []
    for batch in (100, 10**6):
        acc = VoxelAccumulator(0.25, batch_points=batch)
        for k in range(0, 5000, 700):
            acc.add(pts[k : k + 700], rgb[k : k + 700])
        results.append(acc.result())
    (p1, c1, _), (p2, c2, _) = results
    assert len(p1) == 64 and np.allclose(p1, p2, atol=1e-12) and np.array_equal(c1, c2)
    key = np.floor(pts / 0.25).astype(int)
    sel = np.all(key == key[0], axis=1)
    j = np.argmin(np.linalg.norm(p1 - pts[sel].mean(axis=0), axis=1))
    assert np.allclose(p1[j], pts[sel].mean(axis=0), atol=1e-12)


def test_run_mvs_writes_cloud_and_mesh(site):
    from virtr.reconstruct.products import load_recon

    r = run_mvs(site, FAST)
    f = r.figures
    assert f["views_used"] == 4 and f["pairs"] == 8
    assert f["points_raw"] >= f["points_filtered"] > f["points_fused"] > 20_000
    assert set(f["seconds"]) >= {"load", "pairs", "stereo", "fusion", "normals", "mesh", "write"}
    loaded = load_recon(site)
    assert loaded.meta["backend"] == "mvs" and loaded.meta["has_mesh"]
    p = loaded.recon.points_m
    err = np.abs(p[:, 2] - true_height(p[:, :2]))
    assert np.median(err) < 0.03 and np.percentile(err, 90) < 0.10, np.percentile(err, [50, 90])
    assert loaded.recon.normals is not None and np.median(loaded.recon.normals[:, 2]) > 0.95
    m = loaded.recon.mesh
    assert len(m.triangles) > 1000 and m.vertex_colors is not None
    assert np.median(np.abs(m.vertices_m[:, 2] - true_height(m.vertices_m[:, :2]))) < 0.05
    lo, hi = p[:, :2].min(axis=0), p[:, :2].max(axis=0)  # mesh cropped to the cloud
    assert np.all(m.vertices_m[:, :2] > lo - 0.5) and np.all(m.vertices_m[:, :2] < hi + 0.5)
    assert (site / "recon" / "orthophoto.png").is_file()
    assert (site / "recon" / "heightfield.npz").is_file()


def test_no_sfm_model_asks_to_run_sfm(tmp_path):
    (tmp_path / "images").mkdir()
    with pytest.raises(DataError, match="run SfM first"):
        run_mvs(tmp_path, FAST)


def test_a_model_with_one_image_is_refused(tmp_path, scene):
    from virtr.reconstruct.posed_model import write_posed_model

    _, depth = scene
    write_posed_model(tmp_path / "sfm", ["a.png"], poses()[:1], camera(), depth[:1])
    with pytest.raises(DataError, match=r"1 registered image.*needs >= 2"):
        run_mvs(tmp_path, FAST)


def test_missing_photo_is_a_data_error(tmp_path, scene):
    from virtr.reconstruct.posed_model import write_posed_model

    _, depth = scene
    write_posed_model(tmp_path / "sfm", ["a.png", "b.png"], poses()[:2], camera(), depth[:2])
    with pytest.raises(DataError, match="cannot read"):
        run_mvs(tmp_path, FAST)


def test_camera_models_and_config_checks():
    K, dist = camera_intrinsics("SIMPLE_RADIAL", np.array([500.0, 320.0, 240.0, -0.05]))
    assert np.allclose(K, [[500, 0, 319.5], [0, 500, 239.5], [0, 0, 1]])
    assert np.allclose(dist, [-0.05, 0, 0, 0])
    with pytest.raises(DataError, match="camera model"):
        camera_intrinsics("OPENCV_FISHEYE", np.zeros(8))
    with pytest.raises(ConfigError, match="sgbm_block_size"):
        MvsConfig(sgbm_block_size=4)
    with pytest.raises(ConfigError, match="image_scale"):
        MvsConfig(image_scale=2.0)
    with pytest.raises(ConfigError, match="depth_stretch"):
        MvsConfig(depth_stretch=1.0)
    with pytest.raises(ConfigError, match="max_baseline_tilt_deg"):
        MvsConfig(max_baseline_tilt_deg=90.0)
    assert Path(__file__).is_file()


def test_the_search_reaches_what_stands_on_the_ground(scene, views):
    """A pair whose shared sparse points all lie on the ground still finds the 2 m box's top:
    the depth range is widened by ``depth_stretch`` (the box top is 13 % nearer than the
    ground, 14 px more disparity on this 6 m baseline), not by a few pixels; with no stretch
    it is cut off."""
    _, depth_true = scene
    vs, xyz = views
    shared = _shared(vs, xyz, 0, 2)
    ground = shared[shared[:, 2] < 0.5]
    assert len(ground) >= 20
    top = (depth_true[0] > 0) & (depth_true[0] < HEIGHT_M - 1.0)
    assert top.sum() > 500

    def right(d: np.ndarray) -> float:
        """Share of the box top with a depth within 1 % of the truth."""
        ok = top & (d > 0)
        ok[ok] = np.abs(d[ok] - depth_true[0][ok]) < 0.01 * depth_true[0][ok]
        return ok.sum() / top.sum()

    d, info = pair_depth(vs[0], vs[2], ground, FAST)
    assert right(d) > 0.6, info
    d0, info0 = pair_depth(vs[0], vs[2], ground, dataclasses.replace(FAST, depth_stretch=0.0))
    assert right(d0) < 0.2, info0


def _forward_view(name: str, x_m: float, z_m: float, pitch_deg: float = 25.0):
    """A view of the test scene looking along +x, pitched down, and its rendered z-depth."""
    from mvs_scene import scene_mesh

    from virtr.reconstruct.mvs_stereo import normalise_texture
    from virtr.survey import RenderConfig, SurveyRenderer

    cam = camera()
    c, s = np.cos(np.radians(pitch_deg)), np.sin(np.radians(pitch_deg))
    R_site_cam = np.column_stack([[0.0, -1.0, 0.0], [-s, 0.0, -c], [c, 0.0, -s]])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R_site_cam, (x_m, 0.0, z_m)
    img, t_hit = SurveyRenderer(scene_mesh(0), RenderConfig(ambient=1.0)).render(
        cam, T, return_depth=True
    )
    depth = np.where(np.isfinite(t_hit), t_hit * cam.ray_directions()[..., 2], 0.0)
    K = np.array([[cam.fx, 0, cam.cx - 0.5], [0, cam.fy, cam.cy - 0.5], [0, 0, 1.0]])  # OpenCV
    R = R_site_cam.T
    view = View(name, K, R, -R @ T[:3, 3], img, normalise_texture(img, 6.0))
    return view, depth


def test_a_forward_pass_pair_rectifies_along_its_vertical_baseline():
    """A forward-looking pass flown at 5 m and 10 m: the pair one above the other (a baseline
    25 deg out of the image plane, along the image's vertical) rectifies onto a plane
    parallel to it and finds the box's face 12 m ahead (a wall: what a forward view is flown
    for) to about 1 %; the next photo of the same pass (a step along the view, forward
    motion) is refused. (The ground, seen at a grazing angle, slants so fast along these
    epipolar lines that SGBM's square blocks mostly fail on it; the consistency filter and
    the nadir views are there for the ground.)"""
    from virtr.reconstruct.mvs_fusion import backproject

    v5, depth5 = _forward_view("low", -12.0, 5.0)
    v10, _ = _forward_view("high", -12.0, 10.0)
    ahead, _ = _forward_view("ahead", -7.0, 5.0)
    rng = np.random.default_rng(0)
    ground = np.c_[rng.uniform(-5, 15, (400, 2)) * [1, 0.5], np.zeros(400)]
    ground[:, 2] = true_height(ground[:, :2])
    X, idx, _ = backproject(depth5.astype(np.float32), v5.K, v5.R_cam_site, v5.t_cam_site)
    west_face = BOX_CENTRE_XY[0] - BOX_HALF_M
    on_face = (np.abs(X[:, 0] - west_face) < 0.15) & (X[:, 2] > 0.2) & (X[:, 2] < 1.8)
    face = np.zeros(depth5.size, bool)
    face[idx[on_face & (np.abs(X[:, 1]) < BOX_HALF_M - 0.1)]] = True
    face = face.reshape(depth5.shape)
    assert face.sum() > 1000
    d, info = pair_depth(v5, v10, ground, FAST)
    assert info["tilt_deg"] == pytest.approx(25.0, abs=0.1)
    found = face & (d > 0)
    assert found.sum() / face.sum() > 0.6, info
    rel = (d[found] - depth5[found]) / depth5[found]
    assert abs(np.median(rel)) < 0.01 and np.median(np.abs(rel)) < 0.02, np.percentile(
        rel, [10, 50, 90]
    )
    d_fwd, info_fwd = pair_depth(v5, ahead, ground, FAST)
    assert info_fwd["reason"] == "forward motion" and not np.any(d_fwd > 0)


@pytest.mark.parametrize("seed", range(6))
def test_rectify_puts_every_point_on_one_row_with_a_positive_disparity(seed):
    """For two random views looking down (any roll, any baseline direction that is not along
    the view), a point in front of both lands on the same row of the two rectified images,
    with disparity ``x_ref - x_partner = shift / Z`` > 0."""
    from scipy.spatial.transform import Rotation

    from virtr.reconstruct.mvs_stereo import rectify

    rng = np.random.default_rng(seed)
    cam = camera()
    K = np.array([[cam.fx, 0, cam.cx - 0.5], [0, cam.fy, cam.cy - 0.5], [0, 0, 1.0]])
    img = np.zeros((cam.height_px, cam.width_px, 3), np.uint8)

    def view(name: str, centre: np.ndarray) -> View:
        tilt = Rotation.from_rotvec(np.r_[rng.normal(0, 0.2, 2), 0.0])
        roll = Rotation.from_euler("z", rng.uniform(-np.pi, np.pi))
        R_cam_site = (tilt * roll).as_matrix().T @ np.diag([1.0, -1.0, -1.0])
        return View(name, K, R_cam_site, -R_cam_site @ centre, img, img[..., 0])

    vi = view("i", np.r_[0.0, 0.0, 15.0])
    vj = view("j", np.r_[rng.uniform(-6, 6, 2), 15.0 + rng.uniform(-2, 2)])
    r = rectify(vi, vj)
    X = np.c_[rng.uniform(-5, 5, (50, 2)), rng.uniform(0, 3, 50)]
    qi = (r.R_rect_site @ (X - vi.centre_m).T).T
    qj = (r.R_rect_site @ (X - vj.centre_m).T).T
    pi, pj = (r.K @ (qi / qi[:, 2:3]).T).T, (r.K @ (qj / qj[:, 2:3]).T).T
    np.testing.assert_allclose(qi[:, 2], qj[:, 2], atol=1e-9)
    np.testing.assert_allclose(pi[:, 1], pj[:, 1], atol=1e-6)
    np.testing.assert_allclose(pi[:, 0] - pj[:, 0], r.shift / qi[:, 2], rtol=1e-9)
    assert r.shift > 0 and np.all(qi[:, 2] > 0)
    # the reference view's own pixels fall inside the rectified image
    corners = np.array([[0, 0, 1], [cam.width_px - 1, cam.height_px - 1, 1]], float)
    rays = (r.rotation_from(vi) @ np.linalg.inv(K) @ corners.T).T
    px = (r.K @ (rays / rays[:, 2:3]).T).T
    assert np.all(px[:, :2] > -1) and np.all(px[:, :2] < np.array(r.size) + 1)


def test_the_cli_passes_the_depth_stretch_and_shares_the_default(capsys):
    """``virtr reconstruct --mvs-depth-stretch`` defaults to MvsConfig's value and refuses a
    stretch of 1 or more with the allowed range."""
    from virtr.cli.main import build_parser, main

    parser = build_parser()
    args = parser.parse_args(["reconstruct", "--site", "s", "--backend", "mvs"])
    assert args.mvs_depth_stretch == MvsConfig().depth_stretch
    args = parser.parse_args(
        ["reconstruct", "--site", "s", "--backend", "mvs", "--mvs-depth-stretch", "0"]
    )
    assert args.mvs_depth_stretch == 0.0
    rc = main(["reconstruct", "--site", "s", "--backend", "mvs", "--mvs-depth-stretch", "1"])
    assert rc != 0
    assert (
        "--mvs-depth-stretch: '1' is outside the allowed range 0 <= x < 1"
        in capsys.readouterr().err
    )
