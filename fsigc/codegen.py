"""CasADi functions compiled to C and called through ctypes on fixed buffers.

CasADi generates the C code of a :class:`casadi.Function` (its code generator, made for
this); the machine's C compiler builds it into a shared library, cached under
:func:`default_kernel_dir` by a fingerprint of the generated source, the flags and the
compiler, like the plant FMU. :class:`CompiledFunction` loads it and owns one flat float64
buffer per input and output (column-major, as CasADi stores a matrix), so a call is one
ctypes call with no conversion: write the inputs in place, call, read the outputs.

Calling a :class:`casadi.Function` from Python costs tens of microseconds of argument
conversion; the compiled one costs about a microsecond plus its arithmetic.
"""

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
from pathlib import Path

import casadi
import numpy as np

from fsigc.ccompiler import (
    CompilerError,
    compiler_identity,
    file_lock,
    find_compiler,
    run_compiler,
)

__all__ = ["KERNEL_CFLAGS", "CompiledFunction", "KernelError", "build_kernel", "default_kernel_dir"]

#: -O1: the generated straight-line code (tens of thousands of operations) compiled in about
#: a quarter less time than with -O2 here (8.3 against 11.5 s for 28 000 operations) and ran
#: no slower.
KERNEL_CFLAGS: tuple[str, ...] = ("-O1", "-fPIC", "-shared")

_CODEGEN_OPTIONS = {"with_header": False, "casadi_real": "double", "casadi_int": "long long int"}
_VOIDP = ctypes.c_void_p
_BUILT: dict[tuple[int, str], tuple[casadi.Function, Path]] = {}
_STALE_AFTER_S = 3600.0


class KernelError(RuntimeError):
    """A kernel could not be generated, compiled or loaded, or a call reported failure."""


def default_kernel_dir() -> Path:
    """Return where compiled kernels are cached.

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


def _source(fn: casadi.Function) -> str:
    gen = casadi.CodeGenerator(f"{fn.name()}.c", _CODEGEN_OPTIONS)
    gen.add(fn)
    return gen.dump()


def build_kernel(fn: casadi.Function, out_dir: str | os.PathLike[str] | None = None) -> Path:
    """Generate ``fn``'s C code and compile it, or reuse an identical earlier build.

    Parameters
    ----------
    fn : casadi.Function
        The function; its name is the C symbol.
    out_dir : path-like, optional
        Cache directory; :func:`default_kernel_dir` if omitted.

    Returns
    -------
    pathlib.Path
        The shared library ``<name>-<fingerprint>.so``.

    Raises
    ------
    KernelError
        No C compiler, or compilation failed (the message carries the compiler's output).
    """
    out = Path(out_dir) if out_dir is not None else default_kernel_dir()
    key = (id(fn), str(out))
    known = _BUILT.get(key)
    if known is not None and known[0] is fn and known[1].is_file():
        return known[1]  # this very function, built earlier in this process
    try:
        cc = find_compiler()
        identity = _identity(cc)
    except CompilerError as exc:
        raise KernelError(str(exc)) from exc
    path = _build(fn, out, cc, identity)
    _BUILT[key] = (fn, path)  # holds fn, so its id is not reused while the entry lives
    return path


@functools.lru_cache(maxsize=8)
def _identity(cc: str) -> str:
    """The compiler as the fingerprint sees it: its real file, its version and its target
    (so ``cc`` and ``gcc`` naming one compiler share builds, and a cache shared by two
    architectures does not)."""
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


def _build(fn: casadi.Function, out: Path, cc: str, identity: str) -> Path:
    source = _source(fn)
    digest = hashlib.sha256(
        "\0".join((source, " ".join(KERNEL_CFLAGS), identity)).encode()
    ).hexdigest()[:20]
    target = out / f"{fn.name()}-{digest}.so"
    stamp = target.with_name(target.name + ".sha256")
    if _intact(target, stamp):
        return target
    with file_lock(out / f".{fn.name()}.lock"):
        if _intact(target, stamp):  # built by another process while we waited
            return target
        # a truncated or foreign file (power loss, a copy gone wrong) is rebuilt, never loaded
        target.unlink(missing_ok=True)
        with tempfile.TemporaryDirectory(prefix=f".build-{fn.name()}-", dir=out) as tmp:
            c_file = Path(tmp) / f"{fn.name()}.c"
            c_file.write_text(source, encoding="utf-8")
            partial = Path(tmp) / target.name
            cmd = [cc, *KERNEL_CFLAGS, str(c_file), "-o", str(partial), "-lm"]
            try:
                run_compiler(cmd, f"the kernel {fn.name()!r}")
            except CompilerError as exc:
                raise KernelError(str(exc)) from exc
            with open(partial, "rb") as handle:
                os.fsync(handle.fileno())  # on disk before it is named
            os.replace(partial, target)
            stamp.write_text(_sha256(target) + "\n", encoding="utf-8")
        now = time.time()
        for stale in out.glob(f"{fn.name()}-*.so"):
            # an earlier version's build, left an hour for processes that may still load it
            if stale != target and now - stale.stat().st_mtime > _STALE_AFTER_S:
                stale.unlink(missing_ok=True)
                stale.with_name(stale.name + ".sha256").unlink(missing_ok=True)
    return target


class CompiledFunction:
    """A :class:`casadi.Function` with dense inputs and outputs, compiled and loaded.

    Parameters
    ----------
    fn : casadi.Function
        The function (every input and output dense).
    out_dir : path-like, optional
        Kernel cache directory (see :func:`build_kernel`).

    Attributes
    ----------
    inputs, outputs : tuple of numpy.ndarray
        One flat float64 buffer per input / output, of its number of entries, in CasADi's
        column-major order. Write the inputs in place (``buf[:] = ...``) before a call;
        the outputs are overwritten by each call. The C code holds their addresses: never
        resize them.
    path : pathlib.Path
        The shared library.

    Raises
    ------
    KernelError
        A sparse input or output, or the build or the loading failed.
    """

    def __init__(self, fn: casadi.Function, out_dir: str | os.PathLike[str] | None = None) -> None:
        for kind, count, sparsity in (
            ("input", fn.n_in(), fn.sparsity_in),
            ("output", fn.n_out(), fn.sparsity_out),
        ):
            for i in range(count):
                if not sparsity(i).is_dense():
                    raise KernelError(f"{fn.name()}: {kind} {i} is sparse; only dense ones")
        self.name = fn.name()
        self.path = build_kernel(fn, out_dir)
        try:
            lib = ctypes.CDLL(str(self.path))
            entry = getattr(lib, self.name)
            work = getattr(lib, f"{self.name}_work")
        except (OSError, AttributeError) as exc:
            raise KernelError(f"cannot load the kernel {self.path}: {exc}") from exc
        sizes = [ctypes.c_longlong() for _ in range(4)]
        work.argtypes = [ctypes.POINTER(ctypes.c_longlong)] * 4
        if work(*sizes) != 0:
            raise KernelError(f"{self.name}_work failed")
        n_arg, n_res, n_iw, n_w = (int(s.value) for s in sizes)
        self._lib = lib  # keeps the library loaded as long as the entry point is used
        # tuples: the C pointer tables hold the buffers' addresses, so they are never rebound
        self.inputs = tuple(np.zeros(fn.numel_in(i)) for i in range(fn.n_in()))
        self.outputs = tuple(np.zeros(fn.numel_out(i)) for i in range(fn.n_out()))
        # the pointer tables are as long as the function asks (its own scratch slots after
        # the inputs / outputs stay null until it sets them)
        self._arg = (_VOIDP * max(n_arg, 1))(*[a.ctypes.data for a in self.inputs])
        self._res = (_VOIDP * max(n_res, 1))(*[a.ctypes.data for a in self.outputs])
        self._iw = np.zeros(max(n_iw, 1), dtype=np.int64)
        self._w = np.zeros(max(n_w, 1))
        entry.argtypes = [_VOIDP, _VOIDP, _VOIDP, _VOIDP, ctypes.c_int]
        entry.restype = ctypes.c_int
        self._entry = entry
        self._args = (
            ctypes.addressof(self._arg),
            ctypes.addressof(self._res),
            self._iw.ctypes.data,
            self._w.ctypes.data,
            0,
        )

    def __call__(self) -> None:
        """Evaluate on the current input buffers into the output buffers.

        Raises
        ------
        KernelError
            If the generated code returns a non-zero status.
        """
        if self._entry(*self._args):
            raise KernelError(f"the kernel {self.name!r} returned a failure status")
