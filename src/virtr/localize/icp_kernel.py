"""The point-to-plane normal equations of one ICP iteration, fused into one compiled loop.

:func:`normal_equations` does, per source point and in one pass (numba, compiled on first use
and cached on disk), what would otherwise be some forty whole-array NumPy operations per
iteration: the pairing gate, the point-to-plane residual, the planar gate, the IRLS weight
and the accumulation of the weighted Gauss-Newton system (and, when asked, the per-cell
residual scores of the cluster-robust covariance). The model is that of
:func:`virtr.localize.registration._linearize`:

    q = t + (I + E) R p + C(R p),   r = n . (q - t_q),
    J = [R^T n,  p x (R^T (n + G^T n)),  n_x p'_x, n_y p'_y, n_x p'_y + n_y p'_x, n_z p'_x,
         n_z p'_y,  n_x c(p'), n_y c(p')]
    (p' = R p; the five strain columns only with a strain E; the six curvature columns, with
    c(p') = (p'_x^2 / 2, p'_x p'_y, p'_y^2 / 2), only with a curvature K as well),

where C(p') = (K_x . c(p'), K_y . c(p'), 0) is the map's horizontal bend about the robot
(K (2, 3), 1 / m) and G = E + dC/dp' the deformation's gradient at the point, which turns the
rotation's column as E alone does without a bend.

for source points p (source frame), a pose T = (R, t) of the source in the target frame and
target points t_q with unit normals n and planarity. Units: metres, radians.
"""

from __future__ import annotations

import numba
import numpy as np

KERNELS = {"cauchy": 0, "geman_mcclure": 1, "none": 2}
"""Robust kernel codes of :func:`normal_equations`."""


@numba.njit(cache=True, nogil=True)
def normal_equations(
    src: np.ndarray,
    R: np.ndarray,
    t: np.ndarray,
    E: np.ndarray,
    with_strain: bool,
    K: np.ndarray,
    with_curvature: bool,
    idx: np.ndarray,
    d2: np.ndarray,
    packed: np.ndarray,
    pairing2_m2: float,
    planar_m: float,
    min_planarity: float,
    kernel: int,
    robust_scale_m: float,
    planarity_weight: bool,
    distance_scale_m: float,
    cells: np.ndarray,
    num_cells: int,
) -> tuple[np.ndarray, np.ndarray, int, int, float, float]:
    """The weighted normal equations of one linearisation.

    Args:
        src: (N, 3) source points, metres.
        R, t: (3, 3) rotation and (3,) translation of the source in the target frame.
        E: (3, 3) strain matrix about the robot (ignored unless ``with_strain``).
        K: (2, 3) curvature of the map's horizontal bend about the robot, 1 / m (rows x, y;
            columns the coefficients of p'_x^2 / 2, p'_x p'_y, p'_y^2 / 2; ignored unless
            ``with_curvature``, which needs ``with_strain``).
        idx, d2: (N,) int64 nearest target point and its squared distance, m^2, of each
            transformed source point.
        packed: (M, 7) target points, unit normals and planarity.
        pairing2_m2: squared pairing distance; planar_m: planar gate, metres.
        min_planarity: target points less planar are never paired.
        kernel: :data:`KERNELS` code; robust_scale_m: its scale c, metres.
        planarity_weight: multiply each weight by the target's planarity.
        distance_scale_m: > 0: weigh by a Gaussian of the source point's horizontal range.
        cells: (N,) int64 cell of each source point for the robust scores (when num_cells).
        num_cells: cells of the cluster-robust scores (0: none).

    Returns:
        ``M`` ((P + 1, P + 1): [H g; g^T r^T W r], P = 6, 11 or 17), the (C, P) per-cell score
        sums (C = max(num_cells, 1)), inliers, paired points, sum of squared residuals of
        the inliers (m^2) and the sum of their range weights.
    """
    bend = with_strain and with_curvature
    npar = 17 if bend else (11 if with_strain else 6)
    M = np.zeros((npar + 1, npar + 1))
    G = np.zeros((max(num_cells, 1), npar))
    a = np.empty(npar + 1)
    n_in = 0
    n_paired = 0
    sum_r2 = 0.0
    weight_sum = 0.0
    inv_c2 = 1.0 / (robust_scale_m * robust_scale_m)
    for i in range(src.shape[0]):
        if not d2[i] <= pairing2_m2:
            continue
        n_paired += 1
        k = idx[i]
        if packed[k, 6] < min_planarity:
            continue
        p0, p1, p2 = src[i, 0], src[i, 1], src[i, 2]
        # p' = R p, q = t + p' + E p'
        r0 = R[0, 0] * p0 + R[0, 1] * p1 + R[0, 2] * p2
        r1 = R[1, 0] * p0 + R[1, 1] * p1 + R[1, 2] * p2
        r2 = R[2, 0] * p0 + R[2, 1] * p1 + R[2, 2] * p2
        q0, q1, q2 = t[0] + r0, t[1] + r1, t[2] + r2
        if with_strain:
            q0 += E[0, 0] * r0 + E[0, 1] * r1 + E[0, 2] * r2
            q1 += E[1, 0] * r0 + E[1, 1] * r1 + E[1, 2] * r2
            q2 += E[2, 0] * r0 + E[2, 1] * r1 + E[2, 2] * r2
        # G = E + dC/dp' (horizontal block) at this point; C's monomials c (bend only)
        g00, g01, g10, g11 = 0.0, 0.0, 0.0, 0.0
        c0, c1, c2 = 0.0, 0.0, 0.0
        if with_strain:
            g00, g01, g10, g11 = E[0, 0], E[0, 1], E[1, 0], E[1, 1]
        if bend:
            c0, c1, c2 = 0.5 * r0 * r0, r0 * r1, 0.5 * r1 * r1
            q0 += K[0, 0] * c0 + K[0, 1] * c1 + K[0, 2] * c2
            q1 += K[1, 0] * c0 + K[1, 1] * c1 + K[1, 2] * c2
            g00 += K[0, 0] * r0 + K[0, 1] * r1
            g01 += K[0, 1] * r0 + K[0, 2] * r1
            g10 += K[1, 0] * r0 + K[1, 1] * r1
            g11 += K[1, 1] * r0 + K[1, 2] * r1
        n0, n1, n2 = packed[k, 3], packed[k, 4], packed[k, 5]
        r = n0 * (q0 - packed[k, 0]) + n1 * (q1 - packed[k, 1]) + n2 * (q2 - packed[k, 2])
        if abs(r) > planar_m:
            continue
        if kernel == 2:
            w = 1.0
        else:
            w = 1.0 / (1.0 + r * r * inv_c2)
            if kernel == 1:
                w *= w
        if planarity_weight:
            w *= packed[k, 6]
        if distance_scale_m > 0.0:
            dw = np.exp(-0.5 * (p0 * p0 + p1 * p1) / (distance_scale_m * distance_scale_m))
            w *= dw
            weight_sum += dw
        else:
            weight_sum += 1.0
        # R^T n and R^T (n + E^T n)
        m0 = R[0, 0] * n0 + R[1, 0] * n1 + R[2, 0] * n2
        m1 = R[0, 1] * n0 + R[1, 1] * n1 + R[2, 1] * n2
        m2 = R[0, 2] * n0 + R[1, 2] * n1 + R[2, 2] * n2
        if with_strain:
            e0 = n0 + g00 * n0 + g10 * n1 + E[2, 0] * n2
            e1 = n1 + g01 * n0 + g11 * n1 + E[2, 1] * n2
            e2 = n2 + E[0, 2] * n0 + E[1, 2] * n1 + E[2, 2] * n2
            s0 = R[0, 0] * e0 + R[1, 0] * e1 + R[2, 0] * e2
            s1 = R[0, 1] * e0 + R[1, 1] * e1 + R[2, 1] * e2
            s2 = R[0, 2] * e0 + R[1, 2] * e1 + R[2, 2] * e2
        else:
            s0, s1, s2 = m0, m1, m2
        a[0], a[1], a[2] = m0, m1, m2
        a[3] = p1 * s2 - p2 * s1
        a[4] = p2 * s0 - p0 * s2
        a[5] = p0 * s1 - p1 * s0
        if with_strain:
            a[6] = n0 * r0
            a[7] = n1 * r1
            a[8] = n0 * r1 + n1 * r0
            a[9] = n2 * r0
            a[10] = n2 * r1
        if bend:
            a[11], a[12], a[13] = n0 * c0, n0 * c1, n0 * c2
            a[14], a[15], a[16] = n1 * c0, n1 * c1, n1 * c2
        a[npar] = r
        for u in range(npar + 1):
            wa = w * a[u]
            for v in range(u, npar + 1):
                M[u, v] += wa * a[v]
        if num_cells > 0:
            c = cells[i]
            wr = w * r
            for u in range(npar):
                G[c, u] += a[u] * wr
        n_in += 1
        sum_r2 += r * r
    for u in range(npar + 1):
        for v in range(u):
            M[u, v] = M[v, u]
    return M, G, n_in, n_paired, sum_r2, weight_sum


def warm_up() -> None:
    """Load (or compile) :func:`normal_equations` for the argument types the registration
    passes, so the first scan of a run does not pay for it (~0.2 s from the disk cache)."""
    src = np.zeros((1, 3))
    packed = np.zeros((1, 7))
    packed.setflags(write=False)  # a RegistrationTarget's packed array is read-only
    one = np.zeros(1, dtype=np.int64)
    normal_equations(
        src, np.eye(3), np.zeros(3), np.zeros((3, 3)), False, np.zeros((2, 3)), False, one,
        np.zeros(1), packed,
        1.0, 1.0, 0.0, 0, 1.0, True, -1.0, one, 0,
    )  # fmt: skip
