"""The ``fsigc`` command line: one sub-module per command group, each exposing ``register``.

Start-up cost: ``main`` imports only the module of the command named on the command line (the
sub-module of the same name); the others are imported only for the top-level help or an
unknown command. Each command module keeps its heavy imports (python-control, cvxpy, torch,
casadi, matplotlib, fmpy) inside the functions that use them.

Exit status, every command: 0 success, 2 bad input (a one-line message naming the field, no
traceback), 1 a failure that is not the input's (e.g. a run that fails mid-flight, a loop not
certified), 130 interrupted (Ctrl-C; what was already written is kept and named).
"""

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

__all__ = ["build_parser", "main"]


def _command_modules() -> list[str]:
    """Names of the sub-modules of fsigc.cli, each adding the command group of its name.

    Each has ``register(subparsers)`` and sets ``func`` (parsed args -> exit code) on the
    parsers it adds; modules whose name starts with ``_`` are helpers, not commands.
    """
    return sorted(m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_"))


def _requested(argv: Sequence[str], names: Sequence[str]) -> str | None:
    """The command named by ``argv`` (its first non-option word), if it is one of ``names``.

    None (register every command) when the top-level help is asked for before any command.
    """
    for word in argv:
        if word in ("--", "-h", "--help"):
            return None
        if not word.startswith("-"):
            return word if word in names else None
    return None


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """Return the argument parser.

    Parameters
    ----------
    command : str, optional
        Register only this command group (what ``main`` does, so that only its module is
        imported); default every command group.
    """
    parser = argparse.ArgumentParser(
        prog="fsigc",
        description="UAV path following by IGC in the Frenet–Serret frame.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in [command] if command is not None else _command_modules():
        importlib.import_module(f"fsigc.cli.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``fsigc`` console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(_requested(argv, _command_modules()))
    args = parser.parse_args(argv)
    if not hasattr(args, "func"):
        parser.print_help()
        return 2
    try:
        code = int(args.func(args))
        sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's exit
        return code
    except KeyboardInterrupt:
        # a command that keeps partial results says so itself before re-raising
        print(f"fsigc {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader went away (``| head``): stop quietly, and keep Python's exit-time flush
        # of stdout from raising again
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
