"""The ``fsigc`` command line: one sub-module per command group, each exposing ``register``."""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys
from collections.abc import Sequence

# The closed loop multiplies small matrices at 100-500 Hz: BLAS worker threads only spin and
# steal the core a second run (``--jobs 2``) needs. Set before numpy is first imported; an
# explicit setting in the environment wins.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")


def _command_modules() -> list[str]:
    """Names of the sub-modules of fsigc.cli, each adding one command group.

    Each has ``register(subparsers)`` and sets ``func`` (parsed args -> exit code) on the
    parsers it adds; modules whose name starts with ``_`` are helpers, not commands.
    """
    return sorted(m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_"))


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser with every command group registered."""
    parser = argparse.ArgumentParser(
        prog="fsigc",
        description="UAV path following by IGC in the Frenet–Serret frame.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in _command_modules():
        importlib.import_module(f"fsigc.cli.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``fsigc`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not hasattr(args, "func"):
        parser.print_help()
        return 2
    return int(args.func(args))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
