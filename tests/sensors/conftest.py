"""Fixtures of the LiDAR tests (worlds built in lidar_worlds.py)."""

from __future__ import annotations

import pytest
from lidar_worlds import ground, make_mesh, room_mesh_box, wall_x

from virtr.world.model import WorldMesh


@pytest.fixture
def wall_mesh() -> WorldMesh:
    """Ground at z = 0 and a wall at x = 10 m (facing the sensor at the origin)."""
    return make_mesh([ground(), wall_x(10.0)])


@pytest.fixture
def room_mesh() -> WorldMesh:
    """A closed 40 m box around the origin: every ray hits something."""
    return room_mesh_box()
