"""MuJoCo height field conventions: placement, row order, scaling, settling heights."""

from __future__ import annotations

import numpy as np
import pytest
from sim_terrains import terraces

from virtr.sim.terrain import TerrainSpec


def _probe_model(spec: TerrainSpec, xy: np.ndarray, radius: float = 0.1):
    import mujoco

    bodies = "\n".join(
        f'<body name="p{i}" pos="{x} {y} {z}"><freejoint/>'
        f'<geom type="sphere" size="{radius}" mass="1" condim="6" friction="1 0.05 0.05" '
        f'contype="2" conaffinity="1"/></body>'
        for i, (x, y, z) in enumerate(xy)
    )
    xml = (
        '<mujoco><option timestep="0.002"/>'
        f"<asset>{spec.asset_mjcf()}</asset><worldbody>{spec.geom_mjcf()}{bodies}"
        "</worldbody></mujoco>"
    )
    m = mujoco.MjModel.from_xml_string(xml)
    spec.upload(m)
    return m, mujoco.MjData(m)


def test_size_and_position_follow_mujoco_conventions():
    hf = terraces()
    t = TerrainSpec.from_heightfield(hf)
    H, W = hf.shape
    assert (t.nrow, t.ncol) == (H, W)
    e = hf.extent_xy_m
    assert t.pos_m[0] - t.size[0] == pytest.approx(e[0])
    assert t.pos_m[0] + t.size[0] == pytest.approx(e[2])
    assert t.pos_m[1] - t.size[1] == pytest.approx(e[1])
    assert t.pos_m[1] + t.size[1] == pytest.approx(e[3])
    assert t.pos_m[2] == pytest.approx(hf.surface_z_m.min())
    assert t.size[2] == pytest.approx(np.ptp(hf.surface_z_m))
    assert t.data01.min() == 0.0 and t.data01.max() == pytest.approx(1.0)


def test_ray_heights_match_heightfield_at_samples():
    """A vertical ray onto the compiled hfield hits the grid height (checks row order)."""
    import mujoco

    hf = terraces()
    t = TerrainSpec.from_heightfield(hf)
    m, d = _probe_model(t, np.zeros((0, 3)))
    mujoco.mj_forward(m, d)
    rng = np.random.default_rng(0)
    H, W = hf.shape
    rows, cols = rng.integers(1, H - 1, 40), rng.integers(1, W - 1, 40)
    geomid = np.array([-1], dtype=np.int32)
    for r, c in zip(rows, cols, strict=True):
        x = hf.origin_xy_m[0] + c * hf.resolution_m
        y = hf.origin_xy_m[1] + r * hf.resolution_m
        dist = mujoco.mj_ray(
            m, d, np.array([x, y, 10.0]), np.array([0, 0, -1.0]), None, 1, -1, geomid
        )
        assert 10.0 - dist == pytest.approx(hf.surface_z_m[r, c], abs=1e-4)


def test_dropped_bodies_settle_at_heightfield_height():
    hf = terraces()
    t = TerrainSpec.from_heightfield(hf)
    xy = np.array([[8.0, -4.0], [12.0, 3.0], [25.0, -2.0], [30.0, 9.0], [18.3, 6.1]])
    r = 0.1
    z_drop = hf.sample(xy, "surface") + 0.3 + r
    m, d = _probe_model(t, np.column_stack([xy, z_drop]), radius=r)
    import mujoco

    mujoco.mj_step(m, d, 1000)
    pos = d.qpos.reshape(-1, 7)[:, :3]
    z_ground = hf.sample(pos[:, :2], "surface")
    np.testing.assert_allclose(pos[:, 2] - r, z_ground, atol=0.02)
    np.testing.assert_allclose(pos[:, :2], xy, atol=0.05)
