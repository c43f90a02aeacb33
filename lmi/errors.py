"""Exceptions of the ``lmi`` package.

Every error subclasses a builtin so callers may catch ``ValueError`` or ``RuntimeError``;
each message names the offending field.
"""

from __future__ import annotations

__all__ = [
    "CertificateError",
    "LmiInputError",
    "ProblemTooLargeError",
    "SolverUnavailableError",
    "UnstableSystemError",
]


class LmiInputError(ValueError):
    """Bad user input: malformed matrix, delay, criterion, option or JSON field.

    Parameters
    ----------
    field : str
        Name of the offending field (for example ``"A"`` or ``"delay.max"``).
    message : str
        What is wrong with it.
    """

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        super().__init__(f"{field}: {message}")


class SolverUnavailableError(LmiInputError):
    """The requested SDP solver is not installed or not known to cvxpy."""


class CertificateError(LmiInputError):
    """A certificate file is malformed, inconsistent or has been tampered with."""


class UnstableSystemError(LmiInputError):
    """The system is not (certifiably) Schur stable where a bound needs it, e.g. ``rho(A) >= 1``."""


class ProblemTooLargeError(LmiInputError):
    """The SDP's estimated memory exceeds the limit (:mod:`lmi.size`); raise it to proceed."""
