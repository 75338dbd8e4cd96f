"""Teach-path files round-trip exactly and every bad row is named by its line."""

import numpy as np
import pytest

from virtr.core import se3
from virtr.core.errors import DataError
from virtr.core.types import TeachPath
from virtr.io.rosbag import BagWriter
from virtr.teach import (
    import_bag,
    read_path,
    read_reference_csv,
    read_teach_path,
    read_teach_path_meta,
    read_tum,
    write_reference_csv,
    write_teach_path,
    write_tum,
)


def _path(n: int = 200, seed: int = 0, t0_ns: int = 1_700_000_000_123_456_789) -> TeachPath:
    """A 20 Hz wavy 3-D drive at ~1 m/s with roll and pitch, far from the origin."""
    rng = np.random.default_rng(seed)
    xi = np.zeros((n - 1, 6))
    xi[:, 0] = 0.05
    xi[:, 3:] = rng.normal(0, [0.003, 0.003, 0.02], (n - 1, 3))
    T0 = se3.pose_from_xyz_yaw(512.25, -88.5, 101.3, 0.7)
    return TeachPath.from_relative(t0_ns + 50_000_000 * np.arange(n), T0, se3.exp(xi))


def _same(a: TeachPath, b: TeachPath, tol: float = 1e-9) -> None:
    np.testing.assert_array_equal(a.stamps_ns, b.stamps_ns)
    np.testing.assert_allclose(a.T_map_base, b.T_map_base, atol=tol, rtol=0)


def test_native_round_trip(tmp_path):
    p = _path()
    f = write_teach_path(tmp_path / "r" / "teach_path.csv", p, site="s", provenance={"seed": 3})
    _same(read_teach_path(f), p)
    meta = read_teach_path_meta(f)
    assert meta["format"] == "virtr.teach_path/1" and meta["frame"] == "map"
    assert meta["rate_hz"] == pytest.approx(20.0) and meta["provenance"] == {"seed": 3}
    assert meta["length_m"] == pytest.approx(0.05 * 199, rel=1e-4)
    lines = f.read_text().splitlines()
    assert lines[1].startswith("stamp_ns,") and len(lines) == 2 + 200
    # Row 1 absolute, row 2 relative (about 5 cm forward).
    assert float(lines[2].split(",")[4]) == pytest.approx(512.25)
    assert float(lines[3].split(",")[4]) == pytest.approx(0.05, abs=1e-3)


def test_reference_csv_round_trip_assumes_20_hz(tmp_path):
    p = _path(t0_ns=0)
    f = write_reference_csv(tmp_path / "ref.csv", p)
    assert len(f.read_text().splitlines()[0].split(",")) == 16
    _same(read_reference_csv(f), p)
    _same(read_path(f), p)
    assert np.all(np.diff(read_reference_csv(f, rate_hz=10.0).stamps_ns) == 100_000_000)


def test_tum_round_trip(tmp_path):
    p = _path()
    f = write_tum(tmp_path / "p.tum", p)
    _same(read_tum(f), p)
    _same(read_path(f), p)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_bag_odometry_and_tf_round_trip(tmp_path, storage):
    p = _path(60)
    T_odom_base = p.T_map_base
    T_map_odom = se3.pose_from_xyz_yaw(3.0, -2.0, 0.5, 0.4)
    bag = tmp_path / "bag"
    with BagWriter(bag, storage=storage) as w:
        w.write_tf(0, [("map", "odom", T_map_odom)], static=True)
        for s, T in zip(p.stamps_ns, T_odom_base, strict=True):
            w.write_odometry("/odom", int(s), "odom", "base_link", T)
            w.write_tf(int(s), [("odom", "base_link", T)])
    _same(import_bag(bag, topic="/odom"), p)
    chained = import_bag(bag, parent_frame="map", child_frame="base_link")
    np.testing.assert_allclose(chained.T_map_base, T_map_odom @ T_odom_base, atol=1e-9)
    T0 = se3.pose_from_xyz_yaw(1.0, 2.0, 0.0, -1.0)
    moved = import_bag(bag, topic="/odom", T_map_r0=T0)
    np.testing.assert_allclose(moved.T_map_base[0], T0, atol=1e-9)
    np.testing.assert_allclose(moved.relative(), p.relative(), atol=1e-9)
    _same(read_path(bag, topic="/odom"), p)
    with pytest.raises(DataError, match="no TF chain"):
        import_bag(bag, parent_frame="world", child_frame="base_link")


def test_bag_bad_message_named(tmp_path):
    p = _path(10)
    bag = tmp_path / "bag"
    with BagWriter(bag) as w:
        for k, (s, T) in enumerate(zip(p.stamps_ns, p.T_map_base, strict=True)):
            T = T.copy()
            if k == 6:
                T[0, 3] += 3.0  # 3 m in 50 ms
            w.write_odometry("/odom", int(s), "odom", "base_link", T)
    with pytest.raises(DataError, match="message 7: jump"):
        import_bag(bag, topic="/odom")


def _edit(f, line: int, col: int, value: str) -> None:
    lines = f.read_text().splitlines()
    parts = lines[line - 1].split(",")
    parts[col] = value
    lines[line - 1] = ",".join(parts)
    f.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize(
    ("line", "col", "value", "message"),
    [
        (7, 5, "nan", "line 7: NaN"),
        (9, 1, "0.9", "line 9: not a rigid transform"),
        (12, 0, "1700000000000000000", "line 12: time goes backwards"),
        (15, 4, "0.6", "line 15: jump"),
        (20, 3, "x", "line 20: non-numeric"),
    ],
)
def test_native_bad_rows_named(tmp_path, line, col, value, message):
    f = write_teach_path(tmp_path / "teach_path.csv", _path(30))
    _edit(f, line, col, value)
    with pytest.raises(DataError, match=message):
        read_teach_path(f)


def test_native_gap_named(tmp_path):
    p = _path(30)
    stamps = p.stamps_ns.copy()
    stamps[10:] += 2_000_000_000
    f = write_teach_path(tmp_path / "teach_path.csv", TeachPath(stamps, p.T_map_base))
    with pytest.raises(DataError, match=r"line 13: gap of 2\.050 s"):
        read_teach_path(f)


def test_reference_and_tum_bad_rows_named(tmp_path):
    f = write_reference_csv(tmp_path / "ref.csv", _path(20))
    lines = f.read_text().splitlines()
    lines[4] = ",".join(lines[4].split(",")[:15])
    f.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match="line 5: expected 16 numbers"):
        read_reference_csv(f)
    g = write_tum(tmp_path / "p.tum", _path(20))
    lines = g.read_text().splitlines()
    lines[3] = lines[3].replace(lines[3].split()[7], "0.2", 1)
    g.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match="line 4: quaternion norm"):
        read_tum(g)
