"""The nerfstudio backend: frame mapping (pure numpy), commands, missing-tool errors, and a slow
end-to-end CPU run that skips when nerfstudio is not installed."""

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from virtr.core.errors import ConfigError, DataError
from virtr.reconstruct.nerfstudio_backend import (
    CPU_SMOKE,
    NerfstudioConfig,
    NerfstudioNotFoundError,
    colmap_to_ns,
    crop_box,
    export_commands,
    find_nerfstudio,
    map_export_to_site,
    ns_to_colmap,
    read_dataparser_transforms,
    run_nerfstudio_backend,
    train_command,
)


def _rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def _dataparser_json(tmp_path: Path, seed: int = 0) -> tuple[Path, np.ndarray, np.ndarray, float]:
    """A dataparser_transforms.json like nerfstudio writes: auto-orient rotation composed with
    the colmap->nerfstudio axis swap (applied_transform), a centring shift and a scale."""
    rng = np.random.default_rng(seed)
    applied = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])
    R = _rotation(rng) @ applied
    t = rng.normal(scale=30.0, size=3)
    s = 0.0137
    path = tmp_path / "dataparser_transforms.json"
    path.write_text(json.dumps({"transform": np.c_[R, t].tolist(), "scale": s}))
    return path, R, t, s


def test_inverse_recovers_points_and_mesh_vertices(tmp_path):
    path, R, t, s = _dataparser_json(tmp_path)
    T, scale = read_dataparser_transforms(path)
    rng = np.random.default_rng(1)
    p_site = rng.uniform(-70, 70, size=(500, 3))
    v_site = rng.uniform(-70, 70, size=(200, 3))
    p_ns = scale * (p_site @ R.T + t)  # DESIGN.md: p_ns = s (R p_colmap + t)
    np.testing.assert_allclose(colmap_to_ns(p_site, T, scale), p_ns, atol=1e-12)
    n_site = rng.normal(size=(500, 3))
    n_site /= np.linalg.norm(n_site, axis=1, keepdims=True)
    pts, nrm, verts = map_export_to_site(p_ns, n_site @ R.T, scale * (v_site @ R.T + t), T, scale)
    np.testing.assert_allclose(pts, p_site, atol=1e-9, rtol=0)
    np.testing.assert_allclose(verts, v_site, atol=1e-9, rtol=0)
    np.testing.assert_allclose(nrm, n_site, atol=1e-6)  # float32 normals


def test_save_world_frame_maps_only_the_mesh(tmp_path):
    path, R, t, s = _dataparser_json(tmp_path, seed=3)
    T, scale = read_dataparser_transforms(path)
    rng = np.random.default_rng(2)
    p_site = rng.uniform(-50, 50, size=(100, 3))
    v_site = rng.uniform(-50, 50, size=(40, 3))
    pts, _, verts = map_export_to_site(
        p_site, None, scale * (v_site @ R.T + t), T, scale, cloud_in_world_frame=True
    )
    np.testing.assert_array_equal(pts, p_site)
    np.testing.assert_allclose(verts, v_site, atol=1e-9, rtol=0)


def test_extra_site_similarity_is_applied(tmp_path):
    path, R, t, s = _dataparser_json(tmp_path, seed=4)
    T, scale = read_dataparser_transforms(path)
    S = np.eye(4)
    S[:3, :3] = 2.0 * _rotation(np.random.default_rng(5))
    S[:3, 3] = [1.0, -2.0, 3.0]
    p_colmap = np.random.default_rng(6).normal(size=(20, 3))
    pts, _, _ = map_export_to_site(colmap_to_ns(p_colmap, T, scale), None, None, T, scale,
                                   T_site_colmap=S)  # fmt: skip
    np.testing.assert_allclose(pts, p_colmap @ S[:3, :3].T + S[:3, 3], atol=1e-9)
    np.testing.assert_allclose(ns_to_colmap(colmap_to_ns(p_colmap, T, scale), T, scale),
                               p_colmap, atol=1e-12)  # fmt: skip


def test_bad_dataparser_file_is_a_data_error(tmp_path):
    with pytest.raises(DataError, match="missing.json"):
        read_dataparser_transforms(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"transform": np.zeros((3, 4)).tolist(), "scale": 1.0}))
    with pytest.raises(DataError, match="not a rotation"):
        read_dataparser_transforms(bad)


def test_crop_box():
    ref = np.random.default_rng(0).uniform(0, 10, size=(1000, 3))
    keep, box = crop_box(np.array([[5.0, 5, 5], [40.0, 5, 5]]), ref, 2.0)
    assert keep.tolist() == [True, False]
    assert box.shape == (2, 3)


def test_missing_nerfstudio_says_how_to_install(tmp_path):
    with pytest.raises(NerfstudioNotFoundError, match=r"torch==2.13.0.*pip install virtr\[nerf\]"):
        find_nerfstudio(NerfstudioConfig(ns_bin_dir=str(tmp_path)))
    with pytest.raises(NerfstudioNotFoundError, match="not installed"):
        run_nerfstudio_backend(tmp_path, NerfstudioConfig(ns_bin_dir=str(tmp_path)))


def test_commands_cpu_and_gpu():
    cpu = train_command(CPU_SMOKE, Path("d"), Path("o"), "cpu", "torch")
    assert cpu[:2] == ["ns-train", "nerfacto"]
    for a, b in [("--machine.device-type", "cpu"), ("--pipeline.model.implementation", "torch"),
                 ("--viewer.quit-on-train-completion", "True"), ("--vis", "tensorboard"),
                 ("--mixed-precision", "False"), ("--max-num-iterations", "400")]:  # fmt: skip
        assert cpu[cpu.index(a) + 1] == b
    assert cpu[-7:-5] == ["nerfstudio-data", "--data"]
    gpu = train_command(NerfstudioConfig(), Path("d"), Path("o"), "cuda", "tcnn")
    assert "--mixed-precision" not in gpu and gpu[gpu.index("--max-num-iterations") + 1] == "30000"
    cloud, mesh = export_commands(NerfstudioConfig(save_world_frame=True), Path("c.yml"), Path("e"))
    assert cloud[:2] == ["ns-export", "pointcloud"] and mesh[:2] == ["ns-export", "poisson"]
    assert cloud[cloud.index("--save-world-frame") + 1] == "True"
    assert mesh[mesh.index("--texture-method") + 1] == "point_cloud"
    assert len(export_commands(NerfstudioConfig(mesh=False), Path("c"), Path("e"))) == 1


def test_config_validation():
    with pytest.raises(ConfigError):
        NerfstudioConfig(device="tpu")
    with pytest.raises(ConfigError):
        NerfstudioConfig(downscale_factor=0)


def _ns_bin_dir() -> str | None:
    for d in (os.environ.get("VIRTR_NS_BIN"), "/work/nsvenv/bin"):
        if d and Path(d, "ns-train").is_file():
            return d
    found = shutil.which("ns-train")
    return str(Path(found).parent) if found else None


@pytest.mark.slow
def test_end_to_end_cpu(tmp_path):
    """Twin world -> survey -> SfM -> nerfacto (CPU, 400 iterations) -> cloud + mesh in
    SITE/recon, in the metric site frame (~6 min niced on 2 shared cores)."""
    bin_dir = _ns_bin_dir()
    if bin_dir is None:
        pytest.skip("nerfstudio is not installed (pip install virtr[nerf]; set VIRTR_NS_BIN)")
    import dataclasses
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    from bench_nerfstudio_cpu import make_site
    from virtr.reconstruct.products import load_recon

    site = tmp_path / "site"
    make_site(site)
    cfg = dataclasses.replace(CPU_SMOKE, ns_bin_dir=bin_dir)
    res = run_nerfstudio_backend(site, cfg)
    loaded = load_recon(site)
    assert loaded.recon.backend == "nerfstudio" and res.num_points == len(loaded.recon.points_m)
    assert res.num_points > 1000
    # metric, site frame: the cloud lies over the surveyed area, near the ground (z ~ 0)
    p = loaded.recon.points_m
    assert np.all(np.abs(np.median(p[:, :2], axis=0)) < 30.0)
    assert abs(np.median(p[:, 2])) < 5.0
    # the Poisson mesh came back through the same inverse transform
    assert res.num_mesh_vertices > 1000 and loaded.recon.mesh is not None
    v = loaded.recon.mesh.vertices_m
    assert np.all(np.abs(np.median(v[:, :2], axis=0)) < 30.0)
    assert abs(np.median(v[:, 2])) < 5.0


def test_export_box_is_the_sfm_box_in_the_nerfstudio_frame(tmp_path):
    """Points inside / outside the COLMAP-frame box stay inside / outside nerfstudio's oriented
    box (nerfstudio's test: R_box^T (p_ns - centre) within +-sides / 2)."""
    from virtr.reconstruct.nerfstudio_backend import box_to_ns_obb, rpy_matrix

    path, R, t, s = _dataparser_json(tmp_path, seed=5)
    T, scale = read_dataparser_transforms(path)
    box = np.array([[-40.0, -25.0, -3.0], [35.0, 30.0, 12.0]])
    centre, rpy, sides = box_to_ns_obb(box, T, scale)
    np.testing.assert_allclose(rpy_matrix(rpy), R, atol=1e-9)
    rng = np.random.default_rng(6)
    p = rng.uniform(box[0] - 10.0, box[1] + 10.0, size=(4000, 3))
    inside = np.all((p > box[0]) & (p < box[1]), axis=1)
    q = (colmap_to_ns(p, T, scale) - np.array(centre)) @ rpy_matrix(rpy)
    np.testing.assert_array_equal(np.all(np.abs(q) < np.array(sides) / 2, axis=1), inside)
    assert 0.2 < inside.mean() < 0.8
    cloud, mesh = export_commands(
        NerfstudioConfig(), Path("c.yml"), Path("e"), (centre, rpy, sides)
    )
    for cmd in (cloud, mesh):
        i = cmd.index("--obb-scale")
        np.testing.assert_allclose([float(x) for x in cmd[i + 1 : i + 4]], sides, rtol=1e-8)
        assert "--obb-center" in cmd and "--obb-rotation" in cmd
