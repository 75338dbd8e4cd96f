"""The ``model`` backend: noise, drift, scale, holes, floaters, visibility, the exact mapping."""

import json

import numpy as np
import pytest
from recon_worlds import FLOOR_Z_M, SHED_HALF_M, shed_world

from virtr.core.errors import ConfigError, DataError
from virtr.reconstruct.accuracy import evaluate_recon
from virtr.reconstruct.mapping import ReconMapping, load_mapping
from virtr.reconstruct.model_backend import ModelBackendConfig, run_model_backend
from virtr.reconstruct.products import load_recon
from virtr.world import WorldConfig, build_world, save_world

EXACT = dict(noise_sigma_m=0.0, drift_amplitude_m=0.0, scale_error=0.0)
"""No error at all: the cloud is the visible truth surface."""


@pytest.fixture
def shed_site(tmp_path):
    world = shed_world()
    save_world(world, tmp_path)
    return tmp_path, world


@pytest.fixture(scope="module")
def grassy_site(tmp_path_factory):
    site = tmp_path_factory.mktemp("grassy")
    cfg = WorldConfig(ground_spacing_m=2.0, heightfield_resolution_m=0.5, facade_cell_m=2.0)
    world = build_world("grassy", config=cfg)
    save_world(world, site)
    return site, world


def test_noise_sigma_is_recovered_on_grassy(grassy_site):
    site, world = grassy_site
    sigma = 0.05
    cfg = ModelBackendConfig(point_spacing_m=0.3, noise_sigma_m=sigma, drift_amplitude_m=0.0)
    res = run_model_backend(site, cfg, seed=3)
    acc = res.figures["accuracy"]
    # Normal noise: the distance to the surface is |N(0, sigma)|, RMS sigma, median 0.674 sigma.
    assert acc["accuracy_rmse_m"] == pytest.approx(sigma, rel=0.15)
    assert acc["accuracy_median_m"] == pytest.approx(0.674 * sigma, rel=0.15)
    assert res.figures["num_points"] > 100_000
    # Products are complete and the figures reach recon.json.
    meta = json.loads((site / "recon" / "recon.json").read_text())
    assert meta["backend"] == "model" and meta["figures"]["accuracy"]["num_points"] > 0
    assert meta["provenance"]["seed"] == 3


def test_isotropic_noise_has_the_same_distance_statistics(shed_site):
    site, _ = shed_site
    cfg = ModelBackendConfig(
        point_spacing_m=0.2, noise_sigma_m=0.05, noise_mode="isotropic", drift_amplitude_m=0.0
    )
    acc = run_model_backend(site, cfg).figures["accuracy"]
    assert acc["accuracy_rmse_m"] == pytest.approx(0.05, rel=0.15)


def test_zero_error_reconstruction_is_exact(shed_site):
    site, world = shed_site
    run_model_backend(site, ModelBackendConfig(point_spacing_m=0.2, **EXACT))
    back = load_recon(site)
    acc = evaluate_recon(back.recon.points_m, world)  # float32 on disk
    assert acc["accuracy_max_m"] < 1e-3
    assert acc["completeness_route"] > 0.9
    assert back.recon.mesh is not None and len(back.recon.mesh.triangles) > 1000


def test_scale_error_grows_distances_from_the_centre(shed_site):
    site, world = shed_site
    s_err = 0.01
    r0 = run_model_backend(site, ModelBackendConfig(point_spacing_m=0.25, **EXACT), seed=5)
    p0 = load_recon(site).recon.points_m
    cfg = ModelBackendConfig(point_spacing_m=0.25, **{**EXACT, "scale_error": s_err})
    r1 = run_model_backend(site, cfg, seed=5)
    p1 = load_recon(site).recon.points_m
    c = r1.mapping.centre_m
    np.testing.assert_allclose(r0.mapping.centre_m, c)
    # The same truth samples (independent random streams), each pushed out by 1 + s.
    d0, d1 = np.linalg.norm(p0 - c, axis=1), np.linalg.norm(p1 - c, axis=1)
    far = d0 > 5.0
    np.testing.assert_allclose(d1[far] / d0[far], 1 + s_err, atol=1e-5)
    np.testing.assert_allclose(d1 - d0, s_err * d0, atol=1e-4)
    # Against the truth: the roof (4 m above the centre) rises by s * 4 m; the flat ground
    # only slides along itself (away from its edge at 20 m).
    roof = np.abs(p0[:, 2] - 4.0) < 1e-3
    assert evaluate_recon(p1[roof], world)["accuracy_median_m"] == pytest.approx(0.04, abs=1e-4)
    ground = (np.abs(p0[:, 2]) < 1e-3) & (d0 > 10) & np.all(np.abs(p0[:, :2]) < 19, axis=1)
    assert evaluate_recon(p1[ground], world)["accuracy_max_m"] < 1e-3


def test_holes_reduce_completeness_by_the_requested_fraction(shed_site):
    site, _ = shed_site
    base = dict(point_spacing_m=0.15, noise_sigma_m=0.0, drift_amplitude_m=0.0)
    full = run_model_backend(site, ModelBackendConfig(**base), seed=1).figures
    f = 0.2
    cfg = ModelBackendConfig(**base, hole_fraction=f, hole_radius_m=3.0)
    holed = run_model_backend(site, cfg, seed=1).figures
    assert holed["hole_fraction_removed"] == pytest.approx(f, abs=0.03)
    drop = full["accuracy"]["completeness_visible"] - holed["accuracy"]["completeness_visible"]
    # Truth samples within 0.2 m of a hole's rim stay covered: about 13 % of a 3 m hole.
    assert 0.75 * f < drop < 1.05 * f
    assert holed["num_points"] == pytest.approx(full["num_points"] * (1 - f), rel=0.05)
    assert holed["mesh_triangles"] < full["mesh_triangles"]


def test_floaters_are_counted_as_outliers(shed_site):
    site, _ = shed_site
    cfg = ModelBackendConfig(point_spacing_m=0.2, noise_sigma_m=0.02, floater_fraction=0.05)
    fig = run_model_backend(site, cfg, seed=2).figures
    kept = fig["num_points"] - fig["num_floaters"]
    assert fig["num_floaters"] == round(0.05 * kept)
    expected = fig["num_floaters"] / fig["num_points"]
    assert fig["accuracy"]["outlier_fraction"] == pytest.approx(expected, rel=0.1)


def test_visibility_removes_the_floor_under_the_roof(shed_site):
    site, world = shed_site
    fig = run_model_backend(site, ModelBackendConfig(point_spacing_m=0.2, **EXACT)).figures
    back = load_recon(site).recon
    p = back.points_m
    inside = (np.abs(p[:, 0]) < SHED_HALF_M - 0.2) & (np.abs(p[:, 1]) < SHED_HALF_M - 0.2)
    assert not np.any(inside & (np.abs(p[:, 2] - FLOOR_Z_M) < 0.05))  # floor: hidden
    assert np.sum(inside & (np.abs(p[:, 2] - 4.0) < 0.05)) > 500  # roof: seen
    v = back.mesh.vertices_m
    assert not np.any(np.abs(v[:, 2] - FLOOR_Z_M) < 1e-6)  # no floor triangle in the mesh
    assert "no survey found" in fig["viewpoints"]
    # The floor is 7 x 7 m of the 49 + 1600 + 192 m^2 surface; the ground under the shed too.
    assert fig["visible_fraction"] < 1 - 49 / 1841


def test_survey_cameras_restrict_visibility(shed_site):
    from virtr.survey.config import SurveyConfig
    from virtr.survey.plan import plan_survey
    from virtr.survey.run import write_cameras

    site, world = shed_site
    # A nadir-only survey over the western half: the eastern ground edge is out of frame.
    plan = plan_survey(
        SurveyConfig(density=0.1, forward=False, oblique=False), np.array([-18.0, -18, -6, 18])
    )
    n = len(plan)
    import datetime as dt

    times = [dt.datetime(2024, 6, 1)] * n
    write_cameras(
        site / "truth" / "survey_cameras.json",
        plan,
        plan.image_names(),
        times,
        np.zeros((n, 3)),
        world.geo_origin,
    )
    fig = run_model_backend(site, ModelBackendConfig(point_spacing_m=0.25, **EXACT)).figures
    p = load_recon(site).recon.points_m
    assert "survey cameras" in fig["viewpoints"] and fig["num_cameras"] == n
    assert p[:, 0].max() < 16.0 and p[:, 0].min() < -17.0


def test_mapping_round_trip_below_a_millimetre():
    rng = np.random.default_rng(0)
    m = ReconMapping(
        np.array([1.0, -2.0, 0.5]),
        1.02,
        np.array([[0.6, 0.8], [1.0, 0.0]]),
        np.array([40.0, 70.0]),
        rng.uniform(0, 6, 2),
        np.array([[0.3, -0.2, 0.1], [-0.1, 0.25, -0.3]]),
    )
    p = rng.uniform([-80, -80, -5], [80, 80, 20], (20000, 3))
    assert np.abs(m.recon_to_truth(m.truth_to_recon(p)) - p).max() < 1e-6
    assert np.abs(m.truth_to_recon(m.recon_to_truth(p)) - p).max() < 1e-6
    assert np.abs(m.truth_to_recon(p) - p).max() > 0.5  # it does move points
    m2 = ReconMapping.from_dict(json.loads(json.dumps(m.to_dict())))
    np.testing.assert_allclose(m2.truth_to_recon(p), m.truth_to_recon(p), atol=1e-12)


def test_saved_mapping_takes_the_cloud_back_onto_the_truth(shed_site):
    site, world = shed_site
    cfg = ModelBackendConfig(
        point_spacing_m=0.25,
        noise_sigma_m=0.0,
        drift_amplitude_m=0.3,
        drift_wavelength_m=40.0,
        scale_error=0.02,
    )
    run_model_backend(site, cfg, seed=4)
    recon = load_recon(site).recon
    mapping = load_mapping(site)
    assert evaluate_recon(recon.points_m, world)["accuracy_median_m"] > 0.05  # distorted
    back = evaluate_recon(mapping.recon_to_truth(recon.points_m), world)
    assert back["accuracy_max_m"] < 1e-3
    # The mesh went through the same map: its vertices map back onto the truth too.
    vb = evaluate_recon(mapping.recon_to_truth(recon.mesh.vertices_m), world)
    assert vb["accuracy_max_m"] < 1e-3
    meta = json.loads((site / "truth" / "recon_mapping.json").read_text())
    assert meta["seed"] == 4 and len(meta["cloud_sha256"]) == 64


def test_deterministic_with_seed(shed_site):
    site, _ = shed_site
    cfg = ModelBackendConfig(point_spacing_m=0.3, hole_fraction=0.1, floater_fraction=0.01)

    def cloud(seed):
        run_model_backend(site, cfg, seed=seed)
        return json.loads((site / "recon" / "recon.json").read_text())["sha256"]["cloud.ply"]

    assert cloud(7) == cloud(7)
    assert cloud(7) != cloud(8)


@pytest.mark.parametrize(
    "bad",
    [
        dict(noise_sigma_m=-0.01),
        dict(noise_mode="gaussian"),
        dict(hole_fraction=0.95),
        dict(point_spacing_m=0.0),
        dict(drift_amplitude_m=2.0, drift_wavelength_m=10.0),
        dict(floater_offset_m=(2.0, 1.0)),
        dict(min_views=0),
        dict(scale_error=float("nan")),
    ],
)
def test_bad_config_raises_config_error(bad):
    with pytest.raises(ConfigError, match="ModelBackendConfig"):
        ModelBackendConfig(**bad)


def test_site_without_world_raises_data_error_with_a_hint(tmp_path):
    with pytest.raises(DataError, match="virtr world"):
        run_model_backend(tmp_path)
