"""The ``mvs`` dense backend: CPU multi-view stereo from the SfM poses -> SITE/recon.

Recipe of :func:`run_mvs`:

1. read the georegistered COLMAP model in SITE/sfm (pycolmap) and, per registered image, its
   photo: resize by ``image_scale``, undistort (radial / OpenCV models), contrast-normalise;
2. choose stereo partners from the sparse points' co-visibility: shared points, median
   triangulation angle and optical-axis angle (:func:`~virtr.reconstruct.mvs_stereo.choose_pairs`);
3. per reference view and partner: rectification onto a plane parallel to the baseline,
   ``StereoSGBM`` over the disparity range of the shared sparse points' depths widened by
   ``depth_stretch``, disparity -> depth on the view's own pixel grid; the pair depths of a
   view are merged where they agree;
4. multi-view consistency: keep a pixel's 3D point only if >= ``min_consistent_views`` of its
   neighbour views' depth maps agree within ``depth_tolerance`` (relative); move it by their
   mean depth ratio;
5. fuse every kept point into ``voxel_size_m`` cubes (mean position and colour), estimate
   normals turned towards the cameras;
6. mesh: screened Poisson, cropped by density and to the cloud (:mod:`~virtr.reconstruct.meshing`);
7. write SITE/recon (cloud, mesh, DSM, orthophoto, recon.json) atomically with
   :func:`~virtr.reconstruct.products.write_recon`.

Frames: the SfM model is already in the site frame (local ENU, metres), so the cloud is too.

Example:
    >>> from virtr.reconstruct.mvs import MvsConfig, run_mvs
    >>> result = run_mvs("my_site", MvsConfig(image_scale=0.5))  # doctest: +SKIP
    >>> result.figures["points_fused"]  # doctest: +SKIP
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from virtr.core.config import config_to_dict
from virtr.core.errors import DataError, InputError
from virtr.reconstruct.meshing import poisson_mesh, robust_box_mask
from virtr.reconstruct.mvs_config import MvsConfig
from virtr.reconstruct.mvs_fusion import (
    VoxelAccumulator,
    combine_depths,
    consistency_filter,
    oriented_normals,
)
from virtr.reconstruct.mvs_stereo import View, choose_pairs, load_view, pair_depth
from virtr.reconstruct.products import Reconstruction, write_recon

__all__ = ["MvsConfig", "MvsResult", "run_mvs", "read_sfm_model"]

_RUN_SFM = "run SfM first: `virtr reconstruct --site SITE` or virtr.reconstruct.run_sfm(SITE)"


@dataclass(frozen=True)
class MvsResult:
    """What :func:`run_mvs` wrote.

    Attributes:
        recon_dir: SITE/recon.
        recon: the fused cloud (site frame, float64) with normals, colours and mesh.
        figures: views used, pairs, points before / after filtering, fused points, mesh
            size, seconds per stage (``seconds``), also in recon.json.
        warnings: plain-language notes (scale unknown, views without partners, ...).
    """

    recon_dir: Path
    recon: Reconstruction
    figures: dict[str, Any]
    warnings: tuple[str, ...] = ()

    def summary(self) -> str:
        """A few human-readable lines of the main figures."""
        f = self.figures
        s = ", ".join(f"{k} {v:.1f}" for k, v in f["seconds"].items())
        lines = [
            f"{f['views_used']} views ({f['image_size_px'][0]} x {f['image_size_px'][1]} px), "
            f"{f['pairs']} stereo pairs, {f['views_without_pairs']} views without a partner",
            f"points: {f['points_raw']} from stereo, {f['points_filtered']} after the "
            f"{f['min_consistent_views']}-view consistency filter, {f['points_fused']} fused "
            f"({f['voxel_size_m']} m voxels); mesh {f['mesh_vertices']} vertices, "
            f"{f['mesh_triangles']} triangles",
            f"seconds: {s}; total {f['total_s']:.1f}",
        ]
        return "\n".join(lines + [f"warning: {w}" for w in self.warnings])


def read_sfm_model(site_dir: str | os.PathLike[str]):
    """The COLMAP model of SITE/sfm (pycolmap.Reconstruction) and its report (dict or {}).

    Raises:
        DataError: no model in SITE/sfm, or it holds fewer than 2 registered images.
    """
    import pycolmap

    sfm = Path(site_dir) / "sfm"
    if not (sfm.is_dir() and any((sfm / f"images{e}").is_file() for e in (".bin", ".txt"))):
        raise DataError(f"{sfm} holds no COLMAP model; {_RUN_SFM}")
    try:
        rec = pycolmap.Reconstruction(str(sfm))
    except Exception as exc:  # pycolmap raises plain RuntimeError / ValueError
        raise DataError(f"cannot read the COLMAP model in {sfm} ({exc}); {_RUN_SFM}") from None
    n = sum(1 for im in rec.images.values() if im.has_pose)
    if n < 2:
        raise DataError(
            f"the model in {sfm} has {n} registered image(s); multi-view stereo needs >= 2 "
            "overlapping images: add photos with more overlap and re-run SfM"
        )
    report = {}
    if (sfm / "report.json").is_file():
        try:
            report = json.loads((sfm / "report.json").read_text())
        except (OSError, json.JSONDecodeError):
            report = {}
    return rec, report


def _select_images(rec, max_views: int | None) -> list:
    ims = sorted((im for im in rec.images.values() if im.has_pose), key=lambda im: im.name)
    if max_views is not None and len(ims) > max_views:
        keep = np.unique(np.linspace(0, len(ims) - 1, max_views).round().astype(int))
        ims = [ims[k] for k in keep]
    return ims


def run_mvs(site_dir: str | os.PathLike[str], config: MvsConfig = MvsConfig()) -> MvsResult:  # noqa: B008
    """Dense reconstruction of a site from its SfM model into SITE/recon (see module recipe).

    Args:
        site_dir: the site folder; reads SITE/sfm and SITE/images, writes SITE/recon
            (replacing an old one only when the run succeeds).
        config: the stage's options.

    Raises:
        DataError: no SfM model (run SfM first), < 2 registered images, missing photos, or no
            stereo pair / no consistent depth (photos overlap too little or lack texture).
    """
    import cv2
    import open3d as o3d

    cv2.setNumThreads(config.num_threads)
    t_start = time.perf_counter()
    seconds: dict[str, float] = {}
    site = Path(site_dir)
    rec, report = read_sfm_model(site)
    warnings: list[str] = []
    if report and not report.get("scale_known", True):
        warnings.append("SCALE UNKNOWN: the SfM model is not georegistered, so the cloud is "
                        "in COLMAP's arbitrary frame (not metres, not z-up)")  # fmt: skip

    t0 = time.perf_counter()
    images = _select_images(rec, config.max_views)
    views = [load_view(rec, im, site / "images", config) for im in images]
    xyz_by_id = {int(k): np.asarray(p.xyz) for k, p in rec.points3D.items()}
    seconds["load"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    choice = choose_pairs(views, xyz_by_id, config)
    n_pairs = sum(len(p) for p in choice.partners)
    if n_pairs == 0:
        raise DataError(
            f"no image pair of {site / 'sfm'} qualifies for stereo (>= "
            f"{config.min_shared_points} shared points, triangulation angle "
            f"{config.min_triangulation_angle_deg}-{config.max_triangulation_angle_deg} deg); "
            "fly the survey again with more overlap (in Python: relax MvsConfig.min_shared_points "
            "or the angle limits)"
        )
    seconds["pairs"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    depths, pair_info = _depth_maps(views, choice, xyz_by_id, config)
    seconds["stereo"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    acc = VoxelAccumulator(config.voxel_size_m)
    n_raw = n_kept = 0
    for i, vi in enumerate(views):
        if not np.any(depths[i] > 0):
            continue
        others = [(depths[j], views[j]) for j in choice.neighbours[i] if np.any(depths[j] > 0)]
        X, idx, _, n_valid = consistency_filter(
            depths[i], vi, others, config.depth_tolerance, config.min_consistent_views
        )
        n_raw += n_valid
        n_kept += len(X)
        if len(X):
            d = vi.centre_m - X
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            acc.add(X, vi.rgb.reshape(-1, 3)[idx], d)
    if len(acc) == 0:
        raise DataError(
            f"no depth of the {len(views)} views is consistent across "
            f"{config.min_consistent_views} other views: the photos overlap too little or lack "
            "texture; fly the survey again with more overlap (in Python: lower "
            "MvsConfig.min_consistent_views)"
        )
    pts, rgb, dirs = acc.result()
    seconds["fusion"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    normals = oriented_normals(pts, dirs, config.normal_radius_m)
    seconds["normals"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    mesh = None
    if config.mesh:
        try:
            mesh = poisson_mesh(
                pts, normals, rgb, config.mesh_voxel_m, config.poisson_depth,
                config.mesh_density_quantile, config.mesh_max_distance_m, config.num_threads,
            )  # fmt: skip
        except InputError as exc:
            warnings.append(f"no mesh: {exc}")
    seconds["mesh"] = time.perf_counter() - t0

    H, W = views[0].shape
    no_partner = sum(1 for p in choice.partners if not p)
    if no_partner:
        warnings.append(f"{no_partner} of {len(views)} views have no stereo partner")
    figures: dict[str, Any] = {
        "views_registered": int(sum(1 for im in rec.images.values() if im.has_pose)),
        "views_used": len(views),
        "views_without_pairs": no_partner,
        "image_size_px": [int(W), int(H)],
        "pairs": n_pairs,
        "pair_valid_share_median": float(np.median([p["valid"] for p in pair_info] or [0])),
        "pair_triangulation_angle_deg_median": float(np.median(list(choice.angle_deg.values()))),
        "points_raw": int(n_raw),
        "points_filtered": int(n_kept),
        "points_fused": len(pts),
        "min_consistent_views": config.min_consistent_views,
        "voxel_size_m": config.voxel_size_m,
        "mesh_vertices": 0 if mesh is None else len(mesh.vertices_m),
        "mesh_triangles": 0 if mesh is None else len(mesh.triangles),
        "seconds": seconds,
    }
    facts = ("images_registered", "alignment", "scale", "selfcheck", "intrinsics", "gcp")
    sfm_facts = {k: report.get(k) for k in facts}  # recon.json carries the SfM self-check
    recon = Reconstruction(
        pts, normals, rgb, mesh, backend="mvs",
        provenance={"config": config_to_dict(config), "sfm": sfm_facts},
    )  # fmt: skip
    t0 = time.perf_counter()
    figures["total_s"] = time.perf_counter() - t_start  # recon.json: up to the write
    # DSM / orthophoto on the cloud's robust xy box (a far floater would make the grid huge)
    box = pts[robust_box_mask(pts)]
    extent = np.r_[box[:, :2].min(axis=0), box[:, :2].max(axis=0)]
    out = write_recon(site, recon, figures, config.dsm_resolution_m, extent)
    seconds["write"] = time.perf_counter() - t0
    figures["total_s"] = time.perf_counter() - t_start
    return MvsResult(out, recon, figures, tuple(warnings))


def _depth_maps(views: list[View], choice, xyz_by_id: dict, config: MvsConfig):
    """Per view, its merged depth map ((H, W) float32 metres, 0 = none) and per-pair facts."""
    depths, info = [], []
    ids = np.array(sorted(xyz_by_id), np.int64)
    xyz_ids = (ids, np.array([xyz_by_id[int(k)] for k in ids]).reshape(-1, 3))
    for i, vi in enumerate(views):
        maps = []
        for j in choice.partners[i]:
            vj = views[j]
            if vj.shape != vi.shape:
                continue
            common = np.intersect1d(vi.point_ids, vj.point_ids, assume_unique=True)
            shared = xyz_ids[1][np.searchsorted(xyz_ids[0], common)]
            d, facts = pair_depth(vi, vj, shared, config)
            maps.append(d)
            info.append(dict(facts, ref=vi.name, src=vj.name))
        if maps:
            depths.append(combine_depths(maps, config.depth_tolerance))
        else:
            depths.append(np.zeros(vi.shape, np.float32))
    return depths, info
