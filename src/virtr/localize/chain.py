"""The localization chain: where the robot is relative to the teach path, scan by scan.

The robot's pose is kept relative to a *trunk* vertex of the teach path, ``T_trunk_base``.
Per scan the recipe is:

1. predict: compose the odometry increment since the last scan, ``T_trunk_base @ dT_odom``;
2. trunk search: among the teach vertices 10 behind to 5 ahead of the trunk, take the one
   nearest the predicted pose (re-expressing the prior in its frame);
3. localize: register the scan's preprocessed cloud (base_link) to the submap of the trunk's
   submap vertex, starting from the prior; by default (deformation-aware) the map's local
   strain is estimated with the pose (:mod:`~virtr.localize.deformation`) and the scan is
   weighed against the prior's covariance (maximum a posteriori), near features more;
4. accept or not: matched ratio, conditioning and the change from the prior
   (:class:`~virtr.localize.health.HealthMonitor`); an accepted registration becomes the
   estimate (a degenerate one weighed against the prior corrects what it observes but does
   not end dead reckoning), otherwise the prior stands (dead reckoning) until the limits make
   the robot lost. The estimate carries its covariance and a lateral uncertainty.

Only the teach map (vertices, submaps) and the live scans come in: no truth.

Example:
    >>> import numpy as np
    >>> from virtr.core.types import Submap, Vertex
    >>> g = np.mgrid[-10:10:0.5, -10:10:0.5].reshape(2, -1).T
    >>> pts = np.column_stack([g, np.zeros(len(g))])  # flat ground only: degenerate
    >>> walls = np.concatenate([[[x, 8.0, z], [8.0, x, z]] for x in np.arange(-8, 8, 0.25)
    ...                         for z in np.arange(0.0, 3.0, 0.25)])
    >>> pts = np.concatenate([pts, walls, walls * [-1, -1, 1]]).astype(np.float32)
    >>> verts = TeachVertices.straight(np.eye(4)[None], submap_index=np.zeros(1, int))
    >>> sub = Submap(0, np.eye(4), pts, np.zeros_like(pts), 0.5)
    >>> chain = LocalizationChain(verts, lambda vid: sub)
    >>> chain.initialize(0, np.eye(4))
    >>> from virtr.localize.preprocess import Cloud
    >>> est = chain.update(0, np.eye(4), Cloud.from_points(pts[::3].astype(float)))
    >>> est.state, bool(np.abs(est.T_map_base[:3, 3]).max() < 1e-3)
    ('localized', True)
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from virtr.core import se3
from virtr.core.errors import ConfigError, InputError
from virtr.core.types import Submap, Vertex
from virtr.localize.deformation import (
    NUM_STRAIN,
    DeformationConfig,
    StrainFilter,
    bend_inflation,
    heading_offset_rad,
    strain_step,
    turn_heading,
    with_bend_prior,
)
from virtr.localize.health import DEAD_RECKONING, LOST, HealthConfig, HealthMonitor
from virtr.localize.registration import (
    RegistrationConfig,
    RegistrationPrior,
    RegistrationResult,
    register,
)
from virtr.localize.voxel_map import TargetBuild

SubmapSource = Callable[[int], Submap]
"""Returns the submap stored at a submap vertex id (points and normals in its frame)."""


@dataclass(frozen=True)
class TeachVertices:
    """The teach path as the localizer sees it (from a route's pose graph).

    Attributes:
        ids: (N,) int64 vertex ids in path order.
        T_map_vertex: (N, 4, 4) vertex poses in the teach map's frame.
        submap_ids: (N,) int64 id of each vertex's submap vertex.
        T_submap_vertex: (N, 4, 4) pose of each vertex in its submap vertex's frame.
        arc_length_m: (N,) distance along the teach path, metres.
    """

    ids: np.ndarray
    T_map_vertex: np.ndarray
    submap_ids: np.ndarray
    T_submap_vertex: np.ndarray
    arc_length_m: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.ids)
        if n < 1 or np.shape(self.T_map_vertex) != (n, 4, 4):
            raise InputError(f"TeachVertices needs N >= 1 ids and (N, 4, 4) poses, got {n}")
        if len(self.submap_ids) != n or np.shape(self.T_submap_vertex) != (n, 4, 4):
            raise InputError("TeachVertices: one submap id and link pose per vertex")

    @classmethod
    def from_vertices(cls, vertices: list[Vertex]) -> TeachVertices:
        """From a route's teach vertices (``GraphStore.vertices("teach")``), in path order."""
        if not vertices or any(v.submap_vertex_id is None for v in vertices):
            raise InputError("TeachVertices need teach vertices that all link to a submap")
        return cls(
            np.array([v.id for v in vertices], dtype=np.int64),
            np.stack([v.T_map_vertex for v in vertices]),
            np.array([v.submap_vertex_id for v in vertices], dtype=np.int64),
            np.stack([v.T_submapvertex_vertex for v in vertices]),
            np.array([v.arc_length_m or 0.0 for v in vertices]),
        )

    @classmethod
    def straight(cls, T_map_vertex: np.ndarray, submap_index: np.ndarray) -> TeachVertices:
        """Vertices 0..N-1 whose submap vertex is ``T_map_vertex[submap_index[k]]``."""
        T = np.asarray(T_map_vertex, dtype=np.float64)
        si = np.asarray(submap_index, dtype=np.int64)
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(T[:, :3, 3], axis=0), axis=1))])
        return cls(np.arange(len(T)), T, si, se3.relative(T[si], T), s)


@dataclass(frozen=True)
class ChainConfig:
    """The localization chain's options (defaults: the published LT&R values)."""

    search_ahead: int = 5
    """Trunk search looks this many vertices ahead of the current trunk."""
    search_back: int = 10
    """... and this many behind it."""
    registration: RegistrationConfig = field(
        default_factory=lambda: RegistrationConfig(
            max_source_points=1000, translation_tol_m=3e-3, rotation_tol_rad=3e-3
        )
    )
    """Registration of the live scan to the trunk's submap. From the odometry prior 1000 scan
    points pin the pose as well as 2000 at half the cost; it has converged once an update is
    below 3 mm / 3 mrad (against a reconstruction's sparse, noisy submap the last millimetres
    wander and a tighter test refuses good localizations). No range weighting
    (``distance_scale_m``) of its own: a metric map gains nothing from it (twin, parking,
    default map error, 120 m: 1.5 cm unweighted, 2.1 cm with 12 m); with the strain
    estimated, :attr:`DeformationConfig.range_scale_m` sets it (None here: that one
    applies)."""
    health: HealthConfig = field(default_factory=HealthConfig)
    """Acceptance thresholds and dead-reckoning limits."""
    deformation: DeformationConfig | None = field(default_factory=DeformationConfig)
    """Estimate the map's planar strain about the robot with each localization
    (:mod:`virtr.localize.deformation`), so the pose is the robot's in the map's own, possibly
    stretched, geometry; None: rigid registration (the paper's)."""
    fuse_odometry: bool = True
    """Weigh each localization against the odometry's prediction since the last one (its
    covariance grown by ``odometry_sigma_per_sqrt_m``), maximum a posteriori, instead of
    replacing the prediction: the metric odometry smooths what one scan against a noisy,
    distorted map gets wrong."""
    odometry_sigma_per_sqrt_m: tuple[float, float] = (0.01, 0.002)
    """Standard deviation the odometry adds per square root of metre driven: translation (m)
    and rotation (rad), per axis (the twin's LiDAR odometry drifts ~0.4 cm per metre)."""
    residual_sigma_m: float = 0.05
    """Floor of the scan-to-submap residual standard deviation that weighs a scan against
    the priors, metres (a reconstruction's surface noise)."""
    effective_points: float = 100.0
    """Independent constraints one localization is worth (scan points near each other see
    the same map error)."""
    map_error_sigma_m: float = 0.05
    """Standard deviation of the map's local position error relative to the world that no
    scan can see (a map that is shifted or bent consistently around the robot looks right
    to the LiDAR), metres; added to the lateral uncertainty. Set it from what is known of the
    reconstruction (its checkpoints, its error model): ~5 cm for a good photogrammetric map,
    10-15 cm for a typical one."""
    target_cache: int = 4
    """Submap registration targets (KD-trees) kept in memory."""
    prefetch_ahead: int = 15
    """:meth:`LocalizationChain.prefetch` prepares the submaps of the vertices up to this many
    ahead of the trunk (about 4.5 m at 0.3 m spacing)."""

    def __post_init__(self) -> None:
        if self.target_cache < 2 or self.prefetch_ahead < 0:
            raise ConfigError("target_cache must be >= 2 and prefetch_ahead >= 0")
        if not (math.isfinite(self.map_error_sigma_m) and self.map_error_sigma_m >= 0):
            raise ConfigError(
                f"map_error_sigma_m must be a finite number >= 0, got {self.map_error_sigma_m}"
            )
        if not (self.residual_sigma_m > 0 and self.effective_points > 0) or any(
            not (math.isfinite(v) and v >= 0) for v in self.odometry_sigma_per_sqrt_m
        ):
            raise ConfigError(
                "residual_sigma_m and effective_points must be > 0 and "
                "odometry_sigma_per_sqrt_m finite and >= 0"
            )


def rigid_chain(config: ChainConfig | None = None) -> ChainConfig:
    """The paper's localization: rigid registration over the whole crop, each accepted
    localization replacing the odometry's prediction (no strain, no fusion, no range
    weighting); the rest of ``config`` (default :class:`ChainConfig`) is kept."""
    c = config or ChainConfig()
    return replace(
        c,
        deformation=None,
        fuse_odometry=False,
        registration=replace(c.registration, distance_scale_m=None),
    )


def registration_for(config: ChainConfig) -> RegistrationConfig:
    """The registration a chain runs: ``config.registration``, range-weighted with the
    deformation's :attr:`~DeformationConfig.range_scale_m` when the strain is estimated and the
    registration sets no ``distance_scale_m`` of its own."""
    reg, d = config.registration, config.deformation
    if d is None or d.range_scale_m is None or reg.distance_scale_m is not None:
        return reg
    return replace(reg, distance_scale_m=d.range_scale_m)


@dataclass(frozen=True)
class ChainEstimate:
    """The chain's estimate after one scan (teach-map frame; nothing here is truth).

    Attributes:
        stamp_ns: scan time, ns.
        trunk_index: index of the trunk vertex in :class:`TeachVertices` order.
        trunk_id: its vertex id.
        T_trunk_base: (4, 4) robot pose in the trunk vertex's frame.
        T_map_base: (4, 4) robot pose in the teach map's frame.
        state: ``localized`` | ``dead_reckoning`` | ``lost``.
        accepted: this scan's localization was accepted.
        reason: why it was not (empty when accepted).
        matched_ratio: share of scan points matched to the submap (nan: not registered).
        min_eigenvalue: smallest Hessian eigenvalue per matched point (nan: not registered).
        since_localized_s: time since the last accepted localization, s.
        localize_s: computer time of the localization step, s.
        strain_map: (5,) the map's estimated strain in the teach map's frame
            (:data:`~virtr.localize.deformation.STRAIN_NAMES`; zeros when not estimated).
        cov_base: (6, 6) covariance of the estimate (translation, rotation) in base_link,
            m^2 / rad^2: the odometry-fused covariance of the last localization carried over
            the odometry since, plus the map-error (cluster-robust) covariance of that
            localization (nan before the first localization).
        sigma_lateral_m: standard deviation of the estimate sideways (base_link y), metres:
            the robot's own bound on its lateral error (nan before the first localization).
    """

    stamp_ns: int
    trunk_index: int
    trunk_id: int
    T_trunk_base: np.ndarray
    T_map_base: np.ndarray
    state: str
    accepted: bool
    reason: str
    matched_ratio: float
    min_eigenvalue: float
    since_localized_s: float
    localize_s: float
    strain_map: np.ndarray = field(default_factory=lambda: np.zeros(NUM_STRAIN))
    cov_base: np.ndarray = field(default_factory=lambda: np.full((6, 6), np.nan), repr=False)
    sigma_lateral_m: float = math.nan


class LocalizationChain:
    """Keeps ``T_trunk_base`` along the teach path (module recipe).

    Args:
        vertices: the teach vertices.
        submaps: returns the submap of a submap vertex id.
        config: search window, registration and health options.
    """

    def __init__(
        self, vertices: TeachVertices, submaps: SubmapSource, config: ChainConfig | None = None
    ) -> None:
        self.vertices = vertices
        self._submaps = submaps
        self.config = config or ChainConfig()
        self.health = HealthMonitor(self.config.health)
        self._targets: OrderedDict[int, object] = OrderedDict()
        self._building: tuple[int, TargetBuild] | None = None
        self._xyz = np.ascontiguousarray(vertices.T_map_vertex[:, :3, 3])
        self._trunk = -1
        self._T_trunk_base = np.eye(4)
        self._T_odom_prev: np.ndarray | None = None
        self._odom_dist_m = 0.0
        self._strain_dist_m = 0.0
        self._cov_base: np.ndarray | None = None  # pose covariance since the last localization
        self._cov_map_error = np.zeros((6, 6))  # cluster-robust term of the last localization
        self._heading_offset = 0.0  # rad: registered heading -> heading to steer by (strain)
        self._localized = False
        d = self.config.deformation
        self.strain = None if d is None else StrainFilter(d)
        """The map's strain along the route (None: not estimated)."""
        self.registration = registration_for(self.config)
        """The registration each scan runs (:func:`registration_for`)."""

    def initialize(self, trunk_index: int, T_trunk_base: np.ndarray) -> None:
        """Start at a vertex with a pose hint (e.g. identity: the robot is at the route start)."""
        if not 0 <= trunk_index < len(self.vertices.ids):
            raise InputError(f"trunk_index {trunk_index} outside 0..{len(self.vertices.ids) - 1}")
        self._trunk = int(trunk_index)
        self._T_trunk_base = se3.validate_pose(T_trunk_base, "T_trunk_base").copy()
        self._T_odom_prev = None
        self._cov_base = None
        self._cov_map_error = np.zeros((6, 6))
        self._heading_offset = 0.0
        self._localized = False

    @property
    def T_map_base(self) -> np.ndarray:
        """(4, 4) current estimate in the teach map frame (heading as steered by)."""
        return self.vertices.T_map_vertex[self._trunk] @ self._steered()

    def _steered(self) -> np.ndarray:
        """``T_trunk_base`` with the strained map's heading (the state keeps the registered
        one, so the correction never feeds back into the next registration's prior)."""
        return turn_heading(self._T_trunk_base, self._heading_offset)

    def _target(self, submap_id: int) -> object:
        tgt = self._targets.get(submap_id)
        if tgt is None:
            building = self._building
            self._building = None
            if building is not None and building[0] == submap_id:
                build = building[1]  # a prefetch had begun it: finish it
            else:
                build = self._start_build(submap_id)
            tgt = self._keep(submap_id, build.finish())
        else:
            self._targets.move_to_end(submap_id)
        return tgt

    def _start_build(self, submap_id: int) -> TargetBuild:
        sm = self._submaps(int(submap_id))
        normals = sm.normals_vertex if np.any(sm.normals_vertex) else None
        return TargetBuild(np.asarray(sm.points_vertex_m, np.float64), normals)

    def _keep(self, submap_id: int, target: object) -> object:
        self._targets[submap_id] = target
        while len(self._targets) > self.config.target_cache:
            self._targets.popitem(last=False)
        return target

    def prefetch(self) -> bool:
        """One bounded step (~10 ms) of preparing a submap the robot will reach soon.

        Call it while waiting (e.g. for the next scan): localization then finds the target
        ready instead of building it on entry. The estimates do not depend on whether or when
        it is called.

        Returns:
            True when it did some work (more may remain), False when there is nothing to do.
        """
        if self._building is None:
            if self._trunk < 0:
                return False
            c = self.config
            ahead = self.vertices.submap_ids[self._trunk : self._trunk + c.prefetch_ahead + 1]
            # the trunk's and the next submaps, leaving a cache slot for one behind
            wanted = list(dict.fromkeys(int(i) for i in ahead))[: c.target_cache - 1]
            todo = [i for i in wanted if i not in self._targets]
            if not todo:
                return False
            self._building = (todo[0], self._start_build(todo[0]))
            return True
        submap_id, build = self._building
        if build.step():
            self._building = None
            self._keep(submap_id, build.result())
        return True

    def _sigma_lateral(self, cov: np.ndarray) -> float:
        """The lateral standard deviation (m) of a pose covariance (base frame), with the map
        errors no scan shows: the stated ``map_error_sigma_m`` and the bending the strain's
        change along the route reveals, curvature x E[range^2] / 2 over the weighted scan
        (features spread evenly over the ground under a Gaussian range weight of scale L have
        E[range^2] = 2 L^2; 20 m stands for L without range weighting)."""
        if not np.isfinite(cov[1, 1]):
            return math.nan
        bend = 0.0
        if self.strain is not None:
            L = self.registration.distance_scale_m or 20.0
            bend = 0.5 * self.strain.curvature_per_m * 2.0 * L * L
        return float(math.sqrt(max(cov[1, 1], 0.0) + self.config.map_error_sigma_m**2 + bend**2))

    def _predict_covariance(self, step: np.ndarray, dist_m: float) -> None:
        """Carry the pose covariance over an odometry step (base frame, right perturbation)."""
        if self._cov_base is None:
            return
        Ad = se3.adjoint(se3.inverse(step))
        st, sr = self.config.odometry_sigma_per_sqrt_m
        q = np.repeat([st * st, sr * sr], 3) * dist_m
        self._cov_base = Ad @ self._cov_base @ Ad.T + np.diag(q)
        self._cov_map_error = Ad @ self._cov_map_error @ Ad.T

    def _prior(self, T_map_sv: np.ndarray) -> RegistrationPrior | None:
        """The priors of this scan's registration: odometry prediction and map strain."""
        c = self.config
        if c.registration.engine != "point_to_plane":  # small_gicp engines: rigid, unfused
            return None
        strain = None
        if self.strain is not None:
            strain = self.strain.prior_in(T_map_sv, self._odom_dist_m - self._strain_dist_m)
            self._strain_dist_m = self._odom_dist_m
        pose_info = None
        if c.fuse_odometry and self._cov_base is not None and self._localized:
            pose_info = np.linalg.inv(self._cov_base)
        if strain is None and pose_info is None and not c.fuse_odometry:
            return None
        return RegistrationPrior(pose_info, strain, c.residual_sigma_m, c.effective_points)

    def _register(
        self,
        cloud: object,
        submap_id: int,
        T_sv_prior: np.ndarray,
        prior: RegistrationPrior | None,
    ) -> RegistrationResult:
        """Register the scan to a submap; with the curvature terms configured, first with the
        bend, and again with the strain alone when the bend would trade with the sideways
        position (:func:`~virtr.localize.deformation.bend_inflation`)."""
        target = self._target(submap_id)
        d = None if self.strain is None else self.strain.config
        if prior is None or prior.strain is None or d is None or d.curvature_sigma_per_m is None:
            return register(cloud, target, T_sv_prior, self.registration, prior=prior)
        bent = replace(prior, strain=with_bend_prior(prior.strain, d.curvature_sigma_per_m))
        res = register(cloud, target, T_sv_prior, self.registration, prior=bent)
        if res.covariance is not None and bend_inflation(res.covariance) <= (
            d.curvature_max_inflation
        ):
            return res
        return register(cloud, target, T_sv_prior, self.registration, prior=prior)

    def _search_trunk(self, T_map_prior: np.ndarray) -> int:
        c = self.config
        lo = max(0, self._trunk - c.search_back)
        hi = min(len(self._xyz), self._trunk + c.search_ahead + 1)
        d = np.linalg.norm(self._xyz[lo:hi] - T_map_prior[:3, 3], axis=1)
        return lo + int(np.argmin(d))

    def update(self, stamp_ns: int, T_odom_base: np.ndarray, cloud: object | None) -> ChainEstimate:
        """One scan: odometry pose ``T_odom_base`` (4, 4) and its cloud in base_link (or None).

        Pass ``cloud=None`` when the scan was unusable (odometry not ok): the chain then
        dead-reckons on the odometry's prediction.
        """
        if self._trunk < 0:
            raise InputError("LocalizationChain.update before initialize()")
        t0 = time.perf_counter()
        V = self.vertices
        # 1. predict with the odometry increment
        if self._T_odom_prev is not None:
            step = se3.relative(self._T_odom_prev, T_odom_base)
            dist = float(np.linalg.norm(step[:3, 3]))
            self._odom_dist_m += dist
            if self.strain is not None:  # the map's geometry, not the metric one
                E = self.strain.in_frame(V.T_map_vertex[self._trunk])
                step = strain_step(self._T_trunk_base, step, E)
            self._T_trunk_base = self._T_trunk_base @ step
            self._predict_covariance(step, dist)
        self._T_odom_prev = np.array(T_odom_base, dtype=np.float64)
        # 2. trunk search around the prior
        T_map_prior = V.T_map_vertex[self._trunk] @ self._T_trunk_base
        self._trunk = self._search_trunk(T_map_prior)
        T_trunk_prior = se3.relative(V.T_map_vertex[self._trunk], T_map_prior)
        # 3. localize against the trunk's submap
        ratio = eig = math.nan
        reason = "no usable scan (dead reckoning on odometry)"
        accepted = False
        if cloud is not None:
            T_sv_trunk = V.T_submap_vertex[self._trunk]
            T_sv_prior = T_sv_trunk @ T_trunk_prior
            T_map_sv = V.T_map_vertex[self._trunk] @ se3.inverse(T_sv_trunk)
            prior = self._prior(T_map_sv)
            res = self._register(cloud, int(V.submap_ids[self._trunk]), T_sv_prior, prior)
            ratio = float(res.matched_ratio)
            eig = float(res.hessian_eigenvalues[0])
            change = se3.relative(T_sv_prior, res.T_target_source)
            dt_m = float(np.linalg.norm(change[:3, 3]))
            dr_deg = float(np.degrees(se3.rotation_angle(change[:3, :3])))
            checks = (ratio, eig, bool(res.converged), dt_m, dr_deg)
            why = self.health.reason_rejected(*checks, initializing=not self._localized)
            # a degenerate scene weighed against the odometry moved only what it observes
            fused = prior is not None and prior.pose_information is not None
            partial = (
                why is not None
                and fused
                and self.health.reason_rejected(*checks, check_conditioning=False) is None
            )
            # 4. accept (or update the observed directions), or keep the prior
            if why is None or partial:
                T_sv_base = res.T_target_source
                if res.covariance is not None:
                    self._cov_base = res.covariance[:6, :6].copy()
                    self._cov_map_error = res.covariance_robust
                if res.strain is not None and res.covariance is not None:
                    k = 6 + NUM_STRAIN  # the strain; a bend estimated with it is per scan
                    strain = res.strain[:NUM_STRAIN]
                    self.strain.update(T_map_sv, strain, res.covariance[6:k, 6:k])
                    self._heading_offset = heading_offset_rad(T_sv_base, strain)
                T_trunk_prior = se3.inverse(T_sv_trunk) @ T_sv_base
            if why is None:
                accepted, reason, self._localized = True, "", True
            else:
                # a partial update does not end dead reckoning: the robot still relies on
                # its odometry in the unobserved directions
                reason = why + (" (fused in the observed directions)" if partial else "")
        self._T_trunk_base = T_trunk_prior
        h = self.health.update(stamp_ns * 1e-9, self._odom_dist_m, accepted)
        cov = (
            np.full((6, 6), np.nan)
            if self._cov_base is None
            else self._cov_base + self._cov_map_error
        )
        if h.state == LOST and not reason:
            reason = "lost"
        elif h.state == DEAD_RECKONING and accepted:
            reason = ""
        return ChainEstimate(
            stamp_ns=int(stamp_ns),
            trunk_index=self._trunk,
            trunk_id=int(V.ids[self._trunk]),
            T_trunk_base=self._steered(),
            T_map_base=V.T_map_vertex[self._trunk] @ self._steered(),
            state=h.state,
            accepted=accepted,
            reason=reason,
            matched_ratio=ratio,
            min_eigenvalue=eig,
            since_localized_s=h.since_localized_s,
            localize_s=time.perf_counter() - t0,
            strain_map=np.zeros(NUM_STRAIN) if self.strain is None else self.strain.mean_map.copy(),
            cov_base=cov,
            sigma_lateral_m=self._sigma_lateral(cov),
        )
