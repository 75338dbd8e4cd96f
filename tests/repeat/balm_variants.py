"""The BALM real scans as :func:`~virtr.repeat.replay.replay_scans` takes them, and harder
variants of them for the replay tests and ``benchmarks/bench_replay_low_rate.py``.

- :func:`load_balm_scans`: the 40 scans (2 Hz, hand-held) with their reference poses
  ``T_world_lidar`` from ``alidarPose.csv``;
- :func:`subsample`: every k-th scan (k = 2: a 1 Hz sensor);
- :func:`with_sharp_turns`: each scan turned about the LiDAR's z by a seeded extra yaw that
  grows by up to ``max_step_deg`` per scan, the reference poses turned with it (a sensor that
  turns up to 40 degrees more per scan than the recording did).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from shared_data import SHARED_DATA
from virtr.core import se3
from virtr.core.types import Scan

BALM = SHARED_DATA / "lidar" / "balm_realworld"


def have_balm() -> bool:
    """Whether the BALM scans are on disk."""
    return (BALM / "alidarPose.csv").is_file()


def load_balm_scans() -> tuple[list[Scan], np.ndarray]:
    """(40 scans in the LiDAR frame, (40, 4, 4) reference poses ``T_world_lidar``)."""
    from virtr.io.scan_sequence import (
        poses_for_files,
        read_pose_blocks,
        read_scan_folder,
        scan_files,
    )

    files = scan_files(BALM)
    stamps, T = poses_for_files(*read_pose_blocks(BALM / "alidarPose.csv"), files)
    return read_scan_folder(BALM, stamps), np.asarray(T)


def subsample(scans: list[Scan], T: np.ndarray, every: int) -> tuple[list[Scan], np.ndarray]:
    """Every ``every``-th scan from the first, with its reference pose."""
    return scans[::every], np.asarray(T)[::every]


def sharp_turn_yaws_deg(n: int, max_step_deg: float = 40.0, seed: int = 0) -> np.ndarray:
    """(n,) extra yaw of each scan, degrees: 0 for the first, then steps drawn uniformly in
    ``[max_step_deg / 2, max_step_deg]`` with a random sign (seeded)."""
    rng = np.random.default_rng(seed)
    steps = rng.uniform(max_step_deg / 2, max_step_deg, n - 1) * rng.choice([-1.0, 1.0], n - 1)
    return np.concatenate([[0.0], np.cumsum(steps)])


def with_sharp_turns(
    scans: list[Scan], T_world_lidar: np.ndarray, yaws_deg: np.ndarray
) -> tuple[list[Scan], np.ndarray]:
    """Scans seen from a LiDAR turned by ``yaws_deg[k]`` about its z, and their poses.

    The turned LiDAR frame is ``T_world_lidar @ Rz(yaw)``, so its points are ``Rz(-yaw) p``:
    the scene and the path stay the same, only the sensor's heading changes between scans.
    """
    out, poses = [], []
    for s, T, yaw in zip(scans, T_world_lidar, yaws_deg, strict=True):
        Rz = se3.pose_from_xyz_yaw(0.0, 0.0, 0.0, np.radians(yaw))
        pts = np.asarray(s.points_lidar_m, np.float64) @ Rz[:3, :3]  # Rz^T p, row-wise
        out.append(replace(s, points_lidar_m=pts.astype(np.float32)))
        poses.append(T @ Rz)
    return out, np.stack(poses)
