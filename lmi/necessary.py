"""Necessary conditions for a stability certificate (numpy only, no solver).

A sound criterion can certify a delay set only if the system is stable for every delay in
it, so exact instability at one such delay proves that no certificate exists, whatever the
solver reports. Checked here, in this order:

* criterion-structural conditions, each a congruence of the criterion's LMI (see
  :func:`necessary_failure`);
* the delay-free system :math:`A + A_d` whenever the certified set contains the constant
  delay 0;
* the exact stability of each constant delay of the set: the lifted matrix in discrete
  time (:func:`lmi.exact.spectral_radius`), the rightmost root of the spectral
  discretisation in continuous time (:func:`lmi.exact.rightmost_root`, two resolutions
  that must agree).

Only plain instability counts (a spectral radius above ``1 + RHO_TOL``, a real part above
``RE_TOL`` times the size of the matrices): marginal cases are left to the solver.
"""

from __future__ import annotations

import numpy as np

from lmi import exact
from lmi.system import Delay, DelaySystem

__all__ = [
    "MAX_DELAYS",
    "MAX_LIFTED",
    "RE_TOL",
    "RHO_TOL",
    "covered_delays",
    "necessary_failure",
]

#: A spectral radius above ``1 + RHO_TOL`` is plain instability (discrete time).
RHO_TOL = 1e-7
#: A real part above ``RE_TOL * max(1, ||A|| + ||Ad||)`` is plain instability (continuous).
RE_TOL = 1e-7
#: Largest lifted / discretised matrix whose eigenvalues are computed.
MAX_LIFTED = 1500
#: At most this many constant delays of an interval are tested.
MAX_DELAYS = 64


def covered_delays(system: DelaySystem, delay: Delay) -> list[float]:
    """Constant delays that a certificate for ``delay`` necessarily covers.

    A time-varying delay in ``[lower, upper]`` includes every constant delay of the
    interval (in continuous time only if the rate bound admits ``dh/dt = 0``); at most
    :data:`MAX_DELAYS` of them are returned (all integers, or a uniform grid).
    """
    if delay.is_constant:
        return [delay.lower]
    if not system.discrete and delay.rate is not None and delay.rate < 0:
        return []
    lo, hi = delay.lower, delay.upper
    if system.discrete:
        ints = np.arange(round(lo), round(hi) + 1)
        if len(ints) > MAX_DELAYS:
            ints = np.unique(np.round(np.linspace(lo, hi, MAX_DELAYS)))
        return [float(d) for d in ints]
    return [float(h) for h in np.linspace(lo, hi, 5)]


def _discrete_unstable(A: np.ndarray, Ad: np.ndarray, d: int) -> float | None:
    if A.shape[0] * (d + 1) > MAX_LIFTED:
        return None
    rho = exact.spectral_radius(A, Ad, d)
    return rho if rho > 1.0 + RHO_TOL else None


def _continuous_unstable(A: np.ndarray, Ad: np.ndarray, h: float) -> complex | None:
    tol = RE_TOL * max(1.0, float(np.linalg.norm(A, 2) + np.linalg.norm(Ad, 2)))
    if h == 0:
        ev = np.linalg.eigvals(A + Ad)
        s = complex(ev[np.argmax(ev.real)])
        return s if s.real > tol else None
    if A.shape[0] * 61 > MAX_LIFTED:
        return None
    s1 = exact.rightmost_root(A, Ad, h, nodes=30)
    s2 = exact.rightmost_root(A, Ad, h, nodes=60)
    agree = abs(s1 - s2) <= 1e-6 * max(1.0, abs(s2))
    return s2 if agree and s1.real > tol and s2.real > tol else None


def _structural(system: DelaySystem, criterion: str, delay: Delay) -> str | None:
    A, Ad = system.A, system.Ad
    disc = system.discrete
    if criterion not in ("delay-independent", "jensen") or not delay.is_constant:
        return None
    checks = [("A + Ad", A + Ad)]
    if criterion == "delay-independent":
        checks.append(("A", A))
    for label, M in checks:
        ev = np.linalg.eigvals(M)
        if disc:
            rho = float(np.max(np.abs(ev)))
            if rho > 1.0 + RHO_TOL:
                return (
                    f"the {criterion} LMI needs {label} Schur (congruence with "
                    f"{'[I; 0]' if label == 'A' else '[I; I]'}), but rho({label}) = {rho:.6g} > 1"
                )
        else:
            tol = RE_TOL * max(1.0, float(np.linalg.norm(A, 2) + np.linalg.norm(Ad, 2)))
            re = float(np.max(ev.real))
            if re > tol:
                return (
                    f"the {criterion} LMI needs {label} Hurwitz (congruence with "
                    f"{'[I; 0]' if label == 'A' else '[I; I]'}), but {label} has an eigenvalue "
                    f"with real part {re:.6g} > 0"
                )
    return None


def necessary_failure(system: DelaySystem, criterion: str, delay: Delay) -> str | None:
    """Reason why no certificate can exist, or None if no necessary condition fails.

    Parameters
    ----------
    system : DelaySystem
    criterion : str
        Stability criterion (or ellipsoid functional) asked for.
    delay : Delay

    Returns
    -------
    str or None
        A sentence naming the failed condition.

    Notes
    -----
    Structural conditions (constant delay): the ``"jensen"`` and ``"delay-independent"``
    LMIs, multiplied by :math:`[I; I]` on both sides (the history
    :math:`x_{k-d} = x_k`), leave :math:`(A+A_d)^T P (A+A_d) - P` (continuous:
    :math:`\\mathrm{He}(P(A+A_d))`) plus a positive semidefinite term, so they need
    :math:`A + A_d` Schur (Hurwitz); the delay-independent LMI's leading block
    :math:`A^T P A - P + Q` (:math:`\\mathrm{He}(PA) + Q`) also needs :math:`A` Schur
    (Hurwitz).
    """
    reason = _structural(system, criterion, delay)
    if reason is not None:
        return reason
    A, Ad = system.A, system.Ad
    for h in covered_delays(system, delay):
        if system.discrete:
            rho = _discrete_unstable(A, Ad, round(h))
            if rho is not None:
                what = "A + Ad" if h == 0 else f"the lifted matrix at constant delay {h:g}"
                return f"unstable at delay {h:g}: spectral radius of {what} = {rho:.6g} > 1"
        else:
            s = _continuous_unstable(A, Ad, h)
            if s is not None:
                where = "A + Ad (delay 0)" if h == 0 else f"constant delay {h:g}"
                return (
                    f"unstable at {where}: characteristic root {s.real:.6g}"
                    f"{s.imag:+.6g}j in the right half-plane"
                )
    return None
