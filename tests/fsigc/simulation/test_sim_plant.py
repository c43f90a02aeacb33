"""The plant FMU wrapper: one list of variable names, one fast path (shared by the closed loop
and the reference runs), named errors, logs kept per instance, fast actuator lags."""

from __future__ import annotations

import gc
import shutil
import tempfile

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

import fsigc.fmu.reference as reference
import fsigc.fmu.variables as variables
import fsigc.simulation.plant as sim_plant
from fsigc.fmu.locate import fmu_path
from fsigc.fmu.plant import FMUCallError
from fsigc.fmu.plant import PlantFMU as CorePlant
from fsigc.simulation import PlantFMU, SimulationError

VERSIONS = (2, 3)
HOVER = 2.5 * 9.81


@pytest.fixture(scope="module")
def paths():
    return {v: fmu_path(v) for v in VERSIONS}


def test_every_module_uses_the_one_list_of_names():
    for name in ("INPUTS", "OUTPUTS", "PARAMETERS", "STATE_STARTS"):
        assert getattr(sim_plant, name) is getattr(variables, name), name
    assert reference.INPUTS is variables.INPUTS and reference.OUTPUTS is variables.OUTPUTS


@pytest.mark.parametrize("fmi", VERSIONS)
def test_the_names_are_the_model_description_s_in_value_reference_order(paths, fmi):
    md = read_model_description(str(paths[fmi]))

    def by_causality(causality: str) -> tuple[str, ...]:
        found = [v for v in md.modelVariables if v.causality == causality]
        return tuple(v.name for v in sorted(found, key=lambda v: v.valueReference))

    assert variables.INPUTS == by_causality("input")
    assert variables.OUTPUTS == by_causality("output")
    assert variables.PARAMETERS + variables.STATE_STARTS == by_causality("parameter")


def _inputs(k: int) -> list[float]:
    """Step-dependent thrust and torque commands, then external accelerations."""
    commands = [HOVER + 2.0 * np.sin(0.3 * k), 0.01 * np.cos(0.2 * k), -0.004, 0.001 * (k % 5)]
    return [*commands, 0.1, -0.2, 0.05 * np.sin(k)]


@pytest.mark.parametrize("fmi", VERSIONS)
def test_fast_path_equals_fmpy_s_high_level_calls_bit_for_bit(paths, fmi):
    """PlantFMU's ctypes buffers against fmpy's own setReal/doStep/getReal on the same FMU."""
    params = {"mass": 2.5, "tau_act": 0.01, "z0": 3.0, "thrust0": HOVER, "wz0": 0.1}
    steps = [(_inputs(k), 0.002 * (1 + k % 3)) for k in range(60)]
    plant = CorePlant(paths[fmi], fmi_version=fmi)
    try:
        plant.start(params)
        fast = [plant.outputs()]
        for u, h in steps:
            plant.step(u, h)
            fast.append(plant.outputs())
    finally:
        plant.close()

    md = read_model_description(str(paths[fmi]))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    tmp = tempfile.mkdtemp(prefix="fsigc-test-plant-")
    try:
        cls = FMU3Slave if fmi == 3 else FMU2Slave
        slave = cls(
            guid=md.guid,
            unzipDirectory=extract(str(paths[fmi]), unzipdir=tmp),
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName="independent",
        )
        slave.instantiate()
        set_real = slave.setFloat64 if fmi == 3 else slave.setReal
        get_real = slave.getFloat64 if fmi == 3 else slave.getReal
        set_real([vr[n] for n in params], list(params.values()))
        if fmi == 3:
            slave.enterInitializationMode(startTime=0.0)
        else:
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
        slave.exitInitializationMode()
        y_vr = [vr[n] for n in variables.OUTPUTS]
        slow = [get_real(y_vr)]
        t = 0.0
        for u, h in steps:
            set_real([vr[n] for n in variables.INPUTS], u)
            slave.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            t += h
            slow.append(get_real(y_vr))
        slave.terminate()
        slave.freeInstance()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    np.testing.assert_array_equal(np.array(fast), np.array(slow))


@pytest.mark.parametrize("fmi", VERSIONS)
def test_reference_runs_go_through_the_plant_s_error_guard(paths, fmi):
    m = reference.Manoeuvre(0.01, ((3, (HOVER, 0, 0, 0, 0, 0, 0)),), {"mass": -1.0})
    with pytest.raises(FMUCallError) as info:
        reference.simulate(paths[fmi], m)
    err = info.value
    assert err.function == ("fmi2SetReal" if fmi == 2 else "fmi3SetFloat64")
    assert "the FMU logged: [error]" in str(err) and "parameter mass must be positive" in str(err)
    assert not isinstance(err, SimulationError)
    bad = reference.Manoeuvre(0.01, ((3, (HOVER, 0, 0, 0, 0, 0, 0)),), {"weight": 3.0})
    with pytest.raises(ValueError, match="weight"):
        reference.simulate(paths[fmi], bad)


@pytest.mark.parametrize("fmi", VERSIONS)
def test_the_simulation_plant_raises_simulation_errors_naming_the_call(paths, fmi):
    plant = PlantFMU(paths[fmi], fmi_version=fmi)
    try:
        with pytest.raises(SimulationError, match="parameter Jxx must be positive") as info:
            plant.start({"Jxx": 0.0})
        assert info.value.time == 0.0
        assert info.value.function == ("fmi2SetReal" if fmi == 2 else "fmi3SetFloat64")
        plant.start({"z0": 5.0, "thrust0": HOVER})
        plant.step([HOVER, 0, 0, 0, 0, 0, 0], 0.01)
        with pytest.raises(SimulationError) as info:
            plant.step([HOVER, 0, 0, 0, 1e300, 0, 0], 0.01)  # finite, but the state overflows
        assert info.value.function == f"fmi{fmi}DoStep"
        assert info.value.time == pytest.approx(0.01)
        assert "the state became non-finite" in str(info.value)
        assert isinstance(info.value, SimulationError) and isinstance(info.value, RuntimeError)
    finally:
        plant.close()


def test_fmi_version_none_takes_the_archive_s_and_a_mismatch_is_refused(paths):
    plant = CorePlant(paths[3], fmi_version=None)
    try:
        assert plant.fmi_version == 3
    finally:
        plant.close()
    with pytest.raises(ValueError, match=r"FMI 3\.0 archive"):
        CorePlant(paths[3], fmi_version=2)
    with pytest.raises(ValueError, match="fmi_version must be 2 or 3"):
        CorePlant(paths[2], fmi_version=1)


@pytest.mark.parametrize("fmi", VERSIONS)
def test_each_instance_keeps_its_own_log_after_another_is_gone(paths, fmi):
    """fmpy's FMI 2 logger proxy is process-wide: used per instance, a closed instance's freed
    callback received the next message of any other instance (a crash)."""
    a = PlantFMU(paths[fmi], fmi_version=fmi)
    b = PlantFMU(paths[fmi], fmi_version=fmi)
    try:
        a.start({})
        b.start({})
        b.close()
        del b
        gc.collect()
        with pytest.raises(SimulationError, match="non-finite"):
            a.step([0, 0, 0, 0, 1e300, 0, 0], 0.01)
        assert any("the state became non-finite" in m for m in a.messages)
    finally:
        a.close()


@pytest.mark.parametrize("fmi", VERSIONS)
@pytest.mark.parametrize("tau", [0.0002, 0.0005])
def test_a_lag_faster_than_the_sub_step_stays_finite_and_exact(paths, fmi, tau):
    """The closed loop's pattern (2 ms steps, a new command every step) with tau_act below the
    1 ms RK4 sub-step: the applied thrust is the closed form of the lag after every step."""
    plant = PlantFMU(paths[fmi], fmi_version=fmi)
    rng = np.random.default_rng(3)
    h = 0.002
    try:
        plant.start({"tau_act": tau, "z0": 10.0, "thrust0": HOVER})
        applied = plant.outputs()[16]
        for _ in range(500):
            cmd = HOVER + rng.uniform(-3.0, 3.0)
            plant.step([cmd, *rng.uniform(-0.01, 0.01, 3), 0.0, 0.0, 0.0], h)
            y = plant.outputs()  # raises on any non-finite output
            expected = cmd + (applied - cmd) * np.exp(-h / tau)
            assert y[16] == pytest.approx(expected, rel=1e-12, abs=1e-12)
            applied = y[16]
        assert abs(y[2] - 10.0) < 1.0  # near hover: the commands average to m g
    finally:
        plant.close()


@pytest.mark.parametrize("fmi", VERSIONS)
def test_advance_equals_step_then_outputs_bit_for_bit(paths, fmi):
    """The closed loop's one-call sub-step (inputs written into the ctypes buffer)."""
    params = {"tau_act": 0.01, "z0": 3.0, "thrust0": HOVER, "wx0": 0.2}
    plant = PlantFMU(paths[fmi], fmi_version=fmi)
    try:
        runs = []
        for fast in (False, True):
            plant.start(params)
            rows = [plant.outputs()]
            for k in range(200):
                u, h = _inputs(k), 0.002 * (1 + k % 3)
                if fast:
                    buf = plant.input_buffer
                    for i, x in enumerate(u):
                        buf[i] = x
                    y = plant.advance(h)
                    assert isinstance(y, list) and len(y) == len(variables.OUTPUTS)
                    rows.append(np.array(y))
                else:
                    plant.step(u, h)
                    rows.append(plant.outputs())
            runs.append(np.array(rows))
            assert plant.time == pytest.approx(sum(0.002 * (1 + k % 3) for k in range(200)))
        np.testing.assert_array_equal(runs[1], runs[0])
    finally:
        plant.close()


@pytest.mark.parametrize("fmi", VERSIONS)
def test_advance_raises_the_named_error_of_step(paths, fmi):
    plant = PlantFMU(paths[fmi], fmi_version=fmi)
    try:
        plant.start({"z0": 5.0, "thrust0": HOVER})
        buf = plant.input_buffer
        buf[0] = HOVER
        plant.advance(0.01)
        buf[4] = 1e300  # finite, but the state overflows
        with pytest.raises(SimulationError, match="the state became non-finite") as info:
            plant.advance(0.01)
        assert info.value.function == f"fmi{fmi}DoStep"
        assert info.value.time == pytest.approx(0.01)
        plant.start({"z0": 5.0, "thrust0": HOVER})
        plant.input_buffer[0] = float("nan")  # the FMU refuses a NaN input
        with pytest.raises(SimulationError) as info:
            plant.advance(0.01)
        assert info.value.function == ("fmi2SetReal" if fmi == 2 else "fmi3SetFloat64")
        assert info.value.time == 0.0
    finally:
        plant.close()


def test_stepping_without_a_running_instance_is_a_clean_error(paths):
    plant = PlantFMU(paths[2])
    try:
        with pytest.raises(RuntimeError, match=r"call start\(\) first"):
            plant.advance(0.01)
        plant.start({})
        plant.step([HOVER, 0, 0, 0, 0, 0, 0], 0.01)
        plant.stop()  # the instance is freed: no call may reach it
        for call in (lambda: plant.step([HOVER, 0, 0, 0, 0, 0, 0], 0.01), plant.outputs):
            with pytest.raises(RuntimeError, match="no FMU instance is running"):
                call()
    finally:
        plant.close()
