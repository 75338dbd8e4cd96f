"""SQLite schema of a route's pose graph, blob encodings and the route-map lock.

One database per route (``SITE/routes/<name>/graph.sqlite``), WAL journal. Poses are stored as
16 little-endian float64 (row-major 4x4, 128 bytes); points and normals as little-endian
float32 (K, 3) blobs in the frame named by ``submaps.frame`` (always ``"vertex"`` here).
"""

from __future__ import annotations

import contextlib
import errno
import os
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from virtr.core.errors import DataError

SCHEMA_VERSION = 1

SCHEMA_SQL = """
CREATE TABLE metadata (
    key TEXT PRIMARY KEY,
    value_json TEXT NOT NULL
);
CREATE TABLE runs (
    run_id TEXT PRIMARY KEY,
    kind TEXT NOT NULL CHECK (kind IN ('teach', 'repeat')),
    created TEXT NOT NULL,
    num_vertices INTEGER NOT NULL
);
CREATE TABLE vertices (
    id INTEGER PRIMARY KEY,
    run_id TEXT NOT NULL REFERENCES runs(run_id) DEFERRABLE INITIALLY DEFERRED,
    kind TEXT NOT NULL CHECK (kind IN ('teach', 'repeat')),
    stamp_ns INTEGER NOT NULL,
    T_map_vertex BLOB NOT NULL CHECK (length(T_map_vertex) = 128),
    submap_vertex_id INTEGER REFERENCES vertices(id) DEFERRABLE INITIALLY DEFERRED,
    T_submapvertex_vertex BLOB CHECK (
        T_submapvertex_vertex IS NULL OR length(T_submapvertex_vertex) = 128),
    arc_length_m REAL
);
CREATE INDEX vertices_by_run ON vertices(run_id, id);
CREATE TABLE edges (
    from_id INTEGER NOT NULL REFERENCES vertices(id) DEFERRABLE INITIALLY DEFERRED,
    to_id INTEGER NOT NULL REFERENCES vertices(id) DEFERRABLE INITIALLY DEFERRED,
    T_from_to BLOB NOT NULL CHECK (length(T_from_to) = 128),
    run_kind TEXT NOT NULL CHECK (run_kind IN ('teach', 'repeat')),
    edge_type TEXT NOT NULL CHECK (edge_type IN ('temporal', 'spatial')),
    PRIMARY KEY (from_id, to_id, edge_type)
);
CREATE TABLE submaps (
    vertex_id INTEGER PRIMARY KEY REFERENCES vertices(id) DEFERRABLE INITIALLY DEFERRED,
    frame TEXT NOT NULL,
    voxel_size_m REAL NOT NULL,
    count INTEGER NOT NULL,
    points BLOB NOT NULL CHECK (length(points) = 12 * count),
    normals BLOB NOT NULL CHECK (length(normals) = 12 * count)
);
"""

TABLES = ("metadata", "runs", "vertices", "edges", "submaps")


def pose_blob(T: np.ndarray) -> bytes:
    """128-byte blob of a (4, 4) pose (row-major little-endian float64)."""
    return np.ascontiguousarray(T, dtype="<f8").reshape(16).tobytes()


def blob_pose(b: bytes) -> np.ndarray:
    """(4, 4) float64 pose of a 128-byte blob."""
    return np.frombuffer(b, dtype="<f8").reshape(4, 4).astype(np.float64)


def points_blob(p: np.ndarray) -> bytes:
    """Blob of (K, 3) float32 values."""
    return np.ascontiguousarray(p, dtype="<f4").reshape(-1).tobytes()


def blob_points(b: bytes, count: int) -> np.ndarray:
    """(K, 3) float32 array of a blob (a writable copy)."""
    return np.frombuffer(b, dtype="<f4", count=3 * count).reshape(count, 3).astype(np.float32)


def lock_path(db_path: Path) -> Path:
    """The sidecar lock file of a route database."""
    return db_path.with_name(db_path.name + ".lock")


@contextlib.contextmanager
def route_lock(db_path: Path, exclusive: bool, wait_s: float = 5.0) -> Iterator[None]:
    """Hold an advisory flock on the route's lock file (shared for readers, exclusive while a
    map is replaced or deleted), so a map is never swapped under an open reader.

    Raises:
        DataError: the lock is not free within ``wait_s`` seconds.
    """
    import fcntl

    db_path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(lock_path(db_path), os.O_RDWR | os.O_CREAT, 0o666)
    op = (fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH) | fcntl.LOCK_NB
    deadline = time.monotonic() + wait_s
    try:
        while True:
            try:
                fcntl.flock(fd, op)
                break
            except OSError as exc:
                if exc.errno not in (errno.EAGAIN, errno.EACCES):
                    raise
                if time.monotonic() > deadline:
                    what = (
                        "open in another process (a repeat or viewer?)"
                        if exclusive
                        else ("being rebuilt or deleted by another process")
                    )
                    raise DataError(
                        f"route map {db_path} is {what}; close it or wait, then retry"
                    ) from None
                time.sleep(0.05)
        yield
    finally:
        os.close(fd)  # releases the lock


def fsync_dir(path: Path) -> None:
    """fsync a folder so a rename in it is durable (no-op where unsupported)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
