"""The condensed MPC cost of the transport model, as compiled C (the real-time path).

:class:`~fsigc.control.mpc_qp.CondensedMPC` builds the condensed QP with numpy. For the
default configuration (``model="lti"``, ``discretisation="transport"``, ``N_c = N_p``, no
soft bounds) the cost terms ``(H_u, f_u)`` depend only on the first two stage frames and the
initial error, so they are written here once as CasADi expressions, generated as C and
compiled (:mod:`fsigc.codegen`). The constraints, the unconstrained pre-check and DAQP stay
as they are.

The expressions exploit the block structure that numpy's dense products cannot: with the
shared model ``e_{i+1} = A e_i + B u_i + d`` and the stage weights ``W_i`` (``Q``, and the
DARE weight ``P`` at ``N_p``),

.. math::

    S_{N_p} = P,\\quad S_m = Q + A^T S_{m+1} A, \\qquad
    H_{jk} = 2 B^T (A^T)^{k-j} S_{k+1} B + 2 R\\,\\delta_{jk} \\ (j \\le k),

    g_{N_p} = P x_{N_p},\\quad g_m = Q x_m + A^T g_{m+1}, \\qquad
    f_j = 2 B^T g_{j+1} - 2 R u_{ss}

with ``x`` the free response and ``u_ss = -(B^T B)^{-1} B^T d``: the same terms as the
numpy condensation (checked against it in the tests), in 19 251 operations for
N_p = 10 (CasADi's instruction count; the dense form took 28 194).
"""

from __future__ import annotations

import functools
import os
from typing import Any

import casadi
import numpy as np

from fsigc.codegen import CompiledFunction
from fsigc.control.fs_model import N_INPUTS, N_STATES, double_integrator
from fsigc.control.mpc_qp import CondensedMPC
from fsigc.control.mpc_settings import MAX_KERNEL_HORIZON
from fsigc.control.mpc_step import KernelLayout

__all__ = [
    "MAX_HORIZON",
    "TransportQPKernel",
    "condensed_cost",
    "kernel_applies",
    "transport_model",
]

#: Longest horizon compiled (longer ones keep the numpy condensation).
MAX_HORIZON = MAX_KERNEL_HORIZON


def kernel_applies(mpc: CondensedMPC) -> bool:
    """Whether the compiled cost reproduces ``mpc``'s QP: shared transport model, every
    stage its own move (``N_c = N_p``), no soft bounds, the DAQP path, and a horizon of at
    most :data:`MAX_HORIZON` (the generated code grows as ``N_p²``: 12 s to compile at 20,
    100 s at 30). See :meth:`MPCSettings.compiled_kernel_obstacle`.

    Returns
    -------
    bool
    """
    return mpc.settings.compiled_kernel_obstacle() is None


def rows_matrix(flat: Any, n: int, m: int) -> casadi.SX:
    """The ``n x m`` matrix whose rows are stored one after the other in ``flat``."""
    return casadi.reshape(flat, m, n).T


def transport_model(R0: Any, R1: Any, Ad: Any, Bd: Any) -> tuple[casadi.SX, casadi.SX]:
    """``(diag(Ω, Ω) A_d, diag(Ω, Ω) B_d)`` with ``Ω = R_1^T R_0`` (the first stage's model).

    Returns
    -------
    tuple of casadi.SX
        Shapes (6, 6) and (6, 3).
    """
    om = R1.T @ R0
    zero = casadi.SX.zeros(3, 3)
    Dm = casadi.vertcat(casadi.horzcat(om, zero), casadi.horzcat(zero, om))
    return Dm @ Ad, Dm @ Bd


def _upper_mirrored(B: Any, Y: Any) -> casadi.SX:
    """``B^T Y`` when it is symmetric (``Y = S B``, ``S`` symmetric): each entry of the upper
    triangle computed once and mirrored."""
    n = B.shape[1]
    out = casadi.SX.zeros(n, n)
    for i in range(n):
        for j in range(i, n):
            out[i, j] = casadi.dot(B[:, i], Y[:, j])
            out[j, i] = out[i, j]
    return out


def condensed_cost(
    A: Any, B: Any, d: Any, e0: Any, Q: Any, P: Any, R: Any, n_p: int
) -> tuple[casadi.SX, casadi.SX]:
    """The condensed cost terms ``(H_u, f_u)`` of the shared model over ``n_p`` moves.

    Parameters
    ----------
    A, B : casadi.SX
        Shared model, (6, 6) and (6, 3).
    d : casadi.SX or None
        Shared affine term (6,); ``None`` for none (then no input target either).
    e0 : casadi.SX
        Initial error (6,).
    Q, P, R : casadi.SX
        Stage, terminal and input weights.
    n_p : int
        Horizon (= control horizon).

    Returns
    -------
    H_u : casadi.SX
        ``(3 n_p, 3 n_p)``, symmetric.
    f_u : casadi.SX
        ``(3 n_p,)``.
    """
    x = [e0]
    for _ in range(n_p):
        x.append(A @ x[-1] if d is None else A @ x[-1] + d)
    S: list[Any] = [None] * (n_p + 1)
    g: list[Any] = [None] * (n_p + 1)
    S[n_p], g[n_p] = P, P @ x[n_p]
    for m in range(n_p - 1, 0, -1):
        S[m] = Q + _upper_mirrored(A, S[m + 1] @ A)  # A^T S A, exactly symmetric
        g[m] = Q @ x[m] + A.T @ g[m + 1]
    target = None if d is None else 2 * (R @ casadi.solve(B.T @ B, B.T @ d))
    # C[m] = B^T (A^T)^m, so that H_jk = 2 C[k-j] S_{k+1} B: one 3x6x3 product per block
    C = [B.T]
    for _ in range(1, n_p):
        C.append(C[-1] @ A.T)
    n = N_INPUTS
    H = casadi.SX.zeros(n * n_p, n * n_p)
    f = casadi.SX.zeros(n * n_p, 1)
    for k in range(n_p):
        Y = S[k + 1] @ B
        # B^T S B from its upper triangle: H is then exactly symmetric (read either way)
        H[n * k : n * k + n, n * k : n * k + n] = 2 * _upper_mirrored(B, Y) + 2 * R
        for j in range(k):
            block = 2 * (C[k - j] @ Y)
            H[n * j : n * j + n, n * k : n * k + n] = block
            H[n * k : n * k + n, n * j : n * j + n] = block.T
        f[n * k : n * k + n] = 2 * (B.T @ g[k + 1])
        if target is not None:
            f[n * k : n * k + n] += target  # the weight acts on u - u_ss, u_ss = -(B'B)^-1 B'd
    return H, f


def weight_parameters(mpc: CondensedMPC) -> np.ndarray:
    """``[A_d, B_d, Q, P, R]`` row by row: the parameter vector of the compiled kernels."""
    s = mpc.settings
    Ad, Bd = double_integrator(s.dt)
    return np.concatenate([np.ravel(a) for a in (Ad, Bd, s.Q, mpc.P, s.R)])


def weight_symbols(p: casadi.SX) -> tuple[casadi.SX, ...]:
    """``(A_d, B_d, Q, P, R)`` from the parameter vector of :func:`weight_parameters`."""
    shapes = ((N_STATES, N_STATES), (N_STATES, N_INPUTS), (6, 6), (6, 6), (3, 3))
    out, i = [], 0
    for n, m in shapes:
        out.append(rows_matrix(p[i : i + n * m], n, m))
        i += n * m
    return tuple(out)


N_WEIGHT_PARAMETERS = 36 + 18 + 36 + 36 + 9


@functools.lru_cache(maxsize=8)
def _transport_function(n_p: int) -> casadi.Function:
    """The symbolic kernel of :class:`TransportQPKernel` (built once per horizon)."""
    z = casadi.SX.sym("z", 9 + 9 + N_STATES)  # R0, R1 (rows), e0
    p = casadi.SX.sym("p", N_WEIGHT_PARAMETERS)
    Ad, Bd, Q, P, R = weight_symbols(p)
    A, B = transport_model(rows_matrix(z[0:9], 3, 3), rows_matrix(z[9:18], 3, 3), Ad, Bd)
    H, f = condensed_cost(A, B, None, z[18:24], Q, P, R, n_p)
    return casadi.Function(f"fsigc_transport_qp_n{n_p}", [z, p], [H, f])


class TransportQPKernel:
    """Compiled ``(H_u, f_u)`` of the IGC-MPC's transport model (no learned correction).

    Parameters
    ----------
    mpc : CondensedMPC
        The QP whose cost terms are reproduced (see :func:`kernel_applies`).
    out_dir : path-like, optional
        Kernel cache directory.

    Raises
    ------
    ValueError
        If :func:`kernel_applies` is false for ``mpc``.
    fsigc.codegen.KernelError
        If the kernel cannot be built or loaded.

    Attributes
    ----------
    compiled : fsigc.codegen.CompiledFunction
        The compiled function (its input and output buffers).
    H, f : numpy.ndarray
        Its output buffers of ``H_u`` and ``f_u``.
    """

    def __init__(self, mpc: CondensedMPC, out_dir: str | os.PathLike[str] | None = None) -> None:
        obstacle = mpc.settings.compiled_kernel_obstacle()
        if obstacle is not None:
            raise ValueError(f"the compiled kernel does not apply: {obstacle}")
        n_p = mpc.n_p
        self._fn = CompiledFunction(_transport_function(n_p), out_dir)
        self._z, params = self._fn.inputs
        params[:] = weight_parameters(mpc)
        H_out, f_out = self._fn.outputs
        n_u = N_INPUTS * n_p
        self._H = H_out.reshape(n_u, n_u)  # symmetric: its column-major layout is its own
        self._f = f_out
        # what the C step around the kernel binds (fsigc.control.mpc_step)
        self.compiled, self.H, self.f = self._fn, self._H, self._f

    #: Where the kernel takes the step's quantities (see :mod:`fsigc.control.mpc_step`).
    layout = KernelLayout(r0=0, r1=9, e0=18)

    def __call__(
        self, R0_rows: np.ndarray, R1_rows: np.ndarray, e0: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(H_u, f_u)`` for the stage frames (rows of ``R_0``, ``R_1``, 9 each) and ``e0``.

        The arrays are the kernel's buffers, overwritten by the next call.
        """
        z = self._z
        z[0:9] = R0_rows
        z[9:18] = R1_rows
        z[18:24] = e0
        self._fn()
        return self._H, self._f
