"""Rigid-body simulation of the Warthog over the world's height field (MuJoCo).

The robot is a free-floating chassis (origin = base_link, see :mod:`virtr.sim.warthog`) with
four hinged sphere wheels driven by lagged velocity servos, on a MuJoCo height field built
from ``Heightfield.surface_z_m`` (buildings, cars and other obstacles are terrain height). Time
advances in whole fixed physics steps; given the same heightfield, parameters, config, seed
and command sequence the trajectory is bit-identical.

Example:
    >>> import numpy as np
    >>> from virtr.world.model import Heightfield
    >>> z = np.zeros((81, 81))
    >>> hf = Heightfield(np.array([-10.0, -10.0]), 0.25, z, z)
    >>> sim = WarthogSim(hf, seed=0)
    >>> sim.reset(0.0, 0.0, 0.0)
    >>> sim.step(1.0, 0.0, 3.0)
    >>> v, yaw_rate = sim.body_twist
    >>> bool(abs(v - 1.0) < 0.05), sim.wheels_in_contact()
    (True, 4)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from virtr.core.errors import ConfigError, InputError, SimulationError
from virtr.sim.terrain import TerrainSpec
from virtr.sim.warthog import (
    WHEEL_NAMES,
    WarthogParams,
    warthog_actuators_mjcf,
    warthog_body_mjcf,
    warthog_equality_mjcf,
    wheel_speed_targets,
)
from virtr.world.model import Heightfield


@dataclass(frozen=True)
class PhysicsConfig:
    """Settings of the physics engine and of :meth:`WarthogSim.reset`."""

    timestep_s: float = 0.002
    """Fixed physics step, seconds; every call to ``step`` advances a whole number of them."""
    integrator: str = "implicitfast"
    """MuJoCo integrator (``implicitfast`` treats the servos' velocity feedback implicitly)."""
    cone: str = "pyramidal"
    """MuJoCo friction cone: ``pyramidal`` (~35 % faster here) or ``elliptic``."""
    impratio: float = 30.0
    """MuJoCo ratio of friction to normal constraint impedance: > 1 makes tyre friction
    stiffer, so a parked robot creeps < 1 mm/s down a slope instead of several mm/s."""
    solver_iterations: int = 20
    """Maximum iterations of MuJoCo's Newton constraint solver per step."""
    settle_time_s: float = 1.5
    """Simulated time ``reset`` lets the robot settle on the terrain with wheels held, s."""
    drop_clearance_m: float = 0.02
    """Height above the terrain at which ``reset`` releases each wheel, metres."""
    friction_jitter: float = 0.0
    """Relative seeded perturbation of the tyre friction, uniform in +-friction_jitter (0 = the
    seed changes nothing; the trajectory still records it)."""
    boundary_margin_m: float = 1.0
    """The robot centre must stay this far inside the heightfield's extent, metres."""
    max_obstacle_height_m: float = 0.25
    """``reset`` refuses a pose whose footprint has surface above ground by more than this
    (the robot would be placed on a building or car), metres."""
    check_interval_s: float = 0.1
    """Longest stretch of simulated time between checks for leaving the map or diverging, s."""

    def __post_init__(self) -> None:
        for name in (
            "timestep_s",
            "settle_time_s",
            "check_interval_s",
            "max_obstacle_height_m",
            "impratio",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"PhysicsConfig.{name} must be finite and > 0, got {value}")
        if self.integrator not in ("Euler", "implicit", "implicitfast", "RK4"):
            raise ConfigError(
                f"PhysicsConfig.integrator {self.integrator!r} unknown; use one of "
                "'Euler', 'implicit', 'implicitfast', 'RK4'"
            )
        if self.cone not in ("pyramidal", "elliptic"):
            raise ConfigError(
                f"PhysicsConfig.cone must be 'pyramidal' or 'elliptic', got {self.cone!r}"
            )
        if not 0 <= self.friction_jitter < 1:
            raise ConfigError(f"friction_jitter must be in [0, 1), got {self.friction_jitter}")


def build_mjcf(
    terrain: TerrainSpec, params: WarthogParams, config: PhysicsConfig, tire_friction: float
) -> str:
    """Complete MJCF model: options, terrain height field, robot and wheel actuators."""
    return "\n".join(
        [
            '<mujoco model="warthog_on_terrain">',
            '  <compiler angle="radian" autolimits="true"/>',
            f'  <option timestep="{config.timestep_s:.12g}" integrator="{config.integrator}" '
            f'solver="Newton" iterations="{config.solver_iterations}" cone="{config.cone}" '
            f'impratio="{config.impratio:.9g}"/>',
            f"  <asset>{terrain.asset_mjcf()}</asset>",
            "  <worldbody>",
            f"    {terrain.geom_mjcf(solref=params.tire_solref, solimp=params.tire_solimp)}",
            warthog_body_mjcf(params, tire_friction=tire_friction),
            "  </worldbody>",
            warthog_equality_mjcf(),
            warthog_actuators_mjcf(params),
            "</mujoco>",
        ]
    )


class WarthogSim:
    """The Warthog driven over a height field by (v, omega) commands.

    Args:
        heightfield: the world's grid; ``surface_z_m`` (obstacles included) becomes terrain.
        params: robot parameters.
        config: physics settings.
        seed: recorded in :attr:`seed`; perturbs the tyre friction only if
            ``config.friction_jitter > 0``.

    State is read through :attr:`time_s`, :attr:`T_map_base`, :attr:`body_twist`,
    :attr:`twist_base`, :attr:`wheel_speeds_radps` and :meth:`wheels_in_contact`.
    """

    def __init__(
        self,
        heightfield: Heightfield,
        params: WarthogParams | None = None,
        config: PhysicsConfig | None = None,
        seed: int = 0,
    ) -> None:
        import mujoco

        self.heightfield = heightfield
        self.params = params if params is not None else WarthogParams()
        self.config = config if config is not None else PhysicsConfig()
        self.seed = int(seed)
        rng = np.random.default_rng(self.seed)
        jitter = rng.uniform(-1.0, 1.0) * self.config.friction_jitter
        self.tire_friction = self.params.tire_friction * (1.0 + jitter)
        """Tyre friction actually used (after the seeded perturbation)."""
        self.terrain = TerrainSpec.from_heightfield(heightfield)
        self.mjcf = build_mjcf(self.terrain, self.params, self.config, self.tire_friction)
        """The MJCF text the model was compiled from (height data uploaded separately)."""
        self.model = mujoco.MjModel.from_xml_string(self.mjcf)
        self.terrain.upload(self.model)
        self.data = mujoco.MjData(self.model)
        m, obj = self.model, mujoco.mjtObj
        joints = [mujoco.mj_name2id(m, obj.mjOBJ_JOINT, n) for n in WHEEL_NAMES]
        self._wheel_geoms = np.array([mujoco.mj_name2id(m, obj.mjOBJ_GEOM, n) for n in WHEEL_NAMES])
        self._wheel_dofs = np.array([m.jnt_dofadr[j] for j in joints])
        self._wheel_qpos = np.array([m.jnt_qposadr[j] for j in joints])
        self._base_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "base_link")
        self._time0_s = 0.0
        self._cmd = (0.0, 0.0)
        self._is_reset = False

    # ----------------------------------------------------------------------------- control

    def reset(self, x_m: float, y_m: float, yaw_rad: float) -> None:
        """Place the robot at map (x, y) with heading ``yaw_rad`` and let it settle.

        The chassis is tilted to the plane through the terrain heights under the four wheels,
        released ``drop_clearance_m`` above them with the wheels held at zero speed, and
        simulated for ``settle_time_s``; then :attr:`time_s` restarts at 0.

        Raises:
            InputError: a value is NaN or infinite.
            SimulationError: the pose is outside the heightfield (with ``boundary_margin_m``)
                or on top of an obstacle.
        """
        import mujoco

        if not all(math.isfinite(v) for v in (x_m, y_m, yaw_rad)):
            raise InputError(f"reset pose must be finite, got ({x_m}, {y_m}, {yaw_rad})")
        self._check_inside(x_m, y_m, "reset")
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        wheels_b = self.params.wheel_positions_base_m
        wheels_xy = np.array([x_m, y_m]) + wheels_b[:, :2] @ np.array([[c, s], [-s, c]])
        hf = self.heightfield
        # Footprint probe: wheel centres and the hull corners.
        a, b = self.params.chassis_length_m / 2, self.params.chassis_width_m / 2
        corners = np.array([[a, b], [a, -b], [-a, b], [-a, -b], [0, 0]], dtype=np.float64)
        probe = np.vstack([wheels_xy, np.array([x_m, y_m]) + corners @ np.array([[c, s], [-s, c]])])
        obstacle = hf.sample(probe, "surface") - hf.sample(probe, "ground")
        if obstacle.max() > self.config.max_obstacle_height_m:
            raise SimulationError(
                f"reset pose ({x_m:.2f}, {y_m:.2f}) is on an obstacle {obstacle.max():.2f} m "
                "high (building, car, ...); choose a pose on free ground"
            )
        # Plane z = z0 + gx * x + gy * y through the surface under the wheels (least squares).
        z_w = self._terrain_height(wheels_xy)
        A = np.column_stack([np.ones(4), wheels_xy - np.array([x_m, y_m])])
        _z0, gx, gy = np.linalg.lstsq(A, z_w, rcond=None)[0]
        up = np.array([-gx, -gy, 1.0])
        up /= np.linalg.norm(up)
        fwd = np.array([c, s, c * gx + s * gy])
        fwd -= up * (fwd @ up)
        fwd /= np.linalg.norm(fwd)
        R = np.column_stack([fwd, np.cross(up, fwd), up])
        # Lift so that every wheel clears the highest terrain under it.
        z_base = float(np.max(z_w - (wheels_b @ R.T)[:, 2]))
        z_base += self.params.wheel_radius_m + self.config.drop_clearance_m
        d = self.data
        mujoco.mj_resetData(self.model, d)
        d.qpos[0:3] = (x_m, y_m, z_base)
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, R.ravel())
        d.qpos[3:7] = quat
        d.ctrl[:] = 0.0
        self._cmd = (0.0, 0.0)
        self._is_reset = True
        self._time0_s = 0.0
        self._advance(self.config.settle_time_s, "settling after reset")
        self._time0_s = float(d.time)

    def step(self, v_cmd_mps: float, omega_cmd_radps: float, duration_s: float) -> None:
        """Command a body twist and advance ``round(duration_s / timestep_s)`` physics steps.

        Args:
            v_cmd_mps: forward speed command, m/s (base_link x).
            omega_cmd_radps: yaw rate command, rad/s (about base_link z, + = left turn).
            duration_s: simulated time to advance, seconds (>= 0).

        Raises:
            InputError: a command or the duration is NaN, infinite or negative.
            SimulationError: ``reset`` was not called, the robot left the heightfield, or the
                physics diverged.
        """
        if not (math.isfinite(duration_s) and duration_s >= 0):
            raise InputError(f"duration_s must be finite and >= 0, got {duration_s}")
        left, right = wheel_speed_targets(self.params, float(v_cmd_mps), float(omega_cmd_radps))
        if not self._is_reset:
            raise SimulationError("call WarthogSim.reset(x, y, yaw) before step()")
        self.data.ctrl[:] = (left, right, left, right)
        self._cmd = (float(v_cmd_mps), float(omega_cmd_radps))
        self._advance(duration_s, "driving")

    def _advance(self, duration_s: float, what: str) -> None:
        import mujoco

        m, d = self.model, self.data
        n_total = int(round(duration_s / self.config.timestep_s))
        chunk = max(1, int(round(self.config.check_interval_s / self.config.timestep_s)))
        W = mujoco.mjtWarning
        warn = (W.mjWARN_BADQACC, W.mjWARN_BADQVEL, W.mjWARN_BADQPOS)
        while n_total > 0:
            n = min(chunk, n_total)
            before = sum(d.warning[w].number for w in warn)
            mujoco.mj_step(m, d, n)
            n_total -= n
            bad = sum(d.warning[w].number for w in warn) != before
            if bad or not np.all(np.isfinite(d.qpos)):
                raise SimulationError(
                    f"physics diverged while {what} at t = {d.time:.3f} s; reduce "
                    "PhysicsConfig.timestep_s or check the terrain for extreme slopes"
                )
            self._check_inside(float(d.qpos[0]), float(d.qpos[1]), what)

    def _check_inside(self, x_m: float, y_m: float, what: str) -> None:
        e = self.heightfield.extent_xy_m
        g = self.config.boundary_margin_m
        if not (e[0] + g <= x_m <= e[2] - g and e[1] + g <= y_m <= e[3] - g):
            raise SimulationError(
                f"robot at ({x_m:.2f}, {y_m:.2f}) m is outside the heightfield while {what} "
                f"(x in [{e[0] + g:.2f}, {e[2] - g:.2f}], y in [{e[1] + g:.2f}, {e[3] - g:.2f}] "
                "with the boundary margin); enlarge the world or keep the route inside it"
            )

    def _terrain_height(self, xy_m: np.ndarray) -> np.ndarray:
        """(N,) terrain top surface at map xy (N, 2), metres (bilinear; MuJoCo's triangles
        agree at the grid samples and differ by at most the cell's curvature between)."""
        return self.heightfield.sample(xy_m, "surface")

    # ------------------------------------------------------------------------------ state

    @property
    def time_s(self) -> float:
        """Simulated time since the end of the last ``reset``, seconds."""
        return float(self.data.time) - self._time0_s

    @property
    def command(self) -> tuple[float, float]:
        """Last (v m/s, omega rad/s) command given to ``step``."""
        return self._cmd

    @property
    def T_map_base(self) -> np.ndarray:
        """(4, 4) pose of base_link (centre of the wheel axles) in the map frame."""
        T = np.eye(4)
        T[:3, :3] = self.data.xmat[self._base_body].reshape(3, 3)
        T[:3, 3] = self.data.qpos[0:3]
        return T

    @property
    def twist_base(self) -> np.ndarray:
        """(6,) velocity of base_link in its own frame: (vx, vy, vz) m/s, (wx, wy, wz) rad/s."""
        R = self.data.xmat[self._base_body].reshape(3, 3)
        v_world = self.data.qvel[0:3]
        return np.concatenate([R.T @ v_world, self.data.qvel[3:6]])

    @property
    def body_twist(self) -> tuple[float, float]:
        """(forward speed m/s, yaw rate rad/s) of base_link in its own frame."""
        t = self.twist_base
        return float(t[0]), float(t[5])

    @property
    def wheel_speeds_radps(self) -> np.ndarray:
        """(4,) wheel angular velocities in rad/s, FL, FR, RL, RR; + rolls forward."""
        return self.data.qvel[self._wheel_dofs].copy()

    @property
    def wheel_angles_rad(self) -> np.ndarray:
        """(4,) accumulated wheel rotation angles in rad since ``reset``'s start, FL, FR, RL,
        RR; + rolls forward (what a wheel encoder counts)."""
        return self.data.qpos[self._wheel_qpos].copy()

    @property
    def wheel_torques_nm(self) -> np.ndarray:
        """(4,) torques the wheel servos apply now, N m, FL, FR, RL, RR."""
        return self.data.actuator_force.copy()

    def wheels_in_contact(self) -> int:
        """Number of wheels (0..4) touching the terrain at the current state."""
        d = self.data
        if d.ncon == 0:
            return 0
        g = d.contact.geom[: d.ncon]
        touching = np.isin(self._wheel_geoms, g.ravel())
        return int(np.count_nonzero(touching))
