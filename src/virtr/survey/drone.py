"""The survey as a real drone flies it: true attitude, GNSS and barometer readings, XMP tags.

:func:`fly_plan` takes the planned photos (:class:`~virtr.survey.plan.SurveyPlan`, the truth
of where the drone was) and a :class:`~virtr.survey.realism.CameraRealism`, and returns

- the true camera poses: the planned positions with the planned attitude disturbed by
  ``attitude_jitter_deg`` (DJI roll / pitch / yaw, :mod:`virtr.survey.attitude`);
- the true camera (:meth:`CameraRealism.true_camera`) beside the nominal one of the EXIF;
- what the drone reports: GNSS position and barometric altitudes (:mod:`virtr.survey.gnss`),
  gimbal angles (the true ones + reading noise + one compass yaw bias per flight) and the
  aircraft's flight angles (heading of travel, a forward tilt of 1.5 deg per m/s of speed);
- each photo's velocity (for motion blur): the flight speed along the pass.

Example:
    >>> import numpy as np
    >>> from virtr.survey.config import SurveyConfig
    >>> from virtr.survey.plan import plan_survey
    >>> from virtr.survey.realism import CameraRealism
    >>> plan = plan_survey(SurveyConfig(density=0.1, forward=False, oblique=False),
    ...                    np.array([-20.0, -10, 20, 10]))
    >>> f = fly_plan(plan, CameraRealism(seed=2), speed_mps=1.25, takeoff_z_m=0.0)
    >>> len(f.xmp) == len(plan), round(f.xmp[0]["GimbalPitchDegree"])
    (True, -90)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from virtr.sensors.camera import OpenCVCamera, PinholeCamera
from virtr.survey.attitude import dji_from_level_rotation, rotation_from_dji, wrap_deg
from virtr.survey.gnss import GnssReadings, simulate_gnss
from virtr.survey.plan import SurveyPlan
from virtr.survey.realism import CameraRealism

ATTITUDE_STREAM, REPORT_STREAM, PHOTO_STREAM = 201, 202, 203
"""Sub-streams of the realism seed: attitude jitter, reported angles, per-photo effects."""

TILT_DEG_PER_MPS = 1.5
"""Forward tilt of the aircraft per m/s of ground speed, degrees (FlightPitchDegree)."""


@dataclass(frozen=True)
class DroneFlight:
    """True and reported facts of every photo of a survey, in flight order.

    Attributes:
        T_map_cam: (N, 4, 4) true camera poses (OpenCV camera frame, map = site ENU).
        angles_deg: (N, 3) true DJI gimbal (yaw, pitch, roll) of each photo, degrees.
        camera: the true camera.
        nominal: the nominal pinhole written to the EXIF.
        gnss: GNSS and barometer readings.
        xmp: per photo, the DJI XMP tag values (:data:`virtr.survey.xmp.DJI_TAGS`).
        velocity_mps: (N, 3) velocity at each photo, map frame, m/s.
    """

    T_map_cam: np.ndarray
    angles_deg: np.ndarray
    camera: PinholeCamera | OpenCVCamera
    nominal: PinholeCamera
    gnss: GnssReadings
    xmp: list[dict[str, float]]
    velocity_mps: np.ndarray


def _velocities(plan: SurveyPlan, speed_mps: float) -> np.ndarray:
    """(N, 3) speed along the pass: towards the next photo of the same pass (or from the
    previous one at a pass end), zero for an isolated photo."""
    P = plan.T_map_cam[:, :3, 3]
    n = len(P)
    v = np.zeros((n, 3))
    limit = 3.0 * plan.figures.get("photo_spacing_m", np.inf)
    for i in range(n):
        for j, k in ((i, i + 1), (i - 1, i)):
            if j >= 0 and k < n and plan.pass_types[j] == plan.pass_types[k]:
                d = P[k] - P[j]
                dist = float(np.linalg.norm(d))
                if 1e-9 < dist <= limit:
                    v[i] = speed_mps * d / dist
                    break
    return v


def fly_plan(
    plan: SurveyPlan, realism: CameraRealism, speed_mps: float, takeoff_z_m: float
) -> DroneFlight:
    """True poses and the drone's readings of a planned survey (see the module).

    Args:
        plan: the planned photos (positions are the truth).
        realism: error sizes and seed.
        speed_mps: ground speed, m/s (motion blur, forward tilt).
        takeoff_z_m: map height of the take-off point (RelativeAltitude zero), metres.
    """
    r = realism
    n = len(plan)
    yaw, pitch = dji_from_level_rotation(plan.T_map_cam[:, :3, :3])
    rng = np.random.default_rng([r.seed, ATTITUDE_STREAM])
    jit = rng.standard_normal((n, 3)) * np.asarray(r.attitude_jitter_deg)[[2, 1, 0]]
    angles = np.column_stack([wrap_deg(yaw + jit[:, 0]), pitch + jit[:, 1], jit[:, 2]])
    T = plan.T_map_cam.copy()
    if any(r.attitude_jitter_deg):  # else the plan's rotations exactly
        T[:, :3, :3] = rotation_from_dji(angles[:, 0], angles[:, 1], angles[:, 2])
    gnss = simulate_gnss(plan.stamps_s, T[:, :3, 3], takeoff_z_m, r)
    vel = _velocities(plan, speed_mps)
    rep = np.random.default_rng([r.seed, REPORT_STREAM])
    compass = r.compass_yaw_bias_deg * float(rep.standard_normal())
    noise = rep.standard_normal((n, 5)) * r.gimbal_report_noise_deg
    moving = np.linalg.norm(vel[:, :2], axis=1) > 1e-9
    heading = np.where(moving, 90.0 - np.degrees(np.arctan2(vel[:, 1], vel[:, 0])), yaw)
    tilt = -TILT_DEG_PER_MPS * np.linalg.norm(vel[:, :2], axis=1)
    xmp = [
        {
            "AbsoluteAltitude": float(gnss.xyz_m[i, 2]),
            "RelativeAltitude": float(gnss.relative_altitude_m[i]),
            "GimbalRollDegree": float(angles[i, 2] + noise[i, 0]),
            "GimbalYawDegree": float(wrap_deg(angles[i, 0] + compass + noise[i, 1])),
            "GimbalPitchDegree": float(angles[i, 1] + noise[i, 2]),
            "FlightRollDegree": float(angles[i, 2] + noise[i, 3]),
            "FlightYawDegree": float(wrap_deg(heading[i] + compass + noise[i, 4])),
            "FlightPitchDegree": float(tilt[i]),
        }
        for i in range(n)
    ]
    return DroneFlight(T, angles, r.true_camera(plan.camera), plan.camera, gnss, xmp, vel)
