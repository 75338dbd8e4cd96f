"""Dense samples of a truth mesh and which of them the survey's cameras see (twin only).

Recipe of the visibility test (:func:`visible_mask`):

1. per triangle, the candidate cameras: the triangle's centroid lies in the camera's image
   (in front of it, inside the frame) and the triangle faces the camera within
   ``max_incidence_deg``; up to ``candidates`` of them are kept, in random (seeded) order;
2. per sample point, a ray from the point (lifted 2 mm along its normal) to each candidate
   camera centre in turn is tested for occlusion by the mesh (Open3D RaycastingScene);
3. a point is visible once ``min_views`` unoccluded cameras see it (a surface needs two views
   to be triangulated by photogrammetry).

Frustum and facing use the centroid, occlusion is per point: exact for the small triangles of
the presets, approximate at a frame edge for large triangles.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from virtr.core.errors import InputError
from virtr.sensors.camera import PinholeCamera
from virtr.world.model import World, WorldMesh


@dataclass(frozen=True)
class SurfaceSamples:
    """Points sampled on a triangle mesh, area-weighted.

    Attributes:
        points_m: (N, 3) float64 positions, map frame, metres.
        normals: (N, 3) float64 unit normals of their triangles.
        triangle_ids: (N,) int64 index of the triangle each point lies on.
        colors: (N, 3) uint8 barycentric mix of the triangle's vertex colours.
        spacing_m: the mean point spacing used (1 / sqrt(points per m^2)).
        area_m2: total area of the mesh, m^2.
    """

    points_m: np.ndarray
    normals: np.ndarray
    triangle_ids: np.ndarray
    colors: np.ndarray
    spacing_m: float
    area_m2: float


def triangle_geometry(mesh: WorldMesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(F,) areas m^2, (F, 3) unit normals (zero for degenerate) and (F, 3) centroids."""
    v = np.asarray(mesh.vertices_m, dtype=np.float64)
    f = np.asarray(mesh.triangles, dtype=np.int64)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    cr = np.cross(b - a, c - a)
    norm = np.linalg.norm(cr, axis=1)
    normals = np.divide(cr, norm[:, None], out=np.zeros_like(cr), where=norm[:, None] > 0)
    return 0.5 * norm, normals, (a + b + c) / 3.0


def sample_surface(
    mesh: WorldMesh,
    spacing_m: float,
    rng: np.random.Generator,
    max_points: int = 15_000_000,
    triangle_mask: np.ndarray | None = None,
) -> SurfaceSamples:
    """Stratified area-weighted samples: each triangle gets ``floor(area / spacing^2)`` points
    plus one more with the remaining probability, uniform inside it.

    Args:
        spacing_m: mean spacing, metres (density 1 / spacing^2); raised so that the expected
            count stays <= ``max_points`` (see ``SurfaceSamples.spacing_m``).
        triangle_mask: (F,) bool, sample only these triangles.
    """
    if not spacing_m > 0 or max_points < 1:
        raise InputError("sample spacing must be > 0 m and max_points >= 1")
    area, normals, _ = triangle_geometry(mesh)
    if triangle_mask is not None:
        area = np.where(triangle_mask, area, 0.0)
    total = float(area.sum())
    if total <= 0:
        raise InputError("the mesh has no triangle with a positive area to sample")
    density = min(1.0 / spacing_m**2, max_points / total)
    expect = area * density
    counts = np.floor(expect).astype(np.int64)
    counts += rng.random(len(area)) < (expect - counts)
    tri = np.repeat(np.arange(len(area)), counts)
    r1, r2 = rng.random(len(tri)), rng.random(len(tri))
    s = np.sqrt(r1)
    w = np.column_stack([1.0 - s, s * (1.0 - r2), s * r2])  # uniform barycentric
    f = np.asarray(mesh.triangles, dtype=np.int64)[tri]
    v = np.asarray(mesh.vertices_m, dtype=np.float64)
    pts = np.einsum("nk,nkj->nj", w, v[f])
    col = np.einsum("nk,nkj->nj", w, np.asarray(mesh.vertex_colors, dtype=np.float64)[f])
    colors = np.clip(np.rint(col), 0, 255).astype(np.uint8)
    return SurfaceSamples(pts, normals[tri], tri, colors, float(density**-0.5), total)


def survey_viewpoints(
    site_dir: str | os.PathLike[str] | None, world: World, default_density: float = 0.05
) -> tuple[np.ndarray, PinholeCamera, str]:
    """Camera poses to test visibility from: the site's survey, else the default survey plan.

    Returns:
        (M, 4, 4) ``T_map_cam`` (OpenCV camera frame), the camera, and a sentence saying
        where they came from (for the figures).
    """
    from virtr.survey.config import SurveyConfig
    from virtr.survey.plan import plan_survey
    from virtr.survey.run import CAMERAS_FILE, read_cameras

    path = None if site_dir is None else Path(site_dir) / "truth" / CAMERAS_FILE
    if path is not None and path.is_file():
        _, T, cam = read_cameras(path)
        return T, cam, f"survey cameras from {path.name} ({len(T)} photos)"
    hf = world.heightfield
    plan = plan_survey(
        SurveyConfig(density=default_density),
        world.extent_xy_m,
        world.default_route_xy_m,
        hf.sample,
        lambda xy: hf.sample(xy, "surface"),
    )
    return (
        plan.T_map_cam,
        plan.camera,
        f"no survey found: default survey plan at density {default_density} "
        f"({len(plan)} viewpoints, nadir/forward/oblique)",
    )


def triangle_candidates(
    centroids_m: np.ndarray,
    normals: np.ndarray,
    T_map_cam: np.ndarray,
    camera: PinholeCamera,
    rng: np.random.Generator,
    candidates: int = 6,
    max_incidence_deg: float = 80.0,
    max_range_m: float = 60.0,
    tile_m: float = 8.0,
) -> np.ndarray:
    """(F, K) int32 indices of cameras that may see each triangle, random order, -1 = none.

    A camera may see a triangle when the centroid is in its image, at most ``max_range_m``
    away, and the triangle faces it within ``max_incidence_deg``. Triangles are processed in
    ``tile_m`` xy tiles; a camera whose view cone (half the image diagonal's angle) or range
    misses a tile's bounding sphere is skipped for the whole tile.
    """
    R = np.asarray(T_map_cam[:, :3, :3], dtype=np.float32)
    C = np.asarray(T_map_cam[:, :3, 3], dtype=np.float32)
    axis = R[:, :, 2]  # optical axes in the map frame
    half_w = max(camera.cx, camera.width_px - camera.cx) / camera.fx
    half_h = max(camera.cy, camera.height_px - camera.cy) / camera.fy
    half_diag = float(np.arctan(np.hypot(half_w, half_h)))
    cos_max = np.float32(np.cos(np.radians(max_incidence_deg)))
    P = np.asarray(centroids_m, dtype=np.float32)
    Nrm = np.asarray(normals, dtype=np.float32)
    out = np.full((len(P), candidates), -1, dtype=np.int32)
    key = np.floor(P[:, :2] / tile_m).astype(np.int64)
    key = (key[:, 0] - key[:, 0].min()) * (key[:, 1].max() - key[:, 1].min() + 1) + (
        key[:, 1] - key[:, 1].min()
    )
    order = np.argsort(key, kind="stable")
    bounds = np.flatnonzero(np.diff(key[order])) + 1
    for idx in np.split(order, bounds):
        p, n = P[idx], Nrm[idx]
        lo, hi = p.min(axis=0), p.max(axis=0)
        centre, rho = 0.5 * (lo + hi), 0.5 * float(np.linalg.norm(hi - lo)) + 0.01
        w = centre - C
        dist = np.linalg.norm(w, axis=1)
        ang = np.arccos(np.clip(np.einsum("mj,mj->m", w, axis) / np.maximum(dist, 1e-9), -1, 1))
        reach = np.arcsin(np.clip(rho / np.maximum(dist, 1e-9), 0.0, 1.0))
        near = dist <= rho + max_range_m
        cams = np.flatnonzero(near & ((dist <= rho) | (ang <= half_diag + reach)))
        if len(cams) == 0:
            continue
        M = len(cams)
        Rm, Cm = R[cams], C[cams]
        # Camera-frame coordinates R_m^T (p - C_m) = p @ R_m - C_m @ R_m as one product.
        pc = (p @ Rm.transpose(1, 0, 2).reshape(3, 3 * M)).reshape(len(p), M, 3)
        pc -= np.einsum("mj,mjk->mk", Cm, Rm)[None]
        z = pc[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = camera.fx * pc[..., 0] / z + camera.cx
            v = camera.fy * pc[..., 1] / z + camera.cy
        ok = (z > 0.1) & (u >= 0) & (u < camera.width_px) & (v >= 0) & (v < camera.height_px)
        # Facing: n . (C - p) > cos_max * |C - p|, and |C - p| = |pc| (a rotation).
        facing = n @ Cm.T - np.sum(n * p, axis=1, keepdims=True)
        rng_m = np.sqrt(np.einsum("cmk,cmk->cm", pc, pc))
        ok &= (facing > cos_max * rng_m) & (rng_m <= max_range_m)
        # Up to K valid cameras per triangle in random order: shuffle within each row.
        r, c = np.nonzero(ok)
        srt = np.argsort(r + rng.random(len(r)), kind="stable")
        r, c = r[srt], c[srt]
        first = np.searchsorted(r, np.arange(len(p)))
        rank = np.arange(len(r)) - first[r]
        keep = rank < candidates
        out[idx[r[keep]], rank[keep]] = cams[c[keep]]
    return out


def visible_mask(
    mesh: WorldMesh,
    points_m: np.ndarray,
    normals: np.ndarray,
    point_candidates: np.ndarray,
    camera_centres_m: np.ndarray,
    min_views: int = 2,
    scene: object | None = None,
    batch: int = 2_000_000,
) -> np.ndarray:
    """(N,) bool: at least ``min_views`` of each point's candidate cameras see it unoccluded.

    Args:
        points_m: (N, 3) points on the mesh, map frame, metres.
        normals: (N, 3) their unit surface normals (rays start 2 mm off the surface).
        point_candidates: (N, K) camera indices to try in order, -1 = none.
        camera_centres_m: (M, 3) camera centres, map frame, metres.
        scene: an Open3D RaycastingScene of ``mesh`` to reuse, or None to build one.
    """
    import open3d as o3d

    if scene is None:
        scene = raycasting_scene(mesh)
    N, K = point_candidates.shape
    views = np.zeros(N, dtype=np.int16)
    C = np.asarray(camera_centres_m, dtype=np.float64)
    for r in range(K):
        todo = np.flatnonzero((views < min_views) & (point_candidates[:, r] >= 0))
        for lo in range(0, len(todo), batch):
            idx = todo[lo : lo + batch]
            origin = points_m[idx] + 0.002 * normals[idx]
            rays = np.hstack([origin, C[point_candidates[idx, r]] - origin]).astype(np.float32)
            occ = scene.test_occlusions(o3d.core.Tensor(rays), tnear=0.0, tfar=1.0).numpy()
            views[idx] += ~occ.astype(bool)
    return views >= min_views


def raycasting_scene(mesh: WorldMesh) -> object:
    """An Open3D RaycastingScene holding ``mesh`` (float32 vertices)."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.asarray(mesh.vertices_m, dtype=np.float32)),
        o3d.core.Tensor(np.asarray(mesh.triangles, dtype=np.uint32)),
    )
    return scene


@dataclass(frozen=True)
class VisibleSurface:
    """Samples of a truth mesh with their visibility from a set of cameras.

    Attributes:
        samples: all samples.
        visible: (N,) bool per sample.
        triangle_visible: (F,) bool: a sample of the triangle (or, for a triangle too small to
            get one, its centroid) is visible.
        viewpoints: where the cameras came from (a sentence).
        num_cameras: cameras used.
    """

    samples: SurfaceSamples
    visible: np.ndarray
    triangle_visible: np.ndarray
    viewpoints: str
    num_cameras: int


def visible_surface(
    world: World,
    site_dir: str | os.PathLike[str] | None,
    spacing_m: float,
    rng: np.random.Generator,
    min_views: int = 2,
    max_cameras: int = 2000,
    candidates: int = 6,
    max_incidence_deg: float = 80.0,
    default_density: float = 0.05,
    max_points: int = 15_000_000,
    scene: object | None = None,
) -> VisibleSurface:
    """Sample ``world.mesh`` and test every sample's visibility from the survey's cameras.

    The cameras are ``SITE/truth/survey_cameras.json`` when it exists, else the default survey
    plan over the world (:func:`survey_viewpoints`), thinned evenly along the flight to at most
    ``max_cameras``.
    """
    mesh = world.mesh
    T, cam, source = survey_viewpoints(site_dir, world, default_density)
    if len(T) > max_cameras:
        T = T[np.unique(np.linspace(0, len(T) - 1, max_cameras).round().astype(int))]
    samples = sample_surface(mesh, spacing_m, rng, max_points)
    area, normals, centroids = triangle_geometry(mesh)
    cand = triangle_candidates(centroids, normals, T, cam, rng, candidates, max_incidence_deg)
    if scene is None:
        scene = raycasting_scene(mesh)
    centres = T[:, :3, 3]
    vis = visible_mask(
        mesh,
        samples.points_m,
        samples.normals,
        cand[samples.triangle_ids],
        centres,
        min_views,
        scene,
    )
    F = len(area)
    tri_vis = np.zeros(F, dtype=bool)
    tri_vis[samples.triangle_ids[vis]] = True
    unsampled = np.flatnonzero((np.bincount(samples.triangle_ids, minlength=F) == 0) & (area > 0))
    if len(unsampled):
        tri_vis[unsampled] = visible_mask(
            mesh,
            centroids[unsampled],
            normals[unsampled],
            cand[unsampled],
            centres,
            min_views,
            scene,
        )
    return VisibleSurface(samples, vis, tri_vis, source, len(T))
