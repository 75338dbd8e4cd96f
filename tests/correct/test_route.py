"""virtr correct end to end in the twin: a bent drone map, a first pass, the corrected route."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from virtr.cli.main import main
from virtr.core import path as P
from virtr.core.errors import DataError, InputError
from virtr.correct.route import CorrectionConfig, correct_route, load_correction
from virtr.evaluate.runs import evaluate_route
from virtr.graph.store import GraphStore
from virtr.reconstruct.model_backend import ModelBackendConfig, run_model_backend
from virtr.repeat.loop import RepeatConfig, run_repeat
from virtr.teach.pathfile import read_teach_path
from virtr.teach.pilot import teach_route
from virtr.teach.route_map import build_route_map
from virtr.world import WorldConfig, build_world, save_world

LIDAR = "os1-64-512"  # a lighter scan keeps the test quick
ROUTE_M = 45.0


@pytest.fixture(scope="module")
def first_pass(tmp_path_factory) -> tuple[Path, str]:
    """A parking site whose reconstruction is bent (0.3 m drift, 1 % scale), a virtual teach
    of the first 45 m of its route, and one deformable repeat that recorded its metric map."""
    site = tmp_path_factory.mktemp("correct") / "site"
    cfg = WorldConfig(ground_spacing_m=2.0, heightfield_resolution_m=0.25, facade_cell_m=2.0)
    world = build_world("parking", 0, cfg)
    save_world(world, site)
    bent = ModelBackendConfig(
        point_spacing_m=0.2, noise_sigma_m=0.03, drift_amplitude_m=0.3, scale_error=0.01
    )
    run_model_backend(site, bent, seed=3)
    dense = P.resample(world.default_route_xy_m, 0.5)
    wp = dense[P.cumulative_arc_length(dense) <= ROUTE_M]
    teach_route(site, "r", wp, force=True)
    build_route_map(site, "r")
    res = run_repeat(site, "r", RepeatConfig(lidar_preset=LIDAR, seed=1, record_map_voxel_m=0.2))
    assert res.completed, res.summary["stop_reason"]
    return site, res.run_id


def _lateral_in_world(site: Path, name: str, path_file: Path) -> np.ndarray:
    """(N,) signed lateral distance (m) of a path in the corrected route's metric frame, taken
    into the world through the first pass's truth, from where the taught route truly lies."""
    c = json.loads((site / "routes" / name / "correction.json").read_text())
    run = site / "runs" / c["corrected_from"]["route"] / c["corrected_from"]["run"]
    with np.load(run / "log.npz") as z:
        T_world_odom = z["T_world_base_true"][0] @ np.linalg.inv(z["T_odom_base_est"][0])
    T = T_world_odom @ np.linalg.inv(np.array(c["T_map_odom"]))
    e = read_teach_path(path_file).T_map_base[:, :3, 3]
    true = read_teach_path(site / "truth" / "routes" / name / "teach_path_true.csv")
    return P.signed_lateral_distance(true.xy_m, (e @ T[:3, :3].T + T[:3, 3])[:, :2])


def test_the_corrected_route_lies_where_the_taught_path_truly_is(first_pass, capsys) -> None:
    site, run_id = first_pass
    assert (site / "runs" / "r" / run_id / "metric_map.ply").is_file()
    argv = ["correct", "--site", str(site), "--route", "r", "--run", run_id, "--name", "rc"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "corrected route 'rc'" in out and "scale" in out
    lateral = _lateral_in_world(site, "rc", site / "routes" / "rc" / "teach_path.csv")
    # the taught path read as metric, only rigidly aligned: where the bent map alone puts it
    uncorrected = _lateral_in_world(site, "rc", site / "routes" / "r" / "teach_path.csv")
    assert np.sqrt(np.mean(lateral**2)) < 0.06
    assert np.abs(lateral).max() < 0.15
    assert np.sqrt(np.mean(lateral**2)) < 0.5 * np.sqrt(np.mean(uncorrected**2))
    c = load_correction(site / "routes" / "rc")
    moved = c["path_moved_m"]
    assert 0.05 < moved["median"] < 1.0  # the bend is 0.3 m and the scale 1 % about the centre
    assert c["distortion"] and all(abs(d["scale_minus_1"]) < 0.05 for d in c["distortion"])
    # parking's kerbs, cars and poles are never far: nothing is flagged as interpolated
    assert all(d["structure_distance_max_m"] < 10.0 for d in c["distortion"])
    assert c["interpolated"] == {"observed_within_m": 10.0, "length_m": 0.0, "stretches_m": []}
    assert "INTERPOLATED" not in out
    with GraphStore.open(site / "routes" / "rc" / "graph.sqlite") as g:
        assert g.metadata["map_source"] == "lidar"
        assert g.metadata["corrected_from"] == {"route": "r", "run": run_id}
        assert g.metadata["map_error_sigma_m"] == pytest.approx(0.10)
    summary = json.loads((site / "routes" / "rc" / "summary.json").read_text())
    assert summary["command"] == "correct"
    assert main(["route", "show", "--site", str(site), "--route", "rc"]) == 0
    shown = json.loads(capsys.readouterr().out)["correction"]
    assert shown["corrected_from"] == {"route": "r", "run": run_id}
    assert shown["interpolated"]["stretches_m"] == [] and shown["residual_rms_m"] < 0.1
    assert main(["route", "show", "--site", str(site), "--route", "r"]) == 0
    assert json.loads(capsys.readouterr().out)["correction"] is None
    from virtr.correct.route import correction_status

    broken = site / "broken-route"
    broken.mkdir()
    (broken / "correction.json").write_text("{not json")
    assert "correct the route again" in correction_status(broken)["unreadable"]
    (broken / "correction.json").write_text('{"format": "other"}')
    assert "is not a correction" in correction_status(broken)["unreadable"]


def test_a_repeat_of_the_corrected_route_starts_on_and_follows_it(first_pass) -> None:
    site, run_id = first_pass
    if not (site / "routes" / "rc").is_dir():
        correct_route(site, "r", run_id, "rc")
    res = run_repeat(site, "rc", RepeatConfig(lidar_preset=LIDAR, seed=2))
    s = res.summary
    assert res.completed, s["stop_reason"]
    assert s["localization"]["mode"] == "metric"
    first = json.loads((site / "runs" / "r" / run_id / "summary.json").read_text())
    assert s["true_lateral_rmse_m"] < 0.08
    assert s["true_lateral_max_m"] < 0.20
    assert s["true_lateral_rmse_m"] < first["true_lateral_rmse_m"] + 0.01
    assert s["lateral_band95_coverage"] >= 0.9  # the corrected map declares its 10 cm
    assert evaluate_route(site, "rc").modality == "VirT&R corrected"
    # the forecast simulates the reconstruction taken into the route's metric frame: the
    # submaps (what the robot saw) and the simulated scans then agree, as the repeat found
    from virtr.forecast.site import run_forecast

    fc = run_forecast(site, "rc")
    assert "metric frame" in fc.mesh_source
    assert sum(st.quality == "weak" for st in fc.stretches) <= 1
    assert not any("no_return" in st.reasons for st in fc.stretches)


def test_bad_inputs_are_refused_and_nothing_is_half_written(first_pass) -> None:
    site, run_id = first_pass
    with pytest.raises(InputError, match="other than 'r'"):
        correct_route(site, "r", run_id, "r")
    with pytest.raises(DataError, match="holds no repeat run"):
        correct_route(site, "r", "repeat-999", "rx")
    with pytest.raises(InputError, match="invalid run id"):
        correct_route(site, "r", "../r/" + run_id, "rx")
    plain = run_repeat(site, "r", RepeatConfig(lidar_preset=LIDAR, seed=4, max_duration_s=3.0))
    with pytest.raises(DataError, match="recorded no metric map.*--record-map"):
        correct_route(site, "r", plain.run_id, "rx")
    assert not (site / "routes" / "rx").exists()
    if not (site / "routes" / "rc").is_dir():
        correct_route(site, "r", run_id, "rc")
    with pytest.raises(InputError, match="--overwrite"):
        correct_route(site, "r", run_id, "rc")
    with pytest.raises(DataError, match="taught by LiDAR"):
        correct_route(site, "rc", run_id, "rcc")
    with pytest.raises(Exception, match="map_error_sigma_m"):
        CorrectionConfig(map_error_sigma_m=-1.0)
    before = (site / "routes" / "rc" / "teach_path.csv").read_bytes()
    res = correct_route(site, "r", run_id, "rc", overwrite=True)  # the same again: replaced
    assert res.files["teach_path"].read_bytes() == before
    assert any((site / "backups").rglob("teach_path.csv"))  # the old one kept


def test_without_the_twin_s_mapping_no_truth_is_written(first_pass, tmp_path) -> None:
    """On a real site (no recon mapping) the route is corrected alike, with no true path."""
    import shutil

    site, run_id = first_pass
    real = tmp_path / "real"
    shutil.copytree(site, real, ignore=shutil.ignore_patterns("rc", "backups"))
    (real / "truth" / "recon_mapping.json").unlink()
    res = correct_route(real, "r", run_id, "rc")
    assert "true_path" not in res.files
    assert not (real / "truth" / "routes" / "rc").exists()
    # the same fit as on the twin site: the correction never reads the truth
    twin = load_correction(site / "routes" / "rc")
    np.testing.assert_allclose(res.fit.field.values, twin["field"].values, atol=1e-5)


def test_the_pass_s_affine_view_fits_only_what_its_path_spans() -> None:
    """A straight pass (along x, centimetres of noise across) gives the along-track scale and
    no across-track gradient: the least-squares fit set it to tens of per cent (a 20 m route's
    correction then went 28 cm the wrong way)."""
    from virtr.correct.route import AFFINE_SPAN_M, affine_from_pass

    rng = np.random.default_rng(3)
    x = np.linspace(-10.0, 10.0, 400)
    metric = np.column_stack([x + 5.0, 3.0 + 0.01 * rng.standard_normal(400), np.zeros(400)])
    M_true = np.array([[0.01, 0.0, 0.02], [0.002, 0.0, -0.03], [0.0, 0.0, 0.1]])  # scale 1 %
    X = np.column_stack([metric[:, :2], np.ones(400)])
    localized = metric + X @ M_true.T + 0.005 * rng.standard_normal((400, 3))
    M = affine_from_pass(metric, localized)
    spread2 = np.var(x)
    shrink = spread2 / (spread2 + AFFINE_SPAN_M**2)
    assert M[0, 0] == pytest.approx(0.01 * shrink, abs=5e-4)
    assert M[1, 0] == pytest.approx(0.002 * shrink, abs=5e-4)
    assert np.abs(M[:, 1]).max() < 1e-3  # across the path: held, not fitted to the noise
    centre = np.array([5.0, 3.0, 1.0])
    assert M @ centre == pytest.approx(M_true @ centre, abs=2e-3)  # the offset where it drove
    # a path that spans both directions gets both gradients
    theta = np.linspace(0, 2 * np.pi, 400)
    loop = np.column_stack([20 * np.cos(theta), 20 * np.sin(theta), np.zeros(400)])
    M2_true = np.array([[0.01, -0.004, 0.0], [0.004, 0.01, 0.0], [0.0, 0.0, 0.0]])
    M2 = affine_from_pass(loop, loop + np.column_stack([loop[:, :2], np.ones(400)]) @ M2_true.T)
    assert M2[:2, :2] == pytest.approx(M2_true[:2, :2] * 200 / (200 + AFFINE_SPAN_M**2), abs=1e-4)


def test_stretches_far_from_any_structure_are_flagged_as_interpolated() -> None:
    """Structure only beside the second half of a straight 60 m path: the first stretch has
    none within 10 m and is flagged; the distances are the horizontal ones to the nearest."""
    from virtr.core.types import TeachPath
    from virtr.correct.field import DisplacementField, FieldGrid
    from virtr.correct.route import distortion_stretches, structure_distance_m

    x = np.arange(0.0, 60.01, 0.5)
    T = np.tile(np.eye(4), (len(x), 1, 1))
    T[:, 0, 3] = x
    path = TeachPath(np.arange(len(x), dtype=np.int64) * 50_000_000, T)
    wall_x = np.arange(30.0, 60.01, 0.25)
    wall = np.column_stack([wall_x, np.full_like(wall_x, 4.0), np.full_like(wall_x, 1.0)])
    near = structure_distance_m(path, wall)
    assert near[x >= 30.0] == pytest.approx(4.0, abs=1e-9)
    assert near[0] == pytest.approx(np.hypot(30.0, 4.0), abs=1e-9)
    grid = FieldGrid.covering(T[:, :2, 3], 10.0, 20.0)
    identity = DisplacementField(grid, np.zeros((grid.num_nodes, 3)))
    rows = distortion_stretches(path, path, identity, near, observed_within_m=10.0)
    assert [r["interpolated"] for r in rows] == [True, False, False]
    assert rows[0]["structure_distance_max_m"] == pytest.approx(30.27, abs=0.01)
    assert rows[1]["structure_distance_max_m"] == pytest.approx(np.hypot(5.0, 4.0), abs=0.01)
    assert "interpolated" not in distortion_stretches(path, path, identity)[0]
    assert np.isinf(structure_distance_m(path, np.zeros((0, 3)))).all()
