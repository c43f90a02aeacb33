"""Round-off-safe output peak of an ellipsoid ``{x : x^T P x <= 1}`` (numpy only).

Used by the weighted sums (:mod:`lmi.weighted_sum`) and the peak-gain bound
(:mod:`lmi.peak_gain`), and by the checker through both.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from lmi.errors import CertificateError

__all__ = ["PEAK_MARGIN", "peak_bound"]

#: Relative eigenvalue margin demanded of ``P - C^T C / g`` by :func:`peak_bound` (far above
#: the round-off of forming it and of ``eigvalsh``, about ``n`` eps).
PEAK_MARGIN = 1e-12
_EPS = float(np.finfo(float).eps)


def _up(x: float) -> float:
    """The next float above ``x`` (an upper bound of the exact result of one rounded op)."""
    return math.nextafter(x, math.inf)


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
