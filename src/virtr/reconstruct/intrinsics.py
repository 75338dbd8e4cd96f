"""Camera priors for SfM and the focal-length policy on nadir surveys.

Where each camera's starting intrinsics come from (:func:`set_camera_priors`):

* ``SfmConfig.camera_file`` (a calibrated camera, :mod:`virtr.io.camera_calib`): its model and
  parameters (rescaled to the photos' size) are written into the database and held;
* else EXIF (:func:`virtr.io.exif.read_focal`: FocalLength with FocalPlaneXResolution or
  the shipped sensor-width database, else FocalLengthIn35mmFilm): the focal length prior;
* else COLMAP's default guess (1.2 x the longest side), refined freely.

On nadir photos of flat ground the focal length trades against the flying height (scaling
both leaves the images unchanged to first order), so bundle adjustment can drift the focal
length by 10-20 % and shrink or stretch the model vertically. ``focal_policy="auto"`` holds the
focal length at its prior while mapping (distortion is still refined), then frees it in one
final bundle adjustment only when oblique views decouple it (at least ``oblique_min_share`` of
the registered photos look more than ``oblique_angle_deg`` off the ground normal). What was
done is recorded (:func:`finish_focal_policy`, in the SfM report's ``intrinsics``).

Example:
    >>> from virtr.reconstruct.config import SfmConfig
    >>> mapping_refinement({1: {"source": "focal_plane_resolution"}}, True, SfmConfig())
    (False, True)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from virtr.core.errors import DataError
from virtr.io.exif import read_focal


def set_camera_priors(db: Path, images: Path, config) -> dict[int, dict]:
    """Write each database camera's starting intrinsics; what was used per camera id.

    Returns:
        camera_id -> {"focal_prior_px": float | None, "source": str, "model": str}; source is
        "camera_file", an EXIF source ("focal_plane_resolution", "sensor_database",
        "35mm_equivalent") or "colmap_default".
    """
    import pycolmap

    calib = None
    if config.camera_file is not None:
        from virtr.io.camera_calib import read_camera_file

        calib = read_camera_file(config.camera_file)
    out: dict[int, dict] = {}
    database = pycolmap.Database.open(db)
    try:
        first: dict[int, str] = {}
        for im in database.read_all_images():
            first.setdefault(im.camera_id, im.name)
        for cam in database.read_all_cameras():
            if cam.camera_id not in first:
                continue
            info = {"focal_prior_px": None, "source": "colmap_default", "model": cam.model_name}
            if calib is not None:
                cam.model = getattr(pycolmap.CameraModelId, calib.model)
                cam.params = calib.scaled_to(cam.width, cam.height)
                cam.has_prior_focal_length = True
                info = {"source": "camera_file", "model": calib.model}
            elif config.use_exif_focal_prior:
                try:
                    f = read_focal(images / first[cam.camera_id])
                except DataError:
                    f = None
                if f is not None and f.focal_px is not None and np.isfinite(f.focal_px):
                    params = np.array(cam.params, dtype=np.float64)
                    params[list(cam.focal_length_idxs())] = f.focal_px
                    cam.params = params
                    cam.has_prior_focal_length = True
                    info["source"] = f.source
            info["focal_prior_px"] = float(cam.mean_focal_length())
            database.update_camera(cam)
            out[cam.camera_id] = info
    finally:
        database.close()
    return out


def mapping_refinement(priors: dict[int, dict], refine: bool, config) -> tuple[bool, bool]:
    """(refine focal length, refine distortion) while mapping.

    A calibrated camera file is held unless ``refine_intrinsics`` is True; ``refine`` False
    (the ideal twin's exact pinhole, or the user) holds both; otherwise distortion is refined
    and the focal length is held at its prior ("auto" / "hold") when every camera has one.
    """
    sources = {p["source"] for p in priors.values()}
    if "camera_file" in sources and config.refine_intrinsics is not True:
        return False, False
    if not refine:
        return False, False
    if config.focal_policy == "refine" or "colmap_default" in sources:
        return True, True
    return False, True


def off_nadir_deg(rec, up: np.ndarray) -> np.ndarray:
    """(N,) angle, degrees, between each registered photo's optical axis and straight down."""
    d = np.array([im.viewing_direction() for im in rec.images.values() if im.has_pose])
    return np.degrees(np.arccos(np.clip(d @ -up, -1.0, 1.0)))


def finish_focal_policy(rec, priors: dict[int, dict], config, focal_refined: bool) -> dict:
    """Free the focal length in a final bundle adjustment when oblique views decouple it
    (``focal_policy="auto"`` only, focal held while mapping); the intrinsics record.

    Returns:
        {"policy", "action", "oblique_share", "median_off_nadir_deg", "cameras": [per camera:
        camera_id, source, model, focal_prior_px, focal_px, focal_change_pct]}.
    """
    import pycolmap

    from virtr.reconstruct.gcp import model_up

    angles = off_nadir_deg(rec, model_up(rec, config.seed))
    share = float(np.mean(angles > config.oblique_angle_deg)) if len(angles) else 0.0
    sources = {p["source"] for p in priors.values()}
    if focal_refined:
        action = (
            "refined freely (no focal prior)"
            if "colmap_default" in sources
            else "refined while mapping (focal_policy=refine)"
        )
    elif "camera_file" in sources and config.refine_intrinsics is not True:
        action = "held at the calibrated camera file"
    elif config.focal_policy == "auto" and share >= config.oblique_min_share:
        ba = pycolmap.BundleAdjustmentOptions()
        ba.refine_focal_length = True
        ba.refine_extra_params = True
        ba.refine_principal_point = bool(config.refine_principal_point)
        ba.print_summary = False
        ba.ceres.solver_options.num_threads = config.num_threads
        ba.ceres.solver_options.max_num_iterations = max(config.ba_global_max_iterations, 25)
        pycolmap.bundle_adjustment(rec, ba)
        action = (
            f"refined in a final bundle adjustment: {100 * share:.0f} % of the photos look "
            f"more than {config.oblique_angle_deg:.0f} deg off nadir, which decouples the focal "
            "length from the flying height"
        )
    else:
        action = (
            f"held at the prior: only {100 * share:.0f} % of the photos are oblique (> "
            f"{config.oblique_angle_deg:.0f} deg), so on this nadir survey the focal length "
            "and the flying height are coupled"
            if config.focal_policy == "auto"
            else "held at the prior (focal_policy=hold)"
        )
    cams = []
    for cid, p in sorted(priors.items()):
        if cid not in rec.cameras:
            continue
        f = float(rec.cameras[cid].mean_focal_length())
        f0 = p["focal_prior_px"]
        cams.append(
            {
                "camera_id": int(cid),
                "source": p["source"],
                "model": rec.cameras[cid].model_name,
                "focal_prior_px": f0,
                "focal_px": f,
                "focal_change_pct": 100.0 * (f / f0 - 1.0) if f0 else None,
            }
        )
    return {
        "policy": config.focal_policy,
        "action": action,
        "oblique_share": share,
        "median_off_nadir_deg": float(np.median(angles)) if len(angles) else None,
        "cameras": cams,
    }
