"""The forecast of a site's route: its teach map and reconstruction in, a :class:`Forecast` out.

Reads ``SITE/routes/NAME/graph.sqlite`` (teach vertices and submaps, read-only) and
``SITE/recon`` (``mesh.ply``, or the DSM of ``heightfield.npz`` meshed on its grid when the
backend made no mesh); never ``SITE/truth``. Bad input raises a
:class:`~virtr.core.errors.VirtrError` whose message names the command that fixes it.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from virtr.core.config import config_to_dict
from virtr.core.errors import DataError, InputError
from virtr.forecast.localizability import (
    ForecastConfig,
    SampleForecast,
    Stretch,
    classify_stretches,
    predict_samples,
)

FORECAST_DIR = "forecast"
"""The forecast of a route goes to ``SITE/routes/NAME/forecast/`` by default."""
FORECAST_FORMAT = "virtr-forecast-1"


@dataclass(frozen=True)
class Forecast:
    """A route's localizability forecast.

    Attributes:
        site, route: names. route_length_m: teach path length, metres.
        stretches: per stretch of the route, in path order.
        samples: per simulated scan (None when read back from JSON without them).
        mesh_source: what the scans were simulated from.
        cloud_sha256: the reconstruction cloud the teach map was cut from.
        config: the :class:`ForecastConfig` as a dict. seconds: computer time, s.
        geo_origin: (lat_deg, lon_deg, alt_m) of the map frame, or None.
    """

    site: str
    route: str
    route_length_m: float
    stretches: tuple[Stretch, ...]
    samples: SampleForecast | None
    mesh_source: str
    cloud_sha256: str
    config: dict[str, Any] = field(default_factory=dict)
    seconds: float = 0.0
    geo_origin: tuple[float, float, float] | None = None

    @property
    def weak_share(self) -> float:
        """Share of the route's length in weak stretches (0..1)."""
        total = sum(s.end_m - s.start_m for s in self.stretches)
        weak = sum(s.end_m - s.start_m for s in self.stretches if s.weak)
        return weak / total if total > 0 else 0.0

    def weak_stretches(self) -> list[Stretch]:
        """The stretches forecast weak."""
        return [s for s in self.stretches if s.weak]


def _route_inputs(site: Path, route: str) -> tuple[Path, str]:
    from virtr.graph.routes import list_routes, route_dir

    d = route_dir(site, route)
    fix = (
        f"`virtr teach --site {site} --route {route}` then "
        f"`virtr map --site {site} --route {route}`"
    )
    if not d.is_dir():
        names = list_routes(site)
        raise InputError(
            f"no route {route!r} in {site} (routes: {names or 'none yet'}); teach it: {fix}"
        )
    db = d / "graph.sqlite"
    if not db.is_file():
        raise DataError(
            f"route {route!r} has no teach map ({db}); build it: `virtr map --site {site} "
            f"--route {route}`"
        )
    recon_json = site / "recon" / "recon.json"
    if not recon_json.is_file():
        raise DataError(
            f"{site} has no reconstruction ({recon_json}); run `virtr reconstruct --site {site} "
            "--backend ...` first"
        )
    try:
        sha = json.loads(recon_json.read_text()).get("sha256", {}).get("cloud.ply", "")
    except (OSError, json.JSONDecodeError) as exc:
        raise DataError(f"cannot read {recon_json} ({exc}); re-run `virtr reconstruct`") from None
    return db, str(sha)


def recon_mesh(site_dir: str | os.PathLike[str], route: str | None = None) -> tuple[Any, str]:
    """The reconstruction as a ray-casting mesh (a ``WorldMesh``) and a note of its source.

    ``SITE/recon/mesh.ply`` when present, else the DSM (``surface_z_m`` of heightfield.npz)
    meshed on its grid: what the reconstruction says the surfaces are. Labels are all 0. For a
    route made by ``virtr correct`` (its ``correction.json`` under ``SITE/routes/<route>``) the
    mesh is taken back through the route's displacement field into its metric frame, where its
    teach path and LiDAR map lie.
    """
    from virtr.io.meshops import grid_mesh
    from virtr.io.ply import read_mesh_ply
    from virtr.world.model import WorldMesh

    rdir = Path(site_dir) / "recon"
    if (rdir / "mesh.ply").is_file():
        v, f, _c, _ = read_mesh_ply(rdir / "mesh.ply")
        source = "SITE/recon/mesh.ply"
    else:
        try:
            with np.load(rdir / "heightfield.npz") as z:
                origin, res = np.asarray(z["origin_xy_m"], float), float(z["resolution_m"])
                surface = np.asarray(z["surface_z_m"], float)
        except Exception as exc:  # a missing or corrupt file: zip / key errors
            raise DataError(
                f"{rdir} has neither mesh.ply nor a readable heightfield.npz ({exc}); re-run "
                "`virtr reconstruct`"
            ) from None
        surface = np.where(np.isfinite(surface), surface, np.nanmin(surface))
        v, f = grid_mesh(origin, res, surface)
        source = "grid of SITE/recon/heightfield.npz"
    f = np.asarray(f, dtype=np.int32)
    v = np.asarray(v, np.float64)
    from virtr.correct.route import CORRECTION_FILE, load_correction

    if route is not None and (Path(site_dir) / "routes" / route / CORRECTION_FILE).is_file():
        v = load_correction(Path(site_dir) / "routes" / route)["field"].inverse(v)
        source += f", taken into route {route!r}'s metric frame by its correction"
    mesh = WorldMesh(v, f, np.zeros((len(v), 3), np.uint8), np.zeros(len(f), np.uint8))
    return mesh, source


def recon_lidar(
    mesh: Any, preset: str = "os1-128"
) -> Callable[[np.ndarray, np.random.Generator], np.ndarray]:
    """``(T_map_lidar, rng) -> (N, 3) float32`` points of a static sweep over ``mesh``."""
    from virtr.sensors.lidar import LidarModel

    lidar = LidarModel(mesh, preset, num_threads=1)

    def simulate(T_map_lidar: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return lidar.scan_static(T_map_lidar, 0.0, 0, rng).points_lidar_m

    return simulate


def run_forecast(
    site_dir: str | os.PathLike[str], route: str, config: ForecastConfig | None = None
) -> Forecast:
    """Forecast the localization quality along ``route`` (see :mod:`localizability`).

    Raises:
        InputError: unknown route. DataError: no teach map, no reconstruction, or a teach map
        cut from another reconstruction (each message names the command that fixes it).
    """
    from virtr.graph.store import GraphStore
    from virtr.io.provenance import require_fresh_teach_map
    from virtr.io.site import site_geo_origin_or_none
    from virtr.localize.chain import TeachVertices
    from virtr.repeat.map_trust import preprocess_for_map
    from virtr.sim.warthog import WarthogParams

    cfg = config or ForecastConfig()
    site = Path(site_dir)
    t0 = time.perf_counter()
    db, sha = _route_inputs(site, route)
    with GraphStore.open(db) as g:
        meta = g.metadata
        if meta.get("map_source", "recon") == "recon" and meta.get("cloud_sha256") != sha:
            raise DataError(
                f"the teach map of {route!r} was cut from another reconstruction than "
                f"{site / 'recon'}; rebuild it: `virtr map --site {site} --route {route}`"
            )
        require_fresh_teach_map(site, route, meta)  # the teach path changed since the map
        # the repeat keeps the returns to the map's extended range (graph.far)
        cfg = replace(cfg, preprocess=preprocess_for_map(cfg.preprocess, meta))
        teach = g.vertices("teach")
        if len(teach) < 2:
            raise DataError(f"teach map {db} has {len(teach)} teach vertices; rebuild it "
                            f"(`virtr map --site {site} --route {route}`)")  # fmt: skip
        V = TeachVertices.from_vertices(teach)
        mesh, source = recon_mesh(site, route)
        simulate = recon_lidar(mesh, cfg.lidar_preset)
        samples = predict_samples(V, g.submap, simulate, WarthogParams().T_base_lidar, cfg)
    stretches = classify_stretches(V, samples, cfg)
    return Forecast(
        site=site.name,
        route=route,
        route_length_m=float(V.arc_length_m[-1]),
        stretches=tuple(stretches),
        samples=samples,
        mesh_source=source,
        cloud_sha256=sha,
        config=config_to_dict(cfg),
        seconds=time.perf_counter() - t0,
        geo_origin=site_geo_origin_or_none(site),
    )
