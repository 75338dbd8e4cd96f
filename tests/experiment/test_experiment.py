"""The reduced experiment end to end (short route, light LiDAR), resume, and evaluate's checks."""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import pytest

from virtr.cli.main import main
from virtr.core.config import replace_checked
from virtr.core.errors import ConfigError, DataError, InputError
from virtr.evaluate.runs import evaluate_route
from virtr.experiment.runner import ExperimentConfig, run_experiment
from virtr.repeat import RECORD_MAP_VOXEL_M
from virtr.repeat.loop import RepeatConfig

CFG = ExperimentConfig(
    route_length_m=20.0,
    repeats=(2,),
    corrected=True,
    workers=2,
    repeat=replace_checked(RepeatConfig(), lidar_preset="os1-64-512"),
)


@pytest.fixture(scope="module")
def experiment(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("exp")
    run_experiment(out, CFG)
    return out


def test_tables_report_and_targets(experiment: Path) -> None:
    rows = json.loads((experiment / "evaluation" / "table_ii.json").read_text())["rows"]
    by = {r["modality"]: r for r in rows}
    assert set(by) == {"VirT&R", "LT&R", "VirT&R corrected"}
    assert all(r["route"] == "parking" for r in rows)
    assert by["VirT&R"]["meas_rmse_cm"] <= 15.0 and by["VirT&R"]["meas_max_cm"] <= 35.0
    assert by["LT&R"]["meas_rmse_cm"] <= 8.0
    # the corrected route: re-taught from repeat-001's metric map, localized metrically
    assert by["VirT&R corrected"]["completed"] == "2/2"
    assert by["VirT&R corrected"]["meas_rmse_cm"] <= 15.0
    site = experiment / "parking"
    assert (site / "runs" / "virtr" / "repeat-001" / "metric_map.ply").is_file()
    assert not (site / "runs" / "virtr" / "repeat-002" / "metric_map.ply").exists()
    correction = json.loads((site / "routes" / "virtr-corrected" / "correction.json").read_text())
    assert correction["corrected_from"] == {"route": "virtr", "run": "repeat-001"}
    stages = json.loads((site / "experiment.json").read_text())
    assert stages["correction"]["fit"]["horizontal_fraction"] > 0.02
    t1 = json.loads((experiment / "evaluation" / "table_i.json").read_text())["rows"]
    assert t1[0]["repeats"] == 6 and t1[0]["teach_distance_m"] == pytest.approx(20.0, abs=2.0)
    html = (experiment / "evaluation" / "report.html").read_text()
    assert "VirT&amp;R" in html and html.count("data:image/png;base64") >= 5
    ev = json.loads((experiment / "evaluation" / "evaluation.json").read_text())
    assert ev["routes"]["virtr"]["markers"] is not None
    assert ev["routes"]["virtr"]["trust_gap_cm"] is not None


def test_resume_skips_finished_stages(experiment: Path) -> None:
    stages = (experiment / "parking" / "experiment.json").read_text()
    t0 = time.perf_counter()
    run_experiment(experiment, CFG)
    assert time.perf_counter() - t0 < 60  # nothing but the evaluation is redone
    assert (experiment / "parking" / "experiment.json").read_text() == stages


def test_evaluate_refuses_mixed_or_partial_runs(experiment: Path, tmp_path: Path) -> None:
    site = tmp_path / "site"
    shutil.copytree(experiment / "parking", site)
    # a run of another route in this route's folder
    shutil.copytree(site / "runs" / "ltr" / "repeat-001", site / "runs" / "virtr" / "repeat-009")
    with pytest.raises(DataError, match="belongs to route 'ltr'"):
        evaluate_route(site, "virtr")
    shutil.rmtree(site / "runs" / "virtr" / "repeat-009")
    (site / "runs" / "virtr" / "repeat-002" / "log.npz").unlink()
    with pytest.raises(DataError, match="partial"):
        evaluate_route(site, "virtr")
    with pytest.raises(DataError, match="no teach path"):
        evaluate_route(site, "nope")
    shutil.rmtree(site / "runs" / "ltr")
    with pytest.raises(DataError, match="no runs"):
        evaluate_route(site, "ltr")
    assert main(["evaluate", "--site", str(site), "--route", "virtr"]) == 2


def test_markers_required_but_absent(experiment: Path, tmp_path: Path, monkeypatch) -> None:
    import virtr.teach.ruler as ruler

    site = tmp_path / "site"
    shutil.copytree(experiment / "parking", site)

    def no_marks(*_args):  # a world without markings (editing world.json makes runs stale)
        raise DataError("the world has no ground markings")

    monkeypatch.setattr(ruler, "load_marks", no_marks)
    with pytest.raises(InputError, match="no ground markings"):
        evaluate_route(site, "ltr", require_markers=True)


def test_runs_stopped_before_any_marking_give_a_partial_report(
    experiment: Path, tmp_path: Path
) -> None:
    import numpy as np

    site = tmp_path / "site"
    shutil.copytree(experiment / "parking", site)
    for run in ("repeat-001", "repeat-002"):  # both stopped within their first metre
        log = site / "runs" / "virtr" / run / "log.npz"
        with np.load(log) as z:
            arrays = {k: z[k][:5] for k in z.files}
        np.savez(log, **arrays)
        summary = site / "runs" / "virtr" / run / "summary.json"
        s = json.loads(summary.read_text())
        summary.write_text(json.dumps(s | {"completed": False, "stop_reason": "lost"}))
    ev = evaluate_route(site, "virtr")
    assert ev.markers is None  # no marker error, and no exception
    assert {h["markings_reached"] for h in ev.health.values()} == {0}
    assert (
        main(["evaluate", "--site", str(site), "--route", "virtr", "--out", str(tmp_path / "e")])
        == 0
    )
    report = (tmp_path / "e" / "report.html").read_text()
    assert "NOT completed (lost)" in report and "reached 0 markings" in report
    rows = json.loads((tmp_path / "e" / "table_ii.json").read_text())["rows"]
    assert rows[0]["completed"] == "0/2"  # the row is marked: its repeats stopped early


def test_cli_evaluate_labels(experiment: Path, capsys) -> None:
    out = experiment / "eval2"
    rc = main(
        [
            "evaluate",
            "--site",
            str(experiment / "parking"),
            "--route",
            "virtr=P",
            "--route",
            "ltr=P",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    text = capsys.readouterr().out
    assert "VirT&R" in text and "LT&R" in text and (out / "report.html").is_file()


def test_weak_localization_stretches() -> None:
    import numpy as np

    from virtr.evaluate.runs import weak_stretches_m

    status = np.array([0, 1, 1, 1, 0, 0, 2, 2, 0, 1, 1, 1, 1])
    s = np.arange(len(status)) * 0.3
    assert weak_stretches_m(status, s) == [(0.3, 0.9), (2.7, 3.6)]
    assert weak_stretches_m(np.zeros(5, int), s[:5]) == []


def test_routes_and_stages_follow_the_modalities(tmp_path: Path) -> None:
    """LT&R alone builds no reconstruction and no virtual teach; VirT&R alone no LT&R teach."""
    from virtr.experiment.runner import SitePlan, experiment_routes

    assert experiment_routes(ExperimentConfig(ltr=False, corrected=True)) == (
        ("virtr", "virtr-corrected"),
        ("world", "reconstruction", "virtual_teach", "first_pass", "correction"),
    )
    with pytest.raises(ConfigError, match="keep VirT&R"):
        ExperimentConfig(virtual=False, corrected=True)
    both = experiment_routes(ExperimentConfig())
    assert both == (("virtr", "ltr"), ("world", "reconstruction", "virtual_teach", "ltr_teach"))
    assert experiment_routes(ExperimentConfig(virtual=False)) == (("ltr",), ("world", "ltr_teach"))
    assert experiment_routes(ExperimentConfig(ltr=False)) == (
        ("virtr",),
        ("world", "reconstruction", "virtual_teach"),
    )
    cfg = ExperimentConfig(virtual=False)
    routes, stages = experiment_routes(cfg)
    plan = SitePlan(tmp_path / "parking", "parking", cfg, stages, routes, 3)
    plan.state.mark("world", {"route_length_m": 20.0})
    assert plan.stage_job("reconstruction") is None and plan.stage_job("virtual_teach") is None
    assert plan.stage_job("ltr_teach") is not None
    plan.state.mark("ltr_teach", {})
    assert [j.key for j in plan.repeat_jobs()] == [f"ltr/repeat-00{k}" for k in (1, 2, 3)]


def test_corrected_stages_wait_for_the_first_pass(tmp_path: Path) -> None:
    """The correction waits for the first pass, which is the VirT&R route's repeat-001 (not
    repeated again); the corrected route is repeated once the correction is done."""
    from virtr.experiment.runner import SitePlan, experiment_routes

    cfg = ExperimentConfig(ltr=False, corrected=True)
    routes, stages = experiment_routes(cfg)
    plan = SitePlan(tmp_path / "parking", "parking", cfg, stages, routes, 2)
    for stage in ("world", "reconstruction"):
        plan.state.mark(stage, {})
    assert plan.stage_job("first_pass") is None and plan.stage_job("correction") is None
    plan.state.mark("virtual_teach", {})
    first_pass = plan.stage_job("first_pass")
    assert first_pass is not None and plan.stage_job("correction") is None
    assert (first_pass.route, first_pass.run_id) == ("virtr", "repeat-001")  # a repeat's outputs
    assert first_pass.args[2].record_map_voxel_m == RECORD_MAP_VOXEL_M
    assert first_pass.args[2].seed == cfg.seed + 1  # as the route's repeat-001 would be
    first = tmp_path / "parking" / "runs" / "virtr" / "repeat-001"
    first.mkdir(parents=True)
    (first / "summary.json").write_text("{}")
    plan.state.mark("first_pass", {})
    assert plan.stage_job("correction").reads == ("virtr/repeat-001",)
    assert [j.key for j in plan.repeat_jobs()] == ["virtr/repeat-002"]
    plan.state.mark("correction", {})
    assert [j.key for j in plan.repeat_jobs()] == [
        "virtr/repeat-002",
        "virtr-corrected/repeat-001",
        "virtr-corrected/repeat-002",
    ]
    seeds = {j.key: j.args[2].seed for j in plan.repeat_jobs()}
    assert seeds["virtr/repeat-002"] == seeds["virtr-corrected/repeat-002"] == cfg.seed + 2


def test_paper_subset_keeps_the_papers_repeats_and_order() -> None:
    from virtr.cli.experiment_cmd import paper_subset

    assert paper_subset(None) == (("parking", "dome", "campus", "grassy"), (10, 10, 10, 5))
    assert paper_subset(["grassy", "campus"]) == (("campus", "grassy"), (10, 5))
    with pytest.raises(InputError, match="twice"):
        paper_subset(["dome", "dome"])


def test_a_refused_virtual_teach_says_how_to_force_it(tmp_path: Path, monkeypatch) -> None:
    """The drivability check's refusal names the experiment's own flag, and --force-teach
    reaches the teach."""
    import virtr.teach.pilot as pilot
    from virtr.cli.experiment_cmd import experiment_config
    from virtr.cli.main import build_parser
    from virtr.experiment import runner
    from virtr.teach.pilot import NotDrivableError

    forced = []

    def refuse(*_args, force: bool = False, **_kw):
        forced.append(force)
        raise NotDrivableError("route 'virtr' cannot be driven over the reconstruction")

    monkeypatch.setattr(pilot, "teach_route", refuse)
    monkeypatch.setattr(runner, "_route_xy", lambda *_a: None)
    with pytest.raises(NotDrivableError, match="--force-teach"):
        runner._virtual_teach(tmp_path, ExperimentConfig())
    args = build_parser().parse_args(["experiment", "--out", str(tmp_path), "--force-teach"])
    cfg = experiment_config(args, ("parking",), (1,))
    assert cfg.teach_force
    with pytest.raises(NotDrivableError):
        runner._virtual_teach(tmp_path, cfg)
    assert forced == [False, True]


def test_a_forced_teach_that_stopped_short_is_noted(tmp_path: Path) -> None:
    from virtr.experiment.runner import SitePlan, _partial_teach_notes

    plan = SitePlan(tmp_path / "dome", "dome", ExperimentConfig(), repeats=1)
    plan.state.mark("world", {"route_length_m": 150.0})
    plan.state.mark("virtual_teach", {"completed": True, "length_m": 149.0})
    assert _partial_teach_notes(plan) == []
    plan.state.mark("virtual_teach", {"completed": False, "length_m": 34.0})
    (note,) = _partial_teach_notes(plan)
    assert "stopped after 34 m of the 150 m route" in note
