"""Linear time-varying unicycle MPC for path tracking, solved as a sparse QP with OSQP.

Model (map frame, REP-103): ``x' = v cos(yaw)``, ``y' = v sin(yaw)``, ``yaw' = omega``,
discretised with step ``dt`` by the midpoint rule (the heading used over a step is
``yaw + omega dt / 2``). It is linearised about a reference trajectory ``r_k = (x, y, yaw)``,
k = 0..H, driven by reference inputs ``(v_ref_k, omega_ref_k)``, k = 0..H-1.

The QP's states are the errors **in the path frame** of each reference pose,
``e_k = (along-track, cross-track, heading) = (R(yaw_ref_k)^T (p_k - p_ref_k), wrap(yaw_k -
yaw_ref_k))``, so the weights ``Q`` mean the same whatever the heading; the cross-track error is
positive to the left, as :func:`virtr.core.path.signed_lateral_distance`. Its inputs are the
deviations ``du_k = (v_k - v_ref_k, omega_k - omega_ref_k)``. The error dynamics are

``e_{k+1} = Abar_k e_k + Bbar_k du_k + cbar_k``,

where ``cbar_k`` is the residual of the reference itself (zero when the reference poses are
exactly the integral of the reference inputs), so an inconsistent reference is still handled.
The cost is ``sum_{k=1..H} e_k^T Q e_k + sum_k du_k^T R du_k + sum_k (u_k - u_{k-1})^T W
(u_k - u_{k-1})``; the input bounds and the cross-track corridor ``|e_k,y| <= corridor`` for
k = 1..H are hard constraints. The sparsity pattern never changes, so one OSQP object is set up
once and each solve only updates ``A``'s values, ``q``, ``l`` and ``u`` (warm started).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from virtr.core.errors import ConfigError, InputError
from virtr.core.path import wrap_angle


@dataclass(frozen=True)
class MpcConfig:
    """Parameters of the unicycle MPC (defaults: VT&R3's published controller)."""

    horizon_steps: int = 15
    """Number of prediction steps H."""
    dt_s: float = 0.25
    """Prediction step, seconds (H * dt = 3.75 s look-ahead by default)."""
    state_weights: tuple[float, float, float] = (10.0, 10.0, 5.0)
    """Q on the path-frame error (along-track [1/m^2], cross-track [1/m^2], heading [1/rad^2])."""
    input_weights: tuple[float, float] = (1.0, 1.0)
    """R on (v - v_ref [s^2/m^2], omega - omega_ref [s^2/rad^2])."""
    input_rate_weights: tuple[float, float] = (1.0, 10.0)
    """W on the change of (v, omega) between steps (the first step against ``u_prev``). Not a
    published value: with the paper's Q and R alone the MPC answers centimetres of estimate
    noise with full-rate turns, whose yaw-rate swings spoil the LiDAR deskew and so the next
    estimate (a loop that went unstable in the twin); (1, 10) damps it."""
    terminal_weight_factor: float = 1.0
    """Multiplier of Q on the last predicted error e_H (1 = no special terminal cost)."""
    max_speed_mps: float = 1.5
    """Upper bound on the commanded forward speed v, m/s."""
    min_speed_mps: float = -1.5
    """Lower bound on v, m/s (negative allows reversing; 0 forbids it)."""
    max_omega_radps: float = 0.5
    """Bound on |omega|, the commanded yaw rate, rad/s."""
    corridor_m: float = 0.5
    """Hard bound on |cross-track error| of every predicted pose e_1..e_H, metres."""
    eps_abs: float = 1e-4
    """OSQP absolute tolerance."""
    eps_rel: float = 1e-4
    """OSQP relative tolerance."""
    max_iter: int = 4000
    """OSQP iteration limit; reaching it makes the solve fail (ok=False)."""
    time_limit_s: float = 0.0
    """OSQP wall-time limit per solve, seconds (0 = none); reaching it makes the solve fail."""
    polish: bool = True
    """Run OSQP's solution polishing (more accurate active constraints, slightly slower)."""
    accept_inaccurate: bool = False
    """Treat OSQP's 'solved inaccurate' as success (default: it is a failure)."""

    def __post_init__(self) -> None:
        if not (isinstance(self.horizon_steps, int) and self.horizon_steps >= 1):
            raise ConfigError(
                f"MpcConfig.horizon_steps must be an int >= 1, got {self.horizon_steps!r}"
            )
        for name in ("dt_s", "max_speed_mps", "max_omega_radps", "corridor_m", "eps_abs"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"MpcConfig.{name} must be finite and > 0, got {v!r}")
        if not (np.isfinite(self.min_speed_mps) and self.min_speed_mps < self.max_speed_mps):
            raise ConfigError(
                f"MpcConfig.min_speed_mps ({self.min_speed_mps}) must be finite "
                f"and below max_speed_mps ({self.max_speed_mps})"
            )
        for name, n in (("state_weights", 3), ("input_weights", 2), ("input_rate_weights", 2)):
            w = np.asarray(getattr(self, name), dtype=np.float64)
            if w.shape != (n,) or not np.all(np.isfinite(w)) or np.any(w < 0):
                raise ConfigError(
                    f"MpcConfig.{name} must be {n} finite weights >= 0, got {getattr(self, name)!r}"
                )
        if min(self.input_weights) + min(self.input_rate_weights) <= 0:
            raise ConfigError(
                "MpcConfig: input_weights or input_rate_weights must be > 0 on "
                "both inputs, or the QP is not strictly convex in the inputs"
            )
        if self.eps_rel < 0 or self.time_limit_s < 0 or not self.terminal_weight_factor >= 0:
            raise ConfigError(
                "MpcConfig.eps_rel, time_limit_s, terminal_weight_factor must be >= 0"
            )
        if not (isinstance(self.max_iter, int) and self.max_iter >= 1):
            raise ConfigError(f"MpcConfig.max_iter must be an int >= 1, got {self.max_iter!r}")


@dataclass(frozen=True)
class MpcSolution:
    """Result of one MPC solve.

    Attributes:
        v_mps: forward speed to command now, m/s (0 when ``ok`` is False).
        omega_radps: yaw rate to command now, rad/s (0 when ``ok`` is False).
        ok: True only when OSQP reported the QP solved.
        status: OSQP's status string (e.g. ``"solved"``, ``"primal infeasible"``), or why the
            QP was not attempted.
        predicted_xyyaw: (H+1, 3) predicted poses (map frame, m, m, rad), NaN when not ok.
        planned_inputs: (H, 2) planned (v [m/s], omega [rad/s]), NaN when not ok.
        solve_time_s: wall time of the whole call (build, update, solve), seconds.
        iterations: OSQP ADMM iterations (0 when not attempted).
    """

    v_mps: float
    omega_radps: float
    ok: bool
    status: str
    predicted_xyyaw: np.ndarray
    planned_inputs: np.ndarray
    solve_time_s: float
    iterations: int


class UnicycleMpc:
    """Unicycle MPC with one reusable OSQP problem (fixed sparsity, warm started).

    Call :meth:`solve` each control tick with the estimated state and a reference over the
    horizon. Not thread-safe (it keeps the OSQP workspace).

    Example:
        >>> import numpy as np
        >>> mpc = UnicycleMpc(MpcConfig())
        >>> H, dt = 15, 0.25
        >>> ref = np.stack([np.arange(H + 1) * dt * 1.0, np.zeros(H + 1), np.zeros(H + 1)], 1)
        >>> sol = mpc.solve(np.array([0.0, 0.2, 0.0]), ref, np.ones(H), np.zeros(H))
        >>> sol.ok, sol.status
        (True, 'solved')
        >>> bool(sol.omega_radps < 0)  # left of the path: turn right
        True
    """

    def __init__(self, config: MpcConfig | None = None) -> None:
        import osqp

        self.config = config or MpcConfig()
        c = self.config
        H = c.horizon_steps
        self._H = H
        self._nx = 3 * (H + 1)
        self._n = self._nx + 2 * H
        self._ok_status = {osqp.SolverStatus.OSQP_SOLVED}
        if c.accept_inaccurate:
            self._ok_status.add(osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
        self._P = self._build_cost_matrix()
        rows, cols, self._A_vals, self._var_slots = self._build_constraint_pattern()
        # OSQP's scaling is computed at setup: set up with a typical linearisation (straight
        # reference at 1 m/s) rather than placeholder values.
        nominal_yaw = np.zeros(H + 1)
        self._A_vals[self._var_slots] = self._linearise(nominal_yaw, np.ones(H), np.zeros(H))
        m = self._nx + 3 * H
        coo = sp.coo_matrix(
            (np.arange(1, len(rows) + 1, dtype=np.float64), (rows, cols)), shape=(m, self._n)
        )
        A = coo.tocsc()
        A.sort_indices()
        # Order of our entries inside CSC's data array (no duplicates by construction).
        self._csc_perm = (A.data - 1).astype(np.int64)
        A.data = self._A_vals[self._csc_perm]
        self._A = A
        self._l = np.zeros(m)
        self._u = np.zeros(m)
        self._solver = osqp.OSQP()
        settings = dict(
            verbose=False,
            eps_abs=c.eps_abs,
            eps_rel=c.eps_rel,
            max_iter=c.max_iter,
            polishing=c.polish,
            warm_starting=True,
        )
        if c.time_limit_s > 0:
            settings["time_limit"] = c.time_limit_s
        self._solver.setup(self._P, np.zeros(self._n), A, self._l - 1.0, self._u + 1.0, **settings)

    # -- problem structure, built once ---------------------------------------------------------

    def _build_cost_matrix(self) -> sp.csc_matrix:
        """Upper-triangular P (CSC) of 1/2 z^T P z: constant for a given config."""
        c, H, nx = self.config, self._H, self._nx
        Q = np.asarray(c.state_weights, dtype=np.float64)
        Rw = np.asarray(c.input_weights, dtype=np.float64)
        W = np.asarray(c.input_rate_weights, dtype=np.float64)
        q_diag = np.zeros((H + 1, 3))
        q_diag[1:] = Q
        q_diag[H] *= c.terminal_weight_factor
        # Rate term (u_k - u_{k-1}) for k = 0..H-1: each du_k gets W once from its own term and
        # once more from term k+1 (except the last); off-diagonal -W between k-1 and k.
        u_diag = np.tile(Rw + W, (H, 1))
        u_diag[:-1] += W
        diag = 2.0 * np.concatenate([q_diag.ravel(), u_diag.ravel()])
        off = -2.0 * np.tile(W, H - 1)
        iu = nx + np.arange(2 * (H - 1))
        P = sp.coo_matrix(
            (
                np.concatenate([diag, off]),
                (
                    np.concatenate([np.arange(self._n), iu]),
                    np.concatenate([np.arange(self._n), iu + 2]),
                ),
            ),
            shape=(self._n, self._n),
        ).tocsc()
        P.sort_indices()
        return P

    def _build_constraint_pattern(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Rows/cols of A's fixed pattern, default values, and the slots that vary per solve.

        Rows: 3(H+1) dynamics equalities (e_0 = e_init, then e_{k+1} - Abar e_k - Bbar du_k =
        cbar_k), 2H input bounds, H cross-track corridor bounds on e_1..e_H.
        """
        H, nx = self._H, self._nx
        k = np.arange(H)
        r0 = 3 * (k + 1)  # first row of transition k -> k+1
        ce = 3 * k  # first column of e_k
        cu = nx + 2 * k  # first column of du_k
        # -Abar_k: entries (0,0) (0,1) (0,2) (1,0) (1,1) (1,2) (2,2); -Bbar_k: (0,0) (1,0)
        # (0,1) (1,1) (2,1). Their values vary; the slot order is that of _linearise.
        a_r = [0, 0, 0, 1, 1, 1, 2]
        a_c = [0, 1, 2, 0, 1, 2, 2]
        b_r = [0, 1, 0, 1, 2]
        b_c = [0, 0, 1, 1, 1]
        var_rows = np.concatenate([r0[:, None] + np.array(a_r), r0[:, None] + np.array(b_r)], 1)
        var_cols = np.concatenate([ce[:, None] + np.array(a_c), cu[:, None] + np.array(b_c)], 1)
        eye_rows = np.arange(nx)  # +I on e_k in its own row block (k = 0 included)
        u_rows = nx + np.arange(2 * H)
        u_cols = nx + np.arange(2 * H)
        c_rows = nx + 2 * H + k
        c_cols = 3 * (k + 1) + 1
        rows = np.concatenate([var_rows.ravel(), eye_rows, u_rows, c_rows])
        cols = np.concatenate([var_cols.ravel(), eye_rows, u_cols, c_cols])
        vals = np.ones(len(rows))
        var_slots = np.arange(var_rows.size)
        return rows, cols, vals, var_slots

    # -- per solve -----------------------------------------------------------------------------

    def _linearise(self, yaw: np.ndarray, v: np.ndarray, w: np.ndarray) -> np.ndarray:
        """(H * 12,) values of -Abar_k, -Bbar_k for reference yaws (H+1,) and inputs (H,)."""
        H, dt = self._H, self.config.dt_s
        delta = wrap_angle(yaw[1:] - yaw[:-1])
        phi = wrap_angle(yaw[:-1] + 0.5 * dt * w - yaw[1:])  # midpoint heading in frame k+1
        cd, sd, cp, sp_ = np.cos(delta), np.sin(delta), np.cos(phi), np.sin(phi)
        vals = np.empty((H, 12))
        vals[:, 0], vals[:, 1], vals[:, 2] = -cd, -sd, dt * v * sp_
        vals[:, 3], vals[:, 4], vals[:, 5] = sd, -cd, -dt * v * cp
        vals[:, 6] = -1.0
        vals[:, 7], vals[:, 8] = -dt * cp, -dt * sp_
        vals[:, 9], vals[:, 10], vals[:, 11] = 0.5 * dt * dt * v * sp_, -0.5 * dt * dt * v * cp, -dt
        return vals.ravel()

    def _check_inputs(
        self,
        state: np.ndarray,
        reference: np.ndarray,
        v_ref: np.ndarray,
        omega_ref: np.ndarray,
        u_prev: np.ndarray | None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        H = self._H
        x = np.asarray(state, dtype=np.float64).reshape(-1)
        r = np.asarray(reference, dtype=np.float64)
        v = np.asarray(v_ref, dtype=np.float64).reshape(-1)
        w = np.asarray(omega_ref, dtype=np.float64).reshape(-1)
        if x.shape != (3,) or r.shape != (H + 1, 3) or v.shape != (H,) or w.shape != (H,):
            raise InputError(
                f"UnicycleMpc.solve expects state (3,), reference ({H + 1}, 3), v_ref ({H},), "
                f"omega_ref ({H},); got {np.shape(state)}, {np.shape(reference)}, "
                f"{np.shape(v_ref)}, {np.shape(omega_ref)}"
            )
        up = np.array([v[0], w[0]]) if u_prev is None else np.asarray(u_prev, dtype=np.float64)
        if up.shape != (2,):
            raise InputError(f"u_prev must be (v, omega), got shape {up.shape}")
        if not all(np.all(np.isfinite(a)) for a in (x, r, v, w, up)):
            raise InputError(
                "UnicycleMpc.solve: state, reference, v_ref, omega_ref and u_prev "
                "must be finite (no NaN or inf)"
            )
        return x, r, v, w, up

    def solve(
        self,
        state_xyyaw: np.ndarray,
        reference_xyyaw: np.ndarray,
        v_ref: np.ndarray,
        omega_ref: np.ndarray,
        u_prev: np.ndarray | None = None,
    ) -> MpcSolution:
        """Solve the MPC for the current state.

        Args:
            state_xyyaw: (3,) estimated (x [m], y [m], yaw [rad]) in the map frame.
            reference_xyyaw: (H+1, 3) reference poses for steps 0..H (step 0 = now), map frame.
            v_ref: (H,) reference forward speeds for steps 0..H-1, m/s.
            omega_ref: (H,) reference yaw rates for steps 0..H-1, rad/s.
            u_prev: (2,) last command (v, omega) for the rate penalty; None = (v_ref[0],
                omega_ref[0]).

        Returns:
            An :class:`MpcSolution`; ``ok`` is False (and the command zero) when the QP is
            infeasible (e.g. the corridor cannot be kept), not solved to tolerance, or the robot
            is already outside the corridor.

        Raises:
            InputError: wrong shapes or non-finite values.
        """
        t0 = time.perf_counter()
        c, H, nx = self.config, self._H, self._nx
        x, r, v, w, up = self._check_inputs(state_xyyaw, reference_xyyaw, v_ref, omega_ref, u_prev)
        dt = c.dt_s
        yaw = r[:, 2]
        # Error now, in the path frame of reference pose 0.
        d0 = x[:2] - r[0, :2]
        cy, sy = np.cos(yaw[0]), np.sin(yaw[0])
        e0 = np.array(
            [cy * d0[0] + sy * d0[1], -sy * d0[0] + cy * d0[1], wrap_angle(x[2] - yaw[0])]
        )
        if abs(e0[1]) > c.corridor_m:
            return self._failure(
                t0, f"outside corridor (|lateral| = {abs(e0[1]):.3f} m > {c.corridor_m} m)", 0
            )
        # Linearisation along the reference (vectorised over k = 0..H-1).
        self._A_vals[self._var_slots] = self._linearise(yaw, v, w)
        phi = wrap_angle(yaw[:-1] + 0.5 * dt * w - yaw[1:])
        cp, spf = np.cos(phi), np.sin(phi)
        # Residual of the reference: f(r_k, u_ref_k) - r_{k+1}, in the frame of r_{k+1}.
        dp = r[:-1, :2] - r[1:, :2]
        c1, s1 = np.cos(yaw[1:]), np.sin(yaw[1:])
        cbar = np.empty((H, 3))
        cbar[:, 0] = c1 * dp[:, 0] + s1 * dp[:, 1] + dt * v * cp
        cbar[:, 1] = -s1 * dp[:, 0] + c1 * dp[:, 1] + dt * v * spf
        cbar[:, 2] = wrap_angle(yaw[:-1] + dt * w - yaw[1:])
        lo, hi = self._l, self._u
        lo[:3] = hi[:3] = e0
        lo[3:nx] = hi[3:nx] = cbar.ravel()
        lo_u = np.stack([c.min_speed_mps - v, -c.max_omega_radps - w], 1).ravel()
        hi_u = np.stack([c.max_speed_mps - v, c.max_omega_radps - w], 1).ravel()
        lo[nx : nx + 2 * H], hi[nx : nx + 2 * H] = lo_u, hi_u
        lo[nx + 2 * H :], hi[nx + 2 * H :] = -c.corridor_m, c.corridor_m
        # Linear cost of the rate term: d_k = u_ref_k - u_ref_{k-1} (u_ref_{-1} = u_prev).
        Wt = np.asarray(c.input_rate_weights, dtype=np.float64)
        uref = np.stack([v, w], 1)
        d = np.diff(np.vstack([up, uref]), axis=0) * Wt * 2.0
        q = np.zeros(self._n)
        qu = d.copy()
        qu[:-1] -= d[1:]
        q[nx:] = qu.ravel()
        self._solver.update(q=q, l=lo, u=hi, Ax=self._A_vals[self._csc_perm])
        res = self._solver.solve(raise_error=False)
        status_val = int(res.info.status_val)
        iters = int(res.info.iter)
        if status_val not in self._ok_status or res.x is None or not np.all(np.isfinite(res.x)):
            self._solver.warm_start(x=np.zeros(self._n), y=np.zeros(len(lo)))
            return self._failure(t0, str(res.info.status), iters)
        z = np.asarray(res.x, dtype=np.float64)
        e = z[:nx].reshape(H + 1, 3)
        du = z[nx:].reshape(H, 2)
        inputs = uref + du
        inputs[:, 0] = np.clip(inputs[:, 0], c.min_speed_mps, c.max_speed_mps)
        inputs[:, 1] = np.clip(inputs[:, 1], -c.max_omega_radps, c.max_omega_radps)
        cr, sr = np.cos(yaw), np.sin(yaw)
        pred = np.empty((H + 1, 3))
        pred[:, 0] = r[:, 0] + cr * e[:, 0] - sr * e[:, 1]
        pred[:, 1] = r[:, 1] + sr * e[:, 0] + cr * e[:, 1]
        pred[:, 2] = wrap_angle(yaw + e[:, 2])
        t = time.perf_counter() - t0
        u0 = inputs[0]
        return MpcSolution(
            float(u0[0]), float(u0[1]), True, str(res.info.status), pred, inputs, t, iters
        )

    def _failure(self, t0: float, status: str, iterations: int) -> MpcSolution:
        H = self._H
        nan_x, nan_u = np.full((H + 1, 3), np.nan), np.full((H, 2), np.nan)
        t = time.perf_counter() - t0
        return MpcSolution(0.0, 0.0, False, status, nan_x, nan_u, t, iterations)
