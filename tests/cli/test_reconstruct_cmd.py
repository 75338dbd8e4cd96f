"""``virtr reconstruct`` on small inputs: import into SITE/recon, clear errors."""

import json

import numpy as np
import pytest

from virtr.cli.main import main
from virtr.io.ply import write_cloud_ply
from virtr.reconstruct.products import load_recon


def _site(tmp_path):
    site = tmp_path / "site"
    site.mkdir()
    (site / "site.json").write_text(
        json.dumps({"geo_origin": {"lat_deg": 43.66, "lon_deg": -79.39, "alt_m": 100.0}})
    )
    return site


def test_import_a_site_frame_cloud(tmp_path, capsys):
    site = _site(tmp_path)
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(0, 20, (5000, 2)), rng.normal(0, 0.01, 5000)])
    write_cloud_ply(tmp_path / "c.ply", pts)
    argv = ["reconstruct", "--site", str(site), "--backend", "import", "--frame", "site"]
    assert main([*argv, "--cloud", str(tmp_path / "c.ply"), "--dsm-resolution", "0.5"]) == 0
    rec = load_recon(site)
    np.testing.assert_allclose(rec.recon.points_m, pts, atol=1e-5)
    assert rec.heightfield.resolution_m == 0.5
    summary = json.loads((site / "recon" / "summary.json").read_text())
    assert summary["figures"]["num_points"] == 5000
    assert "imported 5,000 points" in capsys.readouterr().out


def test_import_without_frame_names_the_options(tmp_path, capsys):
    site = _site(tmp_path)
    write_cloud_ply(tmp_path / "c.ply", np.random.default_rng(1).normal(size=(100, 3)))
    code = main(["reconstruct", "--site", str(site), "--backend", "import",
                 "--cloud", str(tmp_path / "c.ply")])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "--crs" in err and "--frame site" in err
    assert not (site / "recon").exists()


def test_sfm_without_images_is_a_clear_error(tmp_path, capsys):
    site = _site(tmp_path)
    assert main(["reconstruct", "--site", str(site), "--backend", "sfm"]) == 2
    err = capsys.readouterr().err
    assert "images" in err and len(err.strip().splitlines()) == 1
    assert not (site / "sfm").exists()


def test_model_backend_from_the_command_line(tmp_path):
    site = tmp_path / "site"
    low = ["--ground-spacing", "2.0", "--heightfield-resolution", "0.5"]
    assert main(["world", "--preset", "grassy", "--out", str(site), *low]) == 0
    argv = ["reconstruct", "--site", str(site), "--backend", "model", "--point-spacing", "0.5"]
    assert main([*argv, "--noise", "0.02", "--drift-amplitude", "0", "--seed", "4"]) == 0
    figures = json.loads((site / "recon" / "summary.json").read_text())["figures"]
    assert figures["noise_sigma_m"] == 0.02 and figures["seed"] == 4
    # Noise along the normal: the median distance to the truth is 0.674 sigma.
    assert figures["accuracy"]["accuracy_median_m"] == pytest.approx(0.674 * 0.02, rel=0.2)
    assert (site / "truth" / "recon_mapping.json").is_file()
    assert load_recon(site).recon.backend == "model"


def test_sfm_mapper_and_intrinsics_options_reach_the_config(tmp_path, monkeypatch):
    import virtr.reconstruct as rec
    from virtr.core.errors import DataError

    seen = {}

    def fake_run_sfm(site, cfg):
        seen["cfg"] = cfg
        raise DataError("stop here")

    monkeypatch.setattr(rec, "run_sfm", fake_run_sfm)
    site = _site(tmp_path)
    argv = ["reconstruct", "--site", str(site), "--backend", "sfm", "--mapper", "global"]
    assert main([*argv, "--refine-intrinsics", "no"]) == 2
    assert seen["cfg"].mapper == "global" and seen["cfg"].refine_intrinsics is False
    assert main(argv[:5]) == 2
    assert seen["cfg"].mapper == "incremental" and seen["cfg"].refine_intrinsics is None
