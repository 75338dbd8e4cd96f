"""Map deformation seen by localization: a planar strain of the map about the robot.

A drone reconstruction is not metric everywhere: it is scaled, stretched and bent by a few
per cent over tens of metres (``virtr reconstruct --backend model`` models it as a global scale
plus a smooth drift). A live LiDAR scan is metric. Registering it rigidly to a stretched submap
puts the robot off by ``strain x lever arm`` (1 % over 10 m is 10 cm), where the lever arm is
the distance from the robot to the features that pin it. Near the robot the map's distortion is
close to linear: ``q_map = t + (I + E) R p_base`` with ``E`` a small symmetric strain. With
``E`` estimated jointly with the pose (about the robot, so the robot maps to ``t`` whatever
``E`` is), the pose is that of the robot *in the map's own geometry*, which is what steering
along a path taught in that map needs.

The strain is the horizontal strain (``exx``, ``eyy``, ``exy`` of the target frame's xy plane;
a map's vertical scale does not move the robot sideways) and the vertical shear (``ezx``,
``ezy``: heights that drift across the site). It is weakly observed from one scan, so it
gets a prior: a stationary Gauss-Markov process along the route, zero-mean (ties the scale
to 1) and correlated over tens of metres (ties a submap's strain to its neighbours').
:class:`StrainFilter` carries it from scan to scan in the map frame.

Units: strain is dimensionless (0.01 = 1 %); frames: ``target`` is the submap vertex's frame,
``map`` the teach map's.

Example:
    >>> import numpy as np
    >>> f = StrainFilter(DeformationConfig())
    >>> prior = f.prior_in(np.eye(4), travelled_m=0.0)
    >>> prior.mean.tolist(), bool(np.allclose(prior.information, np.eye(5) / 0.03**2))
    ([0.0, 0.0, 0.0, 0.0, 0.0], True)
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from virtr.core.errors import ConfigError

STRAIN_NAMES = ("exx", "eyy", "exy", "ezx", "ezy")
"""Order of the strain vector: E = [[exx, exy, 0], [exy, eyy, 0], [ezx, ezy, 0]] (horizontal
strain, and the vertical shear of a map whose heights drift across the site: its ground tilts
while its walls stay vertical, which no rotation of the scan matches)."""
NUM_STRAIN = len(STRAIN_NAMES)
BEND_NAMES = ("kx_xx", "kx_xy", "kx_yy", "ky_xx", "ky_xy", "ky_yy")
"""Order of the curvature terms that may follow the strain (1 / m): the map's horizontal bend
about the robot, C(p) = (K_x . c(p), K_y . c(p)) with c(p) = (p_x^2 / 2, p_x p_y, p_y^2 / 2)
(:func:`bend_offsets`; ``DeformationConfig.curvature_sigma_per_m``)."""
NUM_BEND = len(BEND_NAMES)


@dataclass(frozen=True)
class DeformationConfig:
    """How localization estimates the map's local strain (defaults: drone reconstructions)."""

    strain_sigma: float = 0.03
    """Standard deviation of each strain component about zero (ties the map's scale to 1: a
    reconstruction georegistered to GPS is within a few per cent), dimensionless."""
    correlation_length_m: float = 50.0
    """Distance over which the strain decorrelates, metres (ties a submap's strain to its
    neighbours'): the strain is a stationary Gauss-Markov process along the route, so the
    prior after driving d metres keeps exp(-d / L) of the last estimate and its uncertainty
    grows back towards ``strain_sigma``."""
    curvature_window_m: float = 20.0
    """The strain's change over this many metres driven measures the map's curvature (how
    far it departs from one strain over a scan), metres."""
    global_sigma: float = 0.05
    """Standard deviation of the strain the whole route shares (a reconstruction's overall
    scale error: GPS-georegistered maps are off by up to a few per cent), dimensionless. It
    is learnt as the robot drives (:attr:`StrainFilter.global_map`) and the local
    Gauss-Markov prior reverts to it instead of to zero; 0 turns it off."""
    adapt_length_m: float | None = 100.0
    """Learn the local strain's spread from the route instead of holding ``strain_sigma``:
    the prior's standard deviation follows the estimates' spread about the route's common
    strain (expectation-maximisation, exponentially forgotten over this many metres), so a
    map that turns out nearly metric gets a tight prior (the strain then takes no lateral
    information from the scan) and a bent one a loose one. None: fixed ``strain_sigma``."""
    sigma_bounds: tuple[float, float] = (0.003, 0.06)
    """Range the learnt local spread is kept in, dimensionless."""
    range_scale_m: float | None = 16.0
    """Weigh each scan point by a Gaussian of its horizontal range with this scale, metres
    (the registration's ``distance_scale_m``; None: no range weighting). A reconstruction's
    bends are not one strain over a scan: a drift of ~50 m wavelength curves across the
    LiDAR's 40 m, and the far features' misfit pulls the pose sideways by about
    ``curvature x range^2 / 2``. Fitted to the twin's realistic parking map with its known
    distortion and no noise (``benchmarks/bench_strain_bias.py``), one strain about the robot
    misplaces it by 11.6 cm rms laterally with every feature weighed alike, 10.0 cm at 16 m
    and 8.8 cm at 12 m, and that bias tracks the closed-loop localization error (correlation
    0.85). Closed loop, whole route: parking 10.4-10.7 / 22.5-23.6 cm (rms / max) unweighted,
    8.9-9.4 / 20.9-21.7 cm at 16 m (seeds 0-2), 9.5 / 32.6 cm at 10 m (too few near features:
    a moved car or a floater then dominates); dome 10.4-11.0 cm unweighted, 9.7-10.7 cm at
    16 m."""

    curvature_sigma_per_m: float | None = None
    """Also estimate, with each localization, the map's horizontal bend about the robot
    (second-order terms, :data:`BEND_NAMES`) under a zero-mean prior of this standard
    deviation, 1 / m; None: one strain about the robot. A drift of amplitude A and wavelength
    lambda bends the map by about A (2 pi / lambda)^2 (0.1 m over 50 m: 0.0016 / m), which a
    strain alone leaves as a sideways pull of ``curvature x range^2 / 2`` on the pose. Off by
    default: where the features lie on one side of the robot, a bend trades with the
    translation. Twin, realistic error model, whole routes, 16 m range weight, 0.002 / m with
    the fallback of ``curvature_max_inflation``, seeds 0-2: parking 7.7-8.5 / 17.9-19.9 cm
    true lateral RMSE / max against 8.9-9.4 / 20.9-21.7 cm without; dome 9.5-10.3 /
    32.8-35.7 cm against 9.7-10.7 / 25.5-34.2 cm, worse in its first 40 m, where every
    feature is far and on one side."""
    curvature_max_inflation: float = 2.0
    """With the curvature terms, a scan whose bend widens the sideways position's variance more
    than this many times (:func:`bend_inflation`) is registered again with the strain alone,
    dimensionless (>= 1; math.inf: never)."""

    def __post_init__(self) -> None:
        if not self.curvature_max_inflation >= 1.0:
            raise ConfigError(
                "DeformationConfig.curvature_max_inflation must be >= 1, got "
                f"{self.curvature_max_inflation}"
            )
        if self.curvature_sigma_per_m is not None and not (
            math.isfinite(self.curvature_sigma_per_m) and self.curvature_sigma_per_m > 0
        ):
            raise ConfigError(
                "DeformationConfig.curvature_sigma_per_m must be > 0 (or None), got "
                f"{self.curvature_sigma_per_m}"
            )
        for name in ("strain_sigma", "correlation_length_m", "curvature_window_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"DeformationConfig.{name} must be finite and > 0, got {v}")
        if not (math.isfinite(self.global_sigma) and self.global_sigma >= 0):
            raise ConfigError(
                f"DeformationConfig.global_sigma must be >= 0, got {self.global_sigma}"
            )
        if self.range_scale_m is not None and not (
            math.isfinite(self.range_scale_m) and self.range_scale_m > 0
        ):
            raise ConfigError(
                f"DeformationConfig.range_scale_m must be > 0 (or None), got {self.range_scale_m}"
            )
        lo, hi = self.sigma_bounds
        if self.adapt_length_m is not None and not (
            math.isfinite(self.adapt_length_m) and self.adapt_length_m > 0 and 0 < lo <= hi
        ):
            raise ConfigError(
                "DeformationConfig.adapt_length_m must be > 0 (or None) and sigma_bounds "
                f"0 < low <= high, got {self.adapt_length_m}, {self.sigma_bounds}"
            )


@dataclass(frozen=True)
class StrainPrior:
    """A Gaussian prior on the strain for one registration (target frame).

    Attributes:
        mean: (5,) prior strain (:data:`STRAIN_NAMES`), or (11,) followed by the curvature
            terms (:data:`BEND_NAMES`, 1 / m), which the registration then estimates too.
        information: (5, 5) or (11, 11) inverse covariance, 1 / strain^2 (m^2 for the
            curvature terms).
    """

    mean: np.ndarray
    information: np.ndarray


def strain_matrix(strain: np.ndarray) -> np.ndarray:
    """(3, 3) deformation gradient minus identity, E, of a (5,) strain vector (STRAIN_NAMES)."""
    exx, eyy, exy, ezx, ezy = (float(v) for v in strain)
    return np.array([[exx, exy, 0.0], [exy, eyy, 0.0], [ezx, ezy, 0.0]])


def bend_matrix(strain_and_bend: np.ndarray) -> np.ndarray:
    """(2, 3) curvature matrix K (rows x, y; 1 / m) of an (11,) strain-and-curvature vector."""
    return np.asarray(strain_and_bend, dtype=np.float64)[NUM_STRAIN:].reshape(2, 3)


def bend_offsets(K: np.ndarray, points_rel_m: np.ndarray) -> np.ndarray:
    """(N, 2) horizontal displacement C(p) of the bend K (2, 3) at (N, >= 2) points relative
    to the robot (target frame), metres: ``K @ (p_x^2 / 2, p_x p_y, p_y^2 / 2)``."""
    x, y = points_rel_m[:, 0], points_rel_m[:, 1]
    return np.column_stack([0.5 * x * x, x * y, 0.5 * y * y]) @ np.asarray(K).T


def with_bend_prior(prior: StrainPrior, sigma_per_m: float) -> StrainPrior:
    """``prior`` extended by a zero-mean prior of ``sigma_per_m`` (1 / m) on each curvature
    term (:data:`BEND_NAMES`; isotropic, so the same in every target frame)."""
    n = NUM_STRAIN + NUM_BEND
    info = np.zeros((n, n))
    info[:NUM_STRAIN, :NUM_STRAIN] = prior.information
    info[NUM_STRAIN:, NUM_STRAIN:] = np.eye(NUM_BEND) / sigma_per_m**2
    return StrainPrior(np.concatenate([prior.mean, np.zeros(NUM_BEND)]), info)


def bend_inflation(covariance: np.ndarray) -> float:
    """How much the bend's uncertainty widens the sideways position: the posterior variance of
    the translation's y (base frame, index 1) over its variance were the curvature terms known,
    of a (17, 17) registration covariance (pose, strain, curvature; >= 1, dimensionless).

    Near 1 the scan tells the bend from a shift (near and far features on a side); large, the
    two trade (every feature far and on one side), so the bend would move the robot on the
    strength of its prior alone.
    """
    S = np.asarray(covariance, dtype=np.float64)
    b = slice(6 + NUM_STRAIN, 6 + NUM_STRAIN + NUM_BEND)
    s_yb = S[1, b]
    known = S[1, 1] - s_yb @ np.linalg.solve(S[b, b], s_yb)
    return float(S[1, 1] / known) if known > 0 else math.inf


def _strain_vector(E: np.ndarray) -> np.ndarray:
    return np.array([E[0, 0], E[1, 1], 0.5 * (E[0, 1] + E[1, 0]), E[2, 0], E[2, 1]])


def rotate_strain(yaw_rad: float) -> np.ndarray:
    """(5, 5) linear map G taking a strain vector in frame b to frame a, with a = Rz(yaw) b.

    ``E_a = R E_b R^T``; covariances transform as ``G P G^T``.
    """
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    basis = np.eye(NUM_STRAIN)
    return np.column_stack([_strain_vector(R @ strain_matrix(b) @ R.T) for b in basis])


def heading_offset_rad(T_target_source: np.ndarray, strain: np.ndarray) -> float:
    """Angle (rad, about z) from the robot's registered heading to the one to steer by.

    The map carries the robot's forward direction ``R e_x`` to ``(I + E) R e_x``; the path
    tangent is carried the same way, so the heading to steer by is that of the latter.
    """
    fwd = np.asarray(T_target_source, dtype=np.float64)[:3, 0]
    v = fwd + strain_matrix(strain) @ fwd
    return math.atan2(fwd[0] * v[1] - fwd[1] * v[0], fwd[0] * v[0] + fwd[1] * v[1])


def strain_step(T_trunk_base: np.ndarray, step: np.ndarray, E_trunk: np.ndarray) -> np.ndarray:
    """(4, 4) odometry step ``step`` (base frame, metric) as the map sees it: its translation,
    expressed in the trunk frame through ``T_trunk_base``, stretched by ``I + E_trunk`` (3, 3
    strain in the trunk frame), so that dead reckoning over a stretched map keeps pace with
    the map's own geometry."""
    R = np.asarray(T_trunk_base, dtype=np.float64)[:3, :3]
    out = np.array(step, dtype=np.float64)
    d = R @ out[:3, 3]
    out[:3, 3] = R.T @ (d + E_trunk @ d)
    return out


def turn_heading(T: np.ndarray, angle_rad: float) -> np.ndarray:
    """(4, 4) copy of the pose ``T`` turned by ``angle_rad`` about its frame's z axis, in place."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    out = np.array(T, dtype=np.float64)
    out[:3, :3] = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ out[:3, :3]
    return out


class StrainFilter:
    """The map's strain along the route, carried in the teach map's frame (module docstring).

    Per registration: :meth:`prior_in` gives the prior in the submap's frame (the Gauss-Markov
    prediction over the distance driven since the last call), and :meth:`update` takes back
    the registration's posterior.
    """

    def __init__(self, config: DeformationConfig) -> None:
        self.config = config
        self.mean_map = np.zeros(NUM_STRAIN)
        """(5,) strain estimate in the teach map's frame (:data:`STRAIN_NAMES`)."""
        self.cov_map = np.eye(NUM_STRAIN) * config.strain_sigma**2
        """(5, 5) its covariance."""
        self.global_map = np.zeros(NUM_STRAIN)
        """(5,) the strain the whole route shares (teach map frame), learnt as it drives."""
        self._global_info = (
            np.zeros(NUM_STRAIN)
            if config.global_sigma == 0
            else np.full(NUM_STRAIN, 1.0 / config.global_sigma**2)
        )
        self.sigma = np.full(NUM_STRAIN, config.strain_sigma)
        """(5,) standard deviation of the local strain about the common one (learnt when
        ``adapt_length_m`` is set)."""
        self._second_moment = self.sigma**2
        self._since_update_m = 0.0
        self._driven_m = 0.0
        self._history: deque[tuple[float, np.ndarray]] = deque()

    @property
    def curvature_per_m(self) -> float:
        """The horizontal strain's rate of change along the route, 1 / m (0 until the robot
        has driven a window): a map bent on the scale of a scan has a strain that changes as
        the robot drives, and one strain about the robot then misplaces far features by about
        ``curvature * range^2 / 2``."""
        if len(self._history) < 2:
            return 0.0
        (s0, e0), (s1, e1) = self._history[0], self._history[-1]
        if s1 - s0 < 0.5 * self.config.curvature_window_m:
            return 0.0
        return float(np.linalg.norm((e1 - e0)[:3]) / (s1 - s0))

    def prior_in(self, T_map_target: np.ndarray, travelled_m: float) -> StrainPrior:
        """The prior for a registration in a target frame at ``T_map_target`` (4, 4).

        Predicts the Gauss-Markov strain over ``travelled_m`` metres (>= 0) driven since the
        last call; the prediction becomes the filter's state (so it keeps decaying while
        registrations are refused).
        """
        c = self.config
        d = max(float(travelled_m), 0.0)
        self._driven_m += d
        self._since_update_m += d
        a = math.exp(-d / c.correlation_length_m)
        g = self.global_map
        self.mean_map = g + a * (self.mean_map - g)
        self.cov_map = a * a * self.cov_map + (1.0 - a * a) * np.diag(self.sigma**2)
        G = rotate_strain(-_yaw(T_map_target))  # map -> target
        return StrainPrior(G @ self.mean_map, np.linalg.inv(G @ self.cov_map @ G.T))

    def update(self, T_map_target: np.ndarray, strain: np.ndarray, cov: np.ndarray) -> None:
        """Take the posterior strain (5,) and covariance (5, 5) of a registration (target)."""
        G = rotate_strain(_yaw(T_map_target))  # target -> map
        self.mean_map = G @ np.asarray(strain, dtype=np.float64)
        self.cov_map = G @ np.asarray(cov, dtype=np.float64) @ G.T
        self._learn(self._since_update_m)
        self._since_update_m = 0.0
        h = self._history
        h.append((self._driven_m, self.mean_map.copy()))
        while len(h) > 2 and h[-1][0] - h[1][0] >= self.config.curvature_window_m:
            h.popleft()

    def _learn(self, driven_m: float) -> None:
        """Fold the latest posterior into the route's common strain and the local spread.

        The common strain is a constant observed once per correlation length (each
        posterior counts ``driven / correlation_length`` of an independent look at it, with
        the local spread as its noise); the spread is the EM estimate
        ``E[(e - common)^2] = (mean - common)^2 + var`` forgotten over ``adapt_length_m``.
        """
        c = self.config
        w = min(driven_m / c.correlation_length_m, 1.0)
        if w <= 0:
            return
        var = np.diag(self.cov_map)
        if c.global_sigma > 0:
            wi = w / (self.sigma**2 + var)
            self.global_map = (self._global_info * self.global_map + wi * self.mean_map) / (
                self._global_info + wi
            )
            self._global_info = self._global_info + wi
        if c.adapt_length_m is not None:
            f = math.exp(-driven_m / c.adapt_length_m)
            moment = (self.mean_map - self.global_map) ** 2 + var
            self._second_moment = f * self._second_moment + (1.0 - f) * moment
            lo, hi = c.sigma_bounds
            self.sigma = np.clip(np.sqrt(self._second_moment), lo, hi)

    def in_frame(self, T_map_frame: np.ndarray) -> np.ndarray:
        """(3, 3) the current strain matrix E expressed in the frame at ``T_map_frame``."""
        return strain_matrix(rotate_strain(-_yaw(T_map_frame)) @ self.mean_map)


def _yaw(T: np.ndarray) -> float:
    return math.atan2(float(T[1, 0]), float(T[0, 0]))


def strain_stretches(
    arc_length_m: np.ndarray, strain_map: np.ndarray, stretch_m: float = 25.0
) -> list[dict[str, float]]:
    """The estimated map distortion per stretch of the route, for run summaries and reports.

    Args:
        arc_length_m: (K,) progress along the teach path at each scan, metres.
        strain_map: (K, 5) strain estimates (:data:`STRAIN_NAMES`, teach map frame).
        stretch_m: stretch length, metres.

    Returns:
        One dict per stretch driven: ``from_m``, ``to_m``, ``scale`` (the map's mean
        horizontal scale against the world, 1 + (exx + eyy) / 2, median over the stretch),
        ``strain_max`` (largest principal horizontal strain magnitude), ``shear_max``
        (largest vertical shear magnitude), dimensionless.
    """
    s = np.asarray(arc_length_m, dtype=np.float64).reshape(-1)
    e = np.asarray(strain_map, dtype=np.float64).reshape(-1, NUM_STRAIN)
    out: list[dict[str, float]] = []
    if len(s) == 0:
        return out
    k = np.floor(np.maximum(s, 0.0) / stretch_m).astype(np.int64)
    for b in np.unique(k):
        sel = e[k == b]
        mean = 0.5 * (sel[:, 0] + sel[:, 1])
        dev = np.hypot(0.5 * (sel[:, 0] - sel[:, 1]), sel[:, 2])
        out.append(
            {
                "from_m": float(b * stretch_m),
                "to_m": float((b + 1) * stretch_m),
                "scale": float(1.0 + np.median(mean)),
                "strain_max": float(np.max(np.abs(mean) + dev)),
                "shear_max": float(np.max(np.hypot(sel[:, 3], sel[:, 4]))),
            }
        )
    return out


def band_coverage(
    lateral_true_m: np.ndarray, lateral_est_m: np.ndarray, sigma_m: np.ndarray, z: float = 1.96
) -> float | None:
    """Share of scans whose true lateral error lies in the estimate's band (est +- z sigma).

    The self-assessment check: with z = 1.96 (95 %) an honest estimator covers >= 90 % of
    the route. Scans without a sigma (before the first localization) are left out; None when
    none has one. All arrays (K,), metres, same sign convention.
    """
    t = np.asarray(lateral_true_m, dtype=np.float64).reshape(-1)
    e = np.asarray(lateral_est_m, dtype=np.float64).reshape(-1)
    sg = np.asarray(sigma_m, dtype=np.float64).reshape(-1)
    ok = np.isfinite(sg)
    if not np.any(ok):
        return None
    return float(np.mean(np.abs(t[ok] - e[ok]) <= z * sg[ok]))
