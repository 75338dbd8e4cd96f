"""Binary PLY triangle meshes with per-vertex colour and per-face semantic label (plyfile)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from virtr.core.errors import DataError
from virtr.io.atomic import atomic_path


def write_mesh_ply(
    path: str | os.PathLike[str],
    vertices_m: np.ndarray,
    triangles: np.ndarray,
    vertex_colors: np.ndarray | None = None,
    triangle_labels: np.ndarray | None = None,
) -> Path:
    """Write a triangle mesh as binary little-endian PLY, atomically.

    Written with numpy record arrays (a list property of fixed length 3), so a million
    triangles take well under a second; any PLY reader (plyfile, Open3D, MeshLab) reads it.

    Args:
        vertices_m: (V, 3) float positions in metres (stored as float32: callers keep
            coordinates local, within a few km, so float32 keeps ~mm precision).
        triangles: (F, 3) vertex indices.
        vertex_colors: (V, 3) uint8 RGB or None.
        triangle_labels: (F,) uint8 semantic labels or None (face property ``label``).
    """
    v = np.asarray(vertices_m, dtype=np.float64)
    f = np.asarray(triangles, dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
        raise DataError(
            f"mesh must be (V, 3) vertices and (F, 3) triangles, got {v.shape}, {f.shape}"
        )
    vdtype = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    header = [
        "ply",
        "format binary_little_endian 1.0",
        "comment written by virtr",
        f"element vertex {len(v)}",
        "property float x",
        "property float y",
        "property float z",
    ]
    if vertex_colors is not None:
        vdtype += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
        header += ["property uchar red", "property uchar green", "property uchar blue"]
    vert = np.empty(len(v), dtype=vdtype)
    vert["x"], vert["y"], vert["z"] = v[:, 0], v[:, 1], v[:, 2]
    if vertex_colors is not None:
        c = np.asarray(vertex_colors, dtype=np.uint8)
        vert["red"], vert["green"], vert["blue"] = c[:, 0], c[:, 1], c[:, 2]
    fdtype = [("n", "u1"), ("vertex_indices", "<i4", (3,))]
    header += [f"element face {len(f)}", "property list uchar int vertex_indices"]
    if triangle_labels is not None:
        fdtype.append(("label", "u1"))
        header.append("property uchar label")
    header.append("end_header")
    face = np.empty(len(f), dtype=fdtype)
    face["n"] = 3
    face["vertex_indices"] = f.astype(np.int32)
    if triangle_labels is not None:
        face["label"] = np.asarray(triangle_labels, dtype=np.uint8)
    with atomic_path(path) as tmp, open(tmp, "wb") as out:
        out.write(("\n".join(header) + "\n").encode("ascii"))
        out.write(vert.tobytes())
        out.write(face.tobytes())
    return Path(path)


def read_mesh_ply(
    path: str | os.PathLike[str],
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Read a PLY triangle mesh.

    Returns:
        vertices_m (V, 3) float64, triangles (F, 3) int32, vertex_colors (V, 3) uint8 or None,
        triangle_labels (F,) uint8 or None.

    Raises:
        DataError: the file is missing, not a PLY, truncated, or not a triangle mesh.
    """
    from plyfile import PlyData

    path = Path(path)
    if not path.is_file():
        raise DataError(f"mesh file {path} does not exist; check the path or regenerate it")
    try:
        try:  # fast path: all faces are triangles, read as a fixed-size array
            ply = PlyData.read(str(path), known_list_len={"face": {"vertex_indices": 3}})
            face = ply["face"].data
            f = np.asarray(face["vertex_indices"]).astype(np.int32).reshape(-1, 3)
        except Exception:  # mixed polygons or another list name: the general reader decides
            ply = PlyData.read(str(path))
            face = ply["face"].data
            f = np.stack([np.asarray(x) for x in face["vertex_indices"]]).astype(np.int32)
        vert = ply["vertex"].data
        v = np.stack([vert["x"], vert["y"], vert["z"]], axis=1).astype(np.float64)
    except Exception as exc:  # plyfile raises many kinds on corrupt input
        raise DataError(
            f"cannot read mesh {path}: {type(exc).__name__}: {exc}; the file is corrupt or not "
            "a PLY triangle mesh, regenerate it"
        ) from None
    if f.ndim != 2 or f.shape[1] != 3:
        raise DataError(f"mesh {path} has non-triangle faces; triangulate it first")
    if len(v) == 0 or f.min(initial=0) < 0 or f.max(initial=0) >= len(v):
        raise DataError(f"mesh {path} has face indices outside its {len(v)} vertices")
    if not np.all(np.isfinite(v)):
        raise DataError(f"mesh {path} has NaN or inf vertex positions")
    names = vert.dtype.names or ()
    colors = None
    if {"red", "green", "blue"} <= set(names):
        colors = np.stack([vert["red"], vert["green"], vert["blue"]], axis=1).astype(np.uint8)
    labels = None
    if "label" in (face.dtype.names or ()):
        labels = np.asarray(face["label"], dtype=np.uint8)
    return v, f, colors, labels


def write_cloud_ply(
    path: str | os.PathLike[str],
    points_m: np.ndarray,
    normals: np.ndarray | None = None,
    colors: np.ndarray | None = None,
) -> Path:
    """Write a point cloud as binary PLY (x y z [nx ny nz] [red green blue]), atomically.

    Args:
        points_m: (N, 3) positions, metres (stored float32: keep coordinates local).
        normals: (N, 3) unit normals or None.
        colors: (N, 3) uint8 RGB or None.
    """
    from plyfile import PlyData, PlyElement

    p = np.asarray(points_m, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise DataError(f"points must be (N, 3), got {p.shape}")
    dtype = [("x", "f4"), ("y", "f4"), ("z", "f4")]
    if normals is not None:
        dtype += [("nx", "f4"), ("ny", "f4"), ("nz", "f4")]
    if colors is not None:
        dtype += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    vert = np.empty(len(p), dtype=dtype)
    vert["x"], vert["y"], vert["z"] = p.T
    if normals is not None:
        vert["nx"], vert["ny"], vert["nz"] = np.asarray(normals, dtype=np.float32).T
    if colors is not None:
        vert["red"], vert["green"], vert["blue"] = np.asarray(colors, dtype=np.uint8).T
    with atomic_path(path) as tmp:
        PlyData([PlyElement.describe(vert, "vertex")], text=False).write(str(tmp))
    return Path(path)


def read_cloud_ply(
    path: str | os.PathLike[str],
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Read a PLY point cloud: points (N, 3) float64, normals (N, 3) or None, colours or None.

    Raises:
        DataError: missing, corrupt, or without x/y/z vertex properties.
    """
    from plyfile import PlyData

    path = Path(path)
    if not path.is_file():
        raise DataError(f"point cloud {path} does not exist; check the path")
    try:
        vert = PlyData.read(str(path))["vertex"].data
        names = set(vert.dtype.names or ())
        pts = np.stack([vert["x"], vert["y"], vert["z"]], axis=1).astype(np.float64)
    except Exception as exc:  # plyfile raises many kinds on corrupt input
        raise DataError(
            f"cannot read point cloud {path}: {type(exc).__name__}: {exc}; the file is corrupt "
            "or not a PLY point cloud"
        ) from None
    normals = None
    if {"nx", "ny", "nz"} <= names:
        normals = np.stack([vert["nx"], vert["ny"], vert["nz"]], axis=1).astype(np.float32)
    colors = None
    if {"red", "green", "blue"} <= names:
        colors = np.stack([vert["red"], vert["green"], vert["blue"]], axis=1).astype(np.uint8)
    return pts, normals, colors
