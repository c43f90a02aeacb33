"""Ultimate bounds and ISS gains from invariant, attracting ellipsoids.

:func:`ultimate_bound` first rescales the problem exactly (powers of two,
:func:`lmi.reachable.normalisation`) so that ``w_bar E`` has norm about one. For a zero
delay it then finds the exact minimal ellipsoid of each multiplier from a Lyapunov
equation and searches the multiplier by bounded Brent (no SDP, :func:`_lyapunov_search`).
Otherwise it searches the S-procedure multiplier of :func:`lmi.reachable.build_reachable`
(log grid, then bounded Brent refinement), solving one SDP per multiplier value with the
bound as a linear objective; at the best multiplier it re-solves for a strict margin with
the objective capped at ``(1 + slack)`` times the optimum. Either way the returned
matrices are re-checked in numpy against the unchanged dissipation LMI and the bounds are
computed from ``P``.
"""

from __future__ import annotations

import math
import time
import warnings
from typing import Any

import numpy as np
from scipy import linalg
from scipy.optimize import minimize_scalar

from lmi.certificate import Certificate, Verdict
from lmi.certify import DEFAULT_MARGIN, _as_delay, versions
from lmi.check import recheck
from lmi.errors import LmiInputError
from lmi.necessary import necessary_failure
from lmi.reachable import (
    _pow2,
    build_reachable,
    ellipsoid_bounds,
    normalisation,
    normalised_system,
)
from lmi.size import DEFAULT_MEMORY_LIMIT, check_size, check_states
from lmi.solve import solve_program
from lmi.system import Delay, DelaySystem, disturbance_bound, required_margin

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
    method: str = "auto",
    memory_limit: float | None = DEFAULT_MEMORY_LIMIT,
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
    method : {"auto", "lmi", "lyapunov"}
        ``"lyapunov"``: zero delay only, the exact minimal ellipsoid of each multiplier
        from a Lyapunov equation (:func:`_lyapunov_search`), no SDP; ``"lmi"``: the SDP
        multiplier search (any delay); ``"auto"``: ``"lyapunov"`` for a zero delay,
        falling back to ``"lmi"`` if its re-check margin is too thin, else ``"lmi"``.
    memory_limit : float or None
        Bytes: an SDP whose estimated memory (:mod:`lmi.size`) is larger is refused before
        it is built (:class:`lmi.errors.ProblemTooLargeError`); None for no limit.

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
    margin = required_margin(margin)
    w_bar = disturbance_bound(w_bar)
    delay = _as_delay(delay)
    start = time.perf_counter()
    if not isinstance(system, DelaySystem):
        raise LmiInputError("system", f"expected a DelaySystem, got {type(system).__name__}")
    build_reachable(system, criterion, delay, w_bar, 0.5, objective)  # validate inputs
    if method not in ("auto", "lmi", "lyapunov"):
        raise LmiInputError("method", f"must be 'auto', 'lmi' or 'lyapunov', got {method!r}")
    delay_free = delay.lower == 0 and delay.upper == 0
    if method == "lyapunov" and not delay_free:
        raise LmiInputError("method", "'lyapunov' needs a zero delay")
    # solve in units where w_bar E has norm ~1 (and, for the SDP, where the delay-free
    # bound is ~1 too, so that P is of order one): exact power-of-two rescaling
    caller, caller_w = system, w_bar
    base, w_scale = normalisation(caller, caller_w)
    work, w_work = normalised_system(caller, caller_w, base, w_scale)
    rough = base * _pow2(_rough_bound(work, w_work))
    found, scale = None, rough
    for what, v in (("w_bar ||E||", base), ("the delay-free bound", rough)):
        # the checker accepts exact rescalings within 2**±256 only (lmi.verify._scaling)
        if abs(math.frexp(v)[1] - 1) > 256:
            raise LmiInputError(
                "disturbance_bound",
                f"{what} is about {v:.3g}: outside the 2**±256 range an exact rescaling "
                "may use (rescale the system's units)",
            )
    if method != "lmi" and delay_free:
        best = math.inf
        for s_try in dict.fromkeys((base, rough)):  # the re-check margin depends on it
            work, w_work = normalised_system(caller, caller_w, s_try, w_scale)
            res = _lyapunov_search(work, criterion, delay, w_work, objective, margin)
            if res[0] is Verdict.CERTIFIED:
                b = ellipsoid_bounds(res[1]["P"] / s_try**2, caller.C, caller_w)
                size = b["state"] if objective == "state" else sum(v * v for v in b["outputs"])
                if size < best:
                    best, found, scale = size, res, s_try
            elif found is None and res[0] is Verdict.NOT_CERTIFIED:
                found, scale = res, s_try
        if found is None and method == "lyapunov":
            found, scale = res, s_try
        # auto: a re-check margin too thin for every scaling lets the SDP search try
    system, w_bar = normalised_system(caller, caller_w, scale, w_scale)
    if found is None:
        # the SDP route: refuse what cannot fit before building it
        check_states(system.A, memory_limit)
        check_size(build_reachable(system, criterion, delay, w_bar, 0.5, objective),
                   memory_limit)  # fmt: skip
        found = _lmi_search(system, criterion, delay, w_bar, objective, margin, slack,
                            solver, reuse, memory_limit)  # fmt: skip
    verdict, values, check, best_lam, solver_info, solve_time, t_check = found
    message = solver_info.get("message", "")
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
        solver={**solver_info, "message": message},
        versions=versions(),
        timings={"solve": solve_time, "wall": time.perf_counter() - start, "check": t_check},
    )  # fmt: skip


#: What a multiplier search returns: verdict, matrices, re-check, multiplier, solver info,
#: solver seconds, re-check seconds.
_Found = tuple[Verdict, dict, Any, float, dict, float, float]


#: Brent tolerance on log(multiplier) of the SDP search: the bound is stationary at the
#: optimum, so 1e-4 in log lam moves it by ~1e-8 relative while saving solves.
_XATOL = 1e-4
#: Strictness ladder of the Lyapunov route (half decades: the bounds grow with it).
_STRICT = tuple(float(v) for v in np.logspace(-10, -2, 17))


def _rough_bound(system: DelaySystem, w_bar: float) -> float:
    """Delay-free state bound on a coarse multiplier scan (1.0 if A + Ad is not stable)."""
    M = system.A + system.Ad
    ev = np.linalg.eigvals(M)
    W = w_bar**2 * (system.E @ system.E.T)
    if system.discrete:
        r0 = float(np.max(np.abs(ev)))
        if r0 >= 1.0:
            return 1.0
        mults = np.exp(np.linspace(math.log(max(r0**2, 1e-12)), 0.0, 15)[1:-1])
    else:
        alpha = float(np.max(ev.real))
        if alpha >= 0.0:
            return 1.0
        mults = -2.0 * alpha * np.logspace(-6, 0, 15)[:-1]
    best = math.inf
    for m in mults:
        X = _minimal_x(M, W, float(m), system.discrete)
        if X is not None:
            best = min(best, float(np.linalg.eigvalsh(X)[-1]))
    return math.sqrt(best) if math.isfinite(best) and best > 0 else 1.0


def _minimal_x(
    M: np.ndarray, W: np.ndarray, mult: float, discrete: bool, strict: float = 0.0
) -> np.ndarray | None:
    """Smallest ``X = P^{-1}`` of the delay-free dissipation LMI for the multiplier.

    Discrete (``mult = ρ``): ``X = M X M^T / ρ + W / (1 - ρ)``; continuous (``mult = λ``):
    ``(M + λI/2) X + X (M + λI/2)^T + W / λ = 0``; ``W = w̄² E E^T``. With ``strict = δ``
    the solution of the same inequality with residual ``δ X`` (discrete) or
    ``δ max(λ, ‖M‖₂) X`` (continuous) instead of 0, i.e. strictly feasible. None if not
    finite.
    """
    n = M.shape[0]
    try:
        # a multiplier near the edge of the feasible range makes the equation ill-conditioned:
        # scipy warns, and the candidate is judged by the eigenvalue re-check like any other
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", linalg.LinAlgWarning)
            if discrete:
                X = linalg.solve_discrete_lyapunov(
                    M / math.sqrt(mult * (1.0 - strict)), W / ((1.0 - mult) * (1.0 - strict))
                )
            else:
                shift = 0.5 * (mult + strict * max(mult, float(np.linalg.norm(M, 2))))
                X = linalg.solve_continuous_lyapunov(M + shift * np.eye(n), -W / mult)
    except (np.linalg.LinAlgError, ValueError):
        return None
    if not np.all(np.isfinite(X)):
        return None
    return 0.5 * (X + X.T)


def _lyapunov_search(
    system: DelaySystem,
    criterion: str,
    delay: Delay,
    w_bar: float,
    objective: str,
    margin: float,
) -> _Found:
    """Delay-free ellipsoid without an SDP: exact minimal ellipsoid per multiplier.

    With ``M = A + Ad`` and ``X = P^{-1}`` the dissipation LMI is, by a Schur complement,
    ``X ⪰ M X M^T/ρ + w̄² E E^T/(1-ρ)`` (continuous: ``(M + λ/2) X + X (M + λ/2)^T +
    w̄² E E^T/λ ⪯ 0``), whose smallest solution in the Loewner order is the Lyapunov
    solution :func:`_minimal_x`: it minimises every bound at once. ``log c^T X c`` is convex
    in ``log ρ`` (discrete) or in ``λ`` (continuous), so the best multiplier is found by a
    bounded Brent search of a unimodal function. For a strict margin the equation is
    re-solved with the residual of :func:`_minimal_x` (``δ = 1e-10 .. 1e-2`` by half
    decades, until the numpy re-check of the unchanged dissipation LMI passes with
    ``P = X^{-1}``): the bounds grow by about ``δ`` (discrete, the multiplier being
    stationary) or ``δ ‖M‖/λ`` (continuous).
    """
    t_start = time.perf_counter()
    disc = system.discrete
    M = system.A + system.Ad
    W = w_bar**2 * (system.E @ system.E.T)
    C = system.C
    ev = np.linalg.eigvals(M)
    n_solves = 0

    def cost(X: np.ndarray | None) -> float:
        if X is None:
            return math.inf
        if objective == "outputs":
            return float(np.einsum("ij,jk,ik->", C, X, C))
        return float(np.linalg.eigvalsh(X)[-1])

    def mult_of(u: float) -> float:
        return math.exp(u)

    if disc:
        r0 = float(np.max(np.abs(ev)))
        lo_m, hi_m = max(r0**2, 1e-12), 1.0  # rho in (rho(M)^2, 1)
    else:
        alpha = float(np.max(ev.real))
        lo_m, hi_m = 0.0, -2.0 * alpha  # lambda in (0, -2 alpha(M))
    info = {"name": "LYAPUNOV", "status": "infeasible", "objective": None, "message": "",
            "n_solves": 0}  # fmt: skip
    if not hi_m > lo_m or (disc and r0 >= 1.0):
        return Verdict.NOT_CERTIFIED, {}, None, math.nan, info, 0.0, 0.0
    if disc:
        u_lo, u_hi = math.log(lo_m) + 1e-12, -1e-12
    else:
        u_lo, u_hi = math.log(hi_m) - 12 * math.log(10), math.log(hi_m) + math.log1p(-1e-9)

    def f(u: float) -> float:
        nonlocal n_solves
        n_solves += 1
        return min(cost(_minimal_x(M, W, mult_of(u), disc)), 1e300)

    # a coarse scan guards the bracket against the flat ends, Brent refines (unimodal)
    us = np.linspace(u_lo, u_hi, 13)
    vals = [f(float(u)) for u in us]
    i = int(np.argmin(vals))
    res = minimize_scalar(f, bounds=(float(us[max(i - 1, 0)]), float(us[min(i + 1, 12)])),
                          method="bounded", options={"xatol": 1e-10})  # fmt: skip
    u_best = float(res.x) if res.fun <= vals[i] else float(us[i])
    mult = mult_of(u_best)
    lam = (1.0 - mult) if disc else mult
    X0 = _minimal_x(M, W, mult, disc)
    solve_time = time.perf_counter() - t_start
    if X0 is None or not math.isfinite(cost(X0)):
        info["status"] = "no finite Lyapunov solution"
        return Verdict.INCONCLUSIVE, {}, None, lam, info, solve_time, 0.0
    dissipation = build_reachable(system, criterion, delay, w_bar, lam, None)
    check, values, t_check = None, {}, 0.0
    eig_x = np.linalg.eigvalsh(X0)
    # nearly uncontrollable directions make P = X^{-1} too ill-conditioned for the relative
    # re-check: add gamma I to W, i.e. gamma X_I to X, so that cond(X) <= K; the bounds
    # then grow by at most cond(X_I) / K
    XI = _minimal_x(M, np.eye(M.shape[0]), mult, disc)
    li = float(np.linalg.eigvalsh(XI)[0]) if XI is not None else 0.0
    cond_i = float(np.linalg.eigvalsh(XI)[-1]) / li if li > 0 else math.inf
    kappas = {0.0: 0.0}  # gamma -> estimated relative growth of the bounds
    if li > 0:
        for K in (1e8, 1e7, 1e6, 1e5, 1e4):
            gamma = (float(eig_x[-1]) / K - float(eig_x[0])) / li
            if gamma > 0:
                kappas[gamma] = cond_i / K
    per_delta = 1.0 if disc else float(np.linalg.norm(M, 2)) / mult
    trials = sorted(((max(g_inf, d * per_delta), d, g) for g, g_inf in kappas.items()
                     for d in _STRICT))  # fmt: skip
    for _, delta, gamma in trials:
        if disc and mult * (1.0 - delta) <= lo_m:
            continue
        X = _minimal_x(M, W + gamma * np.eye(M.shape[0]), mult, disc, delta)
        n_solves += 1
        if X is None:
            continue
        t0 = time.perf_counter()
        try:
            P = np.linalg.inv(X)
        except np.linalg.LinAlgError:
            continue
        P = 0.5 * (P + P.T)
        check = recheck(dissipation, {"P": P}, margin)
        t_check += time.perf_counter() - t0
        if check.passed:
            values = {"P": P}
            break
    info.update(status="optimal" if values else "margin too thin", objective=cost(X0),
                n_solves=n_solves)  # fmt: skip
    verdict = Verdict.CERTIFIED if values else Verdict.INCONCLUSIVE
    return verdict, values, check, lam, info, solve_time, t_check


def _lmi_search(
    system: DelaySystem,
    criterion: str,
    delay: Delay,
    w_bar: float,
    objective: str,
    margin: float,
    slack: float,
    solver: str,
    reuse: bool,
    memory_limit: float | None = DEFAULT_MEMORY_LIMIT,
) -> _Found:
    """SDP multiplier search: log grid, bounded Brent refinement, strict-margin stage."""
    n_solves = 0
    solve_time = 0.0
    statuses: set[str] = set()
    optima: dict[float, float] = {}  # stage-1 optimum per multiplier, reused by stage 2

    def value(lam: float) -> float:
        nonlocal n_solves, solve_time
        n_solves += 1
        prog = build_reachable(system, criterion, delay, w_bar, lam, objective)
        out = solve_program(
            prog, mode="objective", solver=solver, reuse=reuse, memory_limit=memory_limit
        )
        if out.status not in ("optimal", "infeasible"):
            statuses.add(out.status)
        if np.isfinite(out.solve_time):
            solve_time += out.solve_time
        # an inaccurate optimum still guides the multiplier search; only stage 2 + the
        # numpy re-check certify anything
        if out.status not in ("optimal", "optimal_inaccurate") or out.objective is None:
            return math.inf
        optima[lam] = out.objective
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
                options={"xatol": _XATOL},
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
        if lam not in optima:
            out = solve_program(
                prog, mode="objective", solver=solver, reuse=reuse, memory_limit=memory_limit
            )
            n_solves += 1
            if out.status not in ("optimal", "optimal_inaccurate") or out.objective is None:
                continue
            optima[lam] = out.objective
        optimum = optima[lam]
        dissipation = build_reachable(system, criterion, delay, w_bar, lam, None)
        for factor in (1.0, 1e1, 1e2, 1e3, 1e4):  # widen the slack if the margin is too thin
            cap = optimum + factor * slack * abs(optimum)
            out = solve_program(
                prog,
                mode="objective-margin",
                solver=solver,
                reuse=reuse,
                cap=cap,
                memory_limit=memory_limit,
            )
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
    info = {"name": solver.upper(), "status": status, "objective": t_obj, "message": message,
            "n_solves": n_solves}  # fmt: skip
    return verdict, values, check, best_lam, info, solve_time, t_check
