"""A small twin site for the teach tests: a coarse parking world and a fast reconstruction.

The reconstruction is the truth heightfield's top surface sampled on its grid (what a perfect
nadir survey would see), with a square hole where nothing was reconstructed, written through
:func:`virtr.reconstruct.products.write_recon`. Building it takes ~2 s.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from virtr.reconstruct.products import Reconstruction, write_recon
from virtr.world import WorldConfig, build_world, place_markers, save_world

CONFIG = WorldConfig(ground_spacing_m=2.0, heightfield_resolution_m=0.5, facade_cell_m=2.0)
HOLE_XY_M = (-60.0, -60.0, -40.0, -40.0)
"""xmin, ymin, xmax, ymax of the square left out of the reconstruction, metres."""


def build_site(site: Path, preset: str = "parking") -> Path:
    """Write SITE/truth (with markers 1 m left of the default route) and SITE/recon."""
    world = place_markers(build_world(preset, 0, CONFIG), lateral_offset_m=1.0, spacing_m=25.0)
    save_world(world, site)
    hf = world.heightfield
    H, W = hf.shape
    gx, gy = np.meshgrid(np.arange(W), np.arange(H))
    x = hf.origin_xy_m[0] + gx * hf.resolution_m
    y = hf.origin_xy_m[1] + gy * hf.resolution_m
    x0, y0, x1, y1 = HOLE_XY_M
    keep = ~((x >= x0) & (x <= x1) & (y >= y0) & (y <= y1))
    pts = np.column_stack([x[keep], y[keep], np.asarray(hf.surface_z_m)[keep]])
    normals = np.tile(np.array([0.0, 0.0, 1.0], np.float32), (len(pts), 1))
    recon = Reconstruction(pts, normals=normals, backend="test-truth-dsm")
    write_recon(site, recon, dsm_resolution_m=hf.resolution_m, extent_xy_m=hf.extent_xy_m)
    return site
