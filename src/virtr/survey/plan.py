"""UAV flight plans of the survey: where each photo is taken and where the camera looks.

Three kinds of pass, flown in this order (the photo order and file names follow it):

1. ``nadir``: a lawnmower (boustrophedon) grid over the world extent at a fixed height above
   the ground, camera straight down, image top pointing along the flight direction; lanes run
   along the longer side of the extent, spaced for the configured side overlap.
2. ``forward``: one pass along the default route per configured height, camera pitched down
   and looking along the (smoothed) route direction.
3. ``oblique``: a counter-clockwise circle around the extent centre, camera pitched down and
   looking towards the centre.

Heights are above the bare ground under each photo (``ground_z``), i.e. terrain following;
given the top surface (``surface_z``), a photo that would be closer than the configured
clearance to a roof or tree is taken higher instead.
Camera poses are ``T_map_cam`` in the OpenCV/COLMAP camera convention of
:mod:`virtr.sensors.camera` (x right, y down, z forward).

Example:
    >>> import numpy as np
    >>> from virtr.survey.config import SurveyConfig
    >>> route = np.array([[-20.0, 0.0], [20.0, 0.0]])
    >>> plan = plan_survey(SurveyConfig(density=0.1), np.array([-30.0, -20, 30, 20]), route)
    >>> plan.counts()
    {'nadir': 65, 'forward': 18, 'oblique': 15}
    >>> bool(np.allclose(plan.T_map_cam[0][:3, 2], [0, 0, -1]))  # nadir looks down
    True
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from virtr.core.errors import InputError
from virtr.sensors.camera import PinholeCamera
from virtr.survey.config import SurveyConfig

PASS_TYPES = ("nadir", "forward", "oblique")
"""The kinds of pass, in flight order."""

GroundZ = Callable[[np.ndarray], np.ndarray] | float
"""Ground height under (N, 2) map xy points, metres: a function returning (N,) or a constant."""


@dataclass(frozen=True)
class SurveyPlan:
    """The photos of one survey, in flight order.

    Attributes:
        camera: intrinsics shared by all photos.
        T_map_cam: (N, 4, 4) float64 camera poses (OpenCV/COLMAP camera frame, map = site ENU).
        stamps_s: (N,) float64 seconds since the first photo, increasing.
        pass_types: (N,) pass kind of each photo, one of :data:`PASS_TYPES`.
        height_agl_m: (N,) float64 camera height above the ground under it, metres.
        figures: JSON-ready facts of the plan (lane spacing, overlaps, lengths).
    """

    camera: PinholeCamera
    T_map_cam: np.ndarray
    stamps_s: np.ndarray
    pass_types: tuple[str, ...]
    height_agl_m: np.ndarray
    figures: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.T_map_cam)

    def counts(self) -> dict[str, int]:
        """Number of photos per pass kind (all kinds listed, zero included)."""
        return {p: sum(1 for t in self.pass_types if t == p) for p in PASS_TYPES}

    def image_names(self) -> list[str]:
        """File names in flight order: ``img_00000.jpg``, ``img_00001.jpg``, ..."""
        return [f"img_{i:05d}.jpg" for i in range(len(self))]


def camera_rotation(yaw_rad: np.ndarray, pitch_down_rad: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations ``R_map_cam`` of a level-roll camera.

    Args:
        yaw_rad: (N,) heading the camera faces, counter-clockwise from map +x (east), rad.
        pitch_down_rad: (N,) angle of the optical axis below the horizontal, rad
            (0 = horizontal, pi / 2 = nadir, where the image top points along the heading).

    Returns:
        Columns are the camera x (right), y (down), z (forward) axes in the map frame.
    """
    yaw = np.atleast_1d(np.asarray(yaw_rad, dtype=np.float64))
    pitch = np.broadcast_to(np.asarray(pitch_down_rad, dtype=np.float64), yaw.shape)
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    z = np.stack([cp * cy, cp * sy, -sp], axis=-1)
    x = np.stack([sy, -cy, np.zeros_like(yaw)], axis=-1)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1)


def _poses(xyz: np.ndarray, yaw_rad: np.ndarray, pitch_down_rad: np.ndarray) -> np.ndarray:
    """(N, 4, 4) ``T_map_cam`` from (N, 3) optical centres and (N,) yaw and pitch-down."""
    T = np.tile(np.eye(4), (len(xyz), 1, 1))
    T[:, :3, :3] = camera_rotation(yaw_rad, pitch_down_rad)
    T[:, :3, 3] = xyz
    return T


def _ground(ground_z: GroundZ, xy: np.ndarray) -> np.ndarray:
    if callable(ground_z):
        z = np.asarray(ground_z(xy), dtype=np.float64).reshape(-1)
    else:
        z = np.full(len(xy), float(ground_z))
    if z.shape != (len(xy),) or not np.all(np.isfinite(z)):
        raise InputError("ground_z must give finite (N,) heights for (N, 2) xy points")
    return z


def _obstacle_top(
    surface_z: Callable[[np.ndarray], np.ndarray], xy: np.ndarray, cfg: SurveyConfig
) -> np.ndarray:
    """(N,) highest top surface at and around (N, 2) xy (centre + 8 points on a circle)."""
    ang = np.arange(8) * (math.pi / 4)
    offs = np.vstack(
        [[0.0, 0.0], cfg.obstacle_radius_m * np.column_stack([np.cos(ang), np.sin(ang)])]
    )
    pts = (xy[:, None, :] + offs[None]).reshape(-1, 2)
    return _ground(surface_z, pts).reshape(len(xy), len(offs)).max(axis=1)


def _samples(length_m: float, spacing_m: float) -> np.ndarray:
    """Arc lengths 0, p, 2p, ... <= length, centred so both ends keep equal margins."""
    n = int(math.floor(length_m / spacing_m + 1e-9)) + 1
    s = np.arange(n) * spacing_m
    return s + (length_m - s[-1]) / 2.0


def _nadir(cfg: SurveyConfig, cam: PinholeCamera, extent: np.ndarray) -> tuple[np.ndarray, ...]:
    x0, y0, x1, y1 = extent + np.array([-1, -1, 1, 1]) * cfg.nadir_margin_m
    if not (x1 > x0 and y1 > y0):
        raise InputError(f"nadir grid extent {extent.tolist()} is empty after the margin")
    along_x = (x1 - x0) >= (y1 - y0)
    (a0, a1), (b0, b1) = ((y0, y1), (x0, x1)) if along_x else ((x0, x1), (y0, y1))
    footprint_across = 2.0 * cfg.nadir_altitude_m * cam.width_px / (2.0 * cam.fx)
    lane_spacing = max(footprint_across * (1.0 - cfg.nadir_sidelap), 1e-3)
    n_lanes = max(1, int(math.ceil((a1 - a0) / lane_spacing - 1e-9)) + 1)
    lanes = np.linspace(a0, a1, n_lanes) if n_lanes > 1 else np.array([(a0 + a1) / 2])
    s = _samples(b1 - b0, cfg.photo_spacing_m) + b0
    pts, yaws = [], []
    for k, a in enumerate(lanes):
        forward = k % 2 == 0
        b = s if forward else s[::-1]
        xy = np.column_stack([b, np.full_like(b, a)] if along_x else [np.full_like(b, a), b])
        heading = (
            (0.0 if forward else math.pi) if along_x else (math.pi / 2) * (1 if forward else -1)
        )
        pts.append(xy)
        yaws.append(np.full(len(b), heading))
    actual = float(lanes[1] - lanes[0]) if n_lanes > 1 else 0.0
    return np.concatenate(pts), np.concatenate(yaws), np.array([n_lanes, actual])


def _route_samples(route_xy: np.ndarray, spacing: float, window: float) -> tuple[np.ndarray, ...]:
    seg = np.linalg.norm(np.diff(route_xy, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-9])
    route_xy = route_xy[keep]
    if len(route_xy) < 2:
        raise InputError("the default route needs at least two distinct points for forward passes")
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(route_xy, axis=0), axis=1))])
    s = _samples(arc[-1], spacing)

    def at(si: np.ndarray) -> np.ndarray:
        si = np.clip(si, 0.0, arc[-1])
        return np.column_stack(
            [np.interp(si, arc, route_xy[:, 0]), np.interp(si, arc, route_xy[:, 1])]
        )

    d = at(s + window / 2.0) - at(s - window / 2.0)
    return at(s), np.arctan2(d[:, 1], d[:, 0]), np.array([arc[-1]])


def plan_survey(
    config: SurveyConfig,
    extent_xy_m: np.ndarray,
    route_xy_m: np.ndarray | None = None,
    ground_z: GroundZ = 0.0,
    surface_z: Callable[[np.ndarray], np.ndarray] | None = None,
) -> SurveyPlan:
    """Plan the photos of a survey over a site.

    Args:
        config: passes, heights, spacing, camera.
        extent_xy_m: (4,) xmin, ymin, xmax, ymax of the area to cover, map frame, metres.
        route_xy_m: (K, 2) route waypoints for the forward passes (needed when
            ``config.forward`` and ``config.forward_altitudes_m`` are set).
        ground_z: ground height under a map xy, metres; a function of (N, 2) -> (N,) (e.g.
            ``world.heightfield.sample``) or a constant.
        surface_z: top-surface height (buildings, trees) under (N, 2) xy, metres, or None;
            when given, a photo is raised to keep ``config.obstacle_clearance_m`` above the
            highest surface within ``config.obstacle_radius_m`` (the UAV climbs over roofs).

    Raises:
        InputError: empty extent, missing or degenerate route, bad ground heights.
    """
    e = np.asarray(extent_xy_m, dtype=np.float64).reshape(-1)
    if e.shape != (4,) or not np.all(np.isfinite(e)) or not (e[2] > e[0] and e[3] > e[1]):
        raise InputError(f"extent_xy_m must be finite (xmin, ymin, xmax, ymax), got {e.tolist()}")
    cam = PinholeCamera.from_fov(config.hfov_deg, int(config.width_px), int(config.height_px))
    xyz, yaw, kinds, pitch_list, agl, nominal = [], [], [], [], [], []
    fig: dict[str, Any] = {"photo_spacing_m": config.photo_spacing_m}

    def add(xy: np.ndarray, yw: np.ndarray, kind: str, height: float, pitch_deg: float) -> None:
        g = _ground(ground_z, xy)
        z = g + height
        if surface_z is not None:
            z = np.maximum(z, _obstacle_top(surface_z, xy, config) + config.obstacle_clearance_m)
        xyz.append(np.column_stack([xy, z]))
        yaw.append(yw)
        kinds.extend([kind] * len(xy))
        pitch_list.append(np.full(len(xy), math.radians(pitch_deg)))
        agl.append(z - g)
        nominal.append(np.full(len(xy), height))

    if config.nadir:
        xy, yw, info = _nadir(config, cam, e)
        add(xy, yw, "nadir", config.nadir_altitude_m, 90.0)
        along = 2.0 * config.nadir_altitude_m * cam.height_px / (2.0 * cam.fy)
        fig.update(
            nadir_lanes=int(info[0]),
            nadir_lane_spacing_m=float(info[1]),
            nadir_footprint_m=[2.0 * config.nadir_altitude_m * cam.width_px / (2 * cam.fx), along],
            nadir_forward_overlap=max(0.0, 1.0 - config.photo_spacing_m / along),
            nadir_gsd_m=config.nadir_altitude_m / cam.fx,
        )
    if config.forward and config.forward_altitudes_m:
        if route_xy_m is None:
            raise InputError("forward passes need a route (route_xy_m); or set forward=False")
        route = np.asarray(route_xy_m, dtype=np.float64)
        if route.ndim != 2 or route.shape[1] != 2 or not np.all(np.isfinite(route)):
            raise InputError(f"route_xy_m must be finite (K, 2), got shape {route.shape}")
        xy, yw, info = _route_samples(
            route, config.photo_spacing_m, config.forward_heading_window_m
        )
        for h in config.forward_altitudes_m:
            add(xy, yw, "forward", float(h), config.forward_pitch_deg)
        fig["route_length_m"] = float(info[0])
    if config.oblique:
        centre = np.array([(e[0] + e[2]) / 2.0, (e[1] + e[3]) / 2.0])
        r = config.oblique_radius_m or 0.3 * min(e[2] - e[0], e[3] - e[1])
        n = max(4, int(round(2.0 * math.pi * r / config.photo_spacing_m)))
        phi = 2.0 * math.pi * np.arange(n) / n
        xy = centre + r * np.column_stack([np.cos(phi), np.sin(phi)])
        add(xy, phi + math.pi, "oblique", config.oblique_altitude_m, config.oblique_pitch_deg)
        fig["oblique_radius_m"] = float(r)

    P = np.concatenate(xyz)
    T = _poses(P, np.concatenate(yaw), np.concatenate(pitch_list))
    # Time flies with the UAV: one photo interval between photos of a pass, the straight
    # transit distance (at least one interval) between passes and lanes.
    step = np.linalg.norm(np.diff(P, axis=0), axis=1)
    step = np.concatenate([[0.0], np.maximum(step, config.photo_spacing_m)])
    stamps = np.cumsum(step) / config.speed_mps
    raised = np.concatenate(agl) > np.concatenate(nominal) + 1e-9
    fig.update(
        flight_length_m=float(step.sum()),
        flight_time_s=float(stamps[-1]),
        photos_raised_over_obstacles=int(raised.sum()),
    )
    return SurveyPlan(cam, T, stamps, tuple(kinds), np.concatenate(agl), fig)
