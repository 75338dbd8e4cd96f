"""The ``model`` backend: a fast, seeded error model of a reconstruction of the twin.

It does not look at the photos: it perturbs the ground-truth mesh the way a photogrammetric
reconstruction errs, so simulation sweeps can vary reconstruction quality in seconds. Recipe
of :func:`run_model_backend`:

1. sample the truth mesh (``SITE/truth``) area-weighted, ``point_spacing_m`` apart on average,
   colours mixed barycentrically from the vertex colours;
2. keep the samples seen by ``min_views`` survey cameras (``SITE/truth/survey_cameras.json``,
   else the default survey plan; :mod:`virtr.reconstruct.surface`), and the triangles so seen;
3. cut holes (random balls of ``hole_radius_m`` until ``hole_fraction`` of the visible points
   is gone; triangles whose centroid falls in a hole go too);
4. add noise (Gaussian, ``noise_sigma_m``, along the surface normal or isotropic) and
   floaters (``floater_fraction`` copies of random points pushed off the surface);
5. map everything truth -> reconstruction frame with a global scale error about the scene
   centre and a smooth low-frequency drift (:class:`~virtr.reconstruct.mapping.ReconMapping`);
   the mesh gets the same map but no noise, so cloud and mesh agree;
6. score the cloud against the truth (:func:`~virtr.reconstruct.accuracy.evaluate_recon`),
   write ``SITE/recon`` (:func:`~virtr.reconstruct.products.write_recon`) and the exact
   mapping ``SITE/truth/recon_mapping.json``.

Example:
    >>> ModelBackendConfig(noise_sigma_m=0.02).noise_mode
    'normal'
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from virtr.core.config import config_to_dict
from virtr.core.errors import ConfigError, DataError, InputError
from virtr.reconstruct.accuracy import AccuracyConfig
from virtr.reconstruct.mapping import ReconMapping
from virtr.world.model import World

NOISE_MODES = ("normal", "isotropic")


@dataclass(frozen=True)
class ModelBackendConfig:
    """Error model of :func:`run_model_backend` (distances in metres, truth map frame)."""

    point_spacing_m: float = 0.1
    """Mean spacing of the sampled cloud on the surface, metres (100 points / m^2)."""

    max_points: int = 15_000_000
    """Cap on the sampled points before visibility; the spacing is raised to respect it."""

    noise_sigma_m: float = 0.05
    """Standard deviation of the Gaussian point noise, metres. Along the normal its distance
    to the surface has median 0.674 sigma (3.4 cm at the default)."""

    noise_mode: str = "normal"
    """"normal": noise along the surface normal only; "isotropic": in x, y and z (same
    distance to a plane, but it also blurs edges and texture)."""

    drift_amplitude_m: float = 0.05
    """Bound on the smooth drift along each axis, metres: each axis is a sum of
    ``drift_num_waves`` sinusoids of amplitude U(0.5, 1) x this / ``drift_num_waves``."""

    drift_wavelength_m: float = 50.0
    """Typical wavelength of the drift, metres (each wave draws U(0.7, 1.3) x this)."""

    drift_num_waves: int = 3
    """Number of sinusoids in the drift (random directions and phases)."""

    scale_error: float = 0.0
    """Relative global scale error about the scene centre: scale = 1 + scale_error (0.01 puts
    a point 50 m from the centre 0.5 m too far out)."""

    hole_fraction: float = 0.0
    """Share of the visible surface removed as holes, in [0, 0.9)."""

    hole_radius_m: float = 2.0
    """Radius of each hole (a ball around a random visible point), metres."""

    floater_fraction: float = 0.0
    """Floaters (outliers) added, as a share of the kept points, in [0, 1]."""

    floater_offset_m: tuple[float, float] = (0.5, 3.0)
    """Range of a floater's offset along the normal of the point it copies, metres."""

    min_views: int = 2
    """Cameras that must see a point for it to be reconstructed (photogrammetry needs two)."""

    candidate_cameras: int = 6
    """Cameras tried per point in the visibility test (random among those that frame it)."""

    max_incidence_deg: float = 80.0
    """Largest angle between a surface normal and the direction to a camera that sees it."""

    max_cameras: int = 2000
    """Cap on the cameras used for visibility (thinned evenly along the flight beyond it)."""

    default_survey_density: float = 0.05
    """Photo density of the default survey plan used when the site has no survey."""

    dsm_resolution_m: float = 0.2
    """Cell size of the DSM and orthophoto in SITE/recon, metres."""

    evaluate: bool = True
    """Score the cloud against the truth and store the figures in recon.json."""

    accuracy: AccuracyConfig = field(default_factory=AccuracyConfig)
    """Thresholds of that score."""

    def __post_init__(self) -> None:
        problems = []
        for name in (
            "point_spacing_m",
            "drift_wavelength_m",
            "hole_radius_m",
            "max_incidence_deg",
            "default_survey_density",
            "dsm_resolution_m",
        ):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                problems.append(f"{name} must be a finite number > 0 (got {v!r})")
        for name in ("noise_sigma_m", "drift_amplitude_m"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                problems.append(f"{name} must be a finite number >= 0 (got {v!r})")
        if self.noise_mode not in NOISE_MODES:
            problems.append(f"noise_mode must be one of {NOISE_MODES} (got {self.noise_mode!r})")
        if not (math.isfinite(self.scale_error) and -0.5 < self.scale_error < 0.5):
            problems.append("scale_error must be in (-0.5, 0.5)")
        if not 0.0 <= self.hole_fraction < 0.9:
            problems.append("hole_fraction must be in [0, 0.9)")
        if not 0.0 <= self.floater_fraction <= 1.0:
            problems.append("floater_fraction must be in [0, 1]")
        lo, hi = self.floater_offset_m
        if not (0 <= lo <= hi and math.isfinite(hi)):
            problems.append("floater_offset_m must be (lo, hi) with 0 <= lo <= hi")
        for name in (
            "max_points",
            "min_views",
            "candidate_cameras",
            "max_cameras",
            "drift_num_waves",
        ):
            if int(getattr(self, name)) < 1:
                problems.append(f"{name} must be >= 1")
        if self.min_views > self.candidate_cameras:
            problems.append("min_views must be <= candidate_cameras")
        if self.max_incidence_deg >= 90:
            problems.append("max_incidence_deg must be < 90")
        # The drift must stay invertible: worst-case Lipschitz bound < scale / 2.
        steep = (
            2 * math.pi * math.sqrt(2) * self.drift_amplitude_m / (0.7 * self.drift_wavelength_m)
        )
        if steep >= 0.5 * (1 + self.scale_error):
            problems.append(
                "the drift is too steep to invert: lower drift_amplitude_m or raise "
                "drift_wavelength_m (keep amplitude / wavelength < 0.02)"
            )
        if problems:
            raise ConfigError("invalid ModelBackendConfig: " + "; ".join(problems))


@dataclass(frozen=True)
class ModelResult:
    """What :func:`run_model_backend` wrote.

    Attributes:
        recon_dir: ``SITE/recon``.
        mapping_path: ``SITE/truth/recon_mapping.json``.
        mapping: the reconstruction <-> truth map it used.
        figures: JSON-ready figures (counts, seconds, accuracy), also in recon.json.
    """

    recon_dir: Path
    mapping_path: Path
    mapping: ReconMapping
    figures: dict[str, Any]


def random_mapping(
    config: ModelBackendConfig, world: World, rng: np.random.Generator
) -> ReconMapping:
    """The drift and scale of one run: scale about (extent centre, median ground height)."""
    e = np.asarray(world.extent_xy_m, dtype=np.float64)
    cxy = np.array([(e[0] + e[2]) / 2, (e[1] + e[3]) / 2])
    centre = np.array([*cxy, float(np.median(world.heightfield.ground_z_m))])
    K = int(config.drift_num_waves)
    phi = rng.uniform(0, 2 * np.pi, K)
    amp = rng.uniform(0.5, 1.0, (K, 3)) * rng.choice([-1.0, 1.0], (K, 3))
    return ReconMapping(
        centre,
        1.0 + config.scale_error,
        np.column_stack([np.cos(phi), np.sin(phi)]),
        config.drift_wavelength_m * rng.uniform(0.7, 1.3, K),
        rng.uniform(0, 2 * np.pi, K),
        amp * config.drift_amplitude_m / K,
    )


def cut_holes(
    points_m: np.ndarray, fraction: float, radius_m: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """(N,) bool removed and (H, 3) hole centres: balls around random points until
    ``fraction`` of the points is removed (overshoot below about half a hole)."""
    from scipy.spatial import cKDTree

    N = len(points_m)
    removed = np.zeros(N, dtype=bool)
    if fraction <= 0 or N == 0:
        return removed, np.zeros((0, 3))
    tree = cKDTree(points_m, balanced_tree=False, compact_nodes=False)
    target = fraction * N
    per_hole = float(len(tree.query_ball_point(points_m[rng.integers(N)], radius_m)))
    centres = []
    while removed.sum() < target - 0.5 * per_hole:
        k = max(1, int(0.7 * (target - removed.sum()) / max(per_hole, 1.0)))
        new = points_m[rng.choice(np.flatnonzero(~removed), size=k)]
        hits = tree.query_ball_point(new, radius_m, workers=-1)
        removed[np.concatenate([np.asarray(h, dtype=np.int64) for h in hits])] = True
        centres.append(new)
    return removed, np.concatenate(centres) if centres else np.zeros((0, 3))


def _load_world(site: Path) -> World:
    from virtr.world.store import load_world

    if not (site / "truth" / "world.json").is_file():
        raise DataError(
            f"site {site} has no ground-truth world (truth/world.json); the model backend "
            f"perturbs the truth, so build one first, e.g. `virtr world --site {site} "
            "--preset parking`, or use a photo-based backend"
        )
    return load_world(site)


def run_model_backend(
    site_dir: str | os.PathLike[str],
    config: ModelBackendConfig | None = None,
    seed: int = 0,
) -> ModelResult:
    """Write a modelled reconstruction of the site's truth to ``SITE/recon`` (module docstring).

    Raises:
        ConfigError: invalid config.
        DataError: the site has no ground-truth world.
        InputError: no surface is visible from the cameras.
    """
    from scipy.spatial import cKDTree

    from virtr.reconstruct.accuracy import evaluate_recon
    from virtr.reconstruct.mapping import write_mapping
    from virtr.reconstruct.products import ReconMesh, Reconstruction, write_recon
    from virtr.reconstruct.surface import raycasting_scene, visible_surface

    config = config or ModelBackendConfig()
    if not isinstance(config, ModelBackendConfig):
        raise ConfigError(f"config must be a ModelBackendConfig, got {type(config).__name__}")
    site = Path(site_dir)
    t0 = time.perf_counter()
    tick: dict[str, float] = {}
    last = [t0]

    def lap(name: str) -> None:
        """Record the seconds since the previous lap under ``name``."""
        now = time.perf_counter()
        tick[name] = round(now - last[0], 3)
        last[0] = now

    world = _load_world(site)
    rng_vis, rng_hole, rng_noise, rng_float, rng_map = (
        np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(5)
    )
    lap("load_world_s")

    # 1-2. Samples of the truth and what the survey saw.
    scene = raycasting_scene(world.mesh)
    vs = visible_surface(
        world,
        site,
        config.point_spacing_m,
        rng_vis,
        config.min_views,
        config.max_cameras,
        config.candidate_cameras,
        config.max_incidence_deg,
        config.default_survey_density,
        config.max_points,
        scene,
    )
    s, vis = vs.samples, vs.visible
    if not vis.any():
        raise InputError(
            "no truth surface is visible from the cameras; check the survey "
            "(SITE/truth/survey_cameras.json) or lower min_views"
        )
    truth_pts, normals, colors = s.points_m[vis], s.normals[vis], s.colors[vis]
    lap("sample_and_visibility_s")

    # 3. Holes, in the cloud and the mesh.
    in_hole, centres = cut_holes(truth_pts, config.hole_fraction, config.hole_radius_m, rng_hole)
    tri_keep = vs.triangle_visible.copy()
    if len(centres):
        from virtr.reconstruct.surface import triangle_geometry

        _, _, centroid = triangle_geometry(world.mesh)
        cand = np.flatnonzero(tri_keep)
        dh, _ = cKDTree(centres).query(centroid[cand], distance_upper_bound=config.hole_radius_m)
        tri_keep[cand[np.isfinite(dh)]] = False
    kept = ~in_hole
    pts, nrm, col = truth_pts[kept], normals[kept], colors[kept]

    # 4. Noise and floaters (in the truth frame, before the global map).
    sigma = config.noise_sigma_m
    if config.noise_mode == "normal":
        pts = pts + nrm * rng_noise.normal(0.0, sigma, (len(pts), 1))
    else:
        pts = pts + rng_noise.normal(0.0, sigma, pts.shape)
    n_float = int(round(config.floater_fraction * len(pts)))
    if n_float:
        src = rng_float.integers(len(pts), size=n_float)
        h = rng_float.uniform(*config.floater_offset_m, size=(n_float, 1))
        pts = np.concatenate([pts, pts[src] + nrm[src] * h])
        nrm, col = np.concatenate([nrm, nrm[src]]), np.concatenate([col, col[src]])
    lap("holes_noise_floaters_s")

    # 5. Scale and drift; the mesh gets the same map without noise.
    mapping = random_mapping(config, world, rng_map)
    drift = mapping.drift(pts[:: max(1, len(pts) // 200_000), :2])  # for the figures
    points_recon = mapping.truth_to_recon(pts)
    m = world.mesh
    faces = np.asarray(m.triangles, dtype=np.int64)[tri_keep]
    used, inverse = np.unique(faces, return_inverse=True)
    mesh = ReconMesh(
        mapping.truth_to_recon(np.asarray(m.vertices_m)[used]),
        inverse.reshape(-1, 3).astype(np.int32),
        np.asarray(m.vertex_colors)[used],
    )
    lap("map_s")

    # 6. Score, write the products and the mapping.
    figures: dict[str, Any] = {
        "num_points": len(points_recon),
        "num_samples": len(s.points_m),
        "point_spacing_m": s.spacing_m,
        "visible_fraction": float(vis.mean()),
        "viewpoints": vs.viewpoints,
        "num_cameras": vs.num_cameras,
        "hole_fraction_removed": float(in_hole.mean()),
        "num_holes": len(centres),
        "num_floaters": n_float,
        "noise_sigma_m": sigma,
        "noise_mode": config.noise_mode,
        "drift_rms_m": float(np.sqrt(np.mean(np.sum(drift**2, axis=1)))),
        "drift_max_m": float(np.max(np.linalg.norm(drift, axis=1))),
        "scale": mapping.scale,
        "mesh_triangles": len(mesh.triangles),
        "seed": int(seed),
    }
    if config.evaluate:
        ref = truth_pts[rng_vis.permutation(len(truth_pts))[: config.accuracy.max_reference_points]]
        figures["accuracy"] = evaluate_recon(
            points_recon, world, None, reference_points_m=ref, config=config.accuracy, scene=scene
        )
        lap("evaluate_s")
    provenance = {
        "backend": "model",
        "seed": int(seed),
        "config": config_to_dict(config),
        "world": {"name": world.name, "seed": int(world.seed)},
        "viewpoints": vs.viewpoints,
        "mapping": "truth/recon_mapping.json",
    }
    recon = Reconstruction(points_recon, nrm.astype(np.float32), col, mesh, "model", provenance)
    figures["seconds"] = tick
    recon_dir = write_recon(site, recon, figures, config.dsm_resolution_m)
    lap("write_s")
    sha = json.loads((recon_dir / "recon.json").read_text())["sha256"]["cloud.ply"]
    mapping_path = write_mapping(
        site,
        mapping,
        {
            "seed": int(seed),
            "backend": "model",
            "cloud_sha256": sha,
            "config": config_to_dict(config),
        },
    )
    figures["total_s"] = time.perf_counter() - t0
    return ModelResult(recon_dir, mapping_path, mapping, figures)
