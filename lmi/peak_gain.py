"""Verified peak-to-peak (l-infinity, Euclidean per step) gain of a stable discrete LTI system.

For :math:`x_{k+1} = A x_k + E w_k`, :math:`y_k = C x_k` with :math:`\\rho(A) < 1`,

.. math::

    g = \\sum_{j \\ge 0} \\lVert C A^j E \\rVert_2

bounds :math:`\\sup_k \\lVert y_k \\rVert / \\sup_k \\lVert w_k \\rVert` from :math:`x_0 = 0`
(:math:`y_k = \\sum_j C A^j E w_{k-1-j}`, triangle inequality) and, since the free response
decays, it is the ultimate bound per unit input from any :math:`x_0`. With one input and one
output it is the exact induced gain (the l1 norm of the impulse response), hence never above
another valid bound such as an invariant ellipsoid's output peak; with several it is an upper
bound (attained up to the triangle inequality over the terms).

The first ``K`` terms are computed (matrix products, SVD norms); the tail is bounded with a
certified contraction: a :math:`P \\succ 0` with :math:`A^T P A \\preceq \\lambda^2 P`,
:math:`\\lambda < 1`, gives :math:`\\lVert P^{1/2} A P^{-1/2} \\rVert_2 \\le \\lambda`, hence

.. math::

    \\sum_{j \\ge K} \\lVert C A^j E \\rVert_2 \\le
    \\lVert C P^{-1/2} \\rVert_2 \\, \\lVert P^{1/2} A^K E \\rVert_2 / (1 - \\lambda).

``P`` solves the Lyapunov equation :math:`(A/\\lambda)^T P (A/\\lambda) - P = -I` (scipy), with
:math:`\\lambda = (1 + \\rho(A))/2`; no SDP. :func:`gain_bound` evaluates the bound from
``(A, E, C, P, λ, K)`` with outward rounding, and is what ``fsigc-lmi check`` runs (via
:func:`check_peak_gain`): it re-checks ``P ≻ 0`` and the contraction by eigenvalues with a
relative margin, recomputes the ``K`` terms, and adds an a-priori bound on the round-off of
the recursion :math:`\\hat X_{j+1} = fl(A \\hat X_j)`. With :math:`\\delta_j` the rounding
error of step ``j`` (:math:`\\lVert\\delta_j\\rVert_2 \\le \\gamma_n \\lVert |A| \\rVert_2
\\lVert \\hat X_j \\rVert_F`, :math:`\\gamma_n = nu/(1-nu)`) and :math:`D = \\sum_j
\\lVert\\delta_j\\rVert`, the computed terms miss at most
:math:`D \\sum_l \\lVert C A^l \\rVert \\le D\\, c_P \\lVert P^{1/2} \\rVert / (1-\\lambda)`
in total and the tail's :math:`\\lVert P^{1/2} A^K E \\rVert` at most
:math:`\\lVert P^{1/2}\\rVert D`. SVD norms and eigenvalues are inflated by
:data:`NORM_RTOL` (far above LAPACK's error for these sizes), sums are exactly rounded
(:func:`math.fsum`) and rounded up.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from scipy import linalg

from lmi.certificate import Certificate, Verdict
from lmi.certify import DEFAULT_MARGIN, versions
from lmi.check import MIN_MARGIN
from lmi.errors import CertificateError, LmiInputError, UnstableSystemError
from lmi.peak import peak_bound
from lmi.system import Delay, DelaySystem

__all__ = [
    "CRITERION",
    "KIND",
    "MAX_TERMS",
    "NORM_RTOL",
    "check_peak_gain",
    "gain_bound",
    "peak_gain",
]

#: Certificate ``kind`` and ``criterion`` of a peak-to-peak gain bound.
KIND = "peak-gain"
CRITERION = "impulse-response-sum"
#: Relative inflation of every computed 2-norm and eigenvalue (LAPACK: about p(n) eps).
NORM_RTOL = 1e-10
#: Most terms a certificate may ask the checker to recompute.
MAX_TERMS = 2_000_000
#: Stated gain >= recomputed (1 - GAIN_RTOL).
GAIN_RTOL = 1e-12
_EPS = float(np.finfo(float).eps)
_CHUNK = 4096
#: What a peak-gain certificate states in words (checked verbatim: they are claims too).
NORM = "Euclidean per step on w and y"
STATEMENT = (
    "sup_k ||y_k|| <= gain * sup_k ||w_k|| from x0 = 0; "
    "limsup ||y_k|| <= gain * sup ||w|| from any x0"
)
#: Stored diagnostics (partial sum, tail, rounding, ...) agree with the recomputed ones to this.
DIAG_RTOL = 1e-9


def _up(x: float) -> float:
    return math.nextafter(x, math.inf)


def _gamma(n: int) -> float:
    """Higham's gamma_n = n u / (1 - n u), u = eps / 2: the error factor of a length-n dot."""
    nu = n * _EPS / 2.0
    return nu / (1.0 - nu)


def _rel_min_eig(M: np.ndarray, scale: float) -> float:
    return float(np.linalg.eigvalsh(0.5 * (M + M.T))[0]) / scale


def contraction_margins(A: np.ndarray, P: np.ndarray, lam: float) -> dict[str, float]:
    """Relative margins of ``P ≻ 0`` and of ``λ² P - Aᵀ P A ≻ 0`` (λ_min over the terms' norms).

    Parameters
    ----------
    A, P : numpy.ndarray, shape (n, n)
    lam : float

    Returns
    -------
    dict
        ``P`` and ``contraction``.
    """
    P = 0.5 * (P + P.T)
    APA = A.T @ P @ A
    p_norm = float(np.linalg.norm(P, 2))
    scale = lam**2 * p_norm + float(np.linalg.norm(APA, 2))
    return {"P": _rel_min_eig(P, p_norm), "contraction": _rel_min_eig(lam**2 * P - APA, scale)}


def _p_half_norm(P: np.ndarray, X: np.ndarray) -> float:
    """Upper bound on ``||P^{1/2} X||_2 = sqrt(λ_max(Xᵀ P X))`` including its round-off."""
    n = P.shape[0]
    M = X.T @ P @ X
    lam = float(np.linalg.eigvalsh(0.5 * (M + M.T))[-1])
    # |fl(X'PX) - X'PX| <= gamma_2n |X|'|P||X| elementwise; its Frobenius norm bounds the shift
    err = _gamma(2 * n) * float(np.linalg.norm(np.abs(X).T @ np.abs(P) @ np.abs(X)))
    return _up(math.sqrt(max(lam, 0.0) * (1.0 + NORM_RTOL) + err * (1.0 + NORM_RTOL)))


def _terms(
    A: np.ndarray, E: np.ndarray, C: np.ndarray, K: int
) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """Computed ``||C X_j||_2``, rows' ``||c_i X_j||_2``, ``sum_j ||X_j||_F`` (j < K), ``X_K``."""
    norms = np.empty(K)
    rows = np.empty((K, C.shape[0]))
    frob = []
    X = E.copy()
    j = 0
    while j < K:
        m = min(_CHUNK, K - j)
        stack = np.empty((m, *E.shape))
        for i in range(m):
            stack[i] = X
            X = A @ X
        CX = C @ stack
        norms[j : j + m] = np.linalg.norm(CX, 2, axis=(1, 2))
        rows[j : j + m] = np.linalg.norm(CX, axis=2)  # the same products, row by row
        frob.append(np.linalg.norm(stack, axis=(1, 2)))
        j += m
    return norms, rows, math.fsum(np.concatenate(frob).tolist()), X


def _assemble(norms: np.ndarray, C: np.ndarray, P: np.ndarray, n: int, frob_sum: float,
              D: float, p_half: float, x_part: float, inv: float) -> dict[str, float]:  # fmt: skip
    """The bound for output rows ``C`` from their computed terms, every step rounded up.

    ``D`` (the recursion's round-off), ``p_half`` (``||P^{1/2}||``), ``x_part``
    (``||P^{1/2} X_K||``) and ``inv`` (``1 / (1 - lam)``) do not depend on ``C``; the terms
    of a subset of the rows (one output) get the same allowances with that subset's norms.
    """
    c_p = peak_bound(P, C)  # ||C P^{-1/2}||, round-off safe
    abs_c = float(np.linalg.norm(np.abs(C), 2)) * (1.0 + NORM_RTOL)
    gain_i = _up(_up(c_p * p_half) * inv)  # >= sum_l ||C A^l||
    rounding = _up(D * gain_i * (1.0 + 4.0 * _EPS))
    # the computed terms: SVD inflation, the C X_j products' rounding, the recursion's error
    s = _up(math.fsum(norms.tolist()) * (1.0 + NORM_RTOL) * (1.0 + 2.0 * _EPS))
    prod = _up(_gamma(n) * abs_c * frob_sum * (1.0 + 4.0 * _EPS))
    partial = _up(_up(s + prod) + rounding)
    tail = _up(_up(c_p * _up(x_part + _up(p_half * D))) * inv)
    return {"gain": _up(partial + tail), "partial": partial, "tail": tail,
            "rounding": _up(rounding + _up(prod + _up(p_half * D))),
            "computed_terms_sum": float(math.fsum(norms.tolist()))}  # fmt: skip


def gain_bound(A: Any, E: Any, C: Any, P: Any, lam: float, K: int,
               margin: float = DEFAULT_MARGIN) -> dict[str, Any]:  # fmt: skip
    """The peak-gain bound from ``(A, E, C, P, λ, K)``, every step rounded outward.

    Parameters
    ----------
    A : array_like, shape (n, n)
    E : array_like, shape (n, q)
    C : array_like, shape (m, n)
    P : array_like, shape (n, n)
        Contraction certificate: ``P ≻ 0`` and ``Aᵀ P A ⪯ λ² P``.
    lam : float
        Contraction rate in (0, 1).
    K : int
        Number of impulse-response terms computed, in ``[1, MAX_TERMS]``.
    margin : float
        Relative eigenvalue margin demanded of both inequalities.

    Returns
    -------
    dict
        ``gain`` (the bound), ``partial`` (computed terms incl. their round-off allowance),
        ``tail``, ``rounding`` (the recursion's round-off allowance, in ``partial`` and
        ``tail``), ``margins``, ``output_gains`` (per output row ``c_i``, the same bound on
        :math:`\\sum_j \\lVert c_i A^j E \\rVert_2`, i.e. on ``sup |y_i| / sup ||w||``).

    Raises
    ------
    CertificateError
        ``P`` misshaped, not positive definite or not contracting with the margin (field
        ``matrices.P`` / ``margins.contraction``), ``lam`` or ``K`` out of range.
    """
    A, E, C = (np.asarray(M, dtype=float) for M in (A, E, C))
    n = A.shape[0]
    P = np.asarray(P, dtype=float)
    if P.shape != (n, n) or not np.all(np.isfinite(P)):
        raise CertificateError("matrices.P", f"expected a finite {n}x{n} matrix")
    if not (isinstance(lam, float) and math.isfinite(lam) and 0.0 < lam < 1.0):
        raise CertificateError("parameters.lam", f"must lie in (0, 1), got {lam!r}")
    if isinstance(K, bool) or not isinstance(K, int) or not 1 <= K <= MAX_TERMS:
        raise CertificateError("parameters.terms", f"must be an integer in [1, {MAX_TERMS}]")
    P = 0.5 * (P + P.T)
    margins = contraction_margins(A, P, lam)
    if not margins["P"] >= margin:
        raise CertificateError("matrices.P", f"not positive definite with relative margin "
                               f"{margin:.1e} (got {margins['P']:.3e})")  # fmt: skip
    if not margins["contraction"] >= margin:
        raise CertificateError(
            "margins.contraction",
            f"lam^2 P - A' P A has relative margin {margins['contraction']:.3e} < {margin:.1e}: "
            f"P does not certify the contraction rate {lam!r}",
        )
    norms, rows, frob_sum, XK = _terms(A, E, C, K)
    p_half = _up(math.sqrt(float(np.linalg.eigvalsh(P)[-1]) * (1.0 + NORM_RTOL)))
    inv = _up(1.0 / ((1.0 - lam) * (1.0 - 2.0 * _EPS)))  # >= 1 / (1 - lam)
    g_n = _gamma(n) * (1.0 + NORM_RTOL)
    abs_a = float(np.linalg.norm(np.abs(A), 2)) * (1.0 + NORM_RTOL)
    D = _up(g_n * abs_a * frob_sum * (1.0 + 4.0 * _EPS))  # sum of ||delta_j|| (recursion)
    x_part = _p_half_norm(P, XK)
    common = (P, n, frob_sum, D, p_half, x_part, inv)
    res: dict[str, Any] = _assemble(norms, C, *common)
    # per output i: the same bound for the single row c_i (|y_i| <= sum_j ||c_i A^j E|| sup||w||)
    res["output_gains"] = [_assemble(rows[:, i], C[i : i + 1], *common)["gain"]
                           for i in range(C.shape[0])]  # fmt: skip
    res["margins"] = margins
    return res


def _choose_terms(A: np.ndarray, E: np.ndarray, C: np.ndarray, P: np.ndarray, lam: float,
                  tail_rtol: float, max_terms: int) -> int:  # fmt: skip
    """Smallest multiple of the chunk with estimated tail <= tail_rtol * partial sum."""
    c_p = math.sqrt(float(np.linalg.eigvalsh(C @ np.linalg.solve(P, C.T))[-1]))
    X, total, K = E.copy(), 0.0, 0
    while K < max_terms:
        for _ in range(min(256, max_terms - K)):
            total += float(np.linalg.norm(C @ X, 2))
            X = A @ X
            K += 1
        M = X.T @ P @ X
        tail = c_p * math.sqrt(max(float(np.linalg.eigvalsh(0.5 * (M + M.T))[-1]), 0.0))
        if tail / (1.0 - lam) <= tail_rtol * total:
            break
    return K


def peak_gain(
    A: Any,
    E: Any,
    C: Any = None,
    *,
    tail_rtol: float = 1e-4,
    margin: float = DEFAULT_MARGIN,
    max_terms: int = 1_000_000,
    name: str = "",
) -> Certificate:
    """Certificate of an upper bound on the peak-to-peak gain ``sum_j ||C A^j E||_2``.

    Parameters
    ----------
    A : array_like, shape (n, n)
        Discrete-time state matrix, Schur stable.
    E : array_like, shape (n, q)
        Input matrix.
    C : array_like, shape (m, n), optional
        Output rows (identity if None).
    tail_rtol : float
        Terms are added until the estimated tail is at most this fraction of their sum.
    margin : float
        Relative eigenvalue margin of ``P ≻ 0`` and of the contraction.
    max_terms : int
        Cap on the computed terms (the bound stays valid, the tail larger).
    name : str
        Label copied into the system.

    Returns
    -------
    Certificate
        ``kind="peak-gain"``; ``bounds["gain"]`` is :func:`gain_bound` (what the checker
        recomputes), with ``output_gains`` (per output, also recomputed), ``partial``,
        ``tail``, ``rounding``, ``tail_fraction``, ``spectral_radius``. INCONCLUSIVE (gain
        ``inf``) when the Lyapunov solution does not pass the contraction re-check.

    Raises
    ------
    LmiInputError
        Malformed matrices (field ``A``, ``E``, ``C``), ``tail_rtol``, ``margin`` or
        ``max_terms`` out of range.
    UnstableSystemError
        ``rho(A) >= 1 - margin`` (field ``A``): the gain is infinite or not certifiable.
    """
    system = DelaySystem(A=A, E=E, C=C, domain="discrete", name=name)
    if system.E is None:
        raise LmiInputError("E", "the peak gain needs the input matrix E")
    for fld, v in (("tail_rtol", tail_rtol), ("margin", margin)):
        if isinstance(v, bool) or not isinstance(v, int | float) or not 0 < v < 1:
            raise LmiInputError(fld, f"must lie in (0, 1), got {v!r}")
    if margin < MIN_MARGIN:
        raise LmiInputError("margin", f"must be at least {MIN_MARGIN:g} (what the checker "
                            f"accepts), got {margin!r}")  # fmt: skip
    if (
        isinstance(max_terms, bool)
        or not isinstance(max_terms, int)
        or not 1 <= max_terms <= MAX_TERMS
    ):
        raise LmiInputError("max_terms", f"must be an integer in [1, {MAX_TERMS}]")
    A, E = system.A, system.E
    Cm = np.eye(system.n) if system.C is None else system.C
    rho = float(np.max(np.abs(np.linalg.eigvals(A))))
    if not rho < 1.0 - margin:
        raise UnstableSystemError(
            "A", f"spectral radius rho(A) = {rho:.12g} is not below 1 - {margin:g}: the "
            "peak-to-peak gain is infinite (or too close to it to certify)"
        )  # fmt: skip
    t0 = time.perf_counter()
    lam = 0.5 * (1.0 + rho)
    a = A / lam
    P = linalg.solve_discrete_lyapunov(a.T, np.eye(system.n))  # a' P a - P = -I
    P = 0.5 * (P + P.T)
    t_solve = time.perf_counter() - t0
    base = dict(kind=KIND, system=system.to_dict(), delay=Delay.constant(0).to_dict(),
                criterion=CRITERION, required_margin=float(margin),
                versions=versions())  # fmt: skip
    t0 = time.perf_counter()
    try:
        if not np.all(np.isfinite(P)):
            raise CertificateError("matrices.P", "the Lyapunov solution is not finite")
        K = _choose_terms(A, E, Cm, P, lam, float(tail_rtol), max_terms)
        res = gain_bound(A, E, Cm, P, lam, K, float(margin))
    except CertificateError as exc:
        return Certificate(
            **base, verdict=Verdict.INCONCLUSIVE, parameters={"lam": lam},
            bounds={"gain": math.inf, "spectral_radius": rho},
            solver={"name": "scipy.linalg.solve_discrete_lyapunov", "status": str(exc)},
            timings={"solve": t_solve, "check": time.perf_counter() - t0},
        )  # fmt: skip
    bounds = {k: res[k] for k in ("gain", "output_gains", "partial", "tail", "rounding")}
    bounds.update(tail_fraction=res["tail"] / res["gain"], spectral_radius=rho)
    return Certificate(
        **base,
        verdict=Verdict.CERTIFIED,
        margins=res["margins"],
        matrices={"P": P},
        parameters={
            "lam": lam,
            "terms": K,
            "norm": NORM,
            "statement": STATEMENT,
        },
        bounds=bounds,
        solver={
            "name": "scipy.linalg.solve_discrete_lyapunov",
            "status": f"rho(A) = {rho:.6g}, lam = {lam:.6g}, {K} terms, tail "
            f"{res['tail'] / res['gain']:.1e} of the bound",
        },
        timings={"solve": t_solve, "check": time.perf_counter() - t0},
    )


def check_peak_gain(
    cert: Certificate, system: DelaySystem
) -> tuple[float, list[float], float, str]:
    """Re-derive a CERTIFIED peak-gain certificate (digest already checked).

    Parameters
    ----------
    cert : Certificate
    system : DelaySystem
        Its system.

    Returns
    -------
    gain : float
        The recomputed bound (rounded up).
    output_gains : list of float
        The recomputed per-output bounds (rounded up), one per row of ``C``.
    min_margin : float
        Smaller recomputed relative margin.
    summary : str

    Raises
    ------
    CertificateError
        Not a delay-free discrete system with E, malformed parameters, ``P`` not positive
        definite or not contracting, margins that differ from the stored ones, or a stated
        gain (or, when stored, a stated per-output gain) below the recomputed one.
    """
    if cert.criterion != CRITERION:
        raise CertificateError("criterion", f"expected {CRITERION!r}, got {cert.criterion!r}")
    if not system.discrete or np.any(system.Ad != 0) or system.E is None:
        raise CertificateError("system", "a peak-gain certificate needs x+ = A x + E w")
    C = np.eye(system.n) if system.C is None else system.C
    for fld, data, allowed in (
        ("parameters", cert.parameters, {"lam", "terms", "norm", "statement"}),
        ("bounds", cert.bounds, {"gain", "output_gains", "partial", "tail", "rounding",
                                 "tail_fraction", "spectral_radius"}),
        ("matrices", cert.matrices, {"P"}),
        ("margins", cert.margins, {"P", "contraction"}),
    ):  # fmt: skip
        extra = sorted(set(data) - allowed)
        if extra:
            raise CertificateError(f"{fld}.{extra[0]}", "not a field of a peak-gain certificate")
    for key, text in (("norm", NORM), ("statement", STATEMENT)):
        if key in cert.parameters and cert.parameters[key] != text:
            raise CertificateError(f"parameters.{key}", f"expected {text!r}")
    lam, K = cert.parameters.get("lam"), cert.parameters.get("terms")
    if isinstance(lam, int) and not isinstance(lam, bool):
        lam = float(lam)
    if "P" not in cert.matrices:
        raise CertificateError("matrices.P", "missing")
    res = gain_bound(system.A, system.E, C, cert.matrices["P"], lam, K, cert.required_margin)
    for key, value in res["margins"].items():
        stored = cert.margins.get(key)
        if stored is None or not abs(stored - value) <= 1e-6 * max(abs(value), 1e-300):
            raise CertificateError(f"margins.{key}", f"stored {stored}, recomputed {value:.6e}")
    stated = cert.bounds.get("gain")
    if isinstance(stated, bool) or not isinstance(stated, int | float):
        raise CertificateError("bounds.gain", f"expected a number, got {stated!r}")
    if not math.isfinite(stated):
        raise CertificateError("bounds.gain", f"must be finite, got {stated!r}")
    if not float(stated) >= res["gain"] * (1.0 - GAIN_RTOL):
        raise CertificateError(
            "bounds.gain", f"stated {stated!r} is below the recomputed {res['gain']!r} "
            f"({K} terms {res['partial']:.9g} + tail {res['tail']:.3g})"
        )  # fmt: skip
    rho = float(np.max(np.abs(np.linalg.eigvals(system.A))))
    diagnostics = {"partial": res["partial"], "tail": res["tail"], "rounding": res["rounding"],
                   "tail_fraction": res["tail"] / res["gain"], "spectral_radius": rho}  # fmt: skip
    for key, value in diagnostics.items():
        if key not in cert.bounds:
            continue  # optional: derived here, not relied upon
        got = cert.bounds[key]
        if (isinstance(got, bool) or not isinstance(got, int | float)
                or not abs(got - value) <= DIAG_RTOL * max(abs(value), 1e-300)):  # fmt: skip
            raise CertificateError(f"bounds.{key}", f"stored {got!r}, recomputed {value!r}")
    # per-output gains: optional (certificates written before them lack the field); when
    # stated they are held to the same rule, a sum's "gain:i" uses the recomputed ones anyway
    out_stated = cert.bounds.get("output_gains")
    if out_stated is not None:
        if not isinstance(out_stated, list) or len(out_stated) != len(res["output_gains"]):
            raise CertificateError("bounds.output_gains",
                                   f"expected {len(res['output_gains'])} numbers")  # fmt: skip
        for i, (v, r) in enumerate(zip(out_stated, res["output_gains"], strict=True)):
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise CertificateError(f"bounds.output_gains[{i}]",
                                       f"expected a finite number, got {v!r}")  # fmt: skip
            if not float(v) >= r * (1.0 - GAIN_RTOL):
                raise CertificateError(f"bounds.output_gains[{i}]",
                                       f"stated {v!r} is below the recomputed {r!r}")  # fmt: skip
    outs = ", ".join(f"{v:.6g}" for v in res["output_gains"])
    summary = (
        f"{KIND}/{CRITERION}: CERTIFIED re-checked, gain: stated {float(stated):.6g} >= "
        f"recomputed {res['gain']:.6g} ({K} terms + tail {res['tail']:.2g}, rounding "
        f"{res['rounding']:.2g}; lam {lam:.6g}, min margin {min(res['margins'].values()):.3e}); "
        f"per output {outs}"
    )
    return res["gain"], res["output_gains"], min(res["margins"].values()), summary
