"""Delays a criterion certifies: every delay of a claimed interval, islands reported as such.

Constant delay, continuous time: the claimed intervals are covered *as a whole* by
``delay-range`` certificates (:mod:`lmi.delay_range`: one set of LK matrices for every
constant delay of a piece ``[a, b]``). From a certified start the search marches up with
pieces whose width doubles after a success and halves after a failure, and stops when the
width falls below ``tol`` (relative): no delay between two certified ones is skipped. Above
the end of an interval, delays up to ``scan_max`` are scanned on a grid for a further
stability interval ("island"); its lower edge is bisected with point certificates and the
march restarts from there.

Constant delay, discrete time: every integer is certified by its own certificate; runs of
consecutive certified integers are the claimed intervals (scanned up to ``scan_max``,
extended up to ``cap``).

Time-varying delay ``[lower, upper]``: one certificate at ``upper`` covers every delay of
the interval, so expansion then bisection on ``upper`` is sound.

Only CERTIFIED answers count; INCONCLUSIVE ones are treated as failures. The result lists
the certificates and which interval each covers; :meth:`MaxDelayResult.claim` turns it into
a ``delay-cover`` certificate that ``fsigc-lmi check`` re-derives from them. The number of
LMI solves is capped (``max_solves``); when the cap is hit the search stops and says so,
keeping what it has covered. Compiled cvxpy problems are reused between the steps.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lmi.certificate import Certificate, Verdict, content_digest
from lmi.certify import DEFAULT_MARGIN, certify, decide, versions
from lmi.criteria import check_criterion
from lmi.delay_range import KIND as RANGE_KIND
from lmi.delay_range import cover_claim, range_program
from lmi.errors import LmiInputError
from lmi.necessary import necessary_failure
from lmi.solve import solve_program
from lmi.system import Delay, DelaySystem

__all__ = ["DEFAULT_MAX_SOLVES", "MAX_TOL", "MIN_TOL", "MaxDelayResult", "certify_range",
           "max_delay"]  # fmt: skip

#: Accepted relative tolerances: below MIN_TOL the solver's own accuracy (1e-9) dominates.
MIN_TOL = 1e-9
MAX_TOL = 0.5
#: Default cap on the number of LMI solves of one search.
DEFAULT_MAX_SOLVES = 400


class _SolveCap(Exception):
    """The cap on LMI solves was reached (internal: the search keeps what it has)."""


@dataclass
class MaxDelayResult:
    """Outcome of :func:`max_delay`.

    Attributes
    ----------
    found : bool
        Some delay was certified.
    lower, upper : float
        The first certified interval: every delay in ``[lower, upper]`` is certified
        (every integer in discrete time; time-varying delays in it when ``varying``).
        ``upper = inf`` only when the criterion is delay-independent and certified.
    certificate : Certificate or None
        Last certificate of the first interval (at its upper end).
    failed_above : float
        Smallest tested delay above ``upper`` where the search could not extend the first
        interval (nan if none): the end of the first failed piece or point.
    n_solves : int
        Number of LMI solves.
    varying : bool
        True if the delay is time-varying in ``[lower, upper]``.
    intervals : list of (float, float)
        Every certified interval, in increasing order; between two of them delays are
        not certified.
    covers : list of list of int
        For each interval, the indices in ``certificates`` of the certificates covering it.
    certificates : list of Certificate
        The certificates the intervals rest on (CERTIFIED only).
    searched_to : float
        Largest delay the search for further intervals reached (nan: no such search).
    stopped : str
        Why the search ended early (the solve cap, the delay cap), or empty.
    """

    found: bool
    lower: float
    upper: float
    certificate: Certificate | None
    failed_above: float
    n_solves: int
    varying: bool
    intervals: list[tuple[float, float]] = field(default_factory=list)
    covers: list[list[int]] = field(default_factory=list)
    certificates: list[Certificate] = field(default_factory=list)
    searched_to: float = math.nan
    stopped: str = ""
    criterion: str = ""
    system: DelaySystem | None = field(default=None, repr=False)
    rate: float | None = None
    margin: float = DEFAULT_MARGIN
    search: dict[str, Any] = field(default_factory=dict)

    def claim(self) -> Certificate:
        """The ``delay-cover`` certificate of this result (refers to :attr:`certificates`).

        Write ``[*res.certificates, res.claim()]`` with :func:`lmi.save_certificates`: the
        claim's indices point at the certificates before it in that order.
        """
        if self.system is None:
            raise LmiInputError("system", "the result carries no system")
        digests = [content_digest(c.to_dict()) for c in self.certificates]
        rows = [(lo, hi, by) for (lo, hi), by in zip(self.intervals, self.covers, strict=True)]
        search = dict(self.search, n_solves=self.n_solves, stopped=self.stopped,
                      searched_to=self.searched_to, failed_above=self.failed_above)  # fmt: skip
        return cover_claim(self.system, self.criterion, not self.varying, self.rate, rows,
                           self.certificates, digests, self.margin, search, versions())  # fmt: skip

    def describe(self) -> str:
        """Human-readable lines: what is certified, by which certificates, what is not."""
        disc = self.system is not None and self.system.discrete
        num = (lambda v: f"{v:g}") if disc else (lambda v: f"{v:.6g}")
        if self.varying:
            rate = "" if self.rate is None else f", dh/dt <= {self.rate:g}"
            kind = f"time-varying delay{rate or ', any rate'}"
        else:
            kind = "constant delay"
        if not self.found:
            line = f"{self.criterion}: no {kind} certified ({self.n_solves} solves)"
            return line + (f"; search stopped: {self.stopped}" if self.stopped else "")
        what = ("every integer delay" if disc else "every delay") if not self.varying else (
            "every delay h(t) varying")  # fmt: skip
        spans = [f"[{num(lo)}, {num(hi)}]" for lo, hi in self.intervals]
        head = f"{self.criterion}: {kind}; certified for {what} in {spans[0]}"
        if len(spans) > 1:
            head += "; also in " + ", ".join(spans[1:]) + "; not certified in between"
        lines = [head]
        for (lo, hi), by in zip(self.intervals, self.covers, strict=True):
            kinds = {self.certificates[i].kind for i in by}
            if kinds == {RANGE_KIND}:
                how = (f"{len(by)} delay-range certificate(s) (one set of LK matrices per "
                       "piece, checked at both ends; the LMIs are concave in h)")  # fmt: skip
            elif self.certificates[by[0]].criterion == "delay-independent":
                how = "the delay-independent certificate (valid for every delay >= 0)"
            elif self.varying:
                how = "one interval-delay certificate"
            else:
                how = f"{len(by)} point certificate(s), one per integer delay"
            idx = f"[{by[0]}]" if len(by) == 1 else f"[{by[0]}]..[{by[-1]}]"
            lines.append(f"  [{num(lo)}, {num(hi)}]: {how}, certificates {idx}")
        if not math.isnan(self.failed_above):
            lines.append(f"  not extended beyond {num(self.upper)}: not certified at "
                         f"{num(self.failed_above)}" if disc or self.varying else
                         f"  not extended beyond {num(self.upper)}: no piece up to "
                         f"{num(self.failed_above)} certified")  # fmt: skip
        if not math.isnan(self.searched_to):
            step = self.search.get("scan_step")
            grid = f" on a grid of step {num(step)}" if step and not disc else ""
            lines.append(f"  other intervals looked for up to {num(self.searched_to)}{grid}; "
                         "larger delays not tested")  # fmt: skip
        if self.stopped:
            lines.append(f"  search stopped: {self.stopped}")
        skipped = self.search.get("ruled_out", 0)
        lines.append(f"  {self.n_solves} LMI solves" + (
            f"; {skipped} tested delays ruled out without a solve (plainly unstable by "
            "lmi.necessary)" if skipped else ""))  # fmt: skip
        return "\n".join(lines)


def _scale(system: DelaySystem) -> float:
    """A natural time step: 1/(‖A‖+‖A_d‖)."""
    s = float(np.linalg.norm(system.A, 2) + np.linalg.norm(system.Ad, 2))
    return 1.0 / s if s > 0 else 1.0


def certify_range(
    system: DelaySystem,
    criterion: str,
    lower: float,
    upper: float,
    *,
    margin: float = DEFAULT_MARGIN,
    solver: str = "CLARABEL",
    reuse: bool = True,
) -> Certificate:
    """One certificate for every constant delay in ``[lower, upper]`` (continuous time).

    Solves :func:`lmi.delay_range.range_program` (the criterion's LMIs at both ends with
    one set of matrices) and re-checks the matrices in numpy; see :mod:`lmi.delay_range`
    for why both ends cover the interval.

    Returns
    -------
    Certificate
        Kind ``"delay-range"``, delay ``{"min": lower, "max": upper}``; CERTIFIED only if
        the re-check passed, otherwise NOT CERTIFIED or INCONCLUSIVE as :func:`lmi.certify`
        decides (no necessary-condition test).
    """
    if not 0 < margin < 1:
        raise LmiInputError("margin", f"must lie in (0, 1), got {margin}")
    program = range_program(system, criterion, lower, upper)
    outcome = solve_program(program, mode="margin", solver=solver, reuse=reuse)
    t0 = time.perf_counter()
    verdict, check = decide(outcome, program, margin)
    return Certificate(
        kind=RANGE_KIND,
        system=system.to_dict(),
        delay={"min": float(lower), "max": float(upper)},
        criterion=criterion,
        verdict=verdict,
        required_margin=margin,
        margins={} if check is None else dict(check.margins),
        matrices=dict(outcome.values) if verdict is Verdict.CERTIFIED else {},
        parameters={"delays": "constant"},
        solver={
            "name": outcome.solver,
            "status": outcome.status,
            "objective": outcome.objective,
            "message": outcome.message,
        },
        versions=versions(),
        timings={
            "solve": outcome.solve_time,
            "wall": outcome.wall_time,
            "check": time.perf_counter() - t0,
        },
    )


def _check_tol(tol: Any) -> float:
    if isinstance(tol, bool) or not isinstance(tol, int | float) or not math.isfinite(tol):
        raise LmiInputError("tol", f"must be a finite number, got {tol!r}")
    if not MIN_TOL <= tol <= MAX_TOL:
        raise LmiInputError("tol", f"must lie in [{MIN_TOL:g}, {MAX_TOL:g}], got {tol!r}")
    return float(tol)


def _check_positive(name: str, value: Any, integer: bool = False) -> None:
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise LmiInputError(name, f"must be a finite number, got {value!r}")
    if value <= 0 or (integer and value != round(value)):
        raise LmiInputError(name, f"must be a positive {'integer' if integer else 'number'}, "
                            f"got {value!r}")  # fmt: skip


def max_delay(
    system: DelaySystem,
    criterion: str = "wirtinger",
    *,
    lower: float = 0.0,
    varying: bool = False,
    rate: float | None = None,
    tol: float = 1e-4,
    cap: float | None = None,
    scan_max: float | None = None,
    scan_points: int = 40,
    margin: float = DEFAULT_MARGIN,
    solver: str = "CLARABEL",
    reuse: bool = True,
    max_solves: int = DEFAULT_MAX_SOLVES,
) -> MaxDelayResult:
    """The delays ``criterion`` certifies, as intervals each covered as a whole.

    Parameters
    ----------
    system : DelaySystem
    criterion : str
        As in :func:`lmi.certify`.
    lower : float
        Lower end: the start of the search for a constant delay, the fixed ``h_1``/``d_1``
        of a time-varying delay.
    varying : bool
        Search the upper end of a time-varying delay ``[lower, upper]`` (with ``rate``).
    rate : float, optional
        Bound on the delay derivative (continuous time, ``varying`` only).
    tol : float
        Relative resolution of the edges (continuous time), in ``[MIN_TOL, MAX_TOL]``.
    cap : float, optional
        Largest delay searched (default ``1e4`` time scales ``1/(‖A‖+‖A_d‖)`` in
        continuous time, 200 samples in discrete time); an interval reaching it is
        reported as ending there (``stopped`` says so). The delay-independent criterion
        does not depend on the delay: it is tested once at a positive delay and gives
        ``upper = inf`` or nothing.
    scan_max, scan_points : float, int
        Constant delays: above ``lower`` when it is not certified, and above the end of
        each certified interval, delays up to ``scan_max`` are scanned for a further
        interval, on a uniform grid of ``scan_points`` over ``[lower, scan_max]`` (every
        integer in discrete time; default ``scan_max``: 20 time scales, 50 samples).
        Intervals narrower than the grid step may be missed.
    margin, solver, reuse
        Passed to :func:`lmi.certify`.
    max_solves : int
        Cap on the number of LMI solves; when reached, the search stops and keeps what it
        has certified (``stopped`` names the cap).

    Returns
    -------
    MaxDelayResult

    Raises
    ------
    LmiInputError
        Unknown criterion; ``tol`` not finite or outside ``[MIN_TOL, MAX_TOL]``; a
        non-positive ``cap``, ``scan_max``, ``scan_points`` or ``max_solves``; a negative
        or (discrete) fractional ``lower``; a rate bound without ``varying``.
    """
    check_criterion(criterion)
    tol = _check_tol(tol)
    _check_positive("max_solves", max_solves, integer=True)
    _check_positive("scan_points", scan_points, integer=True)
    _check_positive("cap", cap)
    _check_positive("scan_max", scan_max)
    if not math.isfinite(lower) or lower < 0:
        raise LmiInputError("delay.min", f"must be a non-negative number, got {lower}")
    if rate is not None and not varying:
        raise LmiInputError("delay.rate", "a rate bound needs a time-varying delay")
    s = _Search(system, criterion, float(lower), varying, rate, tol, margin, solver, reuse,
                int(max_solves))  # fmt: skip
    if system.discrete:
        if lower != round(lower):
            raise LmiInputError("delay.min", f"discrete delays are integers, got {lower}")
        s.cap = 200.0 if cap is None else float(math.floor(cap))
        s.scan_max = 50.0 if scan_max is None else float(math.floor(scan_max))
    else:
        scale = _scale(system)
        s.cap = 1e4 * scale if cap is None else float(cap)
        s.scan_max = 20 * scale if scan_max is None else float(scan_max)
    s.scan_points = int(scan_points)
    try:
        if criterion == "delay-independent":
            s.delay_independent()
        elif varying:
            s.varying_search()
        elif system.discrete:
            s.discrete_constant()
        else:
            s.continuous_constant()
    except _SolveCap:
        s.stopped = f"the cap of {s.max_solves} LMI solves (max_solves) was reached"
    return s.result()


class _Search:
    """State of one search: the certificates kept, the intervals they cover, the budget."""

    def __init__(self, system, criterion, lower, varying, rate, tol, margin, solver, reuse,
                 max_solves):  # fmt: skip
        self.system, self.criterion, self.lower = system, criterion, lower
        self.varying, self.rate, self.tol = varying, rate, tol
        self.margin, self.solver, self.reuse = margin, solver, reuse
        self.max_solves = max_solves
        self.n = 0
        self.skipped = 0
        self.certs: list[Certificate] = []
        self.intervals: list[tuple[float, float, list[int]]] = []
        self.failed_above = math.nan
        self.searched_to = math.nan
        self.stopped = ""
        self.scan_step = math.nan
        self.cap = self.scan_max = math.inf
        self.scan_points = 40
        self.scale = _scale(system)
        self.open: tuple[float, float, list[int]] | None = None  # interval being extended

    # -- solves ---------------------------------------------------------------------------
    def _count(self) -> None:
        if self.n >= self.max_solves:
            raise _SolveCap
        self.n += 1

    def _ruled_out(self, delay: Delay) -> Certificate | None:
        """NOT CERTIFIED without a solve when :mod:`lmi.necessary` shows plain instability
        at a delay of the set (no sound criterion certifies it; saves the scan's solves)."""
        reason = necessary_failure(self.system, self.criterion, delay)
        if reason is None:
            return None
        self.skipped += 1
        return Certificate(
            kind="stability", system={}, delay=delay.to_dict(), criterion=self.criterion,
            verdict=Verdict.NOT_CERTIFIED, required_margin=self.margin,
            solver={"message": f"a necessary condition fails: {reason}"},
        )  # fmt: skip

    def point(self, h: float) -> Certificate:
        out = self._ruled_out(Delay.constant(h))
        if out is not None:
            return out
        self._count()
        return certify(self.system, self.criterion, Delay.constant(h), margin=self.margin,
                       solver=self.solver, reuse=self.reuse)  # fmt: skip

    def interval(self, h: float) -> Certificate:
        self._count()
        if h == self.lower:
            delay = Delay.constant(h) if self.rate is None else Delay.interval(h, h, self.rate)
        else:
            delay = Delay.interval(self.lower, h, self.rate)
        return certify(self.system, self.criterion, delay, margin=self.margin,
                       solver=self.solver, reuse=self.reuse)  # fmt: skip

    def piece(self, a: float, b: float) -> Certificate:
        self._count()
        return certify_range(self.system, self.criterion, a, b, margin=self.margin,
                             solver=self.solver, reuse=self.reuse)  # fmt: skip

    def keep(self, cert: Certificate) -> int:
        self.certs.append(cert)
        return len(self.certs) - 1

    def close(self, lo: float, hi: float, by: list[int], failed: float = math.nan) -> None:
        if not self.intervals:
            self.failed_above = failed
        if not math.isnan(self.searched_to) and math.isfinite(hi):
            self.searched_to = max(self.searched_to, hi)
        self.intervals.append((lo, hi, by))
        self.open = None

    # -- searches -------------------------------------------------------------------------
    def delay_independent(self) -> None:
        # the LMI does not depend on the delay > 0 (at 0 it degenerates to Lyapunov for A + Ad)
        unit = 1.0 if self.system.discrete else self.scale
        cert = (self.interval(self.lower + unit) if self.varying
                else self.point(max(self.lower, unit)))  # fmt: skip
        if cert.certified:
            self.close(self.lower, math.inf, [self.keep(cert)])

    def varying_search(self) -> None:
        """Upper end of a time-varying delay: one certificate covers the whole interval."""
        disc = self.system.discrete
        c = self.interval(self.lower)
        if not c.certified:
            return
        good, best, step = self.lower, c, 1.0 if disc else self.scale
        bad = math.nan
        try:
            while good < self.cap:
                trial = min(self.cap, good + step)
                c = self.interval(trial)
                if not c.certified:
                    bad = trial
                    break
                good, best, step = trial, c, 2 * step
            if math.isnan(bad):
                self.stopped = f"reached the delay cap {self.cap:g}; not searched beyond"
            else:
                while bad - good > (1.0 if disc else self.tol * max(good, self.scale)):
                    mid = math.floor(0.5 * (good + bad)) if disc else 0.5 * (good + bad)
                    if mid <= good:
                        break
                    c = self.interval(mid)
                    if c.certified:
                        good, best = mid, c
                    else:
                        bad = mid
        finally:
            self.close(self.lower, good, [self.keep(best)], bad)

    def discrete_constant(self) -> None:
        """Every integer on its own; runs of certified integers are the intervals."""
        d = int(self.lower)
        try:
            while d <= self.cap:
                if self.open is None and d > self.scan_max:
                    break
                c = self.point(d)
                if c.certified:
                    i = self.keep(c)
                    if self.open is None:
                        self.open = (d, d, [i])
                    else:
                        self.open = (self.open[0], d, [*self.open[2], i])
                elif self.open is not None:
                    self.close(*self.open, failed=d)
                self.searched_to = d
                d += 1
            if self.open is not None:
                self.stopped = f"reached the delay cap {self.cap:g}; not searched beyond"
        finally:
            if self.open is not None:
                self.close(*self.open)

    def continuous_constant(self) -> None:
        """March with range certificates; scan for further intervals up to ``scan_max``."""
        lo0 = self.lower
        span = self.scan_max - lo0
        self.scan_step = span / self.scan_points if span > 0 else math.nan
        try:
            c = self.point(lo0)
            self.searched_to = pos = lo0
            found = (lo0, c) if c.certified else None
            while True:
                if found is None:
                    if not span > 0:
                        break
                    k = math.floor((pos - lo0) / self.scan_step) + 1
                    while found is None and k <= self.scan_points:
                        g = lo0 + k * self.scan_step
                        c = self.point(g)
                        self.searched_to = max(self.searched_to, g)
                        found, k = ((g, c) if c.certified else None), k + 1
                    if found is None:
                        break
                g, gc = found
                # from a certified delay, pieces down to the island's lower edge (not below
                # the previous interval) and up to its upper edge
                self.open = (g, g, [self.keep(gc)])
                if g > pos:
                    self._march(g, pos, down=True)
                top = self._march(g, self.cap, down=False)
                self.searched_to = max(self.searched_to, top)
                if top >= self.cap:
                    self.stopped = f"reached the delay cap {self.cap:g}; not searched beyond"
                    break
                pos, found = top, None
                if top >= self.scan_max:
                    break
        finally:
            if self.open is not None:
                self.close(*self.open)

    def _march(self, start: float, limit: float, down: bool) -> float:
        """Extend ``self.open`` from ``start`` towards ``limit`` by range pieces; closes it
        when going up. Returns the end reached."""
        a, step = start, self.scale
        failed = math.nan
        if down:
            step = min(step, start - limit)
        while step >= self.tol * max(a, self.scale) and (a > limit if down else a < limit):
            lo, hi = (max(a - step, limit), a) if down else (a, min(a + step, limit))
            r = self.piece(lo, hi)
            if r.certified:
                i = self.keep(r)
                s0, s1, by = self.open
                by = [b for b in by if self.certs[b].kind == RANGE_KIND]  # pieces replace the point
                self.open = (lo, s1, [i, *by]) if down else (s0, hi, [*by, i])
                a, step = (lo if down else hi), 2 * step
                if down:
                    step = min(step, a - limit)
                failed = math.nan
            else:
                failed = hi  # the last failure is at the end finally reached
                step *= 0.5
        if not down:
            lo, hi, by = self.open
            if self.intervals and self.intervals[-1][1] == lo:  # reached the previous interval
                plo, _, pby = self.intervals.pop()
                lo, by = plo, [*pby, *by]
            self.close(lo, hi, by, failed)
        return a

    def result(self) -> MaxDelayResult:
        # keep only the certificates an interval uses, renumbered in increasing delay
        used = list(dict.fromkeys(i for _, _, by in self.intervals for i in by))
        new = {old: k for k, old in enumerate(used)}
        certs = [self.certs[i] for i in used]
        covers = [[new[i] for i in by] for _, _, by in self.intervals]
        spans = [(lo, hi) for lo, hi, _ in self.intervals]
        found = bool(spans)
        lower, upper = spans[0] if found else (self.lower, math.nan)
        first = certs[covers[0][-1]] if found else None
        search = {"lower": self.lower, "tol": self.tol, "cap": self.cap,
                  "scan_max": self.scan_max, "scan_step": self.scan_step,
                  "max_solves": self.max_solves, "ruled_out": self.skipped}  # fmt: skip
        return MaxDelayResult(
            found, lower, upper, first, self.failed_above if found else self.lower, self.n,
            self.varying, spans, covers, certs, self.searched_to, self.stopped,
            self.criterion, self.system, self.rate if self.varying else None, self.margin,
            search,
        )  # fmt: skip
