"""Verdicts and certificates, with JSON input/output.

A certificate holds everything needed to re-check it without a solver: the system and
delay, the criterion, the decision matrices, the required relative margin, the measured
margins, the bounds (ellipsoid certificates), solver name/status, package versions and
timings. A SHA-256 digest over the canonical JSON of the content detects edits; the
mathematical re-check (:func:`lmi.verify.verify_certificate`) detects wrong matrices.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass, field
from enum import Enum, StrEnum
from pathlib import Path
from typing import Any

import numpy as np

from lmi.errors import CertificateError, LmiInputError
from lmi.jsonfile import parse_json

__all__ = [
    "FORMAT",
    "Certificate",
    "Verdict",
    "check_output_path",
    "content_digest",
    "load_certificates",
    "save_certificates",
]

FORMAT = "fsigc-lmi-certificate/1"


class Verdict(StrEnum):
    """Outcome of an LMI test.

    ``CERTIFIED``: the re-check of the returned matrices passed with the required margin.
    ``NOT_CERTIFIED``: the LMIs have no strictly feasible solution (optimal margin ≤ 0).
    ``INCONCLUSIVE``: solver failure, inaccurate solution or a margin too small to trust.
    """

    CERTIFIED = "CERTIFIED"
    NOT_CERTIFIED = "NOT CERTIFIED"
    INCONCLUSIVE = "INCONCLUSIVE"


def _clean(value: Any) -> Any:
    """Convert numpy types to JSON-ready Python types; non-finite floats become strings."""
    if isinstance(value, np.ndarray):
        return _clean(value.tolist())
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, np.generic):
        return _clean(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, Enum):
        return value.value
    return value


@dataclass
class Certificate:
    """Result of :func:`lmi.certify` or :func:`lmi.ultimate_bound`.

    Attributes
    ----------
    kind : str
        ``"stability"``, ``"ellipsoid"``, ``"gaussian"``, ``"peak-gain"``, ``"sum"``,
        ``"delay-range"`` or ``"delay-cover"``. ``"peak-gain"``: a peak-to-peak gain bound
        (:mod:`lmi.peak_gain`); ``"sum"``: a weighted sum of other certificates' bounds
        (:mod:`lmi.weighted_sum`);
        ``"delay-range"``: stability for every constant delay of an interval, and
        ``"delay-cover"``: the delay intervals a search claims, resting on the certificates
        before it (:mod:`lmi.delay_range`).
    system : dict
        :meth:`lmi.DelaySystem.to_dict` of the system.
    delay : dict
        :meth:`lmi.Delay.to_dict` of the delay.
    criterion : str
    verdict : Verdict
    required_margin : float
        Relative eigenvalue margin the re-check demanded.
    margins : dict
        Measured relative margins, per LMI and positive variable.
    matrices : dict of str to ndarray
        Decision matrices (P, Q, R, ...).
    parameters : dict
        Scalars the LMIs depend on besides the delay (ellipsoid: ``w_bar``, ``lam``).
    bounds : dict
        Ellipsoid certificates: ``state`` (bound on ‖x‖), ``outputs`` (bounds on
        ``|c_i^T x|``), ``iss_gain`` and ``decay``.
    solver : dict
        ``name``, ``status``, ``objective`` and ``message``.
    versions : dict
    timings : dict
        Seconds: ``solve`` (solver-reported), ``wall`` (incl. compilation), ``check``.
    """

    kind: str
    system: dict[str, Any]
    delay: dict[str, Any]
    criterion: str
    verdict: Verdict
    required_margin: float
    margins: dict[str, float] = field(default_factory=dict)
    matrices: dict[str, np.ndarray] = field(default_factory=dict)
    parameters: dict[str, Any] = field(default_factory=dict)
    bounds: dict[str, Any] = field(default_factory=dict)
    solver: dict[str, Any] = field(default_factory=dict)
    versions: dict[str, str] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def certified(self) -> bool:
        """True if the verdict is CERTIFIED."""
        return self.verdict is Verdict.CERTIFIED

    @property
    def min_margin(self) -> float:
        """Smallest measured relative margin (``-inf`` if none)."""
        return min(self.margins.values()) if self.margins else -math.inf

    def content(self) -> dict[str, Any]:
        """JSON-ready dictionary without the digest."""
        return _clean(
            {
                "format": FORMAT,
                "kind": self.kind,
                "system": self.system,
                "delay": self.delay,
                "criterion": self.criterion,
                "verdict": self.verdict.value,
                "required_margin": self.required_margin,
                "margins": self.margins,
                "matrices": self.matrices,
                "parameters": self.parameters,
                "bounds": self.bounds,
                "solver": self.solver,
                "versions": self.versions,
                "timings": self.timings,
            }
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary with a ``digest`` of the content."""
        data = self.content()
        data["digest"] = content_digest(data)
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Certificate:
        """Parse a dictionary written by :meth:`to_dict` (digest not checked here)."""
        if not isinstance(data, dict):
            raise CertificateError("certificate", "expected a JSON object")
        if data.get("format") != FORMAT:
            raise CertificateError("format", f"expected {FORMAT!r}, got {data.get('format')!r}")
        try:
            verdict = Verdict(data["verdict"])
        except KeyError:
            raise CertificateError("verdict", "missing") from None
        except ValueError:
            raise CertificateError("verdict", f"unknown verdict {data['verdict']!r}") from None
        for key in ("kind", "system", "delay", "criterion", "required_margin"):
            if key not in data:
                raise CertificateError(key, "missing")
        matrices = data.get("matrices", {})
        if not isinstance(matrices, dict):
            raise CertificateError("matrices", "expected an object")
        try:
            mats = {k: np.array(v, dtype=float) for k, v in matrices.items()}
        except (TypeError, ValueError, OverflowError):
            raise CertificateError("matrices", "non-numeric entries") from None

        def _f(v: Any) -> float:
            return float(v)

        try:
            margins = {k: _f(v) for k, v in data.get("margins", {}).items()}
            required = float(data["required_margin"])
        except (TypeError, ValueError, AttributeError, OverflowError):
            raise CertificateError("margins", "non-numeric entries") from None
        for key in ("parameters", "bounds", "solver", "versions", "timings"):
            if not isinstance(data.get(key, {}), dict):
                got = type(data[key]).__name__
                raise CertificateError(key, f"expected a JSON object, got {got}")
        return cls(
            kind=data["kind"],
            system=data["system"],
            delay=data["delay"],
            criterion=data["criterion"],
            verdict=verdict,
            required_margin=required,
            margins=margins,
            matrices=mats,
            parameters=data.get("parameters", {}),
            bounds=data.get("bounds", {}),
            solver=data.get("solver", {}),
            versions=data.get("versions", {}),
            timings=data.get("timings", {}),
        )


def content_digest(data: dict[str, Any]) -> str:
    """SHA-256 of the canonical JSON of ``data`` without its ``digest`` key."""
    body = {k: v for k, v in data.items() if k != "digest"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def save_certificates(path: str | Path, certificates: list[Certificate]) -> None:
    """Write ``{"certificates": [...]}`` to ``path`` (floats in shortest round-trip form)."""
    doc = {"certificates": [c.to_dict() for c in certificates]}
    text = json.dumps(doc, indent=1, allow_nan=False) + "\n"
    check_output_path(path)
    try:
        Path(path).write_text(text)
    except OSError as exc:
        raise LmiInputError("out", f"cannot write {path}: {exc.strerror}") from None


def check_output_path(path: str | Path) -> None:
    """Raise :class:`LmiInputError` (field ``out``) unless ``path`` can be written as a file.

    Called before any work is done, so that a bad ``--out`` costs nothing: a directory, a
    missing or non-directory parent, or a parent without write permission is refused.
    """
    p = Path(path)
    if str(path) == "" or p.is_dir():
        raise LmiInputError("out", f"{str(path)!r} is a directory, not a file name")
    parent = p.parent
    if parent.exists() and not parent.is_dir():
        raise LmiInputError("out", f"{path}: {str(parent)!r} is not a directory")
    if not parent.is_dir():
        raise LmiInputError("out", f"{path}: the directory {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK):
        raise LmiInputError("out", f"{path}: the directory {str(parent)!r} is not writable")
    if p.exists() and not os.access(p, os.W_OK):
        raise LmiInputError("out", f"{path}: the file exists and is not writable")


def load_certificates(path: str | Path) -> list[dict[str, Any]]:
    """Read the raw certificate dictionaries from ``path``.

    Raises
    ------
    CertificateError
        Unreadable file; invalid JSON, including ``NaN``/``Infinity`` tokens, numbers beyond
        double range, duplicate keys in an object, integers past Python's digit limit,
        undecodable text and nesting too deep to parse (field ``json``); missing
        ``certificates`` list.
    """
    try:
        text = Path(path).read_bytes()
    except OSError as exc:
        raise CertificateError("path", f"cannot read {path}: {exc.strerror}") from None
    doc = parse_json(text, str(path), CertificateError)
    if not isinstance(doc, dict) or not isinstance(doc.get("certificates"), list):
        raise CertificateError("certificates", "expected an object with a 'certificates' list")
    if not doc["certificates"]:
        raise CertificateError("certificates", "empty list")
    return doc["certificates"]
