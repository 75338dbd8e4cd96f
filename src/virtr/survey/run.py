"""``virtr survey``: fly the planned survey over a site's ground-truth world and save the photos.

Recipe of :func:`run_survey`:

1. load the site's ground-truth world (``SITE/truth``) unless one is given;
2. plan the flight (:func:`virtr.survey.plan.plan_survey`) over the world extent, along its
   default route, terrain following its bare-ground heightfield and climbing over roofs and
   trees of its top surface;
3. fly it as a real drone would (:func:`virtr.survey.drone.fly_plan`, as real as
   ``config.realism`` says): true attitude, true camera, GNSS and barometer readings; with
   ``config.gcp.count`` targets, lay out ground control targets in the mesh the photos are
   rendered from, survey them and mark them in the photos (:mod:`virtr.survey.gcp`; refused
   before any rendering when a target would be marked in fewer than 2 photos);
4. render each photo with the true camera from the mesh
   (:class:`virtr.survey.render.SurveyRenderer`), pass it through the camera's optics and
   sensor (:func:`virtr.survey.photo.develop`; not for the ``ideal`` realism) and write it as
   ``img_NNNNN.jpg`` (flight order) with the *reported* EXIF GPS (geo origin + GNSS error),
   the *nominal* focal length, size, DateTimeOriginal, Make / Model and DJI XMP tags
   (:mod:`virtr.survey.xmp`), into a temporary folder;
5. write ``gcp_list.txt`` (with targets) and ``survey_summary.json`` next to the photos
   (with the realism that rendered them, which SfM reads, and the take-off point's altitude
   as its operator knows it: the height reference that shows the barometer's offset) and
   the true cameras (intrinsics with
   distortion, poses, GNSS errors) to ``SITE/truth/survey_cameras.json`` and the targets'
   true and surveyed centres to ``SITE/truth/gcp_targets.json`` (truth: never read by the
   estimator; a survey without targets removes an earlier one's);
6. swap the temporary folder in as ``SITE/images`` (a re-run replaces the whole set).
"""

from __future__ import annotations

import dataclasses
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
from virtr.sensors.camera import OpenCVCamera, PinholeCamera
from virtr.sensors.raycast import MeshRaycaster, validate_mesh
from virtr.survey.config import SurveyConfig
from virtr.survey.drone import PHOTO_STREAM, DroneFlight, fly_plan
from virtr.survey.photo import develop, motion_blur_px
from virtr.survey.plan import SurveyPlan, plan_survey
from virtr.survey.realism import IDEAL
from virtr.survey.render import SurveyRenderer
from virtr.survey.xmp import dji_xmp_packet
from virtr.world.model import World, WorldMesh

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
    if site.exists() and not site.is_dir():
        raise DataError(f"{site} is a file, not a site folder; give the site folder")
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
    validate_mesh(world.mesh)  # before planning: an empty or broken mesh is refused first
    route = world.default_route_xy_m if config.forward else None
    hf = world.heightfield
    plan = plan_survey(
        config, world.extent_xy_m, route, hf.sample, lambda xy: hf.sample(xy, "surface")
    )
    images = site / "images"
    _check_replaceable(images)
    targets_m, mesh = np.zeros((0, 3)), world.mesh
    if config.gcp.count:
        caster = MeshRaycaster(world.mesh)  # the ground the targets lie on, what hides them
        targets_m, mesh = _lay_out_targets(world, caster, config)
    renderer = SurveyRenderer(mesh, config.render)

    o = world.geo_origin
    real = config.realism
    takeoff_z = float(hf.sample(plan.T_map_cam[:1, :2, 3])[0]) if len(plan) else 0.0
    flight = fly_plan(plan, real, config.speed_mps, takeoff_z)
    llh_true = enu_to_geodetic(flight.T_map_cam[:, :3, 3], o.lat_deg, o.lon_deg, o.alt_m)
    llh = enu_to_geodetic(flight.gnss.xyz_m, o.lat_deg, o.lon_deg, o.alt_m)
    times = _times(config, plan.stamps_s)
    names = plan.image_names()
    if config.gcp.count:
        surveyed_m, marks = _survey_targets(targets_m, flight, names, caster, config)
        marks_in: dict[str, list[int]] = {}  # photo -> indices of its marks
        for k, m in enumerate(marks):
            marks_in.setdefault(m.image, []).append(k)
    cam, nominal = flight.camera, flight.nominal
    exact = dataclasses.replace(real, name="ideal", seed=0) == IDEAL  # no optics or sensor
    dz = None if exact else cam.ray_directions()[..., 2]
    exposure_ev = np.zeros(len(names))
    t_render = t_write = 0.0
    t_start = time.perf_counter()
    with atomic_dir(images) as tmp:
        for i, name in enumerate(names):
            t0 = time.perf_counter()
            if dz is None:  # the ideal survey: the exact render, byte for byte as before
                rgb = renderer.render(cam, flight.T_map_cam[i])
            else:
                radiance, ray_m = renderer.render_float(cam, flight.T_map_cam[i])
                z = (ray_m * dz)[np.isfinite(ray_m)]
                depth = float(np.median(z)) if z.size else float("inf")
                blur = motion_blur_px(
                    flight.velocity_mps[i], flight.T_map_cam[i][:3, :3], cam.fx, depth,
                    real.exposure_time_s,
                )  # fmt: skip
                info: dict[str, float] = {}
                rng = np.random.default_rng([real.seed, PHOTO_STREAM, i])
                rgb = develop(radiance, real, rng, (cam.cx, cam.cy), blur, info)
                exposure_ev[i] = info["exposure_ev"]
            t1 = time.perf_counter()
            tags = dict(flight.xmp[i], AbsoluteAltitude=float(llh[i, 2]))
            write_jpeg(
                tmp / name,
                rgb,
                gps=(float(llh[i, 0]), float(llh[i, 1]), float(llh[i, 2])),
                focal_px=nominal.fx,
                datetime_original=times[i].strftime("%Y:%m:%d %H:%M:%S"),
                subsec_ms=times[i].microsecond // 1000,
                make=config.camera_make,
                model=config.camera_model,
                quality=config.render.jpeg_quality,
                xmp=dji_xmp_packet(tags, config.camera_make, config.camera_model),
            )
            if config.gcp.count and config.gcp.snap and name in marks_in:
                marks = _snap(tmp / name, marks, marks_in[name], config.gcp.max_snap_px)
            t_render += t1 - t0
            t_write += time.perf_counter() - t1
            progress(i + 1, len(names))
        n = len(names)
        err = flight.gnss.error_xy_m
        figures: dict[str, Any] = {
            "num_photos": n,
            "photos_per_pass": plan.counts(),
            "ms_per_photo": 1000.0 * (t_render + t_write) / n,
            "ms_per_photo_render": 1000.0 * t_render / n,
            "ms_per_photo_write": 1000.0 * t_write / n,
            "total_s": time.perf_counter() - t_start,
            "image_size_px": [cam.width_px, cam.height_px],
            "hfov_deg": nominal.hfov_deg,
            "density": config.density,
            "world": {"name": world.name, "seed": world.seed},
            "plan": plan.figures,
            "realism": realism_marker(config),
            "gps_horizontal_error_rms_m": float(np.sqrt(np.mean(np.sum(err**2, axis=1)))),
            "exposure_ev_range": [float(exposure_ev.min()), float(exposure_ev.max())],
        }
        if config.gcp.count:
            figures["gcp"] = _write_targets(site, tmp, targets_m, surveyed_m, marks, config, o)
        write_json(
            tmp / SUMMARY_FILE,
            {
                "generator": GENERATOR,
                "realism": realism_marker(config),
                "takeoff": {
                    "alt_m": float(o.alt_m + takeoff_z),
                    "source": TAKEOFF_SOURCE,
                },
                "figures": figures,
                "config": config_to_dict(config),
            },
        )
        cameras_path = write_cameras(
            site / "truth" / CAMERAS_FILE, plan, names, times, llh_true, o, flight, config
        )
    if not config.gcp.count:
        from virtr.survey.gcp import TRUTH_FILE

        (site / "truth" / TRUTH_FILE).unlink(missing_ok=True)  # an earlier survey's targets
    return SurveyResult(images, cameras_path, figures)


def _lay_out_targets(
    world: World, caster: MeshRaycaster, config: SurveyConfig
) -> tuple[np.ndarray, WorldMesh]:
    """Ground control targets on open ground (:mod:`virtr.survey.gcp`): their (T, 3) centres
    on the checker, metres, and the mesh the photos are rendered from, with them on it."""
    from virtr.survey.gcp import open_ground_test, place_targets, surface_z_m, target_part
    from virtr.world.builder import append_parts

    hf = world.heightfield
    is_open = open_ground_test(hf.sample, lambda xy: hf.sample(xy, "surface"),
                               config.gcp.clearance_m)  # fmt: skip
    xy = place_targets(world.extent_xy_m, is_open, config.gcp)
    z = surface_z_m(caster, xy)  # the ground mesh itself: the heightfield is a raster of it
    if not np.all(np.isfinite(z)):
        raise InputError("a ground control target fell off the world's mesh; lay out fewer")
    ground = np.column_stack([xy, z])
    mesh = append_parts(world.mesh, [target_part(ground, config.gcp.size_m)])
    return ground + [0.0, 0.0, 0.01], mesh


def _survey_targets(
    targets_m: np.ndarray,
    flight: DroneFlight,
    names: list[str],
    caster: MeshRaycaster,
    config: SurveyConfig,
) -> tuple[np.ndarray, list]:
    """The rover's (T, 3) coordinates of the targets (site ENU, metres) and the operator's
    marks, before any photo is rendered.

    Raises:
        InputError: a target is marked in fewer than 2 photos (too small or hidden).
    """
    from virtr.survey.gcp import GCP_STREAM, line_of_sight, mark_targets, target_name

    g = config.gcp
    rng = np.random.default_rng([config.realism.seed, GCP_STREAM])
    error = rng.normal(0.0, 1.0, targets_m.shape) * [
        g.horizontal_sigma_m, g.horizontal_sigma_m, g.vertical_sigma_m
    ]  # fmt: skip
    seen = line_of_sight(caster)
    marks = mark_targets(targets_m, flight.camera, flight.T_map_cam, names, seen, g, rng)
    per = np.bincount([m.target for m in marks], minlength=len(targets_m))
    if per.min() < 2:
        few = ", ".join(f"{target_name(k)} ({n})" for k, n in enumerate(per) if n < 2)
        seen_px = g.size_m * flight.camera.fx / max(config.nadir_altitude_m, 1e-9)
        raise InputError(
            f"ground control targets marked in fewer than 2 photos: {few}; a {g.size_m} m "
            f"target spans ~{seen_px:.0f} px from the nadir height (min_target_px "
            f"{g.min_target_px}): fly larger photos (--width) or lay out fewer targets"
        )
    return targets_m + error, marks


def _snap(photo: Path, marks: list, idx: list[int], max_shift_px: float) -> list:
    """``marks`` with those of ``idx`` (all in ``photo``) snapped in the photo as written."""
    from PIL import Image

    from virtr.survey.gcp import snap_marks

    with Image.open(photo) as im:
        gray = np.asarray(im.convert("L"))
    out = list(marks)
    for k, m in zip(idx, snap_marks(gray, [marks[k] for k in idx], max_shift_px), strict=True):
        out[k] = m
    return out


def _write_targets(
    site: Path,
    images_tmp: Path,
    targets_m: np.ndarray,
    surveyed_m: np.ndarray,
    marks: list,
    config: SurveyConfig,
    world_origin: Any,
) -> dict[str, Any]:
    """``gcp_list.txt`` beside the photos and the truth in ``SITE/truth``; the figures of the
    survey summary."""
    from virtr.survey.gcp import GCP_LIST_FILE, TRUTH_FILE, truth_record, write_gcp_list

    crs = write_gcp_list(images_tmp / GCP_LIST_FILE, surveyed_m, marks, world_origin)
    record = truth_record(targets_m, surveyed_m, marks, config.gcp)
    write_json(site / "truth" / TRUTH_FILE, record)
    error = surveyed_m - targets_m
    return {
        "targets": len(targets_m),
        "marks": len(marks),
        "marks_per_target": [t["marks"] for t in record["targets"]],
        "crs": crs,
        "survey_error_rms_m": float(np.sqrt(np.mean(np.sum(error**2, axis=1)))),
    }


def realism_marker(config: SurveyConfig) -> dict[str, Any]:
    """What SfM may know about the photos (``survey_summary.json["realism"]``): the realism
    preset name and seed and whether the EXIF intrinsics are the exact truth."""
    r = config.realism
    return {"name": r.name, "seed": r.seed, "exact_intrinsics": r.is_ideal}


TAKEOFF_SOURCE = (
    "the take-off point's altitude as its operator knows it (a survey mark, a map): the "
    "twin's ground under the first photo, independent of the drone's barometer"
)
"""What ``survey_summary.json["takeoff"]["alt_m"]`` is: an independent height reference."""


def takeoff_altitude(images_dir: str | os.PathLike[str]) -> float | None:
    """The take-off point's altitude (WGS84, metres) a ``virtr survey`` noted beside its
    photos (``survey_summary.json["takeoff"]``), or None (real photos, older surveys)."""
    try:
        data = json.loads((Path(images_dir) / SUMMARY_FILE).read_text())
        if data.get("generator") == GENERATOR:
            return float(data["takeoff"]["alt_m"])
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        pass
    return None


def exact_intrinsics(images_dir: str | os.PathLike[str]) -> bool:
    """Whether ``images_dir`` holds photos of an ideal ``virtr survey`` (exact EXIF pinhole).

    True only when its ``survey_summary.json`` was written by virtr survey and says so, or
    predates realism (no ``realism`` entry: those surveys were all ideal); False for real
    photos and for realistic surveys, whose intrinsics SfM must estimate.
    """
    try:
        data = json.loads((Path(images_dir) / SUMMARY_FILE).read_text())
    except (OSError, ValueError):
        return False
    if not isinstance(data, dict) or data.get("generator") != GENERATOR:
        return False
    marker = data.get("realism")
    return marker is None or bool(isinstance(marker, dict) and marker.get("exact_intrinsics"))


def write_cameras(
    path: Path,
    plan: SurveyPlan,
    names: list[str],
    times: list[dt.datetime],
    llh: np.ndarray,
    geo_origin: Any,
    flight: DroneFlight | None = None,
    config: SurveyConfig | None = None,
) -> Path:
    """Write the true camera of every photo as JSON (see :data:`CAMERA_CONVENTION`): the true
    intrinsics (``OPENCV`` with distortion unless ideal) and pose, the true DJI angles, and
    the GNSS error of the photo's EXIF position. Without ``flight`` the plan is the truth (an
    ideal flight); ``config`` supplies the realism recorded (ideal when None)."""
    realism = config.realism if config is not None else IDEAL
    if flight is None:
        flight = fly_plan(plan, IDEAL, 1.0, 0.0)
    intr = flight.camera.to_dict()
    g = flight.gnss
    rows = [
        {
            "name": name,
            "pass": plan.pass_types[i],
            "stamp_s": float(plan.stamps_s[i]),
            "time_utc": times[i].isoformat(timespec="milliseconds"),
            "T_map_cam": flight.T_map_cam[i],
            "intrinsics": intr,
            "height_agl_m": float(plan.height_agl_m[i]),
            "lat_deg": float(llh[i, 0]),
            "lon_deg": float(llh[i, 1]),
            "alt_m": float(llh[i, 2]),
            "gimbal_ypr_deg": flight.angles_deg[i],
            "gps_error_enu_m": [
                float(g.error_xy_m[i, 0]),
                float(g.error_xy_m[i, 1]),
                float(g.xyz_m[i, 2] - flight.T_map_cam[i][2, 3]),
            ],  # fmt: skip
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
        {
            "convention": CAMERA_CONVENTION,
            "geo_origin": origin,
            "camera": intr,
            "nominal_camera": flight.nominal.to_dict(),
            "realism": config_to_dict(realism),
            "images": rows,
        },
    )


def read_cameras(path: str | os.PathLike[str]) -> tuple[list[str], np.ndarray, PinholeCamera]:
    """Read a ``survey_cameras.json``: image names, (N, 4, 4) ``T_map_cam`` and the camera
    (its pinhole part; :func:`read_true_camera` gives the lens distortion too).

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


def read_true_camera(path: str | os.PathLike[str]) -> OpenCVCamera:
    """The true camera (with its lens distortion) of a ``survey_cameras.json``.

    Raises:
        DataError: missing or malformed file.
    """
    path = Path(path)
    try:
        return OpenCVCamera.from_dict(json.loads(path.read_text())["camera"])
    except (OSError, ValueError, KeyError, TypeError, InputError) as e:
        raise DataError(f"cannot read survey cameras {path} ({e}); re-run `virtr survey`") from e
