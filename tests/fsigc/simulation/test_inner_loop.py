"""The compiled inner loop against the master's Python inner loop: the same logs bit for bit,
the same errors (function, time, plant clock, message, partial log), and the option's rules.

FMI failures are injected by wrapping the plant's three bound stepping functions in ctypes
callbacks (both loops call the very same pointers, so each sees the same failure at the same
call); one failure is the FMU's own (a state that overflows).
"""

from __future__ import annotations

import math
from ctypes import CFUNCTYPE, POINTER, c_bool, c_double, c_int, c_size_t, c_uint, c_void_p
from dataclasses import replace
from functools import partial

import numpy as np
import pytest

import fsigc.simulation.master as master
from fsigc.control.attitude import AttitudeController, VehicleParams
from fsigc.control.pid import PIDController
from fsigc.control.registry import ControllerContext, make_controller
from fsigc.fmu.locate import fmu_path
from fsigc.simulation import (
    PassThroughEstimator,
    PlantFMU,
    SimConfig,
    Simulation,
    SimulationError,
)
from fsigc.simulation.inner_loop import CompiledInnerLoop, InnerLoopError, inner_loop_blocker

NSUB = 5


def _fly(plant, mode, controller="pid", duration=2.0, ref=None, **cfg_kw):
    """One flight; returns ``(result or None, exception or None, plant time after the run)``."""
    from fsigc.paths import get_reference

    cfg = replace(SimConfig(fmi_version=plant.fmi_version, seed=3), **cfg_kw)
    vehicle = VehicleParams()
    att = AttitudeController(vehicle)
    if controller == "pid":
        ctrl = PIDController()
    else:
        ctx = ControllerContext(dt=cfg.dt, delay=cfg.delay, vehicle=vehicle, attitude=att)
        ctrl = make_controller(controller, ctx)
    ref = ref or get_reference("line", speed=5.0, heading=30.0)
    sim = Simulation(ref, ctrl, cfg, attitude=att, fmu=plant, inner_loop=mode)
    try:
        res = sim.run(duration)
    except Exception as exc:  # compared between the two loops by the caller
        return None, exc, plant.time
    return res, None, plant.time


def _assert_logs_equal(a, b):
    assert len(a) == len(b)
    for name in a.keys():
        assert np.array_equal(a[name], b[name], equal_nan=True), name
    assert a.equals(b)


def _assert_same_failure(plant, **kw):
    """Both loops fail, and identically; returns the Python loop's exception."""
    _r1, e_py, t_py = _fly(plant, "python", **kw)
    _r2, e_c, t_c = _fly(plant, "compiled", **kw)
    assert e_py is not None, "the Python loop did not fail"
    assert type(e_c) is type(e_py)
    assert str(e_c) == str(e_py)
    assert t_c == t_py  # the plant's clock where advance() leaves it
    if isinstance(e_py, SimulationError):
        assert (e_c.time, e_c.function) == (e_py.time, e_py.function)
        _assert_logs_equal(e_c.log, e_py.log)
        assert e_c.log.meta["inner_loop"] == "compiled"
    return e_py


@pytest.fixture(scope="module")
def plant3():
    plant = PlantFMU(fmu_path(fmi_version=3), fmi_version=3)
    yield plant
    plant.close()


@pytest.mark.parametrize("controller", ["pid", "igc-mpc"])
def test_compiled_loop_gives_the_python_loop_s_log_bit_for_bit(plant2, controller):
    res_py, e1, t_py = _fly(plant2, "python", controller, 2.5)
    res_c, e2, t_c = _fly(plant2, "compiled", controller, 2.5)
    assert e1 is None and e2 is None
    assert res_py.log.meta["inner_loop"] == "python"
    assert res_c.log.meta["inner_loop"] == "compiled"
    _assert_logs_equal(res_c.log, res_py.log)
    assert t_c == t_py
    assert set(res_c.timing) == set(res_py.timing)
    # the flight did something: the commands moved, the limits were not constantly hit
    assert np.ptp(res_c.log.torque_cmd, axis=0).min() > 0


def test_compiled_loop_on_fmi3_gives_the_python_loop_s_log(plant3):
    res_py, _, t_py = _fly(plant3, "python", duration=2.0)
    res_c, _, t_c = _fly(plant3, "compiled", duration=2.0)
    assert res_c.log.meta["inner_loop"] == "compiled"
    _assert_logs_equal(res_c.log, res_py.log)
    assert t_c == t_py


def test_compiled_loop_with_a_wind_and_three_substeps(plant2):
    kw = {"substeps": 3, "wind": (2.0, -1.0, 0.5), "yaw_ref": 0.7}
    res_py, _, _ = _fly(plant2, "python", duration=1.0, **kw)
    res_c, _, _ = _fly(plant2, "compiled", duration=1.0, **kw)
    _assert_logs_equal(res_c.log, res_py.log)


def test_auto_runs_compiled_by_default(plant2, line_ref):
    res = Simulation(line_ref, PIDController(), fmu=plant2).run(0.05)
    assert res.log.meta["inner_loop"] == "compiled"


# -- failures ---------------------------------------------------------------------------------


class FaultyPlant(PlantFMU):
    """The plant with its stepping calls wrapped: call number ``at`` (counted from 0 over the
    run, per function) of ``which`` returns ``status`` (above 1: without doing anything) and
    has ``outputs`` (``{index: value}``) written into the values it returns."""

    def __init__(self, fmi_version, which, at, status=3, outputs=None):
        super().__init__(fmu_path(fmi_version=fmi_version), fmi_version=fmi_version)
        self.fault = (which, at, status, outputs or {})

    def _bind_fast_path(self, slave):
        super()._bind_fast_path(slave)
        which, at, status, outputs = self.fault
        c_set, c_get, c_step = self._c_fns
        count = {"set": 0, "get": 0, "step": 0}
        v3 = self.fmi_version == 3
        rw = [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_double)] + ([c_size_t] if v3 else [])
        st_args = [c_void_p, c_double, c_double] + (
            [c_bool, c_void_p, c_void_p, c_void_p, c_void_p] if v3 else [c_int]
        )

        def wrap(name, fn):
            def call(*args):
                n = count[name]
                count[name] += 1
                hit = name == which and n == at
                if hit and status > 1:  # refused: the call does nothing
                    return status
                st = fn(*args)
                if hit:  # a warning, or outputs to overwrite
                    for i, v in outputs.items():
                        args[3][i] = v
                    return max(st, status)
                return st

            return call

        self._wrappers = (
            CFUNCTYPE(c_int, *rw)(wrap("set", c_set)),
            CFUNCTYPE(c_int, *rw)(wrap("get", c_get)),
            CFUNCTYPE(c_int, *st_args)(wrap("step", c_step)),
        )
        w_set, w_get, w_step = self._wrappers
        self._c_fns = self._wrappers
        tail = (self._n_in,) if v3 else ()
        self._set = partial(w_set, self._component, self._c_vr_in, self._n_in, self._c_u, *tail)
        tail = (self._n_out,) if v3 else ()
        self._get = partial(w_get, self._component, self._c_vr_out, self._n_out, self._c_y, *tail)
        self._do_step = partial(w_step, self._component)


@pytest.mark.parametrize("which", ["set", "step", "get"])
@pytest.mark.parametrize("j", [0, 2, NSUB - 1])
def test_an_fmi_error_at_any_substep_is_the_python_loop_s_error(which, j):
    k = 7  # the control period
    at = k * NSUB + j + (1 if which == "get" else 0)  # get's call 0 reads the initial state
    plant = FaultyPlant(2, which, at)
    try:
        err = _assert_same_failure(plant, duration=0.2)
    finally:
        plant.close()
    name = {"set": "fmi2SetReal", "step": "fmi2DoStep", "get": "fmi2GetReal"}[which]
    assert isinstance(err, SimulationError) and err.function == name
    assert len(err.log) == k
    # set and doStep fail before the clock moves, get after it
    assert math.isclose(err.time, (k * NSUB + j + (which == "get")) * 0.01 / NSUB)


def test_a_discard_status_fails_and_a_warning_passes_as_in_python():
    for status, fails in ((2, True), (1, False)):
        plant = FaultyPlant(2, "step", 12, status=status)
        try:
            if fails:
                assert "status 2" in str(_assert_same_failure(plant, duration=0.1))
            else:
                res_py, e1, _ = _fly(plant, "python", duration=0.1)
                res_c, e2, _ = _fly(plant, "compiled", duration=0.1)
                assert e1 is None and e2 is None
                _assert_logs_equal(res_c.log, res_py.log)
        finally:
            plant.close()


@pytest.mark.parametrize("which", ["set", "step", "get"])
def test_an_fmi3_error_is_the_python_loop_s_error(which):
    plant = FaultyPlant(3, which, 4 * NSUB + 3)
    try:
        err = _assert_same_failure(plant, duration=0.1)
    finally:
        plant.close()
    assert (
        err.function
        == {"set": "fmi3SetFloat64", "step": "fmi3DoStep", "get": "fmi3GetFloat64"}[which]
    )


def test_a_non_finite_output_is_the_python_loop_s_error():
    k, j = 5, 3
    plant = FaultyPlant(2, "get", 1 + k * NSUB + j, 0, outputs={4: math.nan, 14: math.inf})
    try:
        err = _assert_same_failure(plant, duration=0.1)
    finally:
        plant.close()
    assert "non-finite outputs ['vy', 'wy']" in str(err)
    assert len(err.log) == k


def test_a_non_finite_attitude_command_is_the_substep_s_value_error():
    # a huge (finite) attitude passes the plant's check; the rotation matrix overflows
    k, j = 4, 2
    plant = FaultyPlant(2, "get", 1 + k * NSUB + j, 0, outputs={6: 1e200, 7: 1e200, 8: 1e200})
    try:
        err = _assert_same_failure(plant, duration=0.1)
    finally:
        plant.close()
    assert type(err) is ValueError and "non-finite attitude command" in str(err)
    assert "1e+200" in str(err)


def test_the_fmu_s_own_step_failure_is_the_python_loop_s_error(plant2):
    # an overflowing state: the FMU refuses the second sub-step and logs why
    err = _assert_same_failure(plant2, duration=0.1, const_acc=(5e9, 0.0, 0.0))
    assert err.function == "fmi2DoStep" and "became non-finite" in str(err)


# -- the option -------------------------------------------------------------------------------
class TunedAttitude(AttitudeController):
    def substep(self, sp, q, omega):
        thrust, tx, ty, tz = super().substep(sp, q, omega)
        return thrust, 0.5 * tx, ty, tz


def test_a_bad_inner_loop_value_is_refused(line_ref):
    with pytest.raises(ValueError, match="inner_loop must be one of auto, compiled, python"):
        Simulation(line_ref, PIDController(), inner_loop="fast")


def test_compiled_refuses_a_fault_hook_and_an_overridden_substep(plant2, line_ref):
    sim = Simulation(
        line_ref, PIDController(), fmu=plant2, inner_loop="compiled", fault_hook=lambda t, u: u
    )
    with pytest.raises(InnerLoopError, match="fault_hook"):
        sim.run(0.05)
    sim = Simulation(
        line_ref,
        PIDController(),
        fmu=plant2,
        inner_loop="compiled",
        attitude=TunedAttitude(VehicleParams()),
    )
    with pytest.raises(InnerLoopError, match=r"TunedAttitude does not use .* substep"):
        sim.run(0.05)
    assert isinstance(InnerLoopError("x"), ValueError)


def test_auto_uses_python_for_a_hook_or_an_overridden_substep(plant2, line_ref):
    att = TunedAttitude(VehicleParams())
    res_auto = Simulation(line_ref, PIDController(), fmu=plant2, attitude=att).run(0.3)
    res_py = Simulation(
        line_ref, PIDController(), fmu=plant2, attitude=att, inner_loop="python"
    ).run(0.3)
    assert res_auto.log.meta["inner_loop"] == "python"
    _assert_logs_equal(res_auto.log, res_py.log)  # the override was honoured
    hooked = Simulation(line_ref, PIDController(), fmu=plant2, fault_hook=lambda t, u: u)
    assert hooked.run(0.05).log.meta["inner_loop"] == "python"


def test_a_plant_that_is_not_a_pristine_plantfmu_is_refused(plant2):
    class Other(PlantFMU):
        def advance(self, h):
            return super().advance(h)

    att = AttitudeController()
    assert inner_loop_blocker(att, object(), None) is not None
    other = object.__new__(Other)
    assert "overrides PlantFMU's advance" in inner_loop_blocker(att, other, None)
    assert inner_loop_blocker(att, plant2, None) is None


def test_a_plant_that_wraps_its_bound_fmi_calls_runs_the_python_loop(line_ref):
    class Counting(PlantFMU):
        def _bind_fast_path(self, slave):
            super()._bind_fast_path(slave)
            inner = self._do_step

            def counted(*args):
                self.calls += 1
                return inner(*args)

            self._do_step = counted

    plant = Counting(fmu_path(fmi_version=2), fmi_version=2)
    try:
        plant.calls = 0
        res = Simulation(line_ref, PIDController(), fmu=plant).run(0.1)
        assert res.log.meta["inner_loop"] == "python"
        assert plant.calls == 10 * NSUB  # every sub-step went through the wrapper
        assert not plant.fast_path_intact()
        sim = Simulation(line_ref, PIDController(), fmu=plant, inner_loop="compiled")
        with pytest.raises(InnerLoopError, match="the plant wraps the FMI calls advance"):
            sim.run(0.1)
    finally:
        plant.close()


def test_without_a_compiler_auto_warns_and_compiled_names_the_build(
    plant2, line_ref, monkeypatch, tmp_path
):
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    monkeypatch.setattr(master, "_warned", {"inner_loop": False})
    monkeypatch.setattr(
        master, "inner_loop_blocker", partial(inner_loop_blocker, out_dir=tmp_path / "kernels")
    )
    est = PassThroughEstimator()  # the default filter would try (and fail) to build too
    with pytest.warns(RuntimeWarning, match="compiled inner loop is unavailable"):
        res = Simulation(line_ref, PIDController(), fmu=plant2, estimator=est).run(0.05)
    assert res.log.meta["inner_loop"] == "python"
    sim = Simulation(line_ref, PIDController(), fmu=plant2, estimator=est, inner_loop="compiled")
    with pytest.raises(InnerLoopError, match="C library cannot be built"):
        sim.run(0.05)


def test_a_loop_refuses_to_step_an_instance_that_has_stopped():
    plant = PlantFMU(fmu_path(fmi_version=2), fmi_version=2)
    try:
        with pytest.raises(RuntimeError, match="no FMU instance is running"):
            plant.fast_path()
        att = AttitudeController()
        plant.start({"thrust0": 2.5 * 9.81})
        plant.outputs()  # the loop starts from the output buffer, as advance() leaves it
        loop = CompiledInnerLoop(plant, att, NSUB, 0.002)
        sp = att.setpoint(0.3, -0.2, 0.1)
        cmd, y_c = loop.period(sp)
        # one period by hand, as the master's Python loop does it
        plant.start({"thrust0": 2.5 * 9.81})
        y = plant.outputs().tolist()
        for j in range(NSUB):
            u = att.substep(sp, y[6:10], y[13:16])
            if j == 0:
                assert u == cmd
            plant.input_buffer[0:4] = u
            y = plant.advance(0.002)
        assert y_c == y
        with pytest.raises(RuntimeError, match="no longer running"):
            loop.period(sp)  # built for the first instance
        plant.stop()
        with pytest.raises(RuntimeError, match="no longer running"):
            loop.period(sp)
    finally:
        plant.close()
