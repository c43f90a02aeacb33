"""The machine's C compiler, shared by the FMU build and the compiled controller kernels."""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

__all__ = [
    "CompilerError",
    "build_library",
    "build_shipped",
    "compiler_identity",
    "default_kernel_dir",
    "file_lock",
    "find_compiler",
    "load_library",
    "run_compiler",
]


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


#: An earlier version's build is removed after this long [s] (processes may still load it).
STALE_AFTER_S = 3600.0


@functools.lru_cache(maxsize=8)
def build_identity(cc: str) -> str:
    """The compiler as a build fingerprint sees it: its real file, its version and its target
    (so ``cc`` and ``gcc`` naming one compiler share builds, and a cache shared by two
    architectures does not).

    Raises
    ------
    CompilerError
        If the compiler cannot be run.
    """
    real = os.path.realpath(shutil.which(cc) or cc)
    # `--version` without the name it was called by (gcc prints it first)
    version = compiler_identity(cc).split("\n", 1)[-1].partition(" ")[2]
    try:
        target = subprocess.run(
            [cc, "-dumpmachine"], capture_output=True, text=True, check=False
        ).stdout.strip()
    except OSError as exc:
        raise CompilerError(f"cannot run the C compiler {cc!r}: {exc}") from exc
    return "\n".join((real, version, target, platform.machine()))


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _intact(target: Path, stamp: Path) -> bool:
    """Whether ``target`` is a finished build: its stamp holds its own digest."""
    try:
        return stamp.read_text(encoding="utf-8").strip() == _sha256(target)
    except OSError:
        return False


def build_library(
    name: str, source: str, cflags: tuple[str, ...], out_dir: Path, what: str
) -> Path:
    """Compile one C source into a shared library, or reuse an identical earlier build.

    The library is ``out_dir/<name>-<fingerprint>.so``, the fingerprint covering the source,
    the flags and :func:`build_identity`. A ``.sha256`` stamp written after the library is
    on disk marks it finished: a truncated or foreign file is rebuilt, never returned.
    Parallel builds are serialised by a lock file; an earlier version's build is removed
    once older than :data:`STALE_AFTER_S`.

    Parameters
    ----------
    name : str
        Library name (a C identifier).
    source : str
        The C source.
    cflags : tuple of str
        Compiler flags (``-shared`` and ``-fPIC`` included).
    out_dir : pathlib.Path
        Cache directory (created if missing).
    what : str
        What is compiled, for error messages.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    CompilerError
        No C compiler, it cannot be run, or compilation failed (with its output).
    """
    cc = find_compiler()
    digest = hashlib.sha256(
        "\0".join((source, " ".join(cflags), build_identity(cc))).encode()
    ).hexdigest()[:20]
    target = out_dir / f"{name}-{digest}.so"
    stamp = target.with_name(target.name + ".sha256")
    if _intact(target, stamp):
        return target
    try:
        return _build(name, source, cflags, out_dir, what, cc, target, stamp)
    except OSError as exc:
        # an unwritable or missing cache directory is a failed build like any other: callers
        # that can fall back (``"auto"``) do
        raise CompilerError(f"cannot build {what} in {out_dir}: {exc}") from exc


def _build(
    name: str,
    source: str,
    cflags: tuple[str, ...],
    out_dir: Path,
    what: str,
    cc: str,
    target: Path,
    stamp: Path,
) -> Path:
    """The locked build of :func:`build_library` (``target`` known not intact)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    with file_lock(out_dir / f".{name}.lock"):
        if _intact(target, stamp):  # built by another process while we waited
            return target
        # a truncated or foreign file (power loss, a copy gone wrong) is rebuilt, never loaded
        target.unlink(missing_ok=True)
        with tempfile.TemporaryDirectory(prefix=f".build-{name}-", dir=out_dir) as tmp:
            c_file = Path(tmp) / f"{name}.c"
            c_file.write_text(source, encoding="utf-8")
            partial = Path(tmp) / target.name
            run_compiler([cc, *cflags, str(c_file), "-o", str(partial), "-lm"], what)
            with open(partial, "rb") as handle:
                os.fsync(handle.fileno())  # on disk before it is named
            os.replace(partial, target)
            stamp.write_text(_sha256(target) + "\n", encoding="utf-8")
        now = time.time()
        for stale in out_dir.glob(f"{name}-*.so"):
            if stale != target and now - stale.stat().st_mtime > STALE_AFTER_S:
                stale.unlink(missing_ok=True)
                stale.with_name(stale.name + ".sha256").unlink(missing_ok=True)
    return target


def default_kernel_dir() -> Path:
    """Return where compiled kernels and C steps are cached.

    Returns
    -------
    pathlib.Path
        ``build/kernels`` under the repository root in a checkout (beside ``build/fmus``),
        else ``$XDG_CACHE_HOME/fsigc/kernels`` (``~/.cache/fsigc/kernels``).
    """
    root = Path(__file__).resolve().parents[1]
    if (root / "fmus" / "quadrotor" / "config.h").is_file():
        return root / "build" / "kernels"
    cache = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(cache) / "fsigc" / "kernels"


def build_shipped(
    source: Path,
    name: str,
    cflags: tuple[str, ...],
    out_dir: str | os.PathLike[str] | None,
    what: str,
) -> Path:
    """:func:`build_library` of a C file shipped with the package.

    Parameters
    ----------
    source : pathlib.Path
        The C file.
    name, cflags, what
        As for :func:`build_library`.
    out_dir : path-like or None
        Cache directory; :func:`default_kernel_dir` if ``None``.

    Returns
    -------
    pathlib.Path
        The shared library.

    Raises
    ------
    CompilerError
        The source is missing, or as :func:`build_library`.
    """
    out = default_kernel_dir() if out_dir is None else Path(out_dir)
    try:
        text = source.read_text(encoding="utf-8")
    except OSError as exc:
        raise CompilerError(f"the C source of {what} is missing: {exc}") from exc
    return build_library(name, text, cflags, out, what)


_LOADED: dict[str, ctypes.CDLL] = {}


def load_library(
    path: Path, signatures: Mapping[str, tuple[Sequence[Any], Any]], what: str
) -> ctypes.CDLL:
    """Load a built library (once per process) and declare its entry points' C signatures.

    Parameters
    ----------
    path : pathlib.Path
        The shared library (from :func:`build_library` or :func:`build_shipped`).
    signatures : mapping
        ``{name: (argtypes, restype)}`` of the functions the caller uses.
    what : str
        What it is, for the error message.

    Returns
    -------
    ctypes.CDLL

    Raises
    ------
    CompilerError
        If the library cannot be loaded or lacks one of the functions.
    """
    key = str(path)
    lib = _LOADED.get(key)
    if lib is None:
        try:
            lib = ctypes.CDLL(key)
            for name, (argtypes, restype) in signatures.items():
                fn = getattr(lib, name)  # the CDLL caches it: the declaration stays
                fn.argtypes, fn.restype = list(argtypes), restype
        except (OSError, AttributeError) as exc:
            raise CompilerError(f"cannot load {what} {path}: {exc}") from exc
        _LOADED[key] = lib
    return lib
