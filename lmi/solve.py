"""Compile a :class:`lmi.spec.Program` to cvxpy and solve it (Clarabel by default).

Each term coefficient becomes a scalar :class:`cvxpy.Parameter`, so programs that differ
only in their coefficients (the same criterion at another delay or multiplier) reuse one
compiled problem from a small cache: cvxpy's canonicalisation, which dominates the wall
time of small SDPs, then runs once per structure.

Modes
-----
``"margin"``
    Homogeneous feasibility as optimisation: maximise ``t`` s.t. every LMI ``⪰ t I``,
    every positive variable ``t I ⪯ V ⪯ I`` (the normalisation).
``"objective"``
    Minimise the program's linear objective s.t. every LMI ``⪰ 0``, positive vars ``⪰ 0``.
``"objective-margin"``
    Maximise ``t ≤ 1`` s.t. LMIs ``⪰ t I``, positive vars ``⪰ t I`` and
    ``objective ≤ cap`` (a Parameter): buys a strict margin for a near-optimal objective.
"""

from __future__ import annotations

import functools
import time
import warnings
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from lmi.errors import SolverUnavailableError
from lmi.size import DEFAULT_MEMORY_LIMIT, check_size
from lmi.spec import Program

if TYPE_CHECKING:
    import cvxpy as cp

# cvxpy is imported where a problem is compiled or solved, not with this module: re-checking
# a certificate (lmi.check, lmi.verify) imports the criteria but never solves.

__all__ = ["SOLVER_OPTIONS", "SolveOutcome", "available_solvers", "clear_cache", "solve_program"]

SOLVER_OPTIONS: dict[str, dict] = {
    "CLARABEL": {
        "tol_gap_abs": 1e-9,
        "tol_gap_rel": 1e-9,
        "tol_feas": 1e-9,
        "tol_ktratio": 1e-8,
        "max_iter": 400,
    },
    "SCS": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 200000},
}

_MODES = ("margin", "objective", "objective-margin")


@dataclass
class SolveOutcome:
    """Raw solver result, before any re-check.

    Attributes
    ----------
    status : str
        cvxpy status, or ``"error"`` if the solver raised.
    objective : float or None
        Optimal value (``t`` in margin modes).
    values : dict
        Decision matrices (empty on failure).
    solver : str
        Solver name.
    solve_time : float
        Solver-reported time in seconds (nan if unknown).
    wall_time : float
        Wall time of the whole call, cvxpy compilation included.
    compiled : bool
        True if a new cvxpy problem was built for this call.
    message : str
        Exception text when ``status == "error"``.
    """

    status: str
    objective: float | None
    values: dict[str, np.ndarray] = field(default_factory=dict)
    solver: str = "CLARABEL"
    solve_time: float = float("nan")
    wall_time: float = float("nan")
    compiled: bool = False
    message: str = ""


def available_solvers() -> list[str]:
    """cvxpy solvers installed here that can solve SDPs."""
    return list(_sdp_solvers())


@functools.cache
def _sdp_solvers() -> tuple[str, ...]:
    import cvxpy as cp

    sdp = {"CLARABEL", "SCS", "MOSEK", "CVXOPT", "COPT", "SDPA"}
    return tuple(s for s in cp.installed_solvers() if s in sdp)


class _Compiled:
    def __init__(self, program: Program, mode: str) -> None:
        import cvxpy as cp

        self.vars: dict[str, cp.Variable] = {}
        cons = []
        self.t = cp.Variable(name="t")
        self.cap = cp.Parameter(name="cap")
        self.params: list[cp.Parameter] = []
        strict = mode != "objective"
        for v in program.variables:
            var = cp.Variable((v.size, v.size), symmetric=v.symmetric, name=v.name)
            self.vars[v.name] = var
            if v.positive:
                eye = np.eye(v.size)
                cons.append(var >> (self.t * eye if strict else 0))
                if mode == "margin":
                    cons.append(var << eye)
        for lmi in program.lmis:
            parts = []
            for term in lmi.terms:
                p = cp.Parameter(name=f"c{len(self.params)}")
                self.params.append(p)
                if term.var is None:
                    parts.append(p * term.right)
                else:
                    parts.append(p * (term.left.T @ self.vars[term.var] @ term.right))
            expr = cp.sum(parts) if len(parts) > 1 else parts[0]
            sym = 0.5 * (expr + expr.T)
            cons.append(sym >> (self.t * np.eye(lmi.dim) if strict else 0))
        obj = sum(c * self.vars[name][0, 0] for c, name in program.objective)
        if mode == "margin":
            problem = cp.Problem(cp.Maximize(self.t), cons)
        elif mode == "objective":
            problem = cp.Problem(cp.Minimize(obj), cons)
        else:
            cons += [obj <= self.cap, self.t <= 1]
            problem = cp.Problem(cp.Maximize(self.t), cons)
        self.problem = problem

    def load(self, program: Program) -> None:
        coefs = [t.coef for lmi in program.lmis for t in lmi.terms]
        if len(coefs) != len(self.params):
            raise RuntimeError("program structure does not match the compiled problem")
        for p, c in zip(self.params, coefs, strict=True):
            p.value = c


_CACHE: OrderedDict[tuple[str, str], _Compiled] = OrderedDict()
_CACHE_SIZE = 64


def clear_cache() -> None:
    """Forget every compiled problem (the next solves recompile)."""
    _CACHE.clear()


def _check_solver(solver: str) -> str:
    name = solver.upper()
    if name not in available_solvers():
        raise SolverUnavailableError(
            "solver", f"{solver!r} is not an installed SDP solver (have {available_solvers()})"
        )
    return name


def solve_program(
    program: Program,
    *,
    mode: str = "margin",
    solver: str = "CLARABEL",
    reuse: bool = True,
    cap: float | None = None,
    memory_limit: float | None = DEFAULT_MEMORY_LIMIT,
) -> SolveOutcome:
    """Solve ``program`` with cvxpy.

    Parameters
    ----------
    program : Program
        The LMIs.
    mode : {"margin", "objective", "objective-margin"}
        See the module docstring.
    solver : str
        cvxpy solver name; ``"CLARABEL"`` (default) or another installed SDP solver.
    reuse : bool
        Reuse a cached compiled problem with the same structure (Parameters updated).
    cap : float, optional
        Objective cap for ``"objective-margin"``.
    memory_limit : float or None
        Bytes; a program whose estimated SDP memory (:func:`lmi.size.estimate_size`) is
        larger is refused before cvxpy builds it. None: no limit.

    Returns
    -------
    SolveOutcome
        Status ``"error"`` if the solver raised (e.g. Clarabel's InsufficientProgress).

    Raises
    ------
    SolverUnavailableError
        ``solver`` is not installed.
    ProblemTooLargeError
        The estimated memory exceeds ``memory_limit``.
    """
    if mode not in _MODES:
        raise ValueError(f"mode: must be one of {_MODES}, got {mode!r}")
    name = _check_solver(solver)
    start = time.perf_counter()
    key = (program.structure_key(), mode)
    compiled = _CACHE.get(key) if reuse else None
    fresh = compiled is None
    if compiled is None:
        check_size(program, memory_limit)
        compiled = _Compiled(program, mode)
        if reuse:
            _CACHE[key] = compiled
            while len(_CACHE) > _CACHE_SIZE:
                _CACHE.popitem(last=False)
    else:
        _CACHE.move_to_end(key)
    compiled.load(program)
    if mode == "objective-margin":
        compiled.cap.value = float(cap)
    opts = SOLVER_OPTIONS.get(name, {})
    import cvxpy as cp

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "may be inaccurate": status says it
            compiled.problem.solve(solver=name, **opts)
    except (cp.error.SolverError, ArithmeticError, np.linalg.LinAlgError) as exc:
        return SolveOutcome(
            "error", None, {}, name, float("nan"), time.perf_counter() - start, fresh, str(exc)
        )
    wall = time.perf_counter() - start
    stats = compiled.problem.solver_stats
    solve_time = float(stats.solve_time) if stats and stats.solve_time is not None else float("nan")
    status = str(compiled.problem.status)
    values = {}
    if status in ("optimal", "optimal_inaccurate"):
        values = {
            k: np.array(v.value, dtype=float)
            for k, v in compiled.vars.items()
            if v.value is not None
        }
        if mode != "objective":
            obj = compiled.t.value
        else:
            obj = compiled.problem.value
    else:
        obj = None
    return SolveOutcome(
        status, None if obj is None else float(obj), values, name, solve_time, wall, fresh
    )
