"""Mesh geometry, texture colours and heightfield footprints of scene objects.

Each object becomes one or more :class:`Part` (triangles with per-vertex colour and per-triangle
label, map frame, metres) and a list of footprints (top heights over the ground) for the
heightfield's ``surface_z_m``. Objects stand on the bare terrain (without snow).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from virtr.core.labels import SemanticLabel as L
from virtr.world import primitives as pr
from virtr.world.noise import fbm2, hash_uniform, smoothstep, speckle
from virtr.world.scene import Block, Building, Car, Dome, Fence, Paint, Pole, Tree

Footprint = tuple  # ("rect", cx, cy, hx, hy, yaw, ztop) | ("disc", cx, cy, r, ztop) | ...


@dataclass(frozen=True)
class Part:
    """A piece of mesh.

    Attributes:
        vertices_m: (V, 3) positions, map frame.
        triangles: (F, 3) local vertex indices.
        colors: (V, 3) float RGB 0..255.
        labels: (F,) uint8 semantic labels.
    """

    vertices_m: np.ndarray
    triangles: np.ndarray
    colors: np.ndarray
    labels: np.ndarray


@dataclass(frozen=True)
class ObjectContext:
    """What object builders need from the world build.

    Attributes:
        height_bare: callable (N, 2) -> (N,) bare ground height, metres.
        facade_cell_m: subdivision of building facades, metres.
        object_cell_m: subdivision of cars, fences and small objects, metres.
        dome_cell_m: subdivision of domes, metres.
        crown_subdivisions: icosphere subdivisions of tree crowns.
        seed: scene seed (mixed with object uids for texture noise).
    """

    height_bare: Callable[[np.ndarray], np.ndarray]
    facade_cell_m: float
    object_cell_m: float
    dome_cell_m: float
    crown_subdivisions: int
    seed: int


def _part(v: np.ndarray, f: np.ndarray, rgb: np.ndarray, label: int) -> Part:
    return Part(v, f, np.clip(rgb, 0, 255), np.full(len(f), label, dtype=np.uint8))


def _base_z(ctx: ObjectContext, cx: float, cy: float, hx: float, hy: float, yaw: float) -> float:
    c, s = math.cos(yaw), math.sin(yaw)
    loc = np.array([[0, 0], [hx, hy], [-hx, hy], [hx, -hy], [-hx, -hy]], dtype=np.float64)
    xy = loc @ np.array([[c, s], [-s, c]]) + [cx, cy]
    return float(np.min(ctx.height_bare(xy)))


def _tex(u: np.ndarray, v: np.ndarray, seed: int, scale: float, octaves: int = 3) -> np.ndarray:
    return fbm2(np.column_stack([u, v]), seed, scale, octaves)


def _grain(v: np.ndarray, seed: int, amp: float) -> np.ndarray:
    """(V, 1) per-vertex brightness factor 1 +- amp (independent per vertex position)."""
    return (1.0 + amp * (2.0 * speckle(v, seed) - 1.0))[:, None]


def _building(o: Building, ctx: ObjectContext) -> tuple[list[Part], list[Footprint]]:
    hx, hy = o.size_xy_m[0] / 2, o.size_xy_m[1] / 2
    cx, cy = o.center_xy_m
    z0 = _base_z(ctx, cx, cy, hx, hy, o.yaw_rad)
    v, f, u, w, roof = pr.box_surface(
        (cx, cy), (hx, hy), o.yaw_rad, z0 - 0.3, z0 + o.height_m, ctx.facade_cell_m
    )
    sd = ctx.seed * 1000 + o.uid
    h = w - 0.3  # height above ground
    # weathered render / brick: panels, vertical rain streaks, per-vertex grain
    panel = hash_uniform(np.floor(u / 1.2).astype(np.int64), np.floor(h / 0.9).astype(np.int64), sd)
    streak = _tex(u * 4.0, w * 0.25, sd + 5, 1.0, 2)
    wall = (
        np.asarray(o.wall_rgb, float)[None]
        * (
            1.0
            + 0.10 * _tex(u, w, sd, 4.0)[:, None]
            + 0.16 * _tex(u, w, sd + 1, 0.8)[:, None]
            + 0.2 * (panel[:, None] - 0.5)
            - 0.14 * smoothstep(0.2, 0.5, streak)[:, None]
        )
        * _grain(v, sd + 6, 0.25)
    )
    if o.style == "windows":
        win = ((u % 3.0) > 0.7) & ((u % 3.0) < 2.3) & ((h % 3.2) > 0.9) & ((h % 3.2) < 2.3)
    elif o.style == "glass":
        win = ((h % 3.6) > 0.8) & ((h % 3.6) < 3.1) & ((u % 1.5) > 0.15)
    else:
        win = np.zeros(len(u), dtype=bool)
    win &= (h > 0.5) & (h < o.height_m - 0.6) & ~roof
    pane = hash_uniform(
        np.floor(u / 1.5).astype(np.int64), np.floor(h / 3.2).astype(np.int64), sd + 7
    )
    glass = (
        np.array([58.0, 72.0, 92.0])[None]
        * (1.0 + 0.35 * _tex(u, w, sd + 2, 2.5)[:, None] + 0.5 * (pane[:, None] - 0.5))
        * _grain(v, sd + 8, 0.1)
    )
    col = np.where(win[:, None], glass, wall)
    roof_xy = v[:, :2]
    stones = speckle(roof_xy, sd + 9)
    cells = np.floor(roof_xy / 0.8).astype(np.int64)
    sheets = hash_uniform(cells[:, 0], cells[:, 1], sd + 12)  # patched membrane, debris
    gravel = np.array([104.0, 102.0, 98.0])[None] * (
        1.0
        + 0.15 * fbm2(roof_xy, sd + 3, 3.0, 3)[:, None]
        + 0.3 * fbm2(roof_xy, sd + 4, 0.8, 2)[:, None]
        + 1.2 * (stones[:, None] - 0.5)
        + 0.5 * (sheets[:, None] - 0.5)
        - 0.35 * smoothstep(0.25, 0.45, fbm2(roof_xy, sd + 10, 2.5, 2))[:, None]  # damp, tar
    )
    gravel = np.where((speckle(roof_xy, sd + 11) > 0.93)[:, None], gravel * 1.4, gravel)
    col = np.where(roof[:, None], gravel, col)
    fp = [("rect", cx, cy, hx, hy, o.yaw_rad, z0 + o.height_m)]
    return [_part(v, f, col, L.BUILDING)], fp


def _block(o: Block, ctx: ObjectContext) -> tuple[list[Part], list[Footprint]]:
    hx, hy = o.size_xy_m[0] / 2, o.size_xy_m[1] / 2
    cx, cy = o.center_xy_m
    z0 = _base_z(ctx, cx, cy, hx, hy, o.yaw_rad)
    v, f, u, w, _ = pr.box_surface(
        (cx, cy), (hx, hy), o.yaw_rad, z0 - 0.05, z0 + o.height_m, ctx.object_cell_m
    )
    sd = ctx.seed * 1000 + o.uid
    col = (
        np.asarray(o.rgb, float)[None]
        * (1.0 + 0.15 * _tex(u, w, sd, 0.6)[:, None] + 0.12 * _tex(u, w, sd + 1, 2.0)[:, None])
        * _grain(v, sd + 2, 0.2)
    )
    label = L[o.label.upper()]
    return [_part(v, f, col, label)], [("rect", cx, cy, hx, hy, o.yaw_rad, z0 + o.height_m)]


def _car(o: Car, ctx: ObjectContext) -> tuple[list[Part], list[Footprint]]:
    cx, cy = o.center_xy_m
    hx, hy = o.length_m / 2, o.width_m / 2
    z0 = float(ctx.height_bare(np.array([[cx, cy]]))[0])
    body_top = z0 + 0.58 * o.height_m
    sd = ctx.seed * 1000 + o.uid
    paint = np.asarray(o.rgb, float)[None]
    v1, f1, u1, w1, r1 = pr.box_surface(
        (cx, cy), (hx, hy), o.yaw_rad, z0 - 0.05, body_top, ctx.object_cell_m
    )
    c1 = paint * (1.0 + 0.06 * _tex(u1, w1, sd, 1.0)[:, None]) * _grain(v1, sd + 2, 0.08)
    c1 = np.where(((w1 < 0.35) & ~r1)[:, None], np.array([[35.0, 35.0, 38.0]]), c1)
    # cabin, shifted slightly rearward along the car's x axis
    c, s = math.cos(o.yaw_rad), math.sin(o.yaw_rad)
    off = -0.15 * o.length_m
    ccx, ccy = cx + c * off, cy + s * off
    v2, f2, u2, w2, r2 = pr.box_surface(
        (ccx, ccy),
        (0.27 * o.length_m, 0.45 * o.width_m),
        o.yaw_rad,
        body_top - 0.02,
        z0 + o.height_m,
        ctx.object_cell_m,
    )
    c2 = paint * (1.0 + 0.06 * _tex(u2, w2, sd + 1, 1.0)[:, None]) * _grain(v2, sd + 3, 0.08)
    glass = (~r2) & (w2 > 0.06) & (w2 < (o.height_m - 0.58 * o.height_m) - 0.04)
    c2 = np.where(glass[:, None], np.array([[40.0, 50.0, 62.0]]), c2)
    fp = [
        ("rect", cx, cy, hx, hy, o.yaw_rad, body_top),
        ("rect", ccx, ccy, 0.27 * o.length_m, 0.45 * o.width_m, o.yaw_rad, z0 + o.height_m),
    ]
    return [_part(v1, f1, c1, L.CAR), _part(v2, f2, c2, L.CAR)], fp


def _tree(o: Tree, ctx: ObjectContext) -> tuple[list[Part], list[Footprint]]:
    cx, cy = o.center_xy_m
    z0 = float(ctx.height_bare(np.array([[cx, cy]]))[0])
    sd = ctx.seed * 1000 + o.uid
    zc = z0 + o.trunk_height_m + 0.85 * o.crown_half_height_m
    v1, f1, u1, w1 = pr.cylinder_surface(
        (cx, cy), o.trunk_radius_m, z0 - 0.1, zc, 8, ctx.object_cell_m * 2
    )
    bark = np.array([[92.0, 68.0, 48.0]]) * (1.0 + 0.2 * _tex(u1 * 4, w1, sd, 0.5)[:, None])
    radii = (o.crown_radius_m, o.crown_radius_m, o.crown_half_height_m)
    v2, f2, d2 = pr.ellipsoid((cx, cy, zc), radii, ctx.crown_subdivisions, 0.12, sd)
    leaf = hash_uniform(np.arange(len(v2)), np.full(len(v2), o.uid), ctx.seed + 77)
    shade = 0.75 + 0.35 * (d2[:, 2] + 1) / 2
    green = np.array([[52.0, 96.0, 38.0]]) * (shade * (0.8 + 0.4 * leaf))[:, None]
    green[:, 0] += 25 * hash_uniform(np.arange(len(v2)), np.ones(len(v2)), sd)
    fp = [
        ("disc", cx, cy, o.trunk_radius_m, zc),
        ("ellipsoid", cx, cy, o.crown_radius_m, zc, o.crown_half_height_m),
    ]
    return [_part(v1, f1, bark, L.VEGETATION), _part(v2, f2, green, L.VEGETATION)], fp


def _pole(o: Pole, ctx: ObjectContext) -> tuple[list[Part], list[Footprint]]:
    cx, cy = o.center_xy_m
    z0 = float(ctx.height_bare(np.array([[cx, cy]]))[0])
    sd = ctx.seed * 1000 + o.uid
    v, f, u, w = pr.cylinder_surface((cx, cy), o.radius_m, z0 - 0.05, z0 + o.height_m, 8, 0.5)
    metal = np.array([[125.0, 127.0, 132.0]]) * (1.0 + 0.1 * _tex(u * 5, w, sd, 0.7)[:, None])
    parts = [_part(v, f, metal, L.POLE)]
    if o.lamp:
        arm = 1.2
        ang = (o.uid * 2.399963) % (2 * np.pi)
        ax, ay = cx + math.cos(ang) * arm / 2, cy + math.sin(ang) * arm / 2
        zt = z0 + o.height_m
        va, fa, _, _, _ = pr.box_surface((ax, ay), (arm / 2, 0.05), ang, zt - 0.1, zt, 0.6)
        hx_, hy_ = cx + math.cos(ang) * arm, cy + math.sin(ang) * arm
        vh, fh, _, _, rh = pr.box_surface((hx_, hy_), (0.3, 0.15), ang, zt - 0.25, zt - 0.02, 0.3)
        parts.append(_part(va, fa, np.full((len(va), 3), 110.0), L.POLE))
        parts.append(_part(vh, fh, np.where(rh[:, None], 70.0, 215.0) * np.ones((1, 3)), L.POLE))
    return parts, [("disc", cx, cy, o.radius_m, z0 + o.height_m)]


def _fence(o: Fence, ctx: ObjectContext) -> tuple[list[Part], list[Footprint]]:
    parts, fps = [], []
    p = np.asarray(o.path_xy_m, dtype=np.float64)
    sd = ctx.seed * 1000 + o.uid
    for k, (a, b) in enumerate(zip(p[:-1], p[1:], strict=True)):
        d = b - a
        seg = float(np.linalg.norm(d))
        if seg < 1e-6:
            continue
        yaw = math.atan2(d[1], d[0])
        mid = (a + b) / 2
        z0 = _base_z(ctx, mid[0], mid[1], seg / 2, o.thickness_m, yaw)
        v, f, u, w, r = pr.box_surface(
            tuple(mid),
            (seg / 2, o.thickness_m / 2),
            yaw,
            z0 - 0.1,
            z0 + o.height_m,
            ctx.object_cell_m,
        )
        mesh_ = (np.abs(((u + w) % 0.5) - 0.25) < 0.06) | (np.abs(((u - w) % 0.5) - 0.25) < 0.06)
        col = np.where(mesh_[:, None], 118.0, 165.0) * np.ones((1, 3))
        col = col * (1.0 + 0.1 * _tex(u, w, sd + k, 1.5)[:, None]) * _grain(v, sd + k + 50, 0.1)
        parts.append(_part(v, f, col, L.FENCE))
        fps.append(("rect", mid[0], mid[1], seg / 2, o.thickness_m / 2, yaw, z0 + o.height_m))
        n_posts = max(1, int(math.ceil(seg / 2.5)))
        for t in np.linspace(0.0, 1.0, n_posts + 1)[:-1]:
            q = a + t * d
            zq = float(ctx.height_bare(q[None])[0])
            vp, fp_, _, _, _ = pr.box_surface(
                tuple(q), (0.05, 0.05), yaw, zq - 0.1, zq + o.height_m + 0.05, 0.6
            )
            parts.append(_part(vp, fp_, np.full((len(vp), 3), 80.0), L.FENCE))
    return parts, fps


def _dome(o: Dome, ctx: ObjectContext) -> tuple[list[Part], list[Footprint]]:
    cx, cy = o.center_xy_m
    R = o.radius_m
    ring = np.column_stack(
        [
            cx + R * np.cos(np.linspace(0, 2 * np.pi, 16)),
            cy + R * np.sin(np.linspace(0, 2 * np.pi, 16)),
        ]
    )
    z0 = float(np.min(ctx.height_bare(ring))) - 0.2
    v, f, lat, lon = pr.hemisphere((cx, cy), R, z0, ctx.dome_cell_m)
    sd = ctx.seed * 1000 + o.uid
    n_lat, n_lon = 8, 28
    a = lat / (0.5 * np.pi) * n_lat
    b = lon / (2 * np.pi) * n_lon + 0.5 * (np.floor(a) % 2)
    fa, fb = a % 1.0, b % 1.0
    frame = (np.minimum(fa, 1 - fa) < 0.06) | (np.minimum(fb, 1 - fb) < 0.04 * (1 + a / 2))
    panel = 0.9 + 0.1 * hash_uniform(np.floor(a), np.floor(b), sd)
    col = np.array([[226.0, 224.0, 216.0]]) * panel[:, None]
    col = col * (1.0 + 0.05 * fbm2(np.column_stack([lon * R, lat * R]), sd, 2.0, 3))[:, None]
    col = col * _grain(v, sd + 1, 0.06)
    col = np.where(frame[:, None], np.array([[95.0, 97.0, 102.0]]), col)
    return [_part(v, f, col, L.BUILDING)], [("dome", cx, cy, R, z0)]


def _paint(o: Paint, ctx: ObjectContext) -> tuple[list[Part], list[Footprint]]:
    xy, f = pr.strip_on_ground(np.asarray(o.start_xy_m), np.asarray(o.end_xy_m), o.width_m, 1.0)
    z = ctx.height_bare(xy) + 0.008
    sd = ctx.seed * 1000 + o.uid
    col = np.asarray(o.rgb, float)[None] * (1.0 + 0.06 * fbm2(xy, sd, 0.5, 2))[:, None]
    # worn paint: patches and per-vertex wear towards a dark road grey
    wear = 0.45 * speckle(xy, sd + 1) + 0.35 * smoothstep(0.0, 0.5, fbm2(xy, sd + 2, 2.0, 2))
    col = col + (np.array([[90.0, 90.0, 92.0]]) - col) * np.clip(wear, 0.0, 0.7)[:, None]
    return [_part(np.column_stack([xy, z]), f, col, L.MARKING)], []


_BUILDERS = {
    "building": _building,
    "block": _block,
    "car": _car,
    "tree": _tree,
    "pole": _pole,
    "fence": _fence,
    "dome": _dome,
    "paint": _paint,
}


def object_geometry(obj: object, ctx: ObjectContext) -> tuple[list[Part], list[Footprint]]:
    """Mesh parts and heightfield footprints of one scene object."""
    return _BUILDERS[obj.kind](obj, ctx)  # type: ignore[attr-defined]
