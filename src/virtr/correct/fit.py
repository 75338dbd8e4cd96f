"""Fit the displacement field that bends a metric map onto a reconstruction.

The metric map is what the robot's LiDAR saw on a pass of the route (its odometry frame,
rigidly aligned to the reconstruction); the target is the reconstruction's cloud with normals.
The field (:mod:`virtr.correct.field`) is an affine map of the whole route plus node values
``v``, the maximum a posteriori solution of

    sum_i rho(n_i . (p_i + d(p_i) - q_i) / sigma_r)
        + |D2 v|^2 / sigma_bend^2 + |D1 v|^2 / (sigma_strain h)^2 + |v|^2 / sigma_0^2

with ``q_i`` the target point nearest the displaced source point ``p_i + d(p_i)`` (within a
gate that shrinks over the iterations), ``n_i`` its normal, ``rho`` Cauchy's loss (floaters and
what changed since the survey weigh little), ``D2`` and ``D1`` the grid's second and first
differences (a bend and a local strain cost; the affine map - a scale error, a tilt, a rigid
misalignment - does not) and a weak prior ``sigma_0`` that holds nodes no point observes.
Given the pairs the residuals are linear in the unknowns, so each iteration is one sparse
solve; the pairs are then searched again.

Unlike a registration about the robot, each feature is displaced by the field where the
feature is, so a bend of a ~50 m wavelength is followed across the whole route instead of being
averaged over one scan's 40 m.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve
from scipy.spatial import cKDTree

from virtr.core.errors import ConfigError, DataError
from virtr.correct.field import DisplacementField, FieldGrid


@dataclass(frozen=True)
class FieldFitConfig:
    """How the field is fitted."""

    spacing_m: float = 10.0
    """Node spacing, metres: a fifth of the bends' wavelength or finer."""
    bend_sigma_m: float = 0.3
    """Expected second difference of the displacement between neighbouring nodes, metres
    (a drift of amplitude A and wavelength L: about A (2 pi spacing / L)^2)."""
    strain_sigma: float | None = 0.005
    """Expected local strain of the field beyond one affine map of the whole route
    (dimensionless; a prior on neighbouring nodes' differences of ``strain_sigma *
    spacing_m``); None: no such prior (only the bend's). The affine map itself (a scale error,
    a tilt, a rigid misalignment) is not penalized. Tighter than a drone map's true local
    strain (~2 %): on the twin's realistic dome and parking maps 0.5 % left the corrected path
    7.9 and 7.0 cm rms from the truth, 1 % 9.0 and 8.3 cm, none 13.0 and 13.2 cm (where the
    metric map sees little, an unheld field wanders)."""
    shift_sigma_m: float = 10.0
    """Weak prior on each node's displacement, metres (holds nodes no point sees)."""
    residual_sigma_m: float = 0.10
    """Point-to-plane residual scale of an inlier, metres (the map's noise)."""
    cauchy_scale: float = 2.0
    """Cauchy loss scale, in residual sigmas."""
    gates_m: tuple[float, ...] = (1.5, 1.0, 0.7, 0.5, 0.4, 0.3, 0.3, 0.3)
    """Largest pairing distance per iteration, metres (one iteration each)."""
    margin_m: float = 20.0
    """Grid margin around the source points, metres."""
    min_pairs: int = 1000
    """Fewest pairs an iteration may have before the fit is refused."""
    min_horizontal_fraction: float = 0.02
    """Fewest of the final pairs on structure (normal nearer horizontal than vertical) before
    the fit is refused: with ground alone the field's horizontal part is not observed (an open
    field; the twin's structured routes have 27-31 %)."""

    def __post_init__(self) -> None:
        for name in ("spacing_m", "bend_sigma_m", "shift_sigma_m", "residual_sigma_m"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"FieldFitConfig.{name} must be > 0, got {getattr(self, name)}")
        if self.strain_sigma is not None and not self.strain_sigma > 0:
            raise ConfigError(f"FieldFitConfig.strain_sigma must be > 0, got {self.strain_sigma}")
        if not 0.0 <= self.min_horizontal_fraction < 1.0:
            raise ConfigError("FieldFitConfig.min_horizontal_fraction must be in [0, 1)")
        if not self.gates_m or min(self.gates_m) <= 0:
            raise ConfigError(f"FieldFitConfig.gates_m must be positive, got {self.gates_m}")


@dataclass(frozen=True)
class FieldFit:
    """The fitted field and how well it fits.

    Attributes:
        field: the displacement field, metric frame -> reconstruction.
        iterations: per iteration: gate (m), pairs, weighted rms residual (m), before its solve.
        residual_rms_m: weighted point-to-plane rms after the last solve, pairs of the last gate.
        inlier_fraction: share of source points paired within the last gate after the fit.
        horizontal_fraction: share of those pairs whose normal is closer to horizontal than
            to vertical (walls, kerbs, trunks): what observes the field's horizontal part.
        structure_m: (S, 3) those pairs' source points (metric frame, metres): where the
            field's horizontal part is observed; elsewhere it is interpolated by the priors.
    """

    field: DisplacementField
    iterations: list[dict] = field(default_factory=list)
    residual_rms_m: float = float("nan")
    inlier_fraction: float = float("nan")
    horizontal_fraction: float = float("nan")
    structure_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))


def _pairs(
    tree: cKDTree, normals: np.ndarray, targets: np.ndarray, moved: np.ndarray, gate_m: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Indices of paired source points, their target normals (K, 3) and residuals (K,)."""
    dist, j = tree.query(moved, distance_upper_bound=gate_m)
    ok = np.flatnonzero(np.isfinite(dist))
    n = normals[j[ok]]
    r = ((moved[ok] - targets[j[ok]]) * n).sum(axis=1)
    return ok, n, r


def _affine_columns(xy_m: np.ndarray) -> sp.csr_matrix:
    """(P, 3) columns x, y, 1 of an affine map of (P, 2) centred points."""
    xy = np.asarray(xy_m, dtype=np.float64)
    return sp.csr_matrix(np.column_stack([xy, np.ones(len(xy))]))


def fit_field(
    source_m: np.ndarray,
    target_m: np.ndarray,
    target_normals: np.ndarray,
    config: FieldFitConfig | None = None,
    initial_affine: np.ndarray | None = None,
) -> FieldFit:
    """Fit the field taking (P, 3) metric points onto a (M, 3) target with (M, 3) unit normals.

    Args:
        initial_affine: (3, 3) affine displacement ``d(p) = M @ [x, y, 1]`` the first pairs are
            searched from (e.g. from a pass's localizations: a scale error moves a long route's
            ends by metres, beyond the first gate); None: none.

    Raises:
        DataError: too few points pair up (the clouds are not aligned to within the first
            gate, or do not overlap), or too few lie on structure (ground alone).
    """
    cfg = config or FieldFitConfig()
    src = np.asarray(source_m, dtype=np.float64).reshape(-1, 3)
    tgt = np.asarray(target_m, dtype=np.float64).reshape(-1, 3)
    nrm = np.asarray(target_normals, dtype=np.float64).reshape(-1, 3)
    if len(src) < cfg.min_pairs or len(tgt) < cfg.min_pairs:
        raise DataError(
            f"the field fit needs >= {cfg.min_pairs} source and target points, got "
            f"{len(src)} and {len(tgt)}"
        )
    grid = FieldGrid.covering(src[:, :2], cfg.spacing_m, cfg.margin_m)
    N = grid.num_nodes
    centre = src[:, :2].mean(axis=0)
    # the unknowns: node values (3 N, component-major) then the affine map (3 x [x, y, 1])
    B = sp.hstack([grid.basis(src[:, :2]), _affine_columns(src[:, :2] - centre)]).tocsr()
    A = N + 3
    D = grid.second_differences()
    field_prior = (D.T @ D) / cfg.bend_sigma_m**2
    if cfg.strain_sigma is not None:
        D1 = grid.first_differences()
        field_prior = field_prior + (D1.T @ D1) / (cfg.strain_sigma * cfg.spacing_m) ** 2
    per_component = sp.block_diag([field_prior, sp.csr_matrix((3, 3))]).tocsr()
    prior = sp.block_diag([per_component] * 3).tocsr()
    prior = prior + sp.identity(3 * A, format="csr") / cfg.shift_sigma_m**2
    tree = cKDTree(tgt)
    coef = np.zeros((A, 3))
    if initial_affine is not None:
        M = np.asarray(initial_affine, dtype=np.float64)
        if M.shape != (3, 3) or not np.isfinite(M).all():
            raise DataError(f"initial_affine must be a finite (3, 3) matrix, got {M.shape}")
        coef[N : N + 2] = M[:, :2].T
        coef[N + 2] = M[:, :2] @ centre + M[:, 2]
    iterations = []
    for gate in cfg.gates_m:
        moved = src + B @ coef
        ok, n, r = _pairs(tree, nrm, tgt, moved, gate)
        if len(ok) < cfg.min_pairs:
            raise DataError(
                f"the field fit paired only {len(ok)} of {len(src)} points within {gate} m "
                f"(needs {cfg.min_pairs}): the metric map and the reconstruction do not overlap "
                "or are not aligned; check that the run was a repeat of this route on this site"
            )
        u = r / cfg.residual_sigma_m
        w = 1.0 / (1.0 + (u / cfg.cauchy_scale) ** 2)
        iterations.append(
            {
                "gate_m": gate,
                "pairs": int(len(ok)),
                "rms_m": float(np.sqrt(np.sum(w * r**2) / np.sum(w))),
            }
        )
        Bk = B[ok]
        # residual r = n . (p + B c - q): linear in c; solve for the new coefficients directly
        r0 = r - (n * (Bk @ coef)).sum(axis=1)
        J = sp.hstack([Bk.multiply(n[:, [0]]), Bk.multiply(n[:, [1]]), Bk.multiply(n[:, [2]])])
        J = J.tocsr()
        Wj = J.multiply((w / cfg.residual_sigma_m**2)[:, None]).tocsr()
        H = (Wj.T @ J + prior).tocsc()
        c = spsolve(H, -(Wj.T @ r0))
        coef = np.asarray(c).reshape(3, A).T
    # fold the affine map into the nodes (bilinear interpolation reproduces it exactly)
    node_affine = _affine_columns(grid.node_xy_m() - centre).toarray()
    values = coef[:N] + node_affine @ coef[N:]
    field_ = DisplacementField(grid, values)
    moved = field_.apply(src)
    ok, n, r = _pairs(tree, nrm, tgt, moved, cfg.gates_m[-1])
    u = r / cfg.residual_sigma_m
    w = 1.0 / (1.0 + (u / cfg.cauchy_scale) ** 2)
    on_structure = np.abs(n[:, 2]) < np.sqrt(0.5)
    horizontal = float(np.mean(on_structure)) if len(ok) else 0.0
    if horizontal < cfg.min_horizontal_fraction:
        raise DataError(
            f"only {100 * horizontal:.1f} % of the paired points lie on structure (walls, kerbs, "
            f"trunks; min_horizontal_fraction = {cfg.min_horizontal_fraction}): the metric map "
            "sees ground alone, so the map's horizontal bend is not observed and the route "
            "cannot be corrected"
        )
    return FieldFit(
        field_,
        iterations,
        float(np.sqrt(np.sum(w * r**2) / max(np.sum(w), 1e-12))),
        float(len(ok) / len(src)),
        horizontal,
        src[ok[on_structure]],
    )
