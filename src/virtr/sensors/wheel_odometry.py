"""Wheel odometry of the Clearpath Warthog: encoders, skid-steer slip, and the base's odometry.

What the robot's base publishes on ``/warthog_velocity_controller/odom`` (the Clearpath name:
the ``diff_drive_controller`` of the ``warthog_velocity_controller``, 50 Hz, frame ``odom`` ->
``base_link``): left/right wheel encoder increments turned into a planar twist with the base's
*calibrated* wheel radius and effective track, integrated into a planar pose. The twin feeds it
the MuJoCo wheel angles (:attr:`virtr.sim.physics.WarthogSim.wheel_angles_rad`), so the
skid-steer slip of the physics is in the readings; on top of that the encoder model adds what
the rigid sphere tyres of the physics lack: surface-dependent longitudinal slip (the tyre turns
faster than the ground passes) and turn slip (the wheels slide sideways more on soft ground, so
the effective track is larger than on the calibration surface), encoder quantisation and noise,
and a yaw-rate bias. The surface under each wheel comes from the ground-truth world's triangle
labels (:func:`ground_label_grid`), else a configured default.

Per sample (``rate_hz``), in order:

1. encoder angles: the four wheel angles with white read-out noise (timing jitter; it does
   not accumulate: the counts themselves are exact), quantised; their increments since the
   previous sample, side means (left, right);
2. slip: the increment's common part grows by the longitudinal slip, its differential part
   also by the turn slip, of the surface under the wheels relative to the calibration
   surface's (``calibration_surface``);
4. the base's odometry: ``v = r (dl + dr) / 2 / dt``, ``w = r (dr - dl) / B / dt + bias``;
   the planar pose is integrated at the midpoint heading.

Frames: ``odom`` is the base's start pose (planar: z, roll and pitch stay 0), ``base_link``
REP-103. Units: m, s, rad; stamps in ns.

Example:
    >>> import numpy as np
    >>> wo = WheelOdometryModel(WheelOdometryConfig(encoder_noise_rad=0.0), seed=0)
    >>> r = wo.config.wheel_radius_m
    >>> for k in range(51):  # 1 s straight at 1 m/s on the calibration surface
    ...     s = wo.update(k * 20_000_000, np.full(4, k * 0.02 / r), "paved")
    >>> bool(abs(s.T_odom_base[0, 3] - 1.0) < 1e-3), bool(abs(s.twist_base[0] - 1.0) < 0.03)
    (True, True)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from virtr.core.errors import ConfigError, InputError
from virtr.core.labels import SemanticLabel

WHEEL_ODOM_TOPIC = "/warthog_velocity_controller/odom"
"""The Clearpath Warthog's wheel-odometry topic (nav_msgs/Odometry, odom -> base_link)."""

SURFACES = ("paved", "ground", "snow")
"""Surface classes of the slip model, from the world's labels: ``paved`` (road, marking, curb:
the calibration surface), ``ground`` (grass, soil, gravel), ``snow``."""

_SURFACE_OF_LABEL = {
    int(SemanticLabel.ROAD): "paved",
    int(SemanticLabel.MARKING): "paved",
    int(SemanticLabel.CURB): "paved",
    int(SemanticLabel.GROUND): "ground",
    int(SemanticLabel.SNOW): "snow",
}


@dataclass(frozen=True)
class WheelOdometryConfig:
    """The Warthog's wheel encoders and its base's odometry (defaults: see each field)."""

    rate_hz: float = 50.0
    """Odometry samples per second, Hz (``diff_drive_controller``'s default publish rate)."""
    wheel_radius_m: float = 0.2985
    """The base's calibrated wheel radius, metres: the rolling radius of the twin's tyres on
    flat ground (nominal 0.30 m less ~4 mm of contact sink), as an operator's straight-line
    calibration finds it (measured in the twin: 9.936 m driven per 33.29 rad of wheel turn)."""
    effective_track_m: float = 1.88
    """The base's calibrated effective track, metres: skid-steer wheels slide sideways in a
    turn, so the wheel speed difference per yaw rate is that of a track 1.68 x the geometric
    1.12 m (the ICR expansion factor; measured in the twin on flat ground at 0.2-0.5 rad/s:
    1.668-1.692; Mandow et al. 2007 report 1.5-2 for a skid-steer Pioneer 3-AT)."""
    encoder_counts_per_rev: int = 4096
    """Encoder counts per wheel revolution (quantisation of the angles; an assumed value)."""
    encoder_noise_rad: float = 0.002
    """Standard deviation of white read-out noise on each wheel angle, rad (0.6 mm of
    travel: sampling-time jitter and backlash; an assumed value). It makes the twist noisy but
    does not accumulate in the pose (encoder counts are not lost)."""
    yaw_rate_bias_radps: float = 2e-4
    """Constant bias of the odometry's yaw rate while the robot moves, rad/s: a 0.04 %
    left/right rolling-radius difference (tyre pressure, wear) at 1 m/s over a 1.88 m
    effective track gives 2e-4 rad/s (0.7 deg per minute)."""
    longitudinal_slip: tuple[float, float, float] = (0.0, 0.01, 0.04)
    """Longitudinal slip per surface (``SURFACES`` order: paved, ground, snow), beyond the
    physics' own (its rigid tyres hardly slip in line): the wheels turn this fraction more
    than the distance travelled (tyres at a light tractive load slip ~1-3 % on turf or firm
    soil and several % on snow, vs < 1 % on asphalt; Wong, Theory of Ground Vehicles,
    ch. 1-2)."""
    turn_slip: tuple[float, float, float] = (0.0, 0.03, 0.06)
    """Extra turn slip per surface (``SURFACES`` order): the wheel speed difference of a turn
    grows by this fraction over the physics' own (a larger effective track: an assumed value,
    of the size of the ICR changes between surfaces in skid-steer studies)."""
    default_surface: str = "ground"
    """Surface assumed where the world has no ground label (or none is given)."""
    calibration_surface: str = "paved"
    """Surface on which the base's wheel radius and effective track were calibrated (its
    slip is then built into them): ``paved`` (the factory's / lab's floor), or e.g.
    ``ground`` when the operator calibrated on the site's grass."""

    def __post_init__(self) -> None:
        for name in ("rate_hz", "wheel_radius_m", "effective_track_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"WheelOdometryConfig.{name} must be finite and > 0, got {v}")
        if self.encoder_counts_per_rev < 1 or not self.encoder_noise_rad >= 0:
            raise ConfigError("encoder_counts_per_rev must be >= 1 and encoder_noise_rad >= 0")
        if not math.isfinite(self.yaw_rate_bias_radps):
            raise ConfigError("yaw_rate_bias_radps must be finite")
        for name in ("longitudinal_slip", "turn_slip"):
            v = getattr(self, name)
            if len(v) != len(SURFACES) or not all(-0.5 < x < 1.0 for x in v):
                raise ConfigError(
                    f"WheelOdometryConfig.{name} needs one value in (-0.5, 1) per surface "
                    f"{SURFACES}, got {v}"
                )
        if self.default_surface not in SURFACES or self.calibration_surface not in SURFACES:
            raise ConfigError(f"default_surface and calibration_surface must be in {SURFACES}")

    @property
    def period_ns(self) -> int:
        """Time between samples, ns."""
        return int(round(1e9 / self.rate_hz))


@dataclass(frozen=True)
class WheelOdometrySample:
    """One message of the base's odometry.

    Attributes:
        stamp_ns: sample time, ns.
        T_odom_base: (4, 4) planar pose of base_link in odom.
        twist_base: (6,) body twist (vx, 0, 0, 0, 0, wz), m/s and rad/s.
        surfaces: the surface classes under the wheels the slip model used.
    """

    stamp_ns: int
    T_odom_base: np.ndarray
    twist_base: np.ndarray
    surfaces: tuple[str, ...]


@dataclass(frozen=True)
class LabelGrid:
    """Ground labels on a regular xy grid (cell (r, c) centred at origin + (c, r) * res).

    Attributes:
        origin_xy_m: (2,) centre of cell (0, 0), map frame, metres.
        resolution_m: cell size, metres.
        labels: (H, W) uint8 :class:`SemanticLabel` of the ground (0: unknown).
    """

    origin_xy_m: np.ndarray
    resolution_m: float
    labels: np.ndarray

    def surface_at(self, xy_m: np.ndarray, default: str) -> list[str]:
        """Surface class (``SURFACES``) at points (N, 2); outside or unlabelled: ``default``."""
        H, W = self.labels.shape
        x0, y0 = float(self.origin_xy_m[0]), float(self.origin_xy_m[1])
        out = []
        for x, y in np.atleast_2d(np.asarray(xy_m, dtype=np.float64)).tolist():
            c, r = round((x - x0) / self.resolution_m), round((y - y0) / self.resolution_m)
            lab = int(self.labels[r, c]) if 0 <= c < W and 0 <= r < H else 0
            out.append(_SURFACE_OF_LABEL.get(lab, default))
        return out


def ground_label_grid(
    mesh: object, origin_xy_m: np.ndarray, resolution_m: float, shape: tuple[int, int]
) -> LabelGrid:
    """Rasterise a world mesh's ground labels (ground, road, marking, curb, snow) to a grid.

    Each ground triangle labels the cell of its centroid; markings, curbs and snow are written
    after the ground and road they lie on, so they win.

    Args:
        mesh: a :class:`~virtr.world.model.WorldMesh` (vertices_m, triangles, labels).
        origin_xy_m: (2,) centre of cell (0, 0), metres; ``resolution_m`` the cell size.
        shape: (H, W) of the grid (e.g. the world heightfield's).
    """
    H, W = (int(v) for v in shape)
    grid = np.zeros((H, W), dtype=np.uint8)
    tri = np.asarray(mesh.triangles)
    lab = np.asarray(mesh.triangle_labels)
    cen = np.asarray(mesh.vertices_m, dtype=np.float64)[tri].mean(axis=1)
    c = np.round((cen[:, 0] - origin_xy_m[0]) / resolution_m).astype(np.int64)
    r = np.round((cen[:, 1] - origin_xy_m[1]) / resolution_m).astype(np.int64)
    ok = (c >= 0) & (c < W) & (r >= 0) & (r < H)
    order = (SemanticLabel.GROUND, SemanticLabel.ROAD, SemanticLabel.CURB, SemanticLabel.SNOW)
    for value in (*order, SemanticLabel.MARKING):
        sel = ok & (lab == int(value))
        grid[r[sel], c[sel]] = int(value)
    return LabelGrid(np.asarray(origin_xy_m, dtype=np.float64), float(resolution_m), grid)


class WheelOdometryModel:
    """Encoders + slip + the base's odometry integration (module recipe).

    Args:
        config: a :class:`WheelOdometryConfig`.
        seed: seed of the encoder noise.
    """

    def __init__(self, config: WheelOdometryConfig | None = None, seed: int = 0) -> None:
        self.config = config or WheelOdometryConfig()
        self._rng = np.random.default_rng([int(seed), 7071])
        self._angles: np.ndarray | None = None
        self._stamp: int | None = None
        self._x = self._y = self._yaw = 0.0

    def _read(self, angles_rad: np.ndarray) -> np.ndarray:
        """Encoder reading: angles (4,) with read-out noise, quantised to counts, rad."""
        cfg = self.config
        a = np.asarray(angles_rad, dtype=np.float64)
        if cfg.encoder_noise_rad > 0:
            a = a + self._rng.normal(0.0, cfg.encoder_noise_rad, a.shape)
        q = 2.0 * math.pi / cfg.encoder_counts_per_rev
        return np.floor(a / q) * q

    def update(
        self,
        stamp_ns: int,
        wheel_angles_rad: np.ndarray,
        surfaces: str | Sequence[str] | None = None,
    ) -> WheelOdometrySample:
        """One sample from the four wheels' angles (FL, FR, RL, RR; rad, + rolls forward).

        Args:
            stamp_ns: the sample's time, ns (after the previous one's).
            surfaces: surface classes (``SURFACES``) under the wheels (the slip is their mean),
                one for all, or None (``default_surface``).

        Raises:
            InputError: not 4 finite angles, or a stamp not after the previous one.
        """
        cfg = self.config
        a = np.asarray(wheel_angles_rad, dtype=np.float64).reshape(-1)
        if a.shape != (4,) or not np.all(np.isfinite(a)):
            raise InputError(f"wheel_angles_rad must be 4 finite angles (FL, FR, RL, RR), got {a}")
        if surfaces is None:
            surfaces = cfg.default_surface
        under = (surfaces,) if isinstance(surfaces, str) else tuple(surfaces)
        if not under or any(u not in SURFACES for u in under):
            raise InputError(f"surfaces must be among {SURFACES}, got {under}")
        stamp = int(stamp_ns)
        enc = self._read(a)
        v = w = 0.0
        if self._angles is not None:
            if stamp <= self._stamp:
                raise InputError(f"stamp {stamp} ns is not after the previous ({self._stamp} ns)")
            dt = (stamp - self._stamp) * 1e-9
            d = enc - self._angles
            dl, dr = 0.5 * (d[0] + d[2]), 0.5 * (d[1] + d[3])
            idx = [SURFACES.index(u) for u in under]
            cal = SURFACES.index(cfg.calibration_surface)
            long_ = sum(cfg.longitudinal_slip[i] for i in idx) / len(idx)
            long_ = (1 + long_) / (1 + cfg.longitudinal_slip[cal]) - 1
            turn = sum(cfg.turn_slip[i] for i in idx) / len(idx)
            turn = (1 + turn) / (1 + cfg.turn_slip[cal]) - 1
            mean, diff = 0.5 * (dl + dr) * (1 + long_), (dr - dl) * (1 + long_) * (1 + turn)
            dl, dr = mean - 0.5 * diff, mean + 0.5 * diff
            r, B = cfg.wheel_radius_m, cfg.effective_track_m
            ds, dyaw = r * 0.5 * (dl + dr), r * (dr - dl) / B
            moving = abs(ds) > 1e-6
            dyaw += cfg.yaw_rate_bias_radps * dt if moving else 0.0
            mid = self._yaw + 0.5 * dyaw
            self._x += ds * math.cos(mid)
            self._y += ds * math.sin(mid)
            self._yaw += dyaw
            v, w = ds / dt, dyaw / dt
        self._angles, self._stamp = enc, stamp
        c, s = math.cos(self._yaw), math.sin(self._yaw)
        T = np.eye(4)
        T[:2, :2] = ((c, -s), (s, c))
        T[:2, 3] = (self._x, self._y)
        return WheelOdometrySample(stamp, T, np.array([v, 0.0, 0.0, 0.0, 0.0, w]), under)
