"""Writing a new route map atomically: build into a temporary file, rename it over the old.

A kill at any moment leaves the previous complete map (the temporary is left behind and
cleaned by the next build) or the new complete one.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import sqlite3
from collections.abc import Iterable, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from virtr.core.errors import DataError, InputError
from virtr.core.types import Vertex
from virtr.graph import schema as sc
from virtr.graph.types import Edge

RESERVED_KEYS = ("schema_version", "software_version", "created")


def utc_now() -> str:
    """Current UTC time, ISO 8601 with a Z."""
    return _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def insert_vertices(con: sqlite3.Connection, vertices: Iterable[Vertex]) -> None:
    """Insert vertices (rows of the ``vertices`` table) in the connection's transaction."""
    rows = [
        (
            int(v.id),
            v.run_id,
            v.kind,
            int(v.stamp_ns),
            sc.pose_blob(v.T_map_vertex),
            None if v.submap_vertex_id is None else int(v.submap_vertex_id),
            None if v.T_submapvertex_vertex is None else sc.pose_blob(v.T_submapvertex_vertex),
            None if v.arc_length_m is None else float(v.arc_length_m),
        )
        for v in vertices
    ]
    con.executemany("INSERT INTO vertices VALUES (?, ?, ?, ?, ?, ?, ?, ?)", rows)


def insert_edges(con: sqlite3.Connection, edges: Iterable[Edge]) -> None:
    """Insert edges in the connection's transaction."""
    rows = [
        (int(e.from_id), int(e.to_id), sc.pose_blob(e.T_from_to), e.run_kind, e.edge_type)
        for e in edges
    ]
    con.executemany("INSERT INTO edges VALUES (?, ?, ?, ?, ?)", rows)


def _stale_temps(folder: Path, name: str) -> None:
    """Remove temporaries of killed builds (``.<name>.<pid>.<n>.tmp``) whose pid is gone."""
    for p in folder.glob(f".{name}.*.tmp*"):
        try:
            pid = int(p.name[len(name) + 2 :].split(".")[0])
            os.kill(pid, 0)
        except ProcessLookupError:
            p.unlink(missing_ok=True)
        except (ValueError, PermissionError, OSError):
            continue


class MapWriter:
    """Build a new route map into a temporary file; on a clean exit it replaces ``db_path``.

    Use as a context manager; add the teach run's vertices, edges and submaps, then leave the
    block. An exception (or a kill) leaves ``db_path`` as it was.

    Args:
        db_path: the route database to create or replace.
        metadata: JSON-ready values to store (site, cloud_sha256, params, ...); the keys
            ``schema_version``, ``software_version`` and ``created`` are set here.
        run_id: the teach run's id.
    """

    def __init__(
        self, db_path: str | os.PathLike[str], metadata: dict[str, Any], run_id: str = "teach"
    ) -> None:
        bad = sorted(set(metadata) & set(RESERVED_KEYS))
        if bad:
            raise InputError(f"metadata keys {bad} are set by the store; rename them")
        self.db_path = Path(db_path)
        self.run_id = run_id
        self._metadata = dict(metadata)
        self._num_vertices = 0
        self._tmp: Path | None = None
        self._con: sqlite3.Connection | None = None

    def __enter__(self) -> MapWriter:
        folder = self.db_path.parent
        folder.mkdir(parents=True, exist_ok=True)
        _stale_temps(folder, self.db_path.name)
        n = 0
        while True:
            tmp = folder / f".{self.db_path.name}.{os.getpid()}.{n}.tmp"
            if not tmp.exists():
                break
            n += 1
        self._tmp = tmp
        con = sqlite3.connect(tmp, isolation_level=None)
        con.execute("PRAGMA journal_mode=OFF")  # the whole file is discarded on failure
        con.execute("PRAGMA synchronous=OFF")
        con.execute("PRAGMA foreign_keys=ON")
        con.executescript(sc.SCHEMA_SQL)
        con.execute("BEGIN")
        con.execute("INSERT INTO runs VALUES (?, 'teach', '', 0)", (self.run_id,))
        self._con = con
        return self

    @property
    def con(self) -> sqlite3.Connection:
        if self._con is None:
            raise InputError("MapWriter is not open; use it as a context manager")
        return self._con

    def add_vertices(self, vertices: Sequence[Vertex]) -> None:
        """Insert teach vertices (their ``run_id`` must be this writer's)."""
        for v in vertices:
            if v.run_id != self.run_id or v.kind != "teach":
                raise InputError(f"vertex {v.id} must be a teach vertex of run {self.run_id!r}")
        insert_vertices(self.con, vertices)
        self._num_vertices += len(vertices)

    def add_edges(self, edges: Sequence[Edge]) -> None:
        """Insert teach edges."""
        insert_edges(self.con, edges)

    def add_submap(
        self,
        vertex_id: int,
        points_vertex_m: np.ndarray,
        normals_vertex: np.ndarray,
        voxel_size_m: float,
    ) -> None:
        """Insert the submap of a vertex: (K, 3) points and normals in the vertex frame."""
        k = len(points_vertex_m)
        if np.shape(points_vertex_m) != (k, 3) or np.shape(normals_vertex) != (k, 3):
            raise InputError("submap points and normals must both be (K, 3)")
        self.con.execute(
            "INSERT INTO submaps VALUES (?, 'vertex', ?, ?, ?, ?)",
            (
                int(vertex_id),
                float(voxel_size_m),
                k,
                sc.points_blob(points_vertex_m),
                sc.points_blob(normals_vertex),
            ),
        )

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        assert self._tmp is not None
        con, self._con = self._con, None
        try:
            if exc_type is not None or con is None:
                return
            import virtr

            md = {
                **self._metadata,
                "schema_version": sc.SCHEMA_VERSION,
                "software_version": virtr.__version__,
                "created": utc_now(),
            }
            con.executemany(
                "INSERT INTO metadata VALUES (?, ?)",
                [(k, json.dumps(v, allow_nan=False)) for k, v in md.items()],
            )
            con.execute(
                "UPDATE runs SET created = ?, num_vertices = ? WHERE run_id = ?",
                (md["created"], self._num_vertices, self.run_id),
            )
            con.execute("COMMIT")
            bad = con.execute("PRAGMA foreign_key_check").fetchall()
            if bad:
                raise DataError(f"teach map has dangling references {bad[:5]}; this is a bug")
            con.execute("PRAGMA journal_mode=WAL")
            con.close()
            con = None
            with open(self._tmp, "rb+") as f:
                os.fsync(f.fileno())
            with sc.route_lock(self.db_path, exclusive=True):
                _settle_wal(self.db_path)
                os.replace(self._tmp, self.db_path)
            sc.fsync_dir(self.db_path.parent)
        finally:
            if con is not None:
                con.close()
            self._tmp.unlink(missing_ok=True)


def _settle_wal(db_path: Path) -> None:
    """Fold a leftover WAL of the old map into it and drop its -wal/-shm, so the new file
    (renamed over it next) never meets the old file's journal."""
    wal = db_path.with_name(db_path.name + "-wal")
    shm = db_path.with_name(db_path.name + "-shm")
    if db_path.exists() and wal.exists():
        con = sqlite3.connect(db_path, isolation_level=None)
        try:
            busy = con.execute("PRAGMA wal_checkpoint(TRUNCATE)").fetchone()[0]
        finally:
            con.close()
        if busy:
            raise DataError(f"route map {db_path} is in use; close its readers and retry")
    for p in (wal, shm):
        p.unlink(missing_ok=True)
