"""The import backend: nerfstudio, ODM, CRS and site-frame inputs -> SITE/recon in site ENU."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from plyfile import PlyData, PlyElement
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "io"))
from test_pointcloud import write_textured_obj  # noqa: E402

from virtr.core.errors import DataError, InputError  # noqa: E402
from virtr.io.atomic import write_json  # noqa: E402
from virtr.io.pointcloud import write_las, write_pcd  # noqa: E402
from virtr.reconstruct import products  # noqa: E402
from virtr.reconstruct.import_backend import (  # noqa: E402
    ImportConfig,
    ImportSource,
    import_reconstruction,
)
from virtr.reconstruct.products import load_recon  # noqa: E402

ORIGIN = (43.7835, -79.4664, 150.0)  # near Toronto, UTM zone 17N
FAST = ImportConfig(dsm_resolution_m=1.0, evaluate_accuracy=False)


def make_site(tmp: Path, sfm: bool = False) -> Path:
    site = tmp / "site"
    write_json(
        site / "site.json",
        {"geo_origin": dict(zip(("lat_deg", "lon_deg", "alt_m"), ORIGIN, strict=True))},
    )
    if sfm:
        write_json(site / "sfm" / "T_site_sfm.json", {"T_site_sfm": np.eye(4)})
    return site


def terrain(n=1500, seed=0):
    """(n, 3) site-ENU points on a 60 x 60 m bumpy patch."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-30, 30, (n, 2))
    return np.c_[xy, 2.0 * np.sin(xy[:, 0] / 7.0) + 0.05 * xy[:, 1]]


def grid_mesh(k=6, size=40.0):
    g = np.linspace(-size / 2, size / 2, k)
    X, Y = np.meshgrid(g, g)
    v = np.c_[X.ravel(), Y.ravel(), 0.1 * X.ravel()]
    f = []
    for r in range(k - 1):
        for c in range(k - 1):
            i = r * k + c
            f += [[i, i + 1, i + k], [i + 1, i + k + 1, i + k]]
    return v, np.array(f)


def write_ply(path, points, faces=None, colors=None):
    """PLY with double coordinates (so the test measures the transform, not float32)."""
    desc = [("x", "f8"), ("y", "f8"), ("z", "f8")]
    if colors is not None:
        desc += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    v = np.empty(len(points), desc)
    v["x"], v["y"], v["z"] = np.asarray(points).T
    if colors is not None:
        v["red"], v["green"], v["blue"] = np.asarray(colors).T
    els = [PlyElement.describe(v, "vertex")]
    if faces is not None:
        f = np.empty(len(faces), [("vertex_indices", "i4", (3,))])
        f["vertex_indices"] = faces
        els.append(PlyElement.describe(f, "face"))
    PlyData(els).write(str(path))


def ns_export(folder: Path, seed=0):
    """A nerfstudio-like export: (s, R, t) and dataparser_transforms.json; returns a function
    p_colmap -> p_ns."""
    R = Rotation.random(random_state=seed).as_matrix()
    t, s = np.array([-3.0, 12.0, 0.7]), 0.021
    run = folder / "outputs" / "site" / "nerfacto" / "2025-01-01_000000"
    write_json(run / "dataparser_transforms.json", {"transform": np.c_[R, t].tolist(), "scale": s})
    return lambda p: s * (p @ R.T + t), run


@pytest.mark.parametrize("world_frame", [False, True, None])
def test_nerfstudio_cloud_and_mesh_recovered_in_site_frame(tmp_path, world_frame):
    site = make_site(tmp_path, sfm=True)  # COLMAP frame = site frame
    to_ns, run = ns_export(tmp_path)
    pts = terrain()
    v, f = grid_mesh()
    exported_world = world_frame is not False  # None: exported in the world frame, detected
    write_ply(tmp_path / "cloud.ply", pts if exported_world else to_ns(pts))
    write_ply(tmp_path / "mesh.ply", to_ns(v), f)
    src = ImportSource(nerfstudio=tmp_path / "outputs", ns_cloud_world_frame=world_frame)
    r = import_reconstruction(site, tmp_path / "cloud.ply", tmp_path / "mesh.ply", src, FAST)
    np.testing.assert_allclose(r.recon.points_m, pts, atol=1e-6, rtol=0)
    np.testing.assert_allclose(r.recon.mesh.vertices_m, v, atol=1e-6, rtol=0)
    np.testing.assert_array_equal(r.recon.mesh.triangles, f)
    back = load_recon(site)  # stored float32: ~10 um at 60 m
    np.testing.assert_allclose(back.recon.points_m, pts, atol=1e-4)
    assert back.meta["backend"] == "import"


def test_nerfstudio_scaled_cloud_is_autodetected_and_sim3_file_is_applied(tmp_path):
    site = make_site(tmp_path)  # no SITE/sfm: the similarity must be given
    to_ns, run = ns_export(tmp_path, seed=1)
    S = np.eye(4)
    S[:3, :3] = 1.7 * Rotation.from_euler("z", 30, degrees=True).as_matrix()
    S[:3, 3] = [5.0, -2.0, 1.0]
    pts = terrain(seed=2)
    colmap = (pts - S[:3, 3]) @ np.linalg.inv(S[:3, :3]).T
    write_ply(tmp_path / "c.ply", to_ns(colmap))
    with pytest.raises(InputError, match="colmap_to_site"):
        import_reconstruction(site, tmp_path / "c.ply", source=ImportSource(nerfstudio=run))
    write_json(tmp_path / "sim3.json", {"T_site_colmap": S})
    src = ImportSource(
        nerfstudio=run / "dataparser_transforms.json", colmap_to_site=tmp_path / "sim3.json"
    )
    r = import_reconstruction(site, tmp_path / "c.ply", source=src, config=FAST)
    np.testing.assert_allclose(r.recon.points_m, pts, atol=1e-6, rtol=0)
    assert "inverse" in r.provenance["frames"]["cloud"]["description"]


def utm_to_enu_expected(e, n, u, zone=17):
    """Independent analytic expectation: one PROJ pipeline UTM -> ECEF -> topocentric ENU."""
    from pyproj import Transformer

    lat0, lon0, h0 = ORIGIN
    pipe = (
        f"+proj=pipeline +step +inv +proj=utm +zone={zone} +ellps=WGS84 "
        "+step +proj=cart +ellps=WGS84 "
        f"+step +proj=topocentric +ellps=WGS84 +lat_0={lat0} +lon_0={lon0} +h_0={h0}"
    )
    x, y, z = Transformer.from_pipeline(pipe).transform(e, n, u)
    return np.c_[x, y, z]


def origin_utm():
    from pyproj import Transformer

    e0, n0 = Transformer.from_crs("EPSG:4326", "EPSG:32617", always_xy=True).transform(
        ORIGIN[1], ORIGIN[0]
    )
    return np.array([e0, n0, ORIGIN[2]])


@pytest.mark.parametrize("suffix", [".las", ".laz"])
def test_las_in_utm_lands_in_site_enu_within_1cm(tmp_path, suffix):
    site = make_site(tmp_path)
    rng = np.random.default_rng(3)
    utm = origin_utm() + rng.uniform([-80, -80, -5], [80, 80, 15], (800, 3))
    col = rng.integers(0, 256, (800, 3), dtype=np.uint8)
    write_las(tmp_path / f"c{suffix}", utm, col, crs="EPSG:32617")
    r = import_reconstruction(site, tmp_path / f"c{suffix}", config=FAST)  # CRS from header
    expected = utm_to_enu_expected(*utm.T)
    err = np.abs(r.recon.points_m - expected).max()
    assert err < 0.01
    assert err < 2e-3  # in practice: the 1 mm LAS quantisation only
    np.testing.assert_array_equal(r.recon.colors, col)


def test_crs_and_offset_given_for_a_plain_pcd_and_missing_crs_error_names_the_option(tmp_path):
    site = make_site(tmp_path)
    off = np.array([630_000.0, 4_848_000.0, 0.0])
    utm = origin_utm() + np.random.default_rng(4).uniform(-50, 50, (600, 3))
    write_pcd(tmp_path / "c.pcd", utm - off)
    with pytest.raises(InputError, match=r"--crs EPSG:<code>.*--frame site"):
        import_reconstruction(site, tmp_path / "c.pcd", config=FAST)
    src = ImportSource(crs="EPSG:32617", offset_m=tuple(off))
    r = import_reconstruction(site, tmp_path / "c.pcd", source=src, config=FAST)
    np.testing.assert_allclose(r.recon.points_m, utm_to_enu_expected(*utm.T), atol=1e-6)


def test_odm_project_laz_and_textured_obj(tmp_path):
    site = make_site(tmp_path)
    proj = tmp_path / "odm"
    (proj / "odm_georeferencing").mkdir(parents=True)
    (proj / "odm_texturing").mkdir()
    off = np.array([630_000.0, 4_848_000.0])
    (proj / "odm_georeferencing" / "coords.txt").write_text(
        f"WGS84 UTM 17N\n{off[0]:.0f} {off[1]:.0f}\n"
    )
    utm_v = origin_utm() + np.array([[0.0, 0, 0], [30, 0, 1], [0, 30, 2], [30, 30, 3.5]])
    expected_colors = write_textured_obj(
        proj / "odm_texturing", utm_v - [*off, 0.0], name="odm_textured_model_geo"
    )
    utm_c = origin_utm() + np.random.default_rng(5).uniform([0, 0, 0], [30, 30, 4], (400, 3))
    write_las(proj / "odm_georeferencing" / "odm_georeferenced_model.laz", utm_c, crs="EPSG:32617")
    r = import_reconstruction(site, source=ImportSource(odm=proj), config=FAST)
    m = r.recon.mesh
    exp_v = utm_to_enu_expected(*utm_v.T)
    for i, p in enumerate(exp_v):  # vertices may be reordered/duplicated by the OBJ loader
        j = np.flatnonzero(np.linalg.norm(m.vertices_m - p, axis=1) < 1e-6)
        assert len(j) >= 1, f"vertex {i} not found within 1e-6 m"
        assert (m.vertex_colors[j] == expected_colors[i]).all()
    err = np.abs(r.recon.points_m - utm_to_enu_expected(*utm_c.T)).max()
    assert err < 2e-3
    assert r.provenance["frames"]["mesh"]["textured"] is True


def test_mesh_only_samples_cloud_voxel_downsample_and_normals(tmp_path):
    site = make_site(tmp_path)
    v, f = grid_mesh(k=5, size=20.0)
    write_ply(tmp_path / "m.ply", v, f, colors=np.full((len(v), 3), 90, np.uint8))
    cfg = ImportConfig(mesh_sample_spacing_m=0.25, dsm_resolution_m=1.0, evaluate_accuracy=False)
    r1 = import_reconstruction(
        site, mesh=tmp_path / "m.ply", source=ImportSource(frame="site"), config=cfg
    )
    r2 = import_reconstruction(
        site, mesh=tmp_path / "m.ply", source=ImportSource(frame="site"), config=cfg
    )
    np.testing.assert_array_equal(r1.recon.points_m, r2.recon.points_m)  # seeded
    area = 20.0 * 20.0 * np.sqrt(1 + 0.1**2)
    assert len(r1.recon.points_m) == int(area / 0.25**2)
    assert (r1.recon.colors == 90).all()
    n_true = np.array([-0.1, 0.0, 1.0]) / np.sqrt(1.01)
    np.testing.assert_allclose(
        r1.recon.normals, np.tile(n_true, (len(r1.recon.normals), 1)), atol=1e-6
    )
    # a dense cloud without normals: voxel-downsampled, normals estimated (unit, +z)
    pts = terrain(n=20000, seed=6)
    write_pcd(tmp_path / "d.pcd", pts)
    cfg = ImportConfig(voxel_size_m=1.0, dsm_resolution_m=1.0, evaluate_accuracy=False)
    r = import_reconstruction(
        site, tmp_path / "d.pcd", source=ImportSource(frame="site"), config=cfg
    )
    keys = np.floor((pts - pts.min(axis=0)) / 1.0)
    uniq, inv = np.unique(keys, axis=0, return_inverse=True)
    assert len(r.recon.points_m) == len(uniq)
    np.testing.assert_allclose(r.recon.points_m[0], pts[inv.ravel() == 0].mean(axis=0), atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(r.recon.normals, axis=1), 1.0, atol=1e-5)
    assert (r.recon.normals[:, 2] >= 0).all()  # oriented up
    x = r.recon.points_m[:, 0]
    n_true = np.c_[-2.0 / 7.0 * np.cos(x / 7.0), np.full_like(x, -0.05), np.ones_like(x)]
    n_true /= np.linalg.norm(n_true, axis=1, keepdims=True)
    angle_deg = np.degrees(np.arccos(np.clip(np.sum(n_true * r.recon.normals, axis=1), -1, 1)))
    assert np.median(angle_deg) < 5.0


def test_failure_leaves_previous_recon_intact(tmp_path, monkeypatch):
    site = make_site(tmp_path)
    write_pcd(tmp_path / "good.pcd", terrain(seed=7))
    src = ImportSource(frame="site")
    import_reconstruction(site, tmp_path / "good.pcd", source=src, config=FAST)
    before = load_recon(site)
    # 1. a corrupt input: DataError naming the file, nothing written
    (tmp_path / "bad.obj").write_text("garbage\n")
    with pytest.raises(DataError, match=r"bad\.obj"):
        import_reconstruction(site, tmp_path / "good.pcd", tmp_path / "bad.obj", src, FAST)
    # 2. a crash in the middle of writing SITE/recon
    v, f = grid_mesh()
    write_ply(tmp_path / "m.ply", v, f)

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(products, "write_mesh_ply", boom)
    with pytest.raises(OSError, match="disk full"):
        import_reconstruction(site, tmp_path / "good.pcd", tmp_path / "m.ply", src, FAST)
    after = load_recon(site)
    np.testing.assert_array_equal(after.recon.points_m, before.recon.points_m)
    assert after.meta == before.meta
    assert sorted(p.name for p in site.iterdir()) == ["recon", "site.json"]  # no temporaries


def test_truth_without_accuracy_support_is_a_warning_not_a_failure(tmp_path):
    site = make_site(tmp_path)
    (site / "truth").mkdir()  # empty: load_world (or the missing accuracy module) must not fail
    write_pcd(tmp_path / "c.pcd", terrain(seed=8))
    r = import_reconstruction(
        site,
        tmp_path / "c.pcd",
        source=ImportSource(frame="site"),
        config=ImportConfig(dsm_resolution_m=1.0),
    )
    assert any(w.startswith("accuracy not computed") for w in r.warnings)
    assert json.loads((site / "recon" / "recon.json").read_text())["figures"] == {}


def test_normals_turn_with_the_grid_convergence(tmp_path):
    site = make_site(tmp_path)
    utm = origin_utm() + np.random.default_rng(9).uniform(-20, 20, (300, 3))
    v = np.empty(len(utm), [(k, "f8") for k in "xyz"] + [(k, "f4") for k in ("nx", "ny", "nz")])
    v["x"], v["y"], v["z"] = utm.T
    v["nx"], v["ny"], v["nz"] = 1.0, 0.0, 0.0  # grid east
    PlyData([PlyElement.describe(v, "vertex")]).write(str(tmp_path / "n.ply"))
    r = import_reconstruction(
        site, tmp_path / "n.ply", source=ImportSource(crs="EPSG:32617"), config=FAST
    )
    c = utm.mean(axis=0)
    d = np.diff(utm_to_enu_expected(*np.array([c - [0.5, 0, 0], c + [0.5, 0, 0]]).T), axis=0)[0]
    expected = d / np.linalg.norm(d)  # grid east seen in ENU: turned by ~1.06 deg
    assert np.degrees(np.arctan2(-expected[1], expected[0])) == pytest.approx(1.06, abs=0.02)
    np.testing.assert_allclose(r.recon.normals, np.tile(expected, (len(utm), 1)), atol=1e-6)
