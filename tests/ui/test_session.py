"""The teach session without a browser: recording, dead man, bad input, drafts, saving."""

from __future__ import annotations

import doctest
import json

import numpy as np
import pytest

from virtr.core.errors import InputError
from virtr.teach.pathfile import read_teach_path
from virtr.ui import probe, protocol, recorder
from virtr.ui.config import DriveConfig
from virtr.ui.session import DRAFT_FILE, TeachSession
from virtr.world.model import Heightfield


@pytest.mark.parametrize("module", [protocol, recorder, probe])
def test_docstring_examples(module):
    assert doctest.testmod(module, optionflags=doctest.ELLIPSIS).failed == 0


def _flat(n: int = 161, res: float = 0.25) -> Heightfield:
    z = np.zeros((n, n))
    return Heightfield(np.array([-20.0, -20.0]), res, z, z.copy())


def _session(tmp_path, coverage=None, **kw) -> TeachSession:
    return TeachSession(tmp_path, _flat(), coverage, "r1", start_pose=(-10.0, 0.0, 0.0), **kw)


def _drive(s: TeachSession, v: float, w: float, seconds: float) -> None:
    """Send the command at 20 Hz, as the page does, and tick the physics."""
    per = s.config.every(20.0)
    for k in range(int(round(seconds * s.config.physics_rate_hz))):
        if k % per == 0:
            s.handle(json.dumps({"type": "cmd", "v": v, "w": w}))
        s.tick()


def _errors(s: TeachSession) -> list[dict]:
    return [m for m in s.drain() if m["type"] == "error"]


def test_record_pause_resume_undo_save_roundtrip(tmp_path):
    s = _session(tmp_path)
    s.handle('{"type": "record", "action": "start"}')
    _drive(s, 1.0, 0.0, 3.0)
    x_pause = s.sim.T_map_base[0, 3]
    n1 = s.recorder.num_samples
    assert n1 == pytest.approx(61, abs=1) and x_pause > -10.0 + 2.5
    s.handle('{"type": "record", "action": "pause"}')
    _drive(s, 1.0, 0.0, 1.0)  # frozen while paused
    assert s.sim.T_map_base[0, 3] == pytest.approx(x_pause, abs=1e-6)
    assert s.recorder.num_samples == n1
    s.handle('{"type": "record", "action": "resume"}')
    _drive(s, 1.0, 0.5, 2.0)
    assert s.recorder.segment_sizes[0] == n1 and s.recorder.num_samples > n1 + 30
    s.handle('{"type": "record", "action": "undo"}')  # back to where segment 2 began
    assert s.recorder.state == "paused" and s.recorder.num_samples == n1
    assert s.sim.T_map_base[0, 3] == pytest.approx(x_pause, abs=0.02)
    s.handle('{"type": "record", "action": "resume"}')
    _drive(s, 1.0, 0.0, 2.0)
    _drive(s, 0.0, 0.0, 2.0)
    dist = s.recorder.distance_m
    assert not _errors(s)
    s.handle('{"type": "save", "route": "r1"}')
    out = s.drain()
    saved = [m for m in out if m["type"] == "saved"]
    assert saved, out
    tp = read_teach_path(tmp_path / "routes" / "r1" / "teach_path.csv")  # validates gaps/jumps
    np.testing.assert_allclose(np.diff(tp.stamps_ns), 50_000_000)
    step = np.linalg.norm(np.diff(tp.xy_m, axis=0), axis=1)
    assert step.max() < 1.6 * 0.05 + 1e-3  # continuous: no jump at the joins
    assert step.sum() == pytest.approx(dist, rel=1e-6)
    assert saved[0]["figures"]["num_poses"] == len(tp.stamps_ns)
    meta = json.loads((tmp_path / "routes" / "r1" / "summary.json").read_text())
    assert meta["command"] == "teach drive" and meta["figures"]["drivable"]
    assert s.recorder.state == "idle"  # ready for the next route without a restart
    s.handle('{"type": "record", "action": "start", "route": "r2"}')
    _drive(s, 1.0, 0.0, 1.0)
    s.handle('{"type": "save", "route": "r2"}')
    assert (tmp_path / "routes" / "r2" / "teach_path.csv").is_file()


def test_dead_man_and_slew_limit(tmp_path):
    s = _session(tmp_path)
    s.handle('{"type": "cmd", "v": 1, "w": 0}')
    for _ in range(40):  # 0.4 s: ramping at 1 m/s^2
        s.tick()
    assert s.state()["cmd"][0] == pytest.approx(0.4, abs=0.02)
    for _ in range(300):  # no command for 3 s: stopped
        s.tick()
    st = s.state()
    assert st["cmd"] == [0.0, 0.0] and abs(st["v_mps"]) < 0.05


@pytest.mark.parametrize(
    "text, what",
    [
        ("not json", "not JSON"),
        ("[1, 2]", "JSON object"),
        ('{"type": "fly"}', "unknown message type"),
        ('{"type": "cmd", "v": 2, "w": 0}', "outside"),
        ('{"type": "cmd", "v": NaN, "w": 0}', "finite"),
        ('{"type": "cmd", "v": "1", "w": 0}', "finite"),
        ('{"type": "cmd", "v": 1, "w": 0, "x": 1}', "unknown field"),
        ('{"type": "record", "action": "rm -rf"}', "record action"),
        ('{"type": "save", "route": "../../etc"}', "route name"),
        ('{"type": "save", "route": "/etc/passwd"}', "route name"),
        ('{"type": "save", "route": "a/b"}', "route name"),
        ('{"type": "save", "route": "r", "force": "yes"}', "true or false"),
        ('{"type": "record", "action": "start", "route": ".hidden"}', "route name"),
        ('{"type": "cmd", "v": 0.5, "w": 0, "pad": "' + "x" * 5000 + '"}', "exceeds"),
        (b"\xff\xfe", "not JSON"),
    ],
)
def test_malformed_messages_are_rejected_and_the_session_lives(tmp_path, text, what):
    s = _session(tmp_path)
    s.handle(text)
    errs = _errors(s)
    assert len(errs) == 1 and what in errs[0]["message"] and errs[0]["code"] == "bad_message"
    s.handle('{"type": "cmd", "v": 1, "w": 0}')
    s.tick()
    assert s.state()["cmd"][0] > 0 and not _errors(s)
    assert not (tmp_path / "routes").exists() or not any(tmp_path.parent.glob("etc"))


def test_refused_actions_answer_with_an_error(tmp_path):
    s = _session(tmp_path)
    for msg in ('{"type": "record", "action": "pause"}', '{"type": "record", "action": "undo"}',
                '{"type": "save", "route": "r1"}'):  # fmt: skip
        s.handle(msg)
        assert [e["code"] for e in _errors(s)] == ["refused"]
    s.handle('{"type": "record", "action": "start"}')
    s.handle('{"type": "reset"}')  # not while recording
    assert _errors(s)[0]["code"] == "refused"
    s.handle('{"type": "ping", "t": 12.5}')
    assert {"type": "pong", "t": 12.5} in s.drain()


def test_disconnect_keeps_a_draft_that_reloads(tmp_path):
    s = _session(tmp_path)
    s.handle('{"type": "record", "action": "start", "route": "half"}')
    _drive(s, 1.0, 0.2, 2.0)
    n = s.recorder.num_samples
    draft = s.disconnect()
    assert draft == tmp_path / "routes" / "half" / DRAFT_FILE
    assert s.recorder.state == "paused" and s.recorder.num_samples == n  # kept in memory too
    assert len(read_teach_path(draft).stamps_ns) == n
    s2 = _session(tmp_path)
    assert s2.resume_draft("half") and s2.recorder.num_samples == n
    np.testing.assert_allclose(s2.sim.T_map_base[:2, 3], s.sim.T_map_base[:2, 3], atol=0.02)
    s2.handle('{"type": "record", "action": "resume"}')
    _drive(s2, 1.0, 0.0, 1.0)
    s2.handle('{"type": "save", "route": "half"}')
    assert (tmp_path / "routes" / "half" / "teach_path.csv").is_file()
    assert not draft.exists()  # the draft is gone once saved
    assert _session(tmp_path).disconnect() is None  # nothing recorded: no draft


def test_save_checks_traversability_and_overwrite(tmp_path):
    cov = np.ones((161, 161), dtype=bool)
    cov[:, 48:] = False  # nothing reconstructed beyond x = -8 m
    s = _session(tmp_path, coverage=cov, config=DriveConfig(min_save_samples=5))
    s.handle('{"type": "record", "action": "start"}')
    _drive(s, 1.0, 0.0, 4.0)
    assert s.state()["coverage_warning"]
    s.handle('{"type": "save", "route": "blocked"}')
    errs = _errors(s)
    assert errs and "outside the reconstruction" in errs[0]["message"]
    assert not (tmp_path / "routes" / "blocked").exists() and s.recorder.num_samples > 0
    s.handle('{"type": "save", "route": "blocked", "force": true}')
    assert not _errors(s) and (tmp_path / "routes" / "blocked" / "teach_path.csv").is_file()
    s.handle('{"type": "record", "action": "start"}')
    _drive(s, -1.0, 0.0, 1.0)
    s.handle('{"type": "save", "route": "blocked", "force": true}')
    assert "already has a teach path" in _errors(s)[0]["message"]
    s.handle('{"type": "save", "route": "blocked", "force": true, "overwrite": true}')
    assert not _errors(s)


def test_marks_give_the_tyre_ruler_and_are_saved(tmp_path):
    tyre = probe.rear_right_tyre_edge_base_m()
    marks = (np.array([7, 8]), np.array([[-6.0, -1.2], [30.0, 30.0]]))
    s = _session(tmp_path, marks=marks)
    s.handle('{"type": "record", "action": "start"}')
    _drive(s, 1.0, 0.0, 4.0)
    s.refresh_probe()
    r = s.state()["ruler"]
    T = s.sim.T_map_base
    assert r["marker_id"] == 7
    expect = T[:2, :2].T @ (marks[1][0] - T[:2, 3])  # the mark in base_link
    assert r["offset_m"] == pytest.approx(expect[1] - tyre[1], abs=1e-3)
    assert r["offset_m"] == pytest.approx(-1.2 + 0.56 + 0.125, abs=0.05)
    _drive(s, 0.0, 0.0, 1.5)
    s.handle('{"type": "save", "route": "m"}')
    d = tmp_path / "routes" / "m"
    assert (d / "virtual_ruler.csv").is_file()
    rows = (d / "tyre_ruler.csv").read_text().splitlines()
    assert rows[0].startswith("marker_id") and rows[1].startswith("7,")
    assert float(rows[1].split(",")[5]) == pytest.approx(-0.515, abs=0.05)


def test_recorder_unit():
    rec = recorder.Recorder(max_samples=3)
    T = np.eye(4)
    with pytest.raises(InputError):
        rec.undo()
    rec.start(T)
    assert rec.add(T) and rec.add(T) and not rec.add(T)  # full at 3
    assert rec.undo()[0, 0] == 1.0 and rec.state == "idle"
    with pytest.raises(InputError):
        rec.teach_path(20.0)
