"""Every result type saves to JSON atomically and loads back as itself."""

import json

import numpy as np
import pytest
from evaluate_synth import straight

from virtr.core.errors import DataError
from virtr.evaluate.lateral import LateralErrorResult, lateral_error, repeat_deviation
from virtr.evaluate.markers import MarkerErrorResult, marker_error
from virtr.evaluate.pose_error import PoseErrorResult, ape, rpe
from virtr.evaluate.result import RESULT_FORMAT, Result


def _results():
    teach = straight(20.0, 201)
    T = np.repeat(np.eye(4)[None], 6, axis=0)
    T[:, 0, 3] = [0, 1, 2, 3, 3, 3]
    T[:, 1, 3] = [0, 0, 0, 1, 2, 3]
    E = T.copy()
    E[:, 2, 3] += 0.1
    a = lateral_error(teach, teach + [0.0, 0.1], route="r", name="a")
    b = lateral_error(teach, teach + [0.0, -0.1], route="r", name="b")
    return [
        a,
        repeat_deviation(a, b),
        marker_error([1.0, 1.0], [[1.1, np.nan]], route="r"),
        ape(T, E, alignment="se3"),
        rpe(T, E, delta=2, all_pairs=True),
    ]


@pytest.mark.parametrize("k", range(5))
def test_round_trip(tmp_path, k):
    r = _results()[k]
    f = r.save(tmp_path / "sub" / "result.json")
    back = Result.load(f)
    assert type(back) is type(r)
    for name, v in vars(r).items():
        w = getattr(back, name)
        if isinstance(v, np.ndarray):
            assert w.dtype == v.dtype and w.shape == v.shape
            np.testing.assert_array_equal(w, v)  # NaN == NaN here
        else:
            assert w == v, name
    assert type(back).load(f).stats == r.stats
    assert json.loads(f.read_text())["format"] == RESULT_FORMAT
    assert not [p for p in f.parent.iterdir() if p.name.startswith(".")]  # no temporaries


def test_load_refuses_the_wrong_kind_and_bad_files(tmp_path):
    f = _results()[2].save(tmp_path / "m.json")
    assert isinstance(MarkerErrorResult.load(f), MarkerErrorResult)
    with pytest.raises(DataError, match="not a LateralErrorResult"):
        LateralErrorResult.load(f)
    with pytest.raises(DataError):
        PoseErrorResult.load(tmp_path / "missing.json")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(DataError):
        Result.load(tmp_path / "bad.json")
    (tmp_path / "other.json").write_text(json.dumps({"format": "x"}))
    with pytest.raises(DataError, match="not a virtr evaluation result"):
        Result.load(tmp_path / "other.json")
    d = json.loads(f.read_text())
    del d["fields"]["route"]
    (tmp_path / "old.json").write_text(json.dumps(d))
    with pytest.raises(DataError, match="missing"):
        Result.load(tmp_path / "old.json")
