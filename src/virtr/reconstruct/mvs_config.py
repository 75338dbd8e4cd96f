"""Configuration of the ``mvs`` dense backend (one frozen dataclass, field by field)."""

from __future__ import annotations

from dataclasses import dataclass

from virtr.core.errors import ConfigError

SGBM_MODES = ("sgbm", "3way", "hh", "hh4")


@dataclass(frozen=True)
class MvsConfig:
    """How :func:`virtr.reconstruct.mvs.run_mvs` turns SITE/sfm + SITE/images into SITE/recon.

    Example:
        >>> cfg = MvsConfig(image_scale=0.25)
        >>> cfg.pairs_per_view, cfg.voxel_size_m
        (2, 0.05)
    """

    image_scale: float = 0.5
    """Resize factor of the photos before stereo (1 = full size). The main CPU knob: stereo
    time falls with the square of it times the disparity range (which scales with it)."""

    max_views: int | None = None
    """Use at most this many registered images (evenly spread over the file-name order);
    None uses all."""

    pairs_per_view: int = 2
    """Stereo partners per reference view (each pair is one SGBM run)."""

    check_views: int = 8
    """Neighbour views (most shared sparse points) in which each depth is checked."""

    min_shared_points: int = 20
    """Least sparse 3D points two images must both observe to be paired."""

    min_triangulation_angle_deg: float = 4.0
    """Least median triangulation angle of a pair's shared points, degrees (depth precision)."""

    max_triangulation_angle_deg: float = 40.0
    """Largest median triangulation angle of a pair, degrees (matching gets hard beyond)."""

    max_view_angle_deg: float = 45.0
    """Largest angle between the optical axes of a pair, degrees (rectification distortion)."""

    max_baseline_tilt_deg: float = 40.0
    """Largest angle between a pair's baseline and either view's image plane, degrees. A
    pair rectifies onto a plane parallel to its baseline; a step along the optical axis (a
    forward-looking pass's consecutive photos: the epipole inside the image) cannot, so
    such a pair is not used."""

    local_contrast_sigma_px: float = 6.0
    """Gaussian sigma, pixels of the scaled image, of the local contrast normalisation applied
    before SGBM (subtract the local mean, divide by the local std): lifts weak texture such as
    low-contrast asphalt. 0 turns it off."""

    sgbm_block_size: int = 5
    """SGBM block size, pixels (odd, >= 3) at image_scale 0.5 of a ~1000 px photo; scaled with
    the working image width."""

    sgbm_mode: str = "3way"
    """OpenCV SGBM mode: "sgbm" (5 paths), "3way" (8 directions, multi-threaded, fast),
    "hh" (full 8 paths, slow), "hh4"."""

    sgbm_uniqueness_ratio: int = 10
    """SGBM uniqueness margin, percent: the best cost must beat the second best by this."""

    sgbm_p1: float = 8.0
    """SGBM small-jump penalty per channel and block pixel (P1 = p1 * channels * block^2)."""

    sgbm_p2: float = 32.0
    """SGBM large-jump penalty per channel and block pixel (P2 = p2 * channels * block^2)."""

    subpixel_iterations: int = 2
    """Lucas-Kanade refinement steps of the SGBM disparity (removes SGBM's pull towards whole
    pixels); 0 keeps SGBM's own sub-pixel estimate."""

    depth_stretch: float = 0.25
    """The disparity search covers the depths of the pair's shared sparse points (1st to 99th
    percentile along the rectified axis) widened by this fraction either way: from
    ``(1 - depth_stretch)`` times the nearest to ``(1 + depth_stretch)`` times the farthest
    (COLMAP's patch-match stereo widens its per-image depth range by the same 25 %). Sparse
    points lie mostly on the textured ground, so a range fitted to them alone cuts off what
    stands on it: on the realistic parking survey (nadir 20 m, obliques 15 m) a 4 px margin
    kept 0.4 % of the walls 2-4 m high."""

    max_disparities: int = 320
    """Cap on the SGBM disparity search range, pixels of the rectified (scaled) image."""

    depth_tolerance: float = 0.005
    """Relative depth difference within which two views agree (0.005 = 0.5 % of the depth).
    On the realistic parking survey, once the forward passes' walls are matched (10-30 m away
    on a 5 m baseline: a wider scatter than the nadir ground's), 1 % kept 46 % of the walls
    at 10.5 / 40 cm median / p90 and the whole cloud at 3.0 / 9.3 cm; 0.75 %: 43 %, 2.9 /
    7.8 cm; 0.5 %: 38 % of the walls at 8.2 / 29 cm, the cloud at 2.8 / 6.1 cm (offset
    removed)."""

    min_consistent_views: int = 2
    """Keep a pixel's 3D point only if >= this many other views' depth maps agree with it."""

    voxel_size_m: float = 0.05
    """Edge of the voxels in which the fused points are merged (mean position and colour)."""

    normal_radius_m: float = 0.3
    """Search radius of the normal estimation, metres."""

    mesh: bool = True
    """Build a mesh (screened Poisson, Open3D) of the fused cloud."""

    mesh_voxel_m: float = 0.1
    """Voxel size of the cloud handed to Poisson, metres (>= voxel_size_m; speed)."""

    poisson_depth: int = 10
    """Octree depth of the Poisson reconstruction (cell = scene extent / 2^depth)."""

    mesh_density_quantile: float = 0.02
    """Vertices whose Poisson density is below this quantile are removed."""

    mesh_max_distance_m: float = 0.3
    """Vertices farther than this from the fused cloud are removed (crops the mesh to the
    cloud's footprint and drops surfaces Poisson invented)."""

    dsm_resolution_m: float = 0.2
    """Cell size of the DSM and orthophoto written by ``write_recon``, metres."""

    num_threads: int = 2
    """CPU threads for OpenCV and Open3D."""

    seed: int = 0
    """Recorded for reproducibility (the backend itself draws no random numbers)."""

    def __post_init__(self) -> None:
        p = []
        if not 0.05 <= self.image_scale <= 1.0:
            p.append("image_scale must be in [0.05, 1]")
        if self.max_views is not None and self.max_views < 2:
            p.append("max_views must be None or >= 2")
        if self.pairs_per_view < 1 or self.check_views < 1 or self.min_shared_points < 1:
            p.append("pairs_per_view, check_views and min_shared_points must be >= 1")
        if not 0 < self.min_triangulation_angle_deg < self.max_triangulation_angle_deg < 90:
            p.append("need 0 < min_triangulation_angle_deg < max_triangulation_angle_deg < 90")
        if not 0 < self.max_view_angle_deg < 90:
            p.append("max_view_angle_deg must be in (0, 90)")
        if not 0 < self.max_baseline_tilt_deg < 90:
            p.append("max_baseline_tilt_deg must be in (0, 90)")
        if self.local_contrast_sigma_px < 0:
            p.append("local_contrast_sigma_px must be >= 0")
        if self.sgbm_block_size < 3 or self.sgbm_block_size % 2 == 0:
            p.append("sgbm_block_size must be odd and >= 3")
        if self.sgbm_mode not in SGBM_MODES:
            p.append(f"sgbm_mode must be one of {SGBM_MODES}")
        if not 0 <= self.subpixel_iterations <= 10:
            p.append("subpixel_iterations must be in 0..10")
        if not 0 <= self.depth_stretch < 1:
            p.append("depth_stretch must be in [0, 1)")
        if self.max_disparities < 16:
            p.append("max_disparities must be >= 16")
        if not 0 < self.depth_tolerance < 0.5:
            p.append("depth_tolerance must be in (0, 0.5)")
        if self.min_consistent_views < 0:
            p.append("min_consistent_views must be >= 0")
        if not (self.voxel_size_m > 0 and self.normal_radius_m > 0 and self.mesh_voxel_m > 0):
            p.append("voxel_size_m, normal_radius_m and mesh_voxel_m must be > 0 metres")
        if not 5 <= self.poisson_depth <= 13:
            p.append("poisson_depth must be in 5..13")
        if not 0 <= self.mesh_density_quantile < 1 or not self.mesh_max_distance_m > 0:
            p.append("mesh_density_quantile must be in [0, 1) and mesh_max_distance_m > 0")
        if not self.dsm_resolution_m > 0 or self.num_threads < 1:
            p.append("dsm_resolution_m must be > 0 and num_threads >= 1")
        if p:
            raise ConfigError("invalid MvsConfig: " + "; ".join(p))
