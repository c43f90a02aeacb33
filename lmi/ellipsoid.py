"""Ultimate bounds and ISS gains from invariant, attracting ellipsoids.

:func:`ultimate_bound` searches the S-procedure multiplier of
:func:`lmi.reachable.build_reachable` (log grid, then bounded Brent refinement), solving
one SDP per multiplier value with the bound as a linear objective. At the best multiplier
it re-solves for a strict margin with the objective capped at ``(1 + slack)`` times the
optimum, re-checks the returned matrices in numpy, and computes the bounds from ``P``.
"""

from __future__ import annotations

import math
import time

import numpy as np
from scipy.optimize import minimize_scalar

from lmi.certificate import Certificate, Verdict
from lmi.certify import DEFAULT_MARGIN, _as_delay, versions
from lmi.check import recheck
from lmi.errors import LmiInputError
from lmi.necessary import necessary_failure
from lmi.reachable import build_reachable, ellipsoid_bounds, normalisation, normalised_system
from lmi.solve import solve_program
from lmi.system import Delay, DelaySystem

__all__ = ["MIN_SIGMA", "ultimate_bound"]

#: A state-bound optimum with ``sigma * w_bar^2`` at or below this (an ISS gain above 1e4)
#: is solver noise around ``P = 0``: treated as "no ellipsoid" for that multiplier.
MIN_SIGMA = 1e-8


def _grid(system: DelaySystem) -> np.ndarray:
    if system.discrete:
        small = np.logspace(-5, np.log10(0.5), 17)  # lam = 1 - rho
        return np.concatenate([small, 1.0 - np.logspace(np.log10(0.5), -5, 9)[1:]])
    a0 = system.A + system.Ad
    decay = -float(np.max(np.linalg.eigvals(a0).real))
    hi = (
        2 * decay
        if decay > 0
        else 2 * float(np.linalg.norm(system.A, 2) + np.linalg.norm(system.Ad, 2))
    )
    return np.logspace(np.log10(hi) - 5, np.log10(hi), 25)


def ultimate_bound(
    system: DelaySystem,
    w_bar: float,
    delay: Delay | float | None = None,
    criterion: str = "jensen",
    *,
    objective: str = "state",
    margin: float = DEFAULT_MARGIN,
    slack: float = 1e-6,
    solver: str = "CLARABEL",
    reuse: bool = True,
) -> Certificate:
    """Invariant, attracting ellipsoid and ultimate bounds for ``‖w‖ ≤ w_bar``.

    Parameters
    ----------
    system : DelaySystem
        With disturbance matrix ``E`` (and output rows ``C`` for bounds on ``c_i^T x``).
    w_bar : float
        Bound on the Euclidean norm of ``w`` at every instant.
    delay : Delay, number or tuple, optional
        Constant delay (default 0: the delay-free system ``A + Ad``), or a time-varying
        delay ``(min, max)`` / ``(min, max, rate)`` as in :func:`lmi.certify`.
    criterion : {"delay-independent", "jensen"}
        Functional, see :mod:`lmi.reachable`.
    objective : {"state", "outputs"}
        Minimise the bound on ``‖x‖`` or the sum of the bounds on ``|c_i^T x|``.
    margin : float
        Required relative margin of the numpy re-check.
    slack : float
        Relative objective slack traded for a strict margin; widened up to ``1e4 * slack``
        when the re-check margin is too thin (the bounds reported are always those of the
        re-checked ``P``).
    solver, reuse
        See :func:`lmi.solve.solve_program`.

    Returns
    -------
    Certificate
        ``kind="ellipsoid"``; ``bounds`` has ``state`` (:math:`\\limsup\\|x\\|`),
        ``outputs`` (:math:`\\limsup|c_i^T x|`), ``iss_gain`` (``state / w_bar``) and
        ``decay`` (ρ per step or λ per unit time for ``V``); ``parameters`` has ``w_bar``,
        the multiplier ``lam`` and the ``scaling`` of :func:`normalisation`. Matrices and
        bounds are in the caller's units.

    Notes
    -----
    The LMIs are solved and re-checked for the normalised system of
    :func:`normalised_system` (``‖w_bar E‖`` scaled to about 1 by powers of two), an
    exact congruence of the caller's, so the conditioning does not depend on the size of
    ``w_bar E``; the matrices are then scaled back exactly.

    For the scalar system :math:`x_{k+1} = a x_k + e w_k` the result is the exact
    :math:`e\\bar w/(1-|a|)` (attained at :math:`\\rho = |a|`). By linearity, the same
    ``P`` scaled by :math:`(\\bar w/\\omega)^2` serves any other bound :math:`\\omega`, so
    :math:`\\|x_k\\| \\le \\sqrt{V_0/\\lambda_{\\min}(P)}\\,\\rho^{k/2}
    + \\text{iss\\_gain}\\cdot\\|w\\|_\\infty` (the paper's eq. (10)).
    """
    if not 0 < margin < 1:
        raise LmiInputError("margin", f"must lie in (0, 1), got {margin}")
    if not isinstance(w_bar, int | float) or not math.isfinite(w_bar) or w_bar <= 0:
        raise LmiInputError("disturbance_bound", f"must be a positive number, got {w_bar!r}")
    delay = _as_delay(delay)
    start = time.perf_counter()
    build_reachable(system, criterion, delay, w_bar, 0.5, objective)  # validate inputs
    # solve in units where w_bar E has norm ~1 (exact power-of-two rescaling)
    scale, w_scale = normalisation(system, w_bar)
    caller, caller_w = system, w_bar
    system, w_bar = normalised_system(caller, caller_w, scale, w_scale)
    n_solves = 0
    solve_time = 0.0
    statuses: set[str] = set()

    def value(lam: float) -> float:
        nonlocal n_solves, solve_time
        n_solves += 1
        prog = build_reachable(system, criterion, delay, w_bar, lam, objective)
        out = solve_program(prog, mode="objective", solver=solver, reuse=reuse)
        if out.status not in ("optimal", "infeasible"):
            statuses.add(out.status)
        if np.isfinite(out.solve_time):
            solve_time += out.solve_time
        # an inaccurate optimum still guides the multiplier search; only stage 2 + the
        # numpy re-check certify anything
        if out.status not in ("optimal", "optimal_inaccurate") or out.objective is None:
            return math.inf
        if objective == "state" and -out.objective * w_bar**2 <= MIN_SIGMA:
            return math.inf  # sigma ~ 0: only P ~ 0 fits, i.e. no useful ellipsoid
        statuses.add("bounded")
        return out.objective

    grid = _grid(system)
    vals = [value(float(lam)) for lam in grid]
    order = [int(i) for i in np.argsort(vals) if math.isfinite(vals[i])]
    candidates: list[float] = []
    if order:
        best_i = order[0]
        lo = float(grid[max(best_i - 1, 0)])
        hi = float(grid[min(best_i + 1, len(grid) - 1)])
        if hi > lo:
            res = minimize_scalar(
                lambda u: min(value(math.exp(u)), 1e300),
                bounds=(math.log(lo), math.log(hi)),
                method="bounded",
                options={"xatol": 1e-7},
            )
            if res.fun < vals[best_i]:
                candidates.append(math.exp(float(res.x)))
        candidates += [float(grid[i]) for i in order[:3]]
    # NOT CERTIFIED only if every multiplier of the grid was infeasible or gave sigma ~ 0
    verdict = Verdict.NOT_CERTIFIED if not statuses else Verdict.INCONCLUSIVE
    check, values, status, t_obj, message = None, {}, "infeasible", None, ""
    best_lam = float(grid[order[0]]) if order else math.nan
    t_check = 0.0
    for lam in candidates:
        # stage 2: strict margin at a near-optimal objective, then the numpy re-check
        prog = build_reachable(system, criterion, delay, w_bar, lam, objective)
        out = solve_program(prog, mode="objective", solver=solver, reuse=reuse)
        n_solves += 1
        if out.status not in ("optimal", "optimal_inaccurate") or out.objective is None:
            continue
        optimum = out.objective
        dissipation = build_reachable(system, criterion, delay, w_bar, lam, None)
        for factor in (1.0, 1e1, 1e2, 1e3, 1e4):  # widen the slack if the margin is too thin
            cap = optimum + factor * slack * abs(optimum)
            out = solve_program(prog, mode="objective-margin", solver=solver, reuse=reuse, cap=cap)
            n_solves += 1
            if np.isfinite(out.solve_time):
                solve_time += out.solve_time
            status, t_obj, message, best_lam = out.status, out.objective, out.message, lam
            t0 = time.perf_counter()
            check = recheck(dissipation, out.values, margin) if out.values else None
            t_check += time.perf_counter() - t0
            if check is not None and check.passed:
                break
        if check is not None and check.passed:
            verdict = Verdict.CERTIFIED
            keep = {v.name for v in dissipation.variables}
            values = {k: v for k, v in out.values.items() if k in keep}
            break
    if verdict is not Verdict.CERTIFIED:
        # exact instability at a covered delay: no ellipsoid exists, whatever the solver said
        reason = necessary_failure(system, f"ellipsoid/{criterion}", delay)
        if reason is not None:
            verdict, message = Verdict.NOT_CERTIFIED, f"a necessary condition fails: {reason}"
    bounds: dict = {}
    if verdict is Verdict.CERTIFIED:
        values = {k: v / scale**2 for k, v in values.items()}  # caller's units, exact
        bounds = ellipsoid_bounds(values["P"], caller.C, caller_w)
        bounds["decay"] = (1.0 - best_lam) if system.discrete else best_lam
    system, w_bar = caller, caller_w
    return Certificate(
        kind="ellipsoid",
        system=system.to_dict(),
        delay=delay.to_dict(),
        criterion=criterion,
        verdict=verdict,
        required_margin=margin,
        margins={} if check is None else dict(check.margins),
        matrices=values if verdict is Verdict.CERTIFIED else {},
        parameters={"w_bar": float(w_bar), "lam": best_lam, "objective": objective,
                    "scaling": {"state": scale, "disturbance": w_scale}},
        bounds=bounds,
        solver={"name": solver.upper(), "status": status, "objective": t_obj, "message": message,
                "n_solves": n_solves},
        versions=versions(),
        timings={"solve": solve_time, "wall": time.perf_counter() - start, "check": t_check},
    )  # fmt: skip
