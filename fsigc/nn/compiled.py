"""The IGC-NNMPC's step from the NN to the condensed cost, as one compiled kernel.

The hot path of :class:`~fsigc.nn.controller.NNModelCorrection` (one tanh hidden layer, the
default features, one correction shared by the horizon) followed by the condensation of the
corrected model, written once as CasADi expressions and compiled to C
(:mod:`fsigc.codegen`): the network, its input Jacobian (CasADi's automatic
differentiation), the corrections ``(ΔA, ΔB, d)`` of eq. (5) and the cost terms ``(H_u,
f_u)`` of :func:`fsigc.control.mpc_kernel.condensed_cost`, in one call. The network's
weights are parameters of the kernel, not constants in its code, so one build serves every
weights file of the same size.

The kernel also returns the features it fed the network; the controller checks them against
the training box and takes the numpy path (which applies the out-of-range policy) when they
leave it or when anything is not finite. Inside the (widened) box the default policy's fade
weight is exactly 1, so the kernel carries the faded correction without computing the weight:
every step with a weight below 1 is a numpy step.
"""

from __future__ import annotations

import functools
import math
import os
from typing import Any

import casadi
import numpy as np

from fsigc.codegen import CompiledFunction
from fsigc.control.fs_model import N_INPUTS, N_STATES
from fsigc.control.mpc_kernel import (
    N_WEIGHT_PARAMETERS,
    condensed_cost,
    rows_matrix,
    transport_model,
    weight_parameters,
    weight_symbols,
)
from fsigc.control.mpc_qp import CondensedMPC
from fsigc.control.mpc_step import KernelLayout

__all__ = ["NNQPKernel"]

_N_FEATURES = 15
_N_Z = 9 + 9 + 3 * 5 + N_STATES  # R0, R1 (rows), a_ff0, v, v_ref, u0, (kappa, tau, speed), e0


class _Correction:
    """What the controller's observer needs of the step's correction: its velocity rows."""

    __slots__ = ("velocity_rows",)

    def __init__(self, velocity_rows: np.ndarray) -> None:
        self.velocity_rows = velocity_rows


@functools.lru_cache(maxsize=8)
def _nn_function(n_p: int, hidden: int) -> casadi.Function:
    """The symbolic kernel of :class:`NNQPKernel` (built once per horizon and width)."""
    z = casadi.SX.sym("z", _N_Z)
    p = casadi.SX.sym("p", N_WEIGHT_PARAMETERS)
    n_net = hidden * _N_FEATURES + hidden + N_INPUTS * hidden + N_INPUTS
    q = casadi.SX.sym("q", n_net)
    Ad, Bd, Q, P, R = weight_symbols(p)
    R0 = rows_matrix(z[0:9], 3, 3)
    R1 = rows_matrix(z[9:18], 3, 3)
    aff0, v0, v_ref, u0, geo = (z[18 + 3 * i : 21 + 3 * i] for i in range(5))
    e0 = z[33:39]
    i = 0
    W1 = rows_matrix(q[i : i + hidden * _N_FEATURES], hidden, _N_FEATURES)
    i += hidden * _N_FEATURES
    B1 = q[i : i + hidden]
    i += hidden
    W2 = rows_matrix(q[i : i + N_INPUTS * hidden], N_INPUTS, hidden)
    i += N_INPUTS * hidden
    B2 = q[i : i + N_INPUTS]
    # features of the default set: FS velocity, FS command (as u and as u_prev), the
    # z-components of (T, N, B), curvature, torsion, speed
    fs_v = R0.T @ v0
    fs_u = R0.T @ u0
    feats = casadi.vertcat(fs_v, fs_u, fs_u, R0[2, :].T, geo)
    # the network's response to (e_v, du) in FS coordinates around the operating point:
    # u and u_prev move together, so their Jacobian columns add
    ev = casadi.SX.sym("ev", 3)
    du = casadi.SX.sym("du", 3)
    dev = casadi.vertcat(ev, du)
    y_at = W2 @ casadi.tanh(W1 @ (feats + casadi.vertcat(ev, du, du, casadi.SX.zeros(6))) + B1) + B2
    J = casadi.substitute(casadi.jacobian(y_at, dev), dev, casadi.SX.zeros(6))
    y = casadi.substitute(y_at, dev, casadi.SX.zeros(6))
    e_v0 = R0.T @ (v0 - v_ref)
    du0 = R0.T @ (u0 - aff0)
    M = casadi.horzcat(J, y - J @ casadi.vertcat(e_v0, du0))
    A, B = transport_model(R0, R1, Ad, Bd)
    GM = B @ M
    A = A + casadi.horzcat(casadi.SX.zeros(N_STATES, 3), GM[:, 0:3])
    B = B + GM[:, 3:6]
    d = GM[:, 6]
    H, f = condensed_cost(A, B, d, e0, Q, P, R, n_p)
    rows = casadi.reshape(GM[3:6, :].T, 21, 1)  # velocity rows, row by row
    fn = casadi.Function(f"fsigc_nnmpc_qp_n{n_p}_h{hidden}", [z, p, q], [H, f, feats, rows])
    return fn


class NNQPKernel:
    """Compiled NN correction and condensed cost of the IGC-NNMPC's shared transport model.

    Parameters
    ----------
    correction : NNModelCorrection
        The correction (one hidden layer, default features, shared: see
        :meth:`~fsigc.nn.controller.NNModelCorrection.compiled_kernel`).
    mpc : CondensedMPC
        The QP (see :func:`fsigc.control.mpc_kernel.kernel_applies`).
    out_dir : path-like, optional
        Kernel cache directory.

    Raises
    ------
    ValueError
        If the network or the QP is not of the kind the kernel reproduces.
    fsigc.codegen.KernelError
        If the kernel cannot be built or loaded.

    Attributes
    ----------
    compiled : fsigc.codegen.CompiledFunction
        The compiled function (its input and output buffers).
    H, f, features, extra : numpy.ndarray
        Its output buffers: ``H_u``, ``f_u``, the features the network was fed and the
        correction's velocity rows (3 x 7, row by row; checked finite with ``f``).
    """

    def __init__(
        self, correction: Any, mpc: CondensedMPC, out_dir: str | os.PathLike[str] | None = None
    ) -> None:
        obstacle = mpc.settings.compiled_kernel_obstacle()
        if obstacle is not None:
            raise ValueError(f"the compiled kernel does not apply: {obstacle}")
        net = correction._one_hidden()
        if net is None or not correction._fast or correction.per_stage:
            raise ValueError(
                "the compiled kernel needs one hidden layer, the default features "
                "and one correction shared by the horizon"
            )
        w1, w2 = net[0], net[2]
        hidden = w1.shape[0]
        if w1.shape != (hidden, _N_FEATURES) or w2.shape != (N_INPUTS, hidden):
            raise ValueError(f"network of shapes {w1.shape}, {w2.shape} is not 15-hidden-3")
        self.correction = correction
        self._hidden = hidden
        n_p = mpc.n_p
        self._fn = CompiledFunction(_nn_function(n_p, hidden), out_dir)
        self._z, params, self._net_params = self._fn.inputs
        params[:] = weight_parameters(mpc)
        self._net: Any = None
        self._adopt(net)
        H_out, f_out, self._feats, rows_out = self._fn.outputs
        n_u = N_INPUTS * n_p
        self._H = H_out.reshape(n_u, n_u)  # symmetric: its column-major layout is its own
        self._f = f_out
        self._rows = rows_out.reshape(3, 7)
        # what the C step around the kernel binds (fsigc.control.mpc_step)
        self.compiled, self.H, self.f = self._fn, self._H, self._f
        self.features, self.extra = self._feats, rows_out

    #: Where the kernel takes the step's quantities (see :mod:`fsigc.control.mpc_step`).
    layout = KernelLayout(
        r0=0, r1=9, aff0=18, v=21, v_ref=24, a_prev=27, geo=30, e0=33, box=True, velocity_rows=True
    )

    def box(self) -> tuple[np.ndarray, np.ndarray]:
        """The current training box ``(lo, hi)`` of the features (the model's cache)."""
        return self.correction._box()

    def usable(self) -> bool:
        """Whether the kernel still reproduces the correction (network unchanged in size, one
        correction shared by the horizon); adopts a replaced network of the same size."""
        corr = self.correction
        net = corr._one_hidden()
        return (net is self._net or self._adopt(net)) and not corr.per_stage

    def count_call(self) -> None:
        """Count a step whose kernel outputs were used (as :meth:`__call__` does)."""
        self.correction.stats["calls"] += 1

    def accept(self) -> tuple[np.ndarray, np.ndarray, _Correction]:
        """``(H_u, f_u, correction)`` of a step whose outputs passed the box and finiteness
        checks (counted as one call of the correction)."""
        self.correction.stats["calls"] += 1
        return self._H, self._f, _Correction(self._rows.copy())

    def _adopt(self, net: Any) -> bool:
        """Load the network's folded layers into the kernel; ``False`` if they do not fit."""
        if net is None or net[0].shape != (self._hidden, _N_FEATURES):
            return False
        w1, b1, w2, b2, _ = net
        self._net_params[:] = np.concatenate([np.ravel(a) for a in (w1, b1, w2, b2)])
        self._net = net
        return True

    def __call__(
        self,
        R0_rows: np.ndarray,
        R1_rows: np.ndarray,
        a_ff0: np.ndarray,
        v: np.ndarray,
        v_ref: np.ndarray,
        a_prev: np.ndarray,
        geometry: np.ndarray,
        e0: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, _Correction] | None:
        """``(H_u, f_u, correction)`` of this step, or ``None`` for the numpy path.

        ``None`` when the features leave the widened training box or a result is not
        finite: the numpy path then applies the out-of-range policy or raises its named
        error; also when the network was replaced by one of another size or the correction
        switched to one per stage. The arrays are the kernel's buffers, overwritten by the
        next call.
        """
        corr = self.correction
        net = corr._one_hidden()  # the model's cache: a new tuple when its arrays change
        if (net is not self._net and not self._adopt(net)) or corr.per_stage:
            return None
        z = self._z
        z[0:9] = R0_rows
        z[9:18] = R1_rows
        z[18:21] = a_ff0
        z[21:24] = v
        z[24:27] = v_ref
        # the master fills the delay FIFO with a_ref(0) before t = 0 and the controller
        # reports zeros before its first command: the first stage's feed-forward then
        z[27:30] = a_ff0 if not any(a_prev.tolist()) else a_prev
        z[30:33] = geometry
        z[33:39] = e0
        self._fn()
        f = self._feats
        lo, hi = corr._box()  # cached on the model; follows a changed margin
        if not ((f >= lo) & (f <= hi)).all():
            return None
        if not math.isfinite(self._f.sum() + self._rows.sum()):
            return None
        corr.stats["calls"] += 1
        return self._H, self._f, _Correction(self._rows.copy())
