"""The twin robot: sweeps cast in a child process are the same as in-process ones."""

import dataclasses

import numpy as np
import pytest
from test_drive import small_world

from virtr.core.errors import SimulationError
from virtr.core.labels import SemanticLabel
from virtr.sim.twin import TwinRobot
from virtr.world.model import Pedestrian

LIDAR = "os1-64-512"


def _drive(robot: TwinRobot, seconds: float) -> list:
    robot.reset(-12.0, 0.0, 0.0)
    pending = []
    for k in range(int(round(seconds / 0.05))):
        pending += robot.step_pending(1.0, 0.3 * np.sin(0.2 * k), 0.05)
    return pending


def test_lidar_process_gives_the_same_scans_as_in_process() -> None:
    walker = Pedestrian(np.array([[-8.0, 2.0], [0.0, -2.0]]), speed_mps=1.2, radius_m=0.3)
    world = dataclasses.replace(small_world(), pedestrians=(walker,))
    with (
        TwinRobot(world, LIDAR, seed=3) as local,
        TwinRobot(world, LIDAR, seed=3, lidar_process=True) as remote,
    ):
        a, b = _drive(local, 1.5), _drive(remote, 1.5)
        assert len(a) == len(b) == 14  # one sweep per 0.1 s, the last one still open
        for pa, pb in zip(a, b, strict=True):
            sa, sb = pa.result(), pb.result()
            assert sa.stamp_ns == sb.stamp_ns == pa.stamp_ns
            assert sa.num_points > 10_000
            np.testing.assert_array_equal(sa.points_lidar_m, sb.points_lidar_m)
            np.testing.assert_array_equal(sa.intensity, sb.intensity)
            np.testing.assert_array_equal(sa.label, sb.label)
            np.testing.assert_array_equal(pa.T_map_base_true, pb.T_map_base_true)
        assert all(np.any(p.result().label == SemanticLabel.PEDESTRIAN) for p in a)


def test_a_closed_twin_cannot_scan() -> None:
    robot = TwinRobot(small_world(), LIDAR, lidar_process=True)
    robot.close()
    robot.reset(-12.0, 0.0, 0.0)
    assert robot.step(1.0, 0.0, 0.2) == []  # no LiDAR any more, physics still runs
    with pytest.raises(SimulationError, match="before reset"):
        TwinRobot(small_world(), None).step(1.0, 0.0, 0.05)
