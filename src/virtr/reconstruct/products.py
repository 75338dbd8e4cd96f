"""The products of a reconstruction in SITE/recon/, shared by every dense backend.

Layout written by :func:`write_recon` (the whole folder atomically: a reader sees the previous
complete reconstruction or the new one)::

    SITE/recon/cloud.ply        x y z nx ny nz red green blue, site ENU frame, metres
    SITE/recon/mesh.ply         triangle mesh with vertex colours (when the backend made one)
    SITE/recon/heightfield.npz  DSM (surface_z_m), ground estimate (ground_z_m), coverage
                                (cells holding points),
                                in the same format as SITE/truth/heightfield.npz
    SITE/recon/orthophoto.png   top-down colour, RGBA (alpha 0 = no data), north up
    SITE/recon/orthophoto.pgw   its world file (pixel size and the map-frame centre of pixel 0,0)
    SITE/recon/recon.json       backend, provenance, figures, SHA-256 of cloud.ply
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from virtr.core.errors import DataError, InputError
from virtr.io.atomic import atomic_dir, sha256_file, write_json, write_npz
from virtr.io.ply import read_cloud_ply, read_mesh_ply, write_cloud_ply, write_mesh_ply
from virtr.world.model import Heightfield

RECON_FORMAT = "virtr.recon/1"


@dataclass(frozen=True)
class ReconMesh:
    """A reconstructed triangle mesh in the site frame: (V, 3) metres, (F, 3), (V, 3) uint8."""

    vertices_m: np.ndarray
    triangles: np.ndarray
    vertex_colors: np.ndarray | None = None


@dataclass(frozen=True)
class Reconstruction:
    """A dense reconstruction in the site's map frame (local ENU, metres).

    Attributes:
        points_m: (N, 3) float64 cloud.
        normals: (N, 3) float32 unit normals, or None (estimated on write).
        colors: (N, 3) uint8 RGB, or None.
        mesh: optional mesh.
        backend: name of the backend that made it (``model``, ``mvs``, ``import``, ...).
        provenance: JSON-ready facts (inputs, parameters, seeds).
    """

    points_m: np.ndarray
    normals: np.ndarray | None = None
    colors: np.ndarray | None = None
    mesh: ReconMesh | None = None
    backend: str = "unknown"
    provenance: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        p = np.asarray(self.points_m)
        if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0:
            raise InputError(f"a reconstruction needs (N, 3) points with N > 0, got {p.shape}")
        if not np.all(np.isfinite(p)):
            raise InputError("the reconstructed cloud contains NaN or inf points")
        for name in ("normals", "colors"):
            a = getattr(self, name)
            if a is not None and np.shape(a) != p.shape:
                raise InputError(f"Reconstruction.{name} must be (N, 3) like points_m")


def estimate_normals(points_m: np.ndarray, radius_m: float = 1.0, max_nn: int = 30) -> np.ndarray:
    """(N, 3) float32 normals by local PCA (Open3D), oriented towards +z (seen from the air)."""
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points_m, np.float64)))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=radius_m, max_nn=max_nn))
    n = np.asarray(pcd.normals, dtype=np.float32)
    n[n[:, 2] < 0] *= -1.0
    return n


def _fill_nearest(grid: np.ndarray, valid: np.ndarray) -> np.ndarray:
    from scipy import ndimage

    if valid.all():
        return grid
    _, (ri, ci) = ndimage.distance_transform_edt(~valid, return_indices=True)
    return grid[ri, ci]


def _cell_median(cell: np.ndarray, z: np.ndarray, n_cells: int) -> np.ndarray:
    """(n_cells,) median z of the points in each cell (NaN where a cell has none)."""
    order = np.lexsort((z, cell))
    c, zs = cell[order], z[order]
    starts = np.flatnonzero(np.concatenate([[True], c[1:] != c[:-1]]))
    counts = np.diff(np.append(starts, len(c)))
    lo = zs[starts + (counts - 1) // 2]
    hi = zs[starts + counts // 2]
    out = np.full(n_cells, np.nan)
    out[c[starts]] = (lo + hi) / 2.0
    return out


def rasterize(
    points_m: np.ndarray,
    colors: np.ndarray | None,
    resolution_m: float = 0.2,
    extent_xy_m: np.ndarray | None = None,
    ground_window_m: float = 30.0,
    ground_tolerance_m: float = 0.2,
) -> tuple[Heightfield, np.ndarray, np.ndarray]:
    """DSM, ground estimate, coverage and orthophoto of a cloud on a regular grid.

    The recipe, robust to reconstruction noise:

    1. DSM: the median height of the points in each cell, then a 3 x 3 median filter; cells
       without points take the nearest cell's value.
    2. Ground: a grey opening of the DSM with a ``ground_window_m`` window removes objects
       narrower than it; cells whose DSM lies within ``ground_tolerance_m`` of the opening are
       ground and keep their DSM height, the others take the nearest ground cell's height;
       the result is smoothed over 1 m and never lies above the DSM.

    Returns:
        heightfield, coverage (H, W) bool, orthophoto (H, W, 4) uint8 RGBA (row 0 = min y;
        each cell shows the colour of its highest point).
    """
    from scipy import ndimage

    if not resolution_m > 0:
        raise InputError(f"DSM resolution must be > 0 m, got {resolution_m}")
    p = np.asarray(points_m, dtype=np.float64)
    lo = p[:, :2].min(axis=0) if extent_xy_m is None else np.asarray(extent_xy_m[:2], float)
    hi = p[:, :2].max(axis=0) if extent_xy_m is None else np.asarray(extent_xy_m[2:], float)
    W = int(np.floor((hi[0] - lo[0]) / resolution_m)) + 1
    H = int(np.floor((hi[1] - lo[1]) / resolution_m)) + 1
    if W < 2 or H < 2:
        raise InputError("the cloud covers less than 2 x 2 DSM cells; lower the resolution")
    c = np.round((p[:, 0] - lo[0]) / resolution_m).astype(np.int64)
    r = np.round((p[:, 1] - lo[1]) / resolution_m).astype(np.int64)
    keep = (c >= 0) & (c < W) & (r >= 0) & (r < H)
    if not keep.any():
        raise InputError("no point of the cloud falls inside the DSM extent")
    c, r, z = c[keep], r[keep], p[keep, 2]
    cell = r * W + c
    med = _cell_median(cell, z, H * W).reshape(H, W)
    coverage = np.isfinite(med)
    surface = ndimage.median_filter(_fill_nearest(med, coverage), size=3)
    win = max(3, int(round(ground_window_m / resolution_m)) | 1)
    opened = ndimage.grey_opening(surface, size=(win, win))
    is_ground = surface - opened < ground_tolerance_m
    ground = _fill_nearest(surface, is_ground) if is_ground.any() else opened
    ground = ndimage.uniform_filter(ground, size=max(1, int(round(1.0 / resolution_m))))
    ground = np.minimum(ground, surface)
    ortho = np.zeros((H * W, 4), dtype=np.uint8)
    if colors is not None:
        # The colour of the highest point of each cell: sort by z so later (higher) writes win.
        order = np.argsort(z, kind="stable")
        ortho[cell[order], :3] = np.asarray(colors)[keep][order]
        ortho[cell, 3] = 255
    hf = Heightfield(lo.copy(), float(resolution_m), ground, surface)
    return hf, coverage, ortho.reshape(H, W, 4)


def write_recon(
    site_dir: str | os.PathLike[str],
    recon: Reconstruction,
    figures: dict[str, Any] | None = None,
    dsm_resolution_m: float = 0.2,
    extent_xy_m: np.ndarray | None = None,
) -> Path:
    """Write all products of ``recon`` into ``SITE/recon`` atomically; returns the folder.

    Normals are estimated when the reconstruction has none. ``figures`` go into recon.json.
    """
    from PIL import Image

    site = Path(site_dir)
    normals = recon.normals
    if normals is None:
        normals = estimate_normals(recon.points_m)
    hf, coverage, ortho = rasterize(recon.points_m, recon.colors, dsm_resolution_m, extent_xy_m)
    out = site / "recon"
    with atomic_dir(out) as tmp:
        write_cloud_ply(tmp / "cloud.ply", recon.points_m, normals, recon.colors)
        if recon.mesh is not None:
            m = recon.mesh
            write_mesh_ply(tmp / "mesh.ply", m.vertices_m, m.triangles, m.vertex_colors)
        write_npz(
            tmp / "heightfield.npz",
            origin_xy_m=hf.origin_xy_m,
            resolution_m=np.float64(hf.resolution_m),
            ground_z_m=hf.ground_z_m,
            surface_z_m=hf.surface_z_m,
            coverage=coverage,
        )
        # PNG rows run top (north) to bottom: flip the grid whose row 0 is the southern edge.
        Image.fromarray(ortho[::-1], mode="RGBA").save(tmp / "orthophoto.png")
        res, (x0, y0) = hf.resolution_m, hf.origin_xy_m
        y_top = y0 + (hf.shape[0] - 1) * res
        (tmp / "orthophoto.pgw").write_text(f"{res}\n0.0\n0.0\n{-res}\n{x0}\n{y_top}\n")
        write_json(
            tmp / "recon.json",
            {
                "format": RECON_FORMAT,
                "backend": recon.backend,
                "frame": "site map frame: local ENU at site.json's geo origin, metres",
                "num_points": len(recon.points_m),
                "has_mesh": recon.mesh is not None,
                "dsm_resolution_m": hf.resolution_m,
                "provenance": recon.provenance,
                "figures": figures or {},
                "sha256": {"cloud.ply": sha256_file(tmp / "cloud.ply")},
            },
        )
    return out


@dataclass(frozen=True)
class LoadedRecon:
    """A reconstruction read back from SITE/recon: the cloud, mesh, DSM and metadata."""

    recon: Reconstruction
    heightfield: Heightfield
    coverage: np.ndarray
    meta: dict[str, Any]


def load_recon(site_dir: str | os.PathLike[str], verify: bool = True) -> LoadedRecon:
    """Read ``SITE/recon``; ``verify`` checks cloud.ply against the hash in recon.json.

    Raises:
        DataError: missing or corrupt products (the message names the file and what to do).
    """
    rdir = Path(site_dir) / "recon"
    hint = "run `virtr reconstruct --site SITE --backend ...` first"
    jpath = rdir / "recon.json"
    if not jpath.is_file():
        raise DataError(f"{rdir} holds no reconstruction (no recon.json); {hint}")
    try:
        meta = json.loads(jpath.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise DataError(f"cannot read {jpath}: {exc}; {hint}") from None
    if meta.get("format") != RECON_FORMAT:
        raise DataError(f"{jpath} is not a virtr reconstruction ({RECON_FORMAT}); {hint}")
    cloud = rdir / "cloud.ply"
    if verify and sha256_file(cloud) != meta.get("sha256", {}).get("cloud.ply"):
        raise DataError(f"{cloud} does not match {jpath} (modified or corrupt); {hint}")
    pts, normals, colors = read_cloud_ply(cloud)
    mesh = None
    if (rdir / "mesh.ply").is_file():
        v, f, c, _ = read_mesh_ply(rdir / "mesh.ply")
        mesh = ReconMesh(v, f, c)
    try:
        with np.load(rdir / "heightfield.npz") as z:
            hf = Heightfield(
                np.asarray(z["origin_xy_m"], float), float(z["resolution_m"]),
                z["ground_z_m"], z["surface_z_m"],
            )  # fmt: skip
            coverage = z["coverage"]
    except Exception as exc:  # zip / key errors of a corrupt file
        raise DataError(f"cannot read {rdir / 'heightfield.npz'}: {exc}; {hint}") from None
    recon = Reconstruction(pts, normals, colors, mesh, meta.get("backend", "unknown"),
                           meta.get("provenance", {}))  # fmt: skip
    return LoadedRecon(recon, hf, coverage, meta)
