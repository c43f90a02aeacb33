"""Solver-independent re-check of an LMI solution (numpy only; no cvxpy import).

Given a :class:`lmi.spec.Program` rebuilt from the inputs and the decision matrices
returned by a solver (or read from a certificate), every inequality ``sum_k T_k ≻ 0`` is
assembled in numpy and its smallest eigenvalue compared with the size of its terms:

.. math::

    \\text{relative margin} = \\frac{\\lambda_{\\min}\\big(\\sum_k T_k\\big)}
                                   {\\sum_k \\lVert T_k \\rVert_2},

so that the verdict cannot rest on round-off: with double precision the numerator of a
matrix built from terms of that size is accurate to about ``1e-15`` of the denominator.
Positive variables get the same test with ``λ_min(V)/‖V‖₂``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lmi.spec import Lmi, Program

__all__ = ["MIN_MARGIN", "CheckResult", "evaluate_lmi", "recheck"]

#: Smallest required relative margin: below it the verdict could rest on round-off (the
#: margin of a matrix assembled from terms of that size is accurate to about 1e-15), so the
#: certifiers refuse to demand less and :func:`lmi.verify_certificate` refuses to accept less.
MIN_MARGIN = 1e-12


@dataclass(frozen=True)
class CheckResult:
    """Outcome of :func:`recheck`.

    Attributes
    ----------
    passed : bool
        Every relative margin is at least the required one.
    margins : dict
        Relative margin of each LMI (``lmi:<name>``) and positive variable (``var:<name>``).
    min_margin : float
        Smallest of them.
    required : float
        The required relative margin.
    """

    passed: bool
    margins: dict[str, float]
    min_margin: float
    required: float


def evaluate_lmi(lmi: Lmi, values: dict[str, np.ndarray]) -> tuple[np.ndarray, float]:
    """Assemble ``sum_k T_k`` in numpy and return it with ``sum_k ‖T_k‖₂``.

    An overflow (huge stored matrices) gives a non-finite sum or scale, which
    :func:`recheck` counts as a failed inequality.
    """
    total = np.zeros((lmi.dim, lmi.dim))
    scale = 0.0
    with np.errstate(over="ignore", invalid="ignore"):
        for t in lmi.terms:
            if t.var is None:
                term = t.coef * t.right
            else:
                m = t.left.T @ values[t.var] @ t.right
                term = 0.5 * t.coef * (m + m.T)
            total = total + term
            scale += float(np.linalg.norm(term, 2)) if np.all(np.isfinite(term)) else np.inf
        return 0.5 * (total + total.T), scale


def _rel_min_eig(matrix: np.ndarray, scale: float) -> float:
    if not (np.all(np.isfinite(matrix)) and np.isfinite(scale)):
        return -np.inf  # overflow while assembling: nothing is proved
    lam = float(np.linalg.eigvalsh(matrix)[0])
    if scale <= 0.0:
        return -np.inf if lam <= 0 else np.inf
    return lam / scale


def recheck(program: Program, values: dict[str, np.ndarray], required: float) -> CheckResult:
    """Re-check ``values`` against ``program`` with a relative eigenvalue margin.

    Parameters
    ----------
    program : Program
        The LMIs, rebuilt from the problem inputs.
    values : dict of str to ndarray
        Decision matrices (symmetric ones are symmetrised; a missing or misshaped one fails
        the check with margin ``-inf``).
    required : float
        Required relative margin, e.g. ``1e-7``.

    Returns
    -------
    CheckResult
    """
    margins: dict[str, float] = {}
    clean: dict[str, np.ndarray] = {}
    ok_shapes = True
    for v in program.variables:
        m = values.get(v.name)
        m = None if m is None else np.asarray(m, float)
        if m is None or m.shape != (v.size, v.size) or not np.all(np.isfinite(m)):
            margins[f"var:{v.name}"] = -np.inf
            ok_shapes = False
            continue
        if v.symmetric:
            m = 0.5 * (m + m.T)
        clean[v.name] = m
        if v.positive:
            margins[f"var:{v.name}"] = _rel_min_eig(m, float(np.linalg.norm(m, 2)))
    if ok_shapes:
        for lmi in program.lmis:
            mat, scale = evaluate_lmi(lmi, clean)
            margins[f"lmi:{lmi.name}"] = _rel_min_eig(mat, scale)
    worst = min(margins.values()) if margins else -np.inf
    return CheckResult(bool(ok_shapes and worst >= required), margins, worst, required)
