"""Warthog parameters, skid-steer kinematics and the generated MJCF."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from sim_terrains import flat

from virtr.core.errors import ConfigError, InputError
from virtr.sim.physics import PhysicsConfig, WarthogSim, build_mjcf
from virtr.sim.terrain import TerrainSpec
from virtr.sim.warthog import WHEEL_NAMES, WarthogParams, wheel_speed_targets


def test_published_figures_and_lidar_mount():
    p = WarthogParams()
    assert (p.chassis_length_m, p.chassis_width_m, p.chassis_height_m) == (1.52, 1.38, 0.83)
    assert p.mass_kg == 280.0 and p.wheel_radius_m == 0.30 and p.wheel_width_m == 0.25
    # The envelope is consistent with wheelbase/track and the tyres.
    assert p.wheelbase_m + 2 * p.wheel_radius_m == pytest.approx(p.chassis_length_m, abs=0.01)
    assert p.track_m + p.wheel_width_m == pytest.approx(p.chassis_width_m, abs=0.02)
    assert p.max_wheel_speed_radps == pytest.approx(5.0 / 0.3)
    T = p.T_base_lidar
    assert T.shape == (4, 4) and T.dtype == np.float64
    assert 1.1 <= T[2, 3] + p.wheel_radius_m <= 1.3
    np.testing.assert_allclose(T[:3, :3], np.eye(3))
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.mass_kg = 1.0  # type: ignore[misc]


def test_invalid_params_raise_config_error():
    with pytest.raises(ConfigError, match="wheel_radius_m"):
        WarthogParams(wheel_radius_m=-0.3)
    with pytest.raises(ConfigError, match="mass"):
        WarthogParams(mass_kg=40.0)
    with pytest.raises(ConfigError, match="timestep_s"):
        PhysicsConfig(timestep_s=0.0)


def test_wheel_speed_targets_skid_steer_and_limits():
    p = WarthogParams()
    left, right = wheel_speed_targets(p, 1.0, 0.5)
    half_b = 0.5 * p.effective_track_factor * p.track_m
    assert left == pytest.approx((1.0 - 0.5 * half_b) / 0.3)
    assert right == pytest.approx((1.0 + 0.5 * half_b) / 0.3)
    # Saturation scales both sides and keeps the curvature.
    left, right = wheel_speed_targets(p, 5.0, 1.0)
    assert max(abs(left), abs(right)) == pytest.approx(p.max_wheel_speed_radps)
    v = (left + right) / 2 * p.wheel_radius_m
    omega = (right - left) * p.wheel_radius_m / (2 * half_b)
    assert omega / v == pytest.approx(1.0 / 5.0)
    with pytest.raises(InputError):
        wheel_speed_targets(p, float("nan"), 0.0)
    with pytest.raises(InputError):
        wheel_speed_targets(p, 0.0, float("inf"))


def test_mjcf_compiles_with_expected_masses_and_actuators():
    import mujoco

    p = WarthogParams()
    xml = build_mjcf(TerrainSpec.from_heightfield(flat(10.0)), p, PhysicsConfig(), 0.8)
    assert xml.startswith("<mujoco")
    m = mujoco.MjModel.from_xml_string(xml)
    assert m.body_mass[1:].sum() == pytest.approx(280.0)
    assert m.nu == 4 and m.opt.timestep == pytest.approx(0.002)
    for name in WHEEL_NAMES:
        gid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)
        assert m.geom_type[gid] == mujoco.mjtGeom.mjGEOM_SPHERE
        assert m.geom_size[gid, 0] == pytest.approx(0.3)
        aid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
        assert m.actuator_forcerange[aid, 1] == pytest.approx(p.max_wheel_torque_nm)


def test_seed_is_recorded_and_changes_nothing_without_jitter():
    a, b = WarthogSim(flat(10.0), seed=1), WarthogSim(flat(10.0), seed=2)
    assert (a.seed, b.seed) == (1, 2)
    assert a.tire_friction == b.tire_friction == WarthogParams().tire_friction
