"""Localization health: localized, dead reckoning or lost, from the registration's figures.

A localization is trusted when the live scan matched enough of the submap (matched ratio) and
the registration was well conditioned: the smallest eigenvalues of its Gauss-Newton Hessian
(per matched point) show a degenerate, feature-poor scene (a flat field, a long wall) where a
direction of the pose is not observed. Between trusted localizations the robot dead-reckons on
its LiDAR odometry, within limits of time and distance; beyond them it is lost. When the robot
has wheel odometry (:attr:`HealthMonitor.wheel_odometry`), its odometry keeps a metric motion
prior even where the scans observe only part of the pose (a flat field), and dead reckoning
may last longer: separate limits, ``max_dead_reckoning_wheel_s`` / ``_m``.

Example:
    >>> h = HealthMonitor(HealthConfig())
    >>> h.update(0.0, 0.0, accepted=True).state
    'localized'
    >>> h.update(1.0, 0.5, accepted=False).state
    'dead_reckoning'
    >>> h.update(2.0, 1.5, accepted=False).state
    'dead_reckoning'
    >>> h.update(9.0, 8.0, accepted=False).state
    'lost'
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from virtr.core.errors import ConfigError

LOCALIZED = "localized"
DEAD_RECKONING = "dead_reckoning"
LOST = "lost"
STATES = (LOCALIZED, DEAD_RECKONING, LOST)


@dataclass(frozen=True)
class HealthConfig:
    """When a localization is accepted and how long dead reckoning may last."""

    min_matched_ratio: float = 0.45
    """Accept a localization only when more than this share of the scan's points found a
    submap partner (the published LT&R threshold)."""
    min_hessian_eigenvalue: float = 0.005
    """Smallest eigenvalue of the registration's Hessian per matched point below which the
    scene is degenerate (a pose direction unobserved) and the localization is not accepted."""
    max_translation_change_m: float = 0.75
    """Reject a localization that moves the pose more than this from the odometry prior, m."""
    max_rotation_change_deg: float = 5.0
    """Reject a localization that turns the pose more than this from the prior, degrees."""
    initial_translation_change_m: float = 2.0
    """Until the first accepted localization the prior is only the operator's hint: accept
    a correction up to this far from it, m."""
    initial_rotation_change_deg: float = 30.0
    """... and turning up to this much, degrees."""
    max_dead_reckoning_s: float = 5.0
    """Dead reckoning longer than this since the last accepted localization is 'lost', s."""
    max_dead_reckoning_m: float = 5.0
    """Dead reckoning farther than this since the last accepted localization is 'lost', m."""
    max_dead_reckoning_wheel_s: float = 600.0
    """With wheel odometry: the time limit of dead reckoning, s. Long enough to cross a
    feature-poor field at the repeat's speed (the grassy preset's 253 m loop takes ~330 s);
    the position then drifts with the wheel odometry (with the default slip model ~1-4 % of
    the distance driven on grass, mostly in turns), which the estimate cannot see: the weak
    stretches are reported, and the corridor check still stops a robot that leaves the path."""
    max_dead_reckoning_wheel_m: float = 300.0
    """With wheel odometry: the distance limit of dead reckoning, m (see the time limit)."""

    def __post_init__(self) -> None:
        for name in (
            "max_translation_change_m",
            "max_rotation_change_deg",
            "max_dead_reckoning_s",
            "max_dead_reckoning_m",
            "max_dead_reckoning_wheel_s",
            "max_dead_reckoning_wheel_m",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"HealthConfig.{name} must be finite and > 0, got {v}")
        if not 0.0 <= self.min_matched_ratio < 1.0:
            raise ConfigError(
                f"HealthConfig.min_matched_ratio must be in [0, 1), got {self.min_matched_ratio}"
            )
        if self.min_hessian_eigenvalue < 0:
            raise ConfigError("HealthConfig.min_hessian_eigenvalue must be >= 0")


@dataclass(frozen=True)
class Health:
    """The health after one scan.

    Attributes:
        state: ``localized`` | ``dead_reckoning`` | ``lost``.
        since_localized_s: time since the last accepted localization, s (inf: never).
        since_localized_m: odometry distance since then, m (inf: never).
    """

    state: str
    since_localized_s: float
    since_localized_m: float


class HealthMonitor:
    """Tracks time and distance since the last accepted localization (see module docstring)."""

    def __init__(self, config: HealthConfig) -> None:
        self.config = config
        self._t_loc = -math.inf
        self._s_loc = -math.inf
        self.wheel_odometry = False
        """The odometry has a wheel-odometry prior: the ``_wheel`` dead-reckoning limits apply."""

    def reason_rejected(
        self,
        matched_ratio: float,
        min_eigenvalue: float,
        converged: bool,
        translation_change_m: float,
        rotation_change_deg: float,
        initializing: bool = False,
        check_conditioning: bool = True,
    ) -> str | None:
        """Why a registration must not be accepted, or None when it may.

        ``initializing``: no localization was accepted yet, so the prior is only the start
        hint and larger corrections are allowed. ``check_conditioning=False`` skips the
        degenerate-scene test, for a registration that corrected only its observed directions
        (:func:`virtr.localize.degeneracy.localize_observed`).
        """
        c = self.config
        max_t = c.initial_translation_change_m if initializing else c.max_translation_change_m
        max_r = c.initial_rotation_change_deg if initializing else c.max_rotation_change_deg
        # the scene's causes first: a degenerate or half-matched scan does not converge either
        if not matched_ratio > c.min_matched_ratio:
            return f"matched ratio {matched_ratio:.2f} <= {c.min_matched_ratio:.2f}"
        if check_conditioning and not min_eigenvalue >= c.min_hessian_eigenvalue:
            return (
                f"degenerate scene: smallest Hessian eigenvalue {min_eigenvalue:.3g} < "
                f"{c.min_hessian_eigenvalue:.3g}"
            )
        if not converged:
            return "registration did not converge"
        if translation_change_m > max_t:
            return f"jump of {translation_change_m:.2f} m from the prior"
        if rotation_change_deg > max_r:
            return f"turn of {rotation_change_deg:.1f} deg from the prior"
        return None

    def update(self, t_s: float, odometry_distance_m: float, accepted: bool) -> Health:
        """The state after a scan at time ``t_s`` with cumulative odometry distance (m).

        The operator's start hint counts as a localization at the first scan.
        """
        if accepted or self._t_loc == -math.inf:
            self._t_loc, self._s_loc = t_s, odometry_distance_m
        dt, ds = t_s - self._t_loc, odometry_distance_m - self._s_loc
        c = self.config
        max_s, max_m = (
            (c.max_dead_reckoning_wheel_s, c.max_dead_reckoning_wheel_m)
            if self.wheel_odometry
            else (c.max_dead_reckoning_s, c.max_dead_reckoning_m)
        )
        if accepted:
            state = LOCALIZED
        elif dt > max_s or ds > max_m:
            state = LOST
        else:
            state = DEAD_RECKONING
        return Health(state, dt, ds)
