"""The co-simulation master's inner loop (attitude sub-steps and FMU steps) as one C function.

Per control period :meth:`fsigc.simulation.master.Simulation.run` evaluates the attitude layer's
sub-step (:meth:`~fsigc.control.attitude.AttitudeController.substep`) and advances the plant
(:meth:`~fsigc.fmu.plant.PlantFMU.advance`) ``substeps`` times: about fifteen ctypes calls and a
few hundred Python float operations. ``inner_loop.c`` (shipped with the package) does the same
in one call: the sub-step's arithmetic in the same order (compiled with ``-ffp-contract=off``
and without ``-ffast-math``, so every operation rounds as Python's float does: the results are
the same bit for bit) and the FMU's own ``fmi2SetReal``/``fmi2DoStep``/``fmi2GetReal`` (or
``fmi3SetFloat64``/``fmi3DoStep``/``fmi3GetFloat64``) through the function pointers and buffers
the plant bound (:meth:`~fsigc.fmu.plant.PlantFMU.fast_path`). The machine's C compiler builds
it once into a shared library cached with the controller kernels
(:func:`fsigc.ccompiler.default_kernel_dir`) under a fingerprint of the source, the flags and the
compiler, with a ``.sha256`` stamp so a truncated file is rebuilt, never loaded.

Errors are those of the Python path: the C function stops at the sub-step that failed and
reports it, and Python raises what the Python path raises there — the plant's error for an FMI
status above warning (same function, same time, the plant's clock left where
:meth:`~fsigc.fmu.plant.PlantFMU.advance` leaves it) or for a non-finite output, and the
``ValueError`` of :meth:`~fsigc.control.attitude.AttitudeController.substep` (that sub-step is
evaluated again in Python, which raises it) for a non-finite command.

The compiled loop applies (:func:`inner_loop_blocker`) when the attitude layer's ``setpoint``
and ``substep`` are :class:`~fsigc.control.attitude.AttitudeController`'s own, there is no fault
hook (it sees every sub-step's inputs in Python) and the plant is a
:class:`~fsigc.fmu.plant.PlantFMU` whose ``advance`` is the class's own.
"""

from __future__ import annotations

import ctypes
import os
import struct
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from fsigc.ccompiler import CompilerError, build_shipped, load_library
from fsigc.control.attitude import AttitudeController
from fsigc.fmu.plant import PlantFMU as _PlantCore
from fsigc.fmu.variables import OUTPUTS

__all__ = [
    "BUILD_FAILED",
    "INNER_LOOPS",
    "LOOP_CFLAGS",
    "CompiledInnerLoop",
    "InnerLoopError",
    "build_inner_loop_library",
    "inner_loop_blocker",
]

INNER_LOOPS = ("auto", "compiled", "python")
"""The values of :class:`~fsigc.simulation.master.Simulation`'s ``inner_loop`` option."""

#: Python float semantics: no contraction into FMA (the default of GCC on targets that have
#: it), no -ffast-math; no -march (the cache may be shared between machines).
LOOP_CFLAGS: tuple[str, ...] = ("-O2", "-fPIC", "-shared", "-ffp-contract=off", "-fno-fast-math")

_SOURCE = Path(__file__).with_name("inner_loop.c")
_NAME = "fsigc_inner_loop"
_SP_LEN = 27  # the length of AttitudeController.setpoint's tuple
_D_LEN = 32  # d = [time, command of sub-step 0 (4), setpoint (27)], as in inner_loop.c
_PACK = struct.Struct(f"d32x{_SP_LEN}d").pack_into  # time, (the command), the setpoint
_UNPACK = struct.Struct("5d").unpack_from  # time, the command of sub-step 0
_IQ, _IW = OUTPUTS.index("qw"), OUTPUTS.index("wx")
_FAILED_CALL = {1: 0, 2: 2, 3: 1}  # return code -> index in FastPath.names (set, get, step)

BUILD_FAILED = "the C library cannot be built or loaded"
"""How :func:`inner_loop_blocker`'s reason starts when the library is what is missing."""


class InnerLoopError(ValueError):
    """The compiled inner loop was asked for but cannot run (the message says why)."""


class _Ctx(ctypes.Structure):
    """``fsigc_inner_ctx`` of ``inner_loop.c``."""

    _fields_ = [
        ("component", ctypes.c_void_p),
        ("set", ctypes.c_void_p),
        ("get", ctypes.c_void_p),
        ("step", ctypes.c_void_p),
        ("vr_in", ctypes.c_void_p),
        ("vr_out", ctypes.c_void_p),
        ("u", ctypes.c_void_p),
        ("y", ctypes.c_void_p),
        ("d", ctypes.c_void_p),
        ("out", ctypes.c_void_p),
        ("n_in", ctypes.c_long),
        ("n_out", ctypes.c_long),
        ("fmi_version", ctypes.c_long),
        ("nsub", ctypes.c_long),
        ("iq", ctypes.c_long),
        ("iw", ctypes.c_long),
        ("h", ctypes.c_double),
    ]


def build_inner_loop_library(out_dir: str | os.PathLike[str] | None = None) -> Path:
    """Compile ``inner_loop.c``, or reuse an identical earlier build.

    Parameters
    ----------
    out_dir : path-like, optional
        Cache directory; :func:`fsigc.ccompiler.default_kernel_dir` if omitted.

    Returns
    -------
    pathlib.Path
        The shared library ``fsigc_inner_loop-<fingerprint>.so``.

    Raises
    ------
    InnerLoopError
        The C source is missing, there is no C compiler, it cannot be run, or compilation
        failed.
    """
    try:
        return build_shipped(_SOURCE, _NAME, LOOP_CFLAGS, out_dir, "the compiled inner loop")
    except CompilerError as exc:
        raise InnerLoopError(str(exc)) from exc


def _load(out_dir: str | os.PathLike[str] | None = None) -> ctypes.CDLL:
    path = build_inner_loop_library(out_dir)
    signatures = {
        "fsigc_inner_loop": ([ctypes.c_void_p], ctypes.c_int),
        "fsigc_inner_ctx_size": ([], ctypes.c_long),
        "fsigc_inner_d_len": ([], ctypes.c_long),
    }
    try:
        lib = load_library(path, signatures, "the compiled inner loop")
    except CompilerError as exc:
        raise InnerLoopError(str(exc)) from exc
    layout = (lib.fsigc_inner_ctx_size(), lib.fsigc_inner_d_len())
    if layout != (ctypes.sizeof(_Ctx), _D_LEN):
        raise InnerLoopError(
            f"the compiled inner loop {path} has the layout {layout}, "
            f"Python expects {(ctypes.sizeof(_Ctx), _D_LEN)}"
        )
    return lib


def _own(obj: Any, name: str, cls: type) -> bool:
    """Whether ``obj.name`` is ``cls``'s own method (not overridden by a subclass or instance)."""
    return getattr(type(obj), name, None) is getattr(cls, name) and name not in getattr(
        obj, "__dict__", {}
    )


def inner_loop_blocker(
    attitude: Any,
    plant: Any,
    fault_hook: Any,
    out_dir: str | os.PathLike[str] | None = None,
) -> str | None:
    """Why the compiled inner loop cannot run a simulation, or None if it can.

    Parameters
    ----------
    attitude : object
        The run's attitude layer: its ``setpoint`` and ``substep`` must be
        :class:`~fsigc.control.attitude.AttitudeController`'s own (the C code is that sub-step).
    plant : object
        The plant: a :class:`fsigc.fmu.plant.PlantFMU` whose ``advance`` (and the output check it
        runs) is the class's own.
    fault_hook : callable or None
        Must be None (a hook sees, and may change, every sub-step's inputs in Python).
    out_dir : path-like, optional
        Library cache directory (see :func:`build_inner_loop_library`); the library is built
        here if needed.

    Returns
    -------
    str or None
        The condition that failed, as a sentence fragment.
    """
    if fault_hook is not None:
        return "a fault_hook is set (it sees every sub-step's FMU inputs in Python)"
    bad = [m for m in ("setpoint", "substep") if not _own(attitude, m, AttitudeController)]
    if bad:
        return (
            f"the attitude layer {type(attitude).__name__} does not use "
            f"AttitudeController's own {' and '.join(bad)}"
        )
    if not isinstance(plant, _PlantCore):
        return f"the plant {type(plant).__name__} is not a fsigc PlantFMU"
    bad = [m for m in ("advance", "_read", "_check_finite") if not _own(plant, m, _PlantCore)]
    if bad:
        return f"the plant {type(plant).__name__} overrides PlantFMU's {', '.join(bad)}"
    try:
        _load(out_dir)
    except InnerLoopError as exc:
        return f"{BUILD_FAILED}: {exc}"
    return None


class CompiledInnerLoop:
    """The sub-steps of one control period as one C call, for the running plant instance.

    Build one per run, after the plant's ``start`` (the function pointers and buffers are that
    instance's); :meth:`period` is then :meth:`AttitudeController.substep` and
    :meth:`PlantFMU.advance` ``nsub`` times, bit for bit, errors included.

    Parameters
    ----------
    plant : fsigc.fmu.plant.PlantFMU
        The running plant.
    attitude : AttitudeController
        The attitude layer (its ``substep`` raises the error of a non-finite command).
    nsub : int
        Sub-steps per control period.
    h : float
        Sub-step [s].
    out_dir : path-like, optional
        Library cache directory.

    Raises
    ------
    InnerLoopError
        If the library cannot be built or loaded.
    RuntimeError
        If the plant is not running.
    """

    def __init__(
        self,
        plant: _PlantCore,
        attitude: AttitudeController,
        nsub: int,
        h: float,
        out_dir: str | os.PathLike[str] | None = None,
    ) -> None:
        lib = _load(out_dir)
        fp = plant.fast_path()
        self._plant, self._attitude, self._fp, self._lib = plant, attitude, fp, lib
        self._d = (ctypes.c_double * _D_LEN)()
        self._out = (ctypes.c_long * 2)()
        addr = ctypes.addressof
        self._ctx = _Ctx(
            fp.component, fp.set_inputs, fp.get_outputs, fp.do_step,
            addr(fp.vr_in), addr(fp.vr_out), addr(fp.inputs), addr(fp.outputs),
            addr(self._d), addr(self._out),
            len(fp.vr_in), len(fp.vr_out), fp.fmi_version, int(nsub), _IQ, _IW, float(h),
        )  # fmt: skip
        self.period: Callable[[Sequence[float]], tuple[tuple[float, ...], list[float]]] = (
            self._make_period()
        )
        """``period(sp) -> (command of sub-step 0, outputs)``: one control period's sub-steps
        from the setpoint tuple ``sp`` of :meth:`AttitudeController.setpoint` (the inputs
        ``a_ext`` already in the plant's input buffer); the outputs at its end as a fresh list,
        as :meth:`PlantFMU.advance` returns them. Raises what the Python path raises."""

    def _make_period(self) -> Callable[[Sequence[float]], tuple[tuple[float, ...], list[float]]]:
        plant, d, y = self._plant, self._d, self._fp.outputs
        entry, arg = self._lib.fsigc_inner_loop, ctypes.addressof(self._ctx)
        # fail, a bound method, keeps self alive, and with it the context and the buffers whose
        # addresses the C call is given
        pack, unpack, fail = _PACK, _UNPACK, self._fail
        bound = plant._c_fns  # replaced when the instance stops or restarts

        def period(sp: Sequence[float]) -> tuple[tuple[float, ...], list[float]]:
            if plant._c_fns is not bound:  # the pointers would reach a freed instance
                raise RuntimeError(
                    "the plant instance this inner loop was built for is no longer running"
                )
            if len(sp) != _SP_LEN:
                raise ValueError(f"sp must be a setpoint tuple of {_SP_LEN} floats, got {sp!r}")
            pack(d, 0, plant._time, *sp)
            rc = entry(arg)
            if rc:
                fail(rc, sp)
            r = unpack(d)
            plant._time = r[0]
            return r[1:], y[:]

        return period

    def _fail(self, rc: int, sp: Sequence[float]) -> None:
        """Raise what the Python path raises at the sub-step the C loop stopped at."""
        plant, fp = self._plant, self._fp
        j, status = self._out[0], self._out[1]
        plant._time = self._d[0]  # where advance() leaves the clock when the call fails
        if rc in _FAILED_CALL:
            plant._fail(status, fp.names[_FAILED_CALL[rc]])
        y = fp.outputs[:]
        if rc == 4:
            plant._check_finite(y)
        elif rc == 5:
            self._attitude.substep(sp, y[_IQ : _IQ + 4], y[_IW : _IW + 3])
        # every code above raises; reaching here means C and Python disagree
        raise RuntimeError(
            f"the compiled inner loop stopped at sub-step {j} (code {rc}, status {status}) "
            "where the Python path does not fail"
        )
