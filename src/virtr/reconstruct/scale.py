"""Scale and pose of a model without GPS: Sim(3) alignment to a reference cloud (Open3D).

The paper's alternative to GPS: register the SfM points to a metric cloud of the site (e.g. a
LiDAR map). Both clouds are first brought to a common size (RMS radius about the centroid),
then FPFH features + RANSAC with scale give a coarse Sim(3), refined by point-to-point ICP with
scale estimation and a final rigid point-to-plane ICP.

Example:
    >>> import numpy as np
    >>> from virtr.reconstruct.georegister import apply_similarity, similarity_matrix
    >>> from virtr.reconstruct.scale import align_to_reference_cloud
    >>> rng = np.random.default_rng(0)
    >>> x, y = rng.uniform(-20, 20, (2, 4000))
    >>> ref = np.c_[x, y, 2 * np.sin(x / 4) * np.cos(y / 5)]
    >>> S = similarity_matrix(0.1, np.eye(3), np.array([1.0, 0.0, 0.0]))
    >>> src = apply_similarity(np.linalg.inv(S), ref)
    >>> fit = align_to_reference_cloud(src, ref)  # doctest: +SKIP
    >>> round(fit.scale, 2)  # doctest: +SKIP
    0.1
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from virtr.core.errors import DataError, InputError
from virtr.core.sim3 import similarity_matrix


@dataclass(frozen=True)
class CloudFit:
    """A Sim(3) of a source cloud onto a reference cloud.

    Attributes:
        S_ref_src: (4, 4) similarity, ``p_ref = s R p_src + t``.
        scale: s, reference units (metres) per source unit.
        fitness: fraction of source points within the final correspondence distance.
        inlier_rmse_m: RMS distance of those correspondences, metres (reference units).
    """

    S_ref_src: np.ndarray
    scale: float
    fitness: float
    inlier_rmse_m: float


def _load(cloud: np.ndarray | str | os.PathLike[str]) -> np.ndarray:
    if isinstance(cloud, str | os.PathLike):
        import open3d as o3d

        pcd = o3d.io.read_point_cloud(os.fspath(cloud))
        pts = np.asarray(pcd.points)
        if len(pts) == 0:
            raise DataError(f"reference cloud {cloud} is empty or unreadable; give a PLY/PCD")
        return pts
    pts = np.asarray(cloud, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or not np.all(np.isfinite(pts)):
        raise InputError(f"a cloud must be finite (N, 3), got {pts.shape}")
    return pts


def _rms_radius(p: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum((p - p.mean(axis=0)) ** 2, axis=1))))


def align_to_reference_cloud(
    source: np.ndarray | str | os.PathLike[str],
    reference: np.ndarray | str | os.PathLike[str],
    voxel_m: float | None = None,
    seed: int = 0,
) -> CloudFit:
    """Similarity that maps ``source`` (arbitrary scale) onto ``reference`` (metres).

    Args:
        source: (N, 3) points (e.g. the SfM model's 3D points) or a PLY/PCD path.
        reference: (M, 3) metric points of the same area, or a PLY/PCD path.
        voxel_m: working voxel size in reference metres; default 1/40 of the reference's
            RMS radius.
        seed: seed of Open3D's RANSAC.

    Raises:
        InputError / DataError: bad or empty clouds.
        DataError: the registration found no consistent overlap.

    The source must cover roughly the same area as the reference (the initial scale is the
    ratio of their RMS radii); crop the reference to the surveyed area first.
    """
    import open3d as o3d

    reg = o3d.pipelines.registration
    src, ref = _load(source), _load(reference)
    if len(src) < 30 or len(ref) < 30:
        raise InputError("need at least 30 points in each cloud to register them")
    s0 = _rms_radius(ref) / max(_rms_radius(src), 1e-12)
    S0 = similarity_matrix(s0, np.eye(3), ref.mean(axis=0) - s0 * src.mean(axis=0))
    voxel = voxel_m or _rms_radius(ref) / 40.0

    def prep(p: np.ndarray):
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p))
        pc = pc.voxel_down_sample(voxel)
        pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=3 * voxel, max_nn=30))
        f = reg.compute_fpfh_feature(
            pc, o3d.geometry.KDTreeSearchParamHybrid(radius=6 * voxel, max_nn=100)
        )
        return pc, f

    src0 = src @ S0[:3, :3].T + S0[:3, 3]
    pc_s, f_s = prep(src0)
    pc_r, f_r = prep(ref)
    o3d.utility.random.seed(seed)
    coarse = reg.registration_ransac_based_on_feature_matching(
        pc_s,
        pc_r,
        f_s,
        f_r,
        True,
        3 * voxel,
        reg.TransformationEstimationPointToPoint(with_scaling=True),
        3,
        [reg.CorrespondenceCheckerBasedOnDistance(3 * voxel)],
        reg.RANSACConvergenceCriteria(100000, 0.999),
    )
    fine = reg.registration_icp(
        pc_s,
        pc_r,
        2 * voxel,
        coarse.transformation,
        reg.TransformationEstimationPointToPoint(with_scaling=True),
        reg.ICPConvergenceCriteria(max_iteration=100),
    )
    plane = reg.registration_icp(
        pc_s,
        pc_r,
        voxel,
        fine.transformation,
        reg.TransformationEstimationPointToPlane(),
        reg.ICPConvergenceCriteria(max_iteration=50),
    )
    if plane.fitness < 0.2:
        raise DataError(
            f"the model does not overlap the reference cloud (ICP fitness {plane.fitness:.2f}); "
            "crop the reference to the surveyed area or check it is the same site"
        )
    S = np.asarray(plane.transformation) @ S0
    scale = float(np.cbrt(np.linalg.det(S[:3, :3])))
    return CloudFit(S, scale, float(plane.fitness), float(plane.inlier_rmse))
