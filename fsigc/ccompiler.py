"""The machine's C compiler, shared by the FMU build and the compiled controller kernels."""

from __future__ import annotations

import functools
import os
import shutil
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["CompilerError", "compiler_identity", "file_lock", "find_compiler", "run_compiler"]


class CompilerError(RuntimeError):
    """No C compiler, or the compiler could not be run."""


def find_compiler() -> str:
    """Return the C compiler: ``$CC``, else ``cc``, else ``gcc`` on the ``PATH``.

    Returns
    -------
    str

    Raises
    ------
    CompilerError
        If none is found.
    """
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise CompilerError("no C compiler found: install cc/gcc or set the CC variable")
    return cc


@functools.lru_cache(maxsize=8)
def compiler_identity(cc: str) -> str:
    """Return ``cc`` and its ``--version`` output (part of every build fingerprint).

    Raises
    ------
    CompilerError
        If the compiler cannot be run.
    """
    try:
        done = subprocess.run([cc, "--version"], capture_output=True, text=True, check=False)
    except OSError as exc:
        raise CompilerError(f"cannot run the C compiler {cc!r}: {exc}") from exc
    return f"{cc}\n{done.stdout}"


@contextmanager
def file_lock(lock_path: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``lock_path`` (POSIX), so parallel builds do not interleave."""
    lock_path.parent.mkdir(parents=True, exist_ok=True)
    with open(lock_path, "a+b") as handle:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - Windows (unsupported for building anyway)
            yield
            return
        fcntl.flock(handle.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle.fileno(), fcntl.LOCK_UN)


def run_compiler(cmd: list[str], what: str) -> None:
    """Run a compiler command line; on failure raise with the command and its output.

    Parameters
    ----------
    cmd : list of str
        The command, the compiler first.
    what : str
        What is compiled, for the message (e.g. ``"the FMI 2 FMU"``).

    Raises
    ------
    CompilerError
        If the compiler cannot be run or exits non-zero.
    """
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    except OSError as exc:
        raise CompilerError(f"cannot run the C compiler {cmd[0]!r}: {exc}") from exc
    if done.returncode != 0:
        raise CompilerError(
            f"compiling {what} failed (exit code {done.returncode}).\n"
            f"command: {' '.join(cmd)}\ncompiler output:\n{done.stdout}{done.stderr}"
        )
