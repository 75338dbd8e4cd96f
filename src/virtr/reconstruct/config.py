"""Configuration of the structure-from-motion stage (one frozen dataclass, field by field)."""

from __future__ import annotations

from dataclasses import dataclass

from virtr.core.errors import ConfigError

MATCHERS = ("auto", "exhaustive", "sequential", "spatial")
MAPPERS = ("incremental", "global")
CAMERA_MODELS = ("SIMPLE_PINHOLE", "PINHOLE", "SIMPLE_RADIAL", "RADIAL", "OPENCV", "FULL_OPENCV")
"""COLMAP camera models SfM may start from (those the ``mvs`` backend undistorts)."""


@dataclass(frozen=True)
class SfmConfig:
    """How :func:`virtr.reconstruct.run_sfm` turns SITE/images into a georegistered SITE/sfm.

    Example:
        >>> cfg = SfmConfig(max_image_size_px=1000)
        >>> cfg.matcher
        'auto'
    """

    max_image_size_px: int = 1600
    """Longest image side, pixels, that SIFT sees (COLMAP downsamples internally; keypoints
    and the model stay in full-resolution pixels). -1 uses full resolution. The main CPU knob."""

    max_num_features: int = 8192
    """Most SIFT features kept per image."""

    matcher: str = "auto"
    """Pair selection: "exhaustive" (all pairs), "sequential" (neighbours in file-name order),
    "spatial" (nearest neighbours by EXIF GPS), or "auto": exhaustive up to
    ``exhaustive_max_images`` images, else spatial when most images have GPS, else sequential."""

    exhaustive_max_images: int = 60
    """Image count up to which "auto" matches all pairs."""

    sequential_overlap: int = 10
    """Neighbours matched per image by the sequential matcher."""

    spatial_max_neighbors: int = 30
    """Nearest GPS neighbours matched per image by the spatial matcher."""

    spatial_max_distance_m: float = 250.0
    """Largest GPS distance, metres, between two images the spatial matcher pairs."""

    guided_matching: bool = False
    """Re-match each verified pair guided by its epipolar geometry (slow on the CPU: 10x the
    matching time on the Seneca photos, without bridging more images)."""

    use_exif_focal_prior: bool = True
    """Seed each camera's focal length from EXIF (rescaled to the photo's actual size, for
    resized photos) instead of COLMAP's guess; falls back to COLMAP when EXIF lacks it."""

    camera_file: str | None = None
    """Optional calibrated camera (OpenCV YAML / JSON or COLMAP cameras.txt, see
    :mod:`virtr.io.camera_calib`) for every photo: its model and parameters are used and held
    (unless ``refine_intrinsics`` is True)."""

    focal_policy: str = "auto"
    """How bundle adjustment treats the focal length when intrinsics are refined: "auto"
    holds it at its prior while mapping and frees it in a final bundle adjustment only when
    oblique views decouple it from the flying height (see ``oblique_*``); "hold" always holds
    it; "refine" refines it throughout (COLMAP's default; on flat nadir surveys it drifts)."""

    oblique_angle_deg: float = 20.0
    """A photo is oblique when its optical axis is this many degrees off the ground normal."""

    oblique_min_share: float = 0.2
    """Share of oblique photos above which "auto" frees the focal length at the end."""

    camera_model: str = "OPENCV"
    """COLMAP camera model; one camera per distinct (size, EXIF) group of photos. OPENCV
    (fx, fy, cx, cy, radial k1 k2, tangential p1 p2: the Brown model OpenDroneMap uses by
    default) takes a small drone lens; SIMPLE_RADIAL (one radial term) cannot take its k2 and
    bends the map into a bowl: on the twin's realistic parking survey (true k1 -0.11, k2 0.03)
    SIMPLE_RADIAL left the ground 22 cm low 95 m from the block's centre and the cloud 13.7 cm
    median from the truth, OPENCV 6.5 cm, OPENCV with ``refine_principal_point`` 3.2 cm."""

    refine_principal_point: bool = True
    """Also free the principal point in the final bundle adjustment that frees the focal
    length, which runs only when oblique views decouple them from the flying height (see
    ``focal_policy``); otherwise it is held at the image centre (COLMAP's default: nadir views
    alone cannot tell it from a camera tilt). A lens mounted 6.5 px off centre, held there,
    left the twin's realistic survey 0.54 % off in focal length with a 7 cm bowl at 50 m;
    freed, 0.11 % and 1 cm."""

    mapper: str = "incremental"
    """Pose solver: "incremental" (COLMAP's incremental mapper: registers one image at a time
    with local and periodic global bundle adjustment; robust, the default) or "global"
    (GLOMAP, built into pycolmap >= 3.12: rotation averaging, then global positioning and
    one bundle adjustment; faster on large connected sets, but an image with few matches can
    be placed far off, which georegistration then reports as a GPS outlier)."""

    refine_intrinsics: bool | None = None
    """Refine focal length and distortion in bundle adjustment. None (auto): refine, unless
    the photos were rendered by ``virtr survey --realism ideal`` (its survey_summary.json says
    ``exact_intrinsics``: an exact pinhole whose EXIF focal length is exact; the default
    ``drone`` realism's photos are refined like real ones). Refining them on nadir photos of a
    nearly flat scene is ill-posed (focal length trades against flying height) and made the
    incremental mapper's bundle adjustment collapse on the twin's parking survey."""

    ba_global_ratio: float = 1.4
    """The incremental mapper runs a global bundle adjustment each time the registered
    images or the 3D points have grown by this factor since the last one (COLMAP's default
    1.1 runs ~50 on 300 photos; 1.4 about 17, same accuracy on the twin's surveys). >= 1.01."""

    ba_global_max_iterations: int = 25
    """Most Levenberg-Marquardt iterations of one global bundle adjustment (-1: unlimited)."""

    ba_local_max_iterations: int = 15
    """Most iterations of one local bundle adjustment after each registration (-1: unlimited)."""

    ba_global_max_refinements: int = 2
    """Global adjustment + re-triangulation + filtering rounds per global refinement."""

    min_model_images: int = 3
    """Smallest connected component the mapper keeps (components are reported)."""

    abs_pose_min_num_inliers: int = 15
    """2D-3D inliers needed to register a new image (COLMAP's default is 30)."""

    keep_two_view_tracks: bool = True
    """Triangulate points seen in only two images (helps sparse aerial overlap)."""

    merge_components_by_gps: bool = True
    """When the mapper returns disconnected components, georegister each one with enough GPS
    and merge it into the largest (placed to GPS accuracy, not jointly bundle-adjusted).
    False keeps only the largest component."""

    gps_inlier_threshold_m: float = 10.0
    """Largest GPS residual, metres, of an image used by the robust Sim(3) fit; images above
    it are reported as GPS outliers (consumer GPS is good to a few metres)."""

    min_gps_images: int = 3
    """Registered images with GPS needed to georegister; below it scale stays unknown."""

    reference_cloud: str | None = None
    """Optional PLY of the site in map-frame metres; when the photos lack GPS the model is
    aligned to it by Sim(3) (FPFH + RANSAC, then ICP with scale). None: no fallback."""

    gps_fit: str = "gls"
    """How the Sim(3) onto the GPS is refined after the robust fit: "gls", generalized least
    squares under the time-correlated GNSS error below over the photos' capture times (EXIF
    DateTimeOriginal; :mod:`virtr.reconstruct.gps_bias`: a drifting bias is not taken for a
    scale), or "ols", plain least squares on the inliers (also used without capture times)."""

    gps_bias_sigma_m: float = 1.27
    """Standard deviation of the GNSS bias per horizontal axis, metres (a standalone receiver:
    1-3 m horizontal RMS; 1.27 m per axis is the twin's drone GNSS, 1.8 m RMS)."""

    gps_bias_time_constant_s: float = 300.0
    """Correlation time of the GNSS bias (first-order Gauss-Markov), seconds (minutes for a
    standalone receiver; GLS is not sensitive to it within a factor of 2.5, see
    benchmarks/bench_gps_bias_fit.py)."""

    gps_noise_sigma_m: float = 0.35
    """White GNSS noise per fix and horizontal axis, metres; the vertical sigmas of the GLS
    fit are ``gps_prior_vertical_factor`` times the horizontal ones."""

    takeoff_altitude_m: float | None = None
    """Altitude of the ground at the take-off point from an independent source (a survey
    mark, a map or DEM), metres, in the datum of the photos' GPS altitudes. The photos' own
    take-off altitude (GPS altitude - DJI RelativeAltitude) minus it is the barometer's
    offset, taken off the GPS altitudes before georegistration and reported
    (:mod:`virtr.reconstruct.vertical`); the self-check compares the model with it. None: the
    altitude a ``virtr survey`` noted beside its photos, else no reference (unchecked)."""

    gps_priors: bool = True
    """Use the photos' EXIF GPS as weighted position priors in the incremental mapper's
    bundle adjustment (COLMAP pose priors in the site frame, Cauchy loss), not only in the
    Sim(3) afterwards (see :mod:`virtr.reconstruct.priors`). Needs ``min_gps_images`` photos
    with a full fix (latitude, longitude, altitude); the global mapper ignores priors."""

    gps_prior_sigma_m: float = 3.0
    """Horizontal sigma, metres, of a GPS position prior when the photo's EXIF has no
    GPSHPositioningError (consumer drone GNSS: 1-5 m)."""

    gps_prior_vertical_factor: float = 2.0
    """Vertical sigma of a GPS prior as a multiple of its horizontal sigma."""

    gcp_file: str | None = None
    """Optional OpenDroneMap ``gcp_list.txt`` of ground control points marked in the photos.
    When given, the model is georegistered by them (instead of by EXIF GPS): each point is
    triangulated from its marks, the model fitted onto them, and leave-one-out checkpoint
    residuals are reported (see :mod:`virtr.reconstruct.gcp`). The site's geo origin, when
    it has none yet, becomes the points' centroid."""

    gcp_checkpoints: tuple[str, ...] = ()
    """Names of control points held out of the fit (checkpoints, residuals reported)."""

    gcp_heights: str = "auto"
    """"known": fit a 3D similarity to the points; "unknown": level the model by its ground
    plane and fit east / north only; "auto": unknown when every height in the file is 0."""

    gcp_inlier_threshold_m: float = 1.0
    """Largest horizontal (3D with known heights) residual, metres, of a control point the
    robust fit keeps; points above it are reported as outliers."""

    gcp_bundle_adjust: bool = True
    """With known GCP heights, bundle-adjust the georegistered model with the control points
    held at their surveyed positions (:mod:`virtr.reconstruct.gcp_ba`): a similarity cannot
    unbend a bowed block, the adjustment can. False: the similarity alone."""

    on_corrupt: str = "skip"
    """What to do with unreadable or truncated photos: "skip" (listed in the result) or
    "error" (raise DataError naming them)."""

    num_threads: int = 2
    """CPU threads for extraction, matching and mapping."""

    seed: int = 0
    """Seed of COLMAP's RANSAC / mapper and of the Sim(3) RANSAC."""

    def __post_init__(self) -> None:
        if self.matcher not in MATCHERS:
            raise ConfigError(f"matcher must be one of {MATCHERS}, got {self.matcher!r}")
        if self.mapper not in MAPPERS:
            raise ConfigError(f"mapper must be one of {MAPPERS}, got {self.mapper!r}")
        if self.camera_model not in CAMERA_MODELS:
            raise ConfigError(
                f"camera_model must be one of {CAMERA_MODELS}, got {self.camera_model!r}"
            )
        if not self.ba_global_ratio >= 1.01:
            raise ConfigError(f"ba_global_ratio must be >= 1.01, got {self.ba_global_ratio}")
        for name in ("ba_global_max_iterations", "ba_local_max_iterations"):
            v = getattr(self, name)
            if v != -1 and v < 1:
                raise ConfigError(f"{name} must be -1 (unlimited) or >= 1, got {v}")
        if self.ba_global_max_refinements < 1:
            raise ConfigError("ba_global_max_refinements must be >= 1")
        if self.on_corrupt not in ("skip", "error"):
            raise ConfigError(f"on_corrupt must be 'skip' or 'error', got {self.on_corrupt!r}")
        if self.max_image_size_px != -1 and self.max_image_size_px < 64:
            raise ConfigError("max_image_size_px must be -1 (full size) or >= 64 pixels")
        if self.max_num_features < 64:
            raise ConfigError("max_num_features must be >= 64")
        if self.min_model_images < 2 or self.min_gps_images < 3:
            raise ConfigError("min_model_images must be >= 2 and min_gps_images >= 3")
        if self.focal_policy not in ("auto", "hold", "refine"):
            raise ConfigError(f"focal_policy must be auto, hold or refine: {self.focal_policy!r}")
        if not (0 < self.oblique_angle_deg < 90 and 0 < self.oblique_min_share <= 1):
            raise ConfigError("need 0 < oblique_angle_deg < 90 and 0 < oblique_min_share <= 1")
        if self.gcp_file is not None or self.gcp_checkpoints:
            self.gcp_options()  # validates the gcp_* fields
        if not (self.gps_prior_sigma_m > 0 and self.gps_prior_vertical_factor > 0):
            raise ConfigError("gps_prior_sigma_m and gps_prior_vertical_factor must be > 0")
        if self.gps_fit not in ("gls", "ols"):
            raise ConfigError(f"gps_fit must be 'gls' or 'ols', got {self.gps_fit!r}")
        if not (self.gps_bias_sigma_m >= 0 and self.gps_noise_sigma_m > 0
                and self.gps_bias_time_constant_s > 0):  # fmt: skip
            raise ConfigError("need gps_bias_sigma_m >= 0, gps_noise_sigma_m > 0 and "
                              "gps_bias_time_constant_s > 0")  # fmt: skip
        if not self.gps_inlier_threshold_m > 0 or self.num_threads < 1:
            raise ConfigError("gps_inlier_threshold_m must be > 0 m and num_threads >= 1")

    def gps_error_model(self):
        """The :class:`virtr.reconstruct.gps_bias.GpsErrorModel` of the ``gps_*`` fields."""
        from virtr.reconstruct.gps_bias import GpsErrorModel

        return GpsErrorModel(self.gps_bias_sigma_m, self.gps_bias_time_constant_s,
                             self.gps_noise_sigma_m, self.gps_prior_vertical_factor)  # fmt: skip

    def gcp_options(self):
        """The :class:`virtr.reconstruct.gcp.GcpOptions` of the ``gcp_*`` fields."""
        from virtr.reconstruct.gcp import GcpOptions

        return GcpOptions(
            checkpoints=tuple(self.gcp_checkpoints),
            heights=self.gcp_heights,
            inlier_threshold_m=self.gcp_inlier_threshold_m,
            seed=self.seed,
        )
