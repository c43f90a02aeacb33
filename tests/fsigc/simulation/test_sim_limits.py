"""Runs the master refuses up front: too long, a delay beyond the run, bad plant parameters."""

from __future__ import annotations

import numpy as np
import pytest

from fsigc.control.pid import PIDController
from fsigc.fmu.plant import PlantParameterError
from fsigc.simulation import SimConfig, Simulation
from fsigc.simulation.master import MAX_STEPS


@pytest.mark.parametrize("delay", [1e9, (MAX_STEPS + 1) * 0.01])
def test_a_delay_of_more_than_max_steps_periods_is_refused(delay):
    with pytest.raises(ValueError, match="delay"):
        SimConfig(dt=0.01, delay=delay)
    assert SimConfig(dt=0.01, delay=MAX_STEPS * 0.01).delay_steps == MAX_STEPS


@pytest.mark.parametrize("duration", [float("inf"), float("nan"), 0.0, -1.0, 1e12])
def test_bad_durations_are_refused(plant2, line_ref, duration):
    sim = Simulation(line_ref, PIDController(), SimConfig(), fmu=plant2)
    with pytest.raises(ValueError, match="duration"):
        sim.run(duration)


def test_the_longest_run_is_max_steps_periods(plant2, line_ref):
    sim = Simulation(line_ref, PIDController(), SimConfig(dt=0.01), fmu=plant2)
    with pytest.raises(ValueError, match="MAX_STEPS"):
        sim.run((MAX_STEPS + 1) * 0.01)


def test_a_delay_longer_than_the_run_is_refused(plant2, line_ref, tmp_path):
    sim = Simulation(line_ref, PIDController(), SimConfig(delay=0.5), fmu=plant2)
    with pytest.raises(ValueError, match="delay"):
        sim.run(0.2, log_path=tmp_path / "log.csv")
    assert not (tmp_path / "log.csv").exists()
    # a delay equal to the run is allowed: every applied command is the initial a_ref(0)
    log = sim.run(0.5).log
    assert len(log) == 50
    np.testing.assert_array_equal(log.a_applied, np.tile(log.a_applied[0], (50, 1)))


@pytest.mark.parametrize(
    ("params", "field"),
    [
        ({"mass": 0.0}, "mass"),
        ({"mass": -2.0}, "mass"),
        ({"tau_act": -1.0}, "tau_act"),
        ({"h_max": 0.0}, "h_max"),
        ({"thrust_min": 30.0, "thrust_max": 20.0}, "thrust_min"),
    ],
)
def test_plant_parameters_the_fmu_refuses_fail_before_the_flight(
    plant2, line_ref, tmp_path, params, field
):
    sim = Simulation(line_ref, PIDController(), SimConfig(plant_params=params), fmu=plant2)
    with pytest.raises(PlantParameterError, match=field) as info:
        sim.run(0.1, log_path=tmp_path / "log.csv")
    assert isinstance(info.value, ValueError)
    assert field in info.value.names
    assert not (tmp_path / "log.csv").exists()  # nothing flown, nothing written


@pytest.mark.parametrize("value", [float("nan"), float("inf"), "3"])
def test_non_finite_or_non_numeric_plant_parameters_are_refused_by_the_config(value):
    with pytest.raises(ValueError, match="mass"):
        SimConfig(plant_params={"mass": value})


def test_check_parameters_accepts_valid_values_and_names_unknown_ones(plant2):
    plant2.check_parameters({"mass": 3.0, "tau_act": 0.0, "drag_quad": 0.02})
    with pytest.raises(PlantParameterError, match="weight") as info:
        plant2.check_parameters({"weight": 1.0})
    assert info.value.names == ["weight"]
    with pytest.raises(PlantParameterError, match="finite"):
        plant2.check_parameters({"Jxx": float("nan")})


def test_an_interrupt_mid_run_keeps_the_complete_steps(plant2, line_ref, tmp_path):
    from sim_helpers import Scripted

    from fsigc.simulation import SimLog

    def law(k, obs):
        if k == 7:
            raise KeyboardInterrupt
        return np.zeros(3)

    sim = Simulation(line_ref, Scripted(law), SimConfig(), fmu=plant2)
    with pytest.raises(KeyboardInterrupt) as info:
        sim.run(1.0, log_path=tmp_path / "log.csv")
    assert len(info.value.log) == 7
    saved = SimLog.from_csv(tmp_path / "log.csv")
    np.testing.assert_array_equal(saved.t, np.arange(7) * 0.01)
    np.testing.assert_array_equal(saved.p, info.value.log.p)
