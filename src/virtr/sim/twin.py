"""The twin robot: MuJoCo Warthog physics plus the LiDAR model in one ground-truth world.

It advances the physics one control tick at a time and, whenever a LiDAR sweep is complete,
casts it along the robot's true trajectory during that sweep (so it is motion-distorted like a
real one). Everything true stays inside: a caller on the estimator's side reads only the scans.

:meth:`TwinRobot.step` returns the finished scans; :meth:`TwinRobot.step_pending` returns them
as futures, cast in a child process when the robot was made with ``lidar_process=True``, so the
caller's estimator can work on one scan while the twin casts the next.

Example:
    >>> from virtr.world import build_world
    >>> world = build_world("parking", seed=0)
    >>> robot = TwinRobot(world, lidar_preset="os1-64-512")
    >>> robot.reset_on_route(world.default_route_xy_m)
    >>> scans = [s for _ in range(3) for s in robot.step(1.0, 0.0, 0.05)]
    >>> len(scans), robot.time_s > 0.14
    (1, True)
"""

from __future__ import annotations

from concurrent.futures import Future
from dataclasses import dataclass

import numpy as np

from virtr.core import path as P
from virtr.core import se3
from virtr.core.errors import InputError, SimulationError
from virtr.core.types import Scan
from virtr.sensors.wheel_odometry import (
    WheelOdometryConfig,
    WheelOdometryModel,
    WheelOdometrySample,
    ground_label_grid,
)
from virtr.world.model import World


@dataclass(frozen=True)
class PendingScan:
    """A completed sweep whose points may still be being cast.

    Attributes:
        stamp_ns: the scan's stamp (start of the sweep), ns since the robot's reset.
        T_map_base_true: (4, 4) true base pose at the stamp (truth: evaluation only).
        future: resolves to the :class:`Scan`; read it with :meth:`result`.
    """

    stamp_ns: int
    T_map_base_true: np.ndarray
    future: Future

    def done(self) -> bool:
        """The scan is cast (:meth:`result` will not wait)."""
        return self.future.done()

    def result(self) -> Scan:
        """The scan (waits for the cast)."""
        from virtr.sensors.lidar_worker import scan_result

        return scan_result(self.future)


class TwinRobot:
    """The simulated Warthog with its LiDAR in a ground-truth world.

    Args:
        world: the ground-truth world (mesh for the LiDAR, heightfield for the physics).
        lidar_preset: LiDAR preset name (``virtr.sensors.lidar_config``), or None for no LiDAR.
        lidar_every: cast every Nth sweep only (1: every sweep at the sensor's rate).
        seed: seed of the physics and of the sensor noise.
        lidar_process: cast the sweeps in a child process (:class:`LidarWorker`); the scans are
            the same as in-process ones. Call :meth:`close` (or use ``with``) when done.
        wheel_odometry: the base's wheel odometry (:mod:`virtr.sensors.wheel_odometry`), or
            None for none; its samples come from :meth:`wheel_odometry_samples`. It does not
            change the physics or the scans.
    """

    def __init__(
        self,
        world: World,
        lidar_preset: str | None = "os1-128",
        lidar_every: int = 1,
        seed: int = 0,
        lidar_process: bool = False,
        wheel_odometry: WheelOdometryConfig | None = None,
    ) -> None:
        from virtr.sensors.lidar import LidarModel, column_time_offsets_s
        from virtr.sensors.lidar_config import lidar_preset as preset
        from virtr.sensors.lidar_worker import LidarWorker, sensor_rng
        from virtr.sim.physics import WarthogSim

        if lidar_every < 1:
            raise InputError(f"lidar_every must be >= 1, got {lidar_every}")
        self.world = world
        self.sim = WarthogSim(world.heightfield, seed=seed)
        self.T_base_lidar = self.sim.params.T_base_lidar
        self._T_lidar_base = se3.inverse(self.T_base_lidar)
        self.lidar_config = preset(lidar_preset) if lidar_preset else None
        """The LiDAR's configuration (None: no LiDAR)."""
        self.lidar: LidarModel | None = None
        self._worker: LidarWorker | None = None
        if self.lidar_config is not None:
            self._column_offsets_s = column_time_offsets_s(self.lidar_config)
            if lidar_process:
                self._worker = LidarWorker(world, self.lidar_config, seed)
            else:
                self.lidar = LidarModel(world, self.lidar_config)
        self._every = int(lidar_every)
        self._rng = sensor_rng(seed)
        self._t: list[float] = []
        self._T: list[np.ndarray] = []
        self._t0 = 0.0
        self._next_sweep = 0.0
        self.wheel_odometry_config = wheel_odometry
        """The wheel odometry's configuration (None: no wheel odometry)."""
        self._wheel: WheelOdometryModel | None = None
        self._wheel_seed = seed
        self._wheel_samples: list[WheelOdometrySample] = []
        self._next_wheel_ns = 0
        self._labels = None
        if wheel_odometry is not None:
            hf = world.heightfield
            self._labels = ground_label_grid(world.mesh, hf.origin_xy_m, hf.resolution_m, hf.shape)

    # -- state --------------------------------------------------------------------------------

    def reset(self, x_m: float, y_m: float, yaw_rad: float) -> None:
        """Put the robot at rest at (x, y, yaw) on the terrain; the clock restarts at 0."""
        self.sim.reset(x_m, y_m, yaw_rad)
        self._t0 = self.sim.time_s
        self._t, self._T = [self._t0], [self.sim.T_map_base]
        self._next_sweep = self._t0
        if self.wheel_odometry_config is not None:
            self._wheel = WheelOdometryModel(self.wheel_odometry_config, self._wheel_seed)
            self._wheel_samples = []
            self._next_wheel_ns = 0
            self._sample_wheels(0)

    def _sample_wheels(self, stamp_ns: int) -> None:
        """One wheel-odometry sample at ``stamp_ns`` (now), with the surfaces under the wheels."""
        T = self.sim.T_map_base
        wheels_xy = (T[:3, :3] @ self.sim.params.wheel_positions_base_m.T).T[:, :2] + T[:2, 3]
        cfg = self.wheel_odometry_config
        surfaces = tuple(self._labels.surface_at(wheels_xy, cfg.default_surface))
        sample = self._wheel.update(stamp_ns, self.sim.wheel_angles_rad, surfaces)
        self._wheel_samples.append(sample)
        self._next_wheel_ns = sample.stamp_ns + cfg.period_ns

    def wheel_odometry_samples(self) -> list[WheelOdometrySample]:
        """The wheel-odometry samples since the last call, in time order (empty: none)."""
        out, self._wheel_samples = self._wheel_samples, []
        return out

    def reset_on_route(self, route_xy_m: np.ndarray) -> None:
        """Reset at the first point of a route (N, 2), heading along its first metres."""
        route = np.asarray(route_xy_m, dtype=np.float64)[:, :2]
        dense = P.resample(route, 0.1)
        heading = float(P.headings_rad(dense[:20])[0])
        self.reset(float(dense[0, 0]), float(dense[0, 1]), heading)

    @property
    def time_s(self) -> float:
        """Simulated time since the last reset, seconds."""
        return self.sim.time_s - self._t0

    @property
    def stamp_ns(self) -> int:
        """Simulated time since the last reset, nanoseconds."""
        return int(round(self.time_s * 1e9))

    @property
    def T_map_base(self) -> np.ndarray:
        """(4, 4) true pose of base_link in the world's map frame (truth: evaluation only)."""
        return self.sim.T_map_base

    def true_pose_at(self, stamp_ns: int) -> np.ndarray:
        """(4, 4) true T_map_base at a recent stamp (ns since reset; truth: evaluation only)."""
        t = self._t0 + stamp_ns * 1e-9
        return se3.interpolate_trajectory(np.array(self._t), np.stack(self._T), np.array([t]))[0]

    @property
    def sweep_period_s(self) -> float:
        """Time between delivered sweeps, seconds (inf without a LiDAR)."""
        cfg = self.lidar_config
        return cfg.period_s * self._every if cfg is not None else np.inf

    # -- stepping -----------------------------------------------------------------------------

    def _trajectory(self, query_s: np.ndarray) -> np.ndarray:
        T_map_base = se3.interpolate_trajectory(np.array(self._t), np.stack(self._T), query_s)
        return T_map_base @ self.T_base_lidar

    def step(self, v_cmd_mps: float, omega_cmd_radps: float, dt_s: float) -> list[Scan]:
        """Advance the physics by ``dt_s`` under a (v, omega) command; return completed sweeps.

        A sweep is stamped with its start time (ns since reset); its points are in the lidar
        frame at each point's own time.

        Raises:
            SimulationError: the robot left the world or the physics diverged.
        """
        return [p.result() for p in self.step_pending(v_cmd_mps, omega_cmd_radps, dt_s)]

    def step_pending(
        self, v_cmd_mps: float, omega_cmd_radps: float, dt_s: float
    ) -> list[PendingScan]:
        """As :meth:`step`, but the completed sweeps come as :class:`PendingScan` futures.

        With ``lidar_process`` the sweeps are cast in the child process while the caller goes
        on; read them in order (each holds the sensor's noise state after the previous one).
        """
        if not self._t:
            raise SimulationError("TwinRobot.step before reset(): place the robot first")
        if self._wheel is None:
            self.sim.step(v_cmd_mps, omega_cmd_radps, dt_s)
        else:  # the same physics steps, split at the wheel-odometry samples
            step_s = self.sim.config.timestep_s
            left = int(round(dt_s / step_s))
            while left > 0:
                due_s = (self._next_wheel_ns - self.stamp_ns) * 1e-9
                n = min(left, max(int(np.ceil(due_s / step_s - 1e-6)), 1))
                self.sim.step(v_cmd_mps, omega_cmd_radps, n * step_s)
                left -= n
                if self.stamp_ns >= self._next_wheel_ns - 1000:  # within 1 us: due now
                    self._sample_wheels(max(self._next_wheel_ns, self.stamp_ns))
        T = self.sim.T_map_base
        if not np.all(np.isfinite(T)):
            raise SimulationError(f"physics diverged at t = {self.time_s:.2f} s")
        t = self.sim.time_s
        self._t.append(t)
        self._T.append(T)
        if self.lidar_config is None:
            return []
        period = self.lidar_config.period_s
        out: list[PendingScan] = []
        while t >= self._next_sweep + period:
            t0 = self._next_sweep
            stamp = int(round((t0 - self._t0) * 1e9))
            T_cols = self._trajectory(t0 + self._column_offsets_s)
            if self._worker is not None:
                future = self._worker.submit(T_cols, t0, stamp)
            else:
                future = Future()
                future.set_result(self.lidar.scan_columns(T_cols, t0, stamp, self._rng))
            # the first column fires at the stamp: its pose is the truth at the stamp
            out.append(PendingScan(stamp, T_cols[0] @ self._T_lidar_base, future))
            self._next_sweep += self.sweep_period_s
        # Keep only the history a future sweep can need.
        keep = int(np.searchsorted(self._t, self._next_sweep - 2 * period))
        if keep > 64:
            del self._t[: keep - 1], self._T[: keep - 1]
        return out

    def close(self) -> None:
        """Stop the LiDAR's child process, if any (the robot can no longer scan)."""
        if self._worker is not None:
            self._worker.close()
            self._worker = None
            self.lidar_config = None

    def __enter__(self) -> TwinRobot:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
