"""Flight plan: heights, spacing, camera orientation, coverage, density, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from virtr.core.errors import ConfigError, InputError
from virtr.core.se3 import validate_pose
from virtr.survey.config import SurveyConfig
from virtr.survey.plan import camera_rotation, plan_survey

EXTENT = np.array([-40.0, -25.0, 40.0, 25.0])
ROUTE = np.array([[-30.0, -10.0], [30.0, -10.0], [30.0, 10.0]])


def sloped(xy: np.ndarray) -> np.ndarray:
    """A tilted, wavy ground (m) so terrain following is visible."""
    return 2.0 + 0.05 * xy[:, 0] + 0.3 * np.sin(xy[:, 1] / 5.0)


def _plan(**kw):
    return plan_survey(SurveyConfig(**kw), EXTENT, ROUTE, sloped)


def test_camera_rotation_axes():
    R = camera_rotation(np.array([0.0, math.pi / 2]), np.array([math.pi / 2, 0.0]))
    # Nadir heading east: looks down, image top (-y) points east, image right (+x) south.
    assert np.allclose(R[0][:, 2], [0, 0, -1]) and np.allclose(-R[0][:, 1], [1, 0, 0])
    assert np.allclose(R[0][:, 0], [0, -1, 0])
    # Horizontal heading north: looks north, y down, x east.
    assert np.allclose(R[1][:, 2], [0, 1, 0]) and np.allclose(R[1][:, 1], [0, 0, -1], atol=1e-12)
    assert np.allclose(np.linalg.det(R), 1.0)


def test_heights_pitches_and_headings_are_as_specified():
    plan = _plan(density=0.2)
    validate_pose(plan.T_map_cam)
    kinds = np.array(plan.pass_types)
    pos = plan.T_map_cam[:, :3, 3]
    agl = pos[:, 2] - sloped(pos[:, :2])
    z_axis = plan.T_map_cam[:, :3, 2]
    pitch_deg = np.degrees(np.arcsin(-z_axis[:, 2]))
    nadir, fwd, obl = kinds == "nadir", kinds == "forward", kinds == "oblique"
    assert np.allclose(agl[nadir], 20.0, atol=1e-9)
    assert np.allclose(pitch_deg[nadir], 90.0, atol=1e-6)
    assert set(np.round(agl[fwd], 9)) == {5.0, 10.0}
    assert np.allclose(pitch_deg[fwd], 25.0, atol=1e-9)
    assert np.allclose(agl[obl], 15.0, atol=1e-9) and np.allclose(pitch_deg[obl], 45.0, atol=1e-9)
    assert np.allclose(plan.height_agl_m, agl, atol=1e-9)
    # Forward passes look along the route: on the first (eastward) leg, heading east.
    on_leg = fwd & (pos[:, 0] < 25.0) & (pos[:, 1] < -9.0)
    assert on_leg.sum() > 5
    assert np.allclose(z_axis[on_leg, :2] / np.cos(np.radians(25.0)), [1.0, 0.0], atol=1e-9)
    assert np.allclose(pos[fwd, 1][pos[fwd, 0] < 25], -10.0)
    # The orbit is a circle around the extent centre, looking inwards.
    r = np.linalg.norm(pos[obl, :2], axis=1)
    assert np.allclose(r, 0.3 * 50.0, atol=1e-9)
    inward = -pos[obl, :2] / r[:, None]
    assert np.allclose(z_axis[obl, :2] / np.cos(np.radians(45.0)), inward, atol=1e-9)
    # Camera: 84 deg horizontal FOV, 960 x 540.
    assert plan.camera.hfov_deg == pytest.approx(84.0, abs=1e-9)
    assert (plan.camera.width_px, plan.camera.height_px) == (960, 540)


def test_photo_spacing_and_time_stamps():
    plan = _plan(density=1.0)
    kinds = np.array(plan.pass_types)
    pos = plan.T_map_cam[:, :3, 3]
    step_xy = np.linalg.norm(np.diff(pos[:, :2], axis=0), axis=1)
    same_lane = (kinds[1:] == "nadir") & (kinds[:-1] == "nadir") & (step_xy < 1.0)
    assert same_lane.sum() == plan.figures["nadir_lanes"] * (80 // 0.5)
    assert np.allclose(step_xy[same_lane], 0.5, atol=1e-9)
    dt = np.diff(plan.stamps_s)
    assert np.all(dt > 0)
    # 2.5 Hz at 1.25 m/s; the UAV climbs with the 5 % slope, so steps are 3D distances.
    step_3d = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    assert np.allclose(dt[same_lane], step_3d[same_lane] / 1.25, atol=1e-9)
    assert np.allclose(dt[same_lane], 0.5 / 1.25, rtol=2e-3)
    # Along the route, photos every 0.5 m of arc length (spacing of chords <= 0.5 m).
    fwd_steps = step_xy[(kinds[1:] == "forward") & (kinds[:-1] == "forward") & (step_xy < 1)]
    assert np.all(fwd_steps <= 0.5 + 1e-9) and np.median(fwd_steps) == pytest.approx(0.5)
    assert plan.image_names()[:2] == ["img_00000.jpg", "img_00001.jpg"]


def test_nadir_grid_covers_the_extent_with_sidelap():
    plan = _plan(density=0.1, forward=False, oblique=False)
    fig = plan.figures
    assert fig["nadir_lane_spacing_m"] <= fig["nadir_footprint_m"][0] * 0.3 + 1e-9
    assert fig["nadir_footprint_m"][0] == pytest.approx(2 * 20 * math.tan(math.radians(42)))
    # Every ground point of the extent is seen by at least two nadir photos.
    gx, gy = np.meshgrid(np.linspace(-40, 40, 17), np.linspace(-25, 25, 11))
    ground = np.column_stack([gx.ravel(), gy.ravel()])
    ground = np.column_stack([ground, sloped(ground)])
    seen = np.zeros(len(ground), int)
    for T in plan.T_map_cam:
        p_cam = (ground - T[:3, 3]) @ T[:3, :3]
        seen += plan.camera.in_image(plan.camera.project(p_cam))
    assert seen.min() >= 2


def test_density_thins_about_proportionally():
    full, tenth = len(_plan(density=1.0)), len(_plan(density=0.1))
    assert 8.5 < full / tenth < 11.0
    counts = _plan(density=0.1).counts()
    assert set(counts) == {"nadir", "forward", "oblique"} and min(counts.values()) > 0


def test_parking_allows_at_least_150_photos_at_a_cpu_budget():
    from virtr.world.presets import build_scene

    scene = build_scene("parking", 0)
    cfg = SurveyConfig(density=0.03)
    plan = plan_survey(cfg, np.array(scene.extent_xy_m), scene.route_xy_m, 0.0)
    assert 150 <= len(plan) <= 300
    full = plan_survey(SurveyConfig(), np.array(scene.extent_xy_m), scene.route_xy_m, 0.0)
    assert len(full) > 3000


@pytest.mark.parametrize("density", [0.0, -0.5, float("nan"), float("inf")])
def test_bad_density_raises_config_error(density):
    with pytest.raises(ConfigError, match="density"):
        SurveyConfig(density=density)


def test_bad_plan_input_raises():
    with pytest.raises(InputError, match="extent"):
        plan_survey(SurveyConfig(), np.array([0.0, 0, 0, 10]), ROUTE)
    with pytest.raises(InputError, match="route"):
        plan_survey(SurveyConfig(), EXTENT, None)
    with pytest.raises(InputError, match="two distinct"):
        plan_survey(SurveyConfig(), EXTENT, np.array([[1.0, 1.0], [1.0, 1.0]]))
    with pytest.raises(ConfigError, match="at least one"):
        SurveyConfig(nadir=False, forward=False, oblique=False)


def test_photos_climb_over_tall_obstacles():
    def surface(xy: np.ndarray) -> np.ndarray:
        tower = (np.abs(xy[:, 0] - 10.0) < 5.0) & (np.abs(xy[:, 1]) < 5.0)
        return sloped(xy) + np.where(tower, 25.0, 0.0)

    cfg = SurveyConfig(density=0.2, obstacle_clearance_m=3.0, obstacle_radius_m=2.0)
    plan = plan_survey(cfg, EXTENT, ROUTE, sloped, surface)
    pos = plan.T_map_cam[:, :3, 3]
    near = (np.abs(pos[:, 0] - 10.0) < 7.0) & (np.abs(pos[:, 1]) < 7.0)
    assert np.all(pos[:, 2] - surface(pos[:, :2]) >= 3.0 - 1e-9)
    over = (np.abs(pos[:, 0] - 10.0) < 5.0) & (np.abs(pos[:, 1]) < 5.0)
    # 25 m tower + 3 m clearance, plus the ground's rise within the 2 m check radius.
    agl_over = plan.height_agl_m[over]
    assert over.sum() > 0 and np.all((agl_over >= 28.0 - 1e-9) & (agl_over <= 28.2))
    plain = plan_survey(cfg, EXTENT, ROUTE, sloped)
    assert np.allclose(plan.T_map_cam[~near], plain.T_map_cam[~near])
    assert plan.figures["photos_raised_over_obstacles"] == int(
        np.sum(plan.height_agl_m > plain.height_agl_m + 1e-9)
    )
