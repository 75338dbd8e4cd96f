"""``virtr survey``: fly the planned survey over a site's ground-truth world and save the photos.

Recipe of :func:`run_survey`:

1. load the site's ground-truth world (``SITE/truth``) unless one is given;
2. plan the flight (:func:`virtr.survey.plan.plan_survey`) over the world extent, along its
   default route, terrain following its bare-ground heightfield and climbing over roofs and
   trees of its top surface;
3. render each photo from the mesh (:class:`virtr.survey.render.SurveyRenderer`) and write it
   as ``img_NNNNN.jpg`` (flight order) with EXIF GPS from the site's geo origin, focal length,
   size, DateTimeOriginal and Make / Model, into a temporary folder;
4. write ``survey_summary.json`` next to the photos and the true camera poses to
   ``SITE/truth/survey_cameras.json`` (truth: never read by the estimator);
5. swap the temporary folder in as ``SITE/images`` (a re-run replaces the whole set).
"""

from __future__ import annotations

import datetime as dt
import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from virtr.core.config import config_to_dict
from virtr.core.errors import ConfigError, DataError, InputError
from virtr.core.geo import enu_to_geodetic
from virtr.io.atomic import atomic_dir, write_json
from virtr.io.exif import write_jpeg
from virtr.sensors.camera import PinholeCamera
from virtr.survey.config import SurveyConfig
from virtr.survey.plan import SurveyPlan, plan_survey
from virtr.survey.render import SurveyRenderer
from virtr.world.model import World

GENERATOR = "virtr survey"
"""``generator`` written to ``images/survey_summary.json``; marks a folder virtr may replace."""

SUMMARY_FILE = "survey_summary.json"
"""Figures and config of the survey, kept beside the photos (a name the CLI's summary.json
cannot clobber)."""

CAMERAS_FILE = "survey_cameras.json"
"""Name of the true-camera file under ``SITE/truth``."""

CAMERA_CONVENTION = (
    "T_map_cam maps camera-frame points (OpenCV/COLMAP: x right, y down, z forward, metres) "
    "to the map frame (site ENU, metres); pixel centres at (i + 0.5, j + 0.5) (COLMAP)"
)


@dataclass(frozen=True)
class SurveyResult:
    """What :func:`run_survey` wrote.

    Attributes:
        images_dir: the ``SITE/images`` folder of JPEGs.
        cameras_path: ``SITE/truth/survey_cameras.json`` with the true poses.
        figures: JSON-ready figures (photos per pass, ms per photo, plan facts), also saved
            in ``images/survey_summary.json``.
    """

    images_dir: Path
    cameras_path: Path
    figures: dict[str, Any]

    @property
    def num_photos(self) -> int:
        """Number of photos written."""
        return int(self.figures["num_photos"])


def _no_progress(done: int, total: int) -> None:
    """Default progress side channel: does nothing."""


def load_site_world(site: str | os.PathLike[str]) -> World:
    """The ground-truth world of a site (``SITE/truth``), via :mod:`virtr.world.store`.

    Raises:
        DataError: the site or its world is missing.
    """
    site = Path(site)
    if not site.is_dir():
        raise DataError(f"site folder {site} does not exist; create it with `virtr world`")
    truth = site / "truth"
    if not truth.is_dir() or not any(truth.iterdir()):
        raise DataError(
            f"site {site} has no ground-truth world ({truth} is missing or empty); build one "
            f"first, e.g. `virtr world --site {site} --preset parking`"
        )
    try:
        from virtr.world.store import load_world
    except ImportError as e:  # pragma: no cover - until the store exists
        raise DataError(f"cannot load the world of {site}: virtr.world.store unavailable") from e
    return load_world(site)


def _check_replaceable(images: Path) -> None:
    if not images.exists() or not any(images.iterdir()):
        return
    summary = images / SUMMARY_FILE
    try:
        ours = json.loads(summary.read_text()).get("generator") == GENERATOR
    except (OSError, ValueError, AttributeError):
        ours = False
    if not ours:
        raise InputError(
            f"{images} holds files not written by `{GENERATOR}` (no {SUMMARY_FILE} from it); "
            "move them elsewhere (e.g. real photos belong in another site) and re-run"
        )


def _times(config: SurveyConfig, stamps_s: np.ndarray) -> list[dt.datetime]:
    try:
        t0 = dt.datetime.fromisoformat(config.start_time_utc)
    except ValueError as e:
        raise ConfigError(
            f"start_time_utc {config.start_time_utc!r} is not ISO 8601, e.g. 2024-06-01T14:00:00"
        ) from e
    return [t0 + dt.timedelta(seconds=float(s)) for s in stamps_s]


def run_survey(
    site: str | os.PathLike[str],
    config: SurveyConfig | None = None,
    world: World | None = None,
    progress: Callable[[int, int], None] = _no_progress,
) -> SurveyResult:
    """Render the survey photos of a site into ``SITE/images`` (replacing any earlier set).

    Args:
        site: the site folder.
        config: flight plan, camera and rendering; defaults to :class:`SurveyConfig()`.
        world: the ground-truth world; ``None`` loads ``SITE/truth``.
        progress: called as ``progress(done, total)`` after each photo.

    Raises:
        ConfigError: invalid config.
        DataError: the site has no world.
        InputError: empty mesh, degenerate route or extent, or ``SITE/images`` holds photos
            that virtr did not write.
    """
    config = config or SurveyConfig()
    if not isinstance(config, SurveyConfig):
        raise ConfigError(f"config must be a SurveyConfig, got {type(config).__name__}")
    site = Path(site)
    world = world if world is not None else load_site_world(site)
    renderer = SurveyRenderer(world.mesh, config.render)
    route = world.default_route_xy_m if config.forward else None
    hf = world.heightfield
    plan = plan_survey(
        config, world.extent_xy_m, route, hf.sample, lambda xy: hf.sample(xy, "surface")
    )
    images = site / "images"
    _check_replaceable(images)

    o = world.geo_origin
    llh = enu_to_geodetic(plan.T_map_cam[:, :3, 3], o.lat_deg, o.lon_deg, o.alt_m)
    times = _times(config, plan.stamps_s)
    names = plan.image_names()
    cam = plan.camera
    t_render = t_write = 0.0
    t_start = time.perf_counter()
    with atomic_dir(images) as tmp:
        for i, name in enumerate(names):
            t0 = time.perf_counter()
            rgb = renderer.render(cam, plan.T_map_cam[i])
            t1 = time.perf_counter()
            write_jpeg(
                tmp / name,
                rgb,
                gps=(float(llh[i, 0]), float(llh[i, 1]), float(llh[i, 2])),
                focal_px=cam.fx,
                datetime_original=times[i].strftime("%Y:%m:%d %H:%M:%S"),
                subsec_ms=times[i].microsecond // 1000,
                make=config.camera_make,
                model=config.camera_model,
                quality=config.render.jpeg_quality,
            )
            t_render += t1 - t0
            t_write += time.perf_counter() - t1
            progress(i + 1, len(names))
        n = len(names)
        figures: dict[str, Any] = {
            "num_photos": n,
            "photos_per_pass": plan.counts(),
            "ms_per_photo": 1000.0 * (t_render + t_write) / n,
            "ms_per_photo_render": 1000.0 * t_render / n,
            "ms_per_photo_write": 1000.0 * t_write / n,
            "total_s": time.perf_counter() - t_start,
            "image_size_px": [cam.width_px, cam.height_px],
            "hfov_deg": cam.hfov_deg,
            "density": config.density,
            "world": {"name": world.name, "seed": world.seed},
            "plan": plan.figures,
        }
        write_json(
            tmp / SUMMARY_FILE,
            {"generator": GENERATOR, "figures": figures, "config": config_to_dict(config)},
        )
        cameras_path = write_cameras(site / "truth" / CAMERAS_FILE, plan, names, times, llh, o)
    return SurveyResult(images, cameras_path, figures)


def write_cameras(
    path: Path,
    plan: SurveyPlan,
    names: list[str],
    times: list[dt.datetime],
    llh: np.ndarray,
    geo_origin: Any,
) -> Path:
    """Write the true camera of every photo as JSON (see :data:`CAMERA_CONVENTION`)."""
    intr = plan.camera.to_dict()
    rows = [
        {
            "name": name,
            "pass": plan.pass_types[i],
            "stamp_s": float(plan.stamps_s[i]),
            "time_utc": times[i].isoformat(timespec="milliseconds"),
            "T_map_cam": plan.T_map_cam[i],
            "intrinsics": intr,
            "height_agl_m": float(plan.height_agl_m[i]),
            "lat_deg": float(llh[i, 0]),
            "lon_deg": float(llh[i, 1]),
            "alt_m": float(llh[i, 2]),
        }
        for i, name in enumerate(names)
    ]
    origin = {
        "lat_deg": geo_origin.lat_deg,
        "lon_deg": geo_origin.lon_deg,
        "alt_m": geo_origin.alt_m,
    }
    return write_json(
        path,
        {"convention": CAMERA_CONVENTION, "geo_origin": origin, "camera": intr, "images": rows},
    )


def read_cameras(path: str | os.PathLike[str]) -> tuple[list[str], np.ndarray, PinholeCamera]:
    """Read a ``survey_cameras.json``: image names, (N, 4, 4) ``T_map_cam`` and the camera.

    Raises:
        DataError: missing or malformed file.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text())
        names = [r["name"] for r in data["images"]]
        T = np.array([r["T_map_cam"] for r in data["images"]], dtype=np.float64).reshape(-1, 4, 4)
        return names, T, PinholeCamera.from_dict(data["camera"])
    except (OSError, ValueError, KeyError, TypeError, InputError) as e:
        raise DataError(f"cannot read survey cameras {path} ({e}); re-run `virtr survey`") from e
