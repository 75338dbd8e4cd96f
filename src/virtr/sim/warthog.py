"""Clearpath Warthog parameters, skid-steer kinematics and the robot's MJCF body.

Frames (REP-103/105): ``base_link`` has x forward, y left, z up. Its origin is the centre of
the four wheel axles: midway between front and rear axle in x, on the centre line in y, at
axle height in z (``wheel_radius_m`` = 0.30 m above flat ground at rest, less a few mm of
contact penetration). Wheels are numbered front-left, front-right, rear-left, rear-right
(:data:`WHEEL_NAMES`); a positive wheel speed rolls the robot forward.

Example:
    >>> p = WarthogParams()
    >>> left, right = wheel_speed_targets(p, 1.0, 0.0)
    >>> round(left, 3), round(right, 3)
    (3.333, 3.333)
    >>> float(p.T_base_lidar[2, 3]) + p.wheel_radius_m  # lidar height above flat ground, m
    1.2
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from virtr.core.errors import ConfigError, InputError

WHEEL_NAMES: tuple[str, ...] = ("wheel_fl", "wheel_fr", "wheel_rl", "wheel_rr")
"""Wheel order used by every per-wheel array: front-left, front-right, rear-left, rear-right."""


@dataclass(frozen=True)
class WarthogParams:
    """Physical parameters of a Clearpath Warthog (published figures where they exist)."""

    chassis_length_m: float = 1.52
    """Overall length of the robot envelope (wheels included), metres."""
    chassis_width_m: float = 1.38
    """Overall width of the envelope (wheels included), metres."""
    chassis_height_m: float = 0.83
    """Overall height from flat ground to the top of the body, metres (lidar mast excluded)."""
    ground_clearance_m: float = 0.25
    """Height of the hull's underside above flat ground, metres."""
    mass_kg: float = 280.0
    """Total mass of the robot, wheels included, kg."""
    wheel_mass_kg: float = 12.0
    """Mass of one wheel (tyre + rim + hub), kg; included in ``mass_kg``."""
    rocker_mass_kg: float = 10.0
    """Mass of one side's suspension rocker (the frame carrying its two wheels), kg; included
    in ``mass_kg``."""
    rocker_range_rad: float = 0.35
    """Travel limit of each rocker's pitch relative to the chassis, +- rad."""
    rocker_damping_nm_per_radps: float = 200.0
    """Viscous damping of the rocker pivots, N m per rad/s (keeps the suspension from ringing)."""
    com_height_m: float = 0.10
    """Height of the chassis centre of mass above base_link (axle height), metres."""
    wheel_radius_m: float = 0.30
    """Tyre radius, metres."""
    wheel_width_m: float = 0.25
    """Tyre width, metres (for the envelope and wheel inertia; contact uses a sphere)."""
    wheelbase_m: float = 0.92
    """Distance between front and rear axles, metres."""
    track_m: float = 1.12
    """Distance between left and right tyre centre planes, metres."""
    max_speed_mps: float = 5.0
    """Top forward speed; wheel speed targets are limited to ``max_speed_mps / wheel_radius_m``."""
    effective_track_factor: float = 1.85
    """Skid-steer ICR expansion: the kinematic track used to turn ``omega`` into a left/right
    wheel speed difference is ``effective_track_factor * track_m``, because the wheels slip
    sideways while turning. Calibrated against this model (see tests/sim)."""
    actuator_time_constant_s: float = 0.08
    """First-order lag between a wheel speed command and the servo's set point, seconds."""
    wheel_velocity_gain_nm_per_radps: float = 1000.0
    """Proportional gain of each wheel's velocity servo, N m per rad/s of speed error (stiff,
    like the motor controllers' closed speed loop: the wheels hold their speed until the
    torque limit is reached)."""
    max_wheel_torque_nm: float = 200.0
    """Torque limit of each wheel's drive, N m: ~2700 N of traction in all, enough to climb
    ~35 deg if friction allows, as the real robot does."""
    wheel_damping_nm_per_radps: float = 0.5
    """Viscous drivetrain loss at each wheel joint, N m per rad/s."""
    tire_friction: float = 0.8
    """Coulomb friction coefficient between tyre and ground (rubber on asphalt ~0.8)."""
    hull_friction: float = 0.3
    """Friction coefficient between hull and terrain/obstacles."""
    tire_solref: tuple[float, float] = (0.02, 1.0)
    """MuJoCo contact solref of the tyres (time constant s, damping ratio)."""
    tire_solimp: tuple[float, float, float] = (0.0, 0.95, 0.01)
    """MuJoCo contact solimp of the tyres: impedance rising from 0 to 0.95 over 10 mm of
    penetration, i.e. a compliant tyre (~4 mm sink at rest). Hard contacts (MuJoCo's default
    0.9) make the sliding wheels of a skid-steer turn bounce off the ground."""
    lidar_mount_xyz_m: tuple[float, float, float] = (0.0, 0.0, 0.90)
    """Lidar (Ouster OS1) origin in base_link, metres: on a mast, 1.20 m above flat ground."""
    lidar_mount_rpy_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Lidar orientation in base_link as roll, pitch, yaw (rad, fixed-axis x-y-z)."""

    def __post_init__(self) -> None:
        positive = (
            "chassis_length_m",
            "chassis_width_m",
            "chassis_height_m",
            "mass_kg",
            "wheel_mass_kg",
            "wheel_radius_m",
            "wheel_width_m",
            "wheelbase_m",
            "track_m",
            "max_speed_mps",
            "effective_track_factor",
            "actuator_time_constant_s",
            "wheel_velocity_gain_nm_per_radps",
            "max_wheel_torque_nm",
            "tire_friction",
            "hull_friction",
        )
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"WarthogParams.{name} must be a finite number > 0, got {value}")
        if self.chassis_mass_kg <= 0:
            raise ConfigError(
                f"4 * wheel_mass_kg + 2 * rocker_mass_kg must be below mass_kg ({self.mass_kg} "
                "kg); wheels and rockers are part of the total mass"
            )
        if not 0 < self.ground_clearance_m < self.chassis_height_m:
            raise ConfigError(
                "ground_clearance_m must lie between 0 and chassis_height_m, got "
                f"{self.ground_clearance_m} (height {self.chassis_height_m})"
            )

    @property
    def max_wheel_speed_radps(self) -> float:
        """Wheel speed limit in rad/s, from the top speed."""
        return self.max_speed_mps / self.wheel_radius_m

    @property
    def chassis_mass_kg(self) -> float:
        """Mass of the chassis body alone (total less four wheels and two rockers), kg."""
        return self.mass_kg - 4 * self.wheel_mass_kg - 2 * self.rocker_mass_kg

    @property
    def wheel_positions_base_m(self) -> np.ndarray:
        """(4, 3) wheel centres in base_link, metres, in :data:`WHEEL_NAMES` order."""
        a, b = self.wheelbase_m / 2.0, self.track_m / 2.0
        return np.array([[a, b, 0.0], [a, -b, 0.0], [-a, b, 0.0], [-a, -b, 0.0]])

    @property
    def T_base_lidar(self) -> np.ndarray:
        """(4, 4) pose of the lidar frame in base_link (REP-103 axes, metres)."""
        r, p, y = self.lidar_mount_rpy_rad
        cr, sr, cp, sp, cy, sy = (
            math.cos(r),
            math.sin(r),
            math.cos(p),
            math.sin(p),
            math.cos(y),
            math.sin(y),
        )
        R = np.array(
            [
                [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                [-sp, cp * sr, cp * cr],
            ]
        )
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = self.lidar_mount_xyz_m
        return T


def wheel_speed_targets(
    params: WarthogParams, v_cmd_mps: float, omega_cmd_radps: float
) -> tuple[float, float]:
    """Left and right wheel angular velocity targets (rad/s) for a body twist command.

    Skid-steer kinematics with an expanded track ``B = effective_track_factor * track_m``:
    ``w_left = (v - omega B / 2) / r`` and ``w_right = (v + omega B / 2) / r``. If either side
    exceeds ``max_wheel_speed_radps`` both are scaled down by the same factor, which keeps the
    commanded curvature ``omega / v`` and lowers the speed.

    Raises:
        InputError: a command is NaN or infinite.
    """
    if not (math.isfinite(v_cmd_mps) and math.isfinite(omega_cmd_radps)):
        raise InputError(
            f"velocity command must be finite, got v={v_cmd_mps}, omega={omega_cmd_radps}; "
            "check the controller output"
        )
    half_b = 0.5 * params.effective_track_factor * params.track_m
    r = params.wheel_radius_m
    left = (v_cmd_mps - omega_cmd_radps * half_b) / r
    right = (v_cmd_mps + omega_cmd_radps * half_b) / r
    peak = max(abs(left), abs(right))
    limit = params.max_wheel_speed_radps
    if peak > limit:
        left, right = left * limit / peak, right * limit / peak
    return left, right


def _fmt(values: np.ndarray | tuple | list) -> str:
    return " ".join(f"{float(v):.9g}" for v in values)


def warthog_body_mjcf(params: WarthogParams, tire_friction: float | None = None) -> str:
    """MJCF ``<body>`` element of the robot: chassis, two rockers, four wheels.

    Kinematic tree: ``base_link`` (free joint; chassis and hull) carries a left and a right
    rocker, each pivoting in pitch (hinge about y) at ``(0, +-track/2, 0)``; each rocker
    carries its front and rear wheel (hinge about y). An equality constraint
    ``q_left = -q_right`` models the Warthog's differential: the two sides articulate
    oppositely and the chassis takes their mean pitch, so all four wheels stay on twisted
    ground. Contact geometry: each wheel is a sphere of the tyre radius (smooth, continuous
    contact with height fields, unlike a cylinder, which touches a height field's prisms
    intermittently), the hull a box from ``ground_clearance_m`` to ``chassis_height_m``.
    Robot geoms use contype 2 / conaffinity 1 so they collide with the terrain (contype 1 /
    conaffinity 2) but not with each other.

    Args:
        tire_friction: tyre friction to write (default ``params.tire_friction``); the
            simulator passes a seeded perturbation here.
    """
    p = params
    mu = p.tire_friction if tire_friction is None else tire_friction
    r, m_w, m_r = p.wheel_radius_m, p.wheel_mass_kg, p.rocker_mass_kg
    m_c = p.chassis_mass_kg
    hull_len = p.chassis_length_m
    hull_wid = p.track_m - p.wheel_width_m
    z_bot = p.ground_clearance_m - r
    z_top = p.chassis_height_m - r
    hull_half = (hull_len / 2.0, hull_wid / 2.0, (z_top - z_bot) / 2.0)
    hull_z = (z_top + z_bot) / 2.0
    # Chassis inertia: a solid box of the hull's size (a fair stand-in for frame + batteries).
    Lx, Ly, Lz = hull_len, hull_wid, z_top - z_bot
    I_c = (m_c / 12.0 * (Ly**2 + Lz**2), m_c / 12.0 * (Lx**2 + Lz**2), m_c / 12.0 * (Lx**2 + Ly**2))
    I_axle = 0.5 * m_w * r * r
    I_side = m_w * (3 * r * r + p.wheel_width_m**2) / 12.0
    I_rock = m_r * p.wheelbase_m**2 / 12.0
    a = p.wheelbase_m / 2.0
    lines = [
        '<body name="base_link" pos="0 0 0">',
        '  <freejoint name="root"/>',
        f'  <inertial pos="0 0 {p.com_height_m:.9g}" mass="{m_c:.9g}" diaginertia="{_fmt(I_c)}"/>',
        f'  <geom name="hull" type="box" size="{_fmt(hull_half)}" pos="0 0 {hull_z:.9g}" '
        f'contype="2" conaffinity="1" condim="3" friction="{p.hull_friction:.9g} 0.005 0.0001" '
        'mass="0" rgba="0.85 0.75 0.1 1"/>',
        f'  <site name="lidar" pos="{_fmt(p.lidar_mount_xyz_m)}" size="0.05"/>',
    ]
    for side, y in (("left", p.track_m / 2.0), ("right", -p.track_m / 2.0)):
        lines += [
            f'  <body name="rocker_{side}" pos="0 {y:.9g} 0">',
            f'    <joint name="rocker_{side}" type="hinge" axis="0 1 0" limited="true" '
            f'range="{-p.rocker_range_rad:.9g} {p.rocker_range_rad:.9g}" '
            f'damping="{p.rocker_damping_nm_per_radps:.9g}"/>',
            f'    <inertial pos="0 0 0" mass="{m_r:.9g}" '
            f'diaginertia="{0.1 * I_rock:.9g} {I_rock:.9g} {I_rock:.9g}"/>',
        ]
        for name, x in ((f"wheel_f{side[0]}", a), (f"wheel_r{side[0]}", -a)):
            lines += [
                f'    <body name="{name}" pos="{x:.9g} 0 0">',
                f'      <joint name="{name}" type="hinge" axis="0 1 0" '
                f'damping="{p.wheel_damping_nm_per_radps:.9g}"/>',
                f'      <inertial pos="0 0 0" mass="{m_w:.9g}" '
                f'diaginertia="{I_side:.9g} {I_axle:.9g} {I_side:.9g}"/>',
                f'      <geom name="{name}" type="sphere" size="{r:.9g}" contype="2" '
                f'conaffinity="1" condim="3" friction="{mu:.9g} 0.005 0.0001" '
                f'solref="{_fmt(p.tire_solref)}" solimp="{_fmt(p.tire_solimp)}" mass="0" '
                'rgba="0.1 0.1 0.1 1"/>',
                "    </body>",
            ]
        lines.append("  </body>")
    lines.append("</body>")
    return "\n".join(lines)


def warthog_equality_mjcf() -> str:
    """MJCF ``<equality>`` element: the differential coupling ``q_left = -q_right``."""
    return (
        '<equality><joint name="differential" joint1="rocker_left" joint2="rocker_right" '
        'polycoef="0 -1 0 0 0"/></equality>'
    )


def warthog_actuators_mjcf(params: WarthogParams) -> str:
    """MJCF ``<actuator>`` element: one lagged velocity servo per wheel.

    Each is a MuJoCo ``general`` actuator with first-order dynamics
    ``d act / dt = (ctrl - act) / actuator_time_constant_s`` (exact discretisation) and force
    ``kv * (act - qvel)`` clamped to ``max_wheel_torque_nm``: ``ctrl`` is the wheel speed
    command in rad/s, ``act`` the lagged set point.
    """
    p = params
    kv, tau, lim = (
        p.wheel_velocity_gain_nm_per_radps,
        p.actuator_time_constant_s,
        p.max_wheel_speed_radps,
    )
    lines = ["<actuator>"]
    for name in WHEEL_NAMES:
        lines.append(
            f'  <general name="{name}" joint="{name}" dyntype="filterexact" '
            f'dynprm="{tau:.9g}" gaintype="fixed" gainprm="{kv:.9g}" biastype="affine" '
            f'biasprm="0 0 {-kv:.9g}" ctrllimited="true" ctrlrange="{-lim:.9g} {lim:.9g}" '
            f'forcelimited="true" forcerange="{-p.max_wheel_torque_nm:.9g} '
            f'{p.max_wheel_torque_nm:.9g}"/>'
        )
    lines.append("</actuator>")
    return "\n".join(lines)
