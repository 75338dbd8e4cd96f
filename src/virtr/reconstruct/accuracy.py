"""Accuracy and completeness of a reconstruction against the twin's ground truth.

A pure metric core, :func:`evaluate_recon` (cloud + world -> a JSON-ready dict), used by every
backend (``model``, ``mvs``, ``import``) when ``SITE/truth`` exists, and a site-level wrapper,
:func:`evaluate_site`, that reads SITE/recon and SITE/truth and finds the surfaces the survey
saw. The figures:

- accuracy: unsigned distance of each cloud point to the truth mesh (Open3D
  ``RaycastingScene.compute_distance``), median / p90 / mean / RMS / max, and the share of
  points farther than ``outlier_threshold_m`` (floaters); on at most ``max_eval_points``
  points drawn at random (seeded), so ``max`` is the sample's;
- route completeness: the share of ground-like truth surface (labels GROUND, ROAD, MARKING,
  CURB, SNOW) within ``route_corridor_m`` (xy) of the route that has a cloud point within
  ``completeness_threshold_m`` (3D), measured on truth samples ``reference_spacing_m`` apart;
- overall completeness: the same share over given reference samples (e.g. the truth surfaces
  the survey cameras saw, see :mod:`virtr.reconstruct.surface`), or over the whole truth
  mesh when none are given;
- size and density: point count, and points per m^2 of the xy area the cloud covers (cells
  of ``density_cell_m`` holding at least one point).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from virtr.core.errors import ConfigError, DataError, InputError
from virtr.core.labels import SemanticLabel
from virtr.world.model import World

GROUND_LABELS = (
    SemanticLabel.GROUND,
    SemanticLabel.ROAD,
    SemanticLabel.MARKING,
    SemanticLabel.CURB,
    SemanticLabel.SNOW,
)
"""Truth labels counted as drivable ground for route completeness."""


@dataclass(frozen=True)
class AccuracyConfig:
    """Thresholds and sampling of :func:`evaluate_recon`.

    Example:
        >>> AccuracyConfig().completeness_threshold_m
        0.2
    """

    completeness_threshold_m: float = 0.2
    """A truth sample counts as reconstructed when a cloud point lies within this 3D
    distance, metres (4 sigma of the default 5 cm noise; the submap voxel is far coarser)."""

    route_corridor_m: float = 3.0
    """Half-width in xy of the corridor around the route whose ground is checked, metres."""

    reference_spacing_m: float = 0.1
    """Mean spacing of the truth samples for route completeness, metres."""

    overall_spacing_m: float = 0.25
    """Mean spacing of the truth samples for overall completeness when none are given, m."""

    max_reference_points: int = 1_000_000
    """Most truth samples used per completeness figure (drawn at random beyond it)."""

    outlier_threshold_m: float = 0.3
    """Cloud points farther than this from the truth mesh count as outliers, metres."""

    max_eval_points: int = 500_000
    """Most cloud points whose distance to the truth is computed (random subset beyond)."""

    density_cell_m: float = 0.5
    """xy cell size for the covered area of the density figure, metres."""

    seed: int = 0
    """Seed of the random subsets and truth samples."""

    def __post_init__(self) -> None:
        for name in (
            "completeness_threshold_m",
            "route_corridor_m",
            "reference_spacing_m",
            "overall_spacing_m",
            "outlier_threshold_m",
            "density_cell_m",
        ):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"AccuracyConfig.{name} must be a finite number > 0, got {v!r}")
        for name in ("max_reference_points", "max_eval_points"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"AccuracyConfig.{name} must be >= 1")


def _subset(n: int, k: int, rng: np.random.Generator) -> np.ndarray:
    return np.arange(n) if n <= k else np.sort(rng.choice(n, size=k, replace=False))


def distance_to_truth(points_m: np.ndarray, scene: Any) -> np.ndarray:
    """(N,) unsigned distance, metres, of (N, 3) points to the mesh in a RaycastingScene."""
    import open3d as o3d

    q = o3d.core.Tensor(np.asarray(points_m, dtype=np.float32))
    return scene.compute_distance(q).numpy().astype(np.float64)


def covered_fraction(
    reference_m: np.ndarray, tree: Any, threshold_m: float
) -> tuple[float, np.ndarray]:
    """Share of (N, 3) reference points with a cloud point (KD-tree ``tree``) within range."""
    if len(reference_m) == 0:
        return float("nan"), np.zeros(0, dtype=bool)
    d, _ = tree.query(reference_m, k=1, distance_upper_bound=threshold_m, workers=-1)
    hit = np.isfinite(d)
    return float(hit.mean()), hit


def route_ground_samples(
    world: World, route_xy_m: np.ndarray, config: AccuracyConfig, rng: np.random.Generator
) -> np.ndarray:
    """(N, 3) truth samples on ground-like triangles within the route corridor, metres."""
    from scipy.spatial import cKDTree

    from virtr.reconstruct.surface import sample_surface, triangle_geometry

    route = np.asarray(route_xy_m, dtype=np.float64)
    if route.ndim != 2 or route.shape[1] != 2 or len(route) < 2:
        raise InputError(f"route_xy_m must be (K >= 2, 2) map xy, got shape {route.shape}")
    # Densify the route so the nearest vertex is within 2.5 cm of the nearest polyline point.
    seg = np.linalg.norm(np.diff(route, axis=0), axis=1)
    n = np.maximum(1, np.ceil(seg / 0.05).astype(int))
    dense = np.concatenate(
        [
            route[i] + np.outer(np.arange(n[i]) / n[i], route[i + 1] - route[i])
            for i in range(len(seg))
        ]
        + [route[-1:]]
    )
    tree = cKDTree(dense)
    mesh = world.mesh
    _, _, centroid = triangle_geometry(mesh)
    v, f = np.asarray(mesh.vertices_m), np.asarray(mesh.triangles)
    radius = np.max(np.linalg.norm(v[f] - centroid[:, None, :], axis=2), axis=1)
    ground = np.isin(mesh.triangle_labels, np.array(GROUND_LABELS, dtype=np.uint8))
    d_c, _ = tree.query(centroid[:, :2], k=1, workers=-1)
    near = ground & (d_c <= config.route_corridor_m + radius + 0.05)
    if not near.any():
        return np.zeros((0, 3))
    s = sample_surface(mesh, config.reference_spacing_m, rng, 20_000_000, triangle_mask=near)
    d, _ = tree.query(s.points_m[:, :2], k=1, workers=-1)
    return s.points_m[d <= config.route_corridor_m]


def evaluate_recon(
    recon_points_m: np.ndarray,
    world: World,
    route_xy_m: np.ndarray | None = None,
    *,
    reference_points_m: np.ndarray | None = None,
    config: AccuracyConfig | None = None,
    scene: Any | None = None,
) -> dict[str, Any]:
    """Accuracy, completeness and density of a cloud against the truth (module docstring).

    Args:
        recon_points_m: (N, 3) reconstructed cloud in the site map frame, metres.
        world: the ground-truth world (``load_world(SITE)``).
        route_xy_m: (K, 2) route for route completeness; None uses the world's default route.
        reference_points_m: (R, 3) truth samples that should be reconstructed (e.g. those the
            survey saw) for ``completeness_visible``; None: the whole truth mesh is sampled
            and ``completeness_all_surfaces`` is reported instead.
        config: thresholds; defaults to :class:`AccuracyConfig()`.
        scene: an Open3D RaycastingScene of ``world.mesh`` to reuse.

    Returns:
        JSON-ready dict; distances in metres, shares in [0, 1], density in points / m^2.
    """
    from scipy.spatial import cKDTree

    from virtr.reconstruct.surface import raycasting_scene, sample_surface

    config = config or AccuracyConfig()
    if not isinstance(config, AccuracyConfig):
        raise ConfigError(f"config must be an AccuracyConfig, got {type(config).__name__}")
    p = np.asarray(recon_points_m, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0 or not np.all(np.isfinite(p)):
        raise InputError(f"recon_points_m must be finite (N > 0, 3), got shape {p.shape}")
    rng = np.random.default_rng(config.seed)
    scene = scene if scene is not None else raycasting_scene(world.mesh)

    sub = _subset(len(p), config.max_eval_points, rng)
    d = distance_to_truth(p[sub], scene)
    out: dict[str, Any] = {
        "num_points": len(p),
        "num_points_evaluated": len(sub),
        "accuracy_median_m": float(np.median(d)),
        "accuracy_p90_m": float(np.percentile(d, 90)),
        "accuracy_mean_m": float(d.mean()),
        "accuracy_rmse_m": float(np.sqrt(np.mean(d**2))),
        "accuracy_max_m": float(d.max()),
        "outlier_fraction": float(np.mean(d > config.outlier_threshold_m)),
        "outlier_threshold_m": config.outlier_threshold_m,
    }

    tree = cKDTree(p, balanced_tree=False, compact_nodes=False)
    thr = config.completeness_threshold_m
    route = world.default_route_xy_m if route_xy_m is None else route_xy_m
    ref_route = route_ground_samples(world, route, config, rng)
    ref_route = ref_route[_subset(len(ref_route), config.max_reference_points, rng)]
    out["completeness_route"], _ = covered_fraction(ref_route, tree, thr)
    out["route_reference_points"] = len(ref_route)
    if reference_points_m is not None:
        ref = np.asarray(reference_points_m, dtype=np.float64).reshape(-1, 3)
        key = "completeness_visible"
    else:
        ref = sample_surface(world.mesh, config.overall_spacing_m, rng).points_m
        key = "completeness_all_surfaces"
    ref = ref[_subset(len(ref), config.max_reference_points, rng)]
    out[key], _ = covered_fraction(ref, tree, thr)
    out["overall_reference_points"] = len(ref)
    out["completeness_threshold_m"] = thr
    out["route_corridor_m"] = config.route_corridor_m

    cell = config.density_cell_m
    ij = np.floor(p[:, :2] / cell).astype(np.int64)
    area = len(np.unique(ij[:, 0] * (1 << 32) + ij[:, 1])) * cell * cell
    out["covered_area_xy_m2"] = float(area)
    out["density_per_m2_xy"] = float(len(p) / area)
    return out


def evaluate_site(
    site_dir: str | os.PathLike[str],
    config: AccuracyConfig | None = None,
    min_views: int = 2,
    out_path: str | os.PathLike[str] | None = None,
) -> dict[str, Any]:
    """Evaluate ``SITE/recon`` against ``SITE/truth`` (for any backend).

    The reference for overall completeness is the truth surface seen by ``min_views`` of the
    survey's cameras (``SITE/truth/survey_cameras.json``, else the default survey plan).
    ``out_path`` (e.g. ``SITE/truth/recon_accuracy.json``) also writes the figures as JSON.

    Raises:
        DataError: the site has no reconstruction or no ground-truth world.
    """
    from virtr.io.atomic import write_json
    from virtr.reconstruct.products import load_recon
    from virtr.reconstruct.surface import raycasting_scene, visible_surface
    from virtr.world.store import load_world

    config = config or AccuracyConfig()
    site = Path(site_dir)
    if not (site / "truth" / "world.json").is_file():
        raise DataError(
            f"site {site} has no ground-truth world (truth/world.json), so a reconstruction "
            "cannot be scored; this works in the twin only (`virtr world --site SITE ...`)"
        )
    world = load_world(site)
    recon = load_recon(site, verify=False).recon
    scene = raycasting_scene(world.mesh)
    rng = np.random.default_rng(config.seed)
    vs = visible_surface(world, site, config.overall_spacing_m, rng, min_views, scene=scene)
    ref = vs.samples.points_m[vs.visible]
    figs = evaluate_recon(
        recon.points_m, world, None, reference_points_m=ref, config=config, scene=scene
    )
    figs["viewpoints"] = vs.viewpoints
    figs["backend"] = recon.backend
    if out_path is not None:
        write_json(out_path, figs)
    return figs
