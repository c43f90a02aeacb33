"""The finite-horizon problem of eqs. (6)-(7) on the FS error model, and its two solvers.

Problem
-------
Given the predicted error ``e_0`` at the first stage, models ``(A_i, B_i, d_i)``, the
frames ``R_i`` and the feed-forward ``a_ff,i`` of the stages ``i = 0 .. N_p - 1``:

.. math::

    \\min_{u_0..u_{N_c-1},\\,\\sigma \\ge 0}\\;
    \\sum_{i=1}^{N_p-1} e_i^\\top Q e_i + e_{N_p}^\\top P e_{N_p}
    + \\sum_{j=0}^{N_c-1} (u_j - u_{ss,j})^\\top R (u_j - u_{ss,j})
    + \\rho_2 \\sigma^2 + \\rho_1 \\sigma

subject to :math:`e_{i+1} = A_i e_i + B_i u_{\\min(i, N_c-1)} + d_i` (inputs held after
:math:`N_c`), the admissible-force polytope at every stage,
:math:`F (a_{ff,i} + g e_z + R_i u_{\\min(i,N_c-1)}) \\le h`, and, optionally, the soft
position bounds :math:`|e_{p,i}| \\le b + \\sigma`. The state term at ``i = 0`` of eq. (6) is a
constant and is dropped; the last one uses the terminal weight ``P``, the solution of the
discrete algebraic Riccati equation (``control.dare``) of the model without frame rotation
(double integrator), so that without active constraints and for that model the first move is
the infinite-horizon LQR move. The input weight acts on the deviation from
:math:`u_{ss,j} = \\arg\\min_u |B_j u + d_j|`, the input that holds the error at zero against
the affine term (zero without one; see :meth:`CondensedMPC.input_target`), so that a known
disturbance or learned :math:`d_k` is compensated without a steady-state offset; eq. (6)
penalises :math:`u` itself, which is the same when :math:`d_k = 0`.

Solvers
-------
``"daqp"``: the states are eliminated (condensing, vectorised over stages) and the QP in
``(U, σ)`` is solved by DAQP (after a check of the unconstrained optimum: when it satisfies
every constraint it is DAQP's answer, exit flag 1 after one iteration, and DAQP is not
called). ``"ipopt"``: the same problem with the states kept as variables
and the dynamics as equality constraints (multiple shooting), a CasADi Opti problem solved by
Ipopt — an independent formulation used as the reference.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import control
import daqp
import numpy as np
from scipy.linalg import lapack

from fsigc.control.fs_model import N_INPUTS, N_STATES, StageModels, double_integrator
from fsigc.control.mpc_constraints import specific_force_polytope
from fsigc.control.mpc_settings import MPCSettings

__all__ = ["DAQP_STATUS", "CondensedMPC", "MPCSolution", "QPData"]

#: DAQP exit flags (https://darnstrom.github.io/daqp/parameters).
DAQP_STATUS = {
    1: "optimal",
    2: "soft optimal",
    -1: "infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "iteration limit",
    -5: "non-convex",
    -6: "overdetermined initial active set",
}

_INF = 1e30
_dposv = lapack.dposv


def _solve3(Mr: list) -> tuple[float, float, float] | None:
    """``M^{-1} r`` for the rows ``[M | r]`` (3 x 4, any further rows ignored) by cofactors
    in Python floats (a fraction of numpy's per-call cost); ``None`` if ``M`` is singular or
    badly conditioned for this (then the caller uses ``numpy.linalg.solve``)."""
    (a, b, c, x), (d, e, f, y), (g, h, i, z) = Mr[:3]
    A, B, C = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * A + b * B + c * C
    scale = max(abs(a), abs(b), abs(c), abs(d), abs(e), abs(f), abs(g), abs(h), abs(i))
    # |det| against scale³: well below 1e-8 the cofactors lose digits; LAPACK then decides
    if not (math.isfinite(det) and abs(det) > 1e-8 * scale**3):
        return None
    return (
        (A * x + (c * h - b * i) * y + (b * f - c * e) * z) / det,
        (B * x + (a * i - c * g) * y + (c * d - a * f) * z) / det,
        (C * x + (b * g - a * h) * y + (a * e - b * d) * z) / det,
    )


_EZ = np.array([0.0, 0.0, 1.0])


def _fill_powers(P: np.ndarray, n: int) -> None:
    """``P[i] = P[1]^i`` for ``i = 2..n`` in place, by doubling (one batched product per
    doubling of the filled range)."""
    m = 1
    while m < n:
        k = min(m, n - m)
        np.matmul(P[m], P[1 : k + 1], out=P[m + 1 : m + k + 1])
        m += k


@dataclass(frozen=True)
class MPCSolution:
    """Result of one solve.

    Attributes
    ----------
    u : numpy.ndarray
        Optimal free moves, shape (N_c, 3) (NaN if the solve failed).
    ok : bool
        Whether the solver reported an optimal, finite solution.
    status : str
        Solver status in words.
    exitflag : int
        DAQP exit flag (1 optimal), or for Ipopt 1 on success and -1 otherwise.
    solve_time : float
        Wall time of the solve alone [s] (for DAQP: the check of the unconstrained optimum,
        plus the DAQP call when it is made).
    slack : float
        Slack of the soft position bounds (0 without them).
    iterations : int
        Solver iterations.
    """

    u: np.ndarray
    ok: bool
    status: str
    exitflag: int
    solve_time: float
    slack: float = 0.0
    iterations: int = 0

    @classmethod
    def _fast(cls, *values: object) -> MPCSolution:
        # the hot path: a frozen dataclass's __init__ goes through object.__setattr__ per field
        obj = object.__new__(cls)
        obj.__dict__.update(zip(_SOLUTION_FIELDS, values, strict=True))
        return obj


@dataclass(frozen=True)
class QPData:
    """The condensed QP ``min 0.5 z'Hz + f'z  s.t.  A z <= b`` with ``z = (U, [σ])``.

    Attributes
    ----------
    H, f, A, b : numpy.ndarray
        Problem data.
    free_response : numpy.ndarray
        Predicted errors with ``U = 0``, shape (N_p, 6) (stages 1..N_p).
    Gamma : numpy.ndarray
        Sensitivity of the predicted errors to ``U``, shape (N_p, 6, 3 N_c).
    """

    H: np.ndarray
    f: np.ndarray
    A: np.ndarray
    b: np.ndarray
    free_response: np.ndarray
    Gamma: np.ndarray

    @classmethod
    def _fast(cls, *values: np.ndarray) -> QPData:
        obj = object.__new__(cls)
        obj.__dict__.update(zip(_QP_FIELDS, values, strict=True))
        return obj


_SOLUTION_FIELDS = ("u", "ok", "status", "exitflag", "solve_time", "slack", "iterations")
_QP_FIELDS = ("H", "f", "A", "b", "free_response", "Gamma")


class CondensedMPC:
    """Finite-horizon MPC of eqs. (6)-(7) on the FS error model.

    Parameters
    ----------
    settings : MPCSettings
        Horizons, weights, force limits, solver.
    """

    def __init__(self, settings: MPCSettings) -> None:
        if not isinstance(settings, MPCSettings):
            raise TypeError(f"settings must be MPCSettings, got {type(settings).__name__}")
        s = settings
        self.settings = s
        self.n_p = s.horizon
        self.n_c = s.control_horizon
        n_p, n_c = self.n_p, self.n_c
        #: Index of the free move applied at each stage (held after N_c).
        self.stage_input = np.minimum(np.arange(n_p), n_c - 1)
        self.A_nom, self.B_nom = double_integrator(s.dt)
        #: Terminal weight: DARE of the non-rotating model.
        self.P = np.asarray(control.dare(self.A_nom, self.B_nom, s.Q, s.R)[0])
        #: Infinite-horizon LQR gain of the non-rotating model (the fallback's feedback).
        self.K_lqr = np.asarray(control.dlqr(self.A_nom, self.B_nom, s.Q, s.R)[0])
        self.F, self.h = specific_force_polytope(
            s.tilt_max, s.specific_force_min, s.specific_force_max, s.g, s.n_azimuth, s.n_rings
        )
        self._W = np.empty((n_p, N_STATES, N_STATES))
        self._W[:] = s.Q
        self._W[-1] = self.P
        self._W2 = 2.0 * self._W
        self._uss = np.empty((n_c, N_INPUTS))
        self._Rbar2 = 2.0 * np.kron(np.eye(n_c), s.R)
        # Index of the block of Gamma (LTI case) in the table [0, A^k B (k<N_p), cumsum].
        i = np.arange(n_p)[:, None]
        j = np.arange(n_c)[None, :]
        k = i - j
        idx = np.where(k >= 0, 1 + k, 0)
        kh = i - (n_c - 1)
        idx[:, -1:] = np.where(kh >= 0, 1 + n_p + kh, 0)
        # with N_c = N_p the held input only ever needs the first partial sum, which is the
        # first block itself: point there and skip the cumulative sum
        self._lti_cumsum = n_c < n_p
        if not self._lti_cumsum:
            idx[idx == 1 + n_p] = 1
        self._lti_index = idx
        # the same as a flat index into the table, laid out as Gamma (N_p, 6, 3 N_c)
        r = np.arange(N_STATES)[None, :, None, None]
        c = np.arange(N_INPUTS)[None, None, None, :]
        flat = idx[:, None, :, None] * (N_STATES * N_INPUTS) + r * N_INPUTS + c
        self._lti_flat = flat.reshape(n_p, N_STATES, N_INPUTS * n_c)
        kk = i - np.arange(n_p)[None, :]
        self._lti_affine_index = np.maximum(kk, 0)
        self._lti_affine_mask = (kk >= 0).astype(float)
        # a model shared by the horizon with a shared affine term (the NN-MPC's): condensed
        # with the augmented state (e, 1), A~ = [[A, d], [0, 1]], whose powers carry
        # sum_{k<i} A^k d in their last column, so the free response is one product; the
        # augmented row of every block is zero in B~ and in the weights (exact zeros)
        self._aug_ok = not self._lti_cumsum
        na = N_STATES + 1
        self._powers_aug = np.zeros((n_p + 1, na, na))
        self._powers_aug[0] = np.eye(na)
        self._powers_aug[1, -1, -1] = 1.0
        self._Bd = np.zeros((N_STATES, N_INPUTS + 1))  # [B | d] of the shared target
        self._B_aug = np.zeros((na, N_INPUTS))
        self._table_aug = np.zeros((n_p + 1, na, N_INPUTS))
        ra = np.arange(na)[None, :, None, None]
        flat_aug = idx[:, None, :, None] * (na * N_INPUTS) + ra * N_INPUTS + c
        self._aug_flat = flat_aug.reshape(n_p, na, N_INPUTS * n_c)
        self._W2_aug = np.zeros((n_p, na, na))
        self._W2_aug[:, :N_STATES, :N_STATES] = self._W2
        self._e_aug = np.zeros(na)
        self._e_aug[-1] = 1.0
        self._R2 = 2.0 * np.asarray(s.R, dtype=float)
        self._n_u = N_INPUTS * n_c
        self._soft_axes = (
            np.empty(0, dtype=int)
            if s.soft_position_bound is None
            else np.flatnonzero(np.isfinite(s.soft_position_bound))
        )
        self._soft = self._soft_axes.size > 0
        self._n_z = self._n_u + (1 if self._soft else 0)
        self._arange_p = np.arange(n_p)
        self._arange_u = np.arange(N_INPUTS)
        # work buffers of the condensing
        self._powers = np.zeros((n_p + 1, N_STATES, N_STATES))
        self._powers[0] = np.eye(N_STATES)
        self._table = np.zeros((2 * n_p + 1, N_STATES, N_INPUTS))
        width = N_STATES + self._n_u + 1
        self._inject = np.zeros((n_p, N_STATES, width))
        self._inject_cols = N_STATES + N_INPUTS * self.stage_input[:, None] + self._arange_u
        self._ltv_out = np.zeros((n_p, N_STATES, width))
        self._ltv_init = np.zeros((N_STATES, width))
        self._ltv_init[:, :N_STATES] = np.eye(N_STATES)
        # constraint rows: stage i, facet k acts on the free move stage_input[i]
        n_f = self.F.shape[0]
        m_in = n_p * n_f
        self._hg = self.h - s.g * (self.F @ _EZ)
        self._F_T = np.ascontiguousarray(self.F.T)
        self._stage_is_move = n_c == n_p
        rows = self._arange_p[:, None, None] * n_f + np.arange(n_f)[None, :, None]
        cols = N_INPUTS * self.stage_input[:, None, None] + self._arange_u[None, None, :]
        n_soft = 2 * n_p * self._soft_axes.size
        m_all = m_in + (n_soft + 1 if self._soft else 0)
        self._A_full = np.zeros((m_all, self._n_z))
        self._A_in = self._A_full[:m_in, : self._n_u]
        self._scatter = (rows * self._n_u + cols).reshape(-1)
        self._A_in_diag = self._diagonal_blocks(self._A_in, n_f) if n_c == n_p else None
        if self._soft:
            self._A_full[m_in:-1, -1] = -1.0
            self._A_full[-1, -1] = -1.0
            self._A_in = np.zeros((m_in, self._n_u))
            self._A_in_diag = self._diagonal_blocks(self._A_in, n_f) if n_c == n_p else None
            self._soft_b = np.tile(s.soft_position_bound[self._soft_axes], n_p)
            self._H_full = np.zeros((self._n_z, self._n_z))
            self._H_full[-1, -1] = 2.0 * s.slack_weight
        self._lower = np.full(m_all, -_INF)
        self._sense = np.zeros(m_all, dtype=np.int32)
        self._opti = None

    def _diagonal_blocks(self, A_in: np.ndarray, n_f: int) -> np.ndarray:
        """Writable view (N_p, n_f, 3) of the blocks stage i x move i of ``A_in``."""
        item = A_in.itemsize
        return np.lib.stride_tricks.as_strided(
            A_in,
            shape=(self.n_p, n_f, N_INPUTS),
            strides=((n_f * self._n_u + N_INPUTS) * item, self._n_u * item, item),
            writeable=True,
        )

    # ------------------------------------------------------------------ condensing
    def condense(
        self, e0: np.ndarray, models: StageModels
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Predicted errors as an affine map of the free moves.

        Parameters
        ----------
        e0 : numpy.ndarray
            Error at stage 0, shape (6,).
        models : StageModels
            One model for the horizon or one per stage.

        Returns
        -------
        free : numpy.ndarray
            Errors at stages 1..N_p with ``U = 0``, shape (N_p, 6).
        Gamma : numpy.ndarray
            ``d e_{i+1} / d U``, shape (N_p, 6, 3 N_c).
        Phi : numpy.ndarray
            ``d e_{i+1} / d e_0``, shape (N_p, 6, 6).
        """
        if models.A.ndim == 2 and models.B.ndim == 2:
            free, Gamma, Phi = self._condense_lti(e0, models)
        else:
            free, Gamma, Phi = self._condense_ltv(e0, models)
        return free, Gamma.copy(), Phi.copy()

    def _condense_lti(self, e0: np.ndarray, models: StageModels) -> tuple:
        n_p = self.n_p
        A, B = models.A, models.B
        P = self._powers
        P[1] = A
        _fill_powers(P, n_p)
        T = self._table
        np.matmul(P[:n_p], B, out=T[1 : n_p + 1])
        if self._lti_cumsum:
            np.cumsum(T[1 : n_p + 1], axis=0, out=T[n_p + 1 :])
        Gamma = T.reshape(-1)[self._lti_flat]
        Phi = P[1:]
        # as one (6 N_p x 6) matrix-vector product: the batched product is slower
        free = (P[1:].reshape(-1, N_STATES) @ e0).reshape(n_p, N_STATES)
        d = models.d
        if d is not None:
            if d.ndim == 1:
                free += np.cumsum(
                    (P[:n_p].reshape(-1, N_STATES) @ d).reshape(n_p, N_STATES), axis=0
                )
            else:
                Ad = P[self._lti_affine_index] * self._lti_affine_mask[:, :, None, None]
                free += np.einsum("ijab,jb->ia", Ad, d)
        return free, Gamma, Phi

    def _condense_ltv(self, e0: np.ndarray, models: StageModels) -> tuple:
        n_p = self.n_p
        A, B, d = models.A, models.B, models.d
        if A.ndim == 2 or B.ndim == 2 or (d is not None and d.ndim == 1):
            A, B, d = models.stacked(n_p)
        elif A.shape[0] != n_p or B.shape[0] != n_p or (d is not None and d.shape[0] != n_p):
            A, B, d = models.stacked(n_p)  # raises naming the array
        C = self._inject
        C[self._arange_p[:, None], :, self._inject_cols] = B.transpose(0, 2, 1)
        if d is None:
            C[:, :, -1] = 0.0
        else:
            C[:, :, -1] = d
        out = self._ltv_out
        np.matmul(A[0], self._ltv_init, out=out[0])
        out[0] += C[0]
        for i in range(1, n_p):
            np.matmul(A[i], out[i - 1], out=out[i])
            out[i] += C[i]
        Phi = out[:, :, :N_STATES]
        Gamma = out[:, :, N_STATES:-1]
        free = Phi @ e0 + out[:, :, -1]
        return free, Gamma, Phi

    def _hessian(self, free: np.ndarray, Gamma: np.ndarray) -> tuple:
        """``(H_u, f_u, free, Gamma)`` of the condensed cost without the input target."""
        n = self.n_p * N_STATES
        # 2 W G: scaling by 2 is exact, so this is 2 (W G) and G'(2 W G) = 2 G'W G bit for bit
        WG = np.matmul(self._W2, Gamma).reshape(n, self._n_u)
        Hu = Gamma.reshape(n, self._n_u).T @ WG
        Hu += self._Rbar2
        fu = WG.T @ free.reshape(-1)
        return Hu, fu, free, Gamma

    def _hessian_aug(self, e0: np.ndarray, models: StageModels) -> tuple:
        """:meth:`_hessian` of a shared ``(A, B, d)`` through the augmented state (N_c = N_p).

        ``free`` and ``Gamma`` are views (N_p, 6) and (N_p, 6, 3 N_c) of the augmented ones.
        """
        n_p = self.n_p
        P = self._powers_aug
        Aa = P[1]  # its last row stays (0, ..., 0, 1)
        Aa[:N_STATES, :N_STATES] = models.A
        Aa[:N_STATES, N_STATES] = models.d
        _fill_powers(P, n_p)
        Ba = self._B_aug
        Ba[:N_STATES] = models.B
        T = self._table_aug
        np.matmul(P[:n_p], Ba, out=T[1:])
        Ga = T.reshape(-1)[self._aug_flat]
        ea = self._e_aug
        ea[:N_STATES] = e0
        na = N_STATES + 1
        free_a = P[1:].reshape(-1, na) @ ea
        WG = np.matmul(self._W2_aug, Ga).reshape(n_p * na, self._n_u)
        Hu = Ga.reshape(n_p * na, self._n_u).T @ WG
        Hu += self._Rbar2
        # the augmented entries of free_a are 1 against zero rows of WG
        fu = WG.T @ free_a
        return Hu, fu, free_a.reshape(n_p, na)[:, :N_STATES], Ga[:, :N_STATES]

    def qp(
        self,
        e0: np.ndarray,
        models: StageModels,
        R_stack: np.ndarray,
        a_ff: np.ndarray,
    ) -> QPData:
        """Build the condensed QP (arrays are fresh copies).

        Parameters
        ----------
        e0 : numpy.ndarray
            Error at stage 0, shape (6,).
        models : StageModels
            Prediction models.
        R_stack : numpy.ndarray
            Frames of the stages (columns T, N, B), shape (N_p, 3, 3).
        a_ff : numpy.ndarray
            Inertial feed-forward of the stages (``a_des = a_ff + R u``), shape (N_p, 3).

        Returns
        -------
        QPData
        """
        d = self._qp(e0, models, R_stack, a_ff)
        return QPData(
            d.H.copy(),
            d.f.copy(),
            d.A.copy(),
            d.b.copy(),
            d.free_response.copy(),
            d.Gamma.copy(),
        )

    def _cost_terms(self, e0: np.ndarray, models: StageModels) -> tuple:
        """``(H_u, f_u, free, Gamma)`` of the condensed cost, input target included."""
        d = models.d
        if models.A.ndim == 2 and models.B.ndim == 2 and d is not None and d.ndim == 1:
            if self._aug_ok:
                Hu, fu, free, Gamma = self._hessian_aug(e0, models)
            else:
                Hu, fu, free, Gamma = self._hessian(*self._condense_lti(e0, models)[:2])
            # the target is the same for every move: Rbar2 @ tile(u_ss) is 2 R u_ss per move
            fu_moves = fu.reshape(self.n_c, N_INPUTS)
            fu_moves -= self._R2 @ self._shared_target(models)
        else:
            if models.A.ndim == 2 and models.B.ndim == 2:
                free, Gamma, _ = self._condense_lti(e0, models)
            else:
                free, Gamma, _ = self._condense_ltv(e0, models)
            Hu, fu, free, Gamma = self._hessian(free, Gamma)
            if d is not None:
                fu -= self._Rbar2 @ self._target_flat(models)
        return Hu, fu, free, Gamma

    def _qp(
        self, e0: np.ndarray, models: StageModels, R_stack: np.ndarray, a_ff: np.ndarray
    ) -> QPData:
        s = self.settings
        n_u = self._n_u
        Hu, fu, free, Gamma = self._cost_terms(e0, models)
        A_in = self._A_in
        b_in = self._force_rows(R_stack, a_ff)
        if not self._soft:
            return QPData._fast(Hu, fu, self._A_full, b_in, free, Gamma)
        H = self._H_full
        H[:n_u, :n_u] = Hu
        f = np.concatenate((fu, [s.slack_weight_linear]))
        ax = self._soft_axes
        Gs = Gamma[:, ax, :].reshape(-1, n_u)
        xs = free[:, ax].reshape(-1)
        m_in = A_in.shape[0]
        m_s = Gs.shape[0]
        A = self._A_full
        A[:m_in, :n_u] = A_in
        A[m_in : m_in + m_s, :n_u] = Gs
        A[m_in + m_s : m_in + 2 * m_s, :n_u] = -Gs
        b = np.concatenate((b_in, self._soft_b - xs, self._soft_b + xs, [0.0]))
        return QPData(H, f, A, b, free, Gamma)

    def _force_rows(self, R_stack: np.ndarray, a_ff: np.ndarray) -> np.ndarray:
        """Fill the force-polytope rows of the constraint matrix; return their bounds."""
        if self._A_in_diag is not None:
            np.matmul(self.F, R_stack, out=self._A_in_diag)
        else:
            self._A_in.reshape(-1)[self._scatter] = np.matmul(self.F, R_stack).reshape(-1)
        return (self._hg - a_ff @ self.F.T).reshape(-1)

    def force_constraints(
        self, R_stack: np.ndarray, a_ff: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The force-polytope rows ``A U <= b`` of the moves (fresh copies).

        Parameters
        ----------
        R_stack, a_ff
            As in :meth:`qp`.

        Returns
        -------
        A : numpy.ndarray
            Shape (N_p n_facets, 3 N_c).
        b : numpy.ndarray
            Shape (N_p n_facets,).
        """
        b = self._force_rows(R_stack, a_ff)
        return self._A_in.copy(), b.copy()

    # ------------------------------------------------------------------ solvers
    def solve_cost(
        self,
        H_u: np.ndarray,
        f_u: np.ndarray,
        R_stack: np.ndarray,
        a_ff: np.ndarray,
        *,
        unconstrained_refused: bool = False,
    ) -> MPCSolution:
        """Solve the QP with given cost terms (a compiled condensation's) by DAQP.

        Parameters
        ----------
        H_u, f_u : numpy.ndarray
            Condensed Hessian (3 N_c, 3 N_c) and gradient (3 N_c,) of the moves, as
            :meth:`qp` builds them.
        R_stack, a_ff
            As in :meth:`qp` (they give the force constraints).
        unconstrained_refused : bool, optional
            The caller already found the unconstrained optimum infeasible (or ``H_u`` not
            positive definite), as the compiled MPC step does: straight to DAQP.

        Returns
        -------
        MPCSolution

        Raises
        ------
        ValueError
            With soft bounds (their rows need the condensed prediction, not given here), or
            arrays of other shapes than these (named).
        """
        if self._soft:
            raise ValueError("solve_cost does not support soft_position_bound")
        n_u = self._n_u
        if getattr(H_u, "shape", None) != (n_u, n_u) or getattr(f_u, "shape", None) != (n_u,):
            raise ValueError(
                f"H_u and f_u must have shapes ({n_u}, {n_u}) and ({n_u},), got "
                f"{np.shape(H_u)} and {np.shape(f_u)}"
            )
        self._check_stages(R_stack, a_ff)
        t0 = time.perf_counter()
        if not unconstrained_refused:
            sol = self._unconstrained_if_feasible(H_u, f_u, R_stack, a_ff, t0)
            if sol is not None:
                return sol
        b_in = self._force_rows(R_stack, a_ff)
        return self._solve_daqp(QPData._fast(H_u, f_u, self._A_full, b_in, None, None), t0)

    def _check_stages(self, R_stack: np.ndarray, a_ff: np.ndarray) -> None:
        """``R_stack`` (N_p, 3, 3) and ``a_ff`` (N_p, 3), or a ``ValueError`` naming the field
        (the force rows and DAQP index them by these shapes)."""
        n_p = self.n_p
        if getattr(R_stack, "shape", None) != (n_p, 3, 3):
            raise ValueError(f"R_stack must have shape ({n_p}, 3, 3), got {np.shape(R_stack)}")
        if getattr(a_ff, "shape", None) != (n_p, 3):
            raise ValueError(f"a_ff must have shape ({n_p}, 3), got {np.shape(a_ff)}")

    def _unconstrained_if_feasible(
        self,
        H_u: np.ndarray,
        f_u: np.ndarray,
        R_stack: np.ndarray,
        a_ff: np.ndarray,
        t0: float,
    ) -> MPCSolution | None:
        """The unconstrained optimum when it satisfies every force constraint, else ``None``.

        DAQP starts from the empty working set: when the unconstrained optimum is feasible it
        stops there after one iteration (exit flag 1). Checking that optimum first (Cholesky
        by LAPACK) gives the same solution at a fraction of the call. The check is per stage,
        ``F (a_ff,i + R_i u_i) <= h - g F e_z``, the force rows ``A U <= b`` without building
        them (N_p small products instead of the (N_p n_facets, 3 N_c) matrix; the rows are
        built only for DAQP). No tolerance: a point on the boundary to rounding goes to DAQP.
        """
        _, x, info = _dposv(H_u, f_u)
        if info != 0:
            return None
        z = -x
        if not math.isfinite(z @ z):
            return None
        U = z.reshape(self.n_c, N_INPUTS)
        moves = U if self._stage_is_move else U[self.stage_input]
        force = np.matmul(R_stack, moves[:, :, None])[:, :, 0]
        force += a_ff
        if not (force @ self._F_T <= self._hg).all():
            return None
        return MPCSolution._fast(U, True, "optimal", 1, time.perf_counter() - t0, 0.0, 1)

    def solve(
        self,
        e0: np.ndarray,
        models: StageModels,
        R_stack: np.ndarray,
        a_ff: np.ndarray,
        solver: str | None = None,
    ) -> MPCSolution:
        """Solve the problem; never raises on solver failure (``ok`` is then ``False``).

        Parameters
        ----------
        e0, models, R_stack, a_ff
            As in :meth:`qp`.
        solver : {"daqp", "ipopt"}, optional
            Defaults to ``settings.solver``.

        Returns
        -------
        MPCSolution
        """
        solver = self.settings.solver if solver is None else solver
        self._check_stages(R_stack, a_ff)
        if solver == "daqp":
            if not self._soft:
                # the cost first: the force rows only when the unconstrained optimum violates
                # them (see _unconstrained_if_feasible)
                Hu, fu = self._cost_terms(e0, models)[:2]
                t0 = time.perf_counter()
                sol = self._unconstrained_if_feasible(Hu, fu, R_stack, a_ff, t0)
                if sol is not None:
                    return sol
                b_in = self._force_rows(R_stack, a_ff)
                return self._solve_daqp(QPData._fast(Hu, fu, self._A_full, b_in, None, None), t0)
            return self._solve_daqp(self._qp(e0, models, R_stack, a_ff))
        if solver == "ipopt":
            return self._solve_ipopt(e0, models, R_stack, a_ff)
        raise ValueError(f"solver must be 'daqp' or 'ipopt', got {solver!r}")

    def input_target(self, models: StageModels) -> np.ndarray:
        """Inputs that hold the error at zero against the affine term, ``u_ss`` per free move.

        ``u_ss,j = argmin_u |B_j u + d_j|`` (least squares) at the stage of each free move;
        the input weight acts on ``u_j - u_ss,j`` so that a known affine term (disturbance,
        learned ``d_k``) is compensated without a steady-state offset. Zero when ``d`` is
        ``None``.

        Parameters
        ----------
        models : StageModels
            Prediction models.

        Returns
        -------
        numpy.ndarray
            Shape (N_c, 3).
        """
        if models.d is None:
            return np.zeros((self.n_c, N_INPUTS))
        n_c = self.n_c
        if models.d.ndim == 1 and models.B.ndim == 2:
            return np.broadcast_to(self._shared_target(models), (n_c, N_INPUTS))
        d = models.d if models.d.ndim == 1 else models.d[:n_c]
        B = models.B if models.B.ndim == 2 else models.B[:n_c]
        BtB = np.matmul(np.swapaxes(B, -1, -2), B)
        Btd = np.matmul(np.swapaxes(B, -1, -2), d[..., None])
        u = -np.linalg.solve(BtB, Btd)[..., 0]
        return np.broadcast_to(u, (n_c, N_INPUTS))

    def _shared_target(self, models: StageModels) -> np.ndarray:
        """``u_ss`` of a model shared by the horizon (2-D ``B``, 1-D ``d``), shape (3,)."""
        Bd = self._Bd
        Bd[:, :N_INPUTS] = models.B
        Bd[:, N_INPUTS] = models.d
        # [B | d]^T [B | d] holds B^T B and B^T d: one product
        G = Bd.T @ Bd
        u = _solve3(G.tolist())
        if u is not None:
            return -np.array(u)
        return -np.linalg.solve(
            G[:N_INPUTS, :N_INPUTS], G[:N_INPUTS, N_INPUTS]
        )  # LinAlgError if singular

    def _target_flat(self, models: StageModels) -> np.ndarray:
        """``input_target(models)`` flattened to (3 N_c,)."""
        if models.d.ndim == 1 and models.B.ndim == 2:
            self._uss[:] = self._shared_target(models)
            return self._uss.reshape(-1)
        return self.input_target(models).reshape(-1)

    def _solve_daqp(self, data: QPData, t0: float | None = None) -> MPCSolution:
        """Solve ``data`` by DAQP; ``t0`` is the start of the solve when the unconstrained
        optimum was already checked (then straight to DAQP), else checked here first."""
        m, n = data.A.shape
        if data.H.shape != (n, n) or data.f.shape != (n,) or data.b.shape != (m,):
            # DAQP reads these by the sizes of A: a mismatch would read past an array
            raise ValueError(
                f"QP data of inconsistent shapes: A {data.A.shape}, b {data.b.shape}, "
                f"H {data.H.shape}, f {data.f.shape}"
            )
        if t0 is None:
            t0 = time.perf_counter()
            # with soft bounds the optimum's slack rows are part of the check: A z <= b whole
            _, x, info = _dposv(data.H, data.f)
            if info == 0:
                z = -x
                if math.isfinite(z @ z) and (data.A @ z <= data.b).all():
                    elapsed = time.perf_counter() - t0
                    u = z[: self._n_u].reshape(self.n_c, N_INPUTS)
                    slack = float(z[-1]) if self._soft else 0.0
                    return MPCSolution._fast(u, True, "optimal", 1, elapsed, slack, 1)
        x, _, exitflag, info = daqp.solve(
            data.H,
            data.f,
            data.A,
            data.b,
            self._lower,
            self._sense.copy(),
            iter_limit=self.settings.daqp_iter_limit,
        )
        elapsed = time.perf_counter() - t0
        x = np.asarray(x, dtype=float)
        # x'x is finite iff every entry is, unless it overflows: then look at the entries
        ok = (
            exitflag == 1
            and x.shape == (self._n_z,)
            and (math.isfinite(x @ x) or bool(np.isfinite(x).all()))
        )
        exitflag = int(exitflag)
        status = DAQP_STATUS.get(exitflag)
        if status is None:
            status = f"exit flag {exitflag}"
        if exitflag == 1 and not ok:
            status = "non-finite solution"
        if not ok:
            x = np.full(self._n_z, np.nan)
        u = x[: self._n_u].reshape(self.n_c, N_INPUTS)
        slack = float(x[-1]) if self._soft else 0.0
        return MPCSolution._fast(
            u, ok, status, exitflag, elapsed, slack, int(info.get("iterations", 0))
        )

    def _build_opti(self) -> None:
        s = self.settings
        n_p, n_c = self.n_p, self.n_c
        opti = ca.Opti()
        U = opti.variable(N_INPUTS, n_c)
        X = opti.variable(N_STATES, n_p + 1)
        p_e0 = opti.parameter(N_STATES)
        p_A = opti.parameter(N_STATES, N_STATES * n_p)
        p_B = opti.parameter(N_STATES, N_INPUTS * n_p)
        p_d = opti.parameter(N_STATES, n_p)
        p_R = opti.parameter(3, 3 * n_p)
        p_aff = opti.parameter(3, n_p)
        p_uss = opti.parameter(N_INPUTS, n_c)
        F = ca.DM(self.F)
        h = ca.DM(self.h)
        cost = 0
        opti.subject_to(X[:, 0] == p_e0)
        sig = opti.variable() if self._soft else None
        for i in range(n_p):
            u = U[:, int(self.stage_input[i])]
            Ai = p_A[:, N_STATES * i : N_STATES * (i + 1)]
            Bi = p_B[:, N_INPUTS * i : N_INPUTS * (i + 1)]
            Ri = p_R[:, 3 * i : 3 * (i + 1)]
            opti.subject_to(X[:, i + 1] == Ai @ X[:, i] + Bi @ u + p_d[:, i])
            force = p_aff[:, i] + ca.DM(s.g * _EZ) + Ri @ u
            opti.subject_to(F @ force <= h)
            W = ca.DM(self._W[i])
            cost = cost + ca.bilin(W, X[:, i + 1], X[:, i + 1])
            if sig is not None:
                for a in self._soft_axes:
                    b = float(s.soft_position_bound[a])
                    opti.subject_to(X[int(a), i + 1] <= b + sig)
                    opti.subject_to(-X[int(a), i + 1] <= b + sig)
        Rw = ca.DM(s.R)
        for j in range(n_c):
            du = U[:, j] - p_uss[:, j]
            cost = cost + ca.bilin(Rw, du, du)
        if sig is not None:
            opti.subject_to(sig >= 0)
            cost = cost + s.slack_weight * sig**2 + s.slack_weight_linear * sig
        opti.minimize(cost)
        opti.solver(
            "ipopt",
            {"print_time": False, "error_on_fail": True},
            {"print_level": 0, "sb": "yes", "tol": s.ipopt_tol, "max_iter": 500},
        )
        self._opti = (opti, U, sig, p_e0, p_A, p_B, p_d, p_R, p_aff, p_uss)

    def _solve_ipopt(
        self, e0: np.ndarray, models: StageModels, R_stack: np.ndarray, a_ff: np.ndarray
    ) -> MPCSolution:
        if self._opti is None:
            self._build_opti()
        opti, U, sig, p_e0, p_A, p_B, p_d, p_R, p_aff, p_uss = self._opti
        A, B, d = models.stacked(self.n_p)
        opti.set_value(p_e0, e0)
        opti.set_value(p_A, np.hstack(list(A)))
        opti.set_value(p_B, np.hstack(list(B)))
        opti.set_value(p_d, np.asarray(d).T)
        opti.set_value(p_R, np.hstack(list(R_stack)))
        opti.set_value(p_aff, np.asarray(a_ff).T)
        opti.set_value(p_uss, self.input_target(models).T)
        t0 = time.perf_counter()
        try:
            sol = opti.solve()
        except RuntimeError:
            elapsed = time.perf_counter() - t0
            stats = opti.stats()
            return MPCSolution(
                np.full((self.n_c, N_INPUTS), np.nan),
                False,
                str(stats.get("return_status", "ipopt failed")),
                -1,
                elapsed,
                0.0,
                int(stats.get("iter_count", 0)),
            )
        elapsed = time.perf_counter() - t0
        stats = sol.stats()
        u = np.asarray(sol.value(U), dtype=float).reshape(N_INPUTS, self.n_c).T
        slack = float(sol.value(sig)) if sig is not None else 0.0
        ok = bool(np.all(np.isfinite(u)))
        return MPCSolution(
            np.ascontiguousarray(u),
            ok,
            str(stats.get("return_status", "")),
            1 if ok else -1,
            elapsed,
            slack,
            int(stats.get("iter_count", 0)),
        )

    # ------------------------------------------------------------------ linear analysis
    def first_move_gain(self, models: StageModels | None = None) -> np.ndarray:
        """Unconstrained first move as a linear feedback, ``u_0 = -K e_0``.

        Parameters
        ----------
        models : StageModels, optional
            Prediction models; default the non-rotating nominal model (double integrator),
            for which ``K`` equals the infinite-horizon LQR gain when ``N_c = N_p``.

        Returns
        -------
        numpy.ndarray
            ``K``, shape (3, 6). With an affine term ``d`` the move is ``-K e_0`` plus a
            constant; without active constraints or soft bounds the MPC applies exactly this.
        """
        if models is None:
            models = StageModels(self.A_nom, self.B_nom)
        _, Gamma, Phi = self.condense(np.zeros(N_STATES), models)
        n = self.n_p * N_STATES
        G2 = Gamma.reshape(n, self._n_u)
        WG = (self._W @ Gamma).reshape(n, self._n_u)
        Hh = G2.T @ WG + 0.5 * self._Rbar2
        K_all = np.linalg.solve(Hh, WG.T @ Phi.reshape(n, N_STATES))
        return K_all[:N_INPUTS]
