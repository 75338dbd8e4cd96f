"""Twin only: where the teach map's frame lies in the ground-truth world.

An LT&R teach map is built in the true world, so its frame is the truth's. A virtual teach map
lives in the reconstruction's frame; the twin's ``model`` backend records the exact
reconstruction-to-truth mapping (``SITE/truth/recon_mapping.json``); for other backends the
reconstruction is georegistered, so the frames agree up to its error (identity is used and
said so). This module is on the truth side: the estimator never sees it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from virtr.core import se3


@dataclass(frozen=True)
class TeachToTruth:
    """Maps teach-map-frame points to the true world.

    Attributes:
        kind: ``identity`` (LT&R, or no recorded mapping) or ``recon_mapping``.
        mapping: the ReconMapping, or None.
    """

    kind: str
    mapping: object | None = None

    def points(self, points_teach_m: np.ndarray) -> np.ndarray:
        """(N, 3) true map-frame points of (N, 3) teach-map-frame points, metres."""
        p = np.asarray(points_teach_m, dtype=np.float64).reshape(-1, 3)
        if self.mapping is None:
            return p.copy()
        return self.mapping.recon_to_truth(p)  # type: ignore[attr-defined]

    def poses_xy_yaw(self, T_teach: np.ndarray) -> np.ndarray:
        """(N, 3) true (x, y, yaw) of (N, 4, 4) teach-frame poses (yaw from a point 1 m ahead)."""
        T = np.asarray(T_teach, dtype=np.float64).reshape(-1, 4, 4)
        here = self.points(T[:, :3, 3])
        ahead = self.points(T[:, :3, 3] + T[:, :3, 0])
        d = ahead - here
        return np.column_stack([here[:, :2], np.arctan2(d[:, 1], d[:, 0])])

    def start_pose(self, T_teach_start: np.ndarray) -> np.ndarray:
        """(4, 4) true pose (x, y, yaw; z = 0) of the teach path's start."""
        x, y, yaw = self.poses_xy_yaw(T_teach_start)[0]
        return se3.pose_from_xyz_yaw(x, y, 0.0, yaw)


TRUE_TEACH_PATH = "teach_path_true.csv"
"""``SITE/truth/routes/<route>/teach_path_true.csv``: where an LT&R teach pass really drove."""


def true_teach_path_file(site_dir: str | os.PathLike[str], route: str) -> Path:
    """Where the twin keeps the true path of a route's teach pass (LT&R teach writes it)."""
    return Path(site_dir) / "truth" / "routes" / route / TRUE_TEACH_PATH


def teach_path_in_truth(
    site_dir: str | os.PathLike[str], route: str, T_teach: np.ndarray, map_source: str
) -> np.ndarray:
    """(N, 2) xy of the teach path in the true world (the reference of the measured error).

    An LT&R teach pass's own true path when recorded (its map is distorted like its odometry,
    so the repeat retraces where the teach really drove); else the teach path mapped by
    :func:`teach_to_truth`.
    """
    f = true_teach_path_file(site_dir, route)
    if f.is_file():
        from virtr.teach.pathfile import read_teach_path

        return read_teach_path(f).xy_m.copy()
    return teach_to_truth(site_dir, map_source).points(np.asarray(T_teach)[:, :3, 3])[:, :2]


def start_pose_in_truth(
    site_dir: str | os.PathLike[str], route: str, T_teach_start: np.ndarray, truth: TeachToTruth
) -> np.ndarray:
    """(4, 4) true pose (x, y, yaw; z = 0) where a repeat of ``route`` starts in the twin.

    The start of the route's recorded true path when it has one (an LT&R teach pass, a route
    corrected by ``virtr correct``: its teach frame is the metric frame of a pass, not the
    world's); else the teach path's start mapped by ``truth`` (:func:`teach_to_truth`).
    """
    f = true_teach_path_file(site_dir, route)
    if f.is_file():
        from virtr.teach.pathfile import read_teach_path

        T0 = read_teach_path(f).T_map_base[0]
        return se3.pose_from_xyz_yaw(T0[0, 3], T0[1, 3], 0.0, float(se3.yaw_of(T0)))
    return truth.start_pose(T_teach_start)


def teach_to_truth(site_dir: str | os.PathLike[str], map_source: str) -> TeachToTruth:
    """The mapping for a route map of ``map_source`` (``recon`` or ``lidar``) on a twin site."""
    site = Path(site_dir)
    if map_source == "recon" and (site / "truth" / "recon_mapping.json").is_file():
        from virtr.reconstruct.mapping import load_mapping

        return TeachToTruth("recon_mapping", load_mapping(site))
    return TeachToTruth("identity")
