"""Re-derivation of weighted-sum certificates (the checker's side of :mod:`lmi.weighted_sum`).

Format, terms and rounding rules: see :mod:`lmi.weighted_sum`, which builds the sums and
re-exports everything here. This module does not import the verifier, so that
:mod:`lmi.verify` can use it without an import cycle.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from lmi.certificate import Certificate
from lmi.errors import CertificateError
from lmi.peak import peak_bound

if TYPE_CHECKING:
    from lmi.verify import VerifyReport

__all__ = [
    "CRITERION",
    "KIND",
    "STATED_MARGIN",
    "SUM_FORMAT",
    "SUM_RTOL",
    "SumTerm",
    "check_sum",
    "component_bound",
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
#: ``parameters.rounding`` of a sum (what the checker's arithmetic does).
ROUNDING = "upward (each bound, product and partial sum)"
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
        extra = sorted(set(t) - {"index", "digest", "kind", "bound", "weight", "per_unit",
                                 "label"})  # fmt: skip
        if extra:
            raise CertificateError(f"{f}.{extra[0]}", "not a field of a sum term")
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
    for field, data, allowed in (
        ("parameters", params, {"name", "terms", "offsets", "rounding", "sum_format"}),
        ("bounds", stated_bounds, {"total", "terms", "component_bounds"}),
    ):
        extra = sorted(set(data) - allowed)
        if extra:
            raise CertificateError(f"{field}.{extra[0]}", "not a field of a sum certificate")
    if "rounding" in params and params["rounding"] != ROUNDING:
        raise CertificateError("parameters.rounding", f"expected {ROUNDING!r}")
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
    if not math.isfinite(stated):
        raise CertificateError("bounds.total", f"must be finite, got {stated!r}")
    if "component_bounds" in stated_bounds:
        comp = stated_bounds["component_bounds"]
        if not isinstance(comp, list) or len(comp) != len(bounds):
            raise CertificateError("bounds.component_bounds", f"expected {len(bounds)} numbers")
        for k, (c, b) in enumerate(zip(comp, bounds, strict=True)):
            c = _stated(c, f"bounds.component_bounds[{k}]")
            if not abs(c - b) <= SUM_RTOL * b:
                raise CertificateError(f"bounds.component_bounds[{k}]",
                                       f"stated {c!r} is not the recomputed {b!r}")  # fmt: skip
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
