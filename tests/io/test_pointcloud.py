"""Point cloud readers/writers (PLY, PCD, LAS/LAZ) and mesh readers (OBJ+texture, GLB, PLY)."""

from pathlib import Path

import numpy as np
import pytest
from plyfile import PlyData, PlyElement

from virtr.core.errors import DataError
from virtr.io.meshfile import read_mesh, sample_texture
from virtr.io.pointcloud import read_cloud, write_las, write_pcd

BALM = Path("/work/shared/data/lidar/balm_realworld/full30.pcd")


def _cloud(n=500, seed=0):
    rng = np.random.default_rng(seed)
    p = rng.uniform(-50, 50, (n, 3)) + [630_000.123456789, 4_833_000.987654321, 150.0]
    nrm = rng.normal(size=(n, 3)).astype(np.float32)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    col = rng.integers(0, 256, (n, 3), dtype=np.uint8)
    return p, nrm, col


@pytest.mark.parametrize("binary", [True, False])
def test_pcd_round_trip_is_exact(tmp_path, binary):
    p, n, c = _cloud()
    write_pcd(tmp_path / "c.pcd", p, n, c, binary=binary)
    got = read_cloud(tmp_path / "c.pcd")
    np.testing.assert_array_equal(got.points, p)  # float64 on disk: bit exact
    np.testing.assert_array_equal(got.normals, n)
    np.testing.assert_array_equal(got.colors, c)
    assert got.crs_wkt is None


def test_pcd_binary_compressed_via_open3d(tmp_path):
    import open3d as o3d

    p, _, c = _cloud(seed=1)
    p = p - p.mean(axis=0)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p))
    pcd.colors = o3d.utility.Vector3dVector(c / 255.0)
    o3d.io.write_point_cloud(str(tmp_path / "z.pcd"), pcd, compressed=True)
    assert b"binary_compressed" in (tmp_path / "z.pcd").read_bytes()[:400]
    got = read_cloud(tmp_path / "z.pcd")
    np.testing.assert_allclose(got.points, p, atol=1e-5)
    np.testing.assert_array_equal(got.colors, c)


@pytest.mark.skipif(not BALM.is_file(), reason="shared BALM scans not found")
def test_real_pcd_matches_open3d():
    import open3d as o3d

    got = read_cloud(BALM)
    ref = o3d.io.read_point_cloud(str(BALM))
    np.testing.assert_array_equal(got.points, np.asarray(ref.points))
    assert got.normals is not None and got.normals.shape == got.points.shape


def test_ply_cloud_double_coords_float_colours_and_splat_dc(tmp_path):
    p, n, c = _cloud(seed=2)
    v = np.empty(
        len(p),
        [
            ("x", "f8"),
            ("y", "f8"),
            ("z", "f8"),
            ("nx", "f4"),
            ("ny", "f4"),
            ("nz", "f4"),
            ("r", "f4"),
            ("g", "f4"),
            ("b", "f4"),
        ],
    )
    v["x"], v["y"], v["z"] = p.T
    v["nx"], v["ny"], v["nz"] = n.T
    v["r"], v["g"], v["b"] = (c / 255.0).T
    PlyData([PlyElement.describe(v, "vertex")]).write(str(tmp_path / "a.ply"))
    got = read_cloud(tmp_path / "a.ply")
    np.testing.assert_array_equal(got.points, p)
    np.testing.assert_array_equal(got.colors, c)
    # Gaussian-splat PLY: colour from the SH DC term, 0.5 + C0 * f_dc
    s = np.zeros(
        2,
        [
            ("x", "f4"),
            ("y", "f4"),
            ("z", "f4"),
            ("f_dc_0", "f4"),
            ("f_dc_1", "f4"),
            ("f_dc_2", "f4"),
        ],
    )
    s["f_dc_0"] = [0.0, 1.7724539]  # 0.5 + 0.2820948 * 1.7724539 = 1.0
    PlyData([PlyElement.describe(s, "vertex")]).write(str(tmp_path / "s.ply"))
    assert read_cloud(tmp_path / "s.ply").colors.tolist() == [[128, 128, 128], [255, 128, 128]]


@pytest.mark.parametrize("suffix", [".las", ".laz"])
def test_las_laz_round_trip_with_crs(tmp_path, suffix):
    import pyproj

    p, _, c = _cloud(seed=3)
    write_las(tmp_path / f"c{suffix}", p, c, crs="EPSG:32617")
    got = read_cloud(tmp_path / f"c{suffix}")
    np.testing.assert_allclose(got.points, p, atol=0.5e-3 + 1e-9)  # 1 mm quantisation
    np.testing.assert_array_equal(got.colors, c)
    assert pyproj.CRS.from_wkt(got.crs_wkt).to_epsg() == 32617


def test_corrupt_and_missing_files_raise_data_error_naming_the_file(tmp_path):
    p, n, c = _cloud(seed=4)
    write_pcd(tmp_path / "t.pcd", p, n, c)
    raw = (tmp_path / "t.pcd").read_bytes()
    (tmp_path / "t.pcd").write_bytes(raw[: len(raw) // 2])
    write_las(tmp_path / "t.laz", p, c, crs="EPSG:32617")
    raw = (tmp_path / "t.laz").read_bytes()
    (tmp_path / "t.laz").write_bytes(raw[:400] + b"\x00" * 50)
    (tmp_path / "t.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 9\n")
    for name in ("t.pcd", "t.laz", "t.ply", "missing.pcd"):
        with pytest.raises(DataError, match=name.replace(".", r"\.")):
            read_cloud(tmp_path / name)
    (tmp_path / "x.xyz").write_text("1 2 3\n")
    with pytest.raises(DataError, match="unknown point cloud format"):
        read_cloud(tmp_path / "x.xyz")


# -- meshes ---------------------------------------------------------------------------------

TEX = np.array([[[255, 0, 0], [0, 255, 0]], [[0, 0, 255], [255, 255, 0]]], np.uint8)  # 2x2


def test_sample_texture_at_texel_centres_and_between():
    # texel (col i, row j) is centred at u = (i + .5) / W, v = 1 - (j + .5) / H
    uv = np.array([[0.25, 0.75], [0.75, 0.75], [0.25, 0.25], [0.75, 0.25], [0.5, 0.75]])
    got = sample_texture(TEX, uv)
    np.testing.assert_allclose(got[:4], TEX.reshape(4, 3), atol=1e-9)
    np.testing.assert_allclose(got[4], [127.5, 127.5, 0.0], atol=1e-9)  # halfway red-green
    np.testing.assert_array_equal(
        sample_texture(TEX, uv[:4] + 1.0, bilinear=False), TEX.reshape(4, 3)
    )


def write_textured_obj(folder: Path, vertices: np.ndarray, name="m") -> np.ndarray:
    """Two triangles, each vertex at a texel centre of the 2x2 TEX; returns expected colours."""
    from PIL import Image

    Image.fromarray(TEX).save(folder / f"{name}_tex.png")
    (folder / f"{name}.mtl").write_text(f"newmtl mat0\nKd 1 1 1\nmap_Kd {name}_tex.png\n")
    uv = [(0.25, 0.75), (0.75, 0.75), (0.25, 0.25), (0.75, 0.25)]
    lines = [f"mtllib {name}.mtl"]
    lines += [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in vertices]
    lines += [f"vt {u} {v}" for u, v in uv]
    lines += ["usemtl mat0", "f 1/1 2/2 3/3", "f 2/2 4/4 3/3"]
    (folder / f"{name}.obj").write_text("\n".join(lines) + "\n")
    return TEX.reshape(4, 3)


def test_obj_with_mtl_texture_gives_texel_colours_per_vertex(tmp_path):
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.5]]) + 0.123456789
    expected = write_textured_obj(tmp_path, v)
    m = read_mesh(tmp_path / "m.obj")
    assert m.textured
    # the loader may reorder vertices: match each vertex by position
    for i, p in enumerate(v):
        j = np.flatnonzero(np.all(np.abs(m.vertices - p) < 1e-12, axis=1))
        assert len(j) >= 1
        assert (m.vertex_colors[j] == expected[i]).all()
    assert len(m.triangles) == 2


def test_glb_is_turned_z_up(tmp_path):
    import trimesh

    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 2, 3]])
    tm = trimesh.Trimesh(v, [[0, 1, 2]], vertex_colors=[[10, 20, 30, 255]] * 3, process=False)
    tm.export(str(tmp_path / "m.glb"))
    zup = read_mesh(tmp_path / "m.glb")
    np.testing.assert_allclose(zup.vertices, v[:, [0, 2, 1]] * [1, -1, 1], atol=1e-6)
    raw = read_mesh(tmp_path / "m.glb", gltf_y_up=False)
    np.testing.assert_allclose(raw.vertices, v, atol=1e-6)
    assert raw.vertex_colors.tolist() == [[10, 20, 30]] * 3


def test_ply_mesh_quads_are_triangulated_and_corrupt_mesh_is_data_error(tmp_path):
    v = np.zeros(
        4, [("x", "f8"), ("y", "f8"), ("z", "f8"), ("red", "u1"), ("green", "u1"), ("blue", "u1")]
    )
    v["x"], v["y"] = [0, 1, 1, 0], [0, 0, 1, 1]
    v["red"] = 200
    f = np.empty(1, [("vertex_indices", "i4", (4,))])
    f["vertex_indices"] = [[0, 1, 2, 3]]
    PlyData([PlyElement.describe(v, "vertex"), PlyElement.describe(f, "face")]).write(
        str(tmp_path / "q.ply")
    )
    m = read_mesh(tmp_path / "q.ply")
    assert m.triangles.tolist() == [[0, 1, 2], [0, 2, 3]]
    assert m.vertex_colors[:, 0].tolist() == [200] * 4
    (tmp_path / "bad.glb").write_bytes(b"glTF\x02\x00\x00\x00garbage")
    (tmp_path / "bad.obj").write_text("this is not an obj\n")
    for name in ("bad.glb", "bad.obj"):
        with pytest.raises(DataError, match=name.replace(".", r"\.")):
            read_mesh(tmp_path / name)
