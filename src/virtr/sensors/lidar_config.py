"""Configuration and named presets of the spinning LiDAR model (Ouster OS1 family).

The lidar frame follows REP-103: x forward, y left, z up. Beams are spread uniformly in
elevation; a column is one firing of all beams at one azimuth. The head spins clockwise seen
from above like an Ouster: column 0 looks along ``azimuth_start_deg`` (0 = +x) and the azimuth
of column ``c`` is ``azimuth_start_deg - 360 * c / num_columns`` degrees.

Example:
    >>> cfg = lidar_preset("os1-64")
    >>> cfg.num_beams, cfg.num_columns, cfg.num_rays
    (64, 1024, 65536)
"""

from __future__ import annotations

from dataclasses import dataclass, field

from virtr.core.config import replace_checked
from virtr.core.errors import ConfigError
from virtr.core.labels import SemanticLabel

#: Default diffuse reflectivity (0..1) per surface class, used by the intensity model.
DEFAULT_LABEL_REFLECTIVITY: tuple[tuple[int, float], ...] = (
    (int(SemanticLabel.GROUND), 0.25),
    (int(SemanticLabel.ROAD), 0.15),
    (int(SemanticLabel.BUILDING), 0.45),
    (int(SemanticLabel.CAR), 0.6),
    (int(SemanticLabel.VEGETATION), 0.5),
    (int(SemanticLabel.FENCE), 0.4),
    (int(SemanticLabel.POLE), 0.5),
    (int(SemanticLabel.MARKING), 0.85),
    (int(SemanticLabel.PEDESTRIAN), 0.35),
    (int(SemanticLabel.SNOW), 0.8),
    (int(SemanticLabel.CURB), 0.3),
)


@dataclass(frozen=True)
class LidarConfig:
    """Geometry, timing and measurement model of a spinning multi-beam LiDAR.

    The defaults are an Ouster OS1-128 in its 1024 x 10 Hz mode.
    """

    num_beams: int = 128
    """Number of beams (rows), spread uniformly in elevation; ring 0 is the lowest."""

    num_columns: int = 1024
    """Number of columns (azimuth steps) per revolution."""

    vertical_min_deg: float = -22.5
    """Elevation of the lowest beam above the lidar xy plane, degrees."""

    vertical_max_deg: float = 22.5
    """Elevation of the highest beam above the lidar xy plane, degrees."""

    rate_hz: float = 10.0
    """Revolutions per second; one scan lasts ``1 / rate_hz`` seconds."""

    azimuth_start_deg: float = 0.0
    """Azimuth of column 0 in the lidar frame, degrees counter-clockwise from +x."""

    min_range_m: float = 0.8
    """Returns closer than this are dropped (the surface still blocks the beam), metres."""

    max_range_m: float = 120.0
    """Returns farther than this are dropped, metres."""

    range_noise_std_m: float = 0.02
    """Standard deviation of the Gaussian noise added along the beam, metres; 0 for none."""

    grazing_dropout_start_deg: float = 80.0
    """Incidence angle (beam vs surface normal) above which returns start to drop, degrees;
    90 turns grazing dropout off."""

    grazing_dropout_exponent: float = 3.0
    """Shape of the grazing dropout: p = (1 - cos(theta) / cos(start)) ** exponent for an
    incidence angle theta above the start, so p rises from 0 at the start angle to 1 at 90
    degrees (beam parallel to the surface)."""

    range_dropout_start_m: float = 90.0
    """Range above which returns start to drop (weak echo), metres."""

    range_dropout_max_prob: float = 0.5
    """Dropout probability reached at ``max_range_m``; it rises quadratically from 0 at
    ``range_dropout_start_m``."""

    base_dropout_prob: float = 0.0
    """Probability that any return is lost regardless of geometry (0..1)."""

    label_reflectivity: tuple[tuple[int, float], ...] = field(default=DEFAULT_LABEL_REFLECTIVITY)
    """(label value, diffuse reflectivity 0..1) pairs for the intensity model."""

    default_reflectivity: float = 0.3
    """Reflectivity (0..1) of labels absent from ``label_reflectivity``."""

    intensity_reference_range_m: float = 20.0
    """Range at which the intensity falls to half of ``reflectivity * cos(incidence)``:
    intensity = reflectivity * cos(incidence) / (1 + (range / reference) ** 2)."""

    intensity_noise_std: float = 0.01
    """Standard deviation of the (uniform, zero-mean) noise on the intensity, unitless; 0 for
    none."""

    def __post_init__(self) -> None:
        problems = []
        if self.num_beams < 1 or self.num_columns < 1:
            problems.append("num_beams and num_columns must be >= 1")
        if not -90.0 <= self.vertical_min_deg <= self.vertical_max_deg <= 90.0:
            problems.append("need -90 <= vertical_min_deg <= vertical_max_deg <= 90")
        if not self.rate_hz > 0:
            problems.append("rate_hz must be > 0")
        if not 0.0 <= self.min_range_m < self.max_range_m:
            problems.append("need 0 <= min_range_m < max_range_m")
        if not self.range_noise_std_m >= 0 or not self.intensity_noise_std >= 0:
            problems.append("noise standard deviations must be >= 0")
        if not 0.0 <= self.grazing_dropout_start_deg <= 90.0:
            problems.append("grazing_dropout_start_deg must be in [0, 90]")
        if not self.grazing_dropout_exponent > 0:
            problems.append("grazing_dropout_exponent must be > 0")
        for name in ("range_dropout_max_prob", "base_dropout_prob", "default_reflectivity"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                problems.append(f"{name} must be in [0, 1]")
        if not self.intensity_reference_range_m > 0:
            problems.append("intensity_reference_range_m must be > 0")
        if any(not 0 <= int(k) <= 255 or not 0.0 <= v <= 1.0 for k, v in self.label_reflectivity):
            problems.append("label_reflectivity needs (label 0..255, reflectivity 0..1) pairs")
        if problems:
            raise ConfigError("invalid LidarConfig: " + "; ".join(problems))

    @property
    def num_rays(self) -> int:
        """Rays per scan, ``num_beams * num_columns``."""
        return self.num_beams * self.num_columns

    @property
    def period_s(self) -> float:
        """Duration of one revolution, seconds."""
        return 1.0 / self.rate_hz

    def without_noise(self) -> LidarConfig:
        """A copy with exact geometry: no range or intensity noise and no dropouts."""
        return replace_checked(
            self,
            range_noise_std_m=0.0,
            intensity_noise_std=0.0,
            grazing_dropout_start_deg=90.0,
            range_dropout_max_prob=0.0,
            base_dropout_prob=0.0,
        )


_OS1_128 = LidarConfig()

LIDAR_PRESETS: dict[str, LidarConfig] = {
    "os1-128": _OS1_128,
    "os1-128-512": replace_checked(_OS1_128, num_columns=512),
    "os1-128-2048": replace_checked(_OS1_128, num_columns=2048),
    "os1-128-1024x20": replace_checked(_OS1_128, rate_hz=20.0),
    "os1-64": replace_checked(_OS1_128, num_beams=64),
    "os1-64-512": replace_checked(_OS1_128, num_beams=64, num_columns=512),
    "os1-64-2048": replace_checked(_OS1_128, num_beams=64, num_columns=2048),
}
"""Named, immutable LiDAR presets (Ouster OS1 at 10 Hz unless the name says otherwise)."""


def lidar_preset(name: str) -> LidarConfig:
    """The preset called ``name`` (see :data:`LIDAR_PRESETS`).

    Raises:
        ConfigError: unknown name; the message lists the valid ones.
    """
    try:
        return LIDAR_PRESETS[name]
    except KeyError:
        raise ConfigError(
            f"unknown LiDAR preset {name!r}; valid presets: {', '.join(sorted(LIDAR_PRESETS))}"
        ) from None
