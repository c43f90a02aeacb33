"""The co-simulation master: initial state, delay FIFO, disturbance, determinism, errors."""

from __future__ import annotations

import numpy as np
import pytest
from sim_helpers import Scripted

from fsigc.control.pid import PIDController
from fsigc.estimation import GnssSensor
from fsigc.paths import get_reference
from fsigc.simulation import (
    ControllerOutputError,
    KalmanEstimator,
    PassThroughEstimator,
    SimConfig,
    SimLog,
    Simulation,
    SimulationError,
)
from fsigc.simulation.master import _wind_acc

HOVER = Scripted(lambda k, obs: np.zeros(3))


def test_initial_state_is_on_the_reference_with_hover_thrust(run, line_ref):
    res = run(PIDController(), 0.05, plant_params={"mass": 3.0})
    log = res.log
    s0 = line_ref.sample(0.0)
    np.testing.assert_array_equal(log.p[0], s0.p)
    np.testing.assert_array_equal(log.v[0], s0.v)
    np.testing.assert_array_equal(log.q[0], [1.0, 0.0, 0.0, 0.0])
    assert log.thrust[0] == pytest.approx(3.0 * 9.81, rel=1e-12)
    assert log.meta["plant_params"]["mass"] == 3.0


def test_pid_line_flight_is_stable(run):
    log = run(PIDController(), 6.0, seed=3).log
    err = np.linalg.norm(log.e, axis=1)
    assert np.all(np.isfinite(err))
    # 0.5 m/s^2 disturbance and 0.1 m GNSS noise: the error stays at the decimetre level
    assert err.max() < 0.5
    assert np.sqrt(np.mean(err**2)) < 0.2
    # it is the estimator's output the controller saw, not the truth
    assert not np.array_equal(log.p_hat, log.p)
    np.testing.assert_allclose(log.p_hat, log.p, atol=0.3)


@pytest.mark.parametrize("delay_steps", [0, 1, 5])
def test_delay_fifo_applies_commands_exactly_d_steps_late(run, line_ref, delay_steps):
    # distinct, tiny commands so the vehicle barely moves
    ctl = Scripted(lambda k, obs: np.array([1e-3 * (k + 1), -2e-3 * (k + 1), 1e-4 * k]))
    log = run(ctl, 0.3, delay=0.01 * delay_steps, noise_acc=0.0).log
    d = delay_steps
    n = len(log)
    np.testing.assert_array_equal(log.a_applied[d:], log.a_des[: n - d])
    a0 = np.asarray(line_ref.sample(0.0).a)
    np.testing.assert_array_equal(log.a_applied[:d], np.tile(a0, (d, 1)))
    # the controller was told exactly the commands in flight, oldest first
    for k, obs in enumerate(ctl.seen):
        assert len(obs.pending) == d
        for i, cmd in enumerate(obs.pending):
            j = k - d + i  # step that issued it
            want = log.a_des[j] if j >= 0 else a0
            np.testing.assert_array_equal(cmd, want)


def test_delay_not_a_multiple_of_dt_is_rejected():
    with pytest.raises(ValueError, match="delay"):
        SimConfig(dt=0.01, delay=0.015)
    assert SimConfig(dt=0.01, delay=0.05).delay_steps == 5
    assert SimConfig(dt=0.002, delay=0.05).delay_steps == 25


def test_disturbance_std_and_independence(run):
    log = run(HOVER, 8.0, noise_acc=0.5, seed=11).log
    d = log.a_dist
    # 800 samples per axis: the sample std is within ~2.5 % (1 sigma) of 0.5
    np.testing.assert_allclose(d.std(axis=0), 0.5, rtol=0.1)
    np.testing.assert_allclose(d.mean(axis=0), 0.0, atol=0.1)
    c = np.corrcoef(d.T)
    assert np.max(np.abs(c - np.eye(3))) < 0.15
    # held over the control period: one draw per step, no two consecutive steps equal
    assert np.all(np.any(np.diff(d, axis=0) != 0, axis=1))


def test_constant_acceleration_reaches_the_plant(run, line_ref):
    # a_des = 0 but 0.3 m/s^2 pushing north, no drag: v_y grows as 0.3 t and v_x keeps the
    # initial 5 m/s (the attitude loop holds the vehicle level, so nothing else acts on it)
    ref = get_reference("line", speed=5.0, heading=0.0)
    log = run(
        HOVER,
        1.0,
        ref=ref,
        noise_acc=0.0,
        const_acc=(0.0, 0.3, 0.0),
        plant_params={"drag_lin": 0.0, "drag_quad": 0.0},
    ).log
    np.testing.assert_allclose(log.v[:, 1], 0.3 * log.t, atol=1e-9)
    np.testing.assert_allclose(log.p[:, 1], 0.15 * log.t**2, atol=1e-9)
    np.testing.assert_allclose(log.v[:, 0], 5.0, atol=1e-9)
    np.testing.assert_allclose(log.a_dist, np.tile([0.0, 0.3, 0.0], (len(log), 1)))


def test_wind_acceleration_formula():
    c1, c2, m = 0.05, 0.01, 2.5
    w = np.array([4.0, -3.0, 0.0])  # |w| = 5
    # at rest the wind pushes with the drag of the air speed -w
    np.testing.assert_allclose(_wind_acc(np.zeros(3), w, c1, c2, m), (c1 + c2 * 5.0) * w / m)
    # moving with the air: the wind cancels the plant's own drag exactly
    np.testing.assert_allclose(_wind_acc(w, w, c1, c2, m), (c1 + c2 * 5.0) * w / m)
    # a general point, v neither 0 nor the wind, by hand: v = (3, 0, 4), |v| = 5, wind
    # (3, -6, -4), so the air speed is v - w = (0, 6, 8), |v - w| = 10;
    # drag on the air speed  -(0.05 + 0.01 * 10) * (0, 6, 8) = (0, -0.9, -1.2),
    # minus the plant's own  -(0.05 + 0.01 * 5) * (3, 0, 4) = -(0.3, 0, 0.4),
    # together (0.3, -0.9, -0.8) N; over m = 2.5 kg: (0.12, -0.36, -0.32) m/s^2
    got = _wind_acc(np.array([3.0, 0.0, 4.0]), np.array([3.0, -6.0, -4.0]), c1, c2, m)
    np.testing.assert_allclose(got, [0.12, -0.36, -0.32], rtol=1e-12)


def test_same_seed_same_log_bit_for_bit_other_seed_differs(run):
    a = run(PIDController(), 1.5, seed=7).log
    b = run(PIDController(), 1.5, seed=7).log
    c = run(PIDController(), 1.5, seed=8).log
    assert a.equals(b)
    assert not a.equals(c)
    assert not np.array_equal(a.a_dist, c.a_dist)
    assert not np.array_equal(a.z, c.z, equal_nan=True)


def test_true_state_flag_gives_the_truth(run):
    log = run(PIDController(), 0.5, true_state=True).log
    np.testing.assert_array_equal(log.p_hat, log.p)
    np.testing.assert_array_equal(log.v_hat, log.v)
    assert log.meta["estimator"] == "true-state"


def test_fmi3_gives_the_same_run_as_fmi2(run, line_ref):
    a = run(PIDController(), 1.0, seed=5).log
    cfg = SimConfig(seed=5, fmi_version=3)
    sim = Simulation(line_ref, PIDController(), cfg)
    try:
        b = sim.run(1.0).log
    finally:
        sim.plant.close()
    assert a.equals(b)


def test_sensor_gaps_are_predicted_over(run):
    # position at 10 Hz only, velocity every step; plus 30 % dropouts
    log = run(
        PIDController(),
        2.0,
        sensor={"pos_rate_hz": 10.0, "dropout_prob": 0.3},
        seed=4,
    ).log
    assert np.isnan(log.z[:, 0]).mean() > 0.85
    assert np.all(np.isfinite(log.p_hat)) and np.all(np.isfinite(log.a_des))
    assert np.abs(log.p_hat - log.p).max() < 0.5
    # the pass-through estimator predicts over the gaps with the applied command
    log2 = run(
        PIDController(),
        2.0,
        sensor={"pos_rate_hz": 10.0},
        estimator=PassThroughEstimator(),
        seed=4,
    ).log
    gap = np.isnan(log2.z[:, 0])
    gap[0] = False
    k = np.flatnonzero(gap)
    k = k[k > 0]
    dt = 0.01
    pred = log2.p_hat[k - 1] + log2.v_hat[k - 1] * dt + 0.5 * dt**2 * log2.a_applied[k - 1]
    np.testing.assert_allclose(log2.p_hat[k], pred, atol=1e-12)


class _BlindSensor:
    def measure(self, t, p, v):
        return np.full(6, np.nan)


@pytest.mark.parametrize("estimator", [None, PassThroughEstimator()])
def test_all_samples_missing_still_runs(run, estimator):
    kw = {} if estimator is None else {"estimator": estimator}
    log = run(PIDController(), 1.0, sensor_model=_BlindSensor(), noise_acc=0.0, **kw).log
    assert np.all(np.isnan(log.z))
    assert np.all(np.isfinite(log.p_hat)) and np.all(np.isfinite(log.a_des))
    # dead reckoning on the applied commands from the known start: close to the truth for 1 s
    assert np.abs(log.p_hat - log.p).max() < 0.2


def test_fmu_error_mid_run_keeps_the_partial_log(run, tmp_path):
    def nan_thrust_after_half_a_second(t, u):
        if t >= 0.5 - 1e-12:
            u = u.copy()
            u[0] = np.nan
        return u

    path = tmp_path / "log.csv"
    with pytest.raises(SimulationError, match="fmi2SetReal") as info:
        run(PIDController(), 2.0, fault_hook=nan_thrust_after_half_a_second, log_path=path)
    err = info.value
    assert err.function == "fmi2SetReal"
    assert err.time == pytest.approx(0.5)
    assert len(err.log) == 50
    written = SimLog.from_csv(path)
    assert written.equals(err.log)


def test_fmu_state_blow_up_is_a_named_error(run):
    def huge_push(t, u):
        u = u.copy()
        if t >= 0.2 - 1e-12:
            u[4] = 1e308
        return u

    with pytest.raises(SimulationError, match="fmi2DoStep") as info:
        run(PIDController(), 1.0, fault_hook=huge_push)
    assert info.value.time == pytest.approx(0.2)
    assert len(info.value.log) == 20


def test_invalid_plant_parameter_is_refused_by_the_fmu_before_the_flight(run):
    from fsigc.fmu.plant import PlantParameterError

    with pytest.raises(PlantParameterError, match="parameter mass must be positive"):
        run(PIDController(), 0.1, plant_params={"mass": -1.0})


def test_non_finite_controller_output_is_a_named_error(run):
    bad = Scripted(lambda k, obs: np.array([0.0, np.nan, 0.0]) if k == 7 else np.zeros(3))
    with pytest.raises(ControllerOutputError, match="a_des") as info:
        run(bad, 1.0)
    assert info.value.time == pytest.approx(0.07)
    assert len(info.value.log) == 7
    wrong_shape = Scripted(lambda k, obs: np.zeros(2))
    with pytest.raises(ValueError, match="shape"):
        run(wrong_shape, 0.1)


@pytest.mark.parametrize(
    ("field", "kwargs"),
    [
        ("dt", {"dt": 0.0}),
        ("dt", {"dt": -0.01}),
        ("substeps", {"substeps": 0}),
        ("noise_acc", {"noise_acc": -1.0}),
        ("plant_params", {"plant_params": {"weight": 3.0}}),
        ("wind", {"wind": (1.0, 2.0)}),
        ("seed", {"seed": -1}),
        ("fmi_version", {"fmi_version": 1}),
    ],
)
def test_bad_config_names_the_field(field, kwargs):
    with pytest.raises(ValueError, match=field):
        SimConfig(**kwargs)


@pytest.mark.parametrize("duration", [0.0, -1.0, float("nan"), 0.001])
def test_bad_duration(run, duration):
    with pytest.raises(ValueError, match="duration"):
        run(PIDController(), duration)


def test_pid_on_the_sinusoid_matches_linear_closed_loop_theory(run):
    # Without feed-forward the paper's PID lags the x = 50 sin(0.5 t) reference; with drag off
    # and the true state the x error is the linear closed loop's response,
    # |E(jw)| = 50 / |1 + P(jw) C(jw)|, P = e^{-0.05 s} / (s^2 (0.063 s + 1)), C = PID.
    ref = get_reference("sinusoid")
    w = 0.5
    s = 1j * w
    P = np.exp(-0.05 * s) / (s * s * (0.063 * s + 1))
    C = 10 + 0.5 / s + 5 * s
    want = 50 / abs(1 + P * C)
    log = run(
        PIDController(),
        20.0,
        ref=ref,
        true_state=True,
        noise_acc=0.0,
        plant_params={"drag_lin": 0.0, "drag_quad": 0.0},
    ).log
    k = log.t >= 8.0
    t, ex = log.t[k], log.e[k, 0]
    X = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones(len(t))])
    c, *_ = np.linalg.lstsq(X, ex, rcond=None)
    amp = np.hypot(c[0], c[1])
    assert amp == pytest.approx(want, rel=0.03)
    assert np.std(ex - X @ c) < 0.05 * amp
    # with feed-forward the same loop tracks far better
    log_ff = run(
        PIDController(feedforward=True),
        20.0,
        ref=ref,
        true_state=True,
        noise_acc=0.0,
        plant_params={"drag_lin": 0.0, "drag_quad": 0.0},
    ).log
    assert np.abs(log_ff.e[k, 0]).max() < 0.25 * amp


def test_simulate_helper_equals_the_simulation_object(run, plant2, line_ref):
    from fsigc.simulation import simulate

    a = simulate(line_ref, PIDController(), 0.5, seed=9, noise_acc=0.2, fmu=plant2).log
    b = run(PIDController(), 0.5, seed=9, noise_acc=0.2).log
    assert a.equals(b)
    assert a.meta["noise_acc"] == 0.2


def test_controller_exception_keeps_the_partial_log(run):
    def law(k, obs):
        if k == 12:
            raise ZeroDivisionError("solver blew up")
        return np.zeros(3)

    with pytest.raises(SimulationError, match=r"controller\.make_step") as info:
        run(Scripted(law), 1.0)
    assert isinstance(info.value.__cause__, ZeroDivisionError)
    assert len(info.value.log) == 12


# -- a supplied sensor: reset per run, errors with the partial log, the filter's noise levels


class _ReplayableSensor:
    """A GnssSensor whose reset() also restarts its random source (fixed seed)."""

    def __init__(self, seed, **kw):
        self.seed, self.kw = seed, kw
        self.resets = 0
        self.reset()

    def reset(self):
        self.resets += 1
        self._s = GnssSensor(**self.kw, rng=self.seed)

    def measure(self, t, p, v):
        return self._s.measure(t, p, v)


def test_the_same_simulation_runs_twice_with_a_supplied_sensor(plant2, line_ref):
    sensor = _ReplayableSensor(3, pos_rate_hz=10.0)
    sim = Simulation(line_ref, PIDController(), SimConfig(seed=2), fmu=plant2, sensor=sensor)
    a = sim.run(0.6).log
    b = sim.run(0.6).log  # used to fail: the sensor's clock was left at the end of run 1
    assert sensor.resets == 3  # construction + one per run
    assert a.equals(b)
    # reset restarts the sample schedule: the first step has a position sample in both runs
    assert np.all(np.isfinite(b.z[0]))
    # a plain GnssSensor keeps its generator running across runs: a new run, new noise draws
    gnss = GnssSensor(rng=4)
    sim2 = Simulation(line_ref, PIDController(), SimConfig(seed=2), fmu=plant2, sensor=gnss)
    c, d = sim2.run(0.3).log, sim2.run(0.3).log
    assert len(c) == len(d) == 30
    assert not np.array_equal(c.z, d.z)
    np.testing.assert_allclose(d.z[:, :3], d.p, atol=0.6)  # still measuring the vehicle


def test_the_same_simulation_runs_twice_with_the_default_sensor(plant2, line_ref):
    sim = Simulation(line_ref, PIDController(), SimConfig(seed=6), fmu=plant2)
    assert sim.run(0.5).log.equals(sim.run(0.5).log)


class _FailingSensor:
    def __init__(self, t_fail):
        self.t_fail = t_fail

    def measure(self, t, p, v):
        if t >= self.t_fail - 1e-12:
            raise OSError("GNSS receiver unplugged")
        return np.concatenate([p, v])


def test_sensor_exception_keeps_the_partial_log(run, tmp_path):
    path = tmp_path / "log.csv"
    with pytest.raises(SimulationError, match=r"sensor\.measure.*unplugged") as info:
        run(PIDController(), 1.0, sensor_model=_FailingSensor(0.3), log_path=path)
    err = info.value
    assert err.function == "sensor.measure"
    assert err.time == pytest.approx(0.3)
    assert isinstance(err.__cause__, OSError)
    assert len(err.log) == 30
    assert SimLog.from_csv(path).equals(err.log)


class _ShortSensor:
    def measure(self, t, p, v):
        return p  # position only: shape (3,)


def test_sensor_output_of_the_wrong_shape_is_a_named_error(run):
    with pytest.raises(SimulationError, match=r"sensor\.measure.*shape \(3,\)") as info:
        run(PIDController(), 0.2, sensor_model=_ShortSensor())
    assert info.value.time == 0.0
    assert len(info.value.log) == 0


def test_fault_hook_exception_keeps_the_partial_log(run):
    def hook(t, u):
        if t >= 0.25 - 1e-12:
            raise KeyError("actuator table")
        return u

    with pytest.raises(SimulationError, match=r"fault_hook.*actuator table") as info:
        run(PIDController(), 1.0, fault_hook=hook)
    err = info.value
    assert err.function == "fault_hook"
    assert err.time == pytest.approx(0.25)
    assert isinstance(err.__cause__, KeyError)
    assert len(err.log) == 25


def _replay_kalman(log, **stds):
    """The filter block run by hand on the logged measurements and applied commands."""
    est = KalmanEstimator(0.01, **stds)
    est.reset(0.0, log.p[0], log.v[0])
    out = []
    for k in range(len(log)):
        u = log.a_ref[0] if k == 0 else log.a_applied[k - 1]  # before t = 0: a_ref(0)
        out.append(est.step(log.t[k], log.z[k], u).p)
    return np.array(out)


def test_default_filter_takes_the_noise_levels_of_the_supplied_sensor(plant2, line_ref):
    sensor = GnssSensor(pos_std=0.4, vel_std=0.03, rng=8)
    # config.sensor says otherwise: the sensor actually used wins
    cfg = SimConfig(seed=1, sensor={"pos_std": 0.1, "vel_std": 0.1})
    sim = Simulation(line_ref, PIDController(), cfg, fmu=plant2, sensor=sensor)
    assert sim.estimator.options == {"pos_std": 0.4, "vel_std": 0.03}
    log = sim.run(1.0).log
    np.testing.assert_array_equal(log.p_hat, _replay_kalman(log, pos_std=0.4, vel_std=0.03))
    assert not np.array_equal(log.p_hat, _replay_kalman(log, pos_std=0.1, vel_std=0.1))


class _StdOnlySensor:
    std = np.array([0.2, 0.3, 0.25, 0.05, 0.05, 0.04])

    def measure(self, t, p, v):
        return np.concatenate([p, v])


def test_default_filter_noise_from_a_std_attribute_or_the_config(plant2, line_ref):
    sim = Simulation(line_ref, PIDController(), fmu=plant2, sensor=_StdOnlySensor())
    assert sim.estimator.options == {"pos_std": 0.3, "vel_std": 0.05}  # largest per channel
    # a sensor stating no noise level: config.sensor's, as for the default sensor
    cfg = SimConfig(sensor={"pos_std": 0.7})
    sim = Simulation(line_ref, PIDController(), cfg, fmu=plant2, sensor=_FailingSensor(9.0))
    assert sim.estimator.options == {"pos_std": 0.7, "vel_std": 0.1}
    sim = Simulation(line_ref, PIDController(), cfg, fmu=plant2)
    assert sim.estimator.options == {"pos_std": 0.7, "vel_std": 0.1}
    bad = _StdOnlySensor()
    bad.std = np.zeros(3)
    with pytest.raises(ValueError, match=r"sensor\.std"):
        Simulation(line_ref, PIDController(), fmu=plant2, sensor=bad)


class _BreakingReference:
    """A reference that fails from t = 0.3 s on, and whose vectorised sampling always fails."""

    def __init__(self, inner):
        self.inner = inner

    def sample(self, t):
        if t >= 0.3:
            raise RuntimeError("reference lost")
        return self.inner.sample(t)

    def sample_many(self, ts):
        raise RuntimeError("reference lost")

    def project(self, p, t_hint=None):
        return self.inner.project(p, t_hint=t_hint)


def test_a_reference_that_fails_again_still_leaves_the_partial_log(run, line_ref):
    with pytest.raises(SimulationError, match=r"controller\.make_step") as info:
        run(PIDController(), 1.0, ref=_BreakingReference(line_ref))
    log = info.value.log
    assert len(log) == 30  # the steps before t = 0.3 s, with the plant's own columns
    assert np.isfinite(log["p"]).all() and np.isfinite(log["a_des"]).all()
    assert np.isnan(log["p_ref"]).all()  # what could not be sampled is marked, not invented
    assert "reference lost" in log.meta["reference_error"]
    assert any("reference columns are NaN" in n for n in info.value.__notes__)
