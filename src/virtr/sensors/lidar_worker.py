"""A :class:`~virtr.sensors.lidar.LidarModel` that casts its sweeps in a child process.

Open3D's ``RaycastingScene.cast_rays`` holds the GIL for the whole cast, so a thread cannot run
the robot's estimator while the twin casts the next sweep. A child process can: it builds the
ray-casting scene once, keeps the sensor's random generator, and casts sweeps strictly in the
order they were submitted, so its scans are bit-identical to an in-process model's with the
same seed. The child ends itself when its parent process is gone (killed, or exited without
closing the worker), so a killed twin or repeat leaves no process behind.

Example:
    >>> import numpy as np
    >>> from virtr.world.model import WorldMesh
    >>> v = np.array([[-50.0, -50, 0], [50, -50, 0], [50, 50, 0], [-50, 50, 0]])
    >>> ground = WorldMesh(v, np.array([[0, 1, 2], [0, 2, 3]], np.int32),
    ...                    np.zeros((4, 3), np.uint8), np.ones(2, np.uint8))
    >>> T = np.tile(np.eye(4), (512, 1, 1)); T[:, 2, 3] = 1.0
    >>> with LidarWorker(ground, "os1-64-512", seed=0) as worker:
    ...     scan = worker.submit(T, 0.0, 0).result()
    >>> bool(abs(np.median(scan.points_lidar_m[:, 2]) + 1.0) < 0.05)
    True
"""

from __future__ import annotations

import multiprocessing
import os
import threading
import time
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

import numpy as np

from virtr.core.errors import SimulationError
from virtr.core.types import Scan
from virtr.sensors.lidar import LidarModel
from virtr.sensors.lidar_config import LidarConfig
from virtr.world.model import World, WorldMesh

_MODEL: LidarModel | None = None
_RNG: np.random.Generator | None = None


def sensor_rng(seed: int) -> np.random.Generator:
    """The LiDAR's noise generator for a twin seeded with ``seed`` (same in and out of process)."""
    return np.random.default_rng([int(seed), 7411])


PARENT_POLL_S = 0.5
"""How often the child checks that its parent is still there, seconds."""


def _exit_with_parent(parent_pid: int) -> None:
    """End this (child) process once it is no longer ``parent_pid``'s: a killed parent's
    children are handed to another process and would otherwise wait on its pipe forever."""
    while os.getppid() == parent_pid:
        time.sleep(PARENT_POLL_S)
    os._exit(0)


def _start(world: World | WorldMesh, config: LidarConfig | str, seed: int) -> None:
    global _MODEL, _RNG
    threading.Thread(target=_exit_with_parent, args=(os.getppid(),), daemon=True).start()
    # one Embree thread: the robot's estimator has the other core (idle TBB workers spin)
    _MODEL, _RNG = LidarModel(world, config, num_threads=1), sensor_rng(seed)


def _cast(T_map_lidar_cols: np.ndarray, t_start_s: float, stamp_ns: int) -> Scan:
    if _MODEL is None or _RNG is None:
        raise SimulationError("the LiDAR worker was not started")
    return _MODEL.scan_columns(T_map_lidar_cols, t_start_s, stamp_ns, _RNG)


class LidarWorker:
    """Casts sweeps of one LiDAR over one world in a child process, in submission order.

    Args:
        world: the world the sensor looks at (sent to the child once).
        config: a :class:`LidarConfig` or a preset name.
        seed: seed of the sensor noise (the twin's seed).

    Use it as a context manager, or call :meth:`close`.
    """

    def __init__(self, world: World | WorldMesh, config: LidarConfig | str, seed: int) -> None:
        # spawn: a forked child would inherit Open3D's and OpenMP's thread state
        self._pool = ProcessPoolExecutor(
            max_workers=1,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_start,
            initargs=(world, config, int(seed)),
        )

    def submit(self, T_map_lidar_cols: np.ndarray, t_start_s: float, stamp_ns: int) -> Future:
        """Queue one sweep; the future's result is the :class:`Scan`.

        Args:
            T_map_lidar_cols: (K, 4, 4) sensor pose at each column's firing time (map frame).
            t_start_s: time of the first column on the world's (pedestrians') clock, seconds.
            stamp_ns: the scan's stamp (start of the sweep), nanoseconds.

        Raises:
            SimulationError: the child process has died.
        """
        T = np.ascontiguousarray(T_map_lidar_cols, dtype=np.float64)
        try:
            return self._pool.submit(_cast, T, float(t_start_s), int(stamp_ns))
        except (BrokenProcessPool, RuntimeError) as e:
            msg = (
                f"the LiDAR worker process could not run ({str(e).strip()[:200]}); a script "
                "that runs the twin must guard its entry with `if __name__ == '__main__':` "
                "(the LiDAR runs in a spawned process), or set lidar_process = false"
            )
            raise SimulationError(msg) from e

    def close(self) -> None:
        """Stop the child process (pending sweeps are cancelled)."""
        self._pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> LidarWorker:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def scan_result(future: Future) -> Scan:
    """The scan of a submitted sweep; a dead worker or a failed cast becomes a SimulationError."""
    try:
        return future.result()
    except BrokenProcessPool as e:
        raise SimulationError(
            "the LiDAR worker process died (out of memory?); rerun the repeat, or set "
            "lidar_process = false in the repeat config"
        ) from e
