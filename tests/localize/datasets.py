"""Loaders of the real LiDAR data in ../shared/data/lidar for the localize tests and benchmarks.

- :func:`load_small_gicp_pair`: two Velodyne HDL-32E scans and their reference transform.
- :func:`load_balm`: the BALM real-world sequence, scans 30..69 (2 Hz) and the poses of all
  177 scans from a LiDAR-inertial odometry (``alidarPose.csv``).

The BALM scans are in the lidar frame: registering consecutive scans gives the relative
poses of ``alidarPose.csv`` to millimetres, so those poses are ``T_world_lidar``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared_data import SHARED_DATA

DATA_DIR = SHARED_DATA / "lidar"
PAIR_DIR = DATA_DIR / "small_gicp_pair"
BALM_DIR = DATA_DIR / "balm_realworld"
BALM_FIRST, BALM_LAST = 30, 69


def have_pair() -> bool:
    """Whether the small_gicp pair is on disk."""
    return (PAIR_DIR / "T_target_source.txt").is_file()


def have_balm() -> bool:
    """Whether the BALM sequence is on disk."""
    return (BALM_DIR / "alidarPose.csv").is_file()


def load_small_gicp_pair() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(source (N, 3), target (M, 3), T_target_source (4, 4)) of the HDL-32E pair, metres."""
    from virtr.io.pointcloud import read_cloud

    source = read_cloud(PAIR_DIR / "source.ply").points
    target = read_cloud(PAIR_DIR / "target.ply").points
    return source, target, np.loadtxt(PAIR_DIR / "T_target_source.txt")


@dataclass(frozen=True)
class BalmSequence:
    """Scans ``BALM_FIRST..BALM_LAST`` of the BALM sequence.

    Attributes:
        indices: (S,) scan numbers (30..69).
        scans_lidar_m: S arrays (N_i, 3) float64 of points in the lidar frame, metres.
        stamps_ns: (S,) scan stamps, nanoseconds.
        T_world_lidar: (S, 4, 4) reference poses of the scans (LiDAR-inertial odometry).
    """

    indices: np.ndarray
    scans_lidar_m: list[np.ndarray]
    stamps_ns: np.ndarray
    T_world_lidar: np.ndarray


def load_balm_poses() -> tuple[np.ndarray, np.ndarray]:
    """All 177 rows of ``alidarPose.csv``: (stamps_ns (177,), T_world_lidar (177, 4, 4)).

    Each scan has 4 rows: a 3 x 4 [R | t], then a row whose last value is the stamp in seconds.
    The file keeps 6 decimals, so the rotations are re-orthonormalised.
    """
    from virtr.core.se3 import from_rt, so3_project

    rows = np.loadtxt(BALM_DIR / "alidarPose.csv", delimiter=",", usecols=range(4))
    blocks = rows.reshape(-1, 4, 4)
    stamps_ns = np.round(blocks[:, 3, 3] * 1e9).astype(np.int64)
    return stamps_ns, from_rt(so3_project(blocks[:, :3, :3]), blocks[:, :3, 3])


def load_balm(first: int = BALM_FIRST, last: int = BALM_LAST) -> BalmSequence:
    """Scans ``first..last`` (PCD, read with virtr.io) with their stamps and reference poses."""
    from virtr.io.pointcloud import read_cloud

    stamps_ns, T = load_balm_poses()
    idx = np.arange(first, last + 1)
    scans = [read_cloud(BALM_DIR / f"full{i}.pcd").points for i in idx]
    return BalmSequence(idx, scans, stamps_ns[idx], T[idx])
