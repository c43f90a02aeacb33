"""Size of an LMI program's SDP, estimated before cvxpy builds it (numpy only).

The solver (Clarabel, an interior-point method) factorises at every iteration a KKT
matrix of dimension ``K`` = the scalar decision variables plus ``d(d+1)/2`` for every
``d x d`` matrix inequality (each PSD cone contributes a dense ``d(d+1)/2`` block, which
fills the factor in), so its memory grows as ``K²``: ``K`` grows as ``n²`` and the memory as
``n⁴`` in the state dimension. :func:`estimate_size` counts the variables, the blocks and
``K`` from the :class:`lmi.spec.Program`, and the coefficients of the linear maps
(``nnz(L) nnz(R)`` for a term ``sym(L^T V R)``) for information;
:func:`check_size` refuses a program whose estimate exceeds a limit, before anything large
is allocated.

Memory model ``BASE_BYTES + BYTES_PER_KKT_ENTRY * K²``, fitted to the peak resident memory
of compiling and solving (cvxpy + Clarabel, less the interpreter's) on this project's
criteria (measured on a 2-core machine): Wirtinger interval ``n`` = 4, 6, 8, 10 gave 33,
123, 288, 842 MiB (model: 66, 147, 362, 810), Jensen interval ``n`` = 8, 16 gave 72, 301
(62, 308), Bessel–Legendre-3 ``n`` = 8 gave 165 (98), delay-independent ``n`` = 16 gave
79 (60): within a factor of two. On that model the Wirtinger interval criterion at
``n = 60`` needs about 1 TB.

:func:`check_states` refuses before the numpy program itself is built (its dense selector
matrices grow as ``n²``): every criterion has an ``n x n`` (or larger) symmetric ``P``, its
positivity and an LMI of dimension at least ``n``, so ``K >= 3 n(n+1)/2``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lmi.errors import ProblemTooLargeError
from lmi.spec import Program

__all__ = [
    "BYTES_PER_KKT_ENTRY",
    "DEFAULT_MEMORY_LIMIT",
    "SdpSize",
    "check_size",
    "check_states",
    "estimate_size",
]

#: Default limit on the estimated memory of one SDP, in bytes (4 GiB).
DEFAULT_MEMORY_LIMIT = 4 * 2**30
#: Bytes per entry of the squared KKT dimension (fitted, see the module docstring).
BYTES_PER_KKT_ENTRY = 14
#: Fixed cost: cvxpy's import and objects, the solver's workspace.
BASE_BYTES = 48 * 2**20


@dataclass(frozen=True)
class SdpSize:
    """Estimated size of a program's SDP.

    Attributes
    ----------
    scalar_variables : int
        Scalar decision variables (``k(k+1)/2`` per symmetric ``k x k`` matrix, ``k^2`` per
        full one, plus the margin ``t``).
    lmi_dims : tuple of int
        Dimension of every matrix inequality, the LMIs and the positivity of the Lyapunov
        matrices.
    coefficients : int
        Nonzero coefficients of the linear maps from the variables to the LMIs.
    kkt_dimension : int
        ``scalar_variables + sum(d (d + 1) / 2)`` over ``lmi_dims``.
    bytes : int
        Estimated peak memory of compiling and solving it.
    """

    scalar_variables: int
    lmi_dims: tuple[int, ...]
    coefficients: int
    kkt_dimension: int
    bytes: int

    def describe(self) -> str:
        """One line: variables, LMI blocks, coefficients, memory."""
        dims = sorted(self.lmi_dims, reverse=True)
        shown = ", ".join(str(d) for d in dims[:6]) + (", ..." if len(dims) > 6 else "")
        return (
            f"{self.scalar_variables} scalar variables, {len(dims)} LMI blocks of dimension "
            f"{shown}, {self.coefficients:.3g} coefficients, KKT dimension "
            f"{self.kkt_dimension}, estimated memory {self.bytes / 2**30:.3g} GiB"
        )


def estimate_size(program: Program) -> SdpSize:
    """Estimate the SDP size of ``program`` (counts nonzeros; builds nothing large).

    Parameters
    ----------
    program : Program

    Returns
    -------
    SdpSize
    """
    scalars = 1
    dims = []
    for v in program.variables:
        scalars += v.size * (v.size + 1) // 2 if v.symmetric else v.size**2
        if v.positive:
            dims.append(v.size)
    coefficients = 0
    for v in program.variables:
        if v.positive:
            coefficients += 2 * v.size**2  # t I <= V <= I
    for lmi in program.lmis:
        dims.append(lmi.dim)
        coefficients += lmi.dim  # - t I
        for t in lmi.terms:
            if t.var is None:
                coefficients += int(np.count_nonzero(t.right))
            else:
                coefficients += 2 * int(np.count_nonzero(t.left)) * int(np.count_nonzero(t.right))
    kkt = scalars + sum(d * (d + 1) // 2 for d in dims)
    memory = BASE_BYTES + BYTES_PER_KKT_ENTRY * kkt**2
    return SdpSize(scalars, tuple(dims), coefficients, kkt, int(memory))


def _limit(memory_limit: float | None) -> float:
    if memory_limit is None:
        return math.inf
    if isinstance(memory_limit, bool) or not isinstance(memory_limit, int | float):
        raise ProblemTooLargeError("memory_limit", f"expected bytes or None, got {memory_limit!r}")
    if not memory_limit > 0:  # NaN too
        raise ProblemTooLargeError("memory_limit", f"must be positive, got {memory_limit!r}")
    return float(memory_limit)


def check_states(A: np.ndarray, memory_limit: float | None = DEFAULT_MEMORY_LIMIT) -> None:
    """Refuse, before the program is built, a system whose SDP must exceed ``memory_limit``.

    Parameters
    ----------
    A : numpy.ndarray, shape (n, n)
        The system's state matrix.
    memory_limit : float or None
        Bytes; None for no limit.

    Raises
    ------
    ProblemTooLargeError
        Field ``memory_limit``: the estimate at the lower bound ``K = 3 n(n+1)/2`` (module
        docstring) already exceeds the limit.
    """
    limit = _limit(memory_limit)
    n = int(A.shape[0])
    low = BASE_BYTES + BYTES_PER_KKT_ENTRY * (3 * n * (n + 1) // 2) ** 2
    if low > limit:
        raise ProblemTooLargeError(
            "memory_limit",
            f"n = {n} states: the SDP needs at least {low / 2**30:.3g} GiB (estimate) > limit "
            f"{limit / 2**30:.3g} GiB (raise memory_limit; fsigc-lmi: --memory-limit GIB)",
        )


def check_size(program: Program, memory_limit: float | None = DEFAULT_MEMORY_LIMIT) -> SdpSize:
    """Estimate ``program``'s SDP and refuse it if the estimate exceeds ``memory_limit``.

    Parameters
    ----------
    program : Program
    memory_limit : float or None
        Bytes; None for no limit. Default :data:`DEFAULT_MEMORY_LIMIT`.

    Returns
    -------
    SdpSize

    Raises
    ------
    ProblemTooLargeError
        The estimate exceeds the limit (field ``memory_limit``; the message gives the
        estimate).
    """
    limit = _limit(memory_limit)
    size = estimate_size(program)
    if size.bytes > limit:
        raise ProblemTooLargeError(
            "memory_limit",
            f"the {program.criterion} SDP is too large: {size.describe()} > limit "
            f"{limit / 2**30:.3g} GiB (raise memory_limit; fsigc-lmi: --memory-limit GIB)",
        )
    return size
