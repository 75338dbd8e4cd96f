"""Absolute and relative pose error (APE / RPE) with evo's definitions, pure numpy.

Trajectories are (N, 4, 4) float64 poses ``T_world_body`` of the same N instants (associate
timed ones first: :func:`virtr.evaluate.sync.associate_by_time`). Definitions, as in evo 1.x:

- APE: ``E_i = inv(P_i) @ Q_i`` (P estimate, Q reference); the translation part is
  ``|p_i - q_i|`` (metres), the rotation angle ``|log(R(E_i))|``, the rotation part
  ``|R(E_i) - I|_F``, the full transformation ``|E_i - I|_F``.
- RPE: ``E_ij = inv(inv(Q_i) Q_j) @ inv(P_i) P_j`` for index pairs (i, j) that are ``delta``
  frames or ``delta`` metres of travel apart (consecutive, non-overlapping pairs unless
  ``all_pairs``); the same pose relations applied to E_ij.
- Alignment of the estimate before either: Umeyama SE(3) or Sim(3) (least squares over the
  positions, optionally the first ``n_to_align`` only), scale only, or origin (first poses made
  equal).

Example:
    >>> import numpy as np
    >>> from virtr.core import se3
    >>> xy = [(0, 0), (1, 0), (2, 0), (2, 1), (2, 2)]
    >>> T_ref = np.stack([se3.pose_from_xyz_yaw(x, y, 0.0, 0.0) for x, y in xy])
    >>> T_est = T_ref.copy(); T_est[:, 1, 3] += 0.1
    >>> plain, aligned = ape(T_ref, T_est), ape(T_ref, T_est, "translation_part", "se3")
    >>> round(plain.stats.rmse, 9), round(aligned.stats.rmse, 9)
    (0.1, 0.0)
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum, StrEnum

import numpy as np

from virtr.core import se3
from virtr.core.errors import InputError
from virtr.evaluate.result import Result
from virtr.evaluate.stats import Stats, compute_stats

_POSE_TOL = 1e-5  # rigidity tolerance of input poses (files written with 6-9 decimals pass)


class PoseRelation(StrEnum):
    """Which part of the error pose is measured (values are evo's names, underscored).

    Example:
        >>> PoseRelation("rotation_angle_deg") is PoseRelation.ROTATION_ANGLE_DEG
        True
    """

    TRANSLATION = "translation_part"
    ROTATION_PART = "rotation_part"
    ROTATION_ANGLE_RAD = "rotation_angle_rad"
    ROTATION_ANGLE_DEG = "rotation_angle_deg"
    FULL = "full_transformation"


class Alignment(StrEnum):
    """How the estimate is aligned to the reference before the error is computed.

    Example:
        >>> [a.value for a in Alignment]
        ['none', 'se3', 'sim3', 'scale', 'origin']
    """

    NONE = "none"
    SE3 = "se3"
    SIM3 = "sim3"
    SCALE = "scale"
    ORIGIN = "origin"


_UNITS = {
    PoseRelation.TRANSLATION: "m",
    PoseRelation.ROTATION_ANGLE_RAD: "rad",
    PoseRelation.ROTATION_ANGLE_DEG: "deg",
    PoseRelation.ROTATION_PART: "",
    PoseRelation.FULL: "",
}


def _enum(cls: type[Enum], value: object, what: str) -> Enum:
    try:
        return cls(value)
    except ValueError:
        raise InputError(
            f"unknown {what} {value!r}; choose one of {[m.value for m in cls]}"
        ) from None


@dataclass(frozen=True, eq=False)
class PoseErrorResult(Result):
    """APE or RPE of an estimated trajectory against a reference.

    Attributes:
        metric: ``"ape"`` or ``"rpe"``.
        relation: the :class:`PoseRelation` value measured.
        unit: unit of ``error`` (``"m"``, ``"rad"``, ``"deg"`` or ``""`` dimensionless).
        error: (M,) errors, one per pose (APE) or per index pair (RPE).
        stats: statistics of ``error``.
        alignment: the :class:`Alignment` value applied to the estimate.
        S_ref_est: (4, 4) similarity ``[[s R, t], [0, 1]]`` that was applied to the estimate's
            positions (identity for none); its rotation R was applied to the orientations.
        scale: the scale s (1 without Sim(3) or scale alignment).
        index_pairs: (M, 2) int64 pose indices (i, j) of each RPE pair; (M, 2) with i == j for
            APE.
        delta: RPE step (frames or metres), 0 for APE.
        delta_unit: ``"frames"`` or ``"m"`` (RPE), ``""`` (APE).
        route: route name, if known.
        name: label of the estimate (run id, method).

    Example:
        >>> import numpy as np
        >>> T = np.repeat(np.eye(4)[None], 4, axis=0); T[:, 0, 3] = [0, 1, 2, 3]
        >>> E = T.copy(); E[:, 0, 3] *= 1.1
        >>> r = rpe(T, E, delta=1)
        >>> r.unit, np.round(r.error, 6).tolist()
        ('m', [0.1, 0.1, 0.1])
    """

    metric: str
    relation: str
    unit: str
    error: np.ndarray
    stats: Stats
    alignment: str
    S_ref_est: np.ndarray
    scale: float
    index_pairs: np.ndarray
    delta: float = 0.0
    delta_unit: str = ""
    route: str = ""
    name: str = ""

    def errors_m(self) -> np.ndarray:
        """(M,) errors (metres for the translation part; the unit of ``unit`` otherwise)."""
        return self.error


def _check_pair(T_ref: np.ndarray, T_est: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    T_ref = se3.validate_pose(T_ref, "reference pose", tol=_POSE_TOL)
    T_est = se3.validate_pose(T_est, "estimated pose", tol=_POSE_TOL)
    if T_ref.ndim != 3 or T_ref.shape != T_est.shape:
        raise InputError(
            f"reference and estimate must both be (N, 4, 4) with the same N, got {T_ref.shape} "
            f"and {T_est.shape}; associate timed trajectories first (associate_by_time)"
        )
    if len(T_ref) < 2:
        raise InputError(f"need at least 2 poses, got {len(T_ref)}")
    return T_ref, T_est


def align_trajectory(
    T_ref: np.ndarray,
    T_est: np.ndarray,
    alignment: Alignment | str = Alignment.SE3,
    n_to_align: int = -1,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Align an estimated trajectory to a reference, as evo's ``align``/``align_origin``.

    Args:
        T_ref, T_est: (N, 4, 4) poses at the same instants.
        alignment: none, se3 / sim3 (Umeyama on the positions), scale (Sim(3) scale only) or
            origin (``T_ref[0] @ inv(T_est[0])`` applied to all).
        n_to_align: use only the first n poses for Umeyama (-1: all).

    Returns:
        ``(T_est_aligned (N, 4, 4), S_ref_est (4, 4), scale)``; the aligned positions are
        ``s R p + t`` and the orientations ``R R_p`` (rotations stay orthonormal).

    Raises:
        InputError: unknown alignment, fewer than 3 poses to align, or positions that are
            coincident or collinear (the rotation is then unobservable).
    """
    from virtr.core.sim3 import decompose_similarity, umeyama_sim3

    mode = _enum(Alignment, alignment, "alignment")
    T_ref, T_est = _check_pair(T_ref, T_est)
    if mode is Alignment.NONE:
        return T_est.copy(), np.eye(4), 1.0
    if mode is Alignment.ORIGIN:
        T0 = T_ref[0] @ se3.inverse(T_est[0])
        return T0 @ T_est, T0, 1.0
    n = len(T_ref) if n_to_align == -1 else int(n_to_align)
    if not 3 <= n <= len(T_ref):
        raise InputError(f"n_to_align must be -1 or in [3, {len(T_ref)}], got {n_to_align}")
    src, dst = T_est[:n, :3, 3], T_ref[:n, :3, 3]
    try:
        s, R, _ = decompose_similarity(umeyama_sim3(src, dst))
    except InputError:
        raise InputError(
            "the trajectory positions are coincident or collinear, so the alignment rotation "
            "is ambiguous; use alignment='origin' or 'none', or a trajectory that turns"
        ) from None
    if mode is Alignment.SE3:
        s = 1.0
    elif mode is Alignment.SCALE:
        R = np.eye(3)
    t = dst.mean(axis=0) - s * R @ src.mean(axis=0)
    if mode is Alignment.SCALE:
        t = np.zeros(3)
    out = T_est.copy()
    out[:, :3, 3] = s * T_est[:, :3, 3] @ R.T + t
    out[:, :3, :3] = R @ T_est[:, :3, :3]
    S = np.eye(4)
    S[:3, :3] = s * R
    S[:3, 3] = t
    return out, S, float(s)


def _relation_error(E: np.ndarray, relation: PoseRelation) -> np.ndarray:
    """(M,) error of (M, 4, 4) error poses under ``relation``."""
    if relation is PoseRelation.TRANSLATION:
        return np.linalg.norm(E[:, :3, 3], axis=1)
    if relation is PoseRelation.ROTATION_PART:
        return np.linalg.norm(E[:, :3, :3] - np.eye(3), axis=(1, 2))
    if relation is PoseRelation.FULL:
        return np.linalg.norm(E - np.eye(4), axis=(1, 2))
    # Project onto SO(3) first: input rotations written with few decimals are not exactly
    # orthonormal, and the angle of the nearest rotation is what evo (scipy) reports.
    angle = np.linalg.norm(se3.so3_log(se3.so3_project(E[:, :3, :3])), axis=1)
    return np.rad2deg(angle) if relation is PoseRelation.ROTATION_ANGLE_DEG else angle


def ape(
    T_ref: np.ndarray,
    T_est: np.ndarray,
    relation: PoseRelation | str = PoseRelation.TRANSLATION,
    alignment: Alignment | str = Alignment.NONE,
    n_to_align: int = -1,
    route: str = "",
    name: str = "",
) -> PoseErrorResult:
    """Absolute pose error of ``T_est`` (N, 4, 4) against ``T_ref`` (N, 4, 4), evo's APE.

    See the module docstring for the definitions; ``alignment`` is applied to the estimate
    first (:func:`align_trajectory`).
    """
    rel = _enum(PoseRelation, relation, "pose relation")
    T_ref, T_est = _check_pair(T_ref, T_est)
    T_al, S, s = align_trajectory(T_ref, T_est, alignment, n_to_align)
    if rel is PoseRelation.TRANSLATION:
        err = np.linalg.norm(T_al[:, :3, 3] - T_ref[:, :3, 3], axis=1)
    else:
        err = _relation_error(se3.relative(T_al, T_ref), rel)
    idx = np.arange(len(T_ref), dtype=np.int64)
    return PoseErrorResult(
        metric="ape",
        relation=rel.value,
        unit=_UNITS[rel],
        error=err,
        stats=compute_stats(err, "APE"),
        alignment=_enum(Alignment, alignment, "alignment").value,
        S_ref_est=S,
        scale=s,
        index_pairs=np.column_stack([idx, idx]),
        route=route,
        name=name,
    )


def rpe_pairs(
    T: np.ndarray,
    delta: float,
    delta_unit: str = "frames",
    rel_delta_tol: float = 0.1,
    all_pairs: bool = False,
) -> np.ndarray:
    """(M, 2) int64 index pairs (i, j) ``delta`` frames or metres apart, as evo's filters.

    Frames: consecutive pairs (0, d), (d, 2d), ... or, with ``all_pairs``, (i, i + d) for all
    i. Metres: the travelled distance (3-D, along the poses) is accumulated and a pair closes
    once it reaches ``delta``; with ``all_pairs`` every i pairs with the j > i whose distance
    is closest to ``delta``, kept when within ``delta * rel_delta_tol``.

    Raises:
        InputError: ``delta`` not a positive integer (frames) / positive (metres), an unknown
            unit, or no pair found.
    """
    pos = np.asarray(T, dtype=np.float64)[:, :3, 3]
    n = len(pos)
    if delta_unit == "frames":
        if not (delta > 0 and float(delta).is_integer()):
            raise InputError(f"delta must be a positive whole number of frames, got {delta}")
        d = int(delta)
        i = np.arange(n - d) if all_pairs else np.arange(0, n, d)[:-1]
        pairs = np.column_stack([i, i + d])
    elif delta_unit == "m":
        if not delta > 0:
            raise InputError(f"delta must be > 0 metres, got {delta}")
        step = np.linalg.norm(np.diff(pos, axis=0), axis=1)
        out = []
        if all_pairs:
            dist = np.concatenate([[0.0], np.cumsum(step)])
            tol = delta * rel_delta_tol
            for i in range(n - 1):
                hi = min(n, int(np.searchsorted(dist, dist[i] + delta + tol, side="right")) + 2)
                cand = np.abs(dist[i + 1 : hi] - dist[i] - delta)
                k = int(np.argmin(cand))
                if cand[k] <= tol:
                    out.append((i, i + 1 + k))
        else:
            start, run = 0, 0.0
            for j in range(1, n):
                run += float(step[j - 1])
                if run >= delta:
                    out.append((start, j))
                    start, run = j, 0.0
        pairs = np.array(out, dtype=np.int64).reshape(-1, 2)
    else:
        raise InputError(f"delta_unit must be 'frames' or 'm', got {delta_unit!r}")
    if len(pairs) == 0:
        raise InputError(
            f"delta = {delta} {delta_unit} gives no pose pair on {n} poses; use a smaller delta"
        )
    return pairs.astype(np.int64)


def rpe(
    T_ref: np.ndarray,
    T_est: np.ndarray,
    relation: PoseRelation | str = PoseRelation.TRANSLATION,
    delta: float = 1,
    delta_unit: str = "frames",
    all_pairs: bool = False,
    rel_delta_tol: float = 0.1,
    pairs_from_reference: bool = False,
    alignment: Alignment | str = Alignment.NONE,
    n_to_align: int = -1,
    route: str = "",
    name: str = "",
) -> PoseErrorResult:
    """Relative pose error of ``T_est`` against ``T_ref`` (both (N, 4, 4)), evo's RPE.

    Pairs come from the (aligned) estimate, or the reference with ``pairs_from_reference``
    (:func:`rpe_pairs`); see the module docstring for the error definitions.
    """
    rel = _enum(PoseRelation, relation, "pose relation")
    T_ref, T_est = _check_pair(T_ref, T_est)
    T_al, S, s = align_trajectory(T_ref, T_est, alignment, n_to_align)
    pairs = rpe_pairs(
        T_ref if pairs_from_reference else T_al, delta, delta_unit, rel_delta_tol, all_pairs
    )
    i, j = pairs[:, 0], pairs[:, 1]
    E = se3.relative(se3.relative(T_ref[i], T_ref[j]), se3.relative(T_al[i], T_al[j]))
    err = _relation_error(E, rel)
    return PoseErrorResult(
        metric="rpe",
        relation=rel.value,
        unit=_UNITS[rel],
        error=err,
        stats=compute_stats(err, "RPE"),
        alignment=_enum(Alignment, alignment, "alignment").value,
        S_ref_est=S,
        scale=s,
        index_pairs=pairs,
        delta=float(delta),
        delta_unit=delta_unit,
        route=route,
        name=name,
    )
