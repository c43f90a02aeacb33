"""Validated descriptions of delayed linear systems and of delay ranges.

A :class:`DelaySystem` holds plain matrices of

.. math::

    x_{k+1} = A x_k + A_d x_{k-d_k} + E w_k \\quad\\text{(discrete)}, \\qquad
    \\dot x(t) = A x(t) + A_d x(t - h(t)) + E w(t) \\quad\\text{(continuous)},

with optional outputs :math:`y = C x` whose peaks are bounded by the ellipsoid analysis.
A :class:`Delay` is either a constant delay or an interval ``[lower, upper]`` (time-varying
delay), with an optional bound ``rate`` on :math:`\\dot h` for continuous time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lmi.check import MIN_MARGIN
from lmi.errors import LmiInputError
from lmi.jsonfile import parse_json

__all__ = [
    "DOMAINS",
    "MAX_DELAY",
    "MAX_ENTRY",
    "MAX_WBAR",
    "MIN_WBAR",
    "Delay",
    "DelaySystem",
    "Task",
    "load_task",
    "task_from_dict",
]

DOMAINS = ("discrete", "continuous")
#: Largest magnitude of a matrix entry. The LMIs form products such as ``h² Aᵀ R A``; with
#: entries and delays below these limits they stay far inside double range.
MAX_ENTRY = 1e12
#: Largest delay (time units in continuous time, samples in discrete time).
MAX_DELAY = 1e12
#: Range of a disturbance bound: the ellipsoid analysis rescales by powers of two near
#: ``w_bar`` and ``w_bar ||E||``, which the checker accepts within ``2**±256``.
MIN_WBAR, MAX_WBAR = 1e-12, 1e12


def _matrix(
    name: str, value: Any, *, rows: int | None = None, cols: int | None = None
) -> np.ndarray:
    """Convert ``value`` to a finite 2-D float array, raising :class:`LmiInputError`."""
    try:
        arr = np.array(value, dtype=float)
    except OverflowError:
        raise LmiInputError(name, "an entry is too large for a float") from None
    except (TypeError, ValueError) as exc:
        raise LmiInputError(name, f"not a numeric matrix ({exc})") from None
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    if arr.ndim != 2:
        raise LmiInputError(name, f"expected a 2-D matrix, got an array of shape {arr.shape}")
    if arr.size == 0:
        raise LmiInputError(name, "empty matrix")
    if not np.all(np.isfinite(arr)):
        raise LmiInputError(name, "contains NaN or Inf entries")
    big = float(np.max(np.abs(arr)))
    if big > MAX_ENTRY:
        raise LmiInputError(name, f"entry of magnitude {big:.3g} exceeds {MAX_ENTRY:g}")
    if rows is not None and arr.shape[0] != rows:
        raise LmiInputError(name, f"has {arr.shape[0]} rows, expected {rows}")
    if cols is not None and arr.shape[1] != cols:
        raise LmiInputError(name, f"has {arr.shape[1]} columns, expected {cols}")
    return arr


@dataclass(frozen=True)
class DelaySystem:
    """Matrices of a linear system with one state delay.

    Parameters
    ----------
    A : array_like, shape (n, n)
        Undelayed state matrix.
    Ad : array_like, shape (n, n), optional
        Delayed state matrix (zero if omitted).
    E : array_like, shape (n, m), optional
        Disturbance input matrix (needed only for the ellipsoid / ISS analysis).
    C : array_like, shape (p, n), optional
        Output rows :math:`c_i^T` whose peak :math:`|c_i^T x|` is bounded.
    domain : {"discrete", "continuous"}
        Time domain.
    name : str
        Free label, copied into certificates.

    Raises
    ------
    LmiInputError
        Non-square or mismatched matrices, NaN/Inf entries or an unknown domain; the
        message names the field.
    """

    A: np.ndarray
    Ad: np.ndarray | None = None
    E: np.ndarray | None = None
    C: np.ndarray | None = None
    domain: str = "discrete"
    name: str = ""

    def __post_init__(self) -> None:
        if self.domain not in DOMAINS:
            raise LmiInputError("domain", f"must be one of {DOMAINS}, got {self.domain!r}")
        A = _matrix("A", self.A)
        n = A.shape[0]
        if A.shape != (n, n):
            raise LmiInputError("A", f"must be square, got shape {A.shape}")
        Ad = np.zeros((n, n)) if self.Ad is None else _matrix("Ad", self.Ad, rows=n, cols=n)
        E = None if self.E is None else _matrix("E", self.E, rows=n)
        C = None if self.C is None else _matrix("C", self.C, cols=n)
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "Ad", Ad)
        object.__setattr__(self, "E", E)
        object.__setattr__(self, "C", C)

    @property
    def n(self) -> int:
        """State dimension."""
        return self.A.shape[0]

    @property
    def discrete(self) -> bool:
        """True for a discrete-time system."""
        return self.domain == "discrete"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (matrices as nested lists)."""
        out: dict[str, Any] = {"name": self.name, "domain": self.domain, "A": self.A.tolist()}
        out["Ad"] = self.Ad.tolist()
        if self.E is not None:
            out["E"] = self.E.tolist()
        if self.C is not None:
            out["outputs"] = self.C.tolist()
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> DelaySystem:
        """Build from a dictionary with keys ``A``, ``Ad``, ``E``, ``outputs``, ``domain``."""
        if not isinstance(data, dict):
            raise LmiInputError("system", "expected a JSON object")
        if "A" not in data:
            raise LmiInputError("A", "missing")
        if "domain" not in data:
            raise LmiInputError("domain", 'missing ("discrete" or "continuous")')
        return cls(
            A=data["A"],
            Ad=data.get("Ad"),
            E=data.get("E"),
            C=data.get("outputs"),
            domain=data["domain"],
            name=str(data.get("name", "")),
        )


def _number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise LmiInputError(name, f"expected a number, got {value!r}")
    try:
        v = float(value)
    except OverflowError:
        raise LmiInputError(name, "too large for a float") from None
    if not math.isfinite(v):
        raise LmiInputError(name, "must be finite")
    return v


def _delay_value(name: str, value: Any) -> float:
    v = _number(name, value)
    if v < 0:
        raise LmiInputError(name, f"must be non-negative, got {v}")
    if v > MAX_DELAY:
        raise LmiInputError(name, f"{v:.3g} exceeds the largest delay {MAX_DELAY:g}")
    return v


def disturbance_bound(value: Any) -> float:
    """Validate a disturbance bound ``w_bar``: a number in ``[MIN_WBAR, MAX_WBAR]``."""
    v = _number("disturbance_bound", value)
    if not MIN_WBAR <= v <= MAX_WBAR:
        raise LmiInputError(
            "disturbance_bound", f"must lie in [{MIN_WBAR:g}, {MAX_WBAR:g}], got {v:g}"
        )
    return v


def required_margin(value: Any) -> float:
    """Validate a required relative margin: in ``[MIN_MARGIN, 1)``, what the checker accepts."""
    v = _number("margin", value)
    if not MIN_MARGIN <= v < 1:
        raise LmiInputError("margin", f"must lie in [{MIN_MARGIN:g}, 1), got {v:g}")
    return v


@dataclass(frozen=True)
class Delay:
    """A constant delay or a time-varying delay in ``[lower, upper]``.

    Use :meth:`constant` or :meth:`interval`. In discrete time the bounds are integers
    (numbers of samples); in continuous time they are non-negative reals.

    Parameters
    ----------
    lower, upper : float
        Delay bounds, ``0 <= lower <= upper``; equal for a constant delay.
    varying : bool
        True for a time-varying delay in the interval, False for a constant one.
    rate : float or None
        Bound :math:`\\mu` on :math:`\\dot h(t)` (continuous time only, time-varying
        delays only); None if unknown. A delay confined to ``[lower, upper]`` cannot
        decrease forever, so :math:`\\mu \\ge 0` (a negative bound describes no delay at
        all and would make every criterion vacuous). With :math:`\\mu \\ge 1` the
        Jensen and Wirtinger criteria drop their rate term (they hold for any delay in
        the interval, however fast); the delay-independent one needs :math:`\\mu < 1`.
    """

    lower: float
    upper: float
    varying: bool = False
    rate: float | None = None

    def __post_init__(self) -> None:
        lo = _delay_value("delay.min", self.lower)
        hi = _delay_value("delay.max", self.upper)
        if hi < lo:
            raise LmiInputError("delay.max", f"inverted range: max {hi} < min {lo}")
        if not isinstance(self.varying, bool):
            raise LmiInputError("delay.varying", f"expected true/false, got {self.varying!r}")
        if not self.varying and hi != lo:
            raise LmiInputError("delay", "a constant delay needs lower == upper")
        rate = self.rate
        if rate is not None:
            if not self.varying:
                raise LmiInputError("delay.rate", "a rate bound applies to a time-varying delay")
            rate = _number("delay.rate", rate)
            if rate < 0:
                raise LmiInputError(
                    "delay.rate",
                    f"must be >= 0, got {rate:g}: no delay in [{lo:g}, {hi:g}] can have "
                    "dh/dt <= a negative bound forever",
                )
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)
        object.__setattr__(self, "rate", rate)

    @classmethod
    def constant(cls, value: float) -> Delay:
        """A constant delay ``value``."""
        v = _delay_value("delay", value)
        return cls(v, v, False, None)

    @classmethod
    def interval(cls, lower: float, upper: float, rate: float | None = None) -> Delay:
        """A time-varying delay in ``[lower, upper]`` with optional rate bound."""
        return cls(lower, upper, True, rate)

    @property
    def is_constant(self) -> bool:
        """True for a constant delay."""
        return not self.varying

    def check_domain(self, domain: str) -> None:
        """Raise if the delay does not suit the time domain (integers in discrete time)."""
        if domain == "discrete":
            for name, v in (("delay.min", self.lower), ("delay.max", self.upper)):
                if v != round(v):
                    raise LmiInputError(name, f"discrete delays are integers, got {v}")
            if self.rate is not None:
                raise LmiInputError("delay.rate", "a rate bound applies to continuous time only")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary."""
        if self.is_constant:
            return {"value": self.lower}
        return {"min": self.lower, "max": self.upper, "rate": self.rate}

    @classmethod
    def from_json(cls, value: Any) -> Delay:
        """Parse ``3``, ``{"value": 3}`` or ``{"min": 0, "max": 3, "rate": 0.5}``."""
        if isinstance(value, dict):
            unknown = set(value) - {"value", "min", "max", "rate"}
            if unknown:
                raise LmiInputError("delay", f"unknown keys {sorted(unknown)}")
            if "value" in value:
                extra = sorted(set(value) - {"value"})
                if extra:
                    raise LmiInputError(
                        f"delay.{extra[0]}", 'a constant delay {"value": h} takes no other key'
                    )
                return cls.constant(value["value"])
            if "max" not in value:
                raise LmiInputError("delay.max", "missing")
            return cls.interval(value.get("min", 0.0), value["max"], value.get("rate"))
        return cls.constant(value)


@dataclass(frozen=True)
class Task:
    """What a JSON system file asks for: a system, a delay, a criterion and options."""

    system: DelaySystem
    delay: Delay | None
    criterion: str
    disturbance_bound: float | None = None
    solver: str = "CLARABEL"
    margin: float = 1e-9
    options: dict[str, Any] = field(default_factory=dict)


_TASK_KEYS = {
    "name", "domain", "A", "Ad", "E", "outputs", "delay", "criterion",
    "disturbance_bound", "solver", "margin", "ellipsoid_criterion", "description",
}  # fmt: skip


def task_from_dict(data: dict[str, Any]) -> Task:
    """Validate a parsed JSON system description; see ``examples/lmi/README.md``."""
    if not isinstance(data, dict):
        raise LmiInputError("system", "expected a JSON object at top level")
    unknown = set(data) - _TASK_KEYS
    if unknown:
        raise LmiInputError(sorted(unknown)[0], "unknown key")
    system = DelaySystem.from_dict(data)
    delay = None if data.get("delay") is None else Delay.from_json(data["delay"])
    if delay is not None:
        delay.check_domain(system.domain)
    wbar = data.get("disturbance_bound")
    if wbar is not None:
        wbar = disturbance_bound(wbar)
        if system.E is None:
            raise LmiInputError("E", "a disturbance bound needs the input matrix E")
    margin = required_margin(data.get("margin", 1e-9))
    criterion = data.get("criterion", "jensen")
    if not isinstance(criterion, str):
        raise LmiInputError("criterion", "expected a string")
    solver = data.get("solver", "CLARABEL")
    if not isinstance(solver, str):
        raise LmiInputError("solver", "expected a string")
    options = {}
    if "ellipsoid_criterion" in data:
        if data["ellipsoid_criterion"] not in ("delay-independent", "jensen"):
            raise LmiInputError(
                "ellipsoid_criterion",
                f"must be 'delay-independent' or 'jensen', got {data['ellipsoid_criterion']!r}",
            )
        options["ellipsoid_criterion"] = data["ellipsoid_criterion"]
    return Task(system, delay, criterion, wbar, solver, margin, options)


def load_task(path: str | Path) -> Task:
    """Read and validate a JSON system description file."""
    try:
        text = Path(path).read_bytes()
    except OSError as exc:
        raise LmiInputError("path", f"cannot read {path}: {exc.strerror}") from None
    return task_from_dict(parse_json(text, str(path), LmiInputError, constants=True))
