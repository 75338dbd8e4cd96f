"""Georegistration of a COLMAP model by ground control points (OpenDroneMap ``gcp_list.txt``).

The recipe of :func:`georegister_by_gcps`:

1. convert the points' projected coordinates to WGS84 (pyproj) and then to the site's local
   ENU (its geo origin, or the points' centroid when the site has none yet);
2. place each point in the model: seen in >= 2 registered photos, triangulate it (multi-view
   DLT, then Gauss-Newton on the pixel reprojection error; a mark whose reprojection error
   exceeds ``max_reprojection_px`` is dropped while >= 2 remain: the largest agreeing subset is
   kept); a mark on the very pixel of another point's mark in the same photo is reported as
   copied; seen in one photo, intersect
   its viewing ray with the local ground: a robust plane through the model points that photo
   sees within ``ground_radius_px`` of the mark (``single_view="skip"`` leaves it out);
3. fit the model onto the control points (:mod:`virtr.reconstruct.gcp_fit`: a Sim(3) when
   heights are known; else levelled by the model's dominant ground plane and a 2D similarity);
4. leave-one-out: each control point held out in turn and predicted by a fit on the others;
   named checkpoints are never used by the fit and are predicted by the fit on all controls.

Example:
    >>> from virtr.io.gcp import read_gcp_list
    >>> gcps = read_gcp_list("gcp_list.txt")  # doctest: +SKIP
    >>> S, report = georegister_by_gcps(rec, gcps, origin, GcpOptions())  # doctest: +SKIP
    >>> report.loo_rms_m  # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass

import numpy as np

from virtr.core.errors import ConfigError, DataError, InputError
from virtr.core.geo import geodetic_to_enu
from virtr.core.sim3 import apply_similarity
from virtr.io.gcp import GcpList, GroundControlPoint, check_names
from virtr.reconstruct.gcp_fit import MIN_CONTROL, fit_gcp_transform, leave_one_out
from virtr.reconstruct.gcp_geometry import (
    camera_centres,
    fit_plane_ransac,
    intersect_ray_plane,
    ray_directions,
    triangulate_views,
)
from virtr.reconstruct.photos import GeoOrigin


@dataclass(frozen=True)
class GcpOptions:
    """How control points georegister a model (the ``gcp_*`` fields of SfmConfig)."""

    checkpoints: tuple[str, ...] = ()
    """Names of points held out of the fit; their residuals are reported as checkpoints."""

    heights: str = "auto"
    """"known": fit a 3D Sim(3); "unknown": level by the ground and fit xy; "auto": unknown
    when every height in the file is 0 (ODM's convention), else known."""

    inlier_threshold_m: float = 1.0
    """Largest residual, metres, of a control point the robust fit keeps."""

    max_reprojection_px: float = 10.0
    """Largest reprojection error, pixels, of a mark used in a triangulation."""

    single_view: str = "ground"
    """A point marked in one registered photo: "ground" (its ray meets the local ground
    plane of the model) or "skip"."""

    ground_radius_px: float = 150.0
    """Radius, pixels, around a single-view mark within which model points define the local
    ground plane."""

    seed: int = 0
    """Seed of the robust fits."""

    def __post_init__(self) -> None:
        if self.heights not in ("auto", "known", "unknown"):
            raise ConfigError(f"gcp heights must be auto, known or unknown, got {self.heights!r}")
        if self.single_view not in ("ground", "skip"):
            raise ConfigError(f"single_view must be 'ground' or 'skip', got {self.single_view!r}")
        if not (self.inlier_threshold_m > 0 and self.max_reprojection_px > 0):
            raise ConfigError("inlier_threshold_m and max_reprojection_px must be > 0")


@dataclass(frozen=True)
class GcpPointReport:
    """One control point's fate and residuals (metres, site frame).

    Attributes:
        name: the point's name.
        role: "control" (used by the fit), "checkpoint" (held out), "outlier" (rejected by
            the robust fit) or "skipped" (not placed in the model).
        method: "triangulated", "ray_ground" or "" when skipped.
        views: registered photos whose marks placed it.
        reprojection_px: largest reprojection error of those marks, pixels (NaN: 1 view).
        horizontal_m: horizontal distance of the fitted model position from the survey.
        loo_horizontal_m: horizontal residual when left out of the fit (controls only).
        vertical_m: vertical residual (NaN with unknown heights).
        reason: why it was skipped or dropped marks, else "".
        loo_vertical_m: signed vertical residual when left out of the fit (controls with
            known heights; else NaN).
    """

    name: str
    role: str
    method: str
    views: int
    reprojection_px: float
    horizontal_m: float
    loo_horizontal_m: float
    vertical_m: float
    reason: str = ""
    loo_vertical_m: float = float("nan")


@dataclass(frozen=True)
class GcpReport:
    """Figures of a GCP georegistration (all metres unless named otherwise).

    Attributes:
        file: the gcp_list.txt read.
        crs: its projection.
        heights_known: whether the fit used the heights.
        fit: "sim3" or "level_ground+2d_similarity".
        points: per point (see GcpPointReport).
        control_rms_m: horizontal RMS of the controls under the fit that used them.
        loo_rms_m: horizontal RMS of the leave-one-out residuals of the controls.
        loo_max_m: largest of them.
        checkpoint_rms_m: horizontal RMS of the named checkpoints (NaN without any).
        scale: metres per model unit of the fit.
        ground_tilt_deg: angle between the model's ground-plane normal and the fit's up.
        loo_vertical_rms_m: RMS of the controls' leave-one-out vertical residuals (NaN with
            unknown heights).
    """

    file: str
    crs: str
    heights_known: bool
    fit: str
    points: tuple[GcpPointReport, ...]
    control_rms_m: float
    loo_rms_m: float
    loo_max_m: float
    checkpoint_rms_m: float
    scale: float
    ground_tilt_deg: float
    loo_vertical_rms_m: float = float("nan")

    def to_dict(self) -> dict:
        """JSON-ready (NaN -> None)."""

        def clean(v):
            if isinstance(v, float) and not np.isfinite(v):
                return None
            if isinstance(v, dict):
                return {k: clean(x) for k, x in v.items()}
            if isinstance(v, list | tuple):
                return [clean(x) for x in v]
            return v

        return clean(dataclasses.asdict(self))

    def summary(self) -> str:
        """Human-readable lines: the RMS figures and one line per point."""
        return gcp_summary(self.to_dict())


def gcp_summary(d: dict) -> str:
    """The lines of :meth:`GcpReport.summary` from its :meth:`GcpReport.to_dict` form."""

    def cm(v) -> str:
        return "n/a" if v is None else f"{100 * v:.1f} cm"

    n_ctl = sum(p["role"] == "control" for p in d["points"])
    lines = [
        f"GCPs: {n_ctl} controls ({d['fit']}), fit RMS {cm(d['control_rms_m'])}, "
        f"leave-one-out RMS {cm(d['loo_rms_m'])} (max {cm(d['loo_max_m'])})"
        + (f", checkpoints RMS {cm(d['checkpoint_rms_m'])}" if d["checkpoint_rms_m"] else "")
        + (
            f"; vertical leave-one-out RMS {cm(d['loo_vertical_rms_m'])}"
            if d.get("loo_vertical_rms_m") is not None
            else ""
        )
    ]
    ba = d.get("bundle_adjustment")
    if ba:
        m, c = ba["mark_reprojection_px"], ba.get("checkpoint_rms_after_m") or {}
        lines.append(
            f"GCP bundle adjustment ({len(ba['controls'])} controls held at their survey, "
            f"{ba['marks']} marks, {len(ba.get('rounds', [1]))} round(s)"
            + (f", re-admitted {', '.join(ba['readmitted'])}" if ba.get("readmitted") else "")
            + f"): mark reprojection median {m['before_median']:.1f} -> "
            f"{m['after_median']:.1f} px, focal length "
            + ", ".join(f"{v:+.2f} %" for v in ba["focal_change_pct"].values())
            + (
                f"; checkpoints after it: horizontal RMS {cm(c['horizontal'])}, vertical RMS "
                f"{cm(c['vertical'])}"
                if c.get("horizontal") is not None
                else ""
            )
        )
    for p in d["points"]:
        loo = p["role"] == "control"
        r = p["loo_horizontal_m"] if loo else p["horizontal_m"]
        fig = f", {'leave-one-out' if loo else 'residual'} {cm(r)}" if r is not None else ""
        lines.append(
            f"  {p['name']}: {p['role']}, {p['method'] or 'not placed'}, {p['views']} views{fig}"
            + (f" ({p['reason']})" if p["reason"] else "")
        )
    return "\n".join(lines)


def finite_rms(v) -> float:
    """RMS of the finite values of ``v`` (any iterable of floats); NaN when none is finite."""
    v = np.asarray([x for x in v if np.isfinite(x)], dtype=np.float64)
    return float(np.sqrt(np.mean(v**2))) if len(v) else float("nan")


def _views(rec, gcp: GroundControlPoint):
    """(names, P (V, 3, 4), xn (V, 2), f_px (V,), px (V, 2)) of the marks in registered photos."""
    by_name = {im.name: im for im in rec.images.values() if im.has_pose}
    names, P, xn, f, px = [], [], [], [], []
    for o in gcp.observations:
        im = by_name.get(o.image)
        if im is None:
            continue
        cam = rec.cameras[im.camera_id]
        names.append(o.image)
        P.append(np.asarray(im.cam_from_world().matrix(), dtype=np.float64))
        xn.append(np.asarray(cam.cam_from_img(o.px.reshape(1, 2)), dtype=np.float64)[0])
        f.append(float(cam.mean_focal_length()))
        px.append(o.px)
    return names, np.array(P).reshape(-1, 3, 4), np.array(xn).reshape(-1, 2), np.array(f), px


def _ground_threshold(rec) -> float:
    """A plane-inlier distance in model units: 1 % of the median camera-to-scene distance."""
    xyz = np.array([p.xyz for p in rec.points3D.values()]).reshape(-1, 3)
    c = np.array([im.projection_center() for im in rec.images.values() if im.has_pose])
    if len(xyz) == 0 or len(c) == 0:
        raise DataError(
            "the SfM model has no 3-D points or no posed photos, so its ground cannot be found "
            "for the GCPs; reconstruct the site again (virtr reconstruct --backend sfm)"
        )
    return 0.01 * float(np.median(np.linalg.norm(xyz - np.median(c, axis=0), axis=1)))


def _place_single(rec, image_name: str, px: np.ndarray, P, xn, opts, thr) -> np.ndarray | None:
    im = next(i for i in rec.images.values() if i.name == image_name)
    near = [
        rec.points3D[p.point3D_id].xyz
        for p in im.points2D
        if p.has_point3D() and np.linalg.norm(np.asarray(p.xy) - px) <= opts.ground_radius_px
    ]
    if len(near) < 8:
        return None
    plane = fit_plane_ransac(np.array(near), thr, seed=opts.seed)
    return intersect_ray_plane(camera_centres(P)[0], ray_directions(P, xn)[0], plane)


def _best_views(P, xn, f, max_px: float):
    """The largest subset of >= 2 views whose triangulation reprojects within ``max_px``
    (the smallest error among equally large ones): (indices, TriangulatedPoint) or None."""
    n = len(P)
    for k in range(n, 1, -1):
        best = None
        for sub in itertools.combinations(range(n), k):
            idx = list(sub)
            try:
                t = triangulate_views(P[idx], xn[idx], f[idx])
            except InputError:
                continue
            err = float(t.reprojection_px.max())
            if err <= max_px and (best is None or err < best[2]):
                best = (idx, t, err)
        if best is not None:
            return best[0], best[1]
    return None


def _place(rec, gcp: GroundControlPoint, opts: GcpOptions, thr: float, copied: dict):
    """(xyz or None, method, views, max reprojection px, reason)."""
    names, P, xn, f, px = _views(rec, gcp)
    if not names:
        return None, "", 0, float("nan"), "not marked in any registered photo"
    if len(names) == 1:
        other = copied.get((gcp.name, names[0]))
        if other is not None:
            return (
                None,
                "",
                1,
                float("nan"),
                (
                    f"its only mark, in {names[0]}, is the pixel of {other}'s mark there (a "
                    "copied mark?); mark it in its own photos"
                ),
            )
        if opts.single_view == "skip":
            return None, "", 1, float("nan"), "marked in one registered photo only"
        X = _place_single(rec, names[0], px[0], P, xn, opts, thr)
        if X is None:
            return None, "", 1, float("nan"), "one view and too few model points near its mark"
        return X, "ray_ground", 1, float("nan"), "one view: ray meets the local ground plane"
    found = _best_views(P, xn, f, opts.max_reprojection_px)
    if found is None:
        return (
            None,
            "",
            len(names),
            float("nan"),
            (
                f"no two of its {len(names)} marks agree within {opts.max_reprojection_px:.0f} px "
                "(or they meet behind a camera); check them"
            ),
        )
    idx, t = found
    dropped = [names[i] for i in range(len(names)) if i not in idx]
    reason = f"dropped its disagreeing mark in {', '.join(dropped)}" if dropped else ""
    return t.xyz, "triangulated", len(idx), float(t.reprojection_px.max()), reason


def _copied_marks(gcps: GcpList, tol_px: float = 2.0) -> dict[tuple[str, str], str]:
    """(point name, image) -> the other point whose mark in that image is within ``tol_px``."""
    out = {}
    marks = [(g.name, o.image, o.px) for g in gcps.points for o in g.observations]
    for (a, im_a, pa), (b, im_b, pb) in itertools.combinations(marks, 2):
        if a != b and im_a == im_b and np.linalg.norm(pa - pb) <= tol_px:
            out[(a, im_a)], out[(b, im_b)] = b, a
    return out


def model_up(rec, seed: int = 0, thr: float | None = None) -> np.ndarray:
    """(3,) the model frame's up: unit normal of its dominant ground plane (RANSAC over the
    model points, inlier distance ``thr``, default 1 % of the camera-to-scene distance),
    pointing towards the cameras."""
    thr = _ground_threshold(rec) if thr is None else thr
    xyz = np.array([p.xyz for p in rec.points3D.values()])
    if len(xyz) > 20000:
        xyz = xyz[np.random.default_rng(seed).choice(len(xyz), 20000, replace=False)]
    plane = fit_plane_ransac(xyz, thr, seed=seed)
    c = np.array([im.projection_center() for im in rec.images.values() if im.has_pose])
    n = plane.normal
    return n if float(np.median(c @ n)) > plane.offset else -n


def georegister_by_gcps(
    rec, gcps: GcpList, origin: GeoOrigin, opts: GcpOptions
) -> tuple[np.ndarray, GcpReport]:
    """The similarity ``S_site_model`` (4, 4) fitted to ``gcps`` and its report.

    Args:
        rec: a pycolmap Reconstruction (not modified).
        gcps: the control points.
        origin: the site's geo origin (its map frame is ENU there).
        opts: the options.

    Raises:
        InputError: a checkpoint name is not in the file.
        DataError: fewer than MIN_CONTROL control points could be placed, or no consistent
            fit (the message lists what happened to each point).
    """
    checkpoints = set(check_names(gcps, opts.checkpoints))
    known = gcps.heights_known if opts.heights == "auto" else opts.heights == "known"
    site = geodetic_to_enu(gcps.wgs84_llh(), origin.lat_deg, origin.lon_deg, origin.alt_m)
    thr = _ground_threshold(rec)
    copied = _copied_marks(gcps)
    placed = [_place(rec, g, opts, thr, copied) for g in gcps.points]
    ok = [i for i, p in enumerate(placed) if p[0] is not None]
    ctl = [i for i in ok if gcps.points[i].name not in checkpoints]
    chk = [i for i in ok if gcps.points[i].name in checkpoints]
    if len(ctl) < MIN_CONTROL:
        fates = "; ".join(
            f"{g.name}: {p[4] or 'placed'}" for g, p in zip(gcps.points, placed, strict=True)
        )
        raise DataError(
            f"only {len(ctl)} control points could be placed in the model (need {MIN_CONTROL}; "
            f"{len(chk)} held out as checkpoints): {fates}"
        )
    up = model_up(rec, opts.seed, thr)
    X = np.zeros((len(placed), 3))
    for i in ok:
        X[i] = placed[i][0]
    fit = fit_gcp_transform(X[ctl], site[ctl], known, up, opts.inlier_threshold_m, opts.seed)
    inl = [i for i, good in zip(ctl, fit.inliers, strict=True) if good]
    loo_h, loo_v = leave_one_out(X[inl], site[inl], known, up, opts.inlier_threshold_m, opts.seed)
    loo = dict(zip(inl, loo_h, strict=True))
    loo_up = dict(zip(inl, loo_v, strict=True))
    d_all = apply_similarity(fit.S_site_model, X) - site
    rows = []
    for i, (g, p) in enumerate(zip(gcps.points, placed, strict=True)):
        if p[0] is None:
            role = "skipped"
        elif i in chk:
            role = "checkpoint"
        else:
            role = "control" if i in loo else "outlier"
        h = float(np.linalg.norm(d_all[i, :2])) if p[0] is not None else float("nan")
        v = float(d_all[i, 2]) if (p[0] is not None and known) else float("nan")
        rows.append(
            GcpPointReport(
                g.name, role, p[1], p[2], p[3], h, loo.get(i, float("nan")), v, p[4],
                loo_up.get(i, float("nan")),
            )
        )  # fmt: skip
    R = fit.S_site_model[:3, :3] / fit.scale
    tilt = float(np.degrees(np.arccos(np.clip((R @ up)[2], -1.0, 1.0))))
    report = GcpReport(
        file=str(gcps.path),
        crs=gcps.crs,
        heights_known=known,
        fit="sim3" if known else "level_ground+2d_similarity",
        points=tuple(rows),
        control_rms_m=finite_rms(np.linalg.norm(d_all[inl, :2], axis=1)),
        loo_rms_m=finite_rms(loo_h),
        loo_max_m=float(np.nanmax(loo_h)) if np.isfinite(loo_h).any() else float("nan"),
        checkpoint_rms_m=finite_rms([rows[i].horizontal_m for i in chk]),
        scale=fit.scale,
        ground_tilt_deg=tilt,
        loo_vertical_rms_m=finite_rms(loo_v),
    )
    return fit.S_site_model, report
