"""Bad calls and bad values are refused with an error status and a message naming the culprit;
the instance stays usable and unchanged."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

VERSIONS = (2, 3)


def refused(slave, call, *args, **kwargs) -> str:
    """Run a call that must fail with an error status; return the errors it logged."""
    before = len(slave.messages)
    with pytest.raises(FMICallException) as info:
        call(*args, **kwargs)
    assert info.value.status == 3  # fmi2Error / fmi3Error
    new = [m for status, m in slave.messages[before:] if status >= 3]
    assert new, "no error message was logged"
    return "\n".join(new)


@pytest.mark.parametrize("fmi", VERSIONS)
def test_do_step_before_initialisation_is_refused(fmus, open_slave, fmi):
    slave = open_slave(fmus[fmi])
    message = refused(slave, slave.step, 0.01)
    assert "DoStep" in message and "Instantiated" in message
    slave.initialize()
    slave.step(0.01)  # the refusal left the instance usable


@pytest.mark.parametrize("fmi", VERSIONS)
def test_set_and_step_after_terminate_are_refused(fmus, open_slave, fmi):
    slave = open_slave(fmus[fmi])
    slave.initialize()
    slave.step(0.01)
    slave.fmu.terminate()
    message = refused(slave, slave.set, thrust_cmd=1.0)
    assert "Set" in message and "Terminated" in message
    assert "Terminated" in refused(slave, slave.step, 0.01)
    assert slave.get("thrust_cmd") == [0.0]  # reading after terminate is allowed


@pytest.mark.parametrize("fmi", VERSIONS)
def test_get_before_initialisation_and_double_initialisation_are_refused(fmus, open_slave, fmi):
    slave = open_slave(fmus[fmi])
    assert "Instantiated" in refused(slave, slave.get, "z")
    slave.initialize()
    assert "EnterInitializationMode" in refused(slave, slave.fmu.enterInitializationMode)
    assert "ExitInitializationMode" in refused(slave, slave.fmu.exitInitializationMode)


@pytest.mark.parametrize("fmi", VERSIONS)
@pytest.mark.parametrize("name", ["thrust_cmd", "torque_cmd_y", "a_ext_x", "a_ext_z"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_input_is_refused_naming_it(fmus, open_slave, fmi, name, value):
    slave = open_slave(fmus[fmi])
    slave.initialize()
    message = refused(slave, slave.set, **{name: value})
    assert f"input {name} must be finite" in message
    assert slave.get(name) == [0.0]
    slave.step(0.01)


@pytest.mark.parametrize("fmi", VERSIONS)
def test_a_refused_set_changes_nothing(fmus, open_slave, fmi):
    slave = open_slave(fmus[fmi])
    slave.initialize()
    message = refused(slave, slave.set, thrust_cmd=5.0, torque_cmd_x=0.1, a_ext_y=math.nan)
    assert "a_ext_y" in message
    assert slave.get("thrust_cmd", "torque_cmd_x", "a_ext_y") == [0.0, 0.0, 0.0]


@pytest.mark.parametrize("fmi", VERSIONS)
@pytest.mark.parametrize(
    ("name", "value", "expected"),
    [
        ("mass", math.nan, "parameter mass must be finite"),
        ("mass", math.inf, "parameter mass must be finite"),
        ("z0", -math.inf, "parameter z0 must be finite"),
        ("mass", 0.0, "parameter mass must be positive"),
        ("mass", -2.5, "parameter mass must be positive"),
        ("Jxx", 0.0, "parameter Jxx must be positive"),
        ("Jyy", -0.1, "parameter Jyy must be positive"),
        ("Jzz", 0.0, "parameter Jzz must be positive"),
        ("h_max", 0.0, "parameter h_max must be positive"),
        ("tau_act", -0.001, "parameter tau_act must not be negative"),
        ("drag_lin", -0.1, "parameter drag_lin must not be negative"),
        ("drag_quad", -0.1, "parameter drag_quad must not be negative"),
        ("torque_max", -1.0, "parameter torque_max must not be negative"),
        ("g", -9.81, "parameter g must not be negative"),
    ],
)
def test_bad_parameter_is_refused_naming_it(fmus, open_slave, fmi, name, value, expected):
    slave = open_slave(fmus[fmi])
    message = refused(slave, slave.set, **{name: value})
    assert expected in message
    slave.initialize()  # the default stayed in place, so initialisation succeeds
    slave.step(0.01)


@pytest.mark.parametrize("fmi", VERSIONS)
def test_thrust_min_above_thrust_max_is_refused_at_initialisation(fmus, open_slave, fmi):
    slave = open_slave(fmus[fmi])
    slave.set(thrust_min=10.0, thrust_max=5.0)  # may be inconsistent while being set
    enter = (
        slave.fmu.enterInitializationMode
        if fmi == 3
        else lambda: (slave.fmu.setupExperiment(startTime=0.0), slave.fmu.enterInitializationMode())
    )
    enter()
    message = refused(slave, slave.fmu.exitInitializationMode)
    assert "thrust_min (10) must not exceed thrust_max (5)" in message
    slave.set(thrust_min=0.0)
    slave.fmu.exitInitializationMode()
    slave.step(0.01)


@pytest.mark.parametrize("fmi", VERSIONS)
def test_zero_initial_quaternion_is_refused(fmus, open_slave, fmi):
    slave = open_slave(fmus[fmi])
    slave.set(qw0=0.0)
    message = refused(slave, slave.initialize)
    assert "qw0, qx0, qy0, qz0" in message


@pytest.mark.parametrize("fmi", VERSIONS)
def test_parameter_set_after_initialisation_is_refused(fmus, open_slave, fmi):
    slave = open_slave(fmus[fmi])
    slave.initialize()
    message = refused(slave, slave.set, mass=3.0)
    assert "parameter mass is fixed" in message
    assert slave.get("mass") == [2.5]


@pytest.mark.parametrize("fmi", VERSIONS)
@pytest.mark.parametrize("h", [0.0, -0.01, math.nan, math.inf])
def test_non_positive_or_non_finite_step_size_is_refused(fmus, open_slave, fmi, h):
    slave = open_slave(fmus[fmi])
    slave.initialize()
    message = refused(slave, slave.step, h)
    assert "communicationStepSize must be positive and finite" in message
    slave.time = 0.0
    slave.step(0.01)


@pytest.mark.parametrize("fmi", VERSIONS)
def test_outputs_and_unknown_value_references_cannot_be_set(fmus, open_slave, fmi):
    slave = open_slave(fmus[fmi])
    slave.initialize()
    assert "is an output" in refused(slave, slave.set, z=1.0)
    setter = slave.fmu.setFloat64 if fmi == 3 else slave.fmu.setReal
    assert "unknown value reference 999" in refused(slave, setter, [999], [1.0])


def test_fmi3_time_cannot_be_set(fmus, open_slave):
    slave = open_slave(fmus[3])
    slave.initialize()
    assert "time cannot be set" in refused(slave, slave.set, time=1.0)
    slave.step(0.25)
    assert slave.get("time") == [0.25]


@pytest.mark.parametrize("fmi", VERSIONS)
def test_wrong_token_fails_to_instantiate_with_a_message(fmus, open_slave, fmi):
    from fmpy import read_model_description

    md = read_model_description(str(fmus[fmi]))
    md.guid = "{00000000-0000-0000-0000-000000000000}"
    slave = open_slave(fmus[fmi])  # a correct instance, to reuse its loader and logger
    cls = type(slave.fmu)
    other = cls(
        guid=md.guid,
        unzipDirectory=slave.fmu.unzipDirectory,
        modelIdentifier="Quadrotor",
        instanceName="wrong",
    )
    messages: list[str] = []
    if fmi == 3:
        with pytest.raises(Exception, match="Failed to instantiate"):
            other.instantiate(logMessage=lambda _e, _s, _c, m: messages.append(m.decode()))
    else:
        with pytest.raises(Exception, match="Failed to instantiate"):
            other.instantiate(callbacks=slave._callbacks)
        messages = [m for _s, m in slave.messages]
    assert any("does not match" in m for m in messages)
    other.freeLibrary()


@pytest.mark.parametrize("fmi", VERSIONS)
def test_unsupported_functions_return_an_error(fmus, open_slave, fmi):
    slave = open_slave(fmus[fmi])
    slave.initialize()
    if fmi == 2:
        message = refused(slave, slave.fmu.fmi2CancelStep, slave.fmu.component)
        assert "fmi2CancelStep is not supported" in message
    else:
        message = refused(slave, slave.fmu.fmi3EnterEventMode, slave.fmu.component)
        assert "fmi3EnterEventMode is not supported" in message
    slave.step(0.01)


def test_fmi3_instantiation_with_event_mode_fails_with_a_message(fmus, open_slave):
    from fmpy import read_model_description

    md = read_model_description(str(fmus[3]))
    assert md.coSimulation.hasEventMode is False  # what the FMU declares
    slave = open_slave(fmus[3])  # a correct instance, to reuse its unzipped directory
    other = type(slave.fmu)(
        guid=md.guid,
        unzipDirectory=slave.fmu.unzipDirectory,
        modelIdentifier="Quadrotor",
        instanceName="events",
    )
    messages: list[tuple[int, str]] = []

    def log(_env: object, status: int, _category: bytes, message: bytes) -> None:
        messages.append((int(status), message.decode()))

    with pytest.raises(Exception, match="Failed to instantiate"):
        other.instantiate(eventModeUsed=True, logMessage=log)
    assert any(
        status == 3 and "eventModeUsed = true" in m and "hasEventMode = false" in m
        for status, m in messages
    ), messages
    other.instantiate(eventModeUsed=False, logMessage=log)  # the same instance without events
    other.freeInstance()  # fmpy also unloads the library here


# The FMU's documented cap: at most MAX_SUBSTEPS_PER_STEP = 1e6 RK4 sub-steps of h_max per step.
CAP = 1_000_000


def state_api(slave):
    f = slave.fmu
    return (f.getFMUState, f.setFMUState) if slave.is3 else (f.getFMUstate, f.setFMUstate)


@pytest.mark.parametrize("fmi", VERSIONS)
@pytest.mark.parametrize(("h", "h_max"), [(1e9, 0.001), (2000.0, 0.001), (1.5, 1e-6)])
def test_a_step_over_the_sub_step_cap_fails_naming_the_cap(fmus, open_slave, fmi, h, h_max):
    """A step of more than CAP * h_max is refused before any work (the old limit of 1e9
    sub-steps let a single call run for minutes), then the instance is in the state the
    standard prescribes after an error: FMI 2's error state, FMI 3's Terminated."""
    slave = open_slave(fmus[fmi])
    get_state, set_state = state_api(slave)
    slave.initialize(h_max=h_max, thrust0=20.0)
    slave.set(thrust_cmd=26.0, torque_cmd_x=0.01)
    slave.step(0.25)
    saved, t_saved = get_state(), slave.time
    before = slave.get("z", "vz", "wx", "thrust")
    message = refused(slave, slave.step, h)
    assert "fmi2DoStep" in message if fmi == 2 else "fmi3DoStep" in message
    assert "MAX_SUBSTEPS_PER_STEP" in message and f"limit of {CAP} sub-steps" in message
    assert f"communicationStepSize {h:g} s" in message
    needs = re.search(rf"needs (\d+) RK4 sub-steps of h_max = {h_max:g} s", message)
    assert needs and int(needs[1]) == pytest.approx(h / h_max, rel=1e-9), message
    assert f"at most {CAP * h_max:g} s" in message
    # FMI 2.0.1 section 2.1.3 / FMI 3.0.2 section 2.3.1: no further step, values readable
    # for diagnosis, and a state saved before the error restores the simulation
    state = "Error" if fmi == 2 else "Terminated"
    assert f"must not be called in state {state}" in refused(slave, slave.step, 0.01)
    assert slave.get("z", "vz", "wx", "thrust") == before  # nothing was computed
    set_state(saved)
    slave.time = t_saved
    slave.step(0.25)
    assert slave.get("z") != before[:1]


@pytest.mark.parametrize("fmi", VERSIONS)
def test_a_step_of_exactly_the_cap_is_taken(fmus, open_slave, fmi):
    slave = open_slave(fmus[fmi])
    h_max = 0.5
    slave.initialize(h_max=h_max, drag_quad=0.0)
    slave.step(CAP * h_max)  # ceil(h / h_max) = CAP: allowed
    # free fall with linear drag reaches its terminal speed m g / c1 (stable RK4 at h_max)
    assert slave.get("vz")[0] == pytest.approx(-2.5 * 9.81 / 0.05, rel=1e-12)
    message = refused(slave, slave.step, (CAP + 1) * h_max)  # 500000.5 s, exact in binary
    assert f"needs {CAP + 1} RK4 sub-steps" in message


@pytest.mark.parametrize("fmi", VERSIONS)
def test_a_diverging_state_fails_the_step_and_reset_recovers(fmus, open_slave, fmi):
    slave = open_slave(fmus[fmi])
    slave.initialize()
    slave.set(a_ext_x=1e300)  # finite, but drag on the resulting speed overflows
    message = refused(slave, slave.step, 0.01)
    assert "the state became non-finite" in message
    state = "Error" if fmi == 2 else "Terminated"  # the standard's state after an error
    assert f"must not be called in state {state}" in refused(slave, slave.step, 0.01)
    assert np.isfinite(slave.get("x", "vx")).all()  # the last good state is kept
    slave.fmu.reset()
    slave.time = 0.0
    slave.initialize()
    slave.step(0.01)
    assert slave.get("a_ext_x") == [0.0]


@pytest.mark.parametrize("fmi", VERSIONS)
@pytest.mark.parametrize("offset", [0.01, -0.005, 1e-6, 3.0])
def test_do_step_at_another_time_than_the_instance_s_is_refused(fmus, open_slave, fmi, offset):
    slave = open_slave(fmus[fmi])
    slave.initialize()
    slave.step(0.01)
    slave.step(0.01)
    before = slave.get("x", "z", "vz", "thrust")
    wrong = slave.time + offset
    message = refused(
        slave, slave.fmu.doStep, currentCommunicationPoint=wrong, communicationStepSize=0.01
    )
    times = re.search(
        r"currentCommunicationPoint \((\S+) s\) differs from the instance's time "
        r"\((\S+) s\)",
        message,
    )
    assert times, message
    assert float(times[1]) == wrong and float(times[2]) == slave.time  # both, exactly
    assert slave.get("x", "z", "vz", "thrust") == before  # nothing moved
    slave.step(0.01)  # at the instance's own time the step goes on
    if fmi == 3:
        assert slave.get("time") == [pytest.approx(0.03, abs=1e-15)]


@pytest.mark.parametrize("fmi", VERSIONS)
def test_do_step_within_rounding_of_the_instance_s_time_is_accepted(fmus, open_slave, fmi):
    slave = open_slave(fmus[fmi])
    slave.initialize()
    for _ in range(100):
        slave.step(0.01)  # the sum of 100 steps of 0.01 is not exactly 1.0
    slave.time = 1.0 + 1e-10  # within 1e-9 max(1, |t|) + 1e-12
    slave.step(0.01)
    slave.time = 0.0
    assert "differs from the instance's time" in refused(slave, slave.step, 0.01)
