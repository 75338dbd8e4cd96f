"""Triangle meshes made by other tools: OBJ (with MTL and textures), GLB/glTF and PLY.

Every reader returns a :class:`MeshFile` in the file's own coordinates with one RGB colour per
vertex. Textured meshes are reduced to vertex colours: each vertex takes the texture colour at
its UV coordinate, sampled bilinearly between texel centres (OpenGL convention: u to the right,
v up, texel (i, j) centred at ((i + 0.5) / W, 1 - (j + 0.5) / H)), times the material's diffuse
/ base colour factor. Vertices on UV seams are duplicated by the loader, so each copy takes its
own side's colour. Texture images are not copied; the colour per vertex is all that SITE/recon
keeps.

glTF is Y-up by specification; with ``gltf_y_up=True`` (default) GLB/glTF coordinates are
turned Z-up, (x, y, z)_gltf -> (x, -z, y), so a Z-up scene exported with the usual +Y-up
conversion comes back as it was. OBJ and PLY are read as they are.

Example:
    >>> import numpy as np, tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> _ = (d / "t.obj").write_text("v 0 0 0\\nv 1 0 0\\nv 0 1 0\\nf 1 2 3\\n")
    >>> m = read_mesh(d / "t.obj")
    >>> m.vertices.shape, m.triangles.tolist()
    ((3, 3), [[0, 1, 2]])
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from virtr.core.errors import DataError

MESH_SUFFIXES = (".obj", ".glb", ".gltf", ".ply")
_GLTF_TO_ZUP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


@dataclass(frozen=True)
class MeshFile:
    """A triangle mesh as stored in a file, in the file's own coordinates.

    Attributes:
        vertices: (V, 3) float64.
        triangles: (F, 3) int64 vertex indices.
        vertex_colors: (V, 3) uint8 RGB (from vertex colours, textures or materials) or None.
        textured: whether any colour was sampled from a texture image.
        path: the file it came from.
    """

    vertices: np.ndarray
    triangles: np.ndarray
    vertex_colors: np.ndarray | None
    textured: bool
    path: Path


def sample_texture(image: np.ndarray, uv: np.ndarray, bilinear: bool = True) -> np.ndarray:
    """(N, C) float colours of an (H, W, C) image at (N, 2) UVs (OpenGL: v = 0 at the bottom).

    UVs wrap (repeat) outside [0, 1); bilinear interpolation between texel centres, clamped at
    the image border, or the nearest texel.
    """
    img = np.asarray(image, dtype=np.float64)
    if img.ndim == 2:
        img = img[:, :, None]
    H, W = img.shape[:2]
    uv = np.asarray(uv, dtype=np.float64)
    u = np.mod(uv[:, 0], 1.0)
    v = np.mod(uv[:, 1], 1.0)
    # continuous pixel coordinates of the sample, 0 = centre of the first texel
    x = u * W - 0.5
    y = (1.0 - v) * H - 0.5
    if not bilinear:
        xi = np.clip(np.round(x), 0, W - 1).astype(np.int64)
        yi = np.clip(np.round(y), 0, H - 1).astype(np.int64)
        return img[yi, xi]
    x = np.clip(x, 0.0, W - 1.0)
    y = np.clip(y, 0.0, H - 1.0)
    x0 = np.minimum(np.floor(x).astype(np.int64), max(W - 2, 0))
    y0 = np.minimum(np.floor(y).astype(np.int64), max(H - 2, 0))
    x1, y1 = np.minimum(x0 + 1, W - 1), np.minimum(y0 + 1, H - 1)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    top = img[y0, x0] * (1 - fx) + img[y0, x1] * fx
    bot = img[y1, x0] * (1 - fx) + img[y1, x1] * fx
    return top * (1 - fy) + bot * fy


def _material_color(material) -> tuple[np.ndarray | None, np.ndarray]:
    """(texture image (H, W, 3) uint8 or None, RGB factor in [0, 1]) of a trimesh material."""
    image = getattr(material, "image", None)  # SimpleMaterial (OBJ)
    factor = getattr(material, "diffuse", None)
    if image is None and hasattr(material, "baseColorTexture"):  # PBRMaterial (glTF)
        image = material.baseColorTexture
        factor = material.baseColorFactor
    f = np.ones(3) if factor is None else np.asarray(factor, dtype=np.float64)[:3]
    if f.max() > 1.0:
        f = f / 255.0
    if image is not None:
        image = np.asarray(image.convert("RGB"))
    return image, f


def _geometry_colors(geom, bilinear: bool) -> tuple[np.ndarray | None, bool]:
    """(V, 3) uint8 colours of one trimesh geometry and whether a texture was sampled."""
    vis = geom.visual
    kind = getattr(vis, "kind", None)
    if kind == "vertex":
        return np.asarray(vis.vertex_colors)[:, :3].astype(np.uint8), False
    if kind == "face":  # spread face colours to vertices (last face wins; rare in practice)
        c = np.zeros((len(geom.vertices), 3), np.uint8)
        c[np.asarray(geom.faces).ravel()] = np.repeat(np.asarray(vis.face_colors)[:, :3], 3, 0)
        return c, False
    material = getattr(vis, "material", None)
    if material is None:
        return None, False
    image, factor = _material_color(material)
    uv = getattr(vis, "uv", None)
    if image is not None and uv is not None and len(uv) == len(geom.vertices):
        rgb = sample_texture(image, uv, bilinear) * factor
        return np.clip(np.round(rgb), 0, 255).astype(np.uint8), True
    rgb = np.clip(np.round(factor * 255.0), 0, 255).astype(np.uint8)
    return np.tile(rgb, (len(geom.vertices), 1)), False


def _read_trimesh(path: Path, gltf_y_up: bool, bilinear: bool) -> MeshFile:
    import trimesh

    try:
        scene = trimesh.load(str(path), force="scene", process=False)
        geoms = [g for g in scene.dump() if isinstance(g, trimesh.Trimesh) and len(g.faces)]
    except Exception as exc:  # trimesh raises many kinds on corrupt input
        raise DataError(
            f"cannot read mesh {path}: {type(exc).__name__}: {exc}; the file is corrupt or not "
            f"a {path.suffix[1:].upper()} mesh, re-export it"
        ) from None
    if not geoms:
        raise DataError(f"mesh {path} holds no triangles; the file is empty or corrupt")
    verts, faces, cols, textured, n = [], [], [], False, 0
    for g in geoms:
        c, tex = _geometry_colors(g, bilinear)
        textured |= tex
        verts.append(np.asarray(g.vertices, dtype=np.float64))
        faces.append(np.asarray(g.faces, dtype=np.int64) + n)
        cols.append(c)
        n += len(g.vertices)
    colors = None
    if any(c is not None for c in cols):
        grey = np.full(3, 128, np.uint8)  # parts without colour: mid grey
        colors = np.concatenate(
            [
                c if c is not None else np.tile(grey, (len(v), 1))
                for c, v in zip(cols, verts, strict=True)
            ]
        )
    v = np.concatenate(verts)
    if gltf_y_up and path.suffix.lower() in (".glb", ".gltf"):
        v = v @ _GLTF_TO_ZUP.T
    return MeshFile(v, np.concatenate(faces), colors, textured, path)


def _read_ply_mesh(path: Path) -> MeshFile:
    from plyfile import PlyData

    from virtr.io.pointcloud import _to_u8

    try:
        ply = PlyData.read(str(path))
        vert = ply["vertex"].data
        v = np.stack([vert["x"], vert["y"], vert["z"]], axis=1).astype(np.float64)
        face = ply["face"].data
        key = "vertex_indices" if "vertex_indices" in face.dtype.names else "vertex_index"
        polys = [np.asarray(p, dtype=np.int64) for p in face[key]]
    except Exception as exc:  # plyfile raises many kinds on corrupt input
        raise DataError(
            f"cannot read mesh {path}: {type(exc).__name__}: {exc}; the file is corrupt or not "
            "a PLY mesh (with a face element), re-export it"
        ) from None
    # fan-triangulate polygons (quads from some exporters)
    tris = [
        np.stack([np.full(len(p) - 2, p[0]), p[1:-1], p[2:]], axis=1) for p in polys if len(p) >= 3
    ]
    f = np.concatenate(tris) if tris else np.zeros((0, 3), np.int64)
    names = set(vert.dtype.names or ())
    colors = None
    for ck in (
        ("red", "green", "blue"),
        ("r", "g", "b"),
        ("diffuse_red", "diffuse_green", "diffuse_blue"),
    ):
        if set(ck) <= names:
            colors = _to_u8(np.stack([vert[k] for k in ck], axis=1))
            break
    return MeshFile(v, f, colors, False, path)


def read_mesh(
    path: str | os.PathLike[str], gltf_y_up: bool = True, bilinear: bool = True
) -> MeshFile:
    """Read an OBJ (+MTL, textures), GLB/glTF or PLY triangle mesh by its suffix.

    Args:
        gltf_y_up: turn glTF's Y-up coordinates Z-up (see the module docstring).
        bilinear: bilinear texture sampling (else nearest texel).

    Raises:
        DataError: missing, unknown suffix, corrupt, empty, or bad face indices.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"mesh file {path} does not exist; check the path")
    sfx = path.suffix.lower()
    if sfx not in MESH_SUFFIXES:
        raise DataError(f"{path}: unknown mesh format {sfx!r}; give one of {MESH_SUFFIXES}")
    m = _read_ply_mesh(path) if sfx == ".ply" else _read_trimesh(path, gltf_y_up, bilinear)
    if len(m.triangles) == 0 or len(m.vertices) == 0:
        raise DataError(f"mesh {path} holds no triangles; give a triangle mesh")
    if m.triangles.min() < 0 or m.triangles.max() >= len(m.vertices):
        raise DataError(f"mesh {path} has face indices outside its {len(m.vertices)} vertices")
    if not np.all(np.isfinite(m.vertices)):
        raise DataError(f"mesh {path} has NaN or inf vertex positions")
    return m
