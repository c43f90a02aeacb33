"""lmi: Lyapunov–Krasovskii LMIs for delayed linear systems (cvxpy + Clarabel).

Plain matrices in, a re-checked certificate out. Knows nothing of UAVs.

Systems :math:`x_{k+1} = A x_k + A_d x_{k-d_k} + E w_k` and
:math:`\\dot x = A x + A_d x(t-h(t)) + E w`. Typical use::

    import lmi
    sys = lmi.DelaySystem(A=..., Ad=..., domain="continuous")
    cert = lmi.certify(sys, "wirtinger", 2.5)            # constant delay 2.5
    cert = lmi.certify(sys, "jensen", (0.0, 1.0, 0.5))   # h(t) in [0, 1], dh/dt <= 0.5
    res = lmi.max_delay(sys, "wirtinger")                # res.upper
    cert = lmi.certify(sys, "bessel-legendre-3", 6.1)    # continuous, constant delay
    bound = lmi.ultimate_bound(sys_with_E, w_bar=0.1, delay=2)  # bound.bounds["state"]
    pg = lmi.peak_gain(A, E, C)             # pg.bounds["gain"] >= sum_j ||C A^j E||
    g = lmi.gaussian_bound(A, E, C, sigma=0.1, probability=0.99)  # g.radius, g.covariance
    total = lmi.bound_sum([bound, g.certificate()],                # weighted sum of bounds
                          [lmi.SumTerm(0, "output_norm", 2.0), lmi.SumTerm(1, "radius", 1.0)])

Exact, LMI-free references (lifted matrix, crossing delays of the quasi-polynomial,
spectral discretisation) live in :mod:`lmi.exact`.

A certificate's verdict is CERTIFIED only when the returned matrices pass a numpy
re-check (:mod:`lmi.check`) of the rebuilt LMIs with a relative eigenvalue margin;
:func:`verify_certificate` repeats that check from a stored certificate.
"""

import importlib
from typing import TYPE_CHECKING, Any

# Public names -> their module. They are imported on first use (PEP 562), so that
# ``fsigc-lmi check`` (numpy, scipy.linalg and the re-check modules) does not pay for cvxpy,
# scipy.stats or scipy.optimize, which only solving and the Gaussian radii need.
_WHERE = {
    "Certificate": "lmi.certificate",
    "Verdict": "lmi.certificate",
    "load_certificates": "lmi.certificate",
    "save_certificates": "lmi.certificate",
    "CRITERIA": "lmi.criteria",
    "ultimate_bound": "lmi.ellipsoid",
    "CertificateError": "lmi.errors",
    "LmiInputError": "lmi.errors",
    "ProblemTooLargeError": "lmi.errors",
    "SolverUnavailableError": "lmi.errors",
    "UnstableSystemError": "lmi.errors",
    "GaussianBound": "lmi.gaussian",
    "gaussian_bound": "lmi.gaussian",
    "MaxDelayResult": "lmi.maxdelay",
    "max_delay": "lmi.maxdelay",
    "ELLIPSOID_CRITERIA": "lmi.reachable",
    "available_solvers": "lmi.solve",
    "Delay": "lmi.system",
    "DelaySystem": "lmi.system",
    "Task": "lmi.system",
    "load_task": "lmi.system",
    "VerifyReport": "lmi.verify",
    "verify_certificate": "lmi.verify",
    "verify_certificates": "lmi.verify",
    "SumTerm": "lmi.weighted_sum",
    "bound_sum": "lmi.weighted_sum",
    "peak_bound": "lmi.peak",
}

# ``certify`` and ``peak_gain`` share their module's name: importing the submodule would
# set ``lmi.certify`` to the module, so the functions are bound here, at once (both modules
# are cheap: cvxpy is imported by lmi.solve only when a problem is compiled).
from lmi.certify import DEFAULT_MARGIN, certify  # noqa: E402
from lmi.peak_gain import peak_gain  # noqa: E402

if TYPE_CHECKING:
    from lmi.certificate import Certificate, Verdict, load_certificates, save_certificates
    from lmi.criteria import CRITERIA
    from lmi.ellipsoid import ultimate_bound
    from lmi.errors import (
        CertificateError,
        LmiInputError,
        ProblemTooLargeError,
        SolverUnavailableError,
        UnstableSystemError,
    )
    from lmi.gaussian import GaussianBound, gaussian_bound
    from lmi.maxdelay import MaxDelayResult, max_delay
    from lmi.peak import peak_bound
    from lmi.reachable import ELLIPSOID_CRITERIA
    from lmi.solve import available_solvers
    from lmi.system import Delay, DelaySystem, Task, load_task
    from lmi.verify import VerifyReport, verify_certificate, verify_certificates
    from lmi.weighted_sum import SumTerm, bound_sum


def __getattr__(name: str) -> Any:
    """Import a public name's module on first use."""
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'lmi' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


__all__ = [
    "CRITERIA",
    "DEFAULT_MARGIN",
    "ELLIPSOID_CRITERIA",
    "Certificate",
    "CertificateError",
    "Delay",
    "DelaySystem",
    "GaussianBound",
    "LmiInputError",
    "MaxDelayResult",
    "ProblemTooLargeError",
    "SolverUnavailableError",
    "SumTerm",
    "Task",
    "UnstableSystemError",
    "Verdict",
    "VerifyReport",
    "available_solvers",
    "bound_sum",
    "certify",
    "gaussian_bound",
    "load_certificates",
    "load_task",
    "max_delay",
    "peak_bound",
    "peak_gain",
    "save_certificates",
    "ultimate_bound",
    "verify_certificate",
    "verify_certificates",
]
