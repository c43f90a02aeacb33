"""``fsigc fmu``: build the plant FMUs, describe an FMU, regenerate the reference result.

Exit status: 0; 2 for bad input (an FMU that is missing, a directory without a model
description, not a zip or corrupt; an --out that is an existing file); 1 when a build fails.
"""

from __future__ import annotations

import argparse
import sys

__all__ = ["register"]


def _versions(choice: str) -> tuple[int, ...]:
    return (2, 3) if choice == "all" else (int(choice),)


def _build(args: argparse.Namespace) -> int:
    from fsigc.cli._common import check_out_dir
    from fsigc.fmu.build import FMUBuildError, build_fmu

    try:
        if args.out is not None:
            check_out_dir(args.out)
    except ValueError as exc:
        print(f"fsigc fmu build: {exc}", file=sys.stderr)
        return 2
    try:
        for version in _versions(args.fmi):
            result = build_fmu(version, out_dir=args.out, force=args.force)
            state = "reused" if result.reused else "built"
            print(f"{result.path} (FMI {version}, {state})")
    except (FMUBuildError, FileNotFoundError, ValueError) as exc:
        print(f"fsigc fmu build: {exc}", file=sys.stderr)
        return 1
    return 0


def _info(args: argparse.Namespace) -> int:
    from fsigc.fmu.info import describe

    try:
        print(describe(args.path), end="")
    except (OSError, ValueError) as exc:  # missing, a directory, not a zip, corrupt
        print(f"fsigc fmu info: {exc}", file=sys.stderr)
        return 2
    return 0


def _reference(args: argparse.Namespace) -> int:
    from pathlib import Path

    from fsigc.fmu.reference import write_reference

    try:
        if args.out is not None and Path(args.out).is_dir():
            raise ValueError(f"--out {args.out} is a directory, not a CSV file")
        if args.fmu is not None:
            from fsigc.fmu.info import describe

            try:  # a named error for a missing, non-zip or corrupt FMU
                describe(args.fmu)
            except (OSError, ValueError) as exc:
                raise ValueError(f"--fmu: {str(exc).removeprefix('path: ')}") from None
        path = write_reference(out=args.out, fmu=args.fmu)
    except (OSError, ValueError) as exc:
        print(f"fsigc fmu reference: {exc}", file=sys.stderr)
        return 2
    print(path)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``fmu`` command group (``build``, ``info``, ``reference``) to ``subparsers``."""
    fmu = subparsers.add_parser("fmu", help="build and inspect the quadrotor plant FMU")
    sub = fmu.add_subparsers(dest="fmu_command", metavar="SUBCOMMAND")
    fmu.set_defaults(func=lambda _args: (fmu.print_help(), 2)[1])

    build = sub.add_parser(
        "build", help="compile the plant FMU(s) from fmus/ (reused if unchanged)"
    )
    build.add_argument("--fmi", choices=("2", "3", "all"), default="all", help="FMI version")
    build.add_argument("--out", metavar="DIR", default=None, help="output directory")
    build.add_argument("--force", action="store_true", help="rebuild even if nothing changed")
    build.set_defaults(func=_build)

    info = sub.add_parser("info", help="list the variables of an FMU")
    info.add_argument("path", metavar="PATH", help="an .fmu file or an extracted FMU directory")
    info.set_defaults(func=_info)

    ref = sub.add_parser(
        "reference", help="regenerate fmus/quadrotor/Quadrotor_ref.csv (standard manoeuvre)"
    )
    ref.add_argument("--out", metavar="CSV", default=None, help="CSV to write instead")
    ref.add_argument("--fmu", metavar="PATH", default=None, help="FMU to run (default: FMI 2)")
    ref.set_defaults(func=_reference)
