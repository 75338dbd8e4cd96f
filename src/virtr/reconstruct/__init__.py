"""Reconstruction from aerial imagery: structure from motion and georegistration.

The single library call is :func:`run_sfm` (SITE/images -> SITE/sfm); the pieces are usable
alone: :func:`fit_sim3_ransac` / :func:`umeyama_sim3` (pure numpy Sim(3)),
:func:`align_to_reference_cloud` (scale recovery without GPS, Open3D).
"""

from virtr.reconstruct.config import SfmConfig
from virtr.reconstruct.georegister import (
    Sim3Fit,
    apply_similarity,
    decompose_similarity,
    fit_sim3_ransac,
    similarity_matrix,
    umeyama_sim3,
)
from virtr.reconstruct.report import SfmResult
from virtr.reconstruct.scale import CloudFit, align_to_reference_cloud
from virtr.reconstruct.sfm import choose_matcher, run_sfm

__all__ = [
    "CloudFit",
    "SfmConfig",
    "SfmResult",
    "Sim3Fit",
    "align_to_reference_cloud",
    "apply_similarity",
    "choose_matcher",
    "decompose_similarity",
    "fit_sim3_ransac",
    "run_sfm",
    "similarity_matrix",
    "umeyama_sim3",
]
