"""Stationary covariance and probabilistic bounds for Gaussian disturbances.

For :math:`x_{k+1} = A x_k + E w_k` with :math:`w_k` i.i.d. :math:`N(0, \\sigma^2 I)` and
:math:`\\rho(A) < 1` the state has the stationary distribution :math:`N(0, \\Sigma)`,

.. math::

    \\Sigma = A \\Sigma A^T + \\sigma^2 E E^T = \\sum_{k \\ge 0} A^k (\\sigma^2 E E^T) A^{kT},

solved here with :func:`scipy.linalg.solve_discrete_lyapunov`. From rest (:math:`x_0 = 0`)
the covariance :math:`\\Sigma_k = \\sum_{j<k} A^j \\sigma^2 E E^T A^{jT}` increases to
:math:`\\Sigma`, so every bound below (monotone in the covariance) also holds at every
step :math:`k \\ge 0`, not only in the limit.

Error control: with :math:`R = A\\hat\\Sigma A^T + \\sigma^2 EE^T - \\hat\\Sigma` the residual of
the computed solution, the error :math:`\\Sigma - \\hat\\Sigma = \\sum_k A^k R A^{kT}` lies
between :math:`\\pm\\|R\\|_2 X_I` where :math:`X_I = A X_I A^T + I`, hence
:math:`\\Sigma \\preceq \\hat\\Sigma + \\varepsilon I` with
:math:`\\varepsilon = \\|R\\|_2 \\|X_I\\|_2` (plus a round-off allowance on :math:`R`). The
radii are computed from :math:`C(\\hat\\Sigma + \\varepsilon I)C^T`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import linalg

from lmi.certificate import Certificate, Verdict
from lmi.certify import DEFAULT_MARGIN, versions
from lmi.check import MIN_MARGIN
from lmi.errors import CertificateError, LmiInputError
from lmi.system import DelaySystem

__all__ = [
    "CRITERION",
    "ERROR_RTOL",
    "KIND",
    "GaussianBound",
    "gaussian_bound",
    "gaussian_radii",
]

#: Certificate ``kind`` and ``criterion`` of a Gaussian bound.
KIND = "gaussian"
CRITERION = "stationary-covariance"
#: The re-check demands an a-posteriori error bound ``eps <= ERROR_RTOL * ||Sigma||_2``.
ERROR_RTOL = 1e-6
_EPS = float(np.finfo(float).eps)


def _positive(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
        raise LmiInputError(name, f"expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v <= 0:
        raise LmiInputError(name, f"must be a positive finite number, got {value!r}")
    return v


def _unit_open(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
        raise LmiInputError(name, f"expected a number, got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and 0 < v < 1):
        raise LmiInputError(name, f"must lie in (0, 1), got {value!r}")
    return v


def gaussian_radii(S: np.ndarray, probability: float) -> dict[str, Any]:
    """Radii of a centred Gaussian ``y ~ N(0, S')`` for any ``S' ⪯ S`` (numpy + scipy.stats).

    Parameters
    ----------
    S : ndarray, shape (m, m)
        Output covariance (an upper bound on it in the Loewner order).
    probability : float
        Required probability ``p`` in (0, 1).

    Returns
    -------
    dict
        ``radius``: :math:`P(\\|y\\| \\le r) \\ge p`, the smaller of

        * ``"chi2"``: :math:`r^2 = \\lambda_{\\max}(S)\\,\\chi^2_m{}^{-1}(p)`, since
          :math:`\\|y\\|^2 = \\sum_i \\lambda_i z_i^2 \\le \\lambda_{\\max} \\chi^2_m`;
        * ``"laurent-massart"``: :math:`r^2 = \\operatorname{tr} S + 2\\|\\lambda\\|_2\\sqrt{t}
          + 2\\lambda_{\\max} t`, :math:`t = -\\ln(1-p)` (B. Laurent, P. Massart, "Adaptive
          estimation of a quadratic functional by model selection", Ann. Statist. 28(5),
          2000, Lemma 1), tighter when many eigenvalues are small;

        ``radius_method`` names the one used. ``outputs``: per output
        :math:`|y_i| \\le z_{(1+p)/2}\\sqrt{S_{ii}}` (exact marginal quantile, each output
        on its own). ``simultaneous``: the same with :math:`z` at :math:`(1+p^{1/m})/2`,
        valid for all outputs at once by Šidák's inequality (Z. Šidák, JASA 62, 1967).
        All radii are non-decreasing in ``S``, hence valid for every ``S' ⪯ S``.
    """
    from scipy import stats  # ~0.5 s to import: only where a radius is computed

    S = 0.5 * (S + S.T)
    m = S.shape[0]
    lam = np.clip(np.linalg.eigvalsh(S), 0.0, None)
    lam_max = float(lam[-1])
    chi2 = lam_max * float(stats.chi2.ppf(probability, m))
    t = -math.log1p(-probability)
    lm = float(lam.sum()) + 2.0 * float(np.linalg.norm(lam)) * math.sqrt(t) + 2.0 * lam_max * t
    method, r2 = ("chi2", chi2) if chi2 <= lm else ("laurent-massart", lm)
    std = np.sqrt(np.clip(np.diag(S), 0.0, None))
    z = float(stats.norm.ppf(0.5 * (1.0 + probability)))
    z_all = float(stats.norm.ppf(0.5 * (1.0 + probability ** (1.0 / m))))
    return {
        "radius": math.sqrt(r2),
        "radius_method": method,
        "outputs": [float(v) for v in z * std],
        "simultaneous": [float(v) for v in z_all * std],
    }


def _error_bound(A: np.ndarray, Q: np.ndarray, sigma_hat: np.ndarray) -> tuple[float, float]:
    """A-posteriori bound on ``||Sigma - Sigma_hat||_2`` and the relative residual."""
    n = A.shape[0]
    res = A @ sigma_hat @ A.T + Q - sigma_hat
    scale = (
        float(np.linalg.norm(A, 2)) ** 2 * float(np.linalg.norm(sigma_hat, 2))
        + float(np.linalg.norm(Q, 2))
        + float(np.linalg.norm(sigma_hat, 2))
    )
    r = float(np.linalg.norm(res, 2)) + 4.0 * n * _EPS * scale  # round-off in forming res
    x_eye = linalg.solve_discrete_lyapunov(A, np.eye(n))
    return r * float(np.linalg.norm(x_eye, 2)), float(np.linalg.norm(res, 2)) / max(scale, 1e-300)


@dataclass
class GaussianBound:
    """Result of :func:`gaussian_bound`.

    Attributes
    ----------
    verdict : Verdict
        CERTIFIED only if ``ρ(A) < 1 - margin`` and the numpy re-check passed.
    reason : str
        Why, in one sentence.
    A, E, C : ndarray
        The system (``C`` None means the identity).
    sigma, probability, margin : float
        Inputs.
    spectral_radius : float
        :math:`\\rho(A)`.
    covariance : ndarray or None
        Stationary :math:`\\Sigma` (None unless ρ(A) < 1 and the solve succeeded).
    output_covariance : ndarray or None
        :math:`C \\Sigma C^T`.
    error_bound : float
        :math:`\\varepsilon` with :math:`\\Sigma_{true} \\preceq \\Sigma + \\varepsilon I`.
    residual : float
        Relative Lyapunov residual of ``covariance``.
    radius : float
        :math:`P(\\|Cx\\| \\le r) \\ge` ``probability`` (inf if not certified).
    radius_method : str
        ``"chi2"`` or ``"laurent-massart"`` (see :func:`gaussian_radii`).
    output_radii : list of float
        Per output, :math:`P(|c_i^T x| \\le r_i) \\ge` ``probability``.
    simultaneous_radii : list of float
        All outputs at once with that probability (Šidák).
    timings : dict
        Seconds: ``solve`` and ``check``.
    """

    verdict: Verdict
    reason: str
    A: np.ndarray
    E: np.ndarray
    C: np.ndarray | None
    sigma: float
    probability: float
    margin: float
    spectral_radius: float
    covariance: np.ndarray | None = None
    output_covariance: np.ndarray | None = None
    error_bound: float = math.nan
    residual: float = math.nan
    radius: float = math.inf
    radius_method: str = ""
    output_radii: list[float] = field(default_factory=list)
    simultaneous_radii: list[float] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)
    versions: dict[str, str] = field(default_factory=dict)

    @property
    def certified(self) -> bool:
        """True if the verdict is CERTIFIED."""
        return self.verdict is Verdict.CERTIFIED

    def certificate(self) -> Certificate:
        """The result as a :class:`lmi.Certificate` of kind ``"gaussian"``."""
        system = DelaySystem(A=self.A, E=self.E, C=self.C, domain="discrete")
        matrices: dict[str, np.ndarray] = {}
        bounds: dict[str, Any] = {"spectral_radius": self.spectral_radius}
        if self.certified:
            matrices = {"Sigma": self.covariance, "output_covariance": self.output_covariance}
            bounds.update(
                radius=self.radius,
                radius_method=self.radius_method,
                outputs=list(self.output_radii),
                simultaneous=list(self.simultaneous_radii),
                error_bound=self.error_bound,
                residual=self.residual,
            )
        return Certificate(
            kind=KIND,
            system=system.to_dict(),
            delay={"value": 0.0},
            criterion=CRITERION,
            verdict=self.verdict,
            required_margin=self.margin,
            margins={"spectral": 1.0 - self.spectral_radius},
            matrices=matrices,
            parameters={"sigma": self.sigma, "probability": self.probability},
            bounds=bounds,
            solver={"name": "scipy.linalg.solve_discrete_lyapunov", "status": self.reason},
            versions=dict(self.versions),
            timings=dict(self.timings),
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready certificate dictionary with digest (:meth:`Certificate.to_dict`)."""
        return self.certificate().to_dict()

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> GaussianBound:
        """Parse a dictionary written by :meth:`to_dict` (digest not checked here).

        Raises
        ------
        CertificateError
            Not a Gaussian certificate, or fields missing.
        """
        cert = Certificate.from_dict(data)
        if cert.kind != KIND:
            raise CertificateError("kind", f"expected {KIND!r}, got {cert.kind!r}")
        try:
            system = DelaySystem.from_dict(cert.system)
            b, p = cert.bounds, cert.parameters
            certified = cert.verdict is Verdict.CERTIFIED
            return cls(
                verdict=cert.verdict,
                reason=str(cert.solver.get("status", "")),
                A=system.A,
                E=system.E,
                C=system.C,
                sigma=float(p["sigma"]),
                probability=float(p["probability"]),
                margin=cert.required_margin,
                spectral_radius=float(b["spectral_radius"]),
                covariance=cert.matrices["Sigma"] if certified else None,
                output_covariance=cert.matrices["output_covariance"] if certified else None,
                error_bound=float(b.get("error_bound", math.nan)),
                residual=float(b.get("residual", math.nan)),
                radius=float(b.get("radius", math.inf)),
                radius_method=str(b.get("radius_method", "")),
                output_radii=[float(v) for v in b.get("outputs", [])],
                simultaneous_radii=[float(v) for v in b.get("simultaneous", [])],
                timings=dict(cert.timings),
                versions=dict(cert.versions),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise CertificateError("gaussian", f"malformed Gaussian certificate: {exc}") from None


def gaussian_bound(
    A: Any,
    E: Any,
    C: Any = None,
    *,
    sigma: float = 1.0,
    probability: float = 0.99,
    margin: float = DEFAULT_MARGIN,
) -> GaussianBound:
    """Stationary covariance and a probabilistic radius of ``C x`` for Gaussian noise.

    Parameters
    ----------
    A : array_like, shape (n, n)
        Discrete-time state matrix of :math:`x_{k+1} = A x_k + E w_k`.
    E : array_like, shape (n, q)
        Noise input matrix.
    C : array_like, shape (m, n), optional
        Output rows (identity if None).
    sigma : float
        Standard deviation of each entry of :math:`w_k \\sim N(0, \\sigma^2 I)`, i.i.d.
    probability : float
        Required probability in (0, 1).
    margin : float
        CERTIFIED needs :math:`\\rho(A) < 1 - \\text{margin}`.

    Returns
    -------
    GaussianBound
        CERTIFIED when ``ρ(A) < 1 - margin``, Σ is symmetric PSD and its a-posteriori
        error bound is at most :data:`ERROR_RTOL` ``* ||Σ||``; NOT CERTIFIED when
        ``ρ(A) >= 1`` (no stationary distribution); INCONCLUSIVE otherwise (ρ within the
        margin of 1, or a re-check failure). ``radius`` is the smaller of the χ² and the
        Laurent–Massart bounds of :func:`gaussian_radii`, from :math:`C(\\Sigma +
        \\varepsilon I)C^T`; it holds for the stationary state and, from rest, at every
        step.

    Raises
    ------
    LmiInputError
        Malformed matrices (field ``A``, ``E`` or ``C``), ``sigma`` not positive,
        ``probability`` or ``margin`` outside (0, 1).
    """
    if E is None:
        raise LmiInputError("E", "the Gaussian bound needs the noise input matrix E")
    system = DelaySystem(A=A, E=E, C=C, domain="discrete")  # validates shapes and NaN
    sigma = _positive("sigma", sigma)
    probability = _unit_open("probability", probability)
    margin = _unit_open("margin", margin)
    if margin < MIN_MARGIN:
        raise LmiInputError("margin", f"must be at least {MIN_MARGIN:g} (what the checker "
                            f"accepts), got {margin!r}")  # fmt: skip
    A, E, C = system.A, system.E, system.C
    n = system.n
    rho = float(np.max(np.abs(np.linalg.eigvals(A))))
    base = dict(A=A, E=E, C=C, sigma=sigma, probability=probability, margin=margin,
                spectral_radius=rho, versions=versions())  # fmt: skip
    if rho >= 1.0:
        reason = (
            f"spectral radius rho(A) = {rho:.12g} >= 1: no stationary distribution "
            "(the covariance grows without bound)"
        )
        return GaussianBound(Verdict.NOT_CERTIFIED, reason, **base)
    if rho >= 1.0 - margin:
        reason = f"rho(A) = {rho:.12g} is within the margin {margin:g} of 1"
        return GaussianBound(Verdict.INCONCLUSIVE, reason, **base)
    Q = sigma**2 * (E @ E.T)
    t0 = time.perf_counter()
    raw = linalg.solve_discrete_lyapunov(A, Q)
    t_solve = time.perf_counter() - t0
    t0 = time.perf_counter()
    norm = float(np.linalg.norm(raw, 2)) if np.all(np.isfinite(raw)) else math.inf
    asym = float(np.linalg.norm(raw - raw.T, 2)) if math.isfinite(norm) else math.inf
    Sig = 0.5 * (raw + raw.T)
    problems = []
    if not math.isfinite(norm):
        problems.append("the Lyapunov solution is not finite")
    else:
        eps, residual = _error_bound(A, Q, Sig)
        lam_min = float(np.linalg.eigvalsh(Sig)[0])
        if asym > 1e-9 * norm:
            problems.append(f"asymmetry {asym:.3e} > 1e-9 * ||Sigma||")
        if lam_min < -max(eps, 1e-12 * norm):
            problems.append(f"Sigma is not PSD (min eigenvalue {lam_min:.3e})")
        if eps > ERROR_RTOL * norm:
            problems.append(f"error bound {eps:.3e} > {ERROR_RTOL:g} * ||Sigma|| = {norm:.3e}")
    if problems:
        reason = "numpy re-check failed: " + "; ".join(problems)
        t_check = time.perf_counter() - t0
        return GaussianBound(Verdict.INCONCLUSIVE, reason, **base,
                             timings={"solve": t_solve, "check": t_check})  # fmt: skip
    Cm = np.eye(n) if C is None else C
    S = Cm @ Sig @ Cm.T
    S = 0.5 * (S + S.T)
    radii = gaussian_radii(S + eps * (Cm @ Cm.T), probability)
    t_check = time.perf_counter() - t0
    reason = (
        f"rho(A) = {rho:.6g} < 1 - margin; Lyapunov residual {residual:.1e} (relative), "
        f"error bound {eps:.1e}"
    )
    return GaussianBound(
        Verdict.CERTIFIED,
        reason,
        **base,
        covariance=Sig,
        output_covariance=S,
        error_bound=eps,
        residual=residual,
        radius=radii["radius"],
        radius_method=radii["radius_method"],
        output_radii=radii["outputs"],
        simultaneous_radii=radii["simultaneous"],
        timings={"solve": t_solve, "check": t_check},
    )
