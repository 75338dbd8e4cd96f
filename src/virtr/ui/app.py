"""Assemble the teach app of a site: reconstruction, marks, display mesh, session, server.

Example (serves until interrupted)::

    app = build_drive_app("SITE", "r1")
    app.serve(ready=lambda url: print("open", url))
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Any

import numpy as np

from virtr.ui.config import DriveConfig, ServerConfig
from virtr.ui.scene import DisplayMesh, Orthophoto, display_mesh, load_orthophoto
from virtr.ui.server import DriveApp
from virtr.ui.session import TeachSession

CACHE_DIR = "cache/ui"
"""Display meshes are cached in ``SITE/cache/ui`` (keyed by recon.json and the budget)."""


def _cached_display_mesh(
    site: Path, recon: Any, ortho: Orthophoto | None, budget: int
) -> DisplayMesh:
    """:func:`display_mesh` of the site's reconstruction, decimated once per reconstruction.

    The cache file is named by the SHA-256 of ``recon.json`` (which holds the cloud's hash and
    changes with every reconstruction), mesh.ply's size and time, and the triangle budget; a
    bad file is rebuilt.
    """
    import hashlib

    from virtr.io.atomic import write_npz

    rdir = site / "recon"
    stamp = [(p.stat().st_size, p.stat().st_mtime_ns) for p in (rdir / "mesh.ply",) if p.is_file()]
    key = hashlib.sha256((rdir / "recon.json").read_bytes() + f"|{budget}|{stamp}|1".encode())
    path = site / CACHE_DIR / f"display_mesh_{key.hexdigest()[:20]}.npz"
    if path.is_file():
        try:
            with np.load(path) as z:
                return DisplayMesh(z["v"], z["f"], z["c"], str(z["source"]) + " (cached)",
                                   int(z["n_src"]), 0.0)  # fmt: skip
        except (OSError, KeyError, ValueError):
            pass
    m = recon.recon.mesh
    mesh = display_mesh(None if m is None else (m.vertices_m, m.triangles, m.vertex_colors),
                        recon.heightfield, ortho, budget)  # fmt: skip
    with contextlib.suppress(OSError):  # a read-only site still serves, only slower to start
        write_npz(path, v=mesh.vertices_m, f=mesh.triangles, c=mesh.colors,
                  source=np.array(mesh.source), n_src=np.int64(mesh.source_triangles))  # fmt: skip
    return mesh


def build_drive_app(
    site_dir: str | os.PathLike[str],
    route_name: str,
    drive: DriveConfig | None = None,
    server: ServerConfig | None = None,
    start_pose: tuple[float, float, float] | None = None,
    marks: np.ndarray | str | os.PathLike[str] | None = None,
    resume_draft: bool = False,
) -> DriveApp:
    """The app for ``SITE`` with route ``route_name`` as the default name.

    Args:
        drive: rates and limits of the session; server: bind address, token, bounds.
        start_pose: (x m, y m, yaw rad); None: the twin's default route start or the centre.
        marks: ground marks (file or (M, 2|3) array); None: the twin's markers if any.
        resume_draft: reload ``SITE/routes/<route_name>/draft_teach_path.csv`` if present.

    Raises:
        DataError: no reconstruction in ``SITE/recon`` (run ``virtr reconstruct``).
        ConfigError: a bad bind address / token (see :class:`ServerConfig`).
    """
    from virtr.reconstruct.products import load_recon
    from virtr.teach.ruler import load_marks

    site = Path(site_dir)
    server = server or ServerConfig()
    recon = load_recon(site, verify=False)
    mk = load_marks(site, marks)
    session = TeachSession(site, recon.heightfield, recon.coverage, route_name, mk, drive,
                           start_pose, recon.meta.get("backend", "unknown"))  # fmt: skip
    if resume_draft:
        session.resume_draft()
    ortho = load_orthophoto(site / "recon")
    mesh = _cached_display_mesh(site, recon, ortho, server.display_max_triangles)
    hf = recon.heightfield
    info = {
        "site": site.name,
        "route": route_name,
        "extent_xy_m": hf.extent_xy_m.tolist(),
        "ortho": None if ortho is None else ortho.georef(),
        "marks": []
        if mk is None
        else [
            [int(i), float(x), float(y), float(z)]
            for i, (x, y), z in zip(mk[0], mk[1], hf.sample(mk[1], "ground"), strict=True)
        ],  # fmt: skip
        "start_pose": list(session.start_pose),
        "limits": {
            "max_speed_mps": session.config.max_speed_mps,
            "max_omega_radps": session.config.max_omega_radps,
        },  # fmt: skip
        "mesh": {
            "source": mesh.source,
            "source_triangles": mesh.source_triangles,
            "triangles": len(mesh.triangles),
            "vertices": len(mesh.vertices_m),
            "prepare_s": round(mesh.prepare_s, 2),
        },  # fmt: skip
        "routes": sorted(p.parent.name for p in (site / "routes").glob("*/teach_path.csv")),
    }
    return DriveApp(session, mesh, ortho, info, server)
