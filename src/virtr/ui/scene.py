"""What the page draws: the reconstruction's mesh (decimated for display), orthophoto, marks.

The display mesh is ``SITE/recon/mesh.ply`` (vertex colours; without them the orthophoto's
colour at each vertex), or a grid mesh of the DSM when the backend made no mesh; above
``max_triangles`` it is decimated with quadric error (Open3D). It goes to the page as one
binary blob (:func:`pack_mesh`, little-endian)::

    b"VTRM" | uint32 version=1 | uint32 V | uint32 F |
    float32 positions (V, 3) map frame, metres | uint8 colours (V, 3) RGB, padded to 4 bytes |
    uint32 triangle indices (F, 3)
"""

from __future__ import annotations

import struct
import time
from dataclasses import dataclass

import numpy as np

from virtr.core.errors import DataError
from virtr.io.meshops import grid_mesh, orthophoto_colors, simplify_mesh
from virtr.io.orthophoto import Orthophoto, load_orthophoto
from virtr.world.model import Heightfield

__all__ = [
    "DisplayMesh",
    "Orthophoto",
    "display_mesh",
    "load_orthophoto",
    "pack_mesh",
    "unpack_mesh",
]

MESH_MAGIC = b"VTRM"


@dataclass(frozen=True)
class DisplayMesh:
    """The mesh as drawn: (V, 3) float32 metres, (F, 3) uint32, (V, 3) uint8, and its story."""

    vertices_m: np.ndarray
    triangles: np.ndarray
    colors: np.ndarray
    source: str
    source_triangles: int
    prepare_s: float


def display_mesh(
    mesh: tuple[np.ndarray, np.ndarray, np.ndarray | None] | None,
    heightfield: Heightfield,
    ortho: Orthophoto | None,
    max_triangles: int,
) -> DisplayMesh:
    """The display mesh (module docstring).

    Args:
        mesh: (vertices (V, 3) m, triangles (F, 3), colours (V, 3) uint8 or None) of
            ``SITE/recon/mesh.ply``, or None to mesh the DSM instead.
        heightfield: the reconstruction's DSM (used without a mesh).
        ortho: colours for a mesh without any.
        max_triangles: decimation target.
    """
    t0 = time.perf_counter()
    if mesh is not None:
        v, f, c = mesh
        source = "SITE/recon/mesh.ply"
    else:
        H, W = heightfield.shape
        stride = max(1, int(np.ceil(np.sqrt(2.0 * H * W / max_triangles))))
        v, f = grid_mesh(heightfield.origin_xy_m, heightfield.resolution_m,
                         heightfield.surface_z_m, stride)  # fmt: skip
        c, source = None, f"grid of SITE/recon/heightfield.npz (stride {stride})"
    n_src = len(f)
    v, f, c = simplify_mesh(v, f, c, max_triangles)
    if c is None:
        if ortho is not None:
            c = orthophoto_colors(v[:, :2], ortho.rgba, ortho.x0_m, ortho.y_top_m, ortho.res_m)
        else:
            z = v[:, 2]
            g = (60 + 180 * (z - z.min()) / max(float(np.ptp(z)), 1e-6)).astype(np.uint8)
            c = np.repeat(g[:, None], 3, axis=1)
    return DisplayMesh(v.astype(np.float32), f.astype(np.uint32), np.asarray(c, np.uint8),
                       source, n_src, time.perf_counter() - t0)  # fmt: skip


def pack_mesh(m: DisplayMesh) -> bytes:
    """The binary blob of the module docstring."""
    nv, nf = len(m.vertices_m), len(m.triangles)
    col = np.ascontiguousarray(m.colors, dtype=np.uint8).tobytes()
    col += b"\0" * (-len(col) % 4)
    return b"".join([
        MESH_MAGIC, struct.pack("<III", 1, nv, nf),
        np.ascontiguousarray(m.vertices_m, dtype="<f4").tobytes(), col,
        np.ascontiguousarray(m.triangles, dtype="<u4").tobytes(),
    ])  # fmt: skip


def unpack_mesh(blob: bytes) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of :func:`pack_mesh`: vertices (V, 3), colours (V, 3), triangles (F, 3)."""
    if blob[:4] != MESH_MAGIC:
        raise DataError("not a virtr display mesh (bad magic)")
    _, nv, nf = struct.unpack("<III", blob[4:16])
    o = 16
    v = np.frombuffer(blob, "<f4", nv * 3, o).reshape(nv, 3)
    o += nv * 12
    c = np.frombuffer(blob, np.uint8, nv * 3, o).reshape(nv, 3)
    o += nv * 3 + (-nv * 3 % 4)
    f = np.frombuffer(blob, "<u4", nf * 3, o).reshape(nf, 3)
    return v, c, f
