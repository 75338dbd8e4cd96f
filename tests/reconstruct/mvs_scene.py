"""A synthetic, exactly known scene for the mvs tests: a textured ground plane with a 2 m box,
photographed straight down by four cameras at 15 m (rendered with virtr.survey)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from virtr.sensors.camera import PinholeCamera
from virtr.world.model import WorldMesh

BOX_CENTRE_XY = (1.0, 0.0)
BOX_HALF_M = 1.5
BOX_HEIGHT_M = 2.0
HEIGHT_M = 15.0
CENTRES_XY = [(-3.0, 0.0), (0.0, 0.0), (3.0, 0.0), (0.0, 3.0)]


def true_height(xy: np.ndarray) -> np.ndarray:
    """(N,) height of the surface under (N, 2) points: 2 m on the box, 0 elsewhere."""
    inside = np.all(np.abs(xy - BOX_CENTRE_XY) < BOX_HALF_M, axis=1)
    return np.where(inside, BOX_HEIGHT_M, 0.0)


def scene_mesh(seed: int = 0, spacing_m: float = 0.1, half_m: float = 15.0) -> WorldMesh:
    """A 2.5D grid mesh (30 x 30 m) with random vertex colours and the box raised on it."""
    n = int(round(2 * half_m / spacing_m)) + 1
    g = np.linspace(-half_m, half_m, n)
    X, Y = np.meshgrid(g, g)
    xy = np.c_[X.ravel(), Y.ravel()]
    v = np.c_[xy, true_height(xy)]
    i = np.arange(n * n).reshape(n, n)
    a, b, c, d = i[:-1, :-1].ravel(), i[:-1, 1:].ravel(), i[1:, 1:].ravel(), i[1:, :-1].ravel()
    tri = np.concatenate([np.c_[a, b, c], np.c_[a, c, d]]).astype(np.int32)
    rgb = np.random.default_rng(seed).integers(30, 226, (len(v), 3)).astype(np.uint8)
    return WorldMesh(v, tri, rgb, np.zeros(len(tri), np.uint8))


def camera() -> PinholeCamera:
    return PinholeCamera.from_fov(70.0, 320, 240)


def poses() -> np.ndarray:
    """(4, 4, 4) nadir T_site_cam (camera x = east, y = south, z = down)."""
    T = np.tile(np.eye(4), (len(CENTRES_XY), 1, 1))
    T[:, :3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:, :2, 3] = CENTRES_XY
    T[:, 2, 3] = HEIGHT_M
    return T


def render(seed: int = 0):
    """RGB images (4, H, W, 3) uint8 and z-depth maps (4, H, W) float64 metres."""
    from virtr.survey import RenderConfig, SurveyRenderer

    cam = camera()
    r = SurveyRenderer(scene_mesh(seed), RenderConfig(ambient=1.0), num_threads=2)
    dz = cam.ray_directions()[..., 2]
    imgs, depths = [], []
    for T in poses():
        img, t_hit = r.render(cam, T, return_depth=True)
        imgs.append(img)
        depths.append(np.where(np.isfinite(t_hit), t_hit * dz, 0.0))
    return np.stack(imgs), np.stack(depths)


def make_site(root: Path, n_views: int = 4, seed: int = 0) -> Path:
    """A site folder with images/ and a known-pose COLMAP model in sfm/."""
    from PIL import Image

    from virtr.reconstruct.posed_model import write_posed_model

    imgs, depths = render(seed)
    names = [f"img_{k:05d}.png" for k in range(n_views)]
    (root / "images").mkdir(parents=True, exist_ok=True)
    for name, img in zip(names, imgs, strict=False):
        Image.fromarray(img).save(root / "images" / name)
    write_posed_model(root / "sfm", names, poses()[:n_views], camera(), depths[:n_views], 16)
    return root
