"""``fsigc paths``: list the reference paths; :func:`parse_path_spec` for other commands.

Exit status: 0, or 2 for a bad SPEC (unknown name or parameter, a value out of range, a
missing, unreadable or malformed waypoint file), named on one line.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fsigc.paths import PathError, Reference, get_reference, list_references, load_waypoints

__all__ = ["format_references", "parse_path_spec", "register"]

_FILE_SUFFIXES = (".csv", ".json")


def _parse_bool(name: str, text: str) -> bool:
    low = text.strip().lower()
    if low in ("1", "true", "yes", "on"):
        return True
    if low in ("0", "false", "no", "off"):
        return False
    raise PathError(f"{name} must be true or false, got {text!r}")


def parse_path_spec(spec: str, params: list[str] | None = None) -> Reference:
    """Build a reference from a command-line specification.

    Parameters
    ----------
    spec : str
        A reference name (see ``fsigc paths``) or a waypoint file ending in ``.csv``/``.json``.
    params : list of str, optional
        ``"key=value"`` overrides, e.g. ``["v_f=0", "A=30"]``; for a waypoint file the keys
        ``speed`` and ``closed`` are accepted.

    Returns
    -------
    Reference

    Raises
    ------
    PathError
        Unknown name, malformed ``key=value``, unknown key or bad value (named), bad file.
    """
    values: dict[str, str] = {}
    for item in params or []:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise PathError(f"path parameter {item!r} must look like key=value")
        if key in values:
            raise PathError(f"path parameter {key!r} given twice")
        values[key] = value.strip()
    if spec.lower().endswith(_FILE_SUFFIXES):
        unknown = sorted(set(values) - {"speed", "closed"})
        if unknown:
            raise PathError(
                f"{spec}: unknown parameter {unknown[0]!r} for a waypoint file "
                "(valid parameters: speed, closed)"
            )
        closed = _parse_bool("closed", values["closed"]) if "closed" in values else None
        return load_waypoints(Path(spec), speed=values.get("speed"), closed=closed)
    return get_reference(spec, **values)


def format_references() -> str:
    """Return the text table printed by ``fsigc paths``."""
    lines = []
    for name, desc, spec in list_references():
        lines.append(f"{name}: {desc}")
        for key, (default, unit, text) in spec.items():
            lines.append(f"    {key:<14} {default:>8g} {unit:<6} {text}")
    lines.append("waypoint files: PATH.csv (x,y,z per line) or PATH.json; parameters")
    lines.append(f"    {'speed':<14} {5.0:>8g} {'m/s':<6} constant speed along the spline")
    lines.append(f"    {'closed':<14} {'false':>8} {'':<6} close the path (periodic spline)")
    return "\n".join(lines) + "\n"


def _run(args: argparse.Namespace) -> int:
    if args.spec is None:
        print(format_references(), end="")
        return 0
    try:
        if args.n < 1:
            raise PathError(f"-n must be at least 1, got {args.n}")
        ref = parse_path_spec(args.spec, args.params)
    except ValueError as exc:  # PathError, or a value the path's arithmetic rejects
        print(f"fsigc paths: {exc}", file=sys.stderr)
        return 2
    duration = ref.duration if ref.duration is not None else 10.0
    print(f"{ref.name} {ref.params} duration={ref.duration}")
    print(f"{'t':>8} {'s':>9} {'x':>9} {'y':>9} {'z':>9} {'speed':>8} {'kappa':>9} {'tau':>9}")
    for k in range(args.n):
        t = duration * k / max(args.n - 1, 1)
        smp = ref.sample(t)
        x, y, z = smp.p
        print(
            f"{t:8.3f} {smp.s:9.3f} {x:9.3f} {y:9.3f} {z:9.3f} {smp.speed:8.3f} "
            f"{smp.kappa:9.5f} {smp.tau:9.5f}"
        )
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``paths`` command to ``subparsers``."""
    cmd = subparsers.add_parser(
        "paths",
        help="list the reference paths (parameters, defaults, units) or tabulate one",
        description="Without SPEC: list the references. With SPEC (a name or a .csv/.json "
        "waypoint file) and key=value parameters: tabulate it over its natural duration.",
    )
    cmd.add_argument("spec", nargs="?", metavar="SPEC", help="reference name or waypoint file")
    cmd.add_argument("params", nargs="*", metavar="KEY=VALUE", help="parameter overrides")
    cmd.add_argument("-n", type=int, default=11, help="rows to print for SPEC (default 11)")
    cmd.set_defaults(func=_run)
