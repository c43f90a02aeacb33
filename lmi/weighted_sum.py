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
import time
from collections.abc import Mapping, Sequence
from typing import Any

from lmi.certificate import Certificate, Verdict
from lmi.certify import versions
from lmi.errors import CertificateError, LmiInputError
from lmi.peak import PEAK_MARGIN, peak_bound
from lmi.sum_check import (
    BOUNDS,
    CRITERION,
    KIND,
    ROUNDING,
    STATED_MARGIN,
    SUM_FORMAT,
    SUM_RTOL,
    SumTerm,
    _evaluate,
    _up,
    _weight,
    check_sum,
    component_bound,
)
from lmi.verify import VerifyReport, verify_certificate

__all__ = [
    "BOUNDS",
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
        "rounding": ROUNDING,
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
