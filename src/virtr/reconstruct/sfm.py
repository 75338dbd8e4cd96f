"""Structure from motion of a site's aerial photos with COLMAP (pycolmap, CPU), georegistered.

The recipe of :func:`run_sfm`:

1. scan SITE/images: skip (or refuse) photos that do not decode, read EXIF GPS;
2. SIFT features (CPU, images capped at ``max_image_size_px``), focal priors from EXIF;
3. match pairs: exhaustive for small sets, spatial (GPS) or sequential for large ones;
4. incremental mapping with a bounded bundle-adjustment budget (or GLOMAP's global mapper,
   ``mapper="global"``); intrinsics are refined for real photos and held at their exact
   EXIF values for the twin's rendered ones; every connected component is reported, the
   largest is kept;
5. georegister: by ground control points when ``gcp_file`` is given (:mod:`.gcp`: triangulated
   marks, robust fit, leave-one-out checkpoints); else EXIF GPS -> site ENU (origin from
   SITE/site.json, or the GPS centroid written there), robust Sim(3) of the camera centres ->
   the model is metric and z-up in the map frame. Without either: align to
   ``reference_cloud`` if given, else scale stays unknown;
6. write SITE/sfm atomically: COLMAP .bin model, ``T_site_sfm.json``, ``config.json`` and,
   last, ``report.json`` (built in a temporary sibling and swapped in whole).

Example:
    >>> from virtr.reconstruct import SfmConfig, run_sfm
    >>> result = run_sfm("my_site", SfmConfig(max_image_size_px=1200))  # doctest: +SKIP
    >>> result.images_registered, result.gps_rms_m  # doctest: +SKIP
"""

from __future__ import annotations

import contextlib
import os
import shutil
import time
from pathlib import Path

import numpy as np

from virtr.core.config import config_to_dict
from virtr.core.errors import DataError, InputError
from virtr.io.atomic import atomic_dir, write_json
from virtr.io.exif import read_focal
from virtr.reconstruct.config import SfmConfig
from virtr.reconstruct.georegister import decompose_similarity, fit_sim3_ransac
from virtr.reconstruct.photos import gps_to_enu, load_or_create_geo_origin, scan_photos
from virtr.reconstruct.report import SfmResult, gps_stats

MIN_PHOTOS = 3


@contextlib.contextmanager
def _quiet_colmap():
    """Keep COLMAP's INFO logging off stderr for the duration."""
    import pycolmap

    old = pycolmap.logging.minloglevel
    pycolmap.logging.minloglevel = 2
    try:
        yield
    finally:
        pycolmap.logging.minloglevel = old


def choose_matcher(n_images: int, n_gps: int, config: SfmConfig) -> str:
    """The pair-selection strategy for ``n_images`` photos of which ``n_gps`` have GPS."""
    if config.matcher != "auto":
        return config.matcher
    if n_images <= config.exhaustive_max_images:
        return "exhaustive"
    return "spatial" if n_gps >= 0.5 * n_images else "sequential"


def _extract(db: Path, images: Path, names: tuple[str, ...], config: SfmConfig) -> None:
    import pycolmap

    ex = pycolmap.FeatureExtractionOptions()
    ex.max_image_size = config.max_image_size_px
    ex.num_threads = config.num_threads
    ex.sift.max_num_features = config.max_num_features
    reader = pycolmap.ImageReaderOptions()
    reader.camera_model = config.camera_model
    pycolmap.extract_features(
        db,
        images,
        image_names=list(names),
        camera_mode=pycolmap.CameraMode.AUTO,
        reader_options=reader,
        extraction_options=ex,
        device=pycolmap.Device.cpu,
    )
    if not config.use_exif_focal_prior:
        return
    database = pycolmap.Database.open(db)
    try:
        first = {}
        for im in database.read_all_images():
            first.setdefault(im.camera_id, im.name)
        for cam in database.read_all_cameras():
            if cam.camera_id not in first:
                continue
            try:
                f_px = read_focal(images / first[cam.camera_id]).focal_px
            except DataError:
                f_px = None
            if f_px is None or not np.isfinite(f_px):
                continue
            params = np.array(cam.params, dtype=np.float64)
            params[list(cam.focal_length_idxs())] = f_px
            cam.params = params
            cam.has_prior_focal_length = True
            database.update_camera(cam)
    finally:
        database.close()


def _match(db: Path, strategy: str, config: SfmConfig) -> None:
    import pycolmap

    m = pycolmap.FeatureMatchingOptions()
    m.num_threads = config.num_threads
    m.guided_matching = config.guided_matching
    v = pycolmap.TwoViewGeometryOptions()
    v.ransac.random_seed = config.seed
    common = dict(matching_options=m, verification_options=v, device=pycolmap.Device.cpu)
    if strategy == "exhaustive":
        pycolmap.match_exhaustive(db, **common)
    elif strategy == "sequential":
        p = pycolmap.SequentialPairingOptions()
        p.overlap = config.sequential_overlap
        pycolmap.match_sequential(db, pairing_options=p, **common)
    else:
        p = pycolmap.SpatialPairingOptions()
        p.max_num_neighbors = config.spatial_max_neighbors
        p.max_distance = config.spatial_max_distance_m
        pycolmap.match_spatial(db, pairing_options=p, **common)


def refine_intrinsics(images: Path, config: SfmConfig) -> bool:
    """Whether bundle adjustment refines focal length and distortion (see the config field)."""
    if config.refine_intrinsics is not None:
        return config.refine_intrinsics
    from virtr.survey.run import exact_intrinsics

    return not exact_intrinsics(images)  # held only for an ideal twin survey's exact pinhole


def _map(db: Path, images: Path, out: Path, config: SfmConfig, refine: bool) -> list:
    """Every model the mapper built, largest (images, then points) first.

    Args:
        db: the COLMAP database with features and verified matches.
        images: the photo folder.
        out: an empty folder for the mapper's models (out/0, out/1, ...).
        config: the stage's options (mapper, bundle-adjustment budget, seeds, threads).
        refine: refine focal length and distortion in bundle adjustment.
    """
    import pycolmap

    out.mkdir(parents=True, exist_ok=True)
    if config.mapper == "global":
        g = pycolmap.GlobalPipelineOptions()
        g.num_threads = config.num_threads
        g.random_seed = config.seed
        g.min_model_size = config.min_model_images
        g.multiple_models = True
        ba = g.mapper.bundle_adjustment
        ba.refine_focal_length = ba.refine_extra_params = refine
        ba.ceres.use_gpu = False
        g.mapper.global_positioning.use_gpu = False
        recs = pycolmap.global_mapping(db, images, out, options=g)
    else:
        o = pycolmap.IncrementalPipelineOptions()
        o.num_threads = config.num_threads
        o.random_seed = config.seed
        o.min_model_size = config.min_model_images
        o.multiple_models = True
        o.mapper.abs_pose_min_num_inliers = config.abs_pose_min_num_inliers
        o.triangulation.ignore_two_view_tracks = not config.keep_two_view_tracks
        o.ba_refine_focal_length = o.ba_refine_extra_params = refine
        o.mapper.abs_pose_refine_focal_length = o.mapper.abs_pose_refine_extra_params = refine
        o.ba_global_frames_ratio = o.ba_global_points_ratio = config.ba_global_ratio
        o.ba_global_max_num_iterations = config.ba_global_max_iterations
        o.ba_local_max_num_iterations = config.ba_local_max_iterations
        o.ba_global_max_refinements = config.ba_global_max_refinements
        recs = pycolmap.incremental_mapping(db, images, out, options=o)
    # read back from disk: the in-memory models also hold every unregistered database image
    models = [pycolmap.Reconstruction(out / str(k)) for k in recs if (out / str(k)).is_dir()]
    models = [r for r in models if r.num_reg_images() >= 2]
    return sorted(models, key=lambda r: (r.num_reg_images(), r.num_points3D()), reverse=True)


def _image_names(rec) -> tuple[str, ...]:
    return tuple(sorted(im.name for im in rec.images.values() if im.has_pose))


def _centres(rec) -> dict[str, np.ndarray]:
    """(3,) camera centre in the model frame per registered image name."""
    return {im.name: np.asarray(im.projection_center()) for im in rec.images.values()}


def _apply(rec, S: np.ndarray) -> None:
    import pycolmap

    scale, R, t = decompose_similarity(S)
    rec.transform(pycolmap.Sim3d(scale, pycolmap.Rotation3d(R), t))


def _no_model_error(n_images: int, images: Path) -> DataError:
    return DataError(
        f"SfM built no model from the {n_images} photos in {images}: no two photos share "
        "enough verified feature matches. Check that consecutive photos overlap (aim for "
        ">= 60% forward overlap), or try a larger max_image_size_px / max_num_features"
    )


def run_sfm(site_dir: str | os.PathLike[str], config: SfmConfig = SfmConfig()) -> SfmResult:  # noqa: B008
    """Structure from motion of SITE/images into a georegistered COLMAP model in SITE/sfm.

    Args:
        site_dir: the site folder (see DESIGN.md); reads SITE/images and SITE/site.json,
            writes SITE/sfm (replacing an old one only when the run succeeds) and, when the
            site has no geo origin yet and the photos have GPS, SITE/site.json.
        config: the stage's options.

    Returns:
        The run's figures (also written to SITE/sfm/report.json).

    Raises:
        InputError: fewer than 3 readable photos.
        DataError: the images folder is missing; corrupt photos with ``on_corrupt="error"``;
            the photos do not overlap (no model); the reference cloud cannot be read.
    """
    t0 = time.perf_counter()
    site = Path(site_dir)
    images = site / "images"
    photos = scan_photos(images)
    if photos.corrupt and config.on_corrupt == "error":
        raise DataError(
            f"corrupt or truncated photos in {images}: {', '.join(photos.corrupt)}; "
            "re-copy or delete them, or set on_corrupt='skip'"
        )
    if len(photos.good) < MIN_PHOTOS:
        raise InputError(
            f"SfM needs at least {MIN_PHOTOS} readable overlapping photos in {images}, found "
            f"{len(photos.good)}"
            + (f" (corrupt: {', '.join(photos.corrupt)})" * bool(photos.corrupt))
        )
    warnings: list[str] = []
    if photos.corrupt:
        warnings.append(f"skipped corrupt photos: {', '.join(photos.corrupt)}")
    sfm_dir = site / "sfm"
    with _quiet_colmap(), atomic_dir(sfm_dir) as tmp:
        db = tmp / "database.db"
        stage_s: dict[str, float] = {}
        t = time.perf_counter()
        _extract(db, images, photos.good, config)
        stage_s["extract"] = time.perf_counter() - t
        t = time.perf_counter()
        _match(db, choose_matcher(len(photos.good), len(photos.gps_llh), config), config)
        stage_s["match"] = time.perf_counter() - t
        t = time.perf_counter()
        refine = refine_intrinsics(images, config)
        models = _map(db, images, tmp / "_mapper", config, refine)
        stage_s["map"] = time.perf_counter() - t
        if not models:
            raise _no_model_error(len(photos.good), images)
        rec = models[0]
        components = tuple(_image_names(r) for r in models)
        if len(models) > 1:
            warnings.append(
                f"the photos form {len(models)} disconnected models "
                f"({', '.join(str(len(c)) for c in components)} images); kept the largest"
                + (" and merged the others by GPS where possible" * config.merge_components_by_gps)
            )
        t = time.perf_counter()
        align = _georegister(site, rec, photos, config, warnings, models[1:])
        stage_s["georegister"] = time.perf_counter() - t
        rec.write(tmp)
        shutil.rmtree(tmp / "_mapper", ignore_errors=True)
        registered = _image_names(rec)
        all_names = photos.good + photos.corrupt
        left_out = tuple(sorted(set(all_names) - set(registered)))
        if left_out:
            warnings.append(f"images not in the model: {', '.join(left_out)}")
        result = SfmResult(
            sfm_dir=sfm_dir,
            images_total=len(all_names),
            images_registered=len(registered),
            unregistered_images=left_out,
            corrupt_images=photos.corrupt,
            components=components,
            mean_reprojection_error_px=float(rec.compute_mean_reprojection_error()),
            num_points3D=int(rec.num_points3D()),
            elapsed_s=time.perf_counter() - t0,
            warnings=tuple(warnings),
            mapper=config.mapper,
            intrinsics_refined=refine,
            stage_s=stage_s,
            **align,
        )
        write_json(tmp / "T_site_sfm.json", _transform_doc(result))
        write_json(tmp / "config.json", config_to_dict(config))
        write_json(tmp / "report.json", result.to_dict())
    return result


def _transform_doc(r: SfmResult) -> dict:
    return {
        "T_site_sfm": r.T_site_sfm,
        "scale": r.scale if np.isfinite(r.scale) else None,
        "alignment": r.alignment,
        "convention": "p_site = T_site_sfm[:3, :3] @ p_sfm + T_site_sfm[:3, 3]; the COLMAP "
        "model in this folder is already transformed (p_sfm is the mapper's original frame)",
    }


def _fit_to_gps(rec, enu: dict, config: SfmConfig):
    """Robust Sim(3) site-from-model of ``rec``'s camera centres onto their GPS (ENU)."""
    centres = _centres(rec)
    names = [n for n in sorted(centres) if n in enu]
    if len(names) < config.min_gps_images:
        raise DataError(f"only {len(names)} images with GPS (need {config.min_gps_images})")
    src = np.array([centres[n] for n in names])
    dst = np.array([enu[n] for n in names])
    return fit_sim3_ransac(src, dst, config.gps_inlier_threshold_m, seed=config.seed)


def _merge_others(rec, others: list, enu: dict, config: SfmConfig, warnings: list[str]) -> None:
    """Georegister the smaller components by GPS and merge them into ``rec`` (in place)."""
    from virtr.reconstruct.merge import merge_georegistered

    for other in others:
        try:
            fit = _fit_to_gps(other, enu, config)
        except (DataError, InputError):
            continue
        # A component whose own poses do not agree with its GPS is mis-reconstructed (e.g. a
        # few images on a low-texture field): merging it would plant floaters downstream.
        inlier_share = float(np.mean(fit.inliers))
        if inlier_share < 0.8 or np.median(fit.residuals_m) > config.gps_inlier_threshold_m / 2:
            warnings.append(
                f"left out a disconnected component of {other.num_reg_images()} images: its "
                f"poses disagree with GPS ({100 * inlier_share:.0f} % within "
                f"{config.gps_inlier_threshold_m} m, median {np.median(fit.residuals_m):.1f} m)"
            )
            continue
        _apply(other, fit.S_dst_src)
        added = merge_georegistered(rec, other)
        if added:
            warnings.append(
                f"merged a disconnected component by GPS ({', '.join(added)}): placed to GPS "
                f"accuracy relative to the rest (its own Sim(3) scale {fit.scale:.4g}), "
                "not jointly bundle-adjusted"
            )


def _georegister(
    site: Path, rec, photos, config: SfmConfig, warnings: list[str], others: list = ()
) -> dict:
    """Align ``rec`` in place to the site frame; the alignment fields of :class:`SfmResult`.

    With GPS and ``config.merge_components_by_gps``, the ``others`` components are aligned by
    their own GPS and merged into ``rec``. With ``config.gcp_file`` the ground control points
    georegister it instead (:func:`virtr.reconstruct.gcp_site.georegister_site_model`)."""
    if config.gcp_file is not None:
        from virtr.reconstruct.gcp_site import georegister_site_model

        return georegister_site_model(site, rec, config, warnings)
    none = dict(
        georegistered=False,
        scale_known=False,
        alignment="none",
        T_site_sfm=np.eye(4),
        scale=float("nan"),
        gps_residuals_m={},
        gps_outliers=(),
        gps_rms_m=float("nan"),
        gps_median_m=float("nan"),
        gps_max_m=float("nan"),
    )
    centres = _centres(rec)
    with_gps = [n for n in sorted(centres) if n in photos.gps_llh]
    llh = np.array([photos.gps_llh[n] for n in with_gps]).reshape(-1, 3)
    usable = [n for n, v in zip(with_gps, llh, strict=True) if np.all(np.isfinite(v))]
    if len(usable) >= config.min_gps_images:
        all_llh = np.array([v for v in photos.gps_llh.values() if np.all(np.isfinite(v))])
        origin, _ = load_or_create_geo_origin(site, all_llh, write=False)
        enu = gps_to_enu(photos.gps_llh, origin)
        _warn_degenerate(np.array([enu[n] for n in usable]), warnings)
        try:
            fit = _fit_to_gps(rec, enu, config)
        except (DataError, InputError) as e:
            warnings.append(f"GPS georegistration failed ({e}); scale unknown")
            return none
        load_or_create_geo_origin(site, all_llh)
        _apply(rec, fit.S_dst_src)
        if config.merge_components_by_gps:
            _merge_others(rec, others, enu, config, warnings)
        after = _centres(rec)
        usable = [n for n in sorted(after) if n in enu]
        res = {n: float(np.linalg.norm(after[n] - enu[n])) for n in usable}
        outliers = tuple(n for n in usable if res[n] > config.gps_inlier_threshold_m)
        if outliers:
            warnings.append(
                f"GPS outliers (> {config.gps_inlier_threshold_m} m, not used): "
                + ", ".join(f"{n} {res[n]:.1f} m" for n in outliers)
            )
        rms, med, mx = gps_stats(np.array([res[n] for n in usable if n not in outliers]))
        return dict(
            georegistered=True,
            scale_known=True,
            alignment="gps",
            T_site_sfm=fit.S_dst_src,
            scale=fit.scale,
            gps_residuals_m=res,
            gps_outliers=outliers,
            gps_rms_m=rms,
            gps_median_m=med,
            gps_max_m=mx,
        )
    why = (
        f"only {len(usable)} registered images have EXIF GPS (need {config.min_gps_images})"
        if photos.gps_llh
        else "the photos have no EXIF GPS"
    )
    if config.reference_cloud is not None:
        from virtr.reconstruct.scale import align_to_reference_cloud

        xyz = np.array([p.xyz for p in rec.points3D.values()])
        fit = align_to_reference_cloud(xyz, config.reference_cloud, seed=config.seed)
        _apply(rec, fit.S_ref_src)
        warnings.append(
            f"{why}: aligned to the reference cloud instead "
            f"(fitness {fit.fitness:.2f}, inlier RMSE {fit.inlier_rmse_m:.3f} m)"
        )
        return dict(
            none,
            georegistered=True,
            scale_known=True,
            alignment="reference_cloud",
            T_site_sfm=fit.S_ref_src,
            scale=fit.scale,
        )
    warnings.append(
        f"SCALE UNKNOWN: {why}, so the model is in COLMAP's arbitrary frame (not metric, not "
        "z-up). Add GPS tags to the photos, or give SfmConfig.reference_cloud (a PLY of the "
        "site in map-frame metres) to recover scale and pose by ICP"
    )
    return none


def _warn_degenerate(dst: np.ndarray, warnings: list[str]) -> None:
    sv = np.linalg.svd(dst - dst.mean(axis=0), compute_uv=False)
    if sv[0] > 0 and sv[1] / sv[0] < 0.05:
        warnings.append(
            "GPS camera centres are nearly collinear (one straight flight line): roll about "
            "the line is poorly constrained; fly a second line for a reliable z-up"
        )
