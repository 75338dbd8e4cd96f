"""Self-check of a reconstruction without ground truth: what the photos' own metadata and the
model's internal consistency say about how far to trust it.

Checks (each "pass", "warn", "fail" or "skip" with its value and limits):

* ``focal_vs_prior``: each camera's focal length against its prior (a calibrated camera file,
  else EXIF: FocalLength with the focal-plane resolution or the sensor database). On nadir
  surveys a drifted focal length scales the flying height (issue 12: 2760 px vs 2340 px);
* ``height_vs_relative_altitude``: the median height of the cameras above the model's ground
  below them against the DJI XMP ``RelativeAltitude`` (height above the take-off point);
* ``ground_altitude``: the model's take-off height (cameras minus RelativeAltitude) against an
  independent take-off altitude (``--takeoff-altitude``, a twin survey's notes): the only
  check that sees a common barometric offset of all the photos' altitudes
  (:mod:`virtr.reconstruct.vertical`);
* ``height_vs_gps_altitude``: the spread of the cameras' heights against the spread of the
  EXIF GPS altitudes (the vertical scale, independent of the geoid / barometer offset);
* ``gps_residuals``: RMS of the GPS residuals, and their pattern: the share of the residual
  variance a linear trend over the block explains (a tilt or scale error shows as a trend);
* ``gimbal_vs_orientation``: the photos' off-nadir angles against the XMP gimbal pitch, and
  ``gimbal_yaw_vs_orientation``: the heading of the image's top against the gimbal yaw;
* ``nadir_bow``: the model's bow (dome or bowl) over the block, from the radial lean of its
  nadir cameras, which a stabilised gimbal holds vertical (:mod:`virtr.reconstruct.bow`);
* ``gcp_checkpoints``: the leave-one-out RMS of the ground control points and the points the
  robust fit rejected (fails when it rejected more than it kept; when georegistered by GCPs);
* ``reprojection``: the model's mean reprojection error, pixels;
* ``ground_roughness``: RMS of the model points about local planes on the flattest 25 % of
  5 m cells (sparse-point noise on flat ground; a warped or noisy model is rough);
* ``route_coverage``: share of the taught route's length with model points within 3 m (when
  a route exists).

A check that fails marks the reconstruction (``failed``); ``virtr teach`` and ``virtr map``
refuse it unless ``--force`` (:func:`require_trusted`).

Example:
    >>> c = Check("reprojection", "pass", 0.7, 1.0, 2.0, "px", "mean reprojection 0.70 px")
    >>> c.failed
    False
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from virtr.core.errors import DataError
from virtr.io.atomic import write_json
from virtr.reconstruct.photos import photo_meta

__all__ = ["Check", "SelfCheckReport", "check_site", "photo_meta", "require_trusted", "run_checks"]

SELFCHECK_FILE = "selfcheck.json"
"""Name of the self-check report in SITE/sfm."""


@dataclass(frozen=True)
class Check:
    """One check: status "pass" | "warn" | "fail" | "skip", its value and limits (same unit)."""

    name: str
    status: str
    value: float | None
    warn_above: float | None
    fail_above: float | None
    unit: str
    message: str

    @property
    def failed(self) -> bool:
        """True when the status is "fail"."""
        return self.status == "fail"


def _grade(name, value, warn, fail, unit, message) -> Check:
    if value is None or not np.isfinite(value):
        return Check(name, "skip", None, warn, fail, unit, message)
    status = "fail" if value > fail else "warn" if value > warn else "pass"
    return Check(name, status, float(value), warn, fail, unit, message)


@dataclass(frozen=True)
class SelfCheckReport:
    """All checks of one reconstruction; ``failed`` when any check failed."""

    checks: tuple[Check, ...]

    @property
    def failed(self) -> bool:
        """True when any check failed."""
        return any(c.failed for c in self.checks)

    def to_dict(self) -> dict:
        """JSON-ready form (``failed`` first)."""
        return {"failed": self.failed, "checks": [asdict(c) for c in self.checks]}

    def summary(self) -> str:
        """One line per check that ran."""
        head = "self-check: " + ("FAILED" if self.failed else "passed")
        rows = [f"  [{c.status}] {c.name}: {c.message}" for c in self.checks if c.status != "skip"]
        return "\n".join([head, *rows])


def _focal_check(rec, priors: dict[int, float]) -> Check:
    worst, what = None, "no focal prior"
    for cid, cam in rec.cameras.items():
        f0 = priors.get(cid)
        if not f0:
            continue
        d = abs(cam.mean_focal_length() / f0 - 1.0) * 100
        if worst is None or d > worst:
            worst = d
            what = f"camera {cid}: {cam.mean_focal_length():.0f} px vs prior {f0:.0f} px"
    return _grade("focal_vs_prior", worst, 3.0, 8.0, "%", f"{what} ({worst or 0:.1f} % off)")


def _ground_below(rec, centres: np.ndarray) -> np.ndarray:
    """(N,) model ground height below each camera: the 20th percentile z of the points within
    10 % of the block's size around it in xy (site frame, z up; low, so that roofs and trees
    do not lift the ground)."""
    from scipy.spatial import cKDTree

    xyz = np.array([p.xyz for p in rec.points3D.values()])
    r = 0.1 * max(float(np.ptp(centres[:, 0])), float(np.ptp(centres[:, 1])), 10.0)
    tree = cKDTree(xyz[:, :2])
    out = np.full(len(centres), np.nan)
    for i, c in enumerate(centres):
        idx = tree.query_ball_point(c[:2], r)
        if len(idx) >= 10:
            out[i] = np.percentile(xyz[idx, 2], 20)
    return out


def _roughness(rec, cell_m: float = 5.0) -> float | None:
    xyz = np.array([p.xyz for p in rec.points3D.values()])
    if len(xyz) < 100:
        return None
    keys = np.floor(xyz[:, :2] / cell_m).astype(np.int64)
    order = np.lexsort(keys.T)
    keys, xyz = keys[order], xyz[order]
    cuts = np.flatnonzero(np.any(np.diff(keys, axis=0) != 0, axis=1)) + 1
    rms = []
    for cell in np.split(xyz, cuts):
        if len(cell) >= 20:
            c = cell - cell.mean(axis=0)
            rms.append(float(np.linalg.svd(c, compute_uv=False)[-1] / np.sqrt(len(c))))
    if len(rms) < 4:
        return None
    rms = np.sort(rms)
    return float(np.median(rms[: max(1, len(rms) // 4)]))


def _gps_pattern(resid: np.ndarray, xy: np.ndarray) -> float:
    """Share (0..1) of the residual variance explained by a linear trend over xy."""
    if len(resid) < 6:
        return float("nan")
    A = np.c_[np.ones(len(xy)), xy - xy.mean(axis=0)]
    fit = A @ np.linalg.lstsq(A, resid, rcond=None)[0]
    tot = float(np.sum((resid - resid.mean(axis=0)) ** 2))
    return float(np.sum((fit - resid.mean(axis=0)) ** 2) / tot) if tot > 0 else 0.0


def run_checks(
    rec,
    report: dict,
    meta: dict,
    route_xy: np.ndarray | None = None,
    takeoff=None,  # noqa: ANN001 (vertical.TakeoffReference | None)
    origin_alt_m: float | None = None,
):
    """The checks of a georegistered model (pure: no file access).

    Args:
        rec: the pycolmap model in the site frame.
        report: SITE/sfm/report.json as a dict (intrinsics, alignment, GPS residuals).
        meta: per image name {"focal_px", "relative_altitude_m", "gps_alt_m",
            "gimbal_pitch_deg"} from EXIF / XMP (missing keys: unknown).
        route_xy: (M, 2) the taught route in the site frame, metres, or None.
        takeoff: the independent take-off altitude (:class:`~.vertical.TakeoffReference`).
        origin_alt_m: altitude of the site frame's origin (site.json), metres.
    """
    from virtr.reconstruct.vertical import ground_altitude_check

    ims = [im for im in rec.images.values() if im.has_pose]
    names = [im.name for im in ims]
    C = np.array([im.projection_center() for im in ims])
    D = np.array([im.viewing_direction() for im in ims]).reshape(-1, 3)
    priors = {c["camera_id"]: c["focal_prior_px"] for c in (report.get("intrinsics") or {}).get(
        "cameras", [])}  # fmt: skip
    for im in ims:
        f = meta.get(im.name, {}).get("focal_px")
        if f and im.camera_id not in priors:
            priors[im.camera_id] = f
    checks = [_focal_check(rec, priors)]
    metric = bool(report.get("scale_known"))
    ground = _ground_below(rec, C) if metric else np.full(len(C), np.nan)
    h = C[:, 2] - ground
    rel = np.array([meta.get(n, {}).get("relative_altitude_m", np.nan) for n in names], float)
    ok = np.isfinite(h) & np.isfinite(rel) & (rel > 2.0)
    ratio = float(np.median(h[ok] / rel[ok])) if ok.sum() >= 3 else None
    checks.append(
        _grade("height_vs_relative_altitude", None if ratio is None else abs(ratio - 1) * 100,
               5.0, 15.0, "%", "no XMP RelativeAltitude" if ratio is None else
               f"cameras {np.median(h[ok]):.1f} m above the model's ground, RelativeAltitude "
               f"{np.median(rel[ok]):.1f} m (ratio {ratio:.3f})")
    )  # fmt: skip
    pairs = [(m["exif_alt_m"], m["abs_alt_m"]) for m in (meta.get(n, {}) for n in names)
             if "exif_alt_m" in m and "abs_alt_m" in m]  # fmt: skip
    checks.append(
        ground_altitude_check(C, rel, ground, origin_alt_m if metric else None, takeoff,
                              report.get("vertical"), np.array(pairs).reshape(-1, 2),
                              report.get("gcp") if report.get("alignment") == "gcp" else None)
    )  # fmt: skip
    alt = np.array([meta.get(n, {}).get("gps_alt_m", np.nan) for n in names], float)
    ok = np.isfinite(alt)
    spread = None
    if metric and ok.sum() >= 5 and np.ptp(alt[ok]) > 3.0:
        (slope, _), cov = np.polyfit(alt[ok], C[ok, 2], 1, cov=True)
        if np.sqrt(cov[0, 0]) < 0.05:  # GPS height noise would make a weaker test meaningless
            spread = abs(slope - 1.0) * 100
    checks.append(
        _grade("height_vs_gps_altitude", spread, 10.0, 25.0, "%",
               "GPS altitudes vary too little (for their noise) to test the vertical scale"
               if spread is None
               else f"camera heights vs GPS altitudes: slope off 1 by {spread:.1f} %")
    )  # fmt: skip
    res = report.get("gps_residuals_m") or {}
    if report.get("alignment") == "gps" and len(res) >= 3:
        gps_rms = report.get("gps_rms_m")
        pos = {im.name: c for im, c in zip(ims, C, strict=True)}
        xs = [n for n in res if n in pos]
        pat = _gps_pattern(np.array([res[n] for n in xs]), np.array([pos[n][:2] for n in xs]))
        msg = f"GPS residual RMS {gps_rms:.2f} m" + (
            f", {100 * pat:.0f} % of its variance a linear trend over the block"
            if np.isfinite(pat)
            else ""
        )
        checks.append(_grade("gps_residuals", gps_rms, 5.0, 10.0, "m", msg))
    else:
        checks.append(_grade("gps_residuals", None, 5.0, 10.0, "m", "not georegistered by GPS"))
    checks.append(_gcp_check(report.get("gcp")))
    pitch = np.array([meta.get(n, {}).get("gimbal_pitch_deg", np.nan) for n in names], float)
    ok = np.isfinite(pitch)
    gim = None
    if metric and ok.sum() >= 3:
        off = np.degrees(np.arccos(np.clip(-D[:, 2], -1, 1)))
        gim = float(np.median(np.abs(off[ok] - (90.0 + pitch[ok]))))
    checks.append(
        _grade("gimbal_vs_orientation", gim, 5.0, 15.0, "deg", "no XMP gimbal pitch"
               if gim is None else f"off-nadir angle vs gimbal pitch: median {gim:.1f} deg")
    )  # fmt: skip
    checks.append(_yaw_check(ims, [meta.get(n, {}) for n in names]) if metric else _grade(
        "gimbal_yaw_vs_orientation", None, 5.0, 15.0, "deg", "scale unknown"))  # fmt: skip
    checks.append(_bow_check(C, D, pitch) if metric else _grade(
        "nadir_bow", None, BOW_WARN_M, BOW_FAIL_M, "m", "scale unknown"))  # fmt: skip
    rp = float(rec.compute_mean_reprojection_error())
    checks.append(_grade("reprojection", rp, 1.0, 2.0, "px", f"mean reprojection {rp:.2f} px"))
    rough = _roughness(rec) if metric else None
    checks.append(
        _grade("ground_roughness", rough, 0.10, 0.30, "m", "scale unknown" if rough is None
               else f"flattest 5 m cells: {100 * rough:.1f} cm RMS about their planes")
    )  # fmt: skip
    checks.append(_route_coverage(rec, route_xy) if metric else _grade(
        "route_coverage", None, 0, 0, "", "scale unknown"))  # fmt: skip
    return SelfCheckReport(tuple(checks))


def _gcp_check(gcp: dict | None) -> Check:
    """Leave-one-out horizontal RMS of the control points, and how many the fit rejected."""
    if not gcp or gcp.get("loo_rms_m") is None:
        return _grade("gcp_checkpoints", None, 0.15, 1.0, "m", "not georegistered by GCPs")
    bad = [p["name"] for p in gcp["points"] if p["role"] in ("outlier", "skipped")]
    n = sum(p["role"] == "control" for p in gcp["points"])
    msg = f"leave-one-out RMS {100 * gcp['loo_rms_m']:.0f} cm over {n} controls" + (
        f"; rejected or not placed: {', '.join(bad)} (check their coordinates and marks)"
        if bad
        else ""
    )
    c = _grade("gcp_checkpoints", gcp["loo_rms_m"], 0.15, 1.0, "m", msg)
    outliers = sum(p["role"] == "outlier" for p in gcp["points"])
    if outliers > n:  # the fit rests on a minority of the points: the survey disagrees
        why = f"{msg}; the fit rejected {outliers} of {outliers + n} placed points"
        c = Check(c.name, "fail", c.value, c.warn_above, c.fail_above, c.unit, why)
    return c


BOW_WARN_M, BOW_FAIL_M = 0.10, 0.50
"""``nadir_bow`` limits, metres of bow over the block's radius (the cloud's 10 cm p90 bar;
half a metre bends a route's map beyond what the repeat's localization absorbs)."""


def _bow_check(centres_m: np.ndarray, directions: np.ndarray, pitch_deg: np.ndarray) -> Check:
    """The model's bow from its nadir cameras' radial lean (:mod:`virtr.reconstruct.bow`):
    (N, 3) camera centres and viewing directions (site frame), (N,) XMP gimbal pitch."""
    from virtr.reconstruct.bow import MIN_PHOTOS, MIN_RADIUS_M, nadir_bow

    b = nadir_bow(centres_m, directions, pitch_deg)
    if b is None:
        return _grade("nadir_bow", None, BOW_WARN_M, BOW_FAIL_M, "m", f"fewer than "
                      f"{MIN_PHOTOS} photos with a nadir XMP gimbal pitch over a block of "
                      f"{MIN_RADIUS_M:.0f} m or more")  # fmt: skip
    msg = (f"{b.photos} nadir cameras lean {1e3 * b.slope_per_m:+.3f} mrad per metre from the "
           f"block's centre: the model is bowed {b.bow_m:+.2f} m over {b.radius_m:.0f} m (a "
           "wrong focal length or lens model bends a nadir block so; obliques, a calibrated "
           "camera or GCPs with heights pin it)")  # fmt: skip
    return _grade("nadir_bow", abs(b.bow_m), BOW_WARN_M, BOW_FAIL_M, "m", msg)


def _yaw_check(ims, metas) -> Check:
    """Heading of the image's top (camera -y) in the site frame vs the XMP gimbal yaw, for
    photos within 30 deg of nadir (degrees clockwise from north)."""
    d = []
    for im, m in zip(ims, metas, strict=True):
        if "gimbal_yaw_deg" not in m or m.get("gimbal_pitch_deg", -90.0) > -60.0:
            continue
        up_img = np.asarray(im.cam_from_world().rotation.matrix()).T @ [0.0, -1.0, 0.0]
        az = np.degrees(np.arctan2(up_img[0], up_img[1]))
        d.append(abs((az - m["gimbal_yaw_deg"] + 180.0) % 360.0 - 180.0))
    med = float(np.median(d)) if len(d) >= 3 else None
    return _grade("gimbal_yaw_vs_orientation", med, 5.0, 15.0, "deg", "no XMP gimbal yaw on "
                  "nadir photos" if med is None else f"image heading vs gimbal yaw: median "
                  f"{med:.1f} deg over {len(d)} photos")  # fmt: skip


def _route_coverage(rec, route_xy) -> Check:
    if route_xy is None or len(route_xy) < 2:
        return _grade("route_coverage", None, 0.05, 0.2, "", "no taught route")
    from scipy.spatial import cKDTree

    xyz = np.array([p.xyz for p in rec.points3D.values()])
    seg = np.linalg.norm(np.diff(route_xy, axis=0), axis=1)
    mid = 0.5 * (route_xy[1:] + route_xy[:-1])
    d, _ = cKDTree(xyz[:, :2]).query(mid)
    covered = float(np.sum(seg[d <= 3.0]) / max(np.sum(seg), 1e-9))
    return _grade("route_coverage", 1.0 - covered, 0.05, 0.2, "share uncovered",
                  f"{100 * covered:.0f} % of the route within 3 m of model points")  # fmt: skip


def check_site(
    site_dir: str | os.PathLike[str], write: bool = True, takeoff_alt_m: float | None = None
) -> SelfCheckReport:
    """Self-check SITE/sfm (model, report.json, the photos' EXIF / XMP, a taught route);
    written to SITE/sfm/selfcheck.json and into its report.json under "selfcheck".

    The take-off reference is ``takeoff_alt_m``, else the one the georegistration used
    (report.json ``vertical``), else a twin survey's notes (:mod:`~.vertical`).

    Raises:
        DataError: no SfM model in SITE/sfm.
    """
    import pycolmap

    site = Path(site_dir)
    sfm = site / "sfm"
    if not (sfm / "report.json").is_file():
        raise DataError(f"no SfM report in {sfm}; run `virtr reconstruct --backend sfm` first")
    report = json.loads((sfm / "report.json").read_text())
    rec = pycolmap.Reconstruction(str(sfm))
    names = [im.name for im in rec.images.values()]
    route = _route_xy(site)
    from virtr.io.site import site_geo_origin_or_none
    from virtr.reconstruct.vertical import TakeoffReference, takeoff_reference

    used = (report.get("vertical") or {}).get("reference")
    ref = takeoff_reference(site / "images", takeoff_alt_m)
    if takeoff_alt_m is None and used:
        ref = TakeoffReference(float(used["alt_m"]), str(used["source"]))
    origin = site_geo_origin_or_none(site)
    meta = photo_meta(site / "images", names)
    result = run_checks(rec, report, meta, route, ref, None if origin is None else origin[2])
    if write:
        write_json(sfm / SELFCHECK_FILE, result.to_dict())
        write_json(sfm / "report.json", {**report, "selfcheck": result.to_dict()})
    return result


def _route_xy(site: Path) -> np.ndarray | None:
    """(M, 2) xy of the first taught route's path, or None."""
    from virtr.teach.pathfile import read_teach_path

    for p in sorted((site / "routes").glob("*/teach_path.csv")):
        try:
            return np.asarray(read_teach_path(p).T_map_base[:, :2, 3])
        except Exception:  # noqa: BLE001 - an unreadable route just skips the coverage check
            return None
    return None


def require_trusted(site_dir: str | os.PathLike[str], force: bool = False) -> list[str]:
    """Refuse a site whose reconstruction failed its self-check, unless ``force``.

    Returns:
        Warnings (the failed checks when forced; empty when the site has no self-check).

    Raises:
        DataError: the self-check failed and ``force`` is False (the message names the
            failed checks and how to proceed).
    """
    path = Path(site_dir) / "sfm" / SELFCHECK_FILE
    if not path.is_file():
        return []
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise DataError(f"{path} is unreadable ({exc}); re-run `virtr reconstruct`") from None
    bad = [c for c in doc.get("checks", []) if c.get("status") == "fail"]
    if not bad:
        return []
    what = "; ".join(f"{c['name']}: {c['message']}" for c in bad)
    if force:
        return [f"using a reconstruction that failed its self-check ({what})"]
    raise DataError(
        f"the reconstruction in {path.parent} failed its self-check ({what}); fix the "
        "reconstruction (camera priors, GCPs) or pass --force to use it anyway"
    )
