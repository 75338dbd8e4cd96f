"""Point cloud files made by other tools: PLY, PCD and LAS/LAZ, read into float64 arrays.

Every reader returns a :class:`CloudFile`: points in the file's own coordinates (no frame is
assumed), optional normals and colours, and the coordinate reference system when the file
carries one (LAS/LAZ headers). Coordinates stay float64 from disk to caller so georeferenced
clouds (UTM eastings of ~10^5-10^6 m) keep millimetre precision.

Example:
    >>> import numpy as np, tempfile, pathlib
    >>> p = np.array([[0.0, 1.0, 2.0], [3.0, 4.0, 5.0]])
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "c.pcd"
    >>> _ = write_pcd(path, p)
    >>> bool(np.array_equal(read_cloud(path).points, p))
    True
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from virtr.core.errors import DataError
from virtr.io.atomic import atomic_path

CLOUD_SUFFIXES = (".ply", ".pcd", ".las", ".laz")
_SH_C0 = 0.28209479177387814  # zeroth spherical-harmonic constant (Gaussian-splat PLY colour)


@dataclass(frozen=True)
class CloudFile:
    """A point cloud as stored in a file, in the file's own coordinates.

    Attributes:
        points: (N, 3) float64 coordinates (units and frame are the file's).
        normals: (N, 3) float32 normals, or None.
        colors: (N, 3) uint8 RGB, or None.
        crs_wkt: WKT of the file's coordinate reference system (LAS/LAZ header), or None.
        path: the file it came from.
    """

    points: np.ndarray
    normals: np.ndarray | None
    colors: np.ndarray | None
    crs_wkt: str | None
    path: Path


def _corrupt(path: Path, exc: BaseException, kind: str) -> DataError:
    return DataError(
        f"cannot read point cloud {path}: {type(exc).__name__}: {exc}; the file is corrupt, "
        f"truncated or not a {kind} point cloud; re-export it"
    )


def _to_u8(c: np.ndarray) -> np.ndarray:
    """(N, 3) colours of any numeric type as uint8: floats in [0, 1] or 0-255, 16-bit ints."""
    c = np.asarray(c)
    if np.issubdtype(c.dtype, np.floating):
        scale = 255.0 if (len(c) == 0 or np.nanmax(c) <= 1.0) else 1.0
        return np.clip(np.round(c * scale), 0, 255).astype(np.uint8)
    if len(c) and c.max() > 255:  # 16-bit (LAS): keep the high byte
        return (c.astype(np.uint32) >> 8).astype(np.uint8)
    return c.astype(np.uint8)


def _first(names: set[str], *options: tuple[str, str, str]) -> tuple[str, str, str] | None:
    return next((o for o in options if set(o) <= names), None)


def read_ply_cloud(path: Path) -> CloudFile:
    """PLY vertices as a cloud: x/y/z (float or double), normals nx/ny/nz or normal_x/..,
    colours red/green/blue, r/g/b or diffuse_* (uint8, uint16 or float), or Gaussian-splat
    f_dc_0..2 (colour = 0.5 + C0 * f_dc)."""
    from plyfile import PlyData

    try:
        vert = PlyData.read(str(path))["vertex"].data
        names = set(vert.dtype.names or ())
        pts = np.stack([vert["x"], vert["y"], vert["z"]], axis=1).astype(np.float64)
    except Exception as exc:  # plyfile raises many kinds on corrupt input
        raise _corrupt(path, exc, "PLY") from None
    normals = colors = None
    nk = _first(names, ("nx", "ny", "nz"), ("normal_x", "normal_y", "normal_z"))
    if nk:
        normals = np.stack([vert[k] for k in nk], axis=1).astype(np.float32)
    ck = _first(
        names,
        ("red", "green", "blue"),
        ("r", "g", "b"),
        ("diffuse_red", "diffuse_green", "diffuse_blue"),
    )
    if ck:
        colors = _to_u8(np.stack([vert[k] for k in ck], axis=1))
    elif {"f_dc_0", "f_dc_1", "f_dc_2"} <= names:
        dc = np.stack([vert[f"f_dc_{i}"] for i in range(3)], axis=1).astype(np.float64)
        colors = _to_u8(np.clip(0.5 + _SH_C0 * dc, 0.0, 1.0))
    return CloudFile(pts, normals, colors, None, path)


# -- PCD ------------------------------------------------------------------------------------

_PCD_TYPES = {
    ("F", 4): "f4",
    ("F", 8): "f8",
    ("U", 1): "u1",
    ("U", 2): "u2",
    ("U", 4): "u4",
    ("I", 1): "i1",
    ("I", 2): "i2",
    ("I", 4): "i4",
    ("U", 8): "u8",
    ("I", 8): "i8",
}


def _pcd_header(raw: bytes, path: Path) -> tuple[dict[str, list[str]], int]:
    header: dict[str, list[str]] = {}
    pos = 0
    while True:
        end = raw.find(b"\n", pos)
        if end < 0:
            raise DataError(f"{path} is not a PCD file (no DATA line in its header); re-export it")
        line = raw[pos:end].decode("ascii", errors="replace").strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, *vals = line.split()
        header[key.upper()] = vals
        if key.upper() == "DATA":
            return header, pos


def _pcd_dtype(h: dict[str, list[str]], path: Path) -> np.dtype:
    fields, sizes, types = h.get("FIELDS"), h.get("SIZE"), h.get("TYPE")
    if not fields or not sizes or not types:
        raise DataError(f"{path}: PCD header lacks FIELDS/SIZE/TYPE; re-export it")
    counts = [int(c) for c in h.get("COUNT", ["1"] * len(fields))]
    desc = []
    for i, (f, s, t, c) in enumerate(zip(fields, sizes, types, counts, strict=True)):
        code = _PCD_TYPES.get((t.upper(), int(s)))
        if code is None:
            raise DataError(f"{path}: PCD field {f} has unsupported TYPE {t} SIZE {s}")
        name = f if f != "_" else f"_pad{i}"
        desc.append((name, "<" + code) if c == 1 else (name, "<" + code, (c,)))
    return np.dtype(desc)


def read_pcd(path: Path) -> CloudFile:
    """PCD v0.7 (ascii or binary; binary_compressed through Open3D): x y z, normal_x/y/z,
    rgb/rgba (packed float or uint32); other fields (intensity, curvature) are ignored."""
    try:
        raw = path.read_bytes()
        h, start = _pcd_header(raw, path)
        dtype = _pcd_dtype(h, path)
        n = int(h.get("POINTS", [int(h["WIDTH"][0]) * int(h["HEIGHT"][0])])[0])
        mode = h["DATA"][0].lower()
        if mode == "ascii":
            flat = np.array(raw[start:].split(), dtype=np.float64)
            ncol = sum(int(np.prod(dtype[k].shape or (1,))) for k in dtype.names)
            if flat.size != n * ncol:
                raise DataError(
                    f"{path}: PCD ascii data holds {flat.size} values, header says "
                    f"{n} points x {ncol}; the file is truncated"
                )
            table = flat.reshape(n, ncol)
            data = np.empty(n, dtype=dtype)
            col = 0
            for k in dtype.names:
                w = int(np.prod(dtype[k].shape or (1,)))
                v = table[:, col : col + w]
                if k in ("rgb", "rgba") and dtype[k].kind == "f":  # packed float, bit-exact
                    v = v.astype(np.float32)
                data[k] = v[:, 0] if w == 1 else v
                col += w
        elif mode == "binary":
            if len(raw) - start < n * dtype.itemsize:
                raise DataError(
                    f"{path}: PCD binary data is shorter than {n} points; the file "
                    "is truncated, re-export it"
                )
            data = np.frombuffer(raw, dtype=dtype, count=n, offset=start)
        elif mode == "binary_compressed":
            return _read_pcd_open3d(path)
        else:
            raise DataError(f"{path}: unknown PCD DATA mode {mode!r}")
    except DataError:
        raise
    except Exception as exc:
        raise _corrupt(path, exc, "PCD") from None
    names = set(dtype.names)
    if not {"x", "y", "z"} <= names:
        raise DataError(f"{path}: PCD file has no x y z fields")
    pts = np.stack([data["x"], data["y"], data["z"]], axis=1).astype(np.float64)
    normals = colors = None
    if {"normal_x", "normal_y", "normal_z"} <= names:
        normals = np.stack([data[k] for k in ("normal_x", "normal_y", "normal_z")], axis=1)
        normals = normals.astype(np.float32)
    ck = "rgb" if "rgb" in names else ("rgba" if "rgba" in names else None)
    if ck:
        packed = np.ascontiguousarray(data[ck]).view(np.uint32)
        colors = np.stack([(packed >> 16) & 255, (packed >> 8) & 255, packed & 255], axis=1)
        colors = colors.astype(np.uint8)
    return CloudFile(pts, normals, colors, None, path)


def _read_pcd_open3d(path: Path) -> CloudFile:
    import open3d as o3d

    pcd = o3d.io.read_point_cloud(str(path), format="pcd")
    if len(pcd.points) == 0:
        raise DataError(f"{path}: Open3D read no points from this compressed PCD; re-export it")
    normals = np.asarray(pcd.normals, np.float32) if pcd.has_normals() else None
    colors = _to_u8(np.asarray(pcd.colors)) if pcd.has_colors() else None
    return CloudFile(np.asarray(pcd.points, np.float64), normals, colors, None, path)


def write_pcd(
    path: str | os.PathLike[str],
    points: np.ndarray,
    normals: np.ndarray | None = None,
    colors: np.ndarray | None = None,
    binary: bool = True,
) -> Path:
    """Write a PCD v0.7 cloud atomically: x y z as float64 (F 8), [normal_x/y/z F 4],
    [rgb packed as F 4], binary or ascii."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise DataError(f"points must be (N, 3), got {p.shape}")
    desc = [("x", "<f8"), ("y", "<f8"), ("z", "<f8")]
    if normals is not None:
        desc += [("normal_x", "<f4"), ("normal_y", "<f4"), ("normal_z", "<f4")]
    if colors is not None:
        desc += [("rgb", "<f4")]
    data = np.empty(len(p), dtype=desc)
    data["x"], data["y"], data["z"] = p.T
    if normals is not None:
        data["normal_x"], data["normal_y"], data["normal_z"] = np.asarray(normals, np.float32).T
    if colors is not None:
        c = np.asarray(colors, dtype=np.uint32)
        data["rgb"] = ((c[:, 0] << 16) | (c[:, 1] << 8) | c[:, 2]).view(np.float32)
    names = [d[0] for d in desc]
    sizes = [d[1][-1] for d in desc]
    types = ["F"] * len(desc)
    header = (
        "# .PCD v0.7 - Point Cloud Data file format (virtr)\nVERSION 0.7\n"
        f"FIELDS {' '.join(names)}\nSIZE {' '.join(sizes)}\nTYPE {' '.join(types)}\n"
        f"COUNT {' '.join(['1'] * len(desc))}\nWIDTH {len(p)}\nHEIGHT 1\n"
        f"VIEWPOINT 0 0 0 1 0 0 0\nPOINTS {len(p)}\nDATA {'binary' if binary else 'ascii'}\n"
    )
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        f.write(header.encode("ascii"))
        if binary:
            f.write(data.tobytes())
        else:
            for row in data:
                vals = [repr(float(row[k])) for k in names if k != "rgb"]
                if colors is not None:
                    vals.append(repr(float(row["rgb"])))
                f.write((" ".join(vals) + "\n").encode("ascii"))
    return Path(path)


# -- LAS / LAZ ------------------------------------------------------------------------------


def read_las(path: Path) -> CloudFile:
    """LAS/LAZ (laspy; LAZ through the lazrs backend): scaled x y z as float64, 16- or 8-bit
    RGB when the point format has it, and the CRS from the header's WKT or GeoTIFF keys."""
    try:
        import laspy
    except ImportError:  # pragma: no cover - laspy is a dependency
        raise DataError(
            "reading LAS/LAZ needs laspy and lazrs: pip install 'laspy[lazrs]'"
        ) from None
    try:
        las = laspy.read(str(path))
        pts = np.stack([np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)], axis=1)
        pts = pts.astype(np.float64)
        dims = set(las.point_format.dimension_names)
        colors = None
        if {"red", "green", "blue"} <= dims:
            colors = _to_u8(np.stack([las.red, las.green, las.blue], axis=1))
        crs = las.header.parse_crs()
    except Exception as exc:  # laspy raises LaspyException, ValueError, lazrs errors...
        raise _corrupt(path, exc, "LAS/LAZ") from None
    return CloudFile(pts, None, colors, crs.to_wkt() if crs is not None else None, path)


def write_las(
    path: str | os.PathLike[str],
    points: np.ndarray,
    colors: np.ndarray | None = None,
    crs: str | None = None,
    scale_m: float = 0.001,
) -> Path:
    """Write a LAS 1.4 (``.laz`` suffix: compressed) cloud atomically with a CRS WKT, for tests
    and exchange. Coordinates are quantised to ``scale_m``."""
    import laspy
    import pyproj

    p = np.asarray(points, dtype=np.float64)
    header = laspy.LasHeader(point_format=7 if colors is not None else 6, version="1.4")
    header.scales = np.full(3, scale_m)
    header.offsets = np.floor(p.min(axis=0))
    if crs is not None:
        header.add_crs(pyproj.CRS.from_user_input(crs))
    las = laspy.LasData(header)
    las.x, las.y, las.z = p[:, 0], p[:, 1], p[:, 2]
    if colors is not None:
        c = np.asarray(colors, dtype=np.uint16) * 257  # 8 -> 16 bit
        las.red, las.green, las.blue = c[:, 0], c[:, 1], c[:, 2]
    with atomic_path(path) as tmp:
        las.write(str(tmp))
    return Path(path)


def read_cloud(path: str | os.PathLike[str]) -> CloudFile:
    """Read a PLY, PCD, LAS or LAZ point cloud by its suffix.

    Raises:
        DataError: missing, unknown suffix, corrupt, or empty (the message names the file).
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"point cloud {path} does not exist; check the path")
    sfx = path.suffix.lower()
    readers = {".ply": read_ply_cloud, ".pcd": read_pcd, ".las": read_las, ".laz": read_las}
    if sfx not in readers:
        raise DataError(f"{path}: unknown point cloud format {sfx!r}; give one of {CLOUD_SUFFIXES}")
    cloud = readers[sfx](path)
    if len(cloud.points) == 0:
        raise DataError(f"point cloud {path} holds no points")
    keep = np.all(np.isfinite(cloud.points), axis=1)
    if not keep.all():  # NaN padding of organised clouds: drop it
        n, c = cloud.normals, cloud.colors
        cloud = CloudFile(
            cloud.points[keep],
            None if n is None else n[keep],
            None if c is None else c[keep],
            cloud.crs_wkt,
            path,
        )
        if len(cloud.points) == 0:
            raise DataError(f"point cloud {path} holds only NaN/inf points")
    return cloud
