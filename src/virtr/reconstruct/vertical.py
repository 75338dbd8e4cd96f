"""The map's absolute height: the photos' altitudes against an independent height reference.

A drone's photos carry one source of absolute height: the EXIF GPS altitude / DJI
``AbsoluteAltitude``, usually barometric, commonly 5-30 m off. Every other height in the
photos is relative to it: ``RelativeAltitude`` is the barometric height above the take-off
point, and the SfM model's ground lies where the fit to those altitudes puts it. So the
photos alone cannot show a common altitude offset (the self-check's height checks compare
heights *above* the ground, which the offset does not change: the realistic twin survey's
12 m offset passed them all). Only an independent reference can: the take-off point's
altitude from a survey mark, a map or a DEM (``SfmConfig.takeoff_altitude_m``, ``virtr
reconstruct --takeoff-altitude``; the twin's survey notes it in ``survey_summary.json``), or
ground control points with heights.

With a reference, the barometer's offset is the photos' own take-off altitude (the median of
GPS altitude - ``RelativeAltitude``, no model needed) minus the reference; georegistration
subtracts it from the GPS altitudes before the fit (:func:`correct_gps_altitudes`), and the
self-check's ``ground_altitude`` check compares the model's take-off height with the
reference.

Example:
    >>> meta = {f"p{i}": {"gps_alt_m": 187.0 + i, "relative_altitude_m": 20.0 + i}
    ...         for i in range(5)}
    >>> b = barometer_offset(meta, TakeoffReference(155.0, "a survey mark"))
    >>> round(b.offset_m, 2), round(b.takeoff_alt_m, 2), b.photos
    (12.0, 167.0, 5)
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from virtr.core.errors import ConfigError

MIN_PHOTOS = 3
"""Photos with both an altitude and a RelativeAltitude needed to estimate the offset."""


@dataclass(frozen=True)
class TakeoffReference:
    """An independent altitude of the ground at the take-off point."""

    alt_m: float
    """Altitude of the take-off point, metres, in the datum of the photos' GPS altitudes."""

    source: str
    """Where it came from (the option, the survey's notes), for the reports."""


@dataclass(frozen=True)
class BarometerOffset:
    """The photos' altitude offset against a take-off reference.

    Attributes:
        offset_m: photos' take-off altitude minus the reference, metres (the barometer's
            offset; subtract it from the photos' altitudes).
        takeoff_alt_m: median of GPS altitude - RelativeAltitude over the photos, metres.
        spread_m: robust standard deviation (1.4826 MAD) of that per photo, metres (the
            barometer's drift during the flight).
        photos: photos used.
        reference: the reference it was compared with.
    """

    offset_m: float
    takeoff_alt_m: float
    spread_m: float
    photos: int
    reference: TakeoffReference

    def to_dict(self) -> dict:
        """JSON-ready form."""
        d = asdict(self)
        d["reference"] = asdict(self.reference)
        return d


def takeoff_reference(
    images_dir: str | os.PathLike[str], alt_m: float | None = None
) -> TakeoffReference | None:
    """The reference: ``alt_m`` when given (``--takeoff-altitude``), else the take-off
    altitude a ``virtr survey`` noted beside its photos, else None.

    Raises:
        ConfigError: ``alt_m`` is not a finite number.
    """
    if alt_m is not None:
        if not np.isfinite(alt_m):
            raise ConfigError(f"takeoff altitude must be a finite number of metres, got {alt_m}")
        return TakeoffReference(float(alt_m), "SfmConfig.takeoff_altitude_m (--takeoff-altitude)")
    from virtr.survey.run import TAKEOFF_SOURCE, takeoff_altitude

    noted = takeoff_altitude(Path(images_dir))
    if noted is None:
        return None
    return TakeoffReference(noted, f"survey_summary.json: {TAKEOFF_SOURCE}")


def photo_takeoff_altitudes(meta: dict[str, dict]) -> np.ndarray:
    """(N,) per photo with both tags: GPS altitude - RelativeAltitude, metres (``meta`` as
    :func:`virtr.reconstruct.photos.photo_meta` gives it)."""
    vals = [
        m["gps_alt_m"] - m["relative_altitude_m"]
        for m in meta.values()
        if "gps_alt_m" in m and "relative_altitude_m" in m
    ]
    v = np.asarray(vals, dtype=np.float64)
    return v[np.isfinite(v)]


def _robust_sd(x: np.ndarray) -> float:
    """Robust standard deviation (1.4826 median absolute deviation) of (N,) values."""
    return float(1.4826 * np.median(np.abs(x - np.median(x))))


def barometer_offset(meta: dict[str, dict], reference: TakeoffReference) -> BarometerOffset | None:
    """The photos' altitude offset against ``reference``, or None with fewer than
    :data:`MIN_PHOTOS` photos carrying an altitude and a RelativeAltitude."""
    t = photo_takeoff_altitudes(meta)
    if len(t) < MIN_PHOTOS:
        return None
    med = float(np.median(t))
    spread = _robust_sd(t)
    return BarometerOffset(med - reference.alt_m, med, spread, len(t), reference)


def correct_gps_altitudes(enu: dict[str, np.ndarray], offset_m: float) -> dict[str, np.ndarray]:
    """The (3,) site-frame GPS positions per photo with ``offset_m`` taken off their height."""
    dz = np.array([0.0, 0.0, float(offset_m)])
    return {n: np.asarray(v, dtype=np.float64) - dz for n, v in enu.items()}


def _gcp_vertical(gcp: dict) -> str:
    """How well the GCPs hold the map's height, for a message: the checkpoints after the GCP
    bundle adjustment, else the controls' residual after it, else the similarity's
    leave-one-out."""
    ba = gcp.get("bundle_adjustment") or {}
    chk = (ba.get("checkpoint_rms_after_m") or {}).get("vertical")
    ctl = (ba.get("control_rms_after_m") or {}).get("vertical")
    if chk is not None:
        return f", checkpoints' vertical RMS {100 * chk:.0f} cm after the GCP bundle adjustment"
    if ba and ctl is not None:
        return (f", controls' vertical RMS {100 * ctl:.0f} cm after the GCP bundle adjustment, "
                "a fit residual: hold out checkpoints to measure it")  # fmt: skip
    v = gcp.get("loo_vertical_rms_m")
    return "" if v is None else f", leave-one-out vertical RMS {100 * v:.0f} cm"


WARN_M, FAIL_M = 3.0, 10.0
"""``ground_altitude`` limits, metres: a standalone GNSS altitude is good to a few metres; a
barometric offset beyond 10 m makes the map's absolute heights (DSM, exports) unusable."""


def ground_altitude_check(
    centres_m: np.ndarray,
    relative_alt_m: np.ndarray,
    ground_z_m: np.ndarray,
    origin_alt_m: float | None,
    reference: TakeoffReference | None,
    applied: dict | None = None,
    altitude_pairs_m: np.ndarray | None = None,
    gcp: dict | None = None,
):  # noqa: ANN201 (selfcheck.Check)
    """The self-check's ``ground_altitude``: the model's take-off height (camera heights
    minus RelativeAltitude; without it, the ground below the cameras) in altitude, against
    the take-off reference.

    Args:
        centres_m: (N, 3) camera centres, site frame; relative_alt_m: (N,) their XMP
            RelativeAltitude (NaN: none); ground_z_m: (N,) the model's ground below them.
        origin_alt_m: altitude of the site frame's origin (site.json), or None.
        reference: the take-off reference, or None.
        applied: the georegistration's correction (report.json ``vertical``), or None.
        altitude_pairs_m: (M, 2) EXIF GPSAltitude and DJI AbsoluteAltitude of photos with
            both: without a reference, their disagreement is all that can be seen.
        gcp: the GCP georegistration's report (report.json ``gcp``) when the model was
            georegistered by ground control points, else None: with their heights the map's
            height rests on them, not on the photos' altitudes.
    """
    from virtr.reconstruct.selfcheck import Check

    name = "ground_altitude"
    if reference is None or origin_alt_m is None:
        pairs = np.asarray(altitude_pairs_m if altitude_pairs_m is not None else np.zeros((0, 2)))
        d = float(np.median(pairs[:, 0] - pairs[:, 1])) if len(pairs) >= MIN_PHOTOS else 0.0
        if abs(d) > WARN_M:
            return Check(name, "warn", abs(d), WARN_M, None, "m",
                         f"EXIF GPSAltitude and DJI AbsoluteAltitude differ by {d:+.1f} m (one "
                         "is barometric or on another datum): the map's absolute height is "
                         "uncertain by that much; give --takeoff-altitude to fix it")  # fmt: skip
        return Check(name, "skip", None, WARN_M, FAIL_M, "m",
                     "no independent height reference: the map's absolute height rests on the "
                     "photos' altitudes alone (a barometric offset would go unseen); give "
                     "--takeoff-altitude M or GCPs with heights to check it")  # fmt: skip
    C = np.asarray(centres_m, dtype=np.float64).reshape(-1, 3)
    rel = np.asarray(relative_alt_m, dtype=np.float64)
    ok = np.isfinite(rel) & (rel > 2.0)
    g = np.asarray(ground_z_m, dtype=np.float64)
    drift_sd = None
    if ok.sum() >= MIN_PHOTOS:
        takeoff_z = C[ok, 2] - rel[ok]
        model_alt, what = float(np.median(takeoff_z)) + origin_alt_m, "take-off"
        drift_sd = _robust_sd(takeoff_z)
    elif np.isfinite(g).sum() >= MIN_PHOTOS:
        model_alt, what = float(np.nanmedian(g)) + origin_alt_m, "ground below the cameras"
    else:
        return Check(name, "skip", None, WARN_M, FAIL_M, "m", "no model ground to compare")
    off = model_alt - reference.alt_m
    status = "fail" if abs(off) > FAIL_M else "warn" if abs(off) > WARN_M else "pass"
    msg = (f"model {what} at {model_alt:.1f} m vs {reference.alt_m:.1f} m "
           f"({reference.source.split(':')[0]}): {off:+.1f} m")  # fmt: skip
    by_gcp = bool(gcp and gcp.get("heights_known"))
    if applied and applied.get("offset_m") is not None:
        msg += f"; GPS altitudes corrected by {-applied['offset_m']:+.1f} m (barometer offset)"
    elif status != "pass" and not by_gcp:
        msg += "; the photos' altitudes are offset (barometer): rerun with --takeoff-altitude"
    elif status != "pass":
        msg += ("; the map's height comes from the GCPs: check that their heights and the "
                "reference are on one datum")  # fmt: skip
    if drift_sd is not None and by_gcp:
        loo = _gcp_vertical(gcp)
        msg += (f"; RelativeAltitude drifts {drift_sd:.2f} m (robust sd) against the model's "
                f"camera heights over the flight: the barometer's drift, which the map's height "
                f"does not follow (it comes from the GCPs' heights{loo})")  # fmt: skip
    elif drift_sd is not None:
        # the model's take-off height follows the barometer (both its altitudes and its
        # RelativeAltitude drift alike), so it cannot see the drift's mean; it sees its spread
        msg += (f"; RelativeAltitude drifts {drift_sd:.2f} m (robust sd) against the model's "
                "camera heights over the flight, so the map's absolute height is uncertain "
                "by up to about that (GCPs with heights or RTK pin it)")  # fmt: skip
    return Check(name, status, abs(off), WARN_M, FAIL_M, "m", msg)
