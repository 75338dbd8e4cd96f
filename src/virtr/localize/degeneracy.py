"""Degeneracy-aware registration: correct only the pose directions the scan observes.

On a flat field the point-to-plane Hessian is large for z, roll and pitch and nearly zero for
x, y and yaw: ICP then wanders metres along the ground on noise. The remedy of Zhang, Kaess
and Singh (ICRA 2016, "On degeneracy of optimization-based state estimation problems"):
eigen-decompose the Hessian and apply each Gauss-Newton update only in its well-observed
eigen-directions, keeping the prior (here: the wheel odometry's prediction) in the others.

Translations (m) and rotations (rad) are compared on one scale by expressing rotations as the
arc they sweep at ``rotation_length_m``: the Hessian ``H`` (source frame, order translation,
rotation, per matched point) becomes ``S H S`` with ``S = diag(1, 1, 1, 1/L, 1/L, 1/L)``.
A direction is observed when its eigenvalue there is at least ``min_eigenvalue``.

Example (flat ground: z, roll, pitch observed, x, y, yaw not):
    >>> import numpy as np
    >>> from virtr.core import se3
    >>> from virtr.localize.registration import RegistrationConfig, make_target
    >>> g = np.mgrid[-15:15:0.3, -15:15:0.3].reshape(2, -1).T
    >>> ground = np.c_[g, 0.01 * np.sin(g[:, 0])]
    >>> prior = se3.pose_from_xyz_yaw(0.4, -0.3, 0.1, 0.05)  # the wheel prior, z wrong by 0.1
    >>> out = register_observed(ground, make_target(ground), prior, RegistrationConfig())
    >>> out.num_observed, bool(abs(out.result.T_target_source[2, 3]) < 0.01)
    (3, True)
    >>> bool(np.allclose(out.result.T_target_source[:2, 3], (0.4, -0.3), atol=0.02))
    True
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from virtr.core.errors import ConfigError
from virtr.core.se3 import exp, inverse, log, relative, rotation_angle
from virtr.localize.health import HealthMonitor
from virtr.localize.registration import RegistrationConfig, RegistrationResult, register


@dataclass(frozen=True)
class DegeneracyConfig:
    """Which pose directions count as observed by a registration."""

    min_eigenvalue: float = 0.03
    """Smallest eigenvalue of the scaled per-point Hessian (per matched point, rotations as
    arcs at ``rotation_length_m``) of an observed direction. Measured in the twin's LiDAR
    odometry (OS1-128, scan to local map): on the grassy field x, y, yaw give a median
    4e-5 - 7e-5 but spikes to 0.02-0.12 in a few % of the scans (noisy normals of a young
    local map), whose corrections then jitter by 1-2 cm per scan; z, roll, pitch 0.95-1.5;
    in the parking lot the smallest is >= 0.09 (5th percentile 0.095)."""
    rotation_length_m: float = 10.0
    """Lever arm at which a rotation is compared with a translation, metres (the middle of
    the LiDAR's useful ranges)."""

    def __post_init__(self) -> None:
        if not (self.min_eigenvalue >= 0 and math.isfinite(self.min_eigenvalue)):
            raise ConfigError("DegeneracyConfig.min_eigenvalue must be finite and >= 0")
        if not self.rotation_length_m > 0:
            raise ConfigError("DegeneracyConfig.rotation_length_m must be > 0")


@dataclass(frozen=True)
class ObservedRegistration:
    """A registration corrected only in its observed directions.

    Attributes:
        result: the :class:`RegistrationResult`, its pose the prior moved only along the
            observed directions, ``converged`` judged on those directions.
        num_observed: observed directions (0..6) at the final linearisation.
        scaled_eigenvalues: (6,) eigenvalues of the scaled Hessian, ascending.
        basis: (6, num_observed) the observed directions, in (translation m, rotation rad)
            coordinates of the source frame (right perturbation ``T exp(delta)``).
    """

    result: RegistrationResult
    num_observed: int
    scaled_eigenvalues: np.ndarray
    basis: np.ndarray


def _scale(config: DegeneracyConfig) -> np.ndarray:
    L = config.rotation_length_m
    return np.array([1.0, 1.0, 1.0, 1.0 / L, 1.0 / L, 1.0 / L])


def observed_directions(
    hessian: np.ndarray, config: DegeneracyConfig | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The observed subspace of a per-point registration Hessian (6, 6).

    Returns:
        (projector (6, 6) onto the observed directions in (m, rad) twist coordinates,
        scaled eigenvalues (6,) ascending, basis (6, k) of the observed directions).
    """
    cfg = config or DegeneracyConfig()
    s = _scale(cfg)
    Hs = s[:, None] * np.asarray(hessian, dtype=np.float64) * s[None, :]
    lam, W = np.linalg.eigh(0.5 * (Hs + Hs.T))
    Wk = W[:, lam >= cfg.min_eigenvalue]
    # delta = S delta_s: project in the scaled coordinates, then scale back
    P = (s[:, None] * Wk) @ (Wk.T / s[None, :])
    basis = s[:, None] * Wk
    norms = np.linalg.norm(basis, axis=0)
    return P, lam, basis / np.where(norms > 0, norms, 1.0)


def project_to_observed(
    T_prior: np.ndarray,
    T_registered: np.ndarray,
    hessian: np.ndarray,
    config: DegeneracyConfig | None = None,
) -> np.ndarray:
    """(4, 4) the prior moved toward a registered pose only along the observed directions.

    ``delta = log(T_prior^-1 T_registered)`` (right perturbation, source frame) is projected
    on the observed eigen-directions of ``hessian`` (6, 6, per matched point, source frame).
    """
    P, _, _ = observed_directions(hessian, config)
    delta = log(inverse(T_prior) @ T_registered)
    return np.asarray(T_prior, dtype=np.float64) @ exp(P @ delta)


def register_observed(
    source: object,
    target: object,
    T_prior: np.ndarray,
    config: RegistrationConfig | None = None,
    degeneracy: DegeneracyConfig | None = None,
) -> ObservedRegistration:
    """Point-to-plane ICP whose every Gauss-Newton update is projected on observed directions.

    The same schedule as :func:`~virtr.localize.registration.register` (its stages, gates and
    robust kernel), one iteration at a time; after each, the update is projected with the
    Hessian of that linearisation, so unobserved directions keep the prior exactly. A stage
    ends when the projected update is below the tolerances.

    Args:
        source: a Cloud or (N, 3) points in the source frame.
        target: a registration target (:func:`~virtr.localize.registration.make_target`).
        T_prior: (4, 4) the prior pose of the source in the target (e.g. the wheel odometry's
            prediction), kept in the unobserved directions.
        config: the registration (point-to-plane engine).
        degeneracy: the observed-direction threshold.
    """
    cfg = config or RegistrationConfig()
    if cfg.engine != "point_to_plane":
        cfg = replace(cfg, engine="point_to_plane")
    deg = degeneracy or DegeneracyConfig()
    src = np.asarray(getattr(source, "points_m", source), dtype=np.float64)
    if len(src) > cfg.max_source_points:  # the subset register() would draw, drawn once
        pick = np.random.default_rng(cfg.seed).choice(len(src), cfg.max_source_points, False)
        src = src[np.sort(pick)]
    T = np.asarray(T_prior, dtype=np.float64).copy()
    iterations, small, res = 0, False, None
    for stage in cfg.stages:
        one = replace(cfg, stages=(replace(stage, max_iterations=1),))
        small = False
        for _ in range(stage.max_iterations):
            res = register(src, target, T, one)
            iterations += 1
            if res.num_matched < 6:
                small = False
                break
            P, _, _ = observed_directions(res.hessian, deg)
            delta = P @ log(inverse(T) @ res.T_target_source)
            T = T @ exp(delta)
            if (
                np.linalg.norm(delta[:3]) < cfg.translation_tol_m
                and np.linalg.norm(delta[3:]) < cfg.rotation_tol_rad
            ):
                small = True
                break
    _, lam, basis = observed_directions(res.hessian, deg)
    out = replace(
        res,
        T_target_source=T,
        converged=bool(small and res.num_matched >= cfg.min_matched),
        iterations=iterations,
    )
    return ObservedRegistration(out, int(basis.shape[1]), lam, basis)


@dataclass(frozen=True)
class ObservedLocalization:
    """A localization against a submap that corrected only what the scan observes.

    Attributes:
        T_target_source: (4, 4) the prior corrected along the observed directions (use it
            when ``reason`` is None, also when not ``full``).
        registration: the :class:`ObservedRegistration`.
        full: all six directions observed: a localization in the usual sense, which ends dead
            reckoning; otherwise a partial correction (e.g. z, roll, pitch on a flat field)
            while x, y, yaw stay dead-reckoned.
        reason: why the correction must not be used at all (health checks), or None.
    """

    T_target_source: np.ndarray
    registration: ObservedRegistration
    full: bool
    reason: str | None


def localize_observed(
    source: object,
    target: object,
    T_prior: np.ndarray,
    health: HealthMonitor,
    config: RegistrationConfig | None = None,
    degeneracy: DegeneracyConfig | None = None,
    initializing: bool = False,
) -> ObservedLocalization:
    """Register a scan to a submap from a prior, correcting only its observed directions.

    The localization chain's degeneracy-aware step (with wheel odometry as the prior): it
    runs :func:`register_observed` and the health checks except the conditioning one (the
    unobserved directions were not moved, so a degenerate scene is no reason to refuse the
    rest). Frames as in :func:`register_observed` (e.g. submap vertex <- base_link).

    Args:
        source: the scan's preprocessed cloud (base_link).
        target: the submap's registration target.
        T_prior: (4, 4) the prior pose of the scan in the submap's frame.
        health: the chain's :class:`HealthMonitor` (its thresholds decide).
        initializing: no localization was accepted yet (larger corrections allowed).
    """
    obs = register_observed(source, target, T_prior, config, degeneracy)
    res = obs.result
    change = relative(T_prior, res.T_target_source)
    why = health.reason_rejected(
        float(res.matched_ratio),
        float(res.hessian_eigenvalues[0]),
        bool(res.converged),
        float(np.linalg.norm(change[:3, 3])),
        float(np.degrees(rotation_angle(change[:3, :3]))),
        initializing=initializing,
        check_conditioning=False,
    )
    if why is None and obs.num_observed == 0:
        why = "no pose direction observed"
    return ObservedLocalization(res.T_target_source, obs, obs.num_observed == 6, why)
