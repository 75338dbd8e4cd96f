"""A failing stage or repeat is recorded and reported; the rest of the experiment runs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import virtr.evaluate.outputs as outputs
import virtr.evaluate.runs as runs
import virtr.experiment.runner as runner
from virtr.core.errors import DataError, SimulationError
from virtr.experiment.runner import FAILED, ExperimentConfig, run_experiment


@pytest.fixture
def stubbed(monkeypatch):
    """Stages that only record their calls; the LT&R teach fails; virtr repeat-002 fails."""
    calls: list[str] = []

    def stage(name):
        def fn(*_args):
            calls.append(name)
            return {"ok": 1}

        return fn

    def ltr_teach(*_args):
        calls.append("ltr_teach")
        raise DataError("LT&R teach: the odometry refused 11 sweeps in a row")

    def one_repeat(site, route, run_id, rcfg):
        calls.append(f"{route}/{run_id}")
        if run_id == "repeat-002":
            raise SimulationError("physics diverged")
        return {}

    for name in ("world", "reconstruct", "virtual_teach"):
        monkeypatch.setattr(runner, f"_{name}", stage(name))
    monkeypatch.setattr(runner, "_ltr_teach", ltr_teach)
    monkeypatch.setattr(runner, "_one_repeat", one_repeat)
    monkeypatch.setattr(runs, "evaluate_route", lambda site, route, label: (route, label))
    written = {}

    def write_evaluation(evaluations, out, title="", notes=()):
        written.update(evaluations=evaluations, notes=list(notes))
        return Path(out) / "report.html"

    monkeypatch.setattr(outputs, "write_evaluation", write_evaluation)
    return calls, written


def test_a_failed_teach_skips_its_route_and_is_reported(tmp_path, stubbed) -> None:
    calls, written = stubbed
    cfg = ExperimentConfig(presets=("grassy",), repeats=(2,), workers=1)
    run_experiment(tmp_path, cfg)
    assert calls == [
        "world", "reconstruct", "virtual_teach", "ltr_teach",
        "virtr/repeat-001", "virtr/repeat-002",
    ]  # fmt: skip
    assert written["evaluations"] == [("virtr", "grassy")]  # no LT&R row
    notes = written["notes"]
    assert any("ltr_teach FAILED" in n and "11 sweeps" in n for n in notes)
    assert any("virtr/repeat-002 FAILED" in n and "physics diverged" in n for n in notes)
    state = json.loads((tmp_path / "grassy" / "experiment.json").read_text())
    assert set(state[FAILED]) == {"ltr_teach", "virtr/repeat-002"}
    assert "virtr/repeat-001" in state and "ltr_teach" not in state
    # a rerun retries only what failed (the repeat's run folder is still missing)
    calls.clear()
    run_experiment(tmp_path, cfg)
    assert calls == ["ltr_teach", "virtr/repeat-001", "virtr/repeat-002"]


def test_nothing_to_evaluate_is_an_error_that_says_why(tmp_path, stubbed, monkeypatch) -> None:
    def broken_world(*_args):
        raise DataError("unknown terrain")

    monkeypatch.setattr(runner, "_world", broken_world)
    with pytest.raises(DataError, match="nothing to evaluate.*world FAILED.*unknown terrain"):
        run_experiment(tmp_path, ExperimentConfig(presets=("parking",), repeats=(1,), workers=1))
