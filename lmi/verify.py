"""Re-verify a stored certificate without solving anything (numpy only).

The LMIs are rebuilt from the stored inputs (system, delay, criterion, multiplier) and
evaluated with the stored matrices; the eigenvalues must clear the stored required margin
(itself at least :data:`MIN_MARGIN`). Bounds are recomputed from ``P`` and compared, and
the content digest must match. Any mismatch raises :class:`lmi.errors.CertificateError`.

Every field a CERTIFIED certificate states is either re-derived or refused: the stored
margins must be exactly the recomputed set, finite JSON numbers within :data:`MARGIN_RTOL`;
each kind's ``parameters``, ``bounds`` and ``matrices`` may hold only the keys the checker
re-derives (an ellipsoid's ``state``, ``outputs``, ``iss_gain`` and ``decay`` from ``P``
and the multiplier; a stability certificate states none), every stated number is a finite
JSON number (a string such as ``"-inf"`` is refused), and the system and delay pass the
same validation as a system file (e.g. a delay rate bound ``>= 0``). ``solver``,
``versions`` and ``timings`` are records, not claims, and are not checked.

Gaussian (stationary-covariance) certificates are re-derived by another route than the
certifier's scipy Lyapunov solver: a dense Kronecker solve (or the doubling series for
large ``n``), the a-posteriori error bound and the radii recomputed and compared.

Peak-gain certificates (:mod:`lmi.peak_gain`) are re-derived by :func:`lmi.peak_gain.
check_peak_gain`: ``P`` and the contraction re-checked by eigenvalues, the impulse-response
terms and the tail recomputed with outward rounding.

Weighted sums (kind ``"sum"``, :mod:`lmi.weighted_sum`) refer to certificates before them in
the same file: :func:`verify_certificates` re-verifies a file in order and re-derives each
sum from the verified components (their re-checked matrices and recomputed radii).

Delay-range certificates (one set of matrices for every constant delay of an interval) and
delay covers (what a delay search claims, kind ``"delay-cover"``, re-derived from the
certificates before it in the file) are checked by :mod:`lmi.delay_range`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lmi.certificate import Certificate, Verdict, content_digest
from lmi.check import MIN_MARGIN, recheck
from lmi.criteria import build_stability_program
from lmi.delay_range import COVER, check_cover, range_check_program
from lmi.delay_range import KIND as DELAY_RANGE
from lmi.errors import CertificateError, LmiInputError
from lmi.gaussian import CRITERION as GAUSSIAN_CRITERION
from lmi.gaussian import ERROR_RTOL, gaussian_radii
from lmi.gaussian import KIND as GAUSSIAN
from lmi.peak_gain import KIND as PEAK_GAIN
from lmi.peak_gain import check_peak_gain
from lmi.reachable import build_reachable, ellipsoid_bounds, normalised_system
from lmi.sum_check import CRITERION as SUM_CRITERION
from lmi.sum_check import KIND as SUM
from lmi.sum_check import check_sum
from lmi.system import Delay, DelaySystem

__all__ = ["MIN_MARGIN", "VerifyReport", "verify_certificate", "verify_certificates"]

#: Stored margins must agree with the recomputed ones to this relative tolerance.
MARGIN_RTOL = 1e-6
#: Parameters each kind states (and the checker uses); other keys are caller's annotations.
_PARAMETERS = {
    "stability": set(),
    "ellipsoid": {"w_bar", "lam", "objective", "scaling"},
    "gaussian": {"sigma", "probability"},
    "peak-gain": {"lam", "terms", "norm", "statement"},
    "sum": {"name", "terms", "offsets", "rounding", "sum_format"},
    DELAY_RANGE: set(),
}
#: Top-level keys of a certificate (:meth:`lmi.Certificate.to_dict`).
_TOP = {"format", "kind", "system", "delay", "criterion", "verdict", "required_margin",
        "margins", "matrices", "parameters", "bounds", "solver", "versions", "timings",
        "digest"}  # fmt: skip
#: The certificate kinds :func:`verify_certificate` knows.
KINDS = ("stability", "ellipsoid", GAUSSIAN, PEAK_GAIN, SUM, DELAY_RANGE, COVER)


@dataclass(frozen=True)
class VerifyReport:
    """Outcome of :func:`verify_certificate` for a well-formed, untampered certificate.

    Attributes
    ----------
    certified : bool
        The certificate claims CERTIFIED and the claim re-checks.
    verdict : Verdict
        The stored verdict.
    min_margin : float
        Smallest recomputed relative margin (nan when nothing was claimed).
    summary : str
        One-line description.
    kind : str
        The certificate's kind.
    digest : str
        Its (checked) content digest.
    verified : dict
        Re-checked data a weighted sum may use: ``P``, ``C``, ``w_bar`` (ellipsoid), the
        recomputed ``radius``, ``outputs``, ``simultaneous`` (gaussian), ``gain``
        and ``output_gains`` (peak-gain, recomputed), ``total`` (sum), ``system``,
        ``criterion``, ``delay`` (stability, delay-range: what a delay cover may use),
        ``intervals`` (delay-cover); empty unless CERTIFIED.
    """

    certified: bool
    verdict: Verdict
    min_margin: float
    summary: str
    kind: str = ""
    digest: str = ""
    verified: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)


def _scaling(value: Any) -> tuple[float, float]:
    """Stored ``{"state": s, "disturbance": t}`` (absent in older certificates: 1, 1)."""
    if value is None:
        return 1.0, 1.0
    try:
        s_x, s_w = float(value["state"]), float(value["disturbance"])
    except (KeyError, TypeError, ValueError):
        raise CertificateError("parameters.scaling", f"malformed {value!r}") from None
    for name, v in (("state", s_x), ("disturbance", s_w)):
        # powers of two only: the rescaling must be exact for the re-check to be a proof
        if not (math.isfinite(v) and v > 0 and math.frexp(v)[0] == 0.5):
            raise CertificateError(f"parameters.scaling.{name}", f"not a power of two: {v!r}")
        # the re-check squares s into P: keep s**2 * P far from overflow and subnormals
        if abs(math.frexp(v)[1] - 1) > 256:
            raise CertificateError(f"parameters.scaling.{name}", f"outside 2**±256: {v!r}")
    return s_x, s_w


def _close(a: float, b: float, rtol: float = 1e-9) -> bool:
    """Both finite and within ``rtol`` relative (an infinite value is never "close")."""
    if not (math.isfinite(a) and math.isfinite(b)):
        return False
    return abs(a - b) <= rtol * max(abs(a), abs(b), 1e-300)


def _num(value: Any, field: str) -> float:
    """A stated JSON number, finite (a string such as ``"inf"`` is refused)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise CertificateError(field, f"expected a number, got {value!r}")
    try:
        v = float(value)
    except OverflowError:
        raise CertificateError(field, "integer too large for a float") from None
    if not math.isfinite(v):
        raise CertificateError(field, f"must be finite, got {value!r}")
    return v


def _numbers(value: Any, field: str, length: int) -> list[float]:
    if not isinstance(value, list) or len(value) != length:
        raise CertificateError(field, f"expected a list of {length} numbers, got {value!r}")
    return [_num(v, f"{field}[{i}]") for i, v in enumerate(value)]


def _keys(
    data: dict[str, Any], field: str, allowed: set[str], required: set[str] | None = None
) -> None:
    """Refuse keys the checker does not re-derive, and missing ones (``required``)."""
    extra = sorted(set(data) - allowed)
    if extra:
        raise CertificateError(
            f"{field}.{extra[0]}", "not a field of this kind of certificate (nothing re-derives it)"
        )
    for key in sorted(required if required is not None else allowed):
        if key not in data:
            raise CertificateError(f"{field}.{key}", "missing")


def _check_margins(cert: Certificate, recomputed: dict[str, float]) -> None:
    """Stored margins: the recomputed keys exactly, each within MARGIN_RTOL (finite)."""
    _keys(cert.margins, "margins", set(recomputed))
    for key, value in recomputed.items():
        stored = cert.margins[key]
        if not _close(stored, value, MARGIN_RTOL):
            raise CertificateError(f"margins.{key}", f"stored {stored}, recomputed {value:.6e}")


def _recheck(cert: Certificate, program: Any, matrices: dict[str, Any], what: str) -> Any:
    """Re-check the stored matrices against ``program``: exactly its variables, every LMI
    passing with the required margin, the stored margins the recomputed ones.

    ``matrices`` are the values to check (the certificate's, or in the certifier's units);
    ``what`` names what they are meant to certify, for the message.
    """
    _keys(cert.matrices, "matrices", {v.name for v in program.variables})
    result = recheck(program, matrices, cert.required_margin)
    if not result.passed:
        worst = min(result.margins, key=result.margins.get)
        raise CertificateError(
            "matrices",
            f"{worst} has relative margin {result.margins[worst]:.3e} < required "
            f"{cert.required_margin:.1e}: the matrices do not certify {what}",
        )
    _check_margins(cert, result.margins)
    return result


#: Largest state dimension re-solved by the dense Kronecker system (n^2 unknowns).
KRON_MAX_N = 40


def _stationary_covariances(a: np.ndarray, qs: list[np.ndarray]) -> list[np.ndarray]:
    """Solve ``X = A X A^T + Q`` for each ``Q`` without scipy's Lyapunov solver.

    Dense Kronecker solve ``(I - A⊗A) vec X = vec Q`` for ``n <= KRON_MAX_N``, else the
    doubling series ``S <- S + A_k S A_k^T``, ``A_{k+1} = A_k^2`` (tail ``<= ||A_k||^2 ||X||``).
    """
    n = a.shape[0]
    if n <= KRON_MAX_N:
        m = np.eye(n * n) - np.kron(a, a)
        sol = np.linalg.solve(m, np.stack([q.reshape(-1) for q in qs], axis=1))
        return [sol[:, i].reshape(n, n) for i in range(len(qs))]
    out = []
    for q in qs:
        s, ak = q.copy(), a.copy()
        for _ in range(64):
            s = s + ak @ s @ ak.T
            ak = ak @ ak
            if float(np.linalg.norm(ak, 2)) ** 2 < 1e-17:
                break
        else:
            raise CertificateError("matrices.Sigma", "the covariance series did not converge")
        out.append(s)
    return out


def _verify_gaussian(cert: Certificate, system: DelaySystem) -> VerifyReport:
    """Re-derive a Gaussian (stationary covariance) certificate by an independent route."""
    if not system.discrete or np.any(system.Ad != 0) or system.E is None:
        raise CertificateError("system", "a Gaussian certificate needs x+ = A x + E w")
    a, e = system.A, system.E
    c = np.eye(system.n) if system.C is None else system.C
    _keys(cert.parameters, "parameters", {"sigma", "probability"})
    _keys(cert.matrices, "matrices", {"Sigma", "output_covariance"})
    _keys(cert.bounds, "bounds", {"spectral_radius", "radius", "radius_method", "outputs",
                                  "simultaneous", "error_bound", "residual"},
          {"spectral_radius", "radius", "radius_method", "outputs", "simultaneous",
           "error_bound"})  # fmt: skip
    sigma = _num(cert.parameters["sigma"], "parameters.sigma")
    probability = _num(cert.parameters["probability"], "parameters.probability")
    sig = np.asarray(cert.matrices["Sigma"], float)
    out_cov = np.asarray(cert.matrices["output_covariance"], float)
    eps = _num(cert.bounds["error_bound"], "bounds.error_bound")
    if not (math.isfinite(sigma) and sigma > 0 and 0 < probability < 1):
        raise CertificateError("parameters", f"sigma {sigma}, probability {probability}")
    rho = float(np.max(np.abs(np.linalg.eigvals(a))))
    if not 1.0 - rho >= cert.required_margin:
        raise CertificateError(
            "margins.spectral", f"rho(A) = {rho:.12g} is not below 1 - {cert.required_margin:g}"
        )
    _keys(cert.margins, "margins", {"spectral"})
    stored = cert.margins["spectral"]
    if not (math.isfinite(stored) and abs(stored - (1.0 - rho)) <= 1e-9):
        raise CertificateError("margins.spectral", f"stored {stored}, recomputed {1 - rho:.12g}")
    n = system.n
    if sig.shape != (n, n) or not np.all(np.isfinite(sig)):
        raise CertificateError("matrices.Sigma", f"expected a finite {n}x{n} matrix")
    q = sigma**2 * (e @ e.T)
    ref, x_eye = _stationary_covariances(a, [q, np.eye(n)])
    norm = float(np.linalg.norm(ref, 2))
    if float(np.linalg.norm(sig - sig.T, 2)) > 1e-12 * norm:
        raise CertificateError("matrices.Sigma", "not symmetric")
    diff = float(np.linalg.norm(sig - ref, 2))
    if diff > 1e-7 * norm:
        raise CertificateError(
            "matrices.Sigma",
            f"differs from the recomputed covariance by {diff:.3e} (||Sigma|| = {norm:.3e})",
        )
    # a-posteriori error bound of the stored Sigma, with this route's X_I
    res = a @ sig @ a.T + q - sig
    scale = np.linalg.norm(a, 2) ** 2 * np.linalg.norm(sig, 2) + np.linalg.norm(q, 2) + norm
    r = float(np.linalg.norm(res, 2)) + 4.0 * n * float(np.finfo(float).eps) * float(scale)
    eps_ref = r * float(np.linalg.norm(x_eye, 2))
    if "residual" in cert.bounds:
        # relative residual of the stored Sigma: recomputed here, up to its own round-off
        res_ref = float(np.linalg.norm(res, 2)) / max(float(scale), 1e-300)
        got = _num(cert.bounds["residual"], "bounds.residual")
        if not abs(got - res_ref) <= 1e-6 * res_ref + 4.0 * n * float(np.finfo(float).eps):
            raise CertificateError("bounds.residual", f"stored {got}, recomputed {res_ref:.3e}")
    if not (math.isfinite(eps) and _close(eps, eps_ref, 1e-4)) or eps > ERROR_RTOL * norm:
        raise CertificateError("bounds.error_bound", f"stored {eps}, recomputed {eps_ref:.6e}")
    lam_min = float(np.linalg.eigvalsh(sig)[0])
    if lam_min < -max(eps, 1e-12 * norm):
        raise CertificateError("matrices.Sigma", f"not PSD (min eigenvalue {lam_min:.3e})")
    s = c @ sig @ c.T
    s = 0.5 * (s + s.T)
    if out_cov.shape != s.shape or not np.allclose(out_cov, s, rtol=1e-12, atol=1e-300):
        raise CertificateError("matrices.output_covariance", "is not C Sigma C^T")
    radii = gaussian_radii(s + eps * (c @ c.T), probability)
    b = cert.bounds
    if not _close(_num(b["spectral_radius"], "bounds.spectral_radius"), rho):
        raise CertificateError("bounds.spectral_radius", f"stored {b.get('spectral_radius')}")
    if b.get("radius_method") != radii["radius_method"]:
        raise CertificateError("bounds.radius_method", f"stored {b.get('radius_method')!r}")
    for key, stored_key in (("radius", "radius"), ("outputs", "outputs"),
                            ("simultaneous", "simultaneous")):  # fmt: skip
        want = np.atleast_1d(radii[key])
        got = b.get(stored_key)
        if isinstance(got, list):
            got_arr = np.array(_numbers(got, f"bounds.{stored_key}", len(got)), dtype=float)
        else:
            got_arr = np.atleast_1d(_num(got, f"bounds.{stored_key}"))
        if got_arr.shape != want.shape or not all(
            _close(float(x), float(y)) for x, y in zip(got_arr, want, strict=True)
        ):
            raise CertificateError(f"bounds.{stored_key}", f"stored {got}, recomputed {want}")
    summary = (
        f"{GAUSSIAN}/{GAUSSIAN_CRITERION}: CERTIFIED re-checked, rho(A) = {rho:.6g}, "
        f"P(||Cx|| <= {radii['radius']:.6g}) >= {probability:g}"
    )
    verified = {k: radii[k] for k in ("radius", "outputs", "simultaneous")}
    return VerifyReport(True, cert.verdict, 1.0 - rho, summary, verified=verified)


def verify_certificates(items: Sequence[dict[str, Any]]) -> Iterator[VerifyReport]:
    """Re-verify the certificates of one file in order (sums against those before them).

    Parameters
    ----------
    items : sequence of dict
        Raw certificates (:func:`lmi.load_certificates`).

    Yields
    ------
    VerifyReport
        One per certificate, as soon as it is verified.

    Raises
    ------
    CertificateError
        As :func:`verify_certificate`, at the first certificate that fails.
    """
    reports: list[VerifyReport] = []
    for data in items:
        digests = [str(d.get("digest")) for d in items[: len(reports)]]
        report = verify_certificate(data, earlier=(digests, reports))
        reports.append(report)
        yield report


def verify_certificate(
    data: dict[str, Any],
    earlier: tuple[Sequence[str], Sequence[VerifyReport]] | None = None,
) -> VerifyReport:
    """Re-verify one certificate dictionary (as written by :func:`lmi.save_certificates`).

    Parameters
    ----------
    data : dict
        Raw certificate.
    earlier : (digests, reports), optional
        Stored digests and reports of the certificates before it in its file; needed by a
        weighted sum (see :func:`verify_certificates`).

    Returns
    -------
    VerifyReport
        ``certified`` True only for a CERTIFIED claim that re-checks.

    Raises
    ------
    CertificateError
        Malformed content, digest mismatch (edited file), matrices failing the rebuilt
        LMIs, margins or bounds that differ from the recomputed ones.
    """
    if not isinstance(data, dict):
        raise CertificateError("certificate", "expected a JSON object")
    try:
        digest_ok = data.get("digest") == content_digest(data)
    except ValueError:  # NaN or infinity: not JSON, so no digest
        raise CertificateError("certificate", "non-finite number (not valid JSON)") from None
    if not digest_ok:
        raise CertificateError("digest", "content does not match its digest (edited certificate)")
    extra = sorted(set(data) - _TOP)
    if extra:
        raise CertificateError(extra[0], "not a field of a certificate")
    margins = data.get("margins", {})
    if data.get("verdict") == Verdict.CERTIFIED.value and isinstance(margins, dict):
        # a claim's margins are JSON numbers (from_dict also reads "inf" strings, which the
        # writer uses for the margins of failed checks)
        if "required_margin" in data:
            _num(data["required_margin"], "required_margin")
        for key, value in margins.items():
            _num(value, f"margins.{key}")
    cert = Certificate.from_dict(data)
    if cert.kind not in KINDS:
        # before the system is parsed: a sum has none, so a misspelt kind would be "A: missing"
        raise CertificateError("kind", f"unknown kind {cert.kind!r}; known: {list(KINDS)}")
    digest = str(data["digest"])
    if cert.kind == SUM:
        return _verify_sum(cert, digest, earlier)
    if cert.kind == COVER:
        return _verify_cover(cert, digest, earlier)
    report = _verify_one(cert)
    return VerifyReport(report.certified, report.verdict, report.min_margin, report.summary,
                        cert.kind, digest, report.verified)  # fmt: skip


def _verify_sum(
    cert: Certificate, digest: str, earlier: tuple[Sequence[str], Sequence[VerifyReport]] | None
) -> VerifyReport:
    if cert.criterion != SUM_CRITERION:
        raise CertificateError("criterion", f"expected {SUM_CRITERION!r}, got {cert.criterion!r}")
    for key in ("system", "delay", "matrices", "margins"):
        if getattr(cert, key):
            raise CertificateError(key, "a sum states none (it refers to earlier certificates)")
    if cert.required_margin != 0:
        raise CertificateError("required_margin", "a sum is arithmetic: it states 0")
    if cert.verdict is not Verdict.CERTIFIED:
        return VerifyReport(False, cert.verdict, math.nan,
                            f"{SUM}: claims {cert.verdict.value}", SUM, digest)  # fmt: skip
    if earlier is None:
        raise CertificateError(
            "parameters.terms", "a sum refers to the certificates before it in its file: "
            "verify the whole file (lmi.verify_certificates)"
        )  # fmt: skip
    if not isinstance(cert.parameters, dict):
        raise CertificateError("parameters", "expected a JSON object")
    cert, notes = _annotations(cert)
    total, text = check_sum(cert, *earlier)
    name = cert.parameters.get("name") or "total"
    summary = (
        f"{SUM}/{SUM_CRITERION}: CERTIFIED re-checked, {name}: stated "
        f"{float(cert.bounds['total']):.6g} >= recomputed {total:.6g} = {text}"
    )
    report = VerifyReport(True, cert.verdict, math.nan, summary, SUM, digest, {"total": total})
    return _noted(report, notes)


def _verify_cover(
    cert: Certificate, digest: str, earlier: tuple[Sequence[str], Sequence[VerifyReport]] | None
) -> VerifyReport:
    if cert.verdict is not Verdict.CERTIFIED:
        return VerifyReport(False, cert.verdict, math.nan,
                            f"{COVER}: claims {cert.verdict.value}", COVER, digest)  # fmt: skip
    if earlier is None:
        raise CertificateError(
            "parameters.terms", "a delay cover refers to the certificates before it in its "
            "file: verify the whole file (lmi.verify_certificates)"
        )  # fmt: skip
    for key in ("matrices", "margins"):
        if getattr(cert, key):
            raise CertificateError(key, "a delay cover states none (it refers to earlier "
                                   "certificates)")  # fmt: skip
    # ``search`` records how the search went (solves, where it stopped): not a claim
    _keys(cert.parameters, "parameters", {"delays", "rate", "terms", "search"},
          {"delays", "terms"})  # fmt: skip
    _keys(cert.bounds, "bounds", {"intervals"})
    if cert.delay != {"delays": cert.parameters["delays"]}:
        raise CertificateError("delay", f"expected {{'delays': "
                               f"{cert.parameters['delays']!r}}}, got {cert.delay!r}")  # fmt: skip
    intervals, summary = check_cover(cert, *earlier)
    return VerifyReport(True, cert.verdict, math.nan, summary, COVER, digest,
                        {"intervals": intervals})  # fmt: skip


def _verify_one(cert: Certificate) -> VerifyReport:
    """Verify a stability, ellipsoid, gaussian or peak-gain certificate (digest checked)."""
    try:
        system = DelaySystem.from_dict(cert.system)
    except LmiInputError as exc:
        raise CertificateError(f"system.{exc.field}", str(exc).partition(": ")[2]) from None
    try:
        delay = Delay.from_json(cert.delay)
        delay.check_domain(system.domain)
    except LmiInputError as exc:
        field = exc.field if exc.field.startswith("delay") else f"delay.{exc.field}"
        raise CertificateError(field, str(exc).partition(": ")[2]) from None
    if cert.verdict is not Verdict.CERTIFIED:
        return VerifyReport(
            False, cert.verdict, math.nan, f"{cert.kind}: claims {cert.verdict.value}"
        )
    if not MIN_MARGIN <= cert.required_margin < 1:
        raise CertificateError(
            "required_margin", f"{cert.required_margin} outside [{MIN_MARGIN}, 1)"
        )
    cert, notes = _annotations(cert)
    return _noted(_verify_claim(cert, system, delay), notes)


def _annotations(cert: Certificate) -> tuple[Certificate, list[str]]:
    """Split off the keys of ``parameters`` lmi does not know: the caller's annotations.

    A caller may record in a certificate how it derived the system or what it assumed
    (``fsigc certify`` does); lmi cannot re-derive that, so the keys are named in the
    summary as not re-derived, and the kind's own parameters are checked without them.
    """
    known = _PARAMETERS[cert.kind]
    notes = sorted(set(cert.parameters) - known)
    kept = {k: v for k, v in cert.parameters.items() if k in known}
    return dataclasses.replace(cert, parameters=kept), notes


def _noted(report: VerifyReport, notes: list[str]) -> VerifyReport:
    if not notes:
        return report
    text = f"{report.summary} (caller's annotations, not re-derived: {', '.join(notes)})"
    return dataclasses.replace(report, summary=text)


def _verify_claim(cert: Certificate, system: DelaySystem, delay: Delay) -> VerifyReport:
    """The kind-specific re-derivation of a CERTIFIED claim (annotations removed)."""
    if cert.kind == GAUSSIAN:
        return _verify_gaussian(cert, system)
    # what a delay cover needs to know of a stability or delay-range certificate
    scope = {"system": cert.system, "criterion": cert.criterion, "delay": cert.delay}
    if cert.kind == DELAY_RANGE:
        _keys(cert.parameters, "parameters", set())
        _keys(cert.bounds, "bounds", set())
        program, lo, hi = range_check_program(cert, system)
        result = _recheck(cert, program, cert.matrices, f"[{lo:g}, {hi:g}]")
        summary = (
            f"{DELAY_RANGE}/{cert.criterion}: CERTIFIED re-checked for every constant delay in "
            f"[{lo:.6g}, {hi:.6g}], min margin {result.min_margin:.3e}"
        )
        return VerifyReport(True, cert.verdict, result.min_margin, summary, verified=scope)
    if cert.kind == PEAK_GAIN:
        gain, outputs, margin, summary = check_peak_gain(cert, system)
        verified = {"gain": gain, "output_gains": outputs}
        return VerifyReport(True, cert.verdict, margin, summary, verified=verified)
    matrices = cert.matrices
    try:
        if cert.kind == "stability":
            _keys(cert.parameters, "parameters", set())
            _keys(cert.bounds, "bounds", set())
            program = build_stability_program(system, cert.criterion, delay)
        elif cert.kind == "ellipsoid":
            _keys(cert.parameters, "parameters", {"w_bar", "lam", "objective", "scaling"},
                  {"w_bar", "lam"})  # fmt: skip
            _keys(cert.bounds, "bounds", {"state", "outputs", "iss_gain", "decay"})
            w_bar = _num(cert.parameters["w_bar"], "parameters.w_bar")
            lam = _num(cert.parameters["lam"], "parameters.lam")
            if cert.parameters.get("objective", "state") not in ("state", "outputs"):
                raise CertificateError(
                    "parameters.objective", f"unknown {cert.parameters['objective']!r}"
                )
            s_x, s_w = _scaling(cert.parameters.get("scaling"))
            if s_x == s_w == 1.0:
                program = build_reachable(system, cert.criterion, delay, w_bar, lam, None)
            else:
                # the certifier's normalised units: an exact congruence of the stored LMI
                work, w_work = normalised_system(system, w_bar, s_x, s_w)
                program = build_reachable(work, cert.criterion, delay, w_work, lam, None)
                matrices = {k: v * s_x**2 for k, v in matrices.items()}
        else:
            raise CertificateError("kind", f"unknown kind {cert.kind!r}")
    except CertificateError:
        raise
    except LmiInputError as exc:
        raise CertificateError(exc.field, str(exc).partition(": ")[2]) from None
    except (KeyError, TypeError, ValueError) as exc:
        raise CertificateError("parameters", f"cannot rebuild the LMIs: {exc}") from None
    result = _recheck(cert, program, matrices, "the stored inputs")
    if cert.kind == "ellipsoid":
        bounds = ellipsoid_bounds(cert.matrices["P"], system.C, w_bar)
        bounds["decay"] = (1.0 - lam) if system.discrete else lam  # rho per step, lambda
        for key in ("state", "iss_gain", "decay"):
            stored = _num(cert.bounds[key], f"bounds.{key}")
            if not _close(stored, bounds[key]):
                raise CertificateError(
                    f"bounds.{key}", f"stored {stored}, recomputed {bounds[key]:.9g}"
                )
        stored_out = _numbers(cert.bounds["outputs"], "bounds.outputs", len(bounds["outputs"]))
        if not all(_close(a, b) for a, b in zip(stored_out, bounds["outputs"], strict=True)):
            raise CertificateError(
                "bounds.outputs", f"stored {stored_out}, recomputed {bounds['outputs']}"
            )
    summary = (
        f"{cert.kind}/{cert.criterion}: CERTIFIED re-checked, min margin {result.min_margin:.3e}"
    )
    verified: dict[str, Any] = {}
    if cert.kind == "ellipsoid":
        # the stored P (caller's units) is what the re-check proved, up to an exact 2^k scale
        P = np.asarray(cert.matrices["P"], float)
        verified = {"P": 0.5 * (P + P.T), "C": system.C, "w_bar": w_bar}
    else:
        verified = scope
    return VerifyReport(True, cert.verdict, result.min_margin, summary, verified=verified)
