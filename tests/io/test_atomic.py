"""Atomic writers leave the old file or the new one, never a half-written file."""

import json

import numpy as np
import pytest

from virtr.io.atomic import atomic_dir, atomic_open, write_json, write_npz


def test_failed_write_keeps_old_file(tmp_path):
    p = tmp_path / "a.json"
    write_json(p, {"v": 1})
    with pytest.raises(RuntimeError), atomic_open(p) as f:
        f.write('{"v": 2, "half')
        raise RuntimeError("killed")
    assert json.loads(p.read_text()) == {"v": 1}
    assert sorted(x.name for x in tmp_path.iterdir()) == ["a.json"]


def test_json_numpy_and_nan_rejected(tmp_path):
    p = write_json(tmp_path / "b.json", {"a": np.arange(3), "s": np.float32(1.5)})
    assert json.loads(p.read_text()) == {"a": [0, 1, 2], "s": 1.5}
    with pytest.raises(ValueError):
        write_json(tmp_path / "c.json", {"x": float("nan")})
    assert not (tmp_path / "c.json").exists()


def test_npz_round_trip(tmp_path):
    p = write_npz(tmp_path / "h.npz", z=np.ones((3, 2)))
    np.testing.assert_array_equal(np.load(p)["z"], np.ones((3, 2)))


def test_atomic_dir_replaces_whole_folder(tmp_path):
    d = tmp_path / "out"
    with atomic_dir(d) as t:
        (t / "x.txt").write_text("1")
    with pytest.raises(RuntimeError), atomic_dir(d) as t:
        (t / "y.txt").write_text("2")
        raise RuntimeError("killed")
    assert sorted(x.name for x in d.iterdir()) == ["x.txt"]
    with atomic_dir(d) as t:
        (t / "z.txt").write_text("3")
    assert sorted(x.name for x in d.iterdir()) == ["z.txt"]
    assert sorted(x.name for x in tmp_path.iterdir()) == ["out"]
