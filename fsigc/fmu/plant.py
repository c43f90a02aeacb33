"""The plant FMU seen through fmpy's low-level co-simulation API: the one fast path.

The hand-written loop pattern of fmpy: read the model description and extract the archive once,
look every value reference up once, then per run ``instantiate`` → (``setupExperiment``) → set
parameters and initial state → initialise → ``setReal``/``doStep``/``getReal`` → ``terminate``
→ ``freeInstance``. FMI 2 and FMI 3 co-simulation are both supported behind one interface.

fmpy loads and instantiates the FMU; the stepping calls (set inputs, ``doStep``, get outputs)
go straight to the shared library's C functions through ctypes with value-reference and value
buffers built once per run, their status checked as fmpy checks it (a warning passes, anything
worse raises naming the function). :meth:`PlantFMU.advance` is the closed loop's sub-step in
one call: the inputs written in place into :attr:`PlantFMU.input_buffer`, the outputs returned
as a list of floats.

The co-simulation master (through :class:`fsigc.simulation.plant.PlantFMU`, which raises
:class:`~fsigc.simulation.errors.SimulationError` instead) and the reference runs of
:mod:`fsigc.fmu.reference` both step the plant through this class.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable, Mapping, Sequence
from ctypes import (
    POINTER,
    Array,
    addressof,
    c_bool,
    c_double,
    c_int,
    c_size_t,
    c_uint,
    c_void_p,
    cast,
)
from functools import partial
from math import isfinite
from pathlib import Path
from typing import Any, ClassVar, NamedTuple

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException

from fsigc.fmu.variables import INPUTS, OUTPUTS, PARAMETERS, STATE_STARTS

__all__ = [
    "INPUTS",
    "OUTPUTS",
    "PARAMETERS",
    "STATE_STARTS",
    "FMUCallError",
    "FastPath",
    "PlantFMU",
    "PlantParameterError",
]


class PlantParameterError(ValueError):
    """A plant parameter override the FMU refuses: unknown, non-finite or out of its range.

    Attributes
    ----------
    names : list of str
        The parameters concerned (all of them when the FMU names none).
    """

    def __init__(self, message: str, names: Sequence[str]) -> None:
        super().__init__(message)
        self.names = list(names)


class FMUCallError(RuntimeError):
    """An FMI call of the plant failed.

    Attributes
    ----------
    time : float
        Communication point at which the call failed [s].
    function : str
        The FMI function (e.g. ``"fmi2DoStep"``) that failed.
    """

    def __init__(self, message: str, time: float, function: str) -> None:
        super().__init__(f"t = {time:.6g} s, {function}: {message}")
        self.time = time
        self.function = function


class FastPath(NamedTuple):
    """The running instance's stepping calls as C sees them (:meth:`PlantFMU.fast_path`).

    The addresses are valid until :meth:`PlantFMU.stop` (or the next :meth:`PlantFMU.start`);
    the buffers are the ctypes arrays :meth:`PlantFMU.advance` uses (hold them while using their
    addresses).
    """

    fmi_version: int
    component: int
    """The FMI instance (``fmi2Component`` / ``fmi3Instance``)."""
    set_inputs: int
    """Address of ``fmi2SetReal`` / ``fmi3SetFloat64``."""
    get_outputs: int
    """Address of ``fmi2GetReal`` / ``fmi3GetFloat64``."""
    do_step: int
    """Address of ``fmi2DoStep`` / ``fmi3DoStep``."""
    vr_in: Array[c_uint]
    vr_out: Array[c_uint]
    inputs: Array[c_double]
    """:attr:`PlantFMU.input_buffer`: the values ``set_inputs`` sends."""
    outputs: Array[c_double]
    """Where ``get_outputs`` writes (what :meth:`PlantFMU.advance` returns a copy of)."""
    names: tuple[str, str, str]
    """The three functions' FMI names (set, get, doStep), as errors name them."""


class PlantFMU:
    """The quadrotor FMU, loaded once; one instance at a time per run.

    Parameters
    ----------
    path : str or pathlib.Path
        The ``.fmu`` archive.
    fmi_version : {2, 3} or None
        Which FMI interface of the archive to use; None: the archive's own.

    Raises
    ------
    ValueError
        If the archive lacks co-simulation or one of the variables the master needs.

    Notes
    -----
    A failing FMI call raises :attr:`error_type` (:class:`FMUCallError` here) naming the
    function, with what the FMU logged appended.
    """

    error_type: ClassVar[Callable[[str, float, str], Exception]] = FMUCallError
    """What a failed FMI call raises: called as ``error_type(message, time, function)``."""

    def __init__(self, path: str | os.PathLike[str], fmi_version: int | None = 2) -> None:
        if fmi_version not in (2, 3, None):
            raise ValueError(f"fmi_version must be 2 or 3, got {fmi_version}")
        self.path = Path(path)
        if not self.path.is_file():
            what = "a directory" if self.path.is_dir() else "missing"
            raise ValueError(f"fmu path {self.path} is not a file ({what})")
        try:
            md = read_model_description(str(self.path))
        except Exception as exc:  # fmpy raises zipfile, XML and plain exceptions
            raise ValueError(
                f"fmu path {self.path} is not a readable FMU: {type(exc).__name__}: {exc}"
            ) from exc
        if md.coSimulation is None:
            raise ValueError(f"{self.path} has no co-simulation interface")
        if fmi_version is None:
            fmi_version = 3 if md.fmiVersion.startswith("3") else 2
        self.fmi_version = fmi_version
        if not md.fmiVersion.startswith(str(fmi_version)):
            raise ValueError(
                f"{self.path} is an FMI {md.fmiVersion} archive, fmi_version={fmi_version} asked"
            )
        self.model_description = md
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.start_values = {
            v.name: float(v.start)
            for v in md.modelVariables
            if v.start is not None and v.type in ("Real", "Float64")
        }
        needed = INPUTS + OUTPUTS + PARAMETERS + STATE_STARTS
        missing = [n for n in needed if n not in self.vr]
        if missing:
            raise ValueError(f"{self.path} lacks the variables {missing}")
        self._vr_in = [self.vr[n] for n in INPUTS]
        self._vr_out = [self.vr[n] for n in OUTPUTS]
        self._unzipdir: str | None = extract(str(self.path))
        self._slave = None
        self._initialized = False
        self._time = 0.0
        self.messages: list[str] = []
        """Messages the FMU logged in the current run (``"[status] text"``)."""
        self._callbacks = self._make_logger()
        self._unbind_fast_path()

    def _make_logger(self) -> Any:
        """FMU log callback that records messages (shown in errors) instead of printing them.

        FMI 2: the callback is this instance's own, called directly. fmpy's ``addLoggerProxy``
        is not used: it keeps *one* process-wide logger (the last one registered), so messages
        of one instance would reach another's log, or a freed callback once that instance is
        gone (a crash). The plant FMU sends fully formatted messages with ``%`` doubled (FMI 2
        loggers take a printf format) and no further arguments, so the proxy's formatting is not
        needed: ``%%`` is turned back into ``%`` here.
        """
        labels = ("ok", "warning", "discard", "error", "fatal", "pending")

        def record(status: int, message: bytes | None) -> None:
            text = message.decode("utf-8", "replace") if message else ""
            label = labels[status] if 0 <= status < len(labels) else str(status)
            self.messages.append(f"[{label}] {text}")

        if self.fmi_version == 2:
            from fmpy import calloc, free
            from fmpy.fmi2 import (
                fmi2CallbackAllocateMemoryTYPE,
                fmi2CallbackFreeMemoryTYPE,
                fmi2CallbackFunctions,
                fmi2CallbackLoggerTYPE,
            )

            def record2(env: object, name: bytes, st: int, cat: bytes, msg: bytes | None) -> None:
                record(st, msg.replace(b"%%", b"%") if msg else msg)

            cb = fmi2CallbackFunctions()
            cb.logger = fmi2CallbackLoggerTYPE(record2)
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            return cb
        return lambda env, st, cat, msg: record(st, msg)

    # -- lifecycle ----------------------------------------------------------------------------
    def start(self, parameters: Mapping[str, float], t0: float = 0.0) -> None:
        """Instantiate and initialise a fresh instance with the given parameter values.

        Parameters
        ----------
        parameters : mapping
            Values for any of :data:`PARAMETERS` and :data:`STATE_STARTS`.
        t0 : float
            Start time [s].

        Raises
        ------
        ValueError
            On an unknown parameter name.
        FMUCallError
            If an FMI call fails (the message names the function); :attr:`error_type`.
        """
        allowed = set(PARAMETERS) | set(STATE_STARTS)
        unknown = sorted(set(parameters) - allowed)
        if unknown:
            raise ValueError(f"unknown plant parameters {unknown}; valid: {sorted(allowed)}")
        self.stop()
        md = self.model_description
        if self.fmi_version == 2:
            from fmpy.fmi2 import FMU2Slave as Slave
        else:
            from fmpy.fmi3 import FMU3Slave as Slave
        slave = Slave(
            guid=md.guid,
            unzipDirectory=self._unzipdir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName="plant",
        )
        self._slave = slave
        names = list(parameters)
        vrs = [self.vr[n] for n in names]
        vals = [float(parameters[n]) for n in names]
        self.messages = []
        with self._fmi_guard(t0, "instantiate"):
            if self.fmi_version == 2:
                slave.instantiate(callbacks=self._callbacks)
            else:
                slave.instantiate(logMessage=self._callbacks)
        if self.fmi_version == 2:
            with self._fmi_guard(t0, "fmi2SetupExperiment"):
                slave.setupExperiment(startTime=t0)
            with self._fmi_guard(t0, "fmi2SetReal (parameters)"):
                slave.setReal(vrs, vals)
            with self._fmi_guard(t0, "fmi2EnterInitializationMode"):
                slave.enterInitializationMode()
            with self._fmi_guard(t0, "fmi2ExitInitializationMode"):
                slave.exitInitializationMode()
        else:
            with self._fmi_guard(t0, "fmi3SetFloat64 (parameters)"):
                slave.setFloat64(vrs, vals)
            with self._fmi_guard(t0, "fmi3EnterInitializationMode"):
                slave.enterInitializationMode(startTime=t0)
            with self._fmi_guard(t0, "fmi3ExitInitializationMode"):
                slave.exitInitializationMode()
        self._initialized = True
        self._time = t0
        self._bind_fast_path(slave)

    def check_parameters(self, parameters: Mapping[str, float]) -> None:
        """Check parameter overrides against the FMU itself, before any run uses them.

        Unknown and non-finite values are refused here; the ranges (e.g. ``mass > 0``,
        ``tau_act >= 0``, ``thrust_min <= thrust_max``) are the FMU's own: a scratch instance
        is started with the values and freed again, and what the FMU logged is the message.

        Parameters
        ----------
        parameters : mapping
            Values for any of :data:`PARAMETERS` (and :data:`STATE_STARTS`).

        Raises
        ------
        PlantParameterError
            Naming the parameter and what the FMU (or the check) says of it. Any running
            instance is stopped first.
        """
        allowed = set(PARAMETERS) | set(STATE_STARTS)
        unknown = sorted(set(parameters) - allowed)
        if unknown:
            raise PlantParameterError(
                f"unknown plant parameter {unknown[0]!r}; valid: {', '.join(PARAMETERS)}",
                unknown,
            )
        values: dict[str, float] = {}
        for name, value in parameters.items():
            try:
                values[name] = float(value)
            except (TypeError, ValueError):
                raise PlantParameterError(
                    f"plant parameter {name} must be a number, got {value!r}", [name]
                ) from None
            if not isfinite(values[name]):
                raise PlantParameterError(
                    f"plant parameter {name} must be finite, got {value!r}", [name]
                )
        try:
            self.start(values)
        except Exception as exc:
            logged = [m for m in self.messages if m.startswith(("[error]", "[fatal]"))]
            text = "; ".join(m.split("] ", 1)[-1] for m in logged) or str(exc)
            named = [n for n in values if n in text] or list(values)
            raise PlantParameterError(
                f"plant parameters refused by the FMU: {text}", named
            ) from exc
        finally:
            self.stop()

    def _unbind_fast_path(self) -> None:
        """Point the stepping calls at a clean error while no instance is running."""
        names = ("fmi2SetReal", "fmi2GetReal", "fmi2DoStep")
        if self.fmi_version == 3:
            names = ("fmi3SetFloat64", "fmi3GetFloat64", "fmi3DoStep")
        self._fn_set, self._fn_get, self._fn_step = names

        def not_running(*_args: Any) -> int:
            raise RuntimeError("no FMU instance is running (call start() first)")

        self._set = self._get = self._do_step = not_running
        self._step_tail = ()
        self._c_fns: tuple[Any, Any, Any] | None = None
        self._c_u = (c_double * len(self._vr_in))()

    def _bind_fast_path(self, slave: Any) -> None:
        """Bind the three FMI functions of the stepping loop straight from the shared library.

        fmpy's wrappers (``slave.fmi2DoStep`` etc.) cost a Python call, a dictionary look-up and
        a logger check per call; the loop calls them 15 times per control period. The same C
        functions are taken from ``slave.dll`` with their own ``argtypes`` (a fresh function
        pointer, so fmpy's objects are untouched) and their status is checked here exactly as
        fmpy checks it: anything above warning raises fmpy's ``FMICallException``, which
        :meth:`_raise` turns into :attr:`error_type`.
        """
        n_in, n_out = len(self._vr_in), len(self._vr_out)
        vr_type = c_uint  # fmi2ValueReference and fmi3ValueReference are both unsigned int
        self._c_vr_in = (vr_type * n_in)(*self._vr_in)
        self._c_vr_out = (vr_type * n_out)(*self._vr_out)
        self._c_u = (c_double * n_in)()
        self._c_y = (c_double * n_out)()
        self._n_in, self._n_out = n_in, n_out
        self._component = slave.component
        v = self.fmi_version
        dll = slave.dll
        p_vr, p_real = POINTER(c_uint), POINTER(c_double)
        if v == 2:
            names = ("fmi2SetReal", "fmi2GetReal", "fmi2DoStep")
            rw_args = [c_void_p, p_vr, c_size_t, p_real]
            step_args = [c_void_p, c_double, c_double, c_int]
        else:  # FMI 3 passes the number of values, and doStep reports through four pointers
            names = ("fmi3SetFloat64", "fmi3GetFloat64", "fmi3DoStep")
            rw_args = [c_void_p, p_vr, c_size_t, p_real, c_size_t]
            step_args = [c_void_p, c_double, c_double, c_bool, *[c_void_p] * 4]
        fns = []
        for name, argtypes in zip(names, (rw_args, rw_args, step_args), strict=True):
            fn = dll[name]  # __getitem__ makes a new pointer object: fmpy's keeps its argtypes
            fn.argtypes, fn.restype = argtypes, c_int
            fns.append(fn)
        self._fn_set, self._fn_get, self._fn_step = names
        comp, vr_in, vr_out, u, y = (
            self._component,
            self._c_vr_in,
            self._c_vr_out,
            self._c_u,
            self._c_y,
        )
        c_set, c_get, c_step = fns
        self._c_fns = (c_set, c_get, c_step)  # for fast_path()
        if v == 2:
            self._set = partial(c_set, comp, vr_in, n_in, u)
            self._get = partial(c_get, comp, vr_out, n_out, y)
            self._do_step = partial(c_step, comp)
            self._step_tail: tuple[Any, ...] = (1,)  # noSetFMUStatePriorToCurrentPoint
        else:
            self._set = partial(c_set, comp, vr_in, n_in, u, n_in)
            self._get = partial(c_get, comp, vr_out, n_out, y, n_out)
            self._do_step = partial(c_step, comp)
            self._fmi3_flags = (c_bool(), c_bool(), c_bool(), c_double())  # kept alive here
            self._step_tail = (True, *(addressof(f) for f in self._fmi3_flags))

    def fast_path_intact(self) -> bool:
        """Whether :meth:`advance` calls exactly the FMI functions :meth:`fast_path` gives
        (its bound calls are the partials over them, not wrapped by a subclass), so that a
        compiled loop calling the pointers does what :meth:`advance` would."""
        fns = self._c_fns
        if fns is None:
            return False
        calls = (self._set, self._get, self._do_step)
        return all(
            isinstance(call, partial) and call.func is fn
            for call, fn in zip(calls, fns, strict=True)
        )

    def fast_path(self) -> FastPath:
        """The running instance's FMI stepping functions and buffers, for a compiled loop.

        Exactly what :meth:`advance` calls: the function pointers bound by
        :meth:`_bind_fast_path` (set, get, doStep with this plant's value references and
        buffers). A caller stepping the instance through them bypasses the time keeping and the
        status checks of :meth:`advance` and must do both itself.

        Returns
        -------
        FastPath

        Raises
        ------
        RuntimeError
            If no instance is running.
        """
        if self._c_fns is None:
            raise RuntimeError("no FMU instance is running (call start() first)")
        c_set, c_get, c_step = (cast(f, c_void_p).value for f in self._c_fns)
        return FastPath(
            self.fmi_version,
            self._component,
            c_set,
            c_get,
            c_step,
            self._c_vr_in,
            self._c_vr_out,
            self._c_u,
            self._c_y,
            (self._fn_set, self._fn_get, self._fn_step),
        )

    def stop(self) -> None:
        """Terminate and free the current instance, if any (errors here are ignored)."""
        slave, self._slave = self._slave, None
        self._unbind_fast_path()  # no call may reach a freed instance
        if slave is None:
            return
        if self._initialized:
            try:
                slave.terminate()
            except Exception:
                pass
        self._initialized = False
        try:
            slave.freeInstance()
        except Exception:
            pass

    def close(self) -> None:
        """Free the instance and delete the extracted archive."""
        self.stop()
        if self._unzipdir is not None:
            shutil.rmtree(self._unzipdir, ignore_errors=True)
            self._unzipdir = None

    def __del__(self) -> None:  # pragma: no cover - best-effort clean-up
        try:
            self.close()
        except Exception:
            pass

    # -- stepping -----------------------------------------------------------------------------
    @property
    def input_buffer(self) -> Array[c_double]:
        """The ctypes buffer of the 7 :data:`INPUTS` that :meth:`advance` sends (after
        :meth:`start`); fill it in place."""
        return self._c_u

    def advance(self, h: float) -> list[float]:
        """Send :attr:`input_buffer`, advance by ``h`` seconds, return all :data:`OUTPUTS`.

        The closed loop's sub-step in one call: ``step`` and ``outputs`` without building
        arrays. Errors are those of :meth:`step` and :meth:`outputs` (same function, same time).

        Parameters
        ----------
        h : float
            Communication step size [s].

        Returns
        -------
        list of float
            The 20 outputs at the new communication point (a fresh list).
        """
        st = self._set()
        if st > 1:
            self._fail(st, self._fn_set)
        st = self._do_step(self._time, h, *self._step_tail)
        if st > 1:
            self._fail(st, self._fn_step)
        self._time += h
        return self._read()

    def _read(self) -> list[float]:
        st = self._get()
        if st > 1:
            self._fail(st, self._fn_get)
        y = self._c_y[:]
        if not isfinite(sum(y)):  # one test for all 20; the exact one only if it fails
            self._check_finite(y)
        return y

    def _check_finite(self, y: Sequence[float]) -> None:
        """Raise :attr:`error_type` naming the non-finite outputs in ``y``, if any."""
        bad = [n for n, v in zip(OUTPUTS, y, strict=True) if not isfinite(v)]
        if bad:
            raise self.error_type(f"non-finite outputs {bad}", self._time, self._fn_get)

    def outputs(self) -> np.ndarray:
        """All :data:`OUTPUTS` at the current communication point, shape (20,)."""
        return np.array(self._read())

    def step(self, inputs: Sequence[float] | np.ndarray, h: float) -> None:
        """Set :data:`INPUTS` (in that order) and advance the FMU by ``h`` seconds.

        The value-reference and value buffers are ctypes arrays built once per run and the C
        functions are called directly (see :meth:`_bind_fast_path`); an error status raises
        :attr:`error_type` naming the function.
        """
        u = self._c_u
        for i in range(self._n_in):
            u[i] = inputs[i]
        st = self._set()
        if st > 1:
            self._fail(st, self._fn_set)
        st = self._do_step(self._time, h, *self._step_tail)
        if st > 1:
            self._fail(st, self._fn_step)
        self._time += h

    def _fail(self, status: int, function: str) -> None:
        """Raise :attr:`error_type` for an FMI call that returned ``status`` (> warning)."""
        self._raise(FMICallException(function=function, status=status), function)

    def _raise(self, exc: Exception, function: str) -> None:
        with self._fmi_guard(self._time, function):
            raise exc

    @property
    def time(self) -> float:
        """Current communication point [s]."""
        return self._time

    def _fmi_guard(self, t: float, function: str) -> _Guard:
        return _Guard(t, function, self.messages, self.error_type)


class _Guard:
    """Turn any exception of an FMI call into ``error_type(message, t, function)``.

    The message carries what the FMU logged (e.g. ``parameter mass must be positive``).
    """

    __slots__ = ("error_type", "function", "messages", "t")

    def __init__(
        self,
        t: float,
        function: str,
        messages: list[str],
        error_type: Callable[[str, float, str], Exception],
    ) -> None:
        self.t = t
        self.function = function
        self.messages = messages
        self.error_type = error_type

    def __enter__(self) -> None:
        return None

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc is None or isinstance(exc, FMUCallError):
            return False
        if isinstance(self.error_type, type) and isinstance(exc, self.error_type):
            return False
        name = getattr(exc, "function", None) or self.function
        text = str(exc)
        if self.messages:
            text += "; the FMU logged: " + " | ".join(self.messages[-3:])
        raise self.error_type(text, self.t, name) from exc
