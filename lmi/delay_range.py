"""Certificates over a whole range of constant delays, and the cover a delay search claims.

**Range certificate** (kind ``"delay-range"``, continuous time). For the constant-delay
criteria (Jensen, Wirtinger, Bessel–Legendre) every LMI term is ``c_k(h) sym(L_k^T V R_k)``
with ``L_k``, ``R_k`` independent of ``h > 0`` and ``c_k`` a polynomial of degree at most 2
in ``h``; the only ``h^2`` terms are ``-h^2 A_0^T R A_0`` with ``R ≻ 0``. For fixed decision
matrices the LMI matrix is therefore ``M(h) = M_0 + h M_1 + h^2 D`` with ``D ⪯ 0``, and for
``h = θa + (1-θ)b``

.. math::

    M(h) = θ M(a) + (1-θ) M(b) - θ(1-θ)(b-a)^2 D \\succeq θ M(a) + (1-θ) M(b),

so matrices that pass the LMIs at both ends ``a < b`` pass them at every ``h`` in between:
one set of matrices certifies every constant delay in ``[a, b]``. At ``h = 0`` the
criterion's program uses the reduced vector ``x_h = x`` (a congruence of the full-vector
``M(0)`` used here), so ``a = 0`` is covered too. The structure is not taken on trust: the
programs are rebuilt at several delays, the coefficients fitted and checked, and a
coefficient of ``h^2`` is accepted only on a term ``c sym(L^T V L)`` with ``c < 0`` and
``V`` a positive (re-checked) variable, which makes ``D ⪯ 0`` exact.

**Cover** (kind ``"delay-cover"``). What a delay search (:func:`lmi.max_delay`) claims:
intervals of delays, each with the certificates (earlier in the same file) whose delay sets
cover it. Re-verification re-derives the covered set from those certificates and refuses a
claim they do not cover.

numpy only (no cvxpy import): used by :mod:`lmi.verify`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from lmi.certificate import Certificate, Verdict
from lmi.criteria import build_stability_program
from lmi.errors import CertificateError, LmiInputError
from lmi.spec import Lmi, Program, Term
from lmi.system import Delay, DelaySystem

if TYPE_CHECKING:  # pragma: no cover
    from lmi.verify import VerifyReport

__all__ = [
    "COVER",
    "KIND",
    "check_cover",
    "covered_set",
    "range_check_program",
    "range_program",
]

#: Kind of a certificate over every constant delay in ``[min, max]``.
KIND = "delay-range"
#: Kind of a delay search's claim.
COVER = "delay-cover"
#: Delays at which the criterion's coefficients are sampled (fit) and probed (check).
_NODES = (1.0, 2.0, 3.0)
_PROBE = 4.0
#: Relative agreement demanded between the fitted polynomial and the builder's coefficient.
_COEF_RTOL = 1e-12


def _fit(system: DelaySystem, criterion: str) -> tuple[Program, list[list[np.ndarray]]]:
    """The program at ``h = 1`` and, per LMI and term, coefficients ``(c0, c1, c2)``."""
    progs = [build_stability_program(system, criterion, Delay.constant(h))
             for h in (*_NODES, _PROBE)]  # fmt: skip
    base = progs[0]
    for p in progs[1:]:
        _same_structure(base, p, criterion)
    coefs: list[list[np.ndarray]] = []
    for i, lmi in enumerate(base.lmis):
        row = []
        for k in range(len(lmi.terms)):
            v1, v2, v3, v4 = (p.lmis[i].terms[k].coef for p in progs)
            c2 = 0.5 * (v1 - 2.0 * v2 + v3)  # nodes 1, 2, 3
            c1 = (v2 - v1) - 3.0 * c2
            c0 = v1 - c1 - c2
            c = np.array([c0, c1, c2])
            _agrees(c, _PROBE, v4, criterion)
            row.append(c)
        coefs.append(row)
    for lmi, row in zip(base.lmis, coefs, strict=True):
        for t, c in zip(lmi.terms, row, strict=True):
            if c[2] == 0.0:
                continue
            positive = t.var is not None and base.var(t.var).positive
            if not (c[2] < 0 and positive and np.array_equal(t.left, t.right)):
                raise LmiInputError(
                    "criterion",
                    f"{criterion}: an h^2 term of LMI {lmi.name!r} is not -c L^T V L with V "
                    "positive; the LMIs are not concave in h, no range certificate",
                )
    return base, coefs


def _same_structure(a: Program, b: Program, criterion: str) -> None:
    bad = LmiInputError("criterion", f"{criterion}: the LMI structure changes with the delay; "
                        "no range certificate")  # fmt: skip
    if [v for v in a.variables] != [v for v in b.variables] or len(a.lmis) != len(b.lmis):
        raise bad
    for la, lb in zip(a.lmis, b.lmis, strict=True):
        if la.name != lb.name or la.dim != lb.dim or len(la.terms) != len(lb.terms):
            raise bad
        for ta, tb in zip(la.terms, lb.terms, strict=True):
            if ta.var != tb.var or not np.array_equal(ta.right, tb.right):
                raise bad
            if (ta.left is None) != (tb.left is None) or (
                ta.left is not None and not np.array_equal(ta.left, tb.left)
            ):
                raise bad


def _poly(c: np.ndarray, h: float) -> float:
    return float(c[0] + c[1] * h + c[2] * (h * h))


def _agrees(c: np.ndarray, h: float, value: float, criterion: str) -> None:
    if abs(_poly(c, h) - value) > _COEF_RTOL * max(1.0, abs(value)):
        raise LmiInputError(
            "criterion",
            f"{criterion}: an LMI coefficient is not a polynomial of degree <= 2 in h; "
            "no range certificate",
        )


def range_program(system: DelaySystem, criterion: str, lower: float, upper: float) -> Program:
    """The LMIs of ``criterion`` at the delays ``lower`` and ``upper``, one set of matrices.

    Parameters
    ----------
    system : DelaySystem
        Continuous-time system.
    criterion : str
        ``"jensen"``, ``"wirtinger"`` or ``"bessel-legendre-N"`` (any criterion whose
        programs pass the structure checks of the module docstring).
    lower, upper : float
        ``0 <= lower < upper``, finite.

    Returns
    -------
    Program
        The criterion's variables; each LMI twice, named ``"<name>@min"`` and
        ``"<name>@max"``. Matrices that pass it certify every constant delay in
        ``[lower, upper]`` (module docstring).

    Raises
    ------
    LmiInputError
        Discrete system, a bad range, or a criterion whose LMIs are not concave quadratic
        in the delay.
    """
    if system.discrete:
        raise LmiInputError("domain", "range certificates are for continuous time")
    lo, hi = float(lower), float(upper)
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi):
        raise LmiInputError("delay", f"a range needs finite 0 <= min < max, got [{lo}, {hi}]")
    base, coefs = _fit(system, criterion)
    for h in (lo, hi):
        if h > 0:  # the builder itself at the ends: the fitted polynomial must reproduce it
            prog = build_stability_program(system, criterion, Delay.constant(h))
            _same_structure(base, prog, criterion)
            for lmi, row in zip(prog.lmis, coefs, strict=True):
                for t, c in zip(lmi.terms, row, strict=True):
                    _agrees(c, h, t.coef, criterion)
    lmis = []
    for tag, h in (("min", lo), ("max", hi)):
        for lmi, row in zip(base.lmis, coefs, strict=True):
            terms = [Term(_poly(c, h), t.var, t.left, t.right)
                     for t, c in zip(lmi.terms, row, strict=True)]  # fmt: skip
            lmis.append(Lmi(f"{lmi.name}@{tag}", lmi.dim, terms))
    return Program(base.criterion, list(base.variables), lmis,
                   parameters={"h_min": lo, "h_max": hi})  # fmt: skip


def range_check_program(cert: Certificate, system: DelaySystem) -> tuple[Program, float, float]:
    """The LMIs a CERTIFIED ``delay-range`` certificate's matrices must pass, and its range.

    Returns
    -------
    program : Program
        The criterion's LMIs at both ends of the stored range (:func:`range_program`).
    lo, hi : float
        The stored range.

    Raises
    ------
    CertificateError
        Malformed delay, or a criterion without a range argument.
    """
    lo, hi = _range_of(cert.delay, "delay")
    try:
        program = range_program(system, cert.criterion, lo, hi)
    except LmiInputError as exc:
        raise CertificateError(exc.field, str(exc).partition(": ")[2]) from None
    return program, lo, hi


def _range_of(value: Any, name: str) -> tuple[float, float]:
    if not isinstance(value, dict) or set(value) != {"min", "max"}:
        raise CertificateError(name, f"expected {{'min': a, 'max': b}}, got {value!r}")
    try:
        lo, hi = float(value["min"]), float(value["max"])
    except (KeyError, TypeError, ValueError):
        raise CertificateError(name, f"expected numbers min and max, got {value!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi):
        raise CertificateError(name, f"need finite 0 <= min < max, got [{lo}, {hi}]")
    return lo, hi


# ---------------------------------------------------------------------------------------
# what one certificate covers


def covered_set(
    kind: str,
    criterion: str,
    delay: dict[str, Any],
    discrete: bool,
    constant: bool,
    rate: float | None = None,
) -> tuple[float, float] | None:
    """The delays one CERTIFIED certificate covers, as a closed interval (None: none).

    Parameters
    ----------
    kind, criterion, delay : str, str, dict
        The certificate's kind, criterion and stored delay.
    discrete : bool
        Discrete time: the interval stands for the integers in it.
    constant : bool
        The claim is about constant delays (else time-varying delays with ``rate``).
    rate : float, optional
        Claimed rate bound of a time-varying claim (None: unknown rate).

    Notes
    -----
    Constant delays are covered by: a constant-delay certificate (its point; the
    delay-independent criterion at a positive delay: every delay ``>= 0``); a
    ``delay-range`` certificate (its interval); a time-varying certificate on ``[l, u]``
    with no rate bound or a bound ``>= 0`` (a constant delay has ``dh/dt = 0``).
    Time-varying delays with rate ``mu`` are covered only by one time-varying certificate
    whose rate bound is absent or, when ``mu`` is given, at least ``mu`` (on ``[0, inf)``
    for the continuous delay-independent criterion), or, for the degenerate interval
    ``[d, d]``, by a constant-delay certificate at ``d``.
    """
    if kind == KIND:
        if not constant or discrete:
            return None
        return _range_of(delay, "delay")
    if kind != "stability":
        return None
    d = Delay.from_json(delay)
    if d.is_constant:
        if criterion == "delay-independent" and d.lower > 0 and constant:
            return (0.0, math.inf)
        return (d.lower, d.lower)  # a delay in [d, d] is constant, whatever its rate
    cert_rate = d.rate  # >= 0 (Delay refuses a negative bound): a constant delay has rate 0
    if not constant and cert_rate is not None and (rate is None or rate > cert_rate):
        return None
    if criterion == "delay-independent" and not discrete:
        return (0.0, math.inf)
    return (d.lower, d.upper)


def _covers(pieces: list[tuple[float, float]], lo: float, hi: float, discrete: bool) -> bool:
    """Does the union of closed ``pieces`` contain ``[lo, hi]`` (its integers if discrete)?"""
    if discrete:
        need = lo
        while need <= hi:
            nxt = None
            for a, b in pieces:
                if a <= need <= b:
                    nxt = math.floor(b) + 1 if math.isfinite(b) else math.inf
                    break
            if nxt is None:
                return False
            need = nxt
        return True
    reach = lo
    for a, b in sorted(pieces):
        if a > reach:
            break
        reach = max(reach, b)
        if reach >= hi:
            return True
    return reach >= hi


def _number(value: Any, name: str, allow_inf: bool = False) -> float:
    if isinstance(value, str) and allow_inf and value == "inf":
        return math.inf
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise CertificateError(name, f"expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise CertificateError(name, f"must be finite, got {value!r}")
    return v


def _canon(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"))


def check_cover(
    cert: Certificate, digests: Sequence[str], reports: Sequence[VerifyReport]
) -> tuple[list[tuple[float, float]], str]:
    """Re-derive a CERTIFIED ``delay-cover`` claim from the verified certificates before it.

    Parameters
    ----------
    cert : Certificate
        The claim (digest checked, verdict CERTIFIED): ``parameters.delays``
        (``"constant"`` or ``"time-varying"``), ``parameters.rate``, ``parameters.terms``
        (``index``, ``kind``, ``digest`` of each certificate used) and ``bounds.intervals``
        (``min``, ``max`` and ``by``: the indices of the certificates covering it).
    digests, reports : sequences
        Stored digests and verification reports of the certificates before it.

    Returns
    -------
    intervals : list of (float, float)
        The claimed intervals, each re-derived.
    summary : str

    Raises
    ------
    CertificateError
        A referenced certificate missing, later in the file, with another digest, not
        certified, for another system or criterion; an interval its certificates do not
        cover; malformed fields.
    """
    params, bounds = cert.parameters, cert.bounds
    delays = params.get("delays")
    if delays not in ("constant", "time-varying"):
        raise CertificateError("parameters.delays", f"expected 'constant' or 'time-varying', "
                               f"got {delays!r}")  # fmt: skip
    constant = delays == "constant"
    rate = params.get("rate")
    rate = None if rate is None else _number(rate, "parameters.rate")
    try:
        system = DelaySystem.from_dict(cert.system)
    except LmiInputError as exc:
        raise CertificateError(f"system.{exc.field}", str(exc)) from None
    terms = params.get("terms")
    if not isinstance(terms, list) or not terms:
        raise CertificateError("parameters.terms", "expected a non-empty list")
    sets: dict[int, tuple[float, float]] = {}
    for k, t in enumerate(terms):
        f = f"parameters.terms[{k}]"
        if not isinstance(t, dict) or set(t) != {"index", "kind", "digest"}:
            raise CertificateError(f, "expected {'index', 'kind', 'digest'}")
        i = t["index"]
        if isinstance(i, bool) or not isinstance(i, int) or not 0 <= i < len(reports):
            raise CertificateError(f"{f}.index", f"certificate [{i}] is not before the claim "
                                   f"({len(reports)} precede it)")  # fmt: skip
        rep = reports[i]
        if t["digest"] != digests[i]:
            raise CertificateError(f"{f}.digest", f"certificate [{i}] is not the one the claim "
                                   "was made from (digest differs)")  # fmt: skip
        if t["kind"] != rep.kind:
            raise CertificateError(f"{f}.kind", f"certificate [{i}] is a {rep.kind!r}")
        if not rep.certified:
            raise CertificateError(f"{f}.index", f"certificate [{i}] is not certified "
                                   f"(claims {rep.verdict.value})")  # fmt: skip
        v = rep.verified
        if _canon(v.get("system")) != _canon(cert.system):
            raise CertificateError(f"{f}.index", f"certificate [{i}] is for another system")
        if v.get("criterion") != cert.criterion:
            got = v.get("criterion")
            raise CertificateError(f"{f}.index", f"certificate [{i}] uses criterion {got!r}, "
                                   f"the claim {cert.criterion!r}")  # fmt: skip
        s = covered_set(rep.kind, cert.criterion, v["delay"], system.discrete, constant, rate)
        if s is None:
            raise CertificateError(f"{f}.index", f"certificate [{i}] ({rep.kind}, delay "
                                   f"{v['delay']}) covers no {delays} delay claimed")  # fmt: skip
        sets[i] = s
    intervals = bounds.get("intervals")
    if not isinstance(intervals, list) or not intervals:
        raise CertificateError("bounds.intervals", "expected a non-empty list")
    out: list[tuple[float, float]] = []
    parts = []
    for j, item in enumerate(intervals):
        f = f"bounds.intervals[{j}]"
        if not isinstance(item, dict) or set(item) != {"min", "max", "by"}:
            raise CertificateError(f, "expected {'min', 'max', 'by'}")
        lo = _number(item["min"], f"{f}.min")
        hi = _number(item["max"], f"{f}.max", allow_inf=True)
        if not 0 <= lo <= hi:
            raise CertificateError(f, f"need 0 <= min <= max, got [{lo}, {hi}]")
        if system.discrete and (lo != round(lo) or (math.isfinite(hi) and hi != round(hi))):
            raise CertificateError(f, f"discrete delays are integers, got [{lo}, {hi}]")
        by = item["by"]
        if (not isinstance(by, list) or not by
                or any(isinstance(b, bool) or not isinstance(b, int) or b not in sets
                       for b in by)):  # fmt: skip
            raise CertificateError(f"{f}.by", f"expected indices among the terms, got {by!r}")
        pieces = [sets[b] for b in by]
        ok = (_covers(pieces, lo, hi, system.discrete) if constant
              else any(a <= lo and hi <= b for a, b in pieces))  # fmt: skip
        if not ok:
            raise CertificateError(
                f, f"[{lo:.6g}, {hi:.6g}] is not covered by certificates {by}: the claimed "
                "range is not re-derivable from the stored certificates",
            )  # fmt: skip
        out.append((lo, hi))
        parts.append(f"[{lo:.6g}, {hi:.6g}] by {len(by)} certificate(s)")
    what = ("every integer delay" if system.discrete else "every delay") if constant else (
        "time-varying delays" + ("" if rate is None else f" (rate <= {rate:g})"))  # fmt: skip
    summary = f"{COVER}/{cert.criterion}: CERTIFIED re-derived, {what} in " + "; ".join(parts)
    return out, summary


def cover_claim(
    system: DelaySystem,
    criterion: str,
    constant: bool,
    rate: float | None,
    intervals: Sequence[tuple[float, float, Sequence[int]]],
    certificates: Sequence[Certificate],
    digests: Sequence[str],
    margin: float,
    search: dict[str, Any],
    versions: dict[str, str],
) -> Certificate:
    """The ``delay-cover`` certificate of a search (``intervals``: ``(min, max, by)``)."""
    used = list(dict.fromkeys(i for _, _, by in intervals for i in by))
    return Certificate(
        kind=COVER,
        system=system.to_dict(),
        delay={"delays": "constant" if constant else "time-varying"},
        criterion=criterion,
        verdict=Verdict.CERTIFIED if intervals else Verdict.NOT_CERTIFIED,
        required_margin=margin,
        parameters={
            "delays": "constant" if constant else "time-varying",
            "rate": rate,
            "terms": [
                {"index": i, "kind": certificates[i].kind, "digest": digests[i]} for i in used
            ],
            "search": search,
        },
        bounds={"intervals": [{"min": lo, "max": hi, "by": list(by)} for lo, hi, by in intervals]},
        versions=versions,
    )
