"""Import a teach path from a ROS 2 bag (rosbags; no ROS install), and open any path file.

A bag recorded in Gazebo or on a robot gives the driven path either as ``nav_msgs/Odometry``
on a topic or as a TF chain ``parent -> ... -> child`` on ``/tf`` (+ ``/tf_static``). For a TF
chain every edge is interpolated (slerp + linear, clamped at the ends) to the stamps of the
edge that ends in ``child``, and the edges are composed.

Poses in an odometry frame are taken as map-frame poses: with ``T_map_r0`` given, the whole
path is moved rigidly so that its first pose is ``T_map_r0`` (``T_map_odom = T_map_r0 @
inv(T_odom_base[0])``); without it, odom = map.

Example:
    >>> import tempfile, pathlib, numpy as np
    >>> from virtr.io.rosbag import BagWriter
    >>> bag = pathlib.Path(tempfile.mkdtemp()) / "b"
    >>> with BagWriter(bag) as w:
    ...     for k in range(3):
    ...         T = np.eye(4); T[0, 3] = 0.05 * k
    ...         w.write_odometry("/odom", k * 50_000_000, "odom", "base_link", T)
    >>> float(import_bag(bag, topic="/odom").T_map_base[-1, 0, 3])
    0.1
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from virtr.core import se3
from virtr.core.errors import DataError, InputError
from virtr.core.types import TeachPath
from virtr.teach.pathfile import (
    NATIVE_HEADER,
    PathCheckConfig,
    check_samples,
    read_reference_csv,
    read_teach_path,
    read_tum,
)

PATH_FORMATS = ("auto", "native", "reference", "tum", "bag")


def _tf_edges(path: Path) -> dict[tuple[str, str], tuple[list[int], list[np.ndarray], bool]]:
    from rosbags.highlevel import AnyReader

    from virtr.io.rosbag import _typestore

    edges: dict[tuple[str, str], tuple[list[int], list[np.ndarray], bool]] = {}
    with AnyReader([path], default_typestore=_typestore()) as reader:
        conns = [c for c in reader.connections if c.topic in ("/tf", "/tf_static")]
        if not conns:
            topics = sorted({c.topic for c in reader.connections})
            raise DataError(f"bag {path} has no /tf topic; it has {topics}: pass topic=")
        for conn, _t, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            for tr in msg.transforms:
                key = (tr.header.frame_id.lstrip("/"), tr.child_frame_id.lstrip("/"))
                q, v = tr.transform.rotation, tr.transform.translation
                R = se3.matrix_from_quat_wxyz(np.array([q.w, q.x, q.y, q.z]))
                stamp = tr.header.stamp.sec * 1_000_000_000 + tr.header.stamp.nanosec
                st, Ts, _ = edges.setdefault(key, ([], [], conn.topic == "/tf_static"))
                st.append(int(stamp))
                Ts.append(se3.from_rt(R, [v.x, v.y, v.z]))
    return edges


def _tf_chain(path: Path, parent: str, child: str) -> tuple[np.ndarray, np.ndarray]:
    edges = _tf_edges(path)
    parent_of = {c: p for (p, c) in edges}
    chain, f = [], child
    while f != parent:
        if f not in parent_of or len(chain) > 64:
            known = sorted(f"{p}->{c}" for p, c in edges)
            raise DataError(
                f"bag {path}: no TF chain from {parent!r} to {child!r}; its transforms are "
                f"{known}: pass parent_frame/child_frame from that list"
            )
        chain.append((parent_of[f], f))
        f = parent_of[f]
    chain.reverse()
    last = edges[chain[-1]]
    order = np.argsort(np.array(last[0]), kind="stable")
    stamps = np.array(last[0], dtype=np.int64)[order]
    T = np.repeat(np.eye(4)[None], len(stamps), axis=0)
    for key in chain:
        st, Ts, static = edges[key]
        if static or len(st) == 1:
            T = T @ Ts[-1]
            continue
        o = np.argsort(np.array(st), kind="stable")
        st_s = np.array(st, dtype=np.int64)[o]
        Ts_s = np.stack(Ts)[o]
        keep = np.concatenate([[True], np.diff(st_s) > 0])
        if key == chain[-1]:
            T = T @ Ts_s
        else:
            T = T @ se3.interpolate_trajectory(st_s[keep] * 1e-9, Ts_s[keep], stamps * 1e-9)
    return stamps, T


def import_bag(
    path: str | os.PathLike[str],
    topic: str | None = None,
    parent_frame: str = "map",
    child_frame: str = "base_link",
    T_map_r0: np.ndarray | None = None,
    resample_hz: float | None = None,
    check: PathCheckConfig | None = None,
) -> TeachPath:
    """Teach path from a ROS 2 (or ROS 1) bag.

    Args:
        path: the bag folder (or file).
        topic: an ``nav_msgs/msg/Odometry`` topic; None reads the TF chain
            ``parent_frame -> child_frame`` from ``/tf`` and ``/tf_static`` instead.
        parent_frame, child_frame: the TF chain's ends (TF only), e.g. ``odom``/``base_link``.
        T_map_r0: (4, 4) map pose of the first sample; the path is moved rigidly onto it (for
            odometry-frame bags). None keeps the bag's frame as the map frame.
        resample_hz: interpolate to this rate (e.g. 20 Hz for a 100 Hz Gazebo odometry);
            None keeps the bag's stamps.
        check: plausibility limits; a failing sample is named by its message index (1-based).

    Raises:
        DataError: unreadable bag, missing topic or chain, implausible samples.
    """
    from virtr.io.rosbag import read_odometry

    path = Path(path)
    check = check or PathCheckConfig()
    if not path.exists():
        raise DataError(f"bag {path} does not exist; give the bag folder")
    try:
        if topic is not None:
            stamps, T = read_odometry(path, topic)
        else:
            stamps, T = _tf_chain(path, parent_frame.lstrip("/"), child_frame.lstrip("/"))
    except DataError:
        raise
    except Exception as exc:  # rosbags reader errors on a corrupt bag
        raise DataError(f"cannot read bag {path}: {exc}; is it a complete ROS bag?") from None
    if len(stamps) < 2:
        raise DataError(f"bag {path}: fewer than 2 poses on {topic or 'the TF chain'}")
    source = f"bag {path} {topic or f'TF {parent_frame}->{child_frame}'}"
    check_samples(source, stamps, T, list(range(1, len(stamps) + 1)), check, unit="message")
    if T_map_r0 is not None:
        T_map_r0 = se3.validate_pose(T_map_r0, "T_map_r0")
        T = (T_map_r0 @ se3.inverse(T[0])) @ T
    if resample_hz is not None:
        if not resample_hz > 0:
            raise InputError(f"resample_hz must be > 0, got {resample_hz}")
        period = int(round(1e9 / resample_hz))
        new = np.arange(stamps[0], stamps[-1] + 1, period, dtype=np.int64)
        T = se3.interpolate_trajectory((stamps - stamps[0]) * 1e-9, T, (new - stamps[0]) * 1e-9)
        stamps = new
    return TeachPath(stamps, T)


def read_path(
    path: str | os.PathLike[str],
    fmt: str = "auto",
    check: PathCheckConfig | None = None,
    **bag_options: object,
) -> TeachPath:
    """Read a teach path in any supported format.

    ``auto`` picks: a folder or ``.mcap``/``.db3``/``.bag`` -> bag (``bag_options`` go to
    :func:`import_bag`); a file whose first data row has 16 numbers -> reference CSV; 8 ->
    TUM; a ``stamp_ns`` header or 13 numbers -> native.
    """
    if fmt not in PATH_FORMATS:
        raise InputError(f"unknown path format {fmt!r}; choose one of {PATH_FORMATS}")
    p = Path(path)
    if fmt == "auto":
        if p.is_dir() or p.suffix in (".mcap", ".db3", ".bag"):
            fmt = "bag"
        elif not p.is_file():
            raise DataError(f"{p} does not exist; give a teach-path file or bag")
        else:
            fmt = _sniff(p)
    if fmt == "bag":
        return import_bag(p, check=check, **bag_options)  # type: ignore[arg-type]
    reader = {"native": read_teach_path, "reference": read_reference_csv, "tum": read_tum}[fmt]
    return reader(p, check=check)


def _sniff(p: Path) -> str:
    with open(p, errors="replace") as f:
        for line in f:
            s = line.strip()
            if not s or s.startswith("#"):
                continue
            if s.replace(" ", "").startswith(NATIVE_HEADER.split(",")[0]):
                return "native"
            n = len([x for x in s.replace(",", " ").split() if x])
            kinds = {13: "native", 16: "reference", 8: "tum"}
            if n in kinds:
                return kinds[n]
            raise DataError(
                f"{p}: cannot tell the format from its first row ({n} values); native rows have "
                "13, reference CSV rows 16, TUM rows 8: pass fmt="
            )
    raise DataError(f"{p} is empty; give a teach-path file")
