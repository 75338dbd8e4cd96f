"""Configuration of the UAV survey of the twin: flight plan, camera, rendering, output.

The defaults fly the survey of the paper: a nadir lawnmower grid at 20 m above ground, two
forward-looking passes along the default route at 5 and 10 m with the camera pitched 25 deg
down, and a 45 deg oblique orbit at 15 m around the scene centre; one photo every 0.5 m
(2.5 Hz at 1.25 m/s) with an 84 deg horizontal-FOV camera at 960 x 540 px (nominal: the
true camera departs from it as ``realism`` says, see :mod:`virtr.survey.realism`).
``density`` thins every pass along track for CPU budgets.

Example:
    >>> cfg = SurveyConfig(density=0.1)
    >>> round(cfg.photo_spacing_m, 3), round(cfg.photo_interval_s, 3)
    (5.0, 4.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from virtr.core.errors import ConfigError
from virtr.survey.gcp import GcpTargetConfig
from virtr.survey.realism import CameraRealism


@dataclass(frozen=True)
class RenderConfig:
    """Shading of the rendered photographs and their JPEG encoding."""

    sun_azimuth_deg: float = 135.0
    """Direction the sunlight comes *from*, degrees counter-clockwise from east (map +x)."""

    sun_elevation_deg: float = 50.0
    """Elevation of the sun above the horizon, degrees (0..90)."""

    ambient: float = 0.45
    """Share of light that reaches every surface regardless of orientation (0..1); the rest is
    Lambertian ``max(0, n . sun)``. High enough that shadowed faces keep their texture."""

    sky_zenith_rgb: tuple[int, int, int] = (92, 142, 212)
    """Sky colour straight up (8-bit RGB); missed rays blend to the horizon colour."""

    sky_horizon_rgb: tuple[int, int, int] = (206, 222, 238)
    """Sky colour at and below the horizon (8-bit RGB)."""

    jpeg_quality: int = 90
    """JPEG quality (1..95, Pillow's scale)."""

    def __post_init__(self) -> None:
        problems = []
        if not 0.0 <= self.sun_elevation_deg <= 90.0:
            problems.append("sun_elevation_deg must be in [0, 90]")
        if not 0.0 <= self.ambient <= 1.0:
            problems.append("ambient must be in [0, 1]")
        for name in ("sky_zenith_rgb", "sky_horizon_rgb"):
            c = getattr(self, name)
            if len(c) != 3 or any(not 0 <= int(x) <= 255 for x in c):
                problems.append(f"{name} must be three integers in 0..255")
        if not 1 <= int(self.jpeg_quality) <= 95:
            problems.append("jpeg_quality must be in 1..95")
        if problems:
            raise ConfigError("invalid RenderConfig: " + "; ".join(problems))


@dataclass(frozen=True)
class SurveyConfig:
    """Flight plan and camera of the simulated UAV survey (all heights above the ground)."""

    density: float = 1.0
    """Photo density relative to the paper's survey: the along-track photo spacing is
    ``base_spacing_m / density`` on every pass, so density 0.1 takes ~10x fewer photos.
    Must be > 0 (values > 1 are allowed and densify)."""

    base_spacing_m: float = 0.5
    """Along-track distance between photos at density 1, metres (2.5 Hz at 1.25 m/s)."""

    speed_mps: float = 1.25
    """Ground speed of the UAV, m/s; sets the photo timestamps."""

    hfov_deg: float = 84.0
    """Horizontal field of view of the pinhole camera, degrees."""

    width_px: int = 960
    """Image width, pixels."""

    height_px: int = 540
    """Image height, pixels."""

    nadir: bool = True
    """Fly the nadir lawnmower grid."""

    nadir_altitude_m: float = 20.0
    """Height of the nadir grid above the ground at each photo, metres."""

    nadir_sidelap: float = 0.7
    """Overlap of neighbouring lanes' ground footprints across track (0..0.95); sets the lane
    spacing ``footprint_width * (1 - sidelap)``."""

    nadir_margin_m: float = 0.0
    """Distance the grid extends beyond the world extent on every side, metres (negative
    shrinks it)."""

    forward: bool = True
    """Fly forward-looking passes along the world's default route."""

    forward_altitudes_m: tuple[float, ...] = (5.0, 10.0)
    """Heights above ground of the forward-looking passes, one pass per entry, metres."""

    forward_pitch_deg: float = 25.0
    """Downward pitch of the camera on the forward passes, degrees (0 = horizontal)."""

    forward_heading_window_m: float = 4.0
    """Arc length over which the route direction is averaged to set the heading, metres
    (smooths corners)."""

    oblique: bool = True
    """Fly the oblique orbit around the scene centre."""

    oblique_altitude_m: float = 15.0
    """Height of the orbit above the ground, metres."""

    oblique_pitch_deg: float = 45.0
    """Downward pitch of the camera on the orbit, degrees; it looks towards the centre."""

    oblique_radius_m: float | None = None
    """Orbit radius, metres; ``None`` for 0.3 x the smaller side of the world extent."""

    obstacle_clearance_m: float = 3.0
    """Least height of the camera above the top surface (roofs, trees) near it, metres: where
    the nominal height is lower the photo is taken higher (the UAV climbs over the obstacle).
    Applies when the planner is given the world's top surface."""

    obstacle_radius_m: float = 2.0
    """Radius around the camera within which the top surface is checked, metres."""

    start_time_utc: str = "2024-06-01T14:00:00"
    """Time of the first photo (UTC, ISO 8601 without zone); later photos add the flight time
    (distance flown / speed), so DateTimeOriginal increases along the flight."""

    camera_make: str = "virtr"
    """EXIF Make of the simulated camera."""

    camera_model: str = "virtr twin"
    """EXIF Model of the simulated camera."""

    render: RenderConfig = RenderConfig()
    """Shading and JPEG encoding of the photos."""

    realism: CameraRealism = CameraRealism()
    """How far the drone camera and GNSS depart from an exact pinhole with exact GPS: the
    ``drone`` preset by default (true intrinsics differ from the EXIF, lens distortion,
    vignetting, noise, motion blur, auto-exposure, 1-3 m GPS error, barometric altitude);
    ``CameraRealism.preset("ideal")`` for the exact photos of earlier versions."""

    gcp: GcpTargetConfig = GcpTargetConfig()
    """Ground control targets laid out for the flight, surveyed and marked in the photos
    (:mod:`virtr.survey.gcp`); none by default."""

    def __post_init__(self) -> None:
        problems = []
        finite_pos = {
            "density": self.density,
            "base_spacing_m": self.base_spacing_m,
            "speed_mps": self.speed_mps,
            "nadir_altitude_m": self.nadir_altitude_m,
            "oblique_altitude_m": self.oblique_altitude_m,
            "forward_heading_window_m": self.forward_heading_window_m,
            "obstacle_radius_m": self.obstacle_radius_m,
        }
        for name, v in finite_pos.items():
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                problems.append(f"{name} must be a finite number > 0 (got {v!r})")
        if not (math.isfinite(self.obstacle_clearance_m) and self.obstacle_clearance_m >= 0):
            problems.append("obstacle_clearance_m must be finite and >= 0")
        if not 0.0 < self.hfov_deg < 180.0:
            problems.append("hfov_deg must be in (0, 180)")
        if int(self.width_px) < 1 or int(self.height_px) < 1:
            problems.append("width_px and height_px must be >= 1")
        if not 0.0 <= self.nadir_sidelap <= 0.95:
            problems.append("nadir_sidelap must be in [0, 0.95]")
        if any(not (math.isfinite(a) and a > 0) for a in self.forward_altitudes_m):
            problems.append("forward_altitudes_m must all be finite and > 0")
        for name in ("forward_pitch_deg", "oblique_pitch_deg"):
            if not 0.0 <= getattr(self, name) <= 90.0:
                problems.append(f"{name} must be in [0, 90]")
        if self.oblique_radius_m is not None and not self.oblique_radius_m > 0:
            problems.append("oblique_radius_m must be > 0 or None")
        if not (self.nadir or self.forward or self.oblique):
            problems.append("enable at least one of nadir, forward, oblique")
        if problems:
            raise ConfigError(
                "invalid SurveyConfig: " + "; ".join(problems) + " (see `virtr survey --help`)"
            )

    @property
    def photo_spacing_m(self) -> float:
        """Along-track distance between photos, metres: ``base_spacing_m / density``."""
        return self.base_spacing_m / self.density

    @property
    def photo_interval_s(self) -> float:
        """Time between photos on a pass, seconds."""
        return self.photo_spacing_m / self.speed_mps
