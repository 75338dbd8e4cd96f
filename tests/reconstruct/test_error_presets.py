"""Measured error presets of the model backend: resolution, overrides, what recon.json records,
per-class noise and holes, and the demo's preset."""

import json

import numpy as np
import pytest
from recon_worlds import shed_world

from virtr.core.errors import ConfigError
from virtr.core.labels import SemanticLabel
from virtr.reconstruct.error_presets import ERROR_PRESETS, PRESET_SOURCES, error_preset
from virtr.reconstruct.model_backend import ModelBackendConfig, run_model_backend
from virtr.reconstruct.products import load_recon
from virtr.world import save_world

ERROR_FIELDS = ("noise_sigma_m", "drift_amplitude_m", "drift_wavelength_m", "scale_error",
                "hole_fraction", "floater_fraction")  # fmt: skip


@pytest.fixture
def shed_site(tmp_path):
    world = shed_world()
    save_world(world, tmp_path)
    return tmp_path, world


def test_presets_resolve_and_cite_their_runs():
    from virtr.cli.common import ERROR_PRESET_NAMES

    assert set(ERROR_PRESETS) == set(ERROR_PRESET_NAMES)
    assert set(ERROR_PRESETS) == {"ideal", "photogrammetry", "photogrammetry-simple-radial", "nerf"}
    for name in ERROR_PRESETS:
        cfg = error_preset(name)
        assert cfg.preset == name and cfg.preset_overrides == ()
        assert "benchmarks/" in PRESET_SOURCES[name] or "README" in PRESET_SOURCES[name]
    # ideal is the model backend's historical default model
    ideal, default = error_preset("ideal"), ModelBackendConfig()
    assert all(getattr(ideal, f) == getattr(default, f) for f in ERROR_FIELDS)
    photo = error_preset("photogrammetry")
    assert photo.drift_amplitude_m == pytest.approx(0.062, abs=0.005)
    assert dict(photo.noise_by_class_m)["car"] > 3 * dict(photo.noise_by_class_m)["road"]
    assert "fit_recon_error_model.py" in PRESET_SOURCES["photogrammetry"]
    assert "No GPU" in PRESET_SOURCES["nerf"] or "not measured" in PRESET_SOURCES["nerf"].lower()
    assert error_preset("nerf").noise_sigma_m > 5 * photo.noise_sigma_m
    # the one-term lens model's map: the same survey, bent into a bowl
    bowl = error_preset("photogrammetry-simple-radial")
    assert bowl.drift_amplitude_m > 4 * photo.drift_amplitude_m
    assert dict(bowl.noise_by_class_m)["ground"] > 5 * dict(photo.noise_by_class_m)["ground"]
    assert "SIMPLE_RADIAL" in PRESET_SOURCES["photogrammetry-simple-radial"]
    with pytest.raises(
        ConfigError, match="choose one of ideal, photogrammetry, photogrammetry-simple-radial, nerf"
    ):
        error_preset("lidar")
    with pytest.raises(ConfigError, match="unknown model backend field"):
        error_preset("ideal", noise=0.1)


def test_explicit_values_override_the_preset():
    cfg = error_preset("photogrammetry", noise_sigma_m=0.02, floater_fraction=None)
    assert cfg.noise_sigma_m == 0.02
    assert cfg.noise_by_class_m == ()  # an explicit noise applies to every class
    assert cfg.floater_fraction == ERROR_PRESETS["photogrammetry"].floater_fraction  # None kept
    assert cfg.preset_overrides == ("noise_sigma_m",)
    cfg = error_preset("photogrammetry", hole_fraction=0.1, drift_amplitude_m=0.2)
    assert cfg.hole_fraction_by_class == () and cfg.hole_fraction == 0.1
    assert (
        cfg.drift_amplitude_m == 0.2
        and cfg.drift_wavelength_m == ERROR_PRESETS["photogrammetry"].drift_wavelength_m
    )
    assert cfg.preset_overrides == ("drift_amplitude_m", "hole_fraction")
    with pytest.raises(ConfigError, match="hole_fraction"):
        error_preset("ideal", hole_fraction=0.95)


def test_cli_records_the_preset_and_final_parameters_in_recon_json(shed_site):
    from virtr.cli.main import main

    site, _ = shed_site
    argv = ["reconstruct", "--site", str(site), "--backend", "model", "--point-spacing", "0.5",
            "--error-preset", "photogrammetry", "--noise", "0.02"]  # fmt: skip
    assert main(argv) == 0
    prov = load_recon(site).recon.provenance
    assert prov["error_preset"]["name"] == "photogrammetry"
    assert prov["error_preset"]["overrides"] == ["noise_sigma_m", "point_spacing_m"]
    assert "fit_recon_error_model.py" in prov["error_preset"]["source"]
    cfg = prov["config"]
    assert cfg["noise_sigma_m"] == 0.02 and cfg["noise_by_class_m"] == []
    assert cfg["drift_amplitude_m"] == ERROR_PRESETS["photogrammetry"].drift_amplitude_m  # kept
    assert cfg["preset"] == "photogrammetry"
    meta = json.loads((site / "recon" / "recon.json").read_text())
    assert meta["figures"]["error_preset"] == "photogrammetry"
    # the default stays the ideal model
    assert main(["reconstruct", "--site", str(site), "--backend", "model",
                 "--point-spacing", "0.5"]) == 0  # fmt: skip
    prov = load_recon(site).recon.provenance
    assert prov["error_preset"] == {"name": "ideal", "overrides": ["point_spacing_m"],
                                    "source": PRESET_SOURCES["ideal"]}  # fmt: skip
    assert prov["config"]["noise_sigma_m"] == 0.05


def _distances_by_label(site, world):
    """Unsigned distance of each cloud point to the truth mesh, and its truth label."""
    import open3d as o3d

    pts = load_recon(site).recon.points_m
    m = world.mesh
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(m.vertices_m.astype(np.float32)),
                        o3d.core.Tensor(np.asarray(m.triangles, np.uint32)))  # fmt: skip
    ans = scene.compute_closest_points(o3d.core.Tensor(pts.astype(np.float32)))
    d = np.linalg.norm(ans["points"].numpy() - pts, axis=1)
    return d, m.triangle_labels[ans["primitive_ids"].numpy()]


def test_noise_per_surface_class(shed_site):
    site, world = shed_site
    cfg = ModelBackendConfig(point_spacing_m=0.25, noise_sigma_m=0.01, drift_amplitude_m=0.0,
                             noise_by_class_m=(("building", 0.08),), evaluate=False)  # fmt: skip
    run_model_backend(site, cfg, seed=1)
    d, lab = _distances_by_label(site, world)
    ground, shed = lab == SemanticLabel.GROUND, lab == SemanticLabel.BUILDING
    # |N(0, sigma)| has median 0.674 sigma (a point near an edge may snap to another face)
    assert np.median(d[ground]) == pytest.approx(0.674 * 0.01, rel=0.15)
    assert np.median(d[shed]) == pytest.approx(0.674 * 0.08, rel=0.2)


def test_holes_per_surface_class(shed_site):
    site, world = shed_site
    exact = dict(point_spacing_m=0.25, noise_sigma_m=0.0, drift_amplitude_m=0.0,
                 hole_radius_m=1.0, evaluate=False)  # fmt: skip
    run_model_backend(site, ModelBackendConfig(**exact), seed=1)
    _, lab = _distances_by_label(site, world)
    n_shed, n_ground = np.sum(lab == SemanticLabel.BUILDING), np.sum(lab == SemanticLabel.GROUND)
    cfg = ModelBackendConfig(**exact, hole_fraction_by_class=(("building", 0.5),))
    figures = run_model_backend(site, cfg, seed=1).figures
    _, lab = _distances_by_label(site, world)
    # half the shed's points are gone (a hole of 1 m overshoots by up to half a hole)
    assert np.sum(lab == SemanticLabel.BUILDING) / n_shed == pytest.approx(0.5, abs=0.1)
    assert np.sum(lab == SemanticLabel.GROUND) == n_ground  # no hole asked on the ground
    assert figures["num_holes"] >= 3


def test_demo_uses_the_photogrammetry_preset():
    from virtr.cli.experiment_cmd import experiment_config
    from virtr.cli.main import build_parser

    args = build_parser().parse_args(["demo", "--out", "x"])
    assert args.error_preset == "photogrammetry"
    cfg = experiment_config(args, ("parking",), (2,))
    assert cfg.error_preset == "photogrammetry"
    args = build_parser().parse_args(["experiment", "--out", "x"])
    assert experiment_config(args, ("parking",), (2,)).error_preset == "ideal"
