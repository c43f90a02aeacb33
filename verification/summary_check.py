"""Check that a certification's ``summary.json`` states what its re-verified certificates do.

``fsigc certify`` writes the verifiable claims into ``certificate.json`` (re-checked offline by
``fsigc-lmi check``, without fsigc) and, for people and scripts, copies of the headline into
``summary.json``: the verdict, the ultimate bound and the per-axis bounds, for the split and
the peak bound, each naming the ``sum`` certificate it is. A copy is only as good as its
agreement with the certificate: :func:`check_summary` re-verifies the certificate file with
:mod:`lmi` and requires every copied bound to equal the stated total of the certificate it
names, that certificate to re-check as CERTIFIED whenever the summary says so, the headline
to be the bound the summary says it used, and a CERTIFIED verdict to rest on stability
certificates that re-check.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lmi import load_certificates
from lmi.verify import VerifyReport, verify_certificates
from verification.errors import VerificationInputError

__all__ = ["SummaryCheck", "SummaryMismatchError", "check_summary", "check_summary_files"]

_BOUNDS = ("split", "peak")


class SummaryMismatchError(VerificationInputError):
    """A value of ``summary.json`` disagrees with the certificate it names (field: its path)."""


@dataclass
class SummaryCheck:
    """Outcome of :func:`check_summary`.

    Attributes
    ----------
    checked : list of str
        One line per copy found equal to the certificate it names.
    unchecked : list of str
        Copies that name no certificate (a summary written before the per-axis bounds were
        certificates): stated, but not backed by the file.
    reports : list of VerifyReport
        The certificates' re-verification, in file order.
    """

    checked: list[str] = field(default_factory=list)
    unchecked: list[str] = field(default_factory=list)
    reports: list[VerifyReport] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        """Every copy was checked."""
        return not self.unchecked


def _number(value: Any, field: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise SummaryMismatchError(field, f"expected a finite number, got {value!r}")
    return float(value)


def _index(value: Any, field: str, n: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < n:
        raise SummaryMismatchError(
            field, f"expected a certificate index in [0, {n}), got {value!r}"
        )
    return value


def _get(doc: Any, path: str) -> Any:
    """``doc`` at a dotted path, or a named error when a level is missing."""
    node = doc
    for key in path.split("."):
        if not isinstance(node, dict) or key not in node:
            raise SummaryMismatchError(path, "missing")
        node = node[key]
    return node


def _same_as_certificate(
    value: Any,
    field: str,
    index: int,
    certs: list[dict[str, Any]],
    reports: list[VerifyReport],
    certified: bool,
) -> str:
    """Check one copied bound against the ``sum`` certificate ``index``; describe the match."""
    cert, report = certs[index], reports[index]
    if report.kind != "sum":
        raise SummaryMismatchError(
            field, f"names certificate [{index}], a {report.kind!r}, not a sum"
        )
    stated = _number(_get(cert, "bounds.total"), f"certificate [{index}] bounds.total")
    copy = _number(value, field)
    if copy != stated:
        raise SummaryMismatchError(
            field, f"{copy!r} differs from certificate [{index}]'s stated total {stated!r}"
        )
    if certified and not report.certified:
        raise SummaryMismatchError(
            field,
            f"is called CERTIFIED but certificate [{index}] does not re-check: {report.summary}",
        )
    return f"{field} = {copy:.6g} m = [{index}]"


def check_summary(summary: dict[str, Any], certs: list[dict[str, Any]]) -> SummaryCheck:
    """Check the copies in ``summary`` against the certificates ``certs`` (re-verified here).

    Parameters
    ----------
    summary : dict
        The parsed ``summary.json``.
    certs : list of dict
        The raw certificates (:func:`lmi.load_certificates`).

    Returns
    -------
    SummaryCheck

    Raises
    ------
    SummaryMismatchError
        A copy that differs from its certificate, names a certificate that is not a sum or
        does not re-check while the summary calls it CERTIFIED, or a headline that is not the
        bound used (the field is the copy's path in the summary).
    lmi.CertificateError
        A certificate that fails its own re-verification (tampered, malformed).
    """
    return _check(summary, certs, list(verify_certificates(certs)))


def _check(summary: Any, certs: list[dict[str, Any]], reports: list[VerifyReport]) -> SummaryCheck:
    if not isinstance(summary, dict):
        raise SummaryMismatchError("summary", "expected a JSON object")
    out = SummaryCheck(reports=reports)
    lines = out.checked
    verdict = _get(summary, "verdict")
    if verdict == "CERTIFIED":
        # as `fsigc certify` decides it: every stability certificate of the loop holds
        stab = [i for i, r in enumerate(reports) if r.kind == "stability"]
        bad = [i for i in stab if not reports[i].certified]
        if not stab or bad:
            raise SummaryMismatchError(
                "verdict",
                "CERTIFIED, but "
                + (f"certificate(s) {bad} do not re-check" if bad else "no stability certificate"),
            )
        lines.append(f"verdict CERTIFIED = stability certificates {stab} re-checked")
    disturbance = summary.get("disturbance") or {}
    bounds = disturbance.get("bounds") if isinstance(disturbance, dict) else None
    if not bounds:
        # not certified stable: no bound was computed, and none may be claimed
        if verdict == "CERTIFIED" or summary.get("ultimate_bound_m") is not None:
            raise SummaryMismatchError("verdict", "claims a bound the certificates do not hold")
        lines.append("no bound claimed (the loop is not certified stable)")
        return out
    n = len(certs)
    for name in _BOUNDS:
        entry = bounds.get(name)
        if not entry:
            continue
        base = f"disturbance.bounds.{name}"
        certified = entry.get("verdict") == "CERTIFIED"
        i = _index(entry.get("certificate_index"), f"{base}.certificate_index", n)
        lines.append(
            _same_as_certificate(
                entry.get("ultimate_bound_m"), f"{base}.ultimate_bound_m", i, certs, reports,
                certified,
            )
        )  # fmt: skip
        axes = entry.get("axis_bounds_m")
        idx = entry.get("axis_certificate_indices")
        if axes is None and idx is None:
            continue
        if idx is None:
            out.unchecked.append(f"{base}.axis_bounds_m: names no certificate")
            continue
        if not (isinstance(axes, list) and isinstance(idx, list) and len(axes) == len(idx)):
            raise SummaryMismatchError(
                f"{base}.axis_bounds_m", "expected as many bounds as axis_certificate_indices"
            )
        for j, (value, k) in enumerate(zip(axes, idx, strict=True)):
            k = _index(k, f"{base}.axis_certificate_indices[{j}]", n)
            lines.append(
                _same_as_certificate(
                    value, f"{base}.axis_bounds_m[{j}]", k, certs, reports, certified
                )
            )
    used = _get(summary, "disturbance.bound_used")
    if used not in _BOUNDS or not bounds.get(used):
        raise SummaryMismatchError(
            "disturbance.bound_used", f"names no bound of the summary: {used!r}"
        )
    chosen = bounds[used]
    for key in ("ultimate_bound_m", "axis_bounds_m"):
        if summary.get(key) != chosen.get(key):
            raise SummaryMismatchError(
                key,
                f"{summary.get(key)!r} is not the {used} bound it says it used "
                f"({chosen.get(key)!r})",
            )
    lines.append(f"ultimate_bound_m, axis_bounds_m = the {used} bound")
    if verdict == "CERTIFIED" and chosen.get("verdict") != "CERTIFIED":
        raise SummaryMismatchError("verdict", f"CERTIFIED, but the {used} bound is not")
    return out


def check_summary_files(directory: str | Path) -> SummaryCheck:
    """:func:`check_summary` on ``DIR/summary.json`` and ``DIR/certificate.json``.

    Returns
    -------
    SummaryCheck

    Raises
    ------
    SummaryMismatchError
        As :func:`check_summary`; also an unreadable or invalid ``summary.json`` (field
        ``summary.json``).
    lmi.CertificateError
        An unreadable or failing ``certificate.json``.
    """
    d = Path(directory)
    certs = load_certificates(d / "certificate.json")
    try:
        summary = json.loads((d / "summary.json").read_text(encoding="utf-8"))
    except OSError as exc:
        raise SummaryMismatchError(
            "summary.json", f"cannot read {d / 'summary.json'}: {exc.strerror}"
        ) from None
    except ValueError as exc:
        raise SummaryMismatchError("summary.json", f"invalid JSON: {exc}") from None
    return _check(summary, certs, list(verify_certificates(certs)))
