"""Registration of a source cloud to a target map: selectable engines behind :func:`register`.

Engines:

- ``"point_to_plane"`` (default, the paper's algorithm): point-to-plane ICP, Gauss-Newton on
  SE(3) with a right perturbation ``T <- T exp(delta)`` (so ``delta`` and the Hessian live in
  the source frame, about the robot), robust IRLS weights (Cauchy or Geman-McClure on the
  point-to-plane residual) times the target point's planarity, in LT&R's two stages (4
  iterations with 1.5 m pairing / 1.0 m planar gate, then up to 50 with 1.0 / 0.3 m).
- ``"gicp"`` and ``"vgicp"``: small_gicp's C++ Generalized-ICP (KdTree) and voxelised GICP.

small_gicp's own ``PLANE_ICP`` is not offered: its factor (small_gicp 1.0.1) multiplies the
normal and the residual element-wise, so it minimises sum_k (n_k r_k)^2 (an axis-weighted
point-to-point cost) instead of (n . r)^2. Started at the exact truth of a synthetic pair it
settles 5.7 mm off (ours 1.6 mm, GICP 0.8 mm, point-to-point 8.4 mm); on the real HDL-32E pair
it lands 1.6 cm from the reference, which is only good to +-2 cm.

Frames: ``T_target_source`` maps source points into the target frame. Units: metres, radians.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from virtr.core.errors import ConfigError, InputError
from virtr.core.se3 import exp, log, validate_pose
from virtr.localize.deformation import (
    NUM_STRAIN,
    StrainPrior,
    bend_matrix,
    bend_offsets,
    strain_matrix,
)
from virtr.localize.icp_kernel import KERNELS, normal_equations
from virtr.localize.preprocess import Cloud, as_points, transform_points
from virtr.localize.voxel_map import RegistrationTarget, make_target

__all__ = [
    "ENGINES",
    "LTR_STAGES",
    "IcpStage",
    "RegistrationConfig",
    "RegistrationPrior",
    "RegistrationResult",
    "RegistrationTarget",
    "make_target",
    "register",
]

ENGINES = ("point_to_plane", "gicp", "vgicp")
ROBUST_KERNELS = tuple(KERNELS)


@dataclass(frozen=True)
class IcpStage:
    """One stage of the ICP schedule.

    Example:
        >>> coarse = IcpStage(10, 3.0, 3.0, 2.0)  # for low-rate, fast-turning sensors
        >>> (coarse,) + LTR_STAGES == (coarse, LTR_STAGES[0], LTR_STAGES[1])
        True
    """

    max_iterations: int
    """Gauss-Newton iterations at most (the stage ends early on a small update)."""
    pairing_distance_m: float
    """Nearest neighbours farther than this are not paired, metres."""
    planar_distance_m: float
    """Pairs whose point-to-plane residual exceeds this are dropped, metres."""
    robust_scale_m: float = 0.2
    """Scale c of the robust kernel in this stage (Cauchy weight 1/2 at |r| = c), metres. A
    wide kernel first, a tight one last: a tight kernel far from the solution favours the
    pairs that already agree and crawls."""


LTR_STAGES = (IcpStage(4, 1.5, 1.0, 1.0), IcpStage(50, 1.0, 0.3, 0.2))
"""LT&R (VT&R3) schedule: 4 iterations at 1.5 m pairing / 1.0 m planar gate, then up to 50 at
1.0 m / 0.3 m; robust scales 1.0 m then 0.2 m."""


@dataclass(frozen=True)
class RegistrationConfig:
    """Which engine registers, and how (defaults: the paper's point-to-plane ICP).

    Example:
        >>> import numpy as np
        >>> g = np.mgrid[-5:5:0.25, -5:5:0.25].reshape(2, -1).T
        >>> floor, wall = np.c_[g, 0 * g[:, 0]], np.c_[g[:, :1], 0 * g[:, 0] + 5, g[:, 1:] + 5]
        >>> room = np.concatenate([floor, wall, wall[:, [1, 0, 2]]])
        >>> target = make_target(room)
        >>> T = np.eye(4); T[:3, 3] = (0.2, -0.1, 0.05)
        >>> res = register(room - T[:3, 3], target, np.eye(4), RegistrationConfig())
        >>> res.converged, bool(np.allclose(res.T_target_source, T, atol=1e-3))
        (True, True)
    """

    engine: str = "point_to_plane"
    """One of ``ENGINES``: ``"point_to_plane"`` (ours), ``"gicp"`` or ``"vgicp"`` (small_gicp)."""
    stages: tuple[IcpStage, ...] = LTR_STAGES
    """The ICP schedule, run in order (the gicp engines use each stage's pairing distance)."""
    robust_kernel: str = "cauchy"
    """IRLS weight on the point-to-plane residual: ``"cauchy"``, ``"geman_mcclure"``, ``"none"``
    (scale: each stage's ``robust_scale_m``)."""
    min_planarity: float = 0.5
    """Target points less planar than this (0..1, ``1 - l1 / l2``) are never paired."""
    planarity_weight: bool = True
    """Multiply each pair's weight by its target point's planarity."""
    max_source_points: int = 2000
    """The point-to-plane engine registers a seeded random subset of at most this many source
    points (speed; the small_gicp engines use all, their source covariances need them)."""
    translation_tol_m: float = 1e-3
    """A stage ends when an update moves less than this, metres ..."""
    rotation_tol_rad: float = 1e-3
    """... and turns less than this, radians."""
    min_matched: int = 30
    """Fewer final inlier pairs than this and the result is not converged."""
    gicp_neighbors: int = 10
    """k of the source / target covariance estimation for the gicp engines."""
    vgicp_voxel_size_m: float = 0.75
    """Voxel of the Gaussian voxel map of the ``"vgicp"`` engine, metres (on the real HDL-32E
    pair 0.5 diverged from 0.3 m-off priors and 1.0 settled 2 cm off)."""
    num_threads: int = 2
    """Threads for the KdTree searches and small_gicp."""
    seed: int = 0
    """Seed of the source subset."""
    distance_scale_m: float | None = None
    """Weigh each pair by a Gaussian of its source point's horizontal range from the source
    origin with this scale, metres (None: no range weighting). Near a robot a distorted map
    is best approximated by one similarity, so localization against a reconstruction trusts
    the near features more."""
    strain_tol: float = 1e-4
    """With a strain prior, a stage also needs the strain update below this to end (not the
    curvature terms' when they are estimated: they settle with the pose and the strain, and
    a test on them, at |dK| x 5 m, left 6 % of parking's registrations unconverged)."""
    reuse_pairs_m: float = 0.03
    """An iteration keeps the previous one's nearest neighbours (and recomputes their
    distances) while no source point has moved more than this since they were searched,
    metres (0: search every iteration). Late Gauss-Newton steps move millimetres against
    map points 0.1-0.3 m apart, so they rarely change a neighbour; the point-to-plane
    engine only. 3 cm against 1 cm (twin, parking, OS1-128, alternating three times): the
    estimator's median 14.0-15.5 -> 13.0-14.9 ms per scan over 30 m, xy error 0.86 cm both;
    whole-route closed loop on the realistic map 10.6 / 22.8 -> 10.4 / 22.5 cm true lateral
    RMSE / max."""

    def __post_init__(self) -> None:
        if self.engine not in ENGINES:
            hint = (
                "; small_gicp's PLANE_ICP is biased (element-wise normal weighting), use "
                "'point_to_plane'"
                if self.engine.lower() in ("plane_icp", "small_gicp_plane_icp")
                else ""
            )
            raise ConfigError(f"engine must be one of {ENGINES}, got {self.engine!r}{hint}")
        if self.robust_kernel not in ROBUST_KERNELS:
            raise ConfigError(f"robust_kernel must be one of {ROBUST_KERNELS}")
        if not self.stages or any(
            s.max_iterations < 1
            or s.pairing_distance_m <= 0
            or s.planar_distance_m <= 0
            or s.robust_scale_m <= 0
            for s in self.stages
        ):
            raise ConfigError("stages must be non-empty, with iterations >= 1 and scales > 0")
        if self.max_source_points < 6 or self.num_threads < 1:
            raise ConfigError("max_source_points must be >= 6 and num_threads >= 1")
        if not self.reuse_pairs_m >= 0:
            raise ConfigError(f"reuse_pairs_m must be >= 0, got {self.reuse_pairs_m}")
        if self.distance_scale_m is not None and not self.distance_scale_m > 0:
            raise ConfigError(f"distance_scale_m must be > 0 or None, got {self.distance_scale_m}")


@dataclass(frozen=True)
class RegistrationPrior:
    """What is known before a registration, weighed against the scan (maximum a posteriori).

    The scan's point-to-plane information is scaled to 1 / m^2 by the residual variance and
    by the number of independent constraints it is worth, then added to these priors.

    Attributes:
        pose_information: (6, 6) inverse covariance of the initial guess (translation,
            rotation) in the source frame, 1 / m^2, 1 / rad^2 (e.g. the odometry's
            prediction since the last localization), or None: no pose prior.
        strain: a prior on the target map's strain about the source origin
            (:class:`~virtr.localize.deformation.StrainPrior`): the strain is then estimated
            with the pose; None: rigid registration.
        residual_sigma_m: floor of the residual standard deviation, metres (the map's
            surface noise).
        effective_points: independent constraints a scan is worth: neighbouring points see
            the same map error, so 1000 registered points are not 1000 measurements.
    """

    pose_information: np.ndarray | None = None
    strain: StrainPrior | None = None
    residual_sigma_m: float = 0.05
    effective_points: float = 100.0

    def __post_init__(self) -> None:
        if not (self.residual_sigma_m > 0 and self.effective_points > 0):
            raise ConfigError("RegistrationPrior needs residual_sigma_m > 0, effective_points > 0")
        if self.pose_information is not None and np.shape(self.pose_information) != (6, 6):
            raise InputError("RegistrationPrior.pose_information must be (6, 6)")


@dataclass(frozen=True)
class RegistrationResult:
    """Outcome of :func:`register`.

    Attributes:
        T_target_source: (4, 4) estimated pose of the source frame in the target frame.
        converged: the last stage ended on a small update with at least ``min_matched`` pairs.
        iterations: Gauss-Newton iterations over all stages (small_gicp's count for its engines).
        num_matched: inlier pairs (both gates of the last stage) at the last linearisation.
        matched_ratio: fraction of (registered) source points with a target neighbour within
            the last stage's pairing distance.
        inlier_ratio: fraction of (registered) source points that are inliers
            (``num_matched / num_source``).
        rmse_m: root mean square point-to-plane residual of the inliers, metres.
        hessian: (6, 6) point-to-plane Gauss-Newton information sum_i w_i J_i^T J_i / num_matched
            (/ the sum of range weights when range-weighted) at the final pose, in the source
            frame, order (translation, rotation); the same definition for every engine so
            health checks can compare them.
        hessian_eigenvalues: (6,) its eigenvalues, ascending (small = a degenerate direction,
            e.g. along a corridor or in the plane of flat ground).
        engine: the engine that ran.
        num_source: source points registered (after the subset).
        strain: (5,) map strain (:data:`~virtr.localize.deformation.STRAIN_NAMES`) in the
            target frame estimated with the pose
            (:mod:`virtr.localize.deformation`), followed, when the prior has them, by the
            six curvature terms (:data:`~virtr.localize.deformation.BEND_NAMES`, 1 / m);
            None when registered rigidly.
        covariance: (6, 6) or, with a strain prior, (11, 11) (with curvature (17, 17))
            posterior covariance of (translation, rotation[, strain[, curvature]]) in the
            source frame (m^2, rad^2, 1, 1 / m^2): the scaled information plus the priors,
            inverted; None when registered without a prior.
        covariance_robust: (6, 6) cluster-robust ("sandwich") covariance of the pose from the
            scan alone, m^2 / rad^2: ``H^-1 (sum_c g_c g_c^T) H^-1`` over 5 m cells of the
            source, so residuals that agree within a cell (a map that is locally shifted or
            bent, not noisy) count as one error, not as many independent ones; with a strain
            prior the strain is marginalised. None when registered without a prior.
    """

    T_target_source: np.ndarray
    converged: bool
    iterations: int
    num_matched: int
    matched_ratio: float
    inlier_ratio: float
    rmse_m: float
    hessian: np.ndarray = field(repr=False)
    hessian_eigenvalues: np.ndarray
    engine: str = "point_to_plane"
    num_source: int = 0
    strain: np.ndarray | None = None
    covariance: np.ndarray | None = field(default=None, repr=False)
    covariance_robust: np.ndarray | None = field(default=None, repr=False)


@dataclass
class _Linearization:
    H: np.ndarray
    g: np.ndarray
    num_matched: int
    num_paired: int
    rmse_m: float
    weight_sum: float
    """Sum of the pairs' range weights (= num_matched without range weighting)."""
    score_outer: np.ndarray | None = None
    """(P, P) sum over spatial clusters c of g_c g_c^T, g_c = sum_{i in c} w_i J_i r_i (only
    when asked for: the meat of the cluster-robust covariance)."""


PARALLEL_QUERY_MIN = 20000
"""Nearest-neighbour searches of fewer points than this run on one thread: waking a second
one costs more than it saves (2000 queries in a 60 k-point tree on this 2-core machine: 0.9 ms
on one thread, 2.8-5.2 ms on two while the other core is busy, as it is in the twin)."""


class _Pairing:
    """Nearest target neighbours of the source points, searched again only when a point moved.

    :meth:`nearest` returns the neighbours of the last search while every query point lies
    within ``reuse_m`` of where it was searched (their squared distances recomputed at the
    new positions), else searches the KdTree.
    """

    def __init__(self, target: RegistrationTarget, reuse_m: float, num_threads: int) -> None:
        self._target = target
        self._reuse2 = float(reuse_m) ** 2
        self._threads = num_threads
        self._q: np.ndarray | None = None
        self._idx = np.empty(0, dtype=np.int64)
        self.searches = 0
        """KdTree searches made (for profiling)."""

    def nearest(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N,) int64 neighbour index and (N,) squared distance, m^2, of (N, 3) points."""
        if (
            self._q is not None
            and self._reuse2 > 0
            and len(q) == len(self._q)
            and float(np.max(np.sum((q - self._q) ** 2, axis=1))) <= self._reuse2
        ):
            d = q - self._target.points_m[self._idx]
            return self._idx, np.einsum("ij,ij->i", d, d)
        threads = self._threads if len(q) >= PARALLEL_QUERY_MIN else 1
        idx, d2 = self._target.tree.batch_knn_search(q, 1, num_threads=threads)
        self.searches += 1
        self._q = q
        self._idx = np.asarray(idx).reshape(-1).view(np.int64)
        return self._idx, np.asarray(d2, dtype=np.float64).reshape(-1)


def _linearize(
    src: np.ndarray,
    target: RegistrationTarget,
    T: np.ndarray,
    stage: IcpStage,
    cfg,
    strain: np.ndarray | None = None,
    cluster_m: float | None = None,
    pairing: _Pairing | None = None,
) -> _Linearization:
    """Pairs, gates and the weighted normal equations at pose T (right perturbation).

    Residual r = n . (q - t_q) of source point p paired with target point t_q (normal n), with
    q = t + (I + E) R p + C(R p) (E the strain about the robot, zero when registering rigidly;
    C the bend, :func:`~virtr.localize.deformation.bend_offsets`, with curvature terms). With
    ``T <- T exp(delta)``, d r / d rho = R^T n, d r / d phi = p x (R^T (n + G^T n)) (G = E plus
    the bend's gradient at the point) and, for the strain components (exx, eyy, exy, ezx,
    ezy), n_x p'_x, n_y p'_y, n_x p'_y + n_y p'_x, n_z p'_x and n_z p'_y with p' = R p, then
    the curvature terms' n_x c(p'), n_y c(p') (:mod:`virtr.localize.icp_kernel` sums them).
    Returns the (6, 6), (11, 11) or (17, 17) information and gradient; with ``cluster_m`` also
    the residual scores summed per horizontal cell of that size in the source frame (for the
    cluster-robust covariance).
    """
    q = transform_points(T, src)
    E = np.zeros((3, 3)) if strain is None else strain_matrix(strain[:NUM_STRAIN])
    K = np.zeros((2, 3)) if strain is None or len(strain) == NUM_STRAIN else bend_matrix(strain)
    if strain is not None:
        rel = q - T[:3, 3]
        q += rel @ E.T
        q[:, :2] += bend_offsets(K, rel)
    pairing = pairing or _Pairing(target, 0.0, cfg.num_threads)
    idx, d2 = pairing.nearest(q)
    cells, num_cells = np.zeros(len(src), dtype=np.int64), 0
    if cluster_m is not None and len(src):
        c = np.floor(src[:, :2] / cluster_m).astype(np.int64)
        _, cells = np.unique((c[:, 0] << 32) + c[:, 1], return_inverse=True)  # cell ids
        cells = cells.reshape(-1).astype(np.int64)
        num_cells = int(cells.max()) + 1
    M, G, n_in, n_paired, sum_r2, weight_sum = normal_equations(
        np.require(src, np.float64, ["C", "W"]),  # one set of argument types: one compile
        np.require(T[:3, :3], np.float64, ["C", "W"]),
        np.require(T[:3, 3], np.float64, ["C", "W"]),
        E,
        strain is not None,
        K,
        strain is not None and len(strain) > NUM_STRAIN,
        np.require(idx, np.int64, ["C", "W"]),
        np.require(d2, np.float64, ["C", "W"]),
        target.packed,
        float(stage.pairing_distance_m) ** 2,
        float(stage.planar_distance_m),
        float(cfg.min_planarity),
        KERNELS[cfg.robust_kernel],
        float(stage.robust_scale_m),
        bool(cfg.planarity_weight),
        -1.0 if cfg.distance_scale_m is None else float(cfg.distance_scale_m),
        cells,
        num_cells,
    )
    npar = M.shape[0] - 1
    rmse = float(np.sqrt(sum_r2 / n_in)) if n_in else float("inf")
    meat = G.T @ G if cluster_m is not None and n_in else None
    return _Linearization(
        M[:npar, :npar], M[:npar, npar], n_in, n_paired, rmse, float(weight_sum), meat
    )


def _solve(H: np.ndarray, g: np.ndarray) -> np.ndarray:
    """``-H^+ g`` with directions of (relatively) zero information left untouched."""
    lam, V = np.linalg.eigh(H)
    keep = lam > max(lam[-1], 0.0) * 1e-9
    if not np.any(keep):
        return np.zeros(len(g))
    Vk = V[:, keep]
    return -(Vk @ ((Vk.T @ g) / lam[keep]))


def _data_scale(lin: _Linearization, prior: RegistrationPrior) -> float:
    """Raw information x this = information in 1 / m^2 (residual variance, correlation)."""
    sigma = max(lin.rmse_m, prior.residual_sigma_m)
    return 1.0 / (sigma * sigma) * prior.effective_points / max(lin.weight_sum, 1e-9)


def _with_prior(lin: _Linearization, prior: RegistrationPrior, xi: np.ndarray, e):
    """Scaled information and gradient of the data plus the priors.

    ``xi`` (6,) is the pose's offset from the initial guess (log, source frame), ``e`` the
    current strain (or None when rigid).
    """
    k = _data_scale(lin, prior)
    H, g = lin.H * k, lin.g * k
    if prior.pose_information is not None:
        H[:6, :6] += prior.pose_information
        g[:6] += prior.pose_information @ xi
    if prior.strain is not None:
        H[6:, 6:] += prior.strain.information
        g[6:] += prior.strain.information @ (e - prior.strain.mean)
    return H, g


def _point_to_plane(src, target, T, cfg, pairing: _Pairing, prior: RegistrationPrior | None = None):
    iterations = 0
    small = False
    lin = None
    T0_inv = np.linalg.inv(T)
    sp = None if prior is None else prior.strain
    e = None if sp is None else np.array(sp.mean, dtype=np.float64)
    for stage in cfg.stages:
        small = False
        for _ in range(stage.max_iterations):
            lin = _linearize(src, target, T, stage, cfg, e, pairing=pairing)
            iterations += 1
            if lin.num_matched < 6:
                return T, False, iterations, lin, e
            if prior is None:
                delta = _solve(lin.H, lin.g)
            else:
                delta = _solve(*_with_prior(lin, prior, log(T0_inv @ T), e))
                if e is not None:
                    e = e + delta[6:]
            T = T @ exp(delta[:6])
            if (
                np.linalg.norm(delta[:3]) < cfg.translation_tol_m
                and np.linalg.norm(delta[3:6]) < cfg.rotation_tol_rad
                and (e is None or np.linalg.norm(delta[6 : 6 + NUM_STRAIN]) < cfg.strain_tol)
            ):
                small = True
                break
    return T, small, iterations, lin, e


ROBUST_CLUSTER_M = 5.0
"""Cell size of the clusters of the cluster-robust covariance, metres."""


def _cluster_robust(
    src, target, T, cfg, prior: RegistrationPrior, strain, pairing: _Pairing
) -> np.ndarray:
    """(6, 6) cluster-robust covariance of the pose at the solution (see RegistrationResult)."""
    lin = _linearize(src, target, T, cfg.stages[-1], cfg, strain, ROBUST_CLUSTER_M, pairing=pairing)
    H = lin.H.copy()
    if prior.strain is not None:  # the strain's prior keeps it from trading freely with the pose
        H[6:, 6:] += prior.strain.information / _data_scale(lin, prior)
    Hi = np.linalg.pinv(H)
    return (Hi @ lin.score_outer @ Hi)[:6, :6]


def _small_gicp(src, target, T, cfg) -> tuple[np.ndarray, bool, int]:
    import small_gicp

    source = small_gicp.PointCloud(src)
    small_gicp.estimate_covariances(source, None, cfg.gicp_neighbors, cfg.num_threads)
    iterations, converged = 0, False
    for stage in cfg.stages:
        common = dict(
            max_correspondence_distance=stage.pairing_distance_m,
            num_threads=cfg.num_threads,
            max_iterations=stage.max_iterations,
            rotation_epsilon=cfg.rotation_tol_rad,
            translation_epsilon=cfg.translation_tol_m,
        )
        if cfg.engine == "gicp":
            tgt = target.small_gicp_cloud(cfg.gicp_neighbors)
            res = small_gicp.align(
                tgt,
                source,
                target.tree,
                init_T_target_source=T,
                registration_type="GICP",
                **common,
            )
        else:
            vmap = target.gaussian_voxel_map(cfg.vgicp_voxel_size_m, cfg.gicp_neighbors)
            res = small_gicp.align(vmap, source, init_T_target_source=T, **common)
        T = np.asarray(res.T_target_source, dtype=np.float64)
        iterations += int(res.iterations)
        converged = bool(res.converged)
    return T, converged, iterations


def register(
    source: Cloud | np.ndarray,
    target: RegistrationTarget,
    T_target_source_init: np.ndarray,
    config: RegistrationConfig | None = None,
    prior: RegistrationPrior | None = None,
) -> RegistrationResult:
    """Estimate the pose of a source cloud in a target map.

    Args:
        source: a :class:`~virtr.localize.preprocess.Cloud` or (N, 3) points in the source
            frame, metres (normals of the source are not needed).
        target: the map, from :func:`make_target`.
        T_target_source_init: (4, 4) initial guess (the prior).
        config: engine and schedule (:class:`RegistrationConfig`).
        prior: what is known of the pose and the map's strain before the scan
            (:class:`RegistrationPrior`; point-to-plane engine only): the result is then the
            maximum a posteriori pose (and strain) with its covariance.

    Returns:
        A :class:`RegistrationResult`; check ``converged`` and ``matched_ratio`` before use.

    Raises:
        InputError: an empty or non-finite source, a non-rigid initial pose.
    """
    cfg = config or RegistrationConfig()
    pts = source.points_m if isinstance(source, Cloud) else source
    src = as_points(pts, "source points")
    if len(src) == 0 or not np.all(np.isfinite(src)):
        raise InputError("the source cloud is empty or has NaN/inf points; preprocess it first")
    T0 = validate_pose(T_target_source_init, "T_target_source_init").copy()
    if prior is not None and cfg.engine != "point_to_plane":
        raise ConfigError(
            f"priors (map strain, odometry) are used by the point_to_plane engine only, not "
            f"{cfg.engine!r}; use --engine point_to_plane or register without a prior"
        )
    if cfg.engine == "point_to_plane" and len(src) > cfg.max_source_points:
        pick = np.random.default_rng(cfg.seed).choice(len(src), cfg.max_source_points, False)
        src = src[np.sort(pick)]
    strain = cov = None
    pairing = _Pairing(target, cfg.reuse_pairs_m, cfg.num_threads)
    if cfg.engine == "point_to_plane":
        T, small, iterations, lin, strain = _point_to_plane(src, target, T0, cfg, pairing, prior)
    else:
        T, small, iterations = _small_gicp(src, target, T0, cfg)
        lin = None
    if lin is None or cfg.engine != "point_to_plane":
        lin = _linearize(src, target, T, cfg.stages[-1], cfg)
    cov_robust = None
    if prior is not None and lin.num_matched >= 6:
        cov = np.linalg.pinv(_with_prior(lin, prior, log(np.linalg.inv(T0) @ T), strain)[0])
        cov_robust = _cluster_robust(src, target, T, cfg, prior, strain, pairing)
    H = lin.H[:6, :6] / max(lin.weight_sum, 1e-9) if lin.num_matched else lin.H[:6, :6]
    return RegistrationResult(
        T_target_source=T,
        converged=bool(small and lin.num_matched >= cfg.min_matched),
        iterations=iterations,
        num_matched=lin.num_matched,
        matched_ratio=lin.num_paired / len(src),
        inlier_ratio=lin.num_matched / len(src),
        rmse_m=lin.rmse_m,
        hessian=H,
        hessian_eigenvalues=np.linalg.eigvalsh(H),
        engine=cfg.engine,
        num_source=len(src),
        strain=strain,
        covariance=cov,
        covariance_robust=cov_robust,
    )
