"""SITE/recon products: written atomically, read back, DSM and orthophoto on known geometry."""

import numpy as np
import pytest
from PIL import Image

from virtr.core.errors import DataError, InputError
from virtr.reconstruct.products import ReconMesh, Reconstruction, load_recon, rasterize, write_recon


def _plane_with_box(rng):
    g = rng.uniform([0, 0], [20, 10], size=(20000, 2))
    ground = np.column_stack([g, 0.01 * g[:, 0]])
    b = rng.uniform([8, 4], [10, 6], size=(2000, 2))
    box = np.column_stack([b, np.full(len(b), 3.0)])
    pts = np.concatenate([ground, box])
    colors = np.zeros((len(pts), 3), np.uint8)
    colors[len(ground) :] = (255, 0, 0)
    colors[: len(ground)] = (0, 128, 0)
    return pts, colors


def test_dsm_ground_and_orthophoto_of_known_scene():
    pts, colors = _plane_with_box(np.random.default_rng(0))
    hf, coverage, ortho = rasterize(pts, colors, resolution_m=0.25, ground_window_m=5.0)
    assert coverage.mean() > 0.95
    z_box = hf.sample(np.array([[9.0, 5.0]]), "surface")[0]
    assert z_box == pytest.approx(3.0, abs=1e-6)
    # The ground estimate removes the 2 m box and follows the 1 % slope within 3 cm.
    assert hf.sample(np.array([[9.0, 5.0]]), "ground")[0] == pytest.approx(0.09, abs=0.03)
    assert hf.sample(np.array([[15.0, 2.0]]), "surface")[0] == pytest.approx(0.15, abs=0.01)
    r, c = int(round(5.0 / 0.25)), int(round(9.0 / 0.25))
    assert tuple(ortho[r, c]) == (255, 0, 0, 255)
    assert tuple(ortho[int(2 / 0.25), int(15 / 0.25)]) == (0, 128, 0, 255)


def test_write_and_load_round_trip(tmp_path):
    pts, colors = _plane_with_box(np.random.default_rng(1))
    mesh = ReconMesh(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]]), np.array([[0, 1, 2]]))
    rec = Reconstruction(pts, None, colors, mesh, backend="test", provenance={"seed": 1})
    out = write_recon(tmp_path, rec, {"accuracy_median_m": 0.01}, dsm_resolution_m=0.5)
    names = sorted(p.name for p in out.iterdir())
    assert names == ["cloud.ply", "heightfield.npz", "mesh.ply", "orthophoto.pgw",
                     "orthophoto.png", "recon.json"]  # fmt: skip
    back = load_recon(tmp_path)
    np.testing.assert_allclose(back.recon.points_m, pts, atol=1e-5)
    np.testing.assert_array_equal(back.recon.colors, colors)
    # Normals were estimated: the ground's point up.
    assert np.median(back.recon.normals[:20000, 2]) > 0.99
    assert back.meta["figures"]["accuracy_median_m"] == 0.01
    assert back.recon.mesh is not None and len(back.recon.mesh.triangles) == 1
    img = Image.open(out / "orthophoto.png")
    assert img.mode == "RGBA" and img.size == (back.heightfield.shape[1], back.heightfield.shape[0])


def test_tampered_or_missing_products_are_detected(tmp_path):
    with pytest.raises(DataError, match="virtr reconstruct"):
        load_recon(tmp_path)
    pts, colors = _plane_with_box(np.random.default_rng(2))
    write_recon(tmp_path, Reconstruction(pts, colors=colors), dsm_resolution_m=0.5)
    cloud = tmp_path / "recon" / "cloud.ply"
    cloud.write_bytes(cloud.read_bytes()[:-100])
    with pytest.raises(DataError, match="does not match"):
        load_recon(tmp_path)


def test_bad_reconstructions_are_refused():
    with pytest.raises(InputError):
        Reconstruction(np.zeros((0, 3)))
    with pytest.raises(InputError, match="NaN"):
        Reconstruction(np.array([[0.0, np.nan, 0.0]]))
    with pytest.raises(InputError):
        Reconstruction(np.zeros((3, 3)), colors=np.zeros((2, 3), np.uint8))
