"""Renderer: colours at analytic hits, Lambert shading, box silhouettes, sky, bad meshes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from survey_worlds import BOX_CORNERS, box_world, ground_grid

from virtr.core.errors import InputError
from virtr.sensors.camera import PinholeCamera
from virtr.survey.config import RenderConfig
from virtr.survey.plan import camera_rotation
from virtr.survey.render import SurveyRenderer
from virtr.world.model import WorldMesh

CAM = PinholeCamera.from_fov(84.0, 96, 54)


def pose(xyz, yaw_deg: float, pitch_down_deg: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = camera_rotation(np.radians([yaw_deg]), np.radians([pitch_down_deg]))[0]
    T[:3, 3] = xyz
    return T


def grid_mesh(seed: int = 0, half: float = 30.0, cells: int = 60) -> WorldMesh:
    V, F, C = ground_grid(half, cells, seed)
    return WorldMesh(V, F, C, np.ones(len(F), np.uint8))


def test_pixel_colour_is_the_mesh_colour_at_the_analytic_hit():
    half, cells = 30.0, 60
    mesh = grid_mesh(1, half, cells)
    r = SurveyRenderer(mesh, RenderConfig(ambient=1.0))
    T = pose([0.37, -1.21, 10.0], 30.0, 60.0)
    img = r.render(CAM, T)
    rng = np.random.default_rng(0)
    ij = rng.integers([0, 0], [CAM.width_px, CAM.height_px], size=(60, 2))
    d_map = CAM.ray_directions(ij + 0.5) @ T[:3, :3].T
    t = -T[2, 3] / d_map[:, 2]
    hit = T[:3, 3] + t[:, None] * d_map
    # Grid cell and barycentric coordinates of each hit (cells split along the diagonal).
    step = 2 * half / cells
    fx, fy = (hit[:, 0] + half) / step, (hit[:, 1] + half) / step
    c, rr = np.floor(fx).astype(int), np.floor(fy).astype(int)
    u, v = fx - c, fy - rr
    a = rr * (cells + 1) + c
    lower = u >= v  # triangle (a, a + 1, a + n + 2)
    col = mesh.vertex_colors.astype(float)
    p0, p1, p2 = col[a], col[a + 1], col[a + cells + 2]
    q1 = col[a + cells + 1]
    expect = np.where(
        lower[:, None],
        (1 - u)[:, None] * p0 + (u - v)[:, None] * p1 + v[:, None] * p2,
        (1 - v)[:, None] * p0 + (v - u)[:, None] * q1 + u[:, None] * p2,
    )
    got = img[ij[:, 1], ij[:, 0]].astype(float)
    assert np.abs(got - expect).max() <= 1.0  # rounding to 8 bits, float32 geometry


def test_lambert_shading_of_flat_ground():
    V = np.array([[-50.0, -50, 0], [50, -50, 0], [50, 50, 0], [-50, 50, 0]])
    mesh = WorldMesh(
        V,
        np.array([[0, 1, 2], [0, 2, 3]], np.int32),
        np.full((4, 3), 200, np.uint8),
        np.ones(2, np.uint8),
    )
    cfg = RenderConfig(ambient=0.4, sun_elevation_deg=30.0)
    img = SurveyRenderer(mesh, cfg).render(CAM, pose([0, 0, 20], 0, 90))
    expect = 200 * (0.4 + 0.6 * math.sin(math.radians(30.0)))
    assert np.abs(img.astype(float) - expect).max() <= 0.51
    # Seen from below (two-sided), the same face is lit as if turned towards the camera.
    below = SurveyRenderer(mesh, cfg).render(CAM, pose([0, 0, -20], 0, -90))
    assert np.abs(below.astype(float) - 200 * 0.4).max() <= 0.51


@pytest.mark.parametrize(
    "xyz, yaw, pitch", [([0.0, -14.0, 18.0], 90.0, 60.0), ([-15.0, -13.0, 9.0], 40.0, 30.0)]
)
def test_box_silhouette_matches_projected_corners(xyz, yaw, pitch):
    lo, size = np.array([-3.0, -2.0, 0.0]), np.array([5.0, 3.0, 4.0])
    world = box_world([(tuple(lo), tuple(size))], box_rgb=(255, 0, 255))
    cam = PinholeCamera.from_fov(84.0, 192, 108)
    T = pose(xyz, yaw, pitch)
    img = SurveyRenderer(world.mesh, RenderConfig(ambient=1.0)).render(cam, T)
    # Ground colours are 40..220 per channel, so "green < 30 and red > 230" is the box.
    mask = (img[..., 1] < 30) & (img[..., 0] > 230)
    corners = lo + BOX_CORNERS * size
    uv = cam.project((corners - T[:3, 3]) @ T[:3, :3])
    assert np.all(cam.in_image(uv))
    rows, cols = np.nonzero(mask)
    # A pixel is drawn when its centre (i + 0.5) lies inside the convex silhouette.
    assert cols.min() == pytest.approx(uv[:, 0].min() - 0.5, abs=1.0)
    assert cols.max() == pytest.approx(uv[:, 0].max() - 0.5, abs=1.0)
    assert rows.min() == pytest.approx(uv[:, 1].min() - 0.5, abs=1.0)
    assert rows.max() == pytest.approx(uv[:, 1].max() - 0.5, abs=1.0)
    # Every silhouette corner lies within 1.5 px of a drawn box pixel centre.
    centres = np.column_stack([cols, rows]) + 0.5
    extreme = [uv[np.argmin(uv[:, 0])], uv[np.argmax(uv[:, 0])], uv[np.argmin(uv[:, 1])]]
    for p in extreme:
        assert np.min(np.linalg.norm(centres - p, axis=1)) <= 1.5


def test_sky_gradient_and_depth():
    mesh = grid_mesh()
    cfg = RenderConfig()
    r = SurveyRenderer(mesh, cfg)
    img, depth = r.render(CAM, pose([0, 0, 2.0], 0.0, 0.0), return_depth=True)
    # Top row looks above the horizon: sky, brighter blue towards the zenith.
    assert np.all(np.isinf(depth[0])) and np.all(np.isfinite(depth[-1]))
    d_top = CAM.ray_directions(np.array([[48.0, 0.5]])) @ pose([0, 0, 0], 0, 0)[:3, :3].T
    t = math.sqrt(d_top[0, 2])
    expect = np.array(cfg.sky_horizon_rgb) + t * (
        np.array(cfg.sky_zenith_rgb) - np.array(cfg.sky_horizon_rgb)
    )
    assert np.abs(img[0, 48].astype(float) - expect).max() <= 1.0
    # Nadir depth at the image centre is the height above the ground.
    _, depth = r.render(CAM, pose([1.0, 2.0, 12.5], 0.0, 90.0), return_depth=True)
    assert depth[26:28, 47:49].min() >= 12.5 - 1e-3
    assert depth[26:28, 47:49].max() <= 12.5 / math.cos(math.atan(1.5 / CAM.fx)) + 1e-3


def test_empty_or_bad_mesh_raises():
    empty = WorldMesh(
        np.zeros((0, 3)),
        np.zeros((0, 3), np.int32),
        np.zeros((0, 3), np.uint8),
        np.zeros(0, np.uint8),
    )
    with pytest.raises(InputError, match="empty"):
        SurveyRenderer(empty)
    V, F, C = ground_grid(5.0, 2)
    with pytest.raises(InputError, match="outside"):
        SurveyRenderer(WorldMesh(V, F + 100, C, np.ones(len(F), np.uint8)))
    r = SurveyRenderer(WorldMesh(V, F, C, np.ones(len(F), np.uint8)))
    with pytest.raises(InputError):
        r.render(CAM, np.diag([2.0, 1.0, 1.0, 1.0]))
