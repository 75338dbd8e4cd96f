"""Top-down PNG preview of a world: mesh colours (or labels), hill shading, route, markers.

North (+y) is up, east (+x) right. The image covers the mesh area (extent plus margin).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from virtr.core.errors import InputError
from virtr.core.labels import SemanticLabel as L
from virtr.core.path import arc_length
from virtr.io.atomic import atomic_path
from virtr.world.model import World

LABEL_RGB: dict[int, tuple[int, int, int]] = {
    L.UNKNOWN: (0, 0, 0), L.GROUND: (110, 160, 80), L.ROAD: (80, 80, 86),
    L.BUILDING: (200, 120, 90), L.CAR: (60, 110, 220), L.VEGETATION: (30, 110, 40),
    L.FENCE: (200, 180, 60), L.POLE: (230, 60, 200), L.MARKING: (250, 250, 250),
    L.PEDESTRIAN: (255, 0, 0), L.SNOW: (225, 240, 255), L.CURB: (170, 170, 160),
}  # fmt: skip
_OVERLAY = {
    "route": (230, 30, 30), "start": (255, 255, 0), "ped": (255, 0, 255),
    "marker": (255, 200, 0), "tight": (0, 255, 255), "white": (255, 255, 255), "black": (0, 0, 0),
}  # fmt: skip
_BARY = np.array(
    [[1 / 3, 1 / 3, 1 / 3], [0.8, 0.1, 0.1], [0.1, 0.8, 0.1], [0.1, 0.1, 0.8],
     [0.45, 0.45, 0.1], [0.1, 0.45, 0.45], [0.45, 0.1, 0.45]]
)  # fmt: skip


def _top_down(world: World, mpp: float, x0: float, y1: float, W: int, H: int, by_label: bool):
    m = world.mesh
    v = m.vertices_m
    f = m.triangles
    pts = np.einsum("kj,fjd->fkd", _BARY, v[f]).reshape(-1, 3)
    if by_label:
        pal = np.zeros((256, 3), dtype=np.uint8)
        for k, rgb in LABEL_RGB.items():
            pal[int(k)] = rgb
        col = np.repeat(pal[m.triangle_labels], len(_BARY), axis=0)
    else:
        c = m.vertex_colors.astype(np.float32)
        col = np.einsum("kj,fjd->fkd", _BARY.astype(np.float32), c[f]).reshape(-1, 3)
    cx = ((pts[:, 0] - x0) / mpp).astype(np.int64)
    cy = ((y1 - pts[:, 1]) / mpp).astype(np.int64)
    ok = (cx >= 0) & (cx < W) & (cy >= 0) & (cy < H)
    pix = (cy * W + cx)[ok]
    z = pts[ok, 2]
    order = np.lexsort((z, pix))
    ps = pix[order]
    last = np.r_[ps[1:] != ps[:-1], True]
    chosen = np.flatnonzero(ok)[order[last]]
    img = np.zeros((H * W, 3), dtype=np.float32)
    filled = np.zeros(H * W, dtype=bool)
    img[ps[last]] = col[chosen]
    filled[ps[last]] = True
    img = img.reshape(H, W, 3)
    filled = filled.reshape(H, W)
    if not filled.all():
        from scipy.ndimage import distance_transform_edt

        _, (ri, ci) = distance_transform_edt(~filled, return_indices=True)
        img = img[ri, ci]
    return img


def _hillshade(world: World, mpp: float, x0: float, y1: float, W: int, H: int) -> np.ndarray:
    hf = world.heightfield
    z = hf.surface_z_m
    gy, gx = np.gradient(z, hf.resolution_m)
    n = np.dstack([-gx, -gy, np.ones_like(z)])
    n /= np.linalg.norm(n, axis=2, keepdims=True)
    light = np.array([-0.5, 0.5, 0.7])
    light /= np.linalg.norm(light)
    shade = np.clip(0.72 + 0.4 * (n @ light - light[2]), 0.45, 1.15)
    xs = x0 + mpp * (np.arange(W) + 0.5)
    ys = y1 - mpp * (np.arange(H) + 0.5)
    c = np.clip(np.rint((xs - hf.origin_xy_m[0]) / hf.resolution_m).astype(int), 0, z.shape[1] - 1)
    r = np.clip(np.rint((ys - hf.origin_xy_m[1]) / hf.resolution_m).astype(int), 0, z.shape[0] - 1)
    return shade[np.ix_(r, c)]


def render_preview(
    world: World,
    png_path: str | os.PathLike[str],
    route_xy_m: np.ndarray | None = None,
    color_by: str = "vertex",
    width_px: int = 900,
    max_colors: int = 96,
) -> Path:
    """Write a top-down preview PNG of a world, atomically.

    Args:
        world: the world to draw.
        png_path: output file (.png).
        route_xy_m: (N, 2) route to draw; defaults to the world's default route.
        color_by: ``"vertex"`` (textured mesh colours) or ``"label"`` (semantic classes).
        width_px: width of the longer image side, pixels.
        max_colors: palette size of the saved PNG (keeps files small).

    Returns:
        The path written.
    """
    from PIL import Image, ImageDraw, ImageFont

    if color_by not in ("vertex", "label"):
        raise InputError(f"color_by must be 'vertex' or 'label', got {color_by!r}")
    v = world.mesh.vertices_m
    x0, y0 = float(v[:, 0].min()), float(v[:, 1].min())
    x1, y1 = float(v[:, 0].max()), float(v[:, 1].max())
    mpp = max(x1 - x0, y1 - y0) / float(width_px)
    W, H = int(np.ceil((x1 - x0) / mpp)), int(np.ceil((y1 - y0) / mpp))
    img = _top_down(world, mpp, x0, y1, W, H, color_by == "label")
    img = img * _hillshade(world, mpp, x0, y1, W, H)[..., None]
    base = Image.fromarray(np.clip(img, 0, 255).astype(np.uint8), "RGB")
    n_base = max(8, int(max_colors) - len(_OVERLAY))
    im = base.quantize(colors=n_base, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    pal = (im.getpalette() or [])[: 3 * n_base]
    pal += [0] * (3 * n_base - len(pal))
    for rgb in _OVERLAY.values():
        pal += list(rgb)
    im.putpalette(pal)
    ink = {k: n_base + i for i, k in enumerate(_OVERLAY)}
    dr = ImageDraw.Draw(im)

    def px(xy: np.ndarray) -> list[tuple[float, float]]:
        xy = np.atleast_2d(xy)
        return [((x - x0) / mpp, (y1 - y) / mpp) for x, y in xy[:, :2]]

    route = world.default_route_xy_m if route_xy_m is None else np.asarray(route_xy_m)
    if route is not None and len(route) >= 2:
        dr.line(px(route), fill=ink["route"], width=2)
        sx, sy = px(route[0])[0]
        dr.ellipse([sx - 5, sy - 5, sx + 5, sy + 5], outline=ink["start"], width=2)
    for p in world.pedestrians:
        dr.line(px(np.asarray(p.path_xy_m)), fill=ink["ped"], width=2)
    for mk in world.markers:
        mx, my = px(np.asarray(mk.position_m))[0]
        dr.rectangle([mx - 2, my - 2, mx + 2, my + 2], fill=ink["marker"], outline=ink["black"])
    tight = world.metadata.get("notes", {}).get("tight_point")
    if tight:
        tx, ty = px(np.asarray(tight["xy_m"]))[0]
        dr.ellipse([tx - 8, ty - 8, tx + 8, ty + 8], outline=ink["tight"], width=2)
    try:
        font = ImageFont.load_default(size=15)
    except TypeError:  # Pillow < 10.1
        font = ImageFont.load_default()
    bar_m = 10.0 * max(1, round((x1 - x0) / 80.0))
    bx, by = 15, H - 20
    dr.rectangle([bx - 5, by - 22, bx + bar_m / mpp + 40, by + 8], fill=ink["white"])
    dr.line([(bx, by), (bx + bar_m / mpp, by)], fill=ink["black"], width=3)
    for t in (bx, bx + bar_m / mpp):
        dr.line([(t, by - 5), (t, by + 5)], fill=ink["black"], width=2)
    dr.text((bx, by - 21), f"{bar_m:.0f} m", fill=ink["black"], font=font)
    L_m = arc_length(route) if route is not None and len(route) >= 2 else 0.0
    title = (f"{world.name} (seed {world.seed}): route {L_m:.0f} m, "
             f"{world.mesh.num_triangles / 1e3:.0f}k triangles, N up")  # fmt: skip
    tw = dr.textlength(title, font=font)
    dr.rectangle([5, 5, 15 + tw, 26], fill=ink["white"])
    dr.text((10, 7), title, fill=ink["black"], font=font)
    with atomic_path(png_path, suffix=".png") as tmp:
        im.save(tmp, format="PNG", optimize=True)
    return Path(png_path)
