"""The LT&R teach refuses an odometry path that lost track before it writes anything.

On the grassy twin the LiDAR odometry slid across the open field: its path was 3949 m long
for a 253 m route, with a 0.59 m jump in 0.1 s, and the teach wrote it; only the evaluation,
reading the file, refused it. The teach now applies the readers' limits itself.
"""

from __future__ import annotations

import numpy as np
import pytest

from virtr.core.errors import ConfigError, SimulationError
from virtr.core.types import TeachPath
from virtr.teach.lidar_teach import LidarTeachConfig, _check_odometry_path

SWEEP_NS = 100_000_000
"""10 Hz sweeps."""


def _straight(n: int, speed_mps: float = 1.0, skip: tuple[int, ...] = ()) -> TeachPath:
    """n sweeps along x at ``speed_mps``, without the sweeps in ``skip`` (refused ones)."""
    keep = [k for k in range(n) if k not in skip]
    T = np.tile(np.eye(4), (len(keep), 1, 1))
    T[:, 0, 3] = [speed_mps * k * SWEEP_NS * 1e-9 for k in keep]
    return TeachPath(np.array([k * SWEEP_NS for k in keep], dtype=np.int64), T)


def test_a_sound_path_passes_even_with_a_few_refused_sweeps() -> None:
    _check_odometry_path(_straight(200), route_length_m=19.9, max_length_ratio=1.25)
    _check_odometry_path(_straight(200, skip=(50, 51, 52)), 19.9, 1.25)  # a 0.4 s gap


def test_a_jump_faster_than_the_robot_is_refused() -> None:
    teach = _straight(100)
    teach.T_map_base[60:, 1, 3] += 0.6  # 0.6 m sideways in one 0.1 s sweep
    with pytest.raises(SimulationError, match=r"lost track.*sweep 60.*jump of 0\.6"):
        _check_odometry_path(teach, 10.0, 1.25)


def test_a_hole_longer_than_the_readers_allow_is_refused() -> None:
    with pytest.raises(SimulationError, match=r"gap of 0\.700 s.*max_gap_s = 0\.5"):
        _check_odometry_path(_straight(100, skip=tuple(range(40, 46))), 9.9, 1.25)


def test_a_path_much_longer_than_the_route_is_refused() -> None:
    with pytest.raises(SimulationError, match=r"20 m long for a 10 m route.*1\.25"):
        _check_odometry_path(_straight(201), route_length_m=10.0, max_length_ratio=1.25)
    _check_odometry_path(_straight(201), route_length_m=10.0, max_length_ratio=2.5)


def test_the_length_ratio_must_be_at_least_one() -> None:
    with pytest.raises(ConfigError, match="max_length_ratio must be >= 1"):
        LidarTeachConfig(max_length_ratio=0.8)


def test_the_teach_stops_at_the_sweep_that_lost_track(tmp_path, monkeypatch) -> None:
    """An odometry that jumps mid-route stops the drive there, and nothing is written."""
    import dataclasses

    from virtr.core import path as P
    from virtr.localize.odometry import LidarOdometry
    from virtr.teach.lidar_teach import teach_route_lidar
    from virtr.world import WorldConfig, build_world, save_world

    site = tmp_path / "site"
    cfg = WorldConfig(ground_spacing_m=2.0, heightfield_resolution_m=0.5, facade_cell_m=2.0)
    world = build_world("parking", 0, cfg)
    save_world(world, site)
    dense = P.resample(world.default_route_xy_m, 0.5)
    wp = dense[P.cumulative_arc_length(dense) <= 30.0]
    calls = []
    real = LidarOdometry.register_scan

    def sliding(self, *args, **kwargs):
        res = real(self, *args, **kwargs)
        calls.append(1)
        if len(calls) < 40 or not res.ok:
            return res
        T = res.T_odom_base.copy()
        T[1, 3] += 0.6  # from sweep 40 on, 0.6 m sideways: what a sliding odometry reports
        return dataclasses.replace(res, T_odom_base=T)

    monkeypatch.setattr(LidarOdometry, "register_scan", sliding)
    with pytest.raises(SimulationError, match=r"lost track, nothing was written.*jump of 0\.6"):
        teach_route_lidar(site, "r", wp, LidarTeachConfig(lidar_preset="os1-64-512"))
    assert len(calls) == 40  # it stopped at once, not after the 30 m (~300 sweeps)
    assert not (site / "routes" / "r" / "teach_path.csv").exists()
    assert not (site / "truth" / "routes" / "r").exists()
