"""The closed loop in the twin: LT&R teach of a short route, then repeats (with faults)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from virtr.core import path as P
from virtr.graph.store import GraphStore
from virtr.repeat.faults import ScanFaults
from virtr.repeat.loop import RepeatConfig, run_repeat
from virtr.teach.lidar_teach import LidarTeachConfig, teach_route_lidar
from virtr.world import WorldConfig, build_world, save_world

LIDAR = "os1-64-512"  # a lighter scan keeps the test quick; the benchmark uses OS1-128
ROUTE_M = 22.0


@pytest.fixture(scope="module")
def lidar_site(tmp_path_factory) -> tuple[Path, np.ndarray]:
    site = tmp_path_factory.mktemp("repeat") / "site"
    cfg = WorldConfig(ground_spacing_m=2.0, heightfield_resolution_m=0.25, facade_cell_m=2.0)
    world = build_world("parking", 0, cfg)
    save_world(world, site)
    dense = P.resample(world.default_route_xy_m, 0.5)
    wp = dense[P.cumulative_arc_length(dense) <= ROUTE_M]
    res = teach_route_lidar(site, "short", wp, LidarTeachConfig(lidar_preset=LIDAR))
    assert res.figures["odometry_failures"] == 0
    return site, wp


def test_lidar_teach_builds_a_lidar_teach_map(lidar_site) -> None:
    site, wp = lidar_site
    summary = json.loads((site / "routes" / "short" / "teach_path.json").read_text())
    fig = summary["provenance"]["figures"]
    assert fig["length_m"] == pytest.approx(ROUTE_M, abs=2.0)
    assert fig["odometry_drift_final_m"] < 0.25  # LiDAR odometry over ~20 m
    with GraphStore.open(site / "routes" / "short" / "graph.sqlite") as g:
        assert g.metadata["map_source"] == "lidar"
        n = g.counts()
        assert n["vertices"] >= ROUTE_M / 0.3 * 0.8 and n["submaps"] >= 10


def test_repeat_follows_the_taught_path(lidar_site) -> None:
    site, _ = lidar_site
    cfg = RepeatConfig(lidar_preset=LIDAR, seed=1)
    res = run_repeat(site, "short", cfg)
    s = res.summary
    assert res.completed, s["stop_reason"]
    assert s["localized_fraction"] > 0.9
    assert s["true_lateral_rmse_m"] < 0.10
    assert s["true_lateral_max_m"] < 0.30
    assert abs(s["estimated_lateral_rmse_m"] - s["true_lateral_rmse_m"]) < 0.08
    # self-assessment: the true error inside the robot's own 95 % band on most of the route,
    # and the LT&R map (metric, from the LiDAR odometry) found unstretched
    assert s["lateral_band95_coverage"] >= 0.9
    assert 0.02 <= s["sigma_lateral_median_m"] <= 0.15
    for stretch in s["map_distortion"]:
        assert abs(stretch["scale"] - 1.0) < 0.01, stretch
    with np.load(res.run_dir / "log.npz") as z:
        assert z["T_world_base_true"].shape[0] == s["num_scans"]
        assert np.all(z["status"] == 0)
    with GraphStore.open(site / "routes" / "short" / "graph.sqlite") as g:
        runs = [r["run_id"] for r in g.runs()]
        assert res.run_id in runs
        assert len(g.vertices(res.run_id)) > 0.8 * ROUTE_M / 0.3


def test_silent_lidar_and_bad_scans_never_drive_blind(lidar_site) -> None:
    site, _ = lidar_site
    cfg = RepeatConfig(lidar_preset=LIDAR, seed=2, append_to_graph=False)
    # short faults: NaN points, an empty scan, stamps out of order, 0.4 s of silence
    faults = ScanFaults(
        nonfinite=(30, 31),
        empty=(40,),
        duplicate_stamp=(50,),
        backwards_stamp=(60,),
        silent=tuple(range(70, 74)),
    )
    res = run_repeat(site, "short", cfg, run_id="faults-short", faults=faults)
    assert res.completed, res.summary["stop_reason"]
    assert res.summary["odometry_failures"] >= 3
    assert res.summary["lidar_gaps_s"], "the 0.4 s silence must be logged"
    assert res.summary["true_lateral_rmse_m"] < 0.15
    # a long silence: the robot holds still and the supervisor stops it
    res = run_repeat(
        site, "short", cfg, run_id="faults-long", faults=ScanFaults(silent=tuple(range(50, 100)))
    )
    assert not res.completed
    assert "lost" in res.stop_reason
    with np.load(res.run_dir / "log.npz") as z:
        true_xy = z["T_world_base_true"][:, :2, 3]
    assert P.arc_length(true_xy) < ROUTE_M * 0.8


def test_repeat_config_checks_the_compute_latency() -> None:
    from virtr.core.errors import InputError

    assert RepeatConfig().compute_latency_s == pytest.approx(0.1)  # one LiDAR period
    for bad in (-0.05, 2.0):
        with pytest.raises(InputError, match="compute_latency_s"):
            RepeatConfig(compute_latency_s=bad)


def test_repeat_command_passes_latency_and_lidar_options(lidar_site, capsys) -> None:
    from virtr.cli.main import main

    site, _ = lidar_site
    argv = ["repeat", "--site", str(site), "--route", "short", "--lidar", LIDAR, "--no-graph"]
    code = main(
        [*argv, "--max-duration", "6", "--compute-latency", "0", "--lidar-in-process"]
        + ["--command-delay", "0.15"]
    )
    assert code == 2  # stopped by the time limit, not completed
    out = capsys.readouterr().out
    assert "NOT completed: timeout after 6 s" in out
    run_dir = Path(out.strip().splitlines()[-1].split("-> ")[-1])
    cfg = json.loads((run_dir / "config.json").read_text())
    assert cfg["compute_latency_s"] == 0.0 and cfg["lidar_process"] is False
    assert cfg["tracker"]["command_delay_s"] == 0.15
    s = json.loads((run_dir / "summary.json").read_text())
    assert 50 <= s["num_scans"] <= 61  # 10 Hz for 6 s
    # auto: a LiDAR (LT&R) map is metric: rigid registration fused with the odometry,
    # recorded with its reason in the summary and resolved in config.json
    assert s["localization"]["mode"] == "metric" and "LiDAR" in s["localization"]["reason"]
    assert cfg["localization"] == "auto" and cfg["estimator"]["chain"]["deformation"] is None
    assert cfg["estimator"]["chain"]["fuse_odometry"] is True


def test_repeat_command_rigid_localization_and_map_sigma(lidar_site, capsys) -> None:
    from virtr.cli.main import main

    site, _ = lidar_site
    argv = ["repeat", "--site", str(site), "--route", "short", "--lidar", LIDAR, "--no-graph"]
    code = main([*argv, "--max-duration", "3", "--localization", "rigid", "--map-sigma", "0.2"])
    assert code == 2
    run_dir = Path(capsys.readouterr().out.strip().splitlines()[-1].split("-> ")[-1])
    chain = json.loads((run_dir / "config.json").read_text())["estimator"]["chain"]
    assert chain["deformation"] is None and chain["fuse_odometry"] is False
    assert chain["registration"]["distance_scale_m"] is None
    assert chain["map_error_sigma_m"] == pytest.approx(0.2)
    with np.load(run_dir / "log.npz") as z:
        sig = z["sigma_lateral_m"]
        assert np.all(np.isnan(sig))  # the paper's localization reports no uncertainty
        assert np.all(z["strain_map"] == 0)
