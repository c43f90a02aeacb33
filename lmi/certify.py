"""Stability certificates: solve, re-check in numpy, decide the verdict."""

from __future__ import annotations

import functools
import platform
import time
from importlib import metadata

from lmi.certificate import Certificate, Verdict
from lmi.check import CheckResult, recheck
from lmi.criteria import build_stability_program
from lmi.errors import LmiInputError
from lmi.necessary import necessary_failure
from lmi.size import DEFAULT_MEMORY_LIMIT, check_states
from lmi.solve import SolveOutcome, solve_program
from lmi.spec import Program
from lmi.system import Delay, DelaySystem, required_margin

__all__ = ["DEFAULT_MARGIN", "ZERO_MARGIN", "certify", "decide", "versions"]

#: Default required relative eigenvalue margin of the re-check.
DEFAULT_MARGIN = 1e-9
#: An optimal normalised margin ``t`` at or below this means "no strictly feasible point".
ZERO_MARGIN = 1e-10


def versions() -> dict[str, str]:
    """Versions of the packages a certificate depends on."""
    return dict(_versions())


@functools.cache
def _versions() -> tuple[tuple[str, str], ...]:
    out = {"python": platform.python_version()}
    for pkg in ("fsigc", "cvxpy", "clarabel", "numpy", "scipy"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "absent"
    return tuple(out.items())


def decide(
    outcome: SolveOutcome, program: Program, margin: float, *, zero: float = ZERO_MARGIN
) -> tuple[Verdict, CheckResult | None]:
    """Verdict from a solver outcome and the numpy re-check of its matrices.

    CERTIFIED needs returned matrices that pass the numpy re-check with the required
    margin: the re-check, not the solver status, is the proof, so a solution flagged
    ``optimal_inaccurate`` that passes it still certifies. NOT CERTIFIED needs status
    ``optimal`` and an optimal normalised margin ``t <= zero`` (no strictly feasible
    point). Everything else (solver exception, other statuses, a positive ``t`` whose
    matrices fail the re-check, an inaccurate "infeasible") is INCONCLUSIVE.
    """
    if outcome.status not in ("optimal", "optimal_inaccurate") or not outcome.values:
        return Verdict.INCONCLUSIVE, None
    check = recheck(program, outcome.values, margin)
    if check.passed:
        return Verdict.CERTIFIED, check
    if outcome.status == "optimal" and outcome.objective is not None:
        if outcome.objective <= zero:
            return Verdict.NOT_CERTIFIED, check
    return Verdict.INCONCLUSIVE, check


def _as_delay(delay: Delay | float | int | tuple | None) -> Delay:
    if isinstance(delay, Delay):
        return delay
    if delay is None:
        return Delay.constant(0)
    if isinstance(delay, tuple | list):
        if len(delay) not in (2, 3):
            raise LmiInputError("delay", "a range is (min, max) or (min, max, rate)")
        return Delay.interval(*delay)
    return Delay.constant(delay)


def certify(
    system: DelaySystem,
    criterion: str = "wirtinger",
    delay: Delay | float | tuple | None = None,
    *,
    margin: float = DEFAULT_MARGIN,
    solver: str = "CLARABEL",
    reuse: bool = True,
    memory_limit: float | None = DEFAULT_MEMORY_LIMIT,
) -> Certificate:
    """Certify asymptotic stability of ``system`` with ``delay`` by an LK criterion.

    Parameters
    ----------
    system : DelaySystem
        Plain matrices and time domain.
    criterion : str
        ``"delay-independent"``, ``"jensen"``, ``"wirtinger"`` or ``"bessel-legendre-N"``
        (continuous, constant delay); see :mod:`lmi.criteria`, :mod:`lmi.discrete`,
        :mod:`lmi.continuous`.
    delay : Delay, number or tuple, optional
        A :class:`Delay`, a number (constant delay), ``(min, max)`` or ``(min, max, rate)``
        (time-varying). Default 0 (delay-free).
    margin : float
        Required relative eigenvalue margin of the numpy re-check, in
        ``[lmi.check.MIN_MARGIN, 1)`` (a smaller one the checker would refuse).
    solver : str
        cvxpy SDP solver (default Clarabel, tightened tolerances).
    reuse : bool
        Reuse compiled cvxpy problems across calls (see :mod:`lmi.solve`).
    memory_limit : float or None
        Bytes: an SDP whose estimated memory (:mod:`lmi.size`) is larger is refused before
        it is built (:class:`lmi.errors.ProblemTooLargeError`, exit 2 in the CLI); None for
        no limit. Default :data:`lmi.size.DEFAULT_MEMORY_LIMIT` (4 GiB).

    Returns
    -------
    Certificate
        ``verdict`` CERTIFIED only if the re-check passed; NOT CERTIFIED if the optimal
        margin is ``<= 0`` or, whatever the solver returned, a necessary condition of
        :mod:`lmi.necessary` fails (the system is plainly unstable for a delay of the set,
        or the criterion's structure needs a stable ``A + Ad``); the reason is then in
        ``solver["message"]``. INCONCLUSIVE otherwise (e.g. a solver failure on a stable
        system).

    Notes
    -----
    The solver maximises ``t`` subject to every LMI ``⪰ tI`` and ``tI ⪯ V ⪯ I`` for the
    Lyapunov matrices (a margin under a normalisation, not feasibility against an epsilon).
    """
    margin = required_margin(margin)
    delay = _as_delay(delay)
    if not isinstance(system, DelaySystem):
        raise LmiInputError("system", f"expected a DelaySystem, got {type(system).__name__}")
    check_states(system.A, memory_limit)
    program = build_stability_program(system, criterion, delay)
    outcome = solve_program(program, mode="margin", solver=solver, reuse=reuse,
                            memory_limit=memory_limit)  # fmt: skip
    t0 = time.perf_counter()
    verdict, check = decide(outcome, program, margin)
    message = outcome.message
    if verdict is not Verdict.CERTIFIED:
        # a plainly unstable system is NOT CERTIFIED whatever the solver managed to return
        reason = necessary_failure(system, criterion, delay)
        if reason is not None:
            verdict = Verdict.NOT_CERTIFIED
            message = f"a necessary condition fails: {reason}" + (
                f" (solver: {outcome.message})" if outcome.message else ""
            )
    t_check = time.perf_counter() - t0
    return Certificate(
        kind="stability",
        system=system.to_dict(),
        delay=delay.to_dict(),
        criterion=criterion,
        verdict=verdict,
        required_margin=margin,
        margins={} if check is None else dict(check.margins),
        matrices=dict(outcome.values) if verdict is Verdict.CERTIFIED else {},
        parameters={},
        bounds={},
        solver={
            "name": outcome.solver,
            "status": outcome.status,
            "objective": outcome.objective,
            "message": message,
        },
        versions=versions(),
        timings={"solve": outcome.solve_time, "wall": outcome.wall_time, "check": t_check},
    )
