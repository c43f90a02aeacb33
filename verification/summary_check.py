"""Check that a certification's ``summary.json`` states what its re-verified certificates do.

``fsigc certify`` writes the verifiable claims into ``certificate.json`` (re-checked offline by
``fsigc-lmi check``, without fsigc) and, for people and scripts, copies into ``summary.json``.
:func:`check_summary` re-verifies the certificate file with :mod:`lmi` and then requires:

* the verdict to be CERTIFIED exactly when every certificate re-checks as CERTIFIED;
* ``inputs`` and ``disturbance`` (the data bounds, the bounds of every channel, the split and
  peak bounds with the certificates they name) to equal the copies certify embedded in every
  certificate, which their digests cover;
* every split / peak headline and per-axis bound to equal the stated total of the ``sum``
  certificate it names, that certificate to be the one written for that bound and axis (its
  name), each named once, to re-check when the bound is called CERTIFIED, and to weigh its
  inputs by the bounds the summary states as assumptions (``w_bar_det`` / ``w_bar_acc``,
  ``eta_bar``);
* the top-level ``ultimate_bound_m`` and ``axis_bounds_m`` to be the bound used.

The digests are unkeyed: someone who rewrites a certificate file consistently can change what
it states; what they cannot do is make a stated total smaller than the sum ``lmi``
recomputes from the components, or state weaker assumptions than the ones the sums use.
Whether the certificates are those of the loop the summary names (its matrices, every input
channel in every sum) is :mod:`verification.loop_check`'s part, which
:func:`check_summary_files` runs too; it also ties ``max_delay.lmi_steps`` to the delay
certificate and cross-checks the linearity counts (of the data runs, embedded in every
certificate as ``assumptions``, and of the Lyapunov trace run, which no certificate covers).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lmi import Verdict, load_certificates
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
    try:
        ok = not isinstance(value, bool) and isinstance(value, int | float) and math.isfinite(value)
    except OverflowError:  # an integer past float range
        ok = False
    if not ok:
        raise SummaryMismatchError(field, f"expected a finite number, got {str(value)[:40]}")
    return float(value)


def _no_bound(value: Any) -> bool:
    """A headline copy that claims no bound: absent, or NaN (what certify writes then)."""
    if value is None:
        return True
    if isinstance(value, float):
        return math.isnan(value)
    if isinstance(value, list):
        return all(isinstance(v, float) and math.isnan(v) for v in value)
    return False


def _dict(value: Any, field: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise SummaryMismatchError(field, f"expected an object, got {type(value).__name__}")
    return value


def _role(cert: dict[str, Any]) -> str:
    """The name a ``sum`` certificate was written with (covered by its digest)."""
    params = cert.get("parameters")
    name = params.get("name") if isinstance(params, dict) else None
    return name if isinstance(name, str) else ""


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
        A copy that breaks one of the rules of this module (the field is its path in the
        summary).
    lmi.CertificateError
        A certificate that fails its own re-verification (tampered, malformed).
    """
    return _check(summary, certs, list(verify_certificates(certs)))


def _embedded(certs: list[dict[str, Any]]) -> list[tuple[int, dict[str, Any]]]:
    """``parameters.fsigc`` of each certificate that has it (what certify embeds)."""
    out = []
    for i, cert in enumerate(certs):
        params = cert.get("parameters")
        emb = params.get("fsigc") if isinstance(params, dict) else None
        if isinstance(emb, dict):
            out.append((i, emb))
    return out


#: Term labels of certify's sum certificates and the summary field each weight must equal.
_WEIGHTS = {
    "split": {"acceleration input bound (assumed)": "w_bar_det",
              "estimation error bound (assumed)": "eta_bar"},
    "peak": {"acceleration input bound (assumed)": "w_bar_acc",
             "estimation error bound (assumed)": "eta_bar"},
}  # fmt: skip


def _check_weights(cert: dict[str, Any], index: int, kind: str, dist: dict[str, Any]) -> None:
    """The sum's input weights are the bounds the summary states as assumptions."""
    terms = (cert.get("parameters") or {}).get("terms")
    for term in terms if isinstance(terms, list) else []:
        key = _WEIGHTS[kind].get(term.get("label")) if isinstance(term, dict) else None
        if key is not None and term.get("weight") != dist.get(key):
            raise SummaryMismatchError(
                f"disturbance.{key}",
                f"{dist.get(key)!r}, but certificate [{index}] weighs its "
                f"{term.get('label')!r} by {term.get('weight')!r}",
            )


def _check(summary: Any, certs: list[dict[str, Any]], reports: list[VerifyReport]) -> SummaryCheck:
    summary = _dict(summary, "summary")
    out = SummaryCheck(reports=reports)
    lines = out.checked
    # the verdict, both ways: certify calls a loop CERTIFIED iff every certificate is
    verdict = _get(summary, "verdict")
    valid = sorted(v.value for v in Verdict)
    if verdict not in valid:
        raise SummaryMismatchError("verdict", f"expected one of {valid}, got {str(verdict)[:40]}")
    failed = [i for i, r in enumerate(reports) if not r.certified]
    if (verdict == Verdict.CERTIFIED.value) == bool(failed):
        state = f"certificates {failed} are not CERTIFIED" if failed else "all are CERTIFIED"
        raise SummaryMismatchError("verdict", f"{verdict}, but {state}")
    lines.append(f"verdict {verdict} = the certificates' re-check")
    # inputs and assumptions: the copies certify embedded in every certificate (digested)
    embedded = _embedded(certs)
    for key in ("inputs", "disturbance"):
        mine = summary.get(key)
        for i, emb in embedded:
            if mine != emb.get(key):
                raise SummaryMismatchError(key, f"differs from certificate [{i}]'s own copy")
    # the linearity counts: embedded since certificates carry them (older files: unchecked)
    with_assumptions = [(i, emb) for i, emb in embedded if "assumptions" in emb]
    for i, emb in with_assumptions:
        if summary.get("assumptions") != emb["assumptions"]:
            raise SummaryMismatchError("assumptions", f"differs from certificate [{i}]'s own copy")
    if embedded and len(with_assumptions) < len(embedded):
        out.unchecked.append("assumptions: some certificates hold no copy")
    if embedded:
        copies = "inputs, disturbance" + (", assumptions" if with_assumptions else "")
        lines.append(f"{copies} = each certificate's own copy (under its digest)")
    else:  # a loop not certified stable: its certificates carry no copy
        out.unchecked.append("inputs, disturbance: no certificate holds a copy")
    dist = _dict(summary.get("disturbance") or {}, "disturbance")
    bounds = dist.get("bounds")
    if not bounds:
        # not certified stable: no bound was computed, and none may be claimed
        for key in ("ultimate_bound_m", "axis_bounds_m"):
            if not _no_bound(summary.get(key)):
                raise SummaryMismatchError(key, "claims a bound the certificates do not hold")
        lines.append("no bound claimed (the loop is not certified stable)")
        return out
    bounds = _dict(bounds, "disturbance.bounds")
    n = len(certs)
    has_axis_sums = any("(axis " in _role(c) for c in certs)
    named: dict[int, str] = {}

    def backed(value: Any, field: str, index: Any, role: str, certified: bool) -> None:
        i = _index(index, field.rsplit(".", 1)[0] + ".certificate_index", n)
        if not _role(certs[i]).startswith(role):
            raise SummaryMismatchError(
                field, f"names certificate [{i}] ({_role(certs[i])!r}), not the {role!r}"
            )
        if i in named:
            raise SummaryMismatchError(field, f"names certificate [{i}], as {named[i]} does")
        named[i] = field
        lines.append(_same_as_certificate(value, field, i, certs, reports, certified))

    for name in _BOUNDS:
        entry = bounds.get(name)
        if entry is None:
            continue
        base = f"disturbance.bounds.{name}"
        entry = _dict(entry, base)
        certified = entry.get("verdict") == Verdict.CERTIFIED.value
        if entry.get("certificate_index") is None:
            out.unchecked.append(f"{base}: names no certificate")
            continue
        i = _index(entry.get("certificate_index"), f"{base}.certificate_index", n)
        backed(entry.get("ultimate_bound_m"), f"{base}.ultimate_bound_m", i,
               f"{name} bound on ||e_p||", certified)  # fmt: skip
        _check_weights(certs[i], i, name, dist)
        axes = entry.get("axis_bounds_m")
        idx = entry.get("axis_certificate_indices")
        if axes is None and idx is None:
            continue
        if idx is None:
            if has_axis_sums:
                raise SummaryMismatchError(
                    f"{base}.axis_certificate_indices",
                    "missing, but the file holds per-axis sum certificates",
                )
            out.unchecked.append(f"{base}.axis_bounds_m: names no certificate")
            continue
        if not (isinstance(axes, list) and isinstance(idx, list) and len(axes) == len(idx)):
            raise SummaryMismatchError(
                f"{base}.axis_bounds_m", "expected as many bounds as axis_certificate_indices"
            )
        for j, (value, k) in enumerate(zip(axes, idx, strict=True)):
            k = _index(k, f"{base}.axis_certificate_indices[{j}]", n)
            backed(value, f"{base}.axis_bounds_m[{j}]", k, f"{name} bound on |e_p,", certified)
            if f"(axis {j})" not in _role(certs[k]):
                raise SummaryMismatchError(
                    f"{base}.axis_bounds_m[{j}]",
                    f"names certificate [{k}] ({_role(certs[k])!r}), not axis {j}",
                )
            _check_weights(certs[k], k, name, dist)
    used = dist.get("bound_used")
    if used not in _BOUNDS or not isinstance(bounds.get(used), dict):
        raise SummaryMismatchError(
            "disturbance.bound_used", f"names no bound of the summary: {str(used)[:40]}"
        )
    chosen = bounds[used]
    for key in ("ultimate_bound_m", "axis_bounds_m"):
        if summary.get(key) != chosen.get(key):
            raise SummaryMismatchError(
                key,
                f"{str(summary.get(key))[:60]} is not the {used} bound it says it used "
                f"({str(chosen.get(key))[:60]})",
            )
    lines.append(f"ultimate_bound_m, axis_bounds_m = the {used} bound")
    if verdict == Verdict.CERTIFIED.value and chosen.get("verdict") != Verdict.CERTIFIED.value:
        raise SummaryMismatchError("verdict", f"CERTIFIED, but the {used} bound is not")
    return out


def check_summary_files(directory: str | Path, *, rederive: bool = True) -> SummaryCheck:
    """:func:`check_summary` on ``DIR/summary.json`` and ``DIR/certificate.json``.

    Parameters
    ----------
    directory : str or Path
        A ``fsigc certify --out`` directory.
    rederive : bool
        Also check the certification against the loop re-derived from the controller and
        scenario it names (:func:`verification.loop_check.check_loop`; builds the controller).

    Returns
    -------
    SummaryCheck

    Raises
    ------
    SummaryMismatchError
        As :func:`check_summary`; also an unreadable or invalid ``summary.json`` (field
        ``summary.json``); :class:`~verification.loop_check.LoopMismatchError` from the
        re-derivation.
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
    except (ValueError, RecursionError) as exc:
        what = "nesting too deep" if isinstance(exc, RecursionError) else str(exc)
        raise SummaryMismatchError("summary.json", f"invalid JSON: {what}") from None
    out = _check(summary, certs, list(verify_certificates(certs)))
    if rederive:
        from verification.loop_check import check_loop  # builds controllers (fsigc's core)

        out.checked += check_loop(summary, certs)
    return out
