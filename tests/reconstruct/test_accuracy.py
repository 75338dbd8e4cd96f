"""Accuracy / completeness report against the truth, on clouds of known error."""

import json

import numpy as np
import pytest
from recon_worlds import ROUTE_Y_M, shed_world

from virtr.core.errors import ConfigError, DataError, InputError
from virtr.reconstruct.accuracy import AccuracyConfig, evaluate_recon, evaluate_site
from virtr.reconstruct.model_backend import ModelBackendConfig, run_model_backend
from virtr.reconstruct.surface import sample_surface
from virtr.world import save_world


@pytest.fixture(scope="module")
def world():
    return shed_world()


@pytest.fixture(scope="module")
def truth_cloud(world):
    """Dense exact samples of the whole truth mesh (0.05 m apart)."""
    return sample_surface(world.mesh, 0.05, np.random.default_rng(0)).points_m


def test_exact_cloud_is_accurate_and_complete(world, truth_cloud):
    acc = evaluate_recon(truth_cloud, world)
    assert acc["accuracy_max_m"] < 1e-4
    assert acc["completeness_route"] == pytest.approx(1.0, abs=1e-3)
    assert acc["completeness_all_surfaces"] == pytest.approx(1.0, abs=1e-3)
    assert acc["outlier_fraction"] == 0.0
    assert acc["num_points_evaluated"] == min(len(truth_cloud), 500_000)


def test_half_the_route_reconstructed_gives_half_the_completeness(world, truth_cloud):
    west = truth_cloud[truth_cloud[:, 0] < 0.0]
    acc = evaluate_recon(west, world)
    # The corridor is symmetric about x = 0 (route from x = -15 to 15 at y = -12).
    assert acc["completeness_route"] == pytest.approx(0.5, abs=0.02)
    # A route elsewhere: the strip x in [-15, 15] at y = +12 has no shed, full ground too.
    route = np.array([[-15.0, -ROUTE_Y_M], [15.0, -ROUTE_Y_M]])
    assert evaluate_recon(west, world, route)["completeness_route"] == pytest.approx(0.5, abs=0.02)


def test_offset_cloud_distances_and_thresholds(world):
    # A 0.1 m grid over the whole route corridor (y = -12 +- 3 m, round caps at x = +-15).
    X, Y = np.meshgrid(np.arange(-19, 19, 0.1), np.arange(-16, -8, 0.1))
    xy = np.column_stack([X.ravel(), Y.ravel()])
    for dz, outliers, complete in ((0.1, 0.0, 1.0), (0.5, 1.0, 0.0)):
        pts = np.column_stack([xy, np.full(len(xy), dz)])
        acc = evaluate_recon(pts, world)
        assert acc["accuracy_median_m"] == pytest.approx(dz, abs=1e-5)
        assert acc["accuracy_p90_m"] == pytest.approx(dz, abs=1e-5)
        assert acc["outlier_fraction"] == outliers
        assert acc["completeness_route"] == pytest.approx(complete, abs=0.01)


def test_density_over_the_covered_area(world):
    g = np.arange(0.05, 10.0, 0.1)  # 100 x 100 points on a 10 x 10 m square: 100 / m^2
    X, Y = np.meshgrid(g - 15.0, g - 15.0)
    pts = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    acc = evaluate_recon(pts, world, config=AccuracyConfig(density_cell_m=0.5))
    assert acc["covered_area_xy_m2"] == pytest.approx(100.0, rel=1e-9)
    assert acc["density_per_m2_xy"] == pytest.approx(100.0, rel=1e-9)
    assert acc["num_points"] == 10000


def test_reference_points_and_subsampling(world, truth_cloud):
    ref = truth_cloud[truth_cloud[:, 1] < 0]
    acc = evaluate_recon(
        truth_cloud[truth_cloud[:, 1] < 0],
        world,
        reference_points_m=ref,
        config=AccuracyConfig(max_eval_points=1000),
    )
    assert acc["num_points_evaluated"] == 1000
    assert acc["completeness_visible"] == pytest.approx(1.0, abs=1e-3)
    assert "completeness_all_surfaces" not in acc


def test_bad_input_and_config(world):
    with pytest.raises(ConfigError, match="completeness_threshold_m"):
        AccuracyConfig(completeness_threshold_m=-0.1)
    with pytest.raises(InputError, match="recon_points_m"):
        evaluate_recon(np.zeros((0, 3)), world)
    with pytest.raises(InputError, match="route_xy_m"):
        evaluate_recon(np.zeros((5, 3)), world, np.zeros((1, 2)))


def test_evaluate_site_for_any_backend(tmp_path, world):
    save_world(world, tmp_path)
    with pytest.raises(DataError, match="virtr reconstruct"):
        evaluate_site(tmp_path)  # no reconstruction yet
    run_model_backend(tmp_path, ModelBackendConfig(point_spacing_m=0.1, drift_amplitude_m=0.0))
    out = tmp_path / "truth" / "recon_accuracy.json"
    figs = evaluate_site(tmp_path, out_path=out)
    assert figs["backend"] == "model" and "no survey found" in figs["viewpoints"]
    assert figs["accuracy_median_m"] == pytest.approx(0.674 * 0.05, rel=0.15)
    assert figs["completeness_visible"] > 0.99 and figs["completeness_route"] > 0.99
    assert json.loads(out.read_text())["num_points"] == figs["num_points"]
    with pytest.raises(DataError, match="ground-truth world"):
        evaluate_site(tmp_path / "nowhere")
