"""Localizability of a taught route, predicted from its teach map and the reconstruction alone.

Before anyone drives, :func:`predict_localizability` asks at points along the teach path the
question the repeat's localization chain will ask there: does a LiDAR scan taken on the path
register to the submap well enough to be accepted? Per sample (every ``sample_spacing_m`` of
arc length, at the nearest teach vertex) the recipe is:

1. simulate an OS1-128 sweep from the *reconstruction's* mesh (never the truth) with the
   sensor at the robot's mounting height on the taught pose;
2. preprocess it as the repeat's odometry does (crop, body box, voxels) into base_link;
3. register it to the vertex's submap as the localization chain does, twice: from the taught
   pose offset along and across the path and in yaw (seeded signs), and from the opposite
   offset, so the registration has to find its way back in every direction, both ways (a
   corridor's walls pin the lateral and yaw offsets but leave the one along it; noise in the
   submap's normals gives such a direction a small, misleading Hessian eigenvalue, so
   coming back is tested, not only the eigenvalues);
4. read the registration's figures: the smallest Hessian eigenvalue per matched point and the
   matched ratio (the repeat's acceptance tests, :class:`~virtr.localize.health.HealthConfig`;
   the ratio with a margin, as a live scan matches less), whether the registrations converged
   and came back from their offsets, and the expected lateral uncertainty
   ``sigma_lat = sqrt(l^T Cov_tt l)`` with ``Cov = rmse^2 (num_matched H)^-1`` (the Hessian
   per matched point ``H`` in base_link, ``l`` the path's lateral unit vector in base_link);
5. a sample is *weak* when any test fails (the repeat would dead-reckon on odometry there).

Then the route is cut into stretches of ``stretch_length_m`` of arc length; a stretch is weak
when at least ``min_weak_samples`` of its samples are. Only the teach map, the reconstruction
and the robot's sensor mounting come in: no truth.

Frames: map (site ENU), base_link, lidar, submap vertex. Units: metres, radians unless named.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from virtr.core import se3
from virtr.core.errors import ConfigError, InputError
from virtr.core.types import Submap
from virtr.forecast.uncertainty import lateral_directions_base, lateral_sigma_m
from virtr.localize.chain import ChainConfig, TeachVertices
from virtr.localize.health import HealthConfig
from virtr.localize.odometry import OdometryConfig
from virtr.localize.preprocess import PreprocessConfig, preprocess
from virtr.localize.registration import RegistrationConfig, register
from virtr.localize.voxel_map import make_target

GOOD, WEAK = "good", "weak"
"""Quality of a sample or stretch."""

REASONS = (
    "degenerate",
    "near_degenerate",
    "low_match",
    "marginal_match",
    "lateral_sigma",
    "not_converged",
    "no_return",
    "no_scan",
)
"""Why a sample is weak: smallest Hessian eigenvalue under the repeat's threshold; under
``eigenvalue_margin`` times it; matched
ratio at or under it; matched ratio within ``matched_ratio_margin`` above it; expected lateral
sigma over ``max_lateral_sigma_m``; neither registration converged (with
``flag_not_converged``); one converged away from the taught pose (did not come back from its
offset); too few scan points to register."""


@dataclass(frozen=True)
class ForecastConfig:
    """How the forecast samples, simulates, registers and classifies (defaults: the repeat's).

    Example:
        >>> ForecastConfig().health.min_hessian_eigenvalue  # the repeat's acceptance test
        0.005
    """

    stretch_length_m: float = 5.0
    """Arc length of one stretch of the route, metres."""
    sample_spacing_m: float = 1.0
    """A scan is simulated every this much arc length (at the nearest teach vertex), metres."""
    min_weak_samples: int = 1
    """A stretch is weak when at least this many of its samples are."""
    lidar_preset: str = "os1-128"
    """LiDAR model the scans are simulated with (the repeat's, with its noise)."""
    perturb_translation_m: float = 0.25
    """The registration starts this far from the taught pose along base x and along base y
    (seeded signs; 0.35 m in all, an odometry prior's error over a few metres), metres."""
    perturb_yaw_deg: float = 2.0
    """... and turned by this much (seeded sign), degrees."""
    max_return_error_m: float = 0.25
    """A registration that ends farther than this from the taught pose did not come back from
    the offset (the scan does not pin the pose), metres: most of the 0.35 m offset left (in a
    corridor 0.2-1.9 m stay; on the twin's parking lot 99 % of the scans come back to within
    0.14 m)."""
    flag_not_converged: bool = False
    """Also call a sample weak when neither registration converged. Off by default: the
    repeat's localization fuses the odometry's prediction and converges where these unfused
    registrations from 0.35 m do not (on parking 5 of 38 stretches flagged only so were
    driven well); ``converged`` is reported either way."""
    eigenvalue_margin: float = 1.25
    """A sample whose smallest eigenvalue is under this many times the repeat's threshold is
    weak too (``near_degenerate``): the live scans' eigenvalue scatters about the forecast's
    (on the twin's dome at 28-32 m: 0.0043-0.0097 per scan about a forecast 0.0054-0.0074),
    and each one under the threshold is a rejected localization."""
    matched_ratio_margin: float = 0.0
    """A sample whose matched ratio is within this above the repeat's threshold is weak too
    (``marginal_match``). Near the threshold the repeat fails to converge more often (7-9 % of
    its scans at ratios 0.50-0.55, 0-1.5 % above 0.7), but sporadically: on parking a margin
    of 0.1 flagged three more stretches that the repeat drove well, so the default is none."""
    max_lateral_sigma_m: float = 0.05
    """Expected lateral 1-sigma above which a sample is weak, metres."""
    min_residual_m: float = 0.02
    """Floor of the residual RMS used for the covariance (the LiDAR's range noise), metres."""
    health: HealthConfig = field(default_factory=HealthConfig)
    """The repeat's acceptance thresholds (matched ratio, smallest Hessian eigenvalue)."""
    registration: RegistrationConfig = field(default_factory=lambda: ChainConfig().registration)
    """Registration of the simulated scan to the submap (the localization chain's)."""
    preprocess: PreprocessConfig = field(default_factory=lambda: OdometryConfig().preprocess)
    """Preprocessing of the simulated sweep (the repeat odometry's; its cloud is what the
    chain registers)."""
    seed: int = 0
    """Seed of the LiDAR noise and the start offsets."""

    def __post_init__(self) -> None:
        if not (self.stretch_length_m > 0 and self.sample_spacing_m > 0):
            raise ConfigError("stretch_length_m and sample_spacing_m must be > 0")
        if self.sample_spacing_m > self.stretch_length_m:
            raise ConfigError("sample_spacing_m must not exceed stretch_length_m")
        if not self.eigenvalue_margin >= 1.0:
            raise ConfigError("eigenvalue_margin must be >= 1")
        if not 0.0 <= self.matched_ratio_margin < 1.0:
            raise ConfigError("matched_ratio_margin must be in [0, 1)")
        if self.min_weak_samples < 1:
            raise ConfigError("min_weak_samples must be >= 1")
        if self.perturb_translation_m < 0 or self.max_return_error_m <= 0:
            raise ConfigError("perturb_translation_m >= 0 and max_return_error_m > 0 needed")
        if not (self.max_lateral_sigma_m > 0 and self.min_residual_m > 0):
            raise ConfigError("max_lateral_sigma_m and min_residual_m must be > 0")


@dataclass(frozen=True)
class SampleForecast:
    """Per-sample figures (arrays of length S, in path order).

    Attributes:
        vertex_index: (S,) index of the teach vertex in :class:`TeachVertices` order.
        arc_length_m: (S,) its arc length along the teach path, metres.
        xy_m: (S, 2) its map position, metres.
        hessian_eigenvalues: (S, 6) eigenvalues of the Hessian per matched point, ascending
            (nan: not registered).
        matched_ratio: (S,) share of scan points with a submap partner (nan: not registered).
        converged: (S,) at least one of the two registrations converged.
        return_error_m: (S,) larger distance of the two registrations' results (from the two
            opposite offsets) from the taught pose, m.
        lateral_sigma_m: (S,) expected lateral 1-sigma along the path normal, m (inf: the
            lateral direction is unobserved).
        num_points: (S,) preprocessed scan points.
        weak: (S,) the repeat is expected to reject the localization here.
        reasons: S tuples of :data:`REASONS` (empty when good).
    """

    vertex_index: np.ndarray
    arc_length_m: np.ndarray
    xy_m: np.ndarray
    hessian_eigenvalues: np.ndarray
    matched_ratio: np.ndarray
    converged: np.ndarray
    return_error_m: np.ndarray
    lateral_sigma_m: np.ndarray
    num_points: np.ndarray
    weak: np.ndarray
    reasons: tuple[tuple[str, ...], ...]

    @property
    def min_eigenvalue(self) -> np.ndarray:
        """(S,) smallest Hessian eigenvalue per matched point."""
        return self.hessian_eigenvalues[:, 0]


@dataclass(frozen=True)
class Stretch:
    """One stretch of the route and its forecast quality.

    Attributes:
        index: stretch number from the route start.
        start_m, end_m: its arc-length interval along the teach path, metres.
        quality: ``"good"`` or ``"weak"``.
        reasons: the :data:`REASONS` of its weak samples, most frequent first.
        num_samples, num_weak: samples in it, and how many are weak.
        min_eigenvalue: smallest Hessian eigenvalue per matched point over its samples.
        min_matched_ratio: smallest matched ratio over its samples.
        max_lateral_sigma_m: largest expected lateral 1-sigma over its samples, metres.
        xy_m: (K, 2) teach vertex positions along it, map frame, metres.
        z_m: (K,) their heights, metres.
    """

    index: int
    start_m: float
    end_m: float
    quality: str
    reasons: tuple[str, ...]
    num_samples: int
    num_weak: int
    min_eigenvalue: float
    min_matched_ratio: float
    max_lateral_sigma_m: float
    xy_m: np.ndarray
    z_m: np.ndarray

    @property
    def weak(self) -> bool:
        """The stretch is forecast weak."""
        return self.quality == WEAK


SubmapSource = Callable[[int], Submap]
"""Returns the submap stored at a submap vertex id."""


def sample_indices(arc_length_m: np.ndarray, spacing_m: float) -> np.ndarray:
    """Sorted unique indices (S,) of the vertices nearest arc lengths ``spacing/2 + k spacing``."""
    s = np.asarray(arc_length_m, dtype=np.float64)
    want = np.arange(spacing_m / 2.0, max(float(s[-1]), spacing_m / 2.0) + 1e-9, spacing_m)
    j = np.clip(np.searchsorted(s, want), 1, len(s) - 1) if len(s) > 1 else np.zeros(1, int)
    if len(s) > 1:
        j = np.where(np.abs(s[j - 1] - want) <= np.abs(s[j] - want), j - 1, j)
    return np.unique(j)


def _offsets(rng: np.random.Generator, cfg: ForecastConfig) -> tuple[np.ndarray, np.ndarray]:
    """Two opposite start offsets in base_link: ``perturb_translation_m`` along x and along y
    and ``perturb_yaw_deg``, with seeded signs, and the same with the signs flipped (so every
    ground-plane direction is off, both ways)."""
    sx, sy, sw = np.where(rng.random(3) < 0.5, -1.0, 1.0)
    r, w = cfg.perturb_translation_m, math.radians(cfg.perturb_yaw_deg)
    return (se3.pose_from_xyz_yaw(sx * r, sy * r, 0.0, sw * w),
            se3.pose_from_xyz_yaw(-sx * r, -sy * r, 0.0, -sw * w))  # fmt: skip


def _reasons(
    eig0: float, ratio: float, converged: bool, ret_m: float, sig_m: float, cfg: ForecastConfig
) -> tuple[str, ...]:
    h = cfg.health
    out = []
    if not eig0 >= h.min_hessian_eigenvalue:
        out.append("degenerate")
    elif not eig0 >= h.min_hessian_eigenvalue * cfg.eigenvalue_margin:
        out.append("near_degenerate")
    if not ratio > h.min_matched_ratio:
        out.append("low_match")
    elif not ratio > h.min_matched_ratio + cfg.matched_ratio_margin:
        out.append("marginal_match")
    if not sig_m <= cfg.max_lateral_sigma_m:
        out.append("lateral_sigma")
    if not converged and cfg.flag_not_converged:
        out.append("not_converged")
    if not ret_m <= cfg.max_return_error_m:
        out.append("no_return")
    return tuple(out)


def predict_samples(
    vertices: TeachVertices,
    submaps: SubmapSource,
    simulate: Callable[[np.ndarray, np.random.Generator], np.ndarray],
    T_base_lidar: np.ndarray,
    config: ForecastConfig | None = None,
) -> SampleForecast:
    """Steps 1-5 of the module recipe at every sample of the teach path.

    Args:
        vertices: the route's teach vertices.
        submaps: returns a submap (points and normals in its vertex frame) by submap vertex id.
        simulate: ``(T_map_lidar (4, 4), rng) -> (N, 3)`` points in the lidar frame, metres: a
            sweep from the reconstruction (see :func:`virtr.forecast.site.recon_lidar`).
        T_base_lidar: (4, 4) the LiDAR's mounting on base_link.
        config: sampling and thresholds.
    """
    cfg = config or ForecastConfig()
    V = vertices
    idx = sample_indices(V.arc_length_m, cfg.sample_spacing_m)
    lat_dirs = lateral_directions_base(V.T_map_vertex)
    targets: dict[int, object] = {}
    S = len(idx)
    eig = np.full((S, 6), np.nan)
    ratio = np.full(S, np.nan)
    conv = np.zeros(S, dtype=bool)
    ret = np.full(S, np.inf)
    sig = np.full(S, np.inf)
    npts = np.zeros(S, dtype=np.int64)
    reasons: list[tuple[str, ...]] = []
    for k, i in enumerate(idx):
        rng = np.random.default_rng([cfg.seed, int(i)])
        pts = simulate(V.T_map_vertex[i] @ T_base_lidar, rng)
        cloud = preprocess(pts, T_base_lidar, cfg.preprocess)
        npts[k] = cloud.num_points
        if cloud.num_points < max(cfg.registration.min_matched, 6):
            reasons.append(("no_scan",))
            continue
        sid = int(V.submap_ids[i])
        if sid not in targets:
            if len(targets) >= 4:
                targets.pop(next(iter(targets)))
            sm = submaps(sid)
            normals = sm.normals_vertex if np.any(sm.normals_vertex) else None
            targets[sid] = make_target(np.asarray(sm.points_vertex_m, np.float64), normals)
        T_sv_v = V.T_submap_vertex[i]
        off_a, off_b = _offsets(rng, cfg)
        res = register(cloud, targets[sid], T_sv_v @ off_a, cfg.registration)
        res_b = register(cloud, targets[sid], T_sv_v @ off_b, cfg.registration)
        eig[k] = res.hessian_eigenvalues
        ratio[k] = res.matched_ratio
        conv[k] = res.converged or res_b.converged
        ret[k] = max(float(np.linalg.norm(se3.relative(T_sv_v, r.T_target_source)[:3, 3]))
                     for r in (res, res_b))  # fmt: skip
        resid = max(float(res.rmse_m), cfg.min_residual_m)
        sig[k] = lateral_sigma_m(res.hessian, res.num_matched, resid, lat_dirs[i])
        reasons.append(_reasons(eig[k, 0], ratio[k], conv[k], ret[k], sig[k], cfg))
    weak = np.array([bool(r) for r in reasons], dtype=bool)
    return SampleForecast(
        idx.astype(np.int64), V.arc_length_m[idx].astype(np.float64),
        V.T_map_vertex[idx, :2, 3].copy(), eig, ratio, conv, ret, sig, npts, weak,
        tuple(reasons),
    )  # fmt: skip


def classify_stretches(
    vertices: TeachVertices, samples: SampleForecast, config: ForecastConfig | None = None
) -> list[Stretch]:
    """Cut the route into stretches of ``stretch_length_m`` (a last piece shorter than half of
    one joins the one before) and classify each from its samples."""
    cfg = config or ForecastConfig()
    s = np.asarray(vertices.arc_length_m, dtype=np.float64)
    if len(s) < 2 or not s[-1] > 0:
        raise InputError("the teach path is too short to forecast (fewer than 2 vertices)")
    L = cfg.stretch_length_m
    edges = list(np.arange(0.0, s[-1], L)) + [float(s[-1])]
    if len(edges) > 2 and edges[-1] - edges[-2] < L / 2:
        edges.pop(-2)
    out = []
    for k, (a, b) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        last = k == len(edges) - 2
        sel = (samples.arc_length_m >= a) & ((samples.arc_length_m <= b) if last else
                                            (samples.arc_length_m < b))  # fmt: skip
        vsel = (s >= a) & (s <= b)
        if k + 1 < len(edges) - 1:  # the stretch's line joins the next one's first vertex
            vsel |= np.arange(len(s)) == min(int(np.searchsorted(s, b)), len(s) - 1)
        n_weak = int(samples.weak[sel].sum())
        counts: dict[str, int] = {}
        for r in (samples.reasons[j] for j in np.flatnonzero(sel)):
            for x in r:
                counts[x] = counts.get(x, 0) + 1
        e0 = samples.min_eigenvalue[sel]
        mr = samples.matched_ratio[sel]
        out.append(
            Stretch(
                index=k, start_m=float(a), end_m=float(b),
                quality=WEAK if n_weak >= cfg.min_weak_samples else GOOD,
                reasons=tuple(sorted(counts, key=lambda x: (-counts[x], REASONS.index(x)))),
                num_samples=int(sel.sum()), num_weak=n_weak,
                min_eigenvalue=float(np.nanmin(e0)) if np.any(np.isfinite(e0)) else math.nan,
                min_matched_ratio=float(np.nanmin(mr)) if np.any(np.isfinite(mr)) else math.nan,
                max_lateral_sigma_m=float(np.max(samples.lateral_sigma_m[sel]))
                if sel.any() else math.nan,
                xy_m=vertices.T_map_vertex[vsel, :2, 3].copy(),
                z_m=vertices.T_map_vertex[vsel, 2, 3].copy(),
            )
        )  # fmt: skip
    return out
