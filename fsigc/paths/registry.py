"""Named references: :func:`get_reference` and :func:`list_references`."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from fsigc.paths.analytic import BackAndForth, Climb, Figure8, Helix, Line, Sinusoid
from fsigc.paths.base import MAX_PARAMETER, PathError, Reference, check_float

__all__ = ["get_reference", "list_references"]

ParamSpec = dict[str, tuple[float, str, str]]


def _sinusoid(A: float, omega: float, v_f: float, altitude: float) -> Reference:
    if v_f < 0.0:
        raise PathError(f"sinusoid: v_f must be >= 0, got {v_f}")
    if v_f == 0.0:
        return BackAndForth(A, omega, altitude)
    return Sinusoid(A, omega, v_f, altitude)


_REGISTRY: dict[str, tuple[Callable[..., Reference], str, ParamSpec]] = {
    "sinusoid": (
        _sinusoid,
        "the paper's x = A sin(omega t) at fixed altitude, advancing y = v_f t "
        "(v_f = 0: back and forth on a line)",
        {
            "A": (50.0, "m", "amplitude of x"),
            "omega": (0.5, "rad/s", "angular frequency"),
            "v_f": (
                5.0,
                "m/s",
                "forward speed along y (our interpretation; 0, or >= 0.02 A omega)",
            ),
            "altitude": (10.0, "m", "fixed altitude z"),
        },
    ),
    "figure8": (
        Figure8,
        "lemniscate of Gerono x = a sin(phi), y = a/2 sin(2 phi), phi = 2 pi t / period",
        {
            "size": (30.0, "m", "half-width a (x in [-a, a], y in [-a/2, a/2])"),
            "period": (30.0, "s", "time for one lap"),
            "altitude": (10.0, "m", "fixed altitude z"),
        },
    ),
    "climb": (
        Climb,
        "level flight with a C3 (septic) altitude step of `height` over `t_transition`",
        {
            "speed": (5.0, "m/s", "horizontal speed"),
            "height": (10.0, "m", "altitude change (negative: descent)"),
            "altitude": (10.0, "m", "initial altitude"),
            "t_start": (5.0, "s", "time at which the altitude change starts"),
            "t_transition": (5.0, "s", "duration of the altitude change"),
            "heading": (0.0, "deg", "direction of flight, counter-clockwise from east (x)"),
        },
    ),
    "helix": (
        Helix,
        "helix (r cos wt, r sin wt, altitude + c w t) about the z axis, pitch 2 pi c",
        {
            "radius": (10.0, "m", "radius r"),
            "c": (1.0, "m/rad", "pitch / (2 pi); negative descends"),
            "omega": (0.5, "rad/s", "angular rate w"),
            "altitude": (10.0, "m", "altitude at t = 0"),
        },
    ),
    "line": (
        Line,
        "straight flight at constant speed from (x0, y0, altitude)",
        {
            "speed": (5.0, "m/s", "speed along the line"),
            "heading": (0.0, "deg", "azimuth, counter-clockwise from east (x)"),
            "climb": (0.0, "deg", "flight-path angle above the horizontal"),
            "x0": (0.0, "m", "start x"),
            "y0": (0.0, "m", "start y"),
            "altitude": (10.0, "m", "start altitude z"),
        },
    ),
}


def list_references() -> list[tuple[str, str, ParamSpec]]:
    """Return the available references.

    Returns
    -------
    list of tuple
        ``(name, description, {param: (default, unit, description)})`` for each reference.
    """
    return [(name, desc, dict(spec)) for name, (_b, desc, spec) in _REGISTRY.items()]


def get_reference(name: str, **params: Any) -> Reference:
    """Build a named reference.

    Parameters
    ----------
    name : str
        One of the names of :func:`list_references`.
    **params
        Parameters overriding the defaults (numbers, or strings holding numbers).

    Returns
    -------
    Reference

    Raises
    ------
    PathError
        Unknown name or parameter, or a parameter that is not a finite number in its range
        (every parameter at most ``MAX_PARAMETER`` = 1e6 in magnitude).
    """
    if name not in _REGISTRY:
        raise PathError(f"unknown reference {name!r}; valid names: {', '.join(_REGISTRY)}")
    builder, _desc, spec = _REGISTRY[name]
    unknown = sorted(set(params) - set(spec))
    if unknown:
        raise PathError(
            f"{name}: unknown parameter {unknown[0]!r}; valid parameters: {', '.join(spec)}"
        )
    values = {k: default for k, (default, _u, _d) in spec.items()}
    for k, v in params.items():
        values[k] = check_float(f"{name}: {k}", v)
        if abs(values[k]) > MAX_PARAMETER:
            raise PathError(
                f"{name}: {k} must be at most {MAX_PARAMETER:g} in magnitude "
                f"({spec[k][1]}), got {v!r}"
            )
    return builder(**values)
