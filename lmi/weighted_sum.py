"""Weighted sums of verified bounds: a certificate whose total the checker re-derives.

A bound assembled from several certificates (superposition of a linear system's responses
to separate inputs, say) is ``total = sum_i w_i b_i + sum_j o_j``, with ``b_i`` a bound of
the certificate at index ``i`` of the same file, ``w_i >= 0`` a stated weight and ``o_j >= 0``
a stated offset. The weights and offsets are *assumptions* of the caller (input magnitudes,
a separately computed response): nothing here can check them. What the checker does check
(:func:`check_sum`, called by :func:`lmi.verify_certificates`) is that each ``b_i`` follows
from the component's *verified* data, not from a stored bound field, and that the stated
total is not below the recomputed one (no downward tolerance):

* ellipsoid ``{x : x^T P x <= 1}`` (valid for ``||w|| <= w_bar``): ``state`` (``||x||``),
  ``output_norm`` (``||C x||``), ``output:i`` (``|c_i^T x|``) from the re-checked ``P`` by
  :func:`peak_bound`; ``per_unit`` divides by ``w_bar`` (the ellipsoid LMI is linear in the
  input bound: ``P (w_bar / w')^2`` certifies ``||w|| <= w'``);
* gaussian: ``radius``, ``output:i``, ``simultaneous:i``, the radii the checker recomputed;
* peak-gain (:mod:`lmi.peak_gain`): ``gain``, the peak-to-peak gain bound the checker
  recomputed, and ``gain:i``, the same bound for output row ``i`` alone (on
  ``sup |y_i| / sup ||w||``), per unit input by definition (``per_unit`` changes nothing).

Rounding is outward: every bound, product and partial sum is rounded up (``math.nextafter``),
so the recomputed total is an upper bound of the exact one for the verified matrices.
:func:`bound_sum` states ``total * (1 + STATED_MARGIN)`` rounded up, so a checker whose
round-off differs by less than that (another BLAS) still finds ``stated >= recomputed``.

Sum format: a sum written by :func:`bound_sum` carries ``parameters.sum_format`` =
:data:`SUM_FORMAT` (2) and is held to ``stated >= recomputed`` exactly. A sum without the
field is a format-1 sum, written before the stated margin existed (its total was the
recomputed one itself); for those alone the old rule ``stated >= recomputed (1 - SUM_RTOL)``
still applies, and the checker's summary says so when that tolerance was needed (a forger
who drops the field, and redoes the digest, gains at most that 1e-12). Any other
``sum_format`` is refused.

A sum only states arithmetic over verified bounds; what the sum *means* (superposition, the
probability of a Gaussian radius) is the caller's statement.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from lmi.certificate import Certificate, Verdict
from lmi.errors import CertificateError, LmiInputError

if TYPE_CHECKING:
    from lmi.verify import VerifyReport

__all__ = [
    "CRITERION",
    "KIND",
    "PEAK_MARGIN",
    "STATED_MARGIN",
    "SUM_FORMAT",
    "SUM_RTOL",
    "SumTerm",
    "bound_sum",
    "check_sum",
    "component_bound",
    "peak_bound",
]

#: Certificate ``kind`` and ``criterion`` of a weighted sum.
KIND = "sum"
CRITERION = "weighted-sum"
#: Relative tolerance of a stated term against the recomputed ``w_i b_i`` (and, for format-1
#: sums only, of the stated total below the recomputed one).
SUM_RTOL = 1e-12
#: Relative upward margin :func:`bound_sum` adds to the stated total.
STATED_MARGIN = 4.0 * SUM_RTOL
#: ``parameters.sum_format`` of the sums written now (``stated >= recomputed``, no tolerance).
SUM_FORMAT = 2
#: Relative eigenvalue margin demanded of ``P - C^T C / g`` by :func:`peak_bound` (far above
#: the round-off of forming it and of ``eigvalsh``, about ``n`` eps).
PEAK_MARGIN = 1e-12
#: Bounds a term may use, per component kind (``output:i`` and ``simultaneous:i`` indexed).
BOUNDS = {"ellipsoid": ("state", "output_norm", "output:i"),
          "gaussian": ("radius", "output:i", "simultaneous:i"),
          "peak-gain": ("gain", "gain:i")}  # fmt: skip
_EPS = float(np.finfo(float).eps)


def _up(x: float) -> float:
    """The next float above ``x`` (an upper bound of the exact result of one rounded op)."""
    return math.nextafter(x, math.inf)


@dataclass(frozen=True)
class SumTerm:
    """One term ``weight * bound`` of a weighted sum.

    Attributes
    ----------
    index : int
        Position of the component certificate in the file (before the sum).
    bound : str
        ``"state"``, ``"output_norm"``, ``"output:<i>"`` (ellipsoid); ``"radius"``,
        ``"output:<i>"``, ``"simultaneous:<i>"`` (gaussian); ``"gain"``, ``"gain:<i>"``
        (peak-gain of all outputs / of output ``i``, per unit input); outputs counted from 0.
    weight : float
        Non-negative finite multiplier (a stated assumption, e.g. an input magnitude).
    per_unit : bool
        Ellipsoids: the bound per unit of the certificate's ``w_bar``; a peak gain is per
        unit input either way; refused for gaussians.
    label : str
        What the term is, for people.
    """

    index: int
    bound: str
    weight: float
    per_unit: bool = False
    label: str = ""


def _as_float(value: Any, name: str) -> float:
    """``float(value)``; an integer too large for a float is a named error, not OverflowError."""
    try:
        return float(value)
    except OverflowError:
        raise CertificateError(name, "integer too large for a float") from None


def _weight(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
        raise CertificateError(name, f"must be a number, got {value!r}")
    v = _as_float(value, name)
    if not (math.isfinite(v) and v >= 0.0):
        raise CertificateError(name, f"must be a non-negative finite number, got {value!r}")
    return v


def peak_bound(P: Any, C: Any = None) -> float:
    """Upper bound on ``max ||C x||`` over the ellipsoid ``{x : x^T P x <= 1}``, round-off safe.

    The exact value is :math:`\\sqrt{\\lambda_{\\max}(C P^{-1} C^T)}` (``C = I``:
    :math:`1/\\sqrt{\\lambda_{\\min}(P)}`). The computed ``g`` is inflated by
    ``delta = 4 * PEAK_MARGIN * cond(P)`` (quadrupled up to three times if needed) and
    accepted only if :math:`P - C^T C / g'` has a relative minimum eigenvalue of at least
    :data:`PEAK_MARGIN`; then :math:`\\|Cx\\|^2 \\le g' x^T P x \\le g'` on the ellipsoid,
    whatever the round-off of the solve.

    Parameters
    ----------
    P : array_like, shape (n, n)
        Symmetric positive definite (symmetrised here).
    C : array_like, shape (m, n), optional
        Output rows (identity if None).

    Returns
    -------
    float
        ``sqrt(g')`` rounded up.

    Raises
    ------
    CertificateError
        ``P`` not finite, not square or not positive definite (field ``matrices.P``), ``C``
        misshaped (``system.outputs``) or no inflation up to ``64 delta`` passes the test.
    """
    P = np.asarray(P, dtype=float)
    if P.ndim != 2 or P.shape[0] != P.shape[1] or not np.all(np.isfinite(P)):
        raise CertificateError("matrices.P", "expected a finite square matrix")
    P = 0.5 * (P + P.T)
    n = P.shape[0]
    lam = np.linalg.eigvalsh(P)
    if not lam[0] > 0.0:
        raise CertificateError("matrices.P", f"not positive definite (min eigenvalue {lam[0]:.3e})")
    if C is None:
        C = np.eye(n)
        g = 1.0 / float(lam[0])
    else:
        C = np.atleast_2d(np.asarray(C, dtype=float))
        if C.shape[1] != n or not np.all(np.isfinite(C)):
            raise CertificateError("system.outputs", f"expected finite rows of length {n}")
        G = C @ np.linalg.solve(P, C.T)
        g = float(np.linalg.eigvalsh(0.5 * (G + G.T))[-1])
    if not np.any(C):
        return 0.0
    ctc = C.T @ C
    p_norm, c_norm = float(lam[-1]), float(np.linalg.norm(ctc, 2))
    delta = 4.0 * PEAK_MARGIN * float(lam[-1] / lam[0])
    for factor in (1.0, 4.0, 16.0, 64.0):
        g_up = _up(max(g, 0.0) * (1.0 + factor * delta + 4.0 * _EPS))
        if not g_up > 0.0:
            continue
        m = P - ctc / g_up
        margin = float(np.linalg.eigvalsh(0.5 * (m + m.T))[0]) / (p_norm + c_norm / g_up)
        if margin >= PEAK_MARGIN:
            return _up(math.sqrt(g_up))
    raise CertificateError(
        "matrices.P",
        f"the output peak sqrt({g:.9g}) cannot be certified against round-off "
        f"(cond(P) = {lam[-1] / lam[0]:.3e})",
    )


def _indexed(bound: str, allowed: tuple[str, ...], field: str) -> tuple[str, int | None]:
    name, sep, idx = bound.partition(":")
    if not sep and name in allowed:
        return name, None
    # ASCII digits only: str.isdigit() also accepts '²' (int() fails) and '١' (int() = 1)
    if sep and f"{name}:i" in allowed and re.fullmatch(r"[0-9]+", idx):
        return name, int(idx)
    raise CertificateError(field, f"unknown bound {bound!r}; allowed {list(allowed)}")


def component_bound(
    kind: str, verified: Mapping[str, Any], bound: str, per_unit: bool = False,
    field: str = "bound",
) -> float:  # fmt: skip
    """One bound of a verified component, re-derived from its verified data, rounded up.

    Parameters
    ----------
    kind : {"ellipsoid", "gaussian", "peak-gain"}
        The component's kind.
    verified : mapping
        :attr:`lmi.VerifyReport.verified` of the component: ``P``, ``C`` and ``w_bar``
        (ellipsoid), the recomputed ``radius``, ``outputs``, ``simultaneous`` (gaussian) or
        the recomputed ``gain`` and ``output_gains`` (peak-gain).
    bound : str
        See :class:`SumTerm`.
    per_unit : bool
        Divide by the ellipsoid's ``w_bar``.
    field : str
        Field name for error messages.

    Returns
    -------
    float

    Raises
    ------
    CertificateError
        Unknown kind or bound, output index out of range, ``per_unit`` for a gaussian.
    """
    if kind not in BOUNDS:
        raise CertificateError(field, f"a {kind!r} certificate has no bound to sum")
    if not isinstance(bound, str):
        raise CertificateError(field, f"expected a string, got {bound!r}")
    name, idx = _indexed(bound, BOUNDS[kind], field)
    if kind == "peak-gain":  # already per unit input
        if idx is None:
            return _up(float(verified["gain"]))
        outs = verified.get("output_gains", [])
        if idx >= len(outs):
            raise CertificateError(field, f"output {idx} of {len(outs)}")
        return _up(float(outs[idx]))
    if kind == "gaussian":
        if per_unit:
            raise CertificateError(field, "per_unit applies to ellipsoids only")
        # the verified radii are stored per output under "outputs" (bound name "output:i")
        values = verified["outputs" if name == "output" else name]
        if idx is not None:
            if idx >= len(values):
                raise CertificateError(field, f"output {idx} of {len(values)}")
            values = values[idx]
        return _up(float(values))
    P, C = verified["P"], verified["C"]
    if name == "state":
        value = peak_bound(P)
    elif C is None:
        raise CertificateError(field, f"{bound!r} needs the ellipsoid's outputs")
    elif idx is None:
        value = peak_bound(P, C)
    elif idx >= C.shape[0]:
        raise CertificateError(field, f"output {idx} of {C.shape[0]}")
    else:
        value = peak_bound(P, C[idx : idx + 1])
    return _up(value / float(verified["w_bar"])) if per_unit else value


def _evaluate(
    terms: Sequence[SumTerm], offsets: Sequence[tuple[str, float]],
    reports: Sequence[VerifyReport],
) -> tuple[float, list[float], list[float]]:  # fmt: skip
    """Recomputed total, terms and component bounds (all rounded up)."""
    bounds, parts = [], []
    total = 0.0
    for k, t in enumerate(terms):
        rep = reports[t.index]
        b = component_bound(rep.kind, rep.verified, t.bound, t.per_unit,
                            f"parameters.terms[{k}].bound")  # fmt: skip
        part = _up(t.weight * b) if t.weight and b else 0.0
        bounds.append(b)
        parts.append(part)
        total = _up(total + part)
    for _, value in offsets:
        total = _up(total + value) if value else total
    return total, parts, bounds


def _terms_text(terms: Sequence[SumTerm], parts: Sequence[float], bounds: Sequence[float],
                reports: Sequence[VerifyReport]) -> str:  # fmt: skip
    out = []
    for t, p, b in zip(terms, parts, bounds, strict=True):
        unit = " per unit" if t.per_unit else ""
        label = f": {t.label}" if t.label else ""
        out.append(f"{p:.6g} ([{t.index}] {reports[t.index].kind} {t.bound}{unit} "
                   f"{b:.6g} x {t.weight:.6g}{label})")  # fmt: skip
    return " + ".join(out)


def bound_sum(
    certificates: Sequence[Certificate | Mapping[str, Any]],
    terms: Sequence[SumTerm],
    *,
    offsets: Mapping[str, float] | None = None,
    name: str = "",
) -> Certificate:
    """Certificate of ``sum_i weight_i * bound_i + sum(offsets)`` over the given certificates.

    Each referenced component is re-verified (:func:`lmi.verify_certificate`) and its bound
    re-derived exactly as ``fsigc-lmi check`` will, so the stated total is the checker's.

    Parameters
    ----------
    certificates : sequence of Certificate or dict
        The certificates of the file, in file order; the sum must be written after them
        (its terms refer to these positions).
    terms : sequence of SumTerm
        At least one.
    offsets : mapping of str to float, optional
        Stated non-negative additive terms by label (assumptions, not re-derivable).
    name : str
        What the total bounds, for people.

    Returns
    -------
    Certificate
        ``kind="sum"``. CERTIFIED when every component is; otherwise the worst component
        verdict and an infinite total. ``bounds``: ``total`` (the recomputed total times
        ``1 + STATED_MARGIN``, rounded up), ``terms`` (each ``w_i b_i``), ``component_bounds``
        (each ``b_i``).

    Raises
    ------
    LmiInputError
        No terms, an index out of range, a negative or non-finite weight or offset, a bound
        the component does not have (field names like ``terms[1].weight``).
    CertificateError
        A referenced certificate fails its own re-verification.
    """
    from lmi.verify import verify_certificate

    t0 = time.perf_counter()
    terms = list(terms)
    if not terms:
        raise LmiInputError("terms", "a sum needs at least one term")
    offs: list[tuple[str, float]] = []
    for label, value in (offsets or {}).items():
        try:
            offs.append((str(label), _weight(value, f"offsets[{label!r}]")))
        except CertificateError as exc:
            raise LmiInputError(exc.field, str(exc).partition(": ")[2]) from None
    reports: dict[int, VerifyReport] = {}
    for k, t in enumerate(terms):
        if isinstance(t.index, bool) or not isinstance(t.index, int):
            raise LmiInputError(f"terms[{k}].index", f"expected an integer, got {t.index!r}")
        if not 0 <= t.index < len(certificates):
            n_certs = len(certificates)
            raise LmiInputError(f"terms[{k}].index", f"{t.index} not in 0..{n_certs - 1}")
        try:
            _weight(t.weight, f"terms[{k}].weight")
        except CertificateError as exc:
            raise LmiInputError(exc.field, str(exc).partition(": ")[2]) from None
        if t.index not in reports:
            c = certificates[t.index]
            reports[t.index] = verify_certificate(c.to_dict() if isinstance(c, Certificate)
                                                  else dict(c))  # fmt: skip
    parameters: dict[str, Any] = {
        "name": name,
        "terms": [{"index": t.index, "digest": reports[t.index].digest,
                   "kind": reports[t.index].kind, "bound": t.bound, "weight": float(t.weight),
                   "per_unit": bool(t.per_unit), "label": t.label} for t in terms],
        "offsets": [{"label": lab, "value": v} for lab, v in offs],
        "rounding": "upward (each bound, product and partial sum)",
        "sum_format": SUM_FORMAT,
    }  # fmt: skip
    verdicts = [reports[t.index].verdict for t in terms if not reports[t.index].certified]
    if verdicts:
        verdict = (Verdict.NOT_CERTIFIED if Verdict.NOT_CERTIFIED in verdicts
                   else Verdict.INCONCLUSIVE)  # fmt: skip
        bounds: dict[str, Any] = {"total": math.inf}
        status = "a component is not certified"
    else:
        full = [reports.get(i) for i in range(max(reports) + 1)]
        try:
            total, parts, comp = _evaluate(terms, offs, full)  # type: ignore[arg-type]
        except CertificateError as exc:
            raise LmiInputError(exc.field.replace("parameters.", ""),
                                str(exc).partition(": ")[2]) from None  # fmt: skip
        verdict = Verdict.CERTIFIED
        # stated with an upward margin: the checker demands stated >= recomputed, no tolerance
        stated = _up(total * (1.0 + STATED_MARGIN))
        bounds = {"total": stated, "terms": parts, "component_bounds": comp}
        status = "recomputed from the verified components"
    from lmi.certify import versions

    return Certificate(
        kind=KIND,
        system={},
        delay={},
        criterion=CRITERION,
        verdict=verdict,
        required_margin=0.0,  # arithmetic, no eigenvalue margin (tolerance: SUM_RTOL)
        parameters=parameters,
        bounds=bounds,
        solver={"name": "lmi.weighted_sum", "status": status},
        versions=versions(),
        timings={"check": time.perf_counter() - t0},
    )


def _parse_terms(raw: Any) -> list[SumTerm]:
    if not isinstance(raw, list) or not raw:
        raise CertificateError("parameters.terms", "expected a non-empty list")
    out = []
    for k, t in enumerate(raw):
        f = f"parameters.terms[{k}]"
        if not isinstance(t, dict):
            raise CertificateError(f, "expected an object")
        for key in ("index", "digest", "kind", "bound", "weight"):
            if key not in t:
                raise CertificateError(f"{f}.{key}", "missing")
        idx = t["index"]
        if isinstance(idx, bool) or not isinstance(idx, int):
            raise CertificateError(f"{f}.index", f"expected an integer, got {idx!r}")
        per_unit = t.get("per_unit", False)
        if not isinstance(per_unit, bool):
            raise CertificateError(f"{f}.per_unit", f"expected true/false, got {per_unit!r}")
        out.append(SumTerm(idx, t["bound"], _weight(t["weight"], f"{f}.weight"), per_unit,
                           str(t.get("label", ""))))  # fmt: skip
    return out


def _parse_offsets(raw: Any) -> list[tuple[str, float]]:
    if not isinstance(raw, list):
        raise CertificateError("parameters.offsets", "expected a list")
    out = []
    for k, o in enumerate(raw):
        if not isinstance(o, dict) or "value" not in o:
            raise CertificateError(f"parameters.offsets[{k}]", "expected {label, value}")
        out.append((str(o.get("label", "")), _weight(o["value"], f"parameters.offsets[{k}]")))
    return out


def _stated(value: Any, field: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise CertificateError(field, f"expected a number, got {value!r}")
    return _as_float(value, field)


def _object(value: Any, field: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise CertificateError(field, f"expected a JSON object, got {type(value).__name__}")
    return value


def check_sum(
    cert: Certificate, digests: Sequence[str], reports: Sequence[VerifyReport]
) -> tuple[float, str]:
    """Re-derive a CERTIFIED sum certificate from the verified certificates before it.

    Parameters
    ----------
    cert : Certificate
        The sum (digest already checked, verdict CERTIFIED).
    digests : sequence of str
        Stored digests of the certificates before it in the file.
    reports : sequence of VerifyReport
        Their re-verification reports (same order).

    Returns
    -------
    total : float
        The recomputed total (rounded up).
    text : str
        The terms, for the summary line.

    Raises
    ------
    CertificateError
        ``parameters`` or ``bounds`` not an object; a component missing, not before the sum,
        not certified, of another kind or with another digest than recorded; a weight or
        offset negative, not finite or too large for a float; an unknown ``sum_format``; the
        stated total below the recomputed one (format 1: by more than :data:`SUM_RTOL`
        relative), or a stated term other than the recomputed ``w_i b_i`` by more than
        :data:`SUM_RTOL` (relative).
    """
    params = _object(cert.parameters, "parameters")
    stated_bounds = _object(cert.bounds, "bounds")
    fmt = params.get("sum_format", 1)  # absent: written before the stated margin existed
    if isinstance(fmt, bool) or fmt not in (1, SUM_FORMAT):
        raise CertificateError("parameters.sum_format",
                               f"unknown sum format {fmt!r}; known: 1, {SUM_FORMAT}")  # fmt: skip
    terms = _parse_terms(params.get("terms"))
    offsets = _parse_offsets(params.get("offsets", []))
    raw = params["terms"]
    for k, t in enumerate(terms):
        f = f"parameters.terms[{k}]"
        if not 0 <= t.index < len(reports):
            raise CertificateError(
                f"{f}.index",
                f"component [{t.index}] is missing: only {len(reports)} certificates precede "
                "this sum",
            )
        rep = reports[t.index]
        if raw[k]["kind"] != rep.kind:
            raise CertificateError(f"{f}.kind", f"component [{t.index}] is a {rep.kind!r} "
                                   f"certificate, the sum expects {raw[k]['kind']!r}")  # fmt: skip
        if raw[k]["digest"] != digests[t.index]:
            raise CertificateError(
                f"{f}.digest", f"component [{t.index}] ({rep.kind}) is not the certificate the "
                "sum was made from (digest differs)"
            )  # fmt: skip
        if not rep.certified:
            raise CertificateError(f"{f}.index", f"component [{t.index}] ({rep.kind}) is not "
                                   f"certified (claims {rep.verdict.value})")  # fmt: skip
    total, parts, bounds = _evaluate(terms, offsets, reports)
    text = _terms_text(terms, parts, bounds, reports)
    if offsets:
        text += "".join(f" + {v:.6g} ({lab or 'offset'}, stated)" for lab, v in offsets)
    stated = _stated(stated_bounds.get("total"), "bounds.total")
    # format 2 (bound_sum states a margin above the total): no downward tolerance at all;
    # format 1 (older files, total stated without margin): the old relative tolerance
    floor = total if fmt == SUM_FORMAT else total * (1.0 - SUM_RTOL)
    if not stated >= floor:
        rule = "" if fmt == SUM_FORMAT else f" by more than {SUM_RTOL:g} relative (sum format 1)"
        raise CertificateError(
            "bounds.total", f"stated {stated!r} is below the recomputed {total!r}{rule} = {text}"
        )
    if stated < total:
        text += f" [sum format 1: stated total accepted within {SUM_RTOL:g} below the recomputed]"
    # a larger stated total is conservative; a stated term is w * b itself, so it must match
    stated_parts = stated_bounds.get("terms", [])
    if not isinstance(stated_parts, list) or len(stated_parts) != len(terms):
        raise CertificateError("bounds.terms", f"expected {len(terms)} numbers")
    for k, (s, p) in enumerate(zip(stated_parts, parts, strict=True)):
        s = _stated(s, f"bounds.terms[{k}]")
        if abs(s - p) > SUM_RTOL * p:
            t = terms[k]
            raise CertificateError(
                f"bounds.terms[{k}]",
                f"stated {s!r} is not the recomputed {p!r} = {t.weight!r} x {bounds[k]!r} "
                f"(component [{t.index}] {reports[t.index].kind} {t.bound})",
            )
    return total, text
