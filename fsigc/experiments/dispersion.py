"""Dispersions of a Monte Carlo campaign: named distributions of the plant and the scenario.

A dispersion spec maps a parameter name (:data:`PARAMETERS`) to a distribution, given as a
mapping with ``"dist"`` and its arguments:

==============  =================================================  ===========================
``dist``        arguments                                          draw
==============  =================================================  ===========================
``fixed``       ``value``                                          ``value``
``uniform``     ``low``, ``high``                                  uniform on ``[low, high)``
``normal``      ``mean``, ``std``, optional ``low``, ``high``      Gaussian, truncated to
                                                                   ``[low, high]`` when given
``lognormal``   ``median``, ``sigma``                              ``median · exp(sigma · N)``
``choice``      ``values`` (a non-empty list)                      one of them, equally likely
``integers``    ``low``, ``high`` (integers)                       uniform on ``low..high``
==============  =================================================  ===========================

Each parameter has a range it must stay in (:data:`PARAMETERS`, e.g. ``mass`` > 0): a
distribution whose support leaves it is refused when the spec is read
(:class:`DispersionError`, naming the parameter), never clipped at draw time; a normal
distribution for a bounded parameter must therefore be truncated inside the range.

Draws are a pure function of ``(campaign seed, draw index)``: each parameter of draw ``i``
comes from its own generator seeded with ``SeedSequence([seed, i, crc32(name)])`` (one uniform
number through the distribution's quantile function), so any subset of draws reproduces on its
own, in any order, on any worker, and adding a parameter to a spec does not change the others'
values. Draw ``i`` flies with the run seed ``seed + i`` (the disturbance and sensor noise).
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "DISTRIBUTIONS",
    "PARAMETERS",
    "Dispersion",
    "DispersionError",
    "Distribution",
    "apply_draw",
    "draw",
    "parse_dispersions",
]


class DispersionError(ValueError):
    """A dispersion spec that names an unknown parameter or distribution, or leaves a range."""


@dataclass(frozen=True)
class _Param:
    unit: str
    low: float  # range the parameter must stay in
    high: float
    low_open: bool  # True: the value must be > low (else >= low)
    integer: bool
    what: str


_INF = math.inf
PARAMETERS: Mapping[str, _Param] = {
    "mass": _Param("kg", 0.0, _INF, True, False, "plant mass"),
    "inertia_scale": _Param("-", 0.0, _INF, True, False, "factor on the FMU's Jxx, Jyy, Jzz"),
    "drag_lin": _Param("N.s/m", 0.0, _INF, False, False, "linear drag coefficient"),
    "drag_quad": _Param("N.s2/m2", 0.0, _INF, False, False, "quadratic drag coefficient"),
    "tau_act": _Param("s", 0.0, _INF, False, False, "actuator lag time constant"),
    "wind_speed": _Param("m/s", 0.0, _INF, False, False, "steady horizontal wind speed"),
    "wind_direction": _Param(
        "deg", -_INF, _INF, False, False, "wind direction, from +x towards +y"
    ),
    "delay_steps": _Param("periods", 0.0, 1000.0, False, True, "input delay"),
    "noise_acc": _Param("m/s2", 0.0, _INF, False, False, "acceleration noise std per axis"),
    "pos_std": _Param("m", 0.0, _INF, False, False, "GNSS position noise std"),
    "vel_std": _Param("m/s", 0.0, _INF, False, False, "GNSS velocity noise std"),
    "offset_x": _Param("m", -_INF, _INF, False, False, "initial position offset along x"),
    "offset_y": _Param("m", -_INF, _INF, False, False, "initial position offset along y"),
    "offset_z": _Param("m", -_INF, _INF, False, False, "initial position offset along z"),
}
"""Parameters a campaign can disperse: unit, the range each must stay in, and what it is."""

DISTRIBUTIONS: Mapping[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "fixed": (("value",), ()),
    "uniform": (("low", "high"), ()),
    "normal": (("mean", "std"), ("low", "high")),
    "lognormal": (("median", "sigma"), ()),
    "choice": (("values",), ()),
    "integers": (("low", "high"), ()),
}
"""Distribution name → (required arguments, optional arguments)."""


@dataclass(frozen=True)
class Distribution:
    """One named distribution with its arguments (checked by :func:`parse_dispersions`)."""

    dist: str
    args: Mapping[str, Any]

    def support(self) -> tuple[float, float]:
        """Smallest and largest value a draw can take."""
        a = self.args
        if self.dist == "fixed":
            return float(a["value"]), float(a["value"])
        if self.dist in ("uniform", "integers"):
            return float(a["low"]), float(a["high"])
        if self.dist == "normal":
            return float(a.get("low", -_INF)), float(a.get("high", _INF))
        if self.dist == "lognormal":
            return (0.0, _INF) if a["sigma"] > 0 else (a["median"], a["median"])
        values = [float(v) for v in a["values"]]
        return min(values), max(values)

    def ppf(self, u: float) -> float:
        """The value at the quantile ``u`` in ``[0, 1)``."""
        a = self.args
        if self.dist == "fixed":
            return float(a["value"])
        if self.dist == "uniform":
            return float(a["low"] + (a["high"] - a["low"]) * u)
        if self.dist == "integers":
            n = int(a["high"]) - int(a["low"]) + 1
            return float(int(a["low"]) + min(int(u * n), n - 1))
        if self.dist == "choice":
            values = a["values"]
            return float(values[min(int(u * len(values)), len(values) - 1)])
        from scipy import stats

        if self.dist == "lognormal":
            return float(a["median"] * math.exp(a["sigma"] * stats.norm.ppf(u)))
        mean, std = float(a["mean"]), float(a["std"])
        if std == 0:
            return mean
        lo = (float(a.get("low", -_INF)) - mean) / std
        hi = (float(a.get("high", _INF)) - mean) / std
        return float(mean + std * stats.truncnorm.ppf(u, lo, hi))

    def as_dict(self) -> dict[str, Any]:
        """The JSON form, ``{"dist": ..., **args}``."""
        return {"dist": self.dist, **dict(self.args)}


@dataclass(frozen=True)
class Dispersion:
    """The dispersions of a campaign: parameter name → :class:`Distribution`, and the seed."""

    params: Mapping[str, Distribution]
    seed: int = 0

    def draw(self, index: int) -> dict[str, float]:
        """The parameter values of draw ``index`` (see :func:`draw`)."""
        return draw(self, index)

    def run_seed(self, index: int) -> int:
        """The run seed of draw ``index``: ``seed + index``."""
        return int(self.seed) + int(index)

    def as_dict(self) -> dict[str, Any]:
        """The JSON form of the dispersions (without the seed)."""
        return {name: d.as_dict() for name, d in self.params.items()}


def _number(name: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise DispersionError(f"dispersion {name}: {key} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise DispersionError(f"dispersion {name}: {key} must be finite, got {value!r}")
    return float(value)


def _check_args(name: str, dist: str, args: dict[str, Any]) -> None:
    if dist == "choice":
        values = args["values"]
        if not isinstance(values, list | tuple) or not values:
            raise DispersionError(f"dispersion {name}: values must be a non-empty list")
        for v in values:
            _number(name, "values", v)
        return
    for key, value in args.items():
        _number(name, key, value)
    if dist in ("uniform", "integers") and not args["low"] <= args["high"]:
        raise DispersionError(
            f"dispersion {name}: low must not exceed high, got {args['low']} > {args['high']}"
        )
    if dist == "uniform" and args["low"] == args["high"]:
        raise DispersionError(f"dispersion {name}: uniform needs low < high (use fixed)")
    if dist == "integers" and any(int(args[k]) != args[k] for k in ("low", "high")):
        raise DispersionError(f"dispersion {name}: integers needs integer low and high")
    if dist == "normal":
        if args["std"] < 0:
            raise DispersionError(f"dispersion {name}: std must be >= 0, got {args['std']}")
        lo, hi = args.get("low", -_INF), args.get("high", _INF)
        if not lo < hi:
            raise DispersionError(f"dispersion {name}: low must be below high, got {lo}, {hi}")
        if args["std"] == 0 and not lo <= args["mean"] <= hi:
            raise DispersionError(f"dispersion {name}: mean outside [low, high]")
    if dist == "lognormal":
        if args["median"] <= 0:
            raise DispersionError(f"dispersion {name}: median must be > 0, got {args['median']}")
        if args["sigma"] < 0:
            raise DispersionError(f"dispersion {name}: sigma must be >= 0, got {args['sigma']}")


def _in_range(p: _Param, value: float) -> bool:
    lo_ok = value > p.low if p.low_open else value >= p.low
    return lo_ok and value <= p.high


def _range_text(p: _Param) -> str:
    lo = f"> {p.low:g}" if p.low_open else f">= {p.low:g}"
    if p.low == -_INF:
        lo = ""
    hi = f"<= {p.high:g}" if p.high < _INF else ""
    return " and ".join(x for x in (lo, hi) if x)


def _check_range(name: str, d: Distribution) -> None:
    p = PARAMETERS[name]
    lo, hi = d.support()
    # a normal without bounds on a side where the parameter is bounded would leave the range
    for bound, value in (("low", lo), ("high", hi)):
        if not math.isfinite(value) and math.isfinite(getattr(p, bound)):
            raise DispersionError(
                f"dispersion {name}: a {d.dist} distribution is unbounded "
                f"{'below' if bound == 'low' else 'above'}, but {name} must be {_range_text(p)}"
                + (f": give {bound} (a truncated normal)" if d.dist == "normal" else "")
            )
    if d.dist == "choice":
        bad = [v for v in d.args["values"] if not _in_range(p, float(v))]
    else:
        bad = [v for v in (lo, hi) if math.isfinite(v) and not _in_range(p, v)]
    if bad:
        raise DispersionError(
            f"dispersion {name}: values down to {lo:g} and up to {hi:g} can be drawn, but "
            f"{name} ({p.what}, {p.unit}) must be {_range_text(p)}"
        )
    if p.integer and d.dist not in ("integers", "fixed", "choice"):
        raise DispersionError(
            f"dispersion {name}: {name} is a whole number of {p.unit}: use integers, choice "
            f"or fixed, not {d.dist}"
        )
    if p.integer:
        values = d.args["values"] if d.dist == "choice" else [lo, hi]
        if any(float(v) != int(v) for v in values):
            raise DispersionError(f"dispersion {name}: {name} must be whole {p.unit}")


def parse_dispersions(spec: Mapping[str, Any] | None, seed: int = 0) -> Dispersion:
    """Check a dispersion spec and return it as a :class:`Dispersion`.

    Parameters
    ----------
    spec : mapping or None
        Parameter name → ``{"dist": NAME, ...arguments}`` (see the module's table).
    seed : int
        The campaign seed (draw ``i`` flies with run seed ``seed + i``).

    Raises
    ------
    DispersionError
        An unknown parameter or distribution, missing or unknown arguments, a non-finite
        number, or a distribution that can draw values outside the parameter's range.
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise DispersionError(f"seed must be a non-negative integer, got {seed!r}")
    if spec is None:
        spec = {}
    if not isinstance(spec, Mapping):
        raise DispersionError(f"dispersions must be a mapping of parameter names, got {spec!r}")
    out: dict[str, Distribution] = {}
    for name, entry in spec.items():
        if name not in PARAMETERS:
            raise DispersionError(
                f"unknown dispersion parameter {name!r}; valid: {', '.join(PARAMETERS)}"
            )
        if not isinstance(entry, Mapping) or "dist" not in entry:
            raise DispersionError(
                f"dispersion {name}: expected {{'dist': NAME, ...}}, got {entry!r}"
            )
        dist = entry["dist"]
        if dist not in DISTRIBUTIONS:
            raise DispersionError(
                f"dispersion {name}: unknown distribution {dist!r}; valid: "
                f"{', '.join(DISTRIBUTIONS)}"
            )
        required, optional = DISTRIBUTIONS[dist]
        args = {k: v for k, v in entry.items() if k != "dist"}
        missing = [k for k in required if k not in args]
        if missing:
            raise DispersionError(f"dispersion {name}: {dist} needs {', '.join(missing)}")
        extra = sorted(set(args) - set(required) - set(optional))
        if extra:
            raise DispersionError(
                f"dispersion {name}: unknown argument {extra[0]!r} of {dist} "
                f"(takes {', '.join(required + optional)})"
            )
        _check_args(name, dist, args)
        d = Distribution(dist, dict(args))
        _check_range(name, d)
        out[name] = d
    return Dispersion(out, int(seed))


def draw(dispersion: Dispersion, index: int) -> dict[str, float]:
    """The values of draw ``index``: a pure function of ``(dispersion.seed, index)``.

    Raises
    ------
    DispersionError
        A negative or non-integer index.
    """
    if isinstance(index, bool) or int(index) != index or index < 0:
        raise DispersionError(f"draw index must be a non-negative integer, got {index!r}")
    out: dict[str, float] = {}
    for name, dist in dispersion.params.items():
        key = zlib.crc32(name.encode())
        rng = np.random.default_rng(np.random.SeedSequence([int(dispersion.seed), int(index), key]))
        value = dist.ppf(float(rng.random()))
        out[name] = round(value) if PARAMETERS[name].integer else value
    return out


def apply_draw(
    config: Mapping[str, Any], values: Mapping[str, float], plant_defaults: Mapping[str, float]
) -> tuple[dict[str, Any], tuple[float, float, float] | None]:
    """A scenario's :class:`~fsigc.simulation.SimConfig` overrides with one draw applied.

    Parameters
    ----------
    config : mapping
        The scenario's config overrides (``plant_params``, ``wind``, ``sensor``, ``delay``,
        ``dt``, ``noise_acc``, ...).
    values : mapping
        A draw (:func:`draw`).
    plant_defaults : mapping
        The FMU's parameter start values (for ``inertia_scale``: ``Jxx``, ``Jyy``, ``Jzz``).

    Returns
    -------
    config : dict
        The overrides with the draw in: plant parameters, the wind (speed and direction in the
        horizontal plane; one given alone keeps the scenario's other), the delay
        (``delay_steps · dt``), the acceleration noise, the GNSS noise levels.
    offset : tuple of float or None
        The initial position offset (x, y, z) [m], or None when none is dispersed.
    """
    cfg = {k: (dict(v) if isinstance(v, Mapping) else v) for k, v in config.items()}
    plant = dict(cfg.get("plant_params", {}))
    for name in ("mass", "drag_lin", "drag_quad", "tau_act"):
        if name in values:
            plant[name] = float(values[name])
    if "inertia_scale" in values:
        for j in ("Jxx", "Jyy", "Jzz"):
            plant[j] = float(plant.get(j, plant_defaults[j])) * float(values["inertia_scale"])
    if plant:
        cfg["plant_params"] = plant
    if "wind_speed" in values or "wind_direction" in values:
        w = np.asarray(cfg.get("wind") or (0.0, 0.0, 0.0), dtype=float)
        speed = float(values.get("wind_speed", math.hypot(w[0], w[1])))
        direction = math.radians(values["wind_direction"]) if "wind_direction" in values else (
            math.atan2(w[1], w[0])
        )  # fmt: skip
        cfg["wind"] = (speed * math.cos(direction), speed * math.sin(direction), float(w[2]))
    if "delay_steps" in values:
        cfg["delay"] = int(values["delay_steps"]) * float(cfg.get("dt", 0.01))
    if "noise_acc" in values:
        cfg["noise_acc"] = float(values["noise_acc"])
    sensor = dict(cfg.get("sensor", {}))
    for name in ("pos_std", "vel_std"):
        if name in values:
            sensor[name] = float(values[name])
    if sensor:
        cfg["sensor"] = sensor
    offset = None
    if any(k in values for k in ("offset_x", "offset_y", "offset_z")):
        offset = tuple(float(values.get(f"offset_{a}", 0.0)) for a in "xyz")
    return cfg, offset  # type: ignore[return-value]
