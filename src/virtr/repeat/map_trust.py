"""How far the repeat trusts a teach map's geometry: the localization mode per map.

A teach map built from the robot's own LiDAR (LT&R) is metric. A map from a drone
reconstruction may be stretched and bent by a few per cent (``virtr reconstruct --backend
model`` states how much in its error model; real photogrammetry does not say). Estimating
the map's strain with the pose (:mod:`virtr.localize.deformation`) is what keeps the robot on
such a map, but where the map is metric it only costs information: with the features on one
side of the robot a strain and a sideways shift look alike. So ``auto`` picks per map:

- ``metric``: rigid registration fused with the odometry, for LT&R maps and for
  reconstructions whose declared error model strains the map by less than
  :data:`METRIC_STRAIN` (rms);
- ``deformable``: the strain estimated with the pose, for every other reconstruction
  (photogrammetry, NeRF, imports, and models with scale errors or bends).

``rigid`` (the paper's: unfused, rigid) and the two modes above can also be asked for.
Twin, parking, the model's default error model (5 cm noise, 5 cm drift): true lateral RMSE
2.5 cm metric, 2.8 cm rigid, 3.7 cm deformable; realistic error model (10 cm noise, 0.3 m
drift, 1 % scale): 10.6 cm deformable (closed loop, 2026-12-16), 9.4 cm with the deformable
mode's range weight (:attr:`~virtr.localize.deformation.DeformationConfig.range_scale_m`,
2026-12-22).

:func:`estimator_for_map` also widens the estimator's LiDAR range to the map's
``scan_range_m`` where the map extended feature-poor submaps with distant structure
(:mod:`virtr.graph.far`): on the open grassy field the trees 40-90 m away are all a scan can
localize on.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

from virtr.core.errors import InputError
from virtr.graph.far import scan_range_of
from virtr.localize.chain import ChainConfig, rigid_chain
from virtr.localize.pipeline import EstimatorConfig
from virtr.localize.preprocess import PreprocessConfig

MODES = ("auto", "deformable", "metric", "rigid")
"""Localization modes a repeat accepts (module docstring)."""

METRIC_STRAIN = 0.005
"""A map whose expected rms strain is below this is treated as metric: 0.5 % misplaces a
feature 10 m away by 5 cm, a good reconstruction's surface noise, dimensionless."""


def model_strain_rms(config: Mapping[str, Any]) -> float:
    """Expected rms horizontal strain of a ``--backend model`` error model (dimensionless).

    The model scales the map by ``1 + scale_error`` and adds, per axis, ``drift_num_waves``
    sinusoids of amplitude U(0.5, 1) x A / N (A the horizontal drift bound, ``drift_amplitude_m``
    x ``drift_horizontal_ratio``) and wavelength ~``drift_wavelength_m`` in random directions;
    a wave's gradient along a direction has rms ``a 2 pi / lambda / 2``, so the drift's is
    ``0.75 pi A / (lambda sqrt(N))``, added in quadrature to the scale error.

    Args:
        config: the model's config as recorded in recon.json (``provenance.config``).
    """
    a_h = float(config.get("drift_amplitude_m", 0.0)) * float(
        config.get("drift_horizontal_ratio", 1.0)
    )
    lam = max(float(config.get("drift_wavelength_m", 50.0)), 1e-6)
    n = max(int(config.get("drift_num_waves", 3)), 1)
    drift = 0.75 * math.pi * a_h / (lam * math.sqrt(n))
    return float(math.hypot(float(config.get("scale_error", 0.0)), drift))


def choose_mode(site_dir: str | os.PathLike[str], map_source: str) -> tuple[str, str]:
    """The ``auto`` mode's choice for a site's teach map: (mode, the reason in words).

    Reads only what the map declares (its source, the reconstruction's error model), never
    the truth.
    """
    if map_source != "recon":
        return "metric", f"the teach map was built from the robot's LiDAR ({map_source})"
    path = Path(site_dir) / "recon" / "recon.json"
    try:
        meta = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return "deformable", f"no readable {path}: the map's strain is estimated"
    prov = meta.get("provenance", {}) if isinstance(meta, dict) else {}
    backend = prov.get("backend", meta.get("backend") if isinstance(meta, dict) else None)
    config = prov.get("config")
    if backend != "model" or not isinstance(config, dict):
        return (
            "deformable",
            f"a {backend or 'unknown'} reconstruction: the map's strain is estimated",
        )
    strain = model_strain_rms(config)
    if strain < METRIC_STRAIN:
        return "metric", (
            f"the reconstruction's error model strains the map by {strain * 100:.2f} % rms "
            f"(< {METRIC_STRAIN * 100:.1f} %): registered rigidly, fused with the odometry"
        )
    return "deformable", (
        f"the reconstruction's error model strains the map by {strain * 100:.2f} % rms: "
        "the map's strain is estimated with the pose"
    )


def resolve_mode(
    site_dir: str | os.PathLike[str], map_source: str, requested: str
) -> tuple[str, str]:
    """The mode a run uses for ``requested`` (one of :data:`MODES`): (mode, the reason)."""
    if requested == "auto":
        return choose_mode(site_dir, map_source)
    if requested not in MODES:
        raise InputError(f"unknown localization mode {requested!r}; use one of {', '.join(MODES)}")
    return requested, "asked for"


def chain_for_mode(chain: ChainConfig, mode: str) -> ChainConfig:
    """``chain`` (a deformable :class:`ChainConfig`) set up for a resolved mode."""
    if mode == "deformable":
        return chain
    if mode == "metric":
        return replace(chain, deformation=None)
    if mode == "rigid":
        return rigid_chain(chain)
    raise InputError(f"unknown localization mode {mode!r}; use one of {', '.join(MODES[1:])}")


def preprocess_for_map(
    preprocess: PreprocessConfig, metadata: Mapping[str, Any]
) -> PreprocessConfig:
    """``preprocess`` with its range crop widened to the teach map's ``scan_range_m`` (metres;
    set where submaps were extended with distant structure), never narrowed; unchanged for a
    map without it."""
    r = scan_range_of(metadata)
    if r is None or r <= preprocess.max_range_m:
        return preprocess
    return replace(preprocess, max_range_m=r)


def scan_range_for_map(estimator: EstimatorConfig, metadata: Mapping[str, Any]) -> EstimatorConfig:
    """``estimator`` with its LiDAR range (preprocessing crop and local map) widened to the teach
    map's ``scan_range_m`` (:func:`preprocess_for_map`); unchanged for a map without it."""
    odo = estimator.odometry
    pre = preprocess_for_map(odo.preprocess, metadata)
    if pre is odo.preprocess:
        return estimator
    local_map = replace(odo.map, max_range_m=max(odo.map.max_range_m, pre.max_range_m))
    return replace(estimator, odometry=replace(odo, preprocess=pre, map=local_map))


def estimator_for_map(
    estimator: EstimatorConfig,
    site_dir: str | os.PathLike[str],
    map_source: str,
    metadata: Mapping[str, Any],
    requested: str,
) -> tuple[EstimatorConfig, str, str]:
    """The estimator a repeat runs on a teach map: (config, localization mode, its reason).

    Args:
        estimator: the run's estimator options (its chain deformable).
        site_dir: the site (its reconstruction's declared error model picks ``auto``'s mode).
        map_source: ``recon`` or ``lidar`` (:attr:`virtr.repeat.teachmap.TeachMap.source`).
        metadata: the teach map's metadata (``scan_range_m``; ``map_error_sigma_m``, the map
            error a map declares that no scan sees, a floor under the chain's own).
        requested: one of :data:`MODES`.
    """
    mode, reason = resolve_mode(site_dir, map_source, requested)
    chain = chain_for_mode(estimator.chain, mode)
    declared = metadata.get("map_error_sigma_m")
    if isinstance(declared, (int, float)) and declared > chain.map_error_sigma_m:
        chain = replace(chain, map_error_sigma_m=float(declared))
    est = replace(estimator, chain=chain)
    return scan_range_for_map(est, metadata), mode, reason
