"""Camera attitude in DJI's gimbal convention, and the true camera's departure from the plan.

DJI writes gimbal and flight angles in the XMP of every photo as yaw / pitch / roll in degrees:
yaw clockwise from north, pitch up positive (nadir = -90), roll right-wing-down positive,
composed as ``R_ned_gimbal = Rz(yaw) Ry(pitch) Rx(roll)`` in the local NED frame, with the
gimbal's x axis along the optical axis. With ``E`` = ENU-from-NED and ``P`` mapping the camera
axes (x right, y down, z forward) onto the gimbal's (y, z, x):

    R_map_cam = E Rz(yaw) Ry(pitch) Rx(roll) P

which for roll 0 is exactly :func:`virtr.survey.plan.camera_rotation` with
``yaw = 90 deg - heading`` and ``pitch = -pitch_down``.

Example:
    >>> import numpy as np
    >>> from virtr.survey.plan import camera_rotation
    >>> R = rotation_from_dji(np.array([30.0]), np.array([-60.0]), np.array([0.0]))
    >>> bool(np.allclose(R, camera_rotation(np.radians([60.0]), np.radians([60.0]))))
    True
"""

from __future__ import annotations

import numpy as np

from virtr.core.errors import InputError

E_ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
"""(3, 3) rotation taking NED vectors to ENU (map) vectors."""

P_GIMBAL_CAM = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
"""(3, 3) rotation taking camera-frame vectors (x right, y down, z forward) to the gimbal
frame (x forward, y right, z down)."""


def wrap_deg(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-180, 180) degrees."""
    return (np.asarray(a, dtype=np.float64) + 180.0) % 360.0 - 180.0


def rotation_from_dji(
    yaw_deg: np.ndarray, pitch_deg: np.ndarray, roll_deg: np.ndarray
) -> np.ndarray:
    """(N, 3, 3) ``R_map_cam`` of (N,) DJI gimbal yaw / pitch / roll, degrees (see module)."""
    y, p, r = (np.radians(np.atleast_1d(np.asarray(a, dtype=np.float64))) for a in
               (yaw_deg, pitch_deg, roll_deg))  # fmt: skip
    if not (y.shape == p.shape == r.shape):
        raise InputError("yaw, pitch and roll must have the same shape")
    cy, sy, cp, sp, cr, sr = np.cos(y), np.sin(y), np.cos(p), np.sin(p), np.cos(r), np.sin(r)
    R = np.empty((len(y), 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 0, 2] = cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr
    R[:, 1, 0], R[:, 1, 1], R[:, 1, 2] = sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr
    R[:, 2, 0], R[:, 2, 1], R[:, 2, 2] = -sp, cp * sr, cp * cr
    return E_ENU_NED @ R @ P_GIMBAL_CAM


def dji_from_level_rotation(R_map_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """DJI (yaw_deg, pitch_deg) of (N, 3, 3) zero-roll camera rotations (the survey plan's).

    The camera x axis of a zero-roll camera is horizontal, which fixes the heading at every
    pitch, nadir included (where the image top points along the heading).
    """
    R = np.asarray(R_map_cam, dtype=np.float64).reshape(-1, 3, 3)
    x, z = R[:, :, 0], R[:, :, 2]
    heading = np.arctan2(x[:, 0], -x[:, 1])  # x = (sin h, -cos h, 0), h CCW from east
    pitch_down = np.arctan2(-z[:, 2], np.hypot(z[:, 0], z[:, 1]))
    return wrap_deg(90.0 - np.degrees(heading)), -np.degrees(pitch_down)
