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
import os
from pathlib import Path

import casadi
import numpy as np

from fsigc.ccompiler import CompilerError, build_library, default_kernel_dir

__all__ = ["KERNEL_CFLAGS", "CompiledFunction", "KernelError", "build_kernel", "default_kernel_dir"]

#: -O1: the generated straight-line code (tens of thousands of operations) compiled in about
#: a quarter less time than with -O2 here (8.3 against 11.5 s for 28 000 operations) and ran
#: no slower.
KERNEL_CFLAGS: tuple[str, ...] = ("-O1", "-fPIC", "-shared")

_CODEGEN_OPTIONS = {"with_header": False, "casadi_real": "double", "casadi_int": "long long int"}
_VOIDP = ctypes.c_void_p
_BUILT: dict[tuple[int, str], tuple[casadi.Function, Path]] = {}


class KernelError(RuntimeError):
    """A kernel could not be generated, compiled or loaded, or a call reported failure."""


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
        path = build_library(
            fn.name(), _source(fn), KERNEL_CFLAGS, out, f"the kernel {fn.name()!r}"
        )
    except CompilerError as exc:
        raise KernelError(str(exc)) from exc
    _BUILT[key] = (fn, path)  # holds fn, so its id is not reused while the entry lives
    return path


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
