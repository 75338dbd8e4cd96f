"""Recorded LiDAR scan sequences: a folder of cloud files, or a ROS 2 bag of PointCloud2.

Both become a list of :class:`~virtr.core.types.Scan` in time order. Reference poses, when a
data set has them, come from a pose file: TUM (``t x y z qx qy qz qw``) or the 4-rows-per-pose
form of BALM/HBA (a 3x4 ``[R|t]`` and a row whose last value is the timestamp in seconds).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from virtr.core import se3
from virtr.core.errors import DataError
from virtr.core.types import Scan

SCAN_SUFFIXES = (".pcd", ".ply", ".las", ".laz")


def _natural_key(name: str) -> list[object]:
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", name)]


def _scan(stamp_ns: int, points: np.ndarray, intensity: np.ndarray | None = None) -> Scan:
    p = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    n = len(p)
    inten = np.zeros(n, np.float32) if intensity is None else np.asarray(intensity, np.float32)
    return Scan(int(stamp_ns), p, np.zeros(n, np.float32), np.zeros(n, np.uint16), inten)


def scan_files(folder: str | os.PathLike[str]) -> list[Path]:
    """Cloud files of a folder in natural order (``scan2`` before ``scan10``)."""
    d = Path(folder)
    if not d.is_dir():
        raise DataError(f"scan folder {d} does not exist")
    files = sorted(
        (p for p in d.iterdir() if p.suffix.lower() in SCAN_SUFFIXES),
        key=lambda p: _natural_key(p.name),
    )
    if not files:
        raise DataError(f"{d} holds no scans ({', '.join(SCAN_SUFFIXES)} files)")
    return files


def read_scan_folder(
    folder: str | os.PathLike[str], stamps_ns: np.ndarray | None = None, rate_hz: float = 10.0
) -> list[Scan]:
    """Every cloud file of ``folder`` as a scan (points in the sensor frame, metres).

    Args:
        stamps_ns: (N,) times of the files in order; None: ``k / rate_hz``.
    """
    from virtr.io.pointcloud import read_cloud

    files = scan_files(folder)
    if stamps_ns is not None and len(stamps_ns) != len(files):
        raise DataError(f"{len(stamps_ns)} stamps for {len(files)} scans in {folder}")
    stamps = (
        np.asarray(stamps_ns, np.int64)
        if stamps_ns is not None
        else np.round(np.arange(len(files)) / rate_hz * 1e9).astype(np.int64)
    )
    return [_scan(int(s), read_cloud(f).points) for s, f in zip(stamps, files, strict=True)]


def read_bag_scans(path: str | os.PathLike[str], topic: str) -> list[Scan]:
    """The PointCloud2 scans of ``topic`` in a ROS 2 bag (x, y, z and intensity if present)."""
    from virtr.io.rosbag import read_scans

    out = []
    for stamp, fields in read_scans(path, topic):
        if not {"x", "y", "z"} <= set(fields):
            raise DataError(f"{path} {topic}: PointCloud2 without x, y, z fields")
        xyz = np.column_stack([fields["x"], fields["y"], fields["z"]])
        s = _scan(stamp, xyz, fields.get("intensity"))
        if "t" in fields:  # Ouster per-point time, ns
            s = Scan(
                s.stamp_ns,
                s.points_lidar_m,
                (fields["t"] * 1e-9).astype(np.float32),
                s.ring,
                s.intensity,
            )
        out.append(s)
    if not out:
        raise DataError(f"{path} holds no messages on {topic}")
    return out


def read_pose_blocks(path: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray]:
    """(stamps_ns (N,), T (N, 4, 4)) of a 4-rows-per-pose file (BALM/HBA ``alidarPose.csv``)."""
    p = Path(path)
    try:
        rows = [
            [float(x) for x in line.replace(",", " ").split()]
            for line in p.read_text().splitlines()
            if line.strip()
        ]
    except (OSError, ValueError) as exc:
        raise DataError(f"cannot read pose file {p}: {exc}") from None
    if len(rows) % 4 or any(len(r) != 4 for r in rows):
        raise DataError(f"{p}: expected blocks of 4 rows of 4 numbers (3x4 [R|t] + stamp row)")
    a = np.array(rows).reshape(-1, 4, 4)
    stamps = np.round(a[:, 3, 3] * 1e9).astype(np.int64)
    T = a.copy()
    T[:, 3] = [0.0, 0.0, 0.0, 1.0]
    T[:, :3, :3] = se3.so3_project(T[:, :3, :3])
    return stamps, T


def poses_for_files(
    stamps_ns: np.ndarray, T: np.ndarray, files: list[Path]
) -> tuple[np.ndarray, np.ndarray]:
    """The poses of ``files``: by the last number in each file name when the pose list is
    longer and those numbers index it (``full30.pcd`` -> pose 30), else the first ones."""
    nums = [re.findall(r"\d+", f.name) for f in files]
    if all(nums) and len(T) > len(files):
        idx = np.array([int(x[-1]) for x in nums])
        if idx.max() < len(T):
            return stamps_ns[idx], T[idx]
    if len(T) < len(files):
        raise DataError(f"{len(T)} reference poses for {len(files)} scans")
    return stamps_ns[: len(files)], T[: len(files)]


def read_scans(source: str | os.PathLike[str], topic: str = "/ouster/points") -> list[Scan]:
    """Scans of a ROS 2 bag (a bag file, or a folder with ``metadata.yaml``; ``topic``) or of
    a folder of cloud files."""
    src = Path(source)
    return read_bag_scans(src, topic) if is_bag(src) else read_scan_folder(src)


def is_bag(source: str | os.PathLike[str]) -> bool:
    """A ROS 2 bag (a bag file, or a folder with ``metadata.yaml``), not a folder of clouds."""
    src = Path(source)
    return src.is_file() or (src / "metadata.yaml").is_file()
