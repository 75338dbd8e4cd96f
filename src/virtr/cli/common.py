"""Shared helpers of the subcommands: summaries, bounded argument types, folder checks."""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import platform
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from virtr import __version__
from virtr.io.atomic import write_json


def write_summary(
    folder: Path,
    command: str,
    figures: dict[str, Any],
    config: Any = None,
    inputs: dict[str, Any] | None = None,
) -> Path:
    """Write ``folder/summary.json``: the command, its figures, the config used, provenance.

    ``inputs`` (e.g. ``{"site": ..., "route": ...}``) records what the output was made from,
    so a re-run may replace it (``previous_output``) while another input's output is kept.
    """
    from virtr.core.config import config_to_dict

    data: dict[str, Any] = {
        "command": command,
        "argv": sys.argv[1:],
        "virtr_version": __version__,
        "python": platform.python_version(),
        "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "figures": figures,
    }
    if inputs is not None:
        data["inputs"] = {k: str(v) for k, v in inputs.items()}
    if config is not None:
        data["config"] = config_to_dict(config)
    return write_json(Path(folder) / "summary.json", data)


def positive_float(text: str) -> float:
    """argparse type: a finite float > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (v > 0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number > 0")
    return v


def non_negative_float(text: str) -> float:
    """argparse type: a finite float >= 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (v >= 0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number >= 0")
    return v


# ---------------------------------------------------------------------------------------------
# Argument types: every number a command takes is finite and bounded before any work starts.
# ---------------------------------------------------------------------------------------------


def _number(text: str, kind: type) -> float | int:
    try:
        v = kind(text)
    except (TypeError, ValueError):
        what = "a whole number" if kind is int else "a number"
        raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
    if kind is float and not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number")
    return v


def _fmt(v: float) -> str:
    return f"{v:g}"


def bounded_float(
    lo: float, hi: float, unit: str = "", *, lo_open: bool = False, hi_open: bool = False
) -> Callable[[str], float]:
    """argparse type: a finite float within [lo, hi] (``lo_open``/``hi_open`` exclude the end).

    The refusal names the allowed range and the unit, e.g.
    ``'1e9' is outside the allowed range 0 < x <= 200 m``.

    Example:
        >>> bounded_float(0.0, 200.0, "m", lo_open=True)("30")
        30.0
    """
    u = f" {unit}" if unit else ""
    rng = f"{_fmt(lo)} {'<' if lo_open else '<='} x {'<' if hi_open else '<='} {_fmt(hi)}{u}"

    def parse(text: str) -> float:
        v = float(_number(text, float))
        if (v <= lo if lo_open else v < lo) or (v >= hi if hi_open else v > hi):
            raise argparse.ArgumentTypeError(f"{text!r} is outside the allowed range {rng}")
        return v

    parse.__name__ = "number"  # argparse names the type in "invalid number value"
    return parse


def bounded_int(lo: int, hi: int, unit: str = "") -> Callable[[str], int]:
    """argparse type: a whole number within [lo, hi]; the refusal names the range and unit."""
    u = f" {unit}" if unit else ""

    def parse(text: str) -> int:
        v = int(_number(text, int))
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(
                f"{text!r} is outside the allowed range {lo} <= n <= {hi}{u}"
            )
        return v

    parse.__name__ = "whole number"
    return parse


ERROR_PRESET_NAMES = ("ideal", "photogrammetry", "photogrammetry-simple-radial", "nerf")
"""``--error-preset`` choices: the names of ``virtr.reconstruct.error_presets.ERROR_PRESETS``
(not imported here: the CLI starts without numpy; a test checks that the two agree)."""

MAX_SEED = 2**32 - 1
"""Largest seed: numpy's legacy generators (and MuJoCo, Open3D) take a 32-bit unsigned seed."""


def seed_int(text: str) -> int:
    """argparse type: a random seed, a whole number 0..2**32-1."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"seed {text!r} is not a whole number") from None
    if not 0 <= v <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"seed {text!r} must be a whole number 0..{MAX_SEED}")
    return v


def finite_float(text: str) -> float:
    """argparse type: any finite float (no nan, no inf)."""
    return float(_number(text, float))


def path_arg(text: str) -> Path:
    """argparse type for a path: refuses an empty or blank text (``Path("")`` is the cwd)."""
    if not text.strip():
        raise argparse.ArgumentTypeError(
            "an empty path is not allowed (it would mean the current folder); give a folder"
        )
    if "\x00" in text:
        raise argparse.ArgumentTypeError(f"{text!r} holds a NUL character; give a plain path")
    return Path(text)


# ---------------------------------------------------------------------------------------------
# Folder checks: run before any work, create nothing.
# ---------------------------------------------------------------------------------------------


def _nearest_existing(path: Path) -> Path:
    p = path.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _is_writable_dir(folder: Path) -> bool:
    """True if files can be created in ``folder`` (permissions, read-only mounts, as root too)."""
    if not os.access(folder, os.W_OK | os.X_OK):
        return False
    try:
        if os.statvfs(folder).f_flag & os.ST_RDONLY:
            return False
    except (OSError, AttributeError):
        pass
    try:  # the only test that also holds for root: create and remove a probe
        fd, probe = tempfile.mkstemp(prefix=".virtr-probe-", dir=folder)
    except OSError:
        return False
    os.close(fd)
    os.unlink(probe)
    return True


def check_output_dir(path: Path | str, option: str = "--out") -> Path:
    """Check that ``path`` can become (or is) an output folder; return it. Creates nothing.

    Refused: an empty path, an existing file where the folder should be (or a file among its
    parents), and a location where nothing can be written. Call it before any work, so a run
    never fails at its end for a folder it could have checked at its start.

    Raises:
        InputError: empty path, or a file in the way.
        DataError: the location is not writable.
    """
    from virtr.core.errors import DataError, InputError

    if str(path).strip() == "":
        raise InputError(f"{option} is empty; give an output folder")
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(
            f"{option} {path} is a file, not a folder; give a folder path (a new or an "
            "existing folder)"
        )
    base = _nearest_existing(path)
    if not base.is_dir():
        raise InputError(
            f"{option} {path}: {base} is a file, so no folder can be made under it; give "
            "another path"
        )
    if not _is_writable_dir(base):
        raise DataError(
            f"{option} {path}: cannot write in {base} (read-only or no permission); choose a "
            f"writable location with {option} or fix its permissions"
        )
    return path


def check_output_file(path: Path | str, option: str = "--out") -> Path:
    """Check that a file can be written at ``path`` (its folder exists or can be made, is
    writable; ``path`` itself is not a folder). Creates nothing.

    Raises:
        InputError: empty path, ``path`` is a folder, or a file is in the way of its folder.
        DataError: the location is not writable.
    """
    from virtr.core.errors import InputError

    if str(path).strip() == "":
        raise InputError(f"{option} is empty; give an output file")
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{option} {path} is a folder; give a file path")
    check_output_dir(path.parent, option)
    return path


def check_site_dir(site: Path | str, option: str = "--site") -> Path:
    """Check that ``site`` is an existing site folder; return it.

    Raises:
        DataError: it does not exist (create it with ``virtr world`` or ``virtr reconstruct``),
            or it is a file.
    """
    from virtr.core.errors import DataError

    if str(site).strip() == "":
        raise DataError(f"{option} is empty; give the site folder")
    site = Path(site)
    if not site.exists():
        raise DataError(
            f"site folder {site} does not exist; check {option}, or create the site with "
            f"`virtr world --out {site}` (twin) or `virtr reconstruct --site {site}` (photos)"
        )
    if not site.is_dir():
        raise DataError(f"{option} {site} is a file, not a folder; give the site folder")
    return site


def previous_output(folder: Path, command: str, **same: Any) -> bool:
    """True if ``folder/summary.json`` says ``command`` wrote it, with the same ``same`` values
    (top-level ``inputs`` entries of that summary, e.g. ``site=..., route=...``)."""
    import json

    try:
        data = json.loads((Path(folder) / "summary.json").read_text())
    except (OSError, ValueError):
        return False
    if not isinstance(data, dict) or data.get("command") != command:
        return False
    inputs = data.get("inputs") or {}
    return all(str(inputs.get(k)) == str(v) for k, v in same.items())


def refuse_foreign_output(
    out: Path, command: str, overwrite: bool, option: str = "--out", **same: Any
) -> bool:
    """Refuse to replace an existing, non-empty folder that this command did not write for this
    very input, unless ``overwrite``; returns True if ``out`` exists and will be replaced.

    What this command wrote for the same input (``previous_output``) is replaced without
    asking, as a re-run; an empty folder is simply used.

    Raises:
        DataError: the folder holds something else and ``overwrite`` is False.
    """
    from virtr.core.errors import DataError

    out = Path(out)
    if not out.is_dir():
        return False
    if not any(out.iterdir()):
        return True
    if overwrite or previous_output(out, command, **same):
        return True
    raise DataError(
        f"{option} {out} already holds files that `virtr {command}` did not write for this "
        f"input; give a new folder, or add --overwrite to replace it (the old folder is kept "
        "until the new one is complete)"
    )


@contextlib.contextmanager
def output_dir(path: Path) -> Iterator[Path]:
    """Yield a temporary folder that becomes ``path`` when the block succeeds.

    Like ``virtr.io.atomic.atomic_dir`` (an existing ``path`` is kept until the new one is in
    place), and on failure it also removes the parent folders it had to create, so a refused
    or failed run leaves nothing behind.
    """
    from virtr.io.atomic import atomic_dir

    path = Path(path)
    created: list[Path] = []
    p = path.absolute().parent
    while not p.exists() and p != p.parent:
        created.append(p)
        p = p.parent
    try:
        with atomic_dir(path) as tmp:
            yield tmp
    except BaseException:
        for d in created:  # innermost first
            with contextlib.suppress(OSError):
                d.rmdir()
        raise


def refuse_output_over_inputs(out: Path, *inputs: Path, option: str = "--out") -> None:
    """Refuse an output folder that is, or holds, one of the command's inputs (or a site's
    own folders), even with --overwrite: replacing it would delete what it is made from.

    Raises:
        InputError: ``out`` equals or contains one of ``inputs``.
    """
    from virtr.core.errors import InputError

    o = Path(out).absolute().resolve()
    for p in inputs:
        q = Path(p).absolute().resolve()
        if q == o or o in q.parents:
            raise InputError(
                f"{option} {out} holds {p}, an input of this command; give a folder outside it"
            )


def site_inputs(site: Path) -> list[Path]:
    """The site folder and its entries (truth, recon, routes, runs, ...): what no output may
    replace (``refuse_output_over_inputs``)."""
    site = Path(site)
    return [site, *sorted(site.iterdir())] if site.is_dir() else [site]


def require_route_map(site: Path, route: str) -> Path:
    """``SITE/routes/ROUTE/graph.sqlite`` if it exists; else a DataError that lists the site's
    routes (unknown route) or names the command that builds the map (route without one).

    Raises:
        InputError: an invalid route name.
        DataError: no such route, or no teach map yet.
    """
    from virtr.core.errors import DataError
    from virtr.graph.routes import list_routes, route_graph_path

    db = route_graph_path(site, route)  # checks the name
    if db.is_file():
        return db
    if not db.parent.is_dir():
        names = list_routes(site)
        raise DataError(
            f"no route {route!r} in {site} (routes: {', '.join(names) if names else 'none yet'});"
            f" teach it with `virtr teach --site {site} --route {route}`, then `virtr map`"
        )
    raise DataError(
        f"route {route!r} has no teach map yet; build it with `virtr map --site {site} --route "
        f"{route}`"
    )


# ---------------------------------------------------------------------------------------------
# Checks of the commands that drive, serve or record (sim, robot, experiment, sweep, demo).
# ---------------------------------------------------------------------------------------------

MAX_DOMAIN_ID = 232
"""Largest DDS domain id ROS 2 allows (ROS_DOMAIN_ID 0..232 on Linux)."""

MAX_DURATION_S = 1e6
"""Largest time limit (``--max-duration``, ``--silence``) a command takes: 11.6 days, s."""


def domain_id_int(text: str) -> int:
    """argparse type: a DDS domain id, a whole number 0..232 (ROS_DOMAIN_ID)."""
    return bounded_int(0, MAX_DOMAIN_ID, "(ROS_DOMAIN_ID)")(text)


domain_id_int.__name__ = "whole number"


def check_new_path(path: Path | str, option: str, what: str = "bag") -> Path:
    """Check that ``path`` does not exist yet and can be made (a bag, a run); creates nothing.

    Raises:
        InputError: empty path, or something (a file or a folder) is already there.
        DataError: its location is not writable.
    """
    from virtr.core.errors import InputError

    if str(path).strip() == "":
        raise InputError(f"{option} is empty; give a new {what} path")
    path = Path(path)
    if path.exists() or path.is_symlink():
        kind = "a folder" if path.is_dir() else "a file"
        raise InputError(
            f"{option} {path} already exists ({kind}); give a new {what} path (it is never "
            "replaced)"
        )
    check_output_dir(path.parent, option)
    return path


def refuse_output_in_site_folders(out: Path, site: Path, option: str = "--out") -> None:
    """Refuse an output folder inside one of the site's own folders (truth, recon, routes,
    runs, ...): writing there would mix an export with what the site's commands own.

    Raises:
        InputError: ``out`` lies inside SITE/<folder>.
    """
    from virtr.core.errors import InputError

    o = Path(out).absolute().resolve()
    for p in site_inputs(site)[1:]:
        q = Path(p).absolute().resolve()
        if q in o.parents:
            raise InputError(
                f"{option} {out} lies inside the site's own {q.name}/ folder; give a folder "
                f"outside it (e.g. {Path(site) / 'export' / 'NAME'})"
            )


def check_ros_names(namespace: str, topics: dict[str, str | None], frames: dict[str, str]) -> None:
    """Check the ROS namespace, topic names (``{option: name}``, None skipped) and frame ids
    (``{option: frame}``) before any DDS participant or process starts.

    Raises:
        InputError: a malformed name; the message names the option.
    """
    from virtr.core.errors import InputError
    from virtr.io.ros2dds.names import resolve_topic

    if namespace.strip("/") and not all(_ROS_TOKEN(t) for t in namespace.strip("/").split("/")):
        raise InputError(
            f"--namespace {namespace!r} is not a ROS namespace; use letters, digits and '_' "
            "between '/' (e.g. /warthog)"
        )
    for option, name in topics.items():
        if name is None:
            continue
        try:
            resolve_topic(name, namespace)
        except InputError as exc:
            raise InputError(f"{option}: {exc}") from None
    for option, frame in frames.items():
        if not _ROS_TOKEN(frame.lstrip("/")):
            raise InputError(
                f"{option} {frame!r} is not a frame id; use letters, digits and '_' "
                "(e.g. base_link)"
            )


def _ROS_TOKEN(token: str) -> bool:  # noqa: N802 - reads like the regex it is
    import re

    return re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", token) is not None


def check_lidar_preset(name: str, option: str = "--lidar") -> None:
    """Refuse an unknown LiDAR preset before any work (the message lists the presets)."""
    from virtr.core.errors import ConfigError
    from virtr.sensors.lidar_config import lidar_preset

    try:
        lidar_preset(name)
    except (ConfigError, KeyError, ValueError) as exc:
        raise ConfigError(f"{option}: {exc}".replace("\n", " ")) from None


def check_waypoints_inside(xy: Any, extent_xy_m: Any, option: str = "--route") -> None:
    """Refuse waypoints outside the terrain ``extent_xy_m`` (xmin, ymin, xmax, ymax, metres)
    before any route is resampled (a waypoint of 1e308 m would be resampled into ~1e308
    points).

    Raises:
        InputError: the first waypoint outside, and the extent.
    """
    import numpy as np

    from virtr.core.errors import InputError

    p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    x0, y0, x1, y1 = (float(v) for v in extent_xy_m)
    bad = ~(np.isfinite(p).all(axis=1) & (p[:, 0] >= x0) & (p[:, 0] <= x1))
    bad |= ~((p[:, 1] >= y0) & (p[:, 1] <= y1))
    if bad.any():
        i = int(np.argmax(bad))
        raise InputError(
            f"{option} waypoint {i + 1} ({p[i, 0]:.6g}, {p[i, 1]:.6g}) m lies outside the "
            f"world, whose terrain spans x {x0:.1f}..{x1:.1f}, y {y0:.1f}..{y1:.1f} m: move the "
            "waypoints inside"
        )
