"""How real the twin's drone camera and GNSS are: a named, documented setting of the survey.

Two presets (:data:`REALISM_PRESETS`):

- ``ideal``: the survey as it was before realism existed: an exact pinhole camera whose EXIF
  focal length is the truth, exact GPS, no lens or sensor effects. Kept for tests and for
  separating reconstruction errors from camera errors; SfM holds its intrinsics.
- ``drone`` (the default of ``virtr survey``): what a small DJI-class drone camera delivers.
  The lens and camera figures take their size from a DJI Phantom 4 RTK's factory calibration
  (its XMP ``DewarpData``, shown on public forums: fx / fy 0.2 % from the nominal
  ``CalibratedFocalLength``, principal point -0.14 % / +1.26 % of the image from the centre,
  k1 -0.269, k2 0.116, k3 -0.036, p1 -8.8e-5, p2 -3.1e-4 on a 74 deg lens). The default
  distortion is about half as strong (k1 -0.11, k2 0.03) because the twin's 84 deg field
  reaches further out, where the Phantom's polynomial folds over; it still bends a straight
  line at the image edge by ~30 px at 960 px width. The focal length differs from the
  EXIF (nominal) value by +2 %, inside the 1-3 % a consumer drone's EXIF is typically off.
  GNSS: a standalone (non-RTK) receiver, 1-3 m horizontal error dominated by a slowly varying
  bias (first-order Gauss-Markov, 5 min correlation time); altitude from the barometer with an
  absolute offset (DJI ``AbsoluteAltitude`` is commonly 5-30 m off) and a slow drift;
  ``RelativeAltitude`` is the barometric height above the take-off point.

Every random draw comes from ``seed`` (and the photo index), so a survey is reproducible
byte for byte; the seed is saved with the survey's config.

Example:
    >>> CameraRealism.preset("ideal").is_ideal, CameraRealism.preset("drone").name
    (True, 'drone')
    >>> CameraRealism.preset("drone").is_ideal
    False
    >>> round(CameraRealism().gps_horizontal_rms_m, 2)
    1.87
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

from virtr.core.errors import ConfigError
from virtr.sensors.camera import OpenCVCamera, PinholeCamera


@dataclass(frozen=True)
class CameraRealism:
    """Departures of the simulated drone camera and GNSS from an ideal pinhole with exact GPS.

    The defaults are the ``drone`` preset; :meth:`preset` ``("ideal")`` zeroes everything.
    """

    name: str = "drone"
    """Preset this setting came from ("ideal", "drone" or "custom"); written beside the photos
    (``survey_summary.json``) so SfM knows whether the EXIF intrinsics are exact."""

    seed: int = 0
    """Seed of every random draw (exposure, noise, GNSS, attitude jitter); recorded."""

    focal_error: float = 0.02
    """True focal length / nominal (EXIF) focal length - 1 (both axes), unitless."""

    principal_offset: tuple[float, float] = (-0.002, 0.012)
    """True principal point minus the image centre, as fractions of (width, height)."""

    k1: float = -0.11
    """OpenCV radial distortion coefficient k1 of the true lens (negative: barrel)."""

    k2: float = 0.03
    """OpenCV radial distortion coefficient k2 of the true lens."""

    p1: float = -9e-5
    """OpenCV tangential distortion coefficient p1 of the true lens."""

    p2: float = -3e-4
    """OpenCV tangential distortion coefficient p2 of the true lens."""

    vignetting_corner: float = 0.7
    """Relative illumination at the image corners (1 = none); falls off as
    ``1 - (1 - c) rho^2`` with rho the distance from the centre over the half diagonal."""

    optics_blur_px: float = 0.5
    """Standard deviation of the lens + demosaicing blur (Gaussian), pixels."""

    exposure_time_s: float = 1.0 / 250.0
    """Shutter time, seconds; motion blur = speed x time, projected into the image."""

    auto_exposure_strength: float = 0.6
    """How far auto-exposure pulls each photo's mean linear brightness towards 18 % grey
    (0 = fixed exposure, 1 = every photo metered to the same mean)."""

    exposure_jitter_ev: float = 0.15
    """Standard deviation of the random exposure change between photos, EV (stops)."""

    read_noise_dn: float = 1.0
    """Signal-independent sensor noise, standard deviation in 8-bit linear DN."""

    shot_noise_dn_at_white: float = 3.0
    """Photon shot noise at full-scale linear white, standard deviation in DN; scales with
    the square root of the signal."""

    attitude_jitter_deg: tuple[float, float, float] = (0.3, 0.3, 0.5)
    """Standard deviation of the true camera's (roll, pitch, yaw) departure from the planned
    attitude (wind, gimbal settling), degrees, independent per photo."""

    gps_bias_m: float = 1.8
    """Horizontal RMS of the slowly varying GNSS bias (both axes together), metres."""

    gps_bias_time_constant_s: float = 300.0
    """Correlation time of the GNSS bias (first-order Gauss-Markov), seconds."""

    gps_noise_m: float = 0.5
    """Horizontal RMS of the white GNSS noise per fix (both axes together), metres."""

    baro_offset_m: float = 12.0
    """Offset of the barometric absolute altitude (EXIF GPSAltitude and XMP
    AbsoluteAltitude) from the truth, metres."""

    baro_drift_m: float = 0.5
    """Standard deviation of the barometric drift (Gauss-Markov from zero at take-off),
    metres; enters the absolute and the relative altitude."""

    baro_time_constant_s: float = 600.0
    """Correlation time of the barometric drift, seconds."""

    gimbal_report_noise_deg: float = 0.1
    """Standard deviation of the error of the gimbal and flight angles reported in the XMP,
    degrees (per photo)."""

    compass_yaw_bias_deg: float = 2.0
    """Standard deviation of the compass heading bias, one draw per flight, added to the
    reported gimbal and flight yaw, degrees."""

    def __post_init__(self) -> None:
        problems = []
        for f in fields(self):
            v = getattr(self, f.name)
            vals = v if isinstance(v, tuple) else (v,)
            if f.name != "name" and not all(
                isinstance(x, int | float) and math.isfinite(x) for x in vals
            ):
                problems.append(f"{f.name} must be finite numbers (got {v!r})")
        if problems:
            raise ConfigError("invalid CameraRealism: " + "; ".join(problems))
        nonneg = (
            "optics_blur_px", "exposure_time_s", "exposure_jitter_ev", "read_noise_dn",
            "shot_noise_dn_at_white", "gps_bias_m", "gps_noise_m", "baro_drift_m",
            "gimbal_report_noise_deg", "compass_yaw_bias_deg",
        )  # fmt: skip
        problems += [f"{n} must be >= 0" for n in nonneg if getattr(self, n) < 0]
        if any(a < 0 for a in self.attitude_jitter_deg) or len(self.attitude_jitter_deg) != 3:
            problems.append("attitude_jitter_deg must be three values >= 0 (roll, pitch, yaw)")
        if len(self.principal_offset) != 2 or any(abs(x) > 0.2 for x in self.principal_offset):
            problems.append("principal_offset must be two fractions in [-0.2, 0.2]")
        if not 0.0 < self.vignetting_corner <= 1.0:
            problems.append("vignetting_corner must be in (0, 1]")
        if not 0.0 <= self.auto_exposure_strength <= 1.0:
            problems.append("auto_exposure_strength must be in [0, 1]")
        if not -0.5 < self.focal_error < 0.5:
            problems.append("focal_error must be in (-0.5, 0.5)")
        if self.gps_bias_time_constant_s <= 0 or self.baro_time_constant_s <= 0:
            problems.append("time constants must be > 0")
        if self.name not in ("ideal", "drone", "custom"):
            problems.append(f"name must be ideal, drone or custom (got {self.name!r})")
        if problems:
            raise ConfigError(
                "invalid CameraRealism: " + "; ".join(problems) + " (or use --realism ideal|drone)"
            )

    @classmethod
    def preset(cls, name: str, seed: int = 0) -> CameraRealism:
        """The named preset (see :data:`REALISM_PRESETS`) with the given seed.

        Raises:
            ConfigError: unknown name.
        """
        if name not in REALISM_PRESETS:
            raise ConfigError(
                f"unknown realism preset {name!r}; choose one of {', '.join(REALISM_PRESETS)}"
            )
        return replace(REALISM_PRESETS[name], seed=int(seed))

    @property
    def is_ideal(self) -> bool:
        """Whether the true camera is the exact pinhole of the EXIF (no focal, principal
        point or distortion error; photo effects and GNSS errors may still be on)."""
        return all(getattr(self, n) == getattr(IDEAL, n) for n in INTRINSIC_FIELDS)

    def true_camera(self, nominal: PinholeCamera) -> PinholeCamera | OpenCVCamera:
        """The camera that really takes the photos, given the nominal (EXIF) pinhole: the
        nominal itself when :attr:`is_ideal`, else focal length, principal point and lens
        distortion moved by this setting."""
        if self.is_ideal:
            return nominal
        f = 1.0 + self.focal_error
        w, h = nominal.width_px, nominal.height_px
        pin = PinholeCamera(
            w,
            h,
            nominal.fx * f,
            nominal.fy * f,
            nominal.cx + self.principal_offset[0] * w,
            nominal.cy + self.principal_offset[1] * h,
        )
        return OpenCVCamera(pin, self.k1, self.k2, self.p1, self.p2)

    @property
    def gps_horizontal_rms_m(self) -> float:
        """Expected horizontal RMS of the GNSS error (bias and noise together), metres."""
        return math.hypot(self.gps_bias_m, self.gps_noise_m)


INTRINSIC_FIELDS = ("focal_error", "principal_offset", "k1", "k2", "p1", "p2")
"""Fields that make the true camera differ from the nominal EXIF pinhole."""

IDEAL = CameraRealism(
    name="ideal",
    focal_error=0.0,
    principal_offset=(0.0, 0.0),
    k1=0.0,
    k2=0.0,
    p1=0.0,
    p2=0.0,
    vignetting_corner=1.0,
    optics_blur_px=0.0,
    exposure_time_s=0.0,
    auto_exposure_strength=0.0,
    exposure_jitter_ev=0.0,
    read_noise_dn=0.0,
    shot_noise_dn_at_white=0.0,
    attitude_jitter_deg=(0.0, 0.0, 0.0),
    gps_bias_m=0.0,
    gps_noise_m=0.0,
    baro_offset_m=0.0,
    baro_drift_m=0.0,
    gimbal_report_noise_deg=0.0,
    compass_yaw_bias_deg=0.0,
)
"""Exact pinhole, exact GPS and angles, no photo effects: the survey before realism."""

DRONE = CameraRealism()
"""A small DJI-class drone camera with standalone GNSS (the defaults, see the module)."""

REALISM_PRESETS: dict[str, CameraRealism] = {"ideal": IDEAL, "drone": DRONE}
"""Named, immutable realism presets (``virtr survey --realism NAME``)."""
