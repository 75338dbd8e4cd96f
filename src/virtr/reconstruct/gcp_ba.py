"""Bundle adjustment held by ground control points: the model bent onto its GCPs.

A similarity moves, turns and scales a model onto its control points but cannot unbend it. A
nadir block whose focal length was held at a wrong prior comes out bowed (on the twin's
realistic nadir-only survey: a 0.8 m dome at 50 m from the block's centre), and a GCP Sim(3)
leaves the bow. As OpenDroneMap and photogrammetry suites do, the control points with known
heights then enter a bundle adjustment:

1. each control point (an inlier of the robust Sim(3), never a named checkpoint) becomes a
   3-D point of the model held constant at its surveyed site position, observed by its marks
   (each mark a new keypoint of its photo);
2. the cameras, the other points and the intrinsics (focal length and distortion: the
   control heights now fix the flying height, so the focal length is observable even on a
   flat nadir block; the principal point as the SfM config says) are refined under a Cauchy
   loss, so the block bends until the marks' rays meet at the surveyed points;
3. the control points and their keypoints are taken out of the model again.

The named checkpoints, left out of both the fit and the adjustment, measure the result.

Example:
    >>> S, report = georegister_by_gcps(rec, gcps, origin, GcpOptions())  # doctest: +SKIP
    >>> figures = adjust_to_gcps(rec, controls)  # doctest: +SKIP
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from virtr.core.errors import DataError


@dataclass(frozen=True)
class GcpControl:
    """A control point for the adjustment.

    Attributes:
        name: its name in the GCP file.
        site_m: (3,) surveyed position in the site frame, metres.
        marks: (image name, (2,) pixel) of each mark in a photo of the model.
    """

    name: str
    site_m: np.ndarray
    marks: tuple[tuple[str, np.ndarray], ...]


@dataclass(frozen=True)
class GcpAdjustOptions:
    """How the GCP bundle adjustment runs."""

    refine_principal_point: bool = False
    """Refine the principal point too (the SfM config's ``refine_principal_point``)."""
    loss_scale_px: float = 2.0
    """Cauchy loss scale of the reprojection residuals, pixels."""
    max_iterations: int = 100
    """Most solver iterations."""
    num_threads: int = -1
    """Solver threads (-1: all cores)."""


def _reprojection_px(rec, controls: list[GcpControl], ids: dict[str, int]) -> np.ndarray:
    """(K,) pixel distance of every mark from its control point's projection."""
    err = []
    for c in controls:
        for name, px in c.marks:
            im = rec.image(ids[name])
            uv = rec.cameras[im.camera_id].img_from_cam(im.cam_from_world() * c.site_m)
            err.append(float(np.linalg.norm(np.asarray(uv, dtype=np.float64).ravel() - px)))
    return np.array(err)


def adjust_to_gcps(
    rec, controls: list[GcpControl], options: GcpAdjustOptions | None = None
) -> dict:
    """Bundle-adjust ``rec`` (a pycolmap Reconstruction already in the site frame, modified in
    place) with ``controls`` held at their surveyed positions; JSON-ready figures.

    Raises:
        DataError: fewer than 3 controls are marked in 2 or more registered photos.
    """
    import pycolmap

    opts = options or GcpAdjustOptions()
    ids = {im.name: iid for iid, im in rec.images.items() if im.has_pose}
    usable = [
        GcpControl(c.name, np.asarray(c.site_m, dtype=np.float64),
                   tuple((n, np.asarray(p, dtype=np.float64)) for n, p in c.marks if n in ids))
        for c in controls
    ]  # fmt: skip
    usable = [c for c in usable if len(c.marks) >= 2]
    if len(usable) < 3:
        raise DataError(
            f"only {len(usable)} control points are marked in 2 or more registered photos; "
            "the GCP bundle adjustment needs 3"
        )
    before = _reprojection_px(rec, usable, ids)
    focal_before = {cid: float(cam.mean_focal_length()) for cid, cam in rec.cameras.items()}
    added: list[int] = []  # point3D ids of the controls
    touched: dict[int, int] = {}  # image id -> keypoints appended to it
    for c in usable:
        track = pycolmap.Track()
        for name, px in c.marks:
            iid = ids[name]
            pts = rec.image(iid).points2D
            pts.append(pycolmap.Point2D(px))
            track.add_element(iid, len(pts) - 1)
            touched[iid] = touched.get(iid, 0) + 1
        added.append(rec.add_point3D(c.site_m, track))
    config = pycolmap.BundleAdjustmentConfig()
    for iid in ids.values():
        config.add_image(iid)
    for pid in added:
        config.add_constant_point(pid)
    ba = pycolmap.BundleAdjustmentOptions()
    ba.refine_focal_length = True
    ba.refine_extra_params = True
    ba.refine_principal_point = bool(opts.refine_principal_point)
    ba.print_summary = False
    ba.ceres.loss_function_type = pycolmap.LossFunctionType.CAUCHY
    ba.ceres.loss_function_scale = float(opts.loss_scale_px)
    ba.ceres.solver_options.max_num_iterations = int(opts.max_iterations)
    ba.ceres.solver_options.num_threads = int(opts.num_threads)
    try:
        try:
            pycolmap.create_default_bundle_adjuster(ba, config, rec).solve()
        except (RuntimeError, ValueError) as exc:  # Ceres / COLMAP refusing the problem
            raise DataError(
                f"the GCP bundle adjustment failed ({exc}); georegister by the similarity "
                "alone with --no-gcp-bundle-adjust, or check the GCP marks"
            ) from None
        after = _reprojection_px(rec, usable, ids)
    finally:
        for pid in added:  # the controls leave the model: it holds what SfM saw
            rec.delete_point3D(pid)
        for iid, n in touched.items():
            pts = rec.image(iid).points2D
            for _ in range(n):
                pts.pop()
    return {
        "controls": [c.name for c in usable],
        "marks": int(sum(len(c.marks) for c in usable)),
        "mark_reprojection_px": {
            "before_median": float(np.median(before)),
            "before_max": float(before.max()),
            "after_median": float(np.median(after)),
            "after_max": float(after.max()),
        },
        "focal_change_pct": {
            str(cid): round(100.0 * (float(cam.mean_focal_length()) / focal_before[cid] - 1), 4)
            for cid, cam in rec.cameras.items()
        },
    }
