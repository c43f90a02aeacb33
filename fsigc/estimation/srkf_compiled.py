"""The square-root filter's all-groups step as a small compiled C function.

:func:`fsigc.estimation.srkf._full_step_function` runs the filter's usual step (every
measurement group present) with about twenty numpy and LAPACK calls. ``srkf_step.c`` (shipped
with the package) does the same arithmetic in loops, a few kB of machine code, and calls
LAPACK's ``dgeqrf`` for both triangularisations through the function pointer scipy exports
(:mod:`scipy.linalg.cython_lapack`), the routine the numpy step calls too. The machine's C
compiler builds it once into a shared library, cached like the controller kernels
(:func:`fsigc.ccompiler.default_kernel_dir`) under a fingerprint of the source, the flags and
the compiler, with a ``.sha256`` stamp so a truncated file is rebuilt, never loaded.

The C function reads the filter's arrays through pointers bound once and writes them only
when the whole step succeeded: a step the innovation test flags leaves the filter untouched
(as the numpy step), and anything unusual (a singular or non-finite factor, a LAPACK error)
is left to the numpy step, which raises its named errors. Groups adapted unequally often (the
usual case after one flagged sample) are handled in C with per-group scales, as the numpy
step does; falling back for them would leave the C code unused after the first outlier.
"""

from __future__ import annotations

import ctypes
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from fsigc.ccompiler import CompilerError, build_shipped, load_library
from fsigc.lapack import LapackPointerError, lapack_pointer

__all__ = ["STEP_CFLAGS", "CompiledStepError", "build_step_library", "compiled_full_step"]

#: Loops over matrices of about ten rows: -O2 is plenty, no -march (the cache may be shared).
STEP_CFLAGS: tuple[str, ...] = ("-O2", "-fPIC", "-shared")

_SOURCE = Path(__file__).with_name("srkf_step.c")
_NAME = "fsigc_srkf_step"
_VOIDP = ctypes.c_void_p


class CompiledStepError(RuntimeError):
    """The compiled step could not be built or loaded, or does not apply to the filter."""


def build_step_library(out_dir: str | os.PathLike[str] | None = None) -> Path:
    """Compile ``srkf_step.c``, or reuse an identical earlier build.

    Parameters
    ----------
    out_dir : path-like, optional
        Cache directory; :func:`fsigc.ccompiler.default_kernel_dir` if omitted.

    Returns
    -------
    pathlib.Path
        The shared library ``fsigc_srkf_step-<fingerprint>.so``.

    Raises
    ------
    CompiledStepError
        The C source is missing, there is no C compiler, it cannot be run, or compilation
        failed.
    """
    try:
        return build_shipped(_SOURCE, _NAME, STEP_CFLAGS, out_dir, "the compiled filter step")
    except CompilerError as exc:
        raise CompiledStepError(str(exc)) from exc


def _load(out_dir: str | os.PathLike[str] | None) -> ctypes.CDLL:
    signatures = {
        "fsigc_srkf_step": ([_VOIDP, _VOIDP], ctypes.c_int),
        "fsigc_srkf_work_size": ([_VOIDP], ctypes.c_long),
    }
    try:
        return load_library(build_step_library(out_dir), signatures, "the compiled filter step")
    except CompilerError as exc:
        raise CompiledStepError(str(exc)) from exc


def _dgeqrf_pointer() -> int:
    """Address of the LAPACK ``dgeqrf`` scipy links (Fortran convention: all by pointer)."""
    try:
        return lapack_pointer("dgeqrf", "void (int *, int *, ")
    except LapackPointerError as exc:
        raise CompiledStepError(str(exc)) from exc


def compiled_full_step(
    kf: Any,
    fallback: Callable[[np.ndarray, np.ndarray | None], list[float] | None],
    out_dir: str | os.PathLike[str] | None = None,
) -> Callable[[np.ndarray, np.ndarray | None], list[float] | None]:
    """The compiled all-groups step of ``kf`` with the numpy step's contract.

    Parameters
    ----------
    kf : SquareRootKalmanFilter
        A filter whose numpy all-groups step exists (groups are consecutive ranges of ``z``
        and ``H`` picks a range of states).
    fallback : callable
        The numpy all-groups step (:func:`fsigc.estimation.srkf._full_step_function`), run
        instead on the steps the C code leaves to it.
    out_dir : path-like, optional
        Library cache directory (see :func:`build_step_library`).

    Returns
    -------
    callable
        ``step(z, u)``: the per-group ``d²``, or ``None`` (filter untouched) when the
        innovation test flags a group.

    Raises
    ------
    CompiledStepError
        If the library cannot be built or loaded.
    """
    from fsigc.estimation.srkf import _picked_states

    rows = _picked_states(kf._H)
    if not isinstance(rows, slice):
        raise CompiledStepError("the compiled step needs H to pick a range of states")
    lib = _load(out_dir)
    groups = kf._groups
    m, n, nq = kf._m, kf._n, kf._sq.shape[1]
    p = 0 if kf._B is None else kf._B.shape[1]
    if not all(isinstance(g.sel, slice) for g in groups):
        raise CompiledStepError("the compiled step needs groups that are ranges of z")
    bounds = [0] + [g.sel.stop for g in groups]
    if [g.sel.start for g in groups] != bounds[:-1] or bounds[-1] != m:
        raise CompiledStepError("the compiled step needs groups that are consecutive ranges of z")
    adaptive, robust, b = bool(kf._adaptive), kf._robust is not None, kf._b
    dims = np.array(
        [n, p, nq, m, len(groups), rows.start, int(adaptive), int(robust), *bounds],
        dtype=ctypes.c_long,
    )
    ab = np.ascontiguousarray(kf._A if kf._B is None else np.hstack((kf._A, kf._B)))
    sq = np.ascontiguousarray(kf._sq)
    floor = np.zeros((m, m))
    for g in groups:
        floor[g.sel, g.sel] = g.sr_floor
    thresholds = np.array([float(g.threshold[g.m]) for g in groups])
    forget = np.zeros(1 + len(groups))
    forget[0] = b
    nis = np.zeros(len(groups))
    z_in = np.zeros(m)
    work = np.zeros(int(lib.fsigc_srkf_work_size(dims.ctypes.data)))
    xu, u_in, S, sr_all = kf._xu, kf._u, kf._S, kf._sr_all
    arrays = (xu, S, sr_all, z_in, ab, sq, floor, thresholds, forget, nis, work)
    for a in arrays:  # the C code indexes them as dense row-major float64
        if not (a.dtype == np.float64 and a.flags.c_contiguous):
            raise CompiledStepError("the filter's arrays are not contiguous float64")
    table = (_VOIDP * 12)(*[a.ctypes.data for a in arrays], _dgeqrf_pointer())
    entry = lib.fsigc_srkf_step
    args = (dims.ctypes.data, ctypes.addressof(table))
    ranked = list(enumerate(groups, start=1))
    keep = (lib, arrays, dims, table)  # the C code holds these addresses

    def step(z: np.ndarray, u: np.ndarray | None) -> list[float] | None:
        if adaptive:
            for j, g in ranked:
                forget[j] = g.bpow
        if u is not None:
            u_in[:] = u
        z_in[:] = z
        status = entry(*args)
        if status == 1:
            return None
        if status:
            return fallback(z, u)  # the numpy step raises naming what failed
        for g in groups:
            g.consecutive = 0
        if adaptive:
            for g in groups:
                g.bpow *= b
                g.n_adapted += 1
        return nis.tolist()

    step._keep = keep  # type: ignore[attr-defined]
    return step
