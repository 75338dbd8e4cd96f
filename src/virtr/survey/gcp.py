"""Ground control targets in the twin survey: laid out, photographed, surveyed and marked.

A mapping crew lays out ground control targets (black-and-white checker squares of 0.5-1 m)
over open ground, surveys their centres with an RTK GNSS rover (about 2 cm horizontally, 3 cm
vertically), and an operator marks each one in a few photos: OpenDroneMap's ``gcp_list.txt``.
The twin does the same, so that georegistration by ground control (``virtr reconstruct --gcp``)
can be measured end to end:

1. :func:`place_targets`: ``count`` centres on open ground over the surveyed area, spread by
   farthest-point sampling (the first nearest the area's centre, the next ones in its corners);
   open means nothing stands (top surface above the bare ground) within ``clearance_m``;
2. :func:`target_part`: the targets as 2 x 2 checker squares 1 cm above the ground mesh (label
   MARKING), added to the mesh the survey renders. They are not added to the site's world: the
   crew picks them up after the flight, and they are flat paint to a LiDAR anyway;
3. :func:`mark_targets`: each centre projected through each photo's *true* camera (lens
   distortion included), kept where it falls ``border_px`` inside the image and the ray to it
   is unoccluded and it spans ``min_target_px`` or more, in the ``photos_per_target`` photos
   nearest to it, with an operator's click error (Gaussian, ``click_sigma_px`` per axis);
   then :func:`snap_marks` snaps each click to the checker's centre in the photo as written
   (blur, noise, vignetting and JPEG included), as GCP tools refine a click;
4. :func:`write_gcp_list`: the rover's coordinates (true centre + survey error) in WGS84 / UTM,
   one row per mark, in OpenDroneMap's format, next to the photos.

The truth (true and surveyed centres, marks per target) goes to ``SITE/truth/gcp_targets.json``,
which no estimator reads.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from virtr.core.errors import ConfigError, InputError
from virtr.core.geo import enu_to_geodetic
from virtr.core.labels import SemanticLabel
from virtr.io.atomic import atomic_open
from virtr.world.objects import Part

GCP_LIST_FILE = "gcp_list.txt"
"""Name of the survey's ground control file, written beside the photos in ``SITE/images``."""
TRUTH_FILE = "gcp_targets.json"
"""Name of the targets' truth under ``SITE/truth``."""
TARGET_RGB = ((20.0, 20.0, 20.0), (245.0, 245.0, 240.0))
"""Colours of the checker's dark and light quarters (RGB 0..255)."""
GCP_STREAM = 204
"""Random stream (with the realism seed) of the targets' survey and click errors."""
CANDIDATE_SPACING_M = 1.0
"""Spacing of the grid of candidate target centres, metres."""


@dataclass(frozen=True)
class GcpTargetConfig:
    """Ground control targets laid out for the survey (none by default)."""

    count: int = 0
    """Targets to lay out; 0: none (no ``gcp_list.txt``). Five or more make leave-one-out
    checkpoints meaningful (a 3-D similarity needs three)."""
    size_m: float = 0.8
    """Edge of the square checker target, metres."""
    horizontal_sigma_m: float = 0.02
    """Survey error of each target's easting and northing, metres (an RTK rover: ~2 cm)."""
    vertical_sigma_m: float = 0.03
    """Survey error of each target's height, metres."""
    click_sigma_px: float = 0.5
    """An operator's marking error per pixel axis, pixels."""
    photos_per_target: int = 6
    """Most photos a target is marked in (those nearest to it: where it is seen sharpest)."""
    min_target_px: float = 8.0
    """Least size of the target's image, pixels (its edge at the camera's focal length and
    range): a target seen smaller is not marked."""
    border_px: float = 20.0
    """Least distance of a mark from the image border, pixels."""
    clearance_m: float = 1.5
    """Radius around a target's centre within which nothing may stand, metres."""
    inset_fraction: float = 0.1
    """Share of the area's width and height kept free of targets along each edge."""
    snap: bool = True
    """Snap each click to the checker's centre in the photo as written (OpenCV's sub-pixel
    saddle point, as GCP tools refine a click); False: the click as made."""
    max_snap_px: float = 2.0
    """A click the snap would move further than this, pixels, stays as clicked."""

    def __post_init__(self) -> None:
        if int(self.count) != self.count or self.count < 0:
            raise ConfigError(f"GcpTargetConfig.count must be an integer >= 0, got {self.count}")
        for name in ("size_m", "click_sigma_px", "clearance_m", "min_target_px"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"GcpTargetConfig.{name} must be finite and > 0, got {v}")
        for name in ("horizontal_sigma_m", "vertical_sigma_m", "border_px", "max_snap_px"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"GcpTargetConfig.{name} must be finite and >= 0, got {v}")
        if self.photos_per_target < 1:
            raise ConfigError("GcpTargetConfig.photos_per_target must be >= 1")
        if not 0.0 <= self.inset_fraction < 0.5:
            raise ConfigError("GcpTargetConfig.inset_fraction must be in [0, 0.5)")


@dataclass(frozen=True)
class GcpMark:
    """One target marked in one photo.

    Attributes:
        target: index of the target.
        image: photo file name.
        px: (2,) marked pixel (x right, y down, origin at the image's top-left corner).
        size_px: the target's edge in that photo, pixels (at its range).
    """

    target: int
    image: str
    px: np.ndarray
    size_px: float = 0.0


def target_name(index: int) -> str:
    """The name a target gets in ``gcp_list.txt``: ``gcp00``, ``gcp01``, ..."""
    return f"gcp{index:02d}"


def place_targets(
    extent_xy_m: np.ndarray,
    open_ground: Any,
    config: GcpTargetConfig,
) -> np.ndarray:
    """(count, 2) xy of target centres on open ground, metres, spread over the extent.

    Args:
        extent_xy_m: (4,) ``x0, y0, x1, y1`` of the surveyed area, metres.
        open_ground: callable taking (P, 2) xy and returning (P,) bool: nothing stands within
            ``config.clearance_m`` of the point.
        config: the targets.

    Raises:
        InputError: fewer open spots than targets.
    """
    x0, y0, x1, y1 = np.asarray(extent_xy_m, dtype=np.float64)
    ix, iy = config.inset_fraction * (x1 - x0), config.inset_fraction * (y1 - y0)
    xs = np.arange(x0 + ix, x1 - ix + 1e-9, CANDIDATE_SPACING_M)
    ys = np.arange(y0 + iy, y1 - iy + 1e-9, CANDIDATE_SPACING_M)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    cand = np.column_stack([X.ravel(), Y.ravel()])
    cand = cand[np.asarray(open_ground(cand), dtype=bool)] if len(cand) else cand
    if len(cand) < config.count:
        raise InputError(
            f"only {len(cand)} open spots for {config.count} ground control targets (nothing "
            f"standing within {config.clearance_m} m); lay out fewer targets"
        )
    if config.count == 0:
        return np.zeros((0, 2))
    centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
    chosen = [int(np.argmin(np.linalg.norm(cand - centre, axis=1)))]
    dist = np.linalg.norm(cand - cand[chosen[0]], axis=1)
    for _ in range(config.count - 1):
        k = int(np.argmax(dist))
        chosen.append(k)
        dist = np.minimum(dist, np.linalg.norm(cand - cand[k], axis=1))
    return cand[chosen]


def open_ground_test(ground_z: Any, surface_z: Any, clearance_m: float, tolerance_m: float = 0.05):
    """A callable for :func:`place_targets`: True where the top surface lies within
    ``tolerance_m`` of the bare ground at the point and at 8 points ``clearance_m`` around it.

    Args:
        ground_z, surface_z: callables (P, 2) xy -> (P,) bare-ground and top-surface heights.
    """
    ring = np.array(
        [[0.0, 0.0]]
        + [[math.cos(a), math.sin(a)] for a in np.linspace(0, 2 * math.pi, 8, endpoint=False)]
    )

    def is_open(xy_m: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
        pts = (xy[:, None, :] + clearance_m * ring[None]).reshape(-1, 2)
        tall = np.asarray(surface_z(pts)) - np.asarray(ground_z(pts)) > tolerance_m
        return ~tall.reshape(len(xy), len(ring)).any(axis=1)

    return is_open


def surface_z_m(caster: Any, xy_m: np.ndarray, above_m: float = 1000.0) -> np.ndarray:
    """(P,) height of the topmost mesh surface over each of (P, 2) xy (map frame, metres),
    cast down from ``above_m`` with a :class:`~virtr.sensors.raycast.MeshRaycaster`; NaN
    where nothing lies below."""
    xy = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
    down = np.tile([0.0, 0.0, -1.0], (len(xy), 1))
    t = caster.cast(np.column_stack([xy, np.full(len(xy), above_m)]), down).t_hit_m
    return np.where(np.isfinite(t), above_m - t, np.nan)


def line_of_sight(caster: Any, tol_m: float = 0.05) -> Any:
    """A ``visible_m`` callable for :func:`mark_targets`: (K, 3) origins, (K, 3) targets ->
    (K,) bool, nothing of the caster's mesh between them but within ``tol_m`` of the
    target."""

    def visible_m(origins_m: np.ndarray, targets_m: np.ndarray) -> np.ndarray:
        d = np.asarray(targets_m, dtype=np.float64) - np.asarray(origins_m, dtype=np.float64)
        dist = np.linalg.norm(d, axis=1)
        return caster.cast(origins_m, d / dist[:, None]).t_hit_m >= dist - tol_m

    return visible_m


def target_part(centres_m: np.ndarray, size_m: float) -> Part:
    """The targets as flat 2 x 2 checker squares (8 triangles each, label MARKING).

    Args:
        centres_m: (T, 3) target centres on the surface they lie on (the checker is drawn 1 cm
            above them, level), map frame, metres.
        size_m: edge of each square, metres.
    """
    h = size_m / 2
    quads = [((-h, -h), (0, 0)), ((0, -h), (h, 0)), ((0, 0), (h, h)), ((-h, 0), (0, h))]
    verts, faces, cols = [], [], []
    for c in np.asarray(centres_m, dtype=np.float64).reshape(-1, 3):
        for q, ((ax, ay), (bx, by)) in enumerate(quads):
            base = len(verts)
            for x, y in ((ax, ay), (bx, ay), (bx, by), (ax, by)):
                verts.append((c[0] + x, c[1] + y, c[2] + 0.01))
                cols.append(TARGET_RGB[q % 2])
            faces += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    labels = np.full(len(faces), SemanticLabel.MARKING, dtype=np.uint8)
    return Part(np.array(verts).reshape(-1, 3), np.array(faces, dtype=np.int64).reshape(-1, 3),
                np.array(cols).reshape(-1, 3), labels)  # fmt: skip


def mark_targets(
    centres_m: np.ndarray,
    camera: Any,
    T_map_cam: np.ndarray,
    names: list[str],
    visible_m: Any,
    config: GcpTargetConfig,
    rng: np.random.Generator,
) -> list[GcpMark]:
    """The operator's marks of each target, in its best photos (see the module docstring).

    Args:
        centres_m: (T, 3) target centres (on the checker), map frame, metres.
        camera: the true camera (``project``, ``fx``, ``width_px``, ``height_px``).
        T_map_cam: (N, 4, 4) true camera poses (OpenCV camera frame to map).
        names: (N,) photo file names.
        visible_m: callable (origins (K, 3), targets (K, 3)) -> (K,) bool: nothing on the
            segment hides the target (e.g. :func:`line_of_sight`).
        config: the targets.
        rng: the click error's generator.

    Returns:
        The marks, target by target.
    """
    X = np.asarray(centres_m, dtype=np.float64).reshape(-1, 3)
    T = np.asarray(T_map_cam, dtype=np.float64)
    W, H = camera.width_px, camera.height_px
    b = config.border_px
    marks: list[GcpMark] = []
    for t, x in enumerate(X):
        p_cam = np.einsum("nji,nj->ni", T[:, :3, :3], x - T[:, :3, 3])  # R^T (x - c)
        uv = camera.project(p_cam)
        with np.errstate(invalid="ignore"):
            inside = (uv[:, 0] >= b) & (uv[:, 0] <= W - b) & (uv[:, 1] >= b) & (uv[:, 1] <= H - b)
        range_m = np.linalg.norm(T[:, :3, 3] - x, axis=1)
        idx = np.flatnonzero(inside & (config.size_m * camera.fx / range_m >= config.min_target_px))
        if len(idx):
            idx = idx[np.asarray(visible_m(T[idx, :3, 3], np.tile(x, (len(idx), 1))), dtype=bool)]
        for i in idx[np.argsort(range_m[idx], kind="stable")][: config.photos_per_target]:
            px = uv[i] + rng.normal(0.0, config.click_sigma_px, 2)
            size_px = float(config.size_m * camera.fx / range_m[i])
            marks.append(GcpMark(t, names[i], np.clip(px, 0.0, [W - 1e-3, H - 1e-3]), size_px))
    return marks


def snap_marks(gray: np.ndarray, marks: list[GcpMark], max_shift_px: float) -> list[GcpMark]:
    """The clicks in one photo snapped to their checkers' centres.

    The centre of a 2 x 2 checker is a saddle point of the image; OpenCV's ``cornerSubPix``
    finds it to a fraction of a pixel in a window of about a quarter of the target's image
    (2-8 px half-width). A click it would move further than ``max_shift_px`` (the target
    blurred, hidden or too small) stays as clicked.

    Args:
        gray: (H, W) uint8 grey photo, as written.
        marks: the clicks in it (pixel centres at ``i + 0.5``).
        max_shift_px: largest move accepted, pixels.
    """
    import cv2

    out = []
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 0.01)
    for m in marks:
        half = int(np.clip(round(m.size_px / 4.0), 2, 8))
        c = (np.asarray(m.px, dtype=np.float32) - 0.5).reshape(1, 1, 2)  # OpenCV: centres at i
        try:
            cv2.cornerSubPix(gray, c, (half, half), (-1, -1), crit)
        except cv2.error:  # a window reaching past the image border
            out.append(m)
            continue
        px = c.reshape(2).astype(np.float64) + 0.5
        ok = np.isfinite(px).all() and np.linalg.norm(px - m.px) <= max_shift_px
        out.append(GcpMark(m.target, m.image, px if ok else m.px, m.size_px))
    return out


def utm_crs(lat_deg: float, lon_deg: float) -> str:
    """``EPSG:326NN`` (north) or ``EPSG:327NN`` (south): the WGS84 UTM zone of a point."""
    zone = int((lon_deg + 180.0) // 6.0) % 60 + 1
    return f"EPSG:{(32600 if lat_deg >= 0 else 32700) + zone}"


def write_gcp_list(
    path: str | os.PathLike[str],
    surveyed_enu_m: np.ndarray,
    marks: list[GcpMark],
    origin: Any,
) -> str:
    """Write the OpenDroneMap ``gcp_list.txt`` of surveyed centres and their marks (atomic).

    Args:
        surveyed_enu_m: (T, 3) the rover's coordinates of the targets, site ENU, metres.
        marks: the operator's marks.
        origin: the site's geo origin (``lat_deg``, ``lon_deg``, ``alt_m``).

    Returns:
        The projection written on the first line.
    """
    from pyproj import CRS, Transformer

    llh = enu_to_geodetic(surveyed_enu_m, origin.lat_deg, origin.lon_deg, origin.alt_m)
    crs = utm_crs(float(llh[:, 0].mean()), float(llh[:, 1].mean()))
    tr = Transformer.from_crs(CRS.from_epsg(4979), CRS.from_user_input(crs), always_xy=True)
    e, n, h = tr.transform(llh[:, 1], llh[:, 0], llh[:, 2])
    lines = [crs]
    for m in marks:
        k = m.target
        lines.append(
            f"{e[k]:.3f} {n[k]:.3f} {h[k]:.3f} {m.px[0]:.2f} {m.px[1]:.2f} {m.image} "
            f"{target_name(k)}"
        )
    with atomic_open(Path(path)) as f:
        f.write("\n".join(lines) + "\n")
    return crs


def truth_record(
    true_m: np.ndarray, surveyed_m: np.ndarray, marks: list[GcpMark], config: GcpTargetConfig
) -> dict[str, Any]:
    """JSON-ready truth of the targets (``SITE/truth/gcp_targets.json``)."""
    from virtr.core.config import config_to_dict

    per = np.bincount([m.target for m in marks], minlength=len(true_m))
    return {
        "format": "virtr.gcp_targets/1",
        "frame": "site map frame (ENU at site.json's geo origin), metres",
        "targets": [
            {
                "name": target_name(k),
                "true_m": np.round(t, 4).tolist(),
                "surveyed_m": np.round(s, 4).tolist(),
                "marks": int(per[k]),
            }
            for k, (t, s) in enumerate(zip(true_m, surveyed_m, strict=True))
        ],
        "config": config_to_dict(config),
    }
