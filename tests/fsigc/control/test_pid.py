"""PID and PID+FS controllers against hand computations, and the controller registry."""

from __future__ import annotations

import numpy as np
import pytest

from fsigc.control.base import Controller, Observation
from fsigc.control.pid import PIDController, PIDFSController
from fsigc.control.registry import (
    ControllerContext,
    available_controllers,
    make_controller,
    register_controller,
)
from fsigc.paths import get_reference


def _obs(t, p, v, dt=0.01):
    return Observation(t=t, p=np.asarray(p, float), v=np.asarray(v, float), dt=dt)


def test_pid_is_the_papers_law_without_feedforward():
    ref = get_reference("sinusoid")
    ctl = PIDController()
    assert isinstance(ctl, Controller)
    rng = np.random.default_rng(0)
    integ = np.zeros(3)
    for k in range(20):
        t = 0.3 + 0.01 * k
        s = ref.sample(t)
        p = s.p + rng.normal(0, 0.05, 3)
        v = s.v + rng.normal(0, 0.1, 3)
        a = ctl.make_step(_obs(t, p, v), ref)
        e, de = s.p - p, s.v - v
        integ += e * 0.01
        np.testing.assert_allclose(a, 10 * e + 0.5 * integ + 5 * de, rtol=1e-12, atol=1e-12)


def test_pid_feedforward_adds_reference_acceleration():
    ref = get_reference("figure8")
    t = 4.2
    s = ref.sample(t)
    on = PIDController(feedforward=True).make_step(_obs(t, s.p, s.v), ref)
    np.testing.assert_allclose(on, s.a, atol=1e-12)
    off = PIDController().make_step(_obs(t, s.p, s.v), ref)
    np.testing.assert_allclose(off, 0.0, atol=1e-12)


def test_pid_anti_windup_clamps_the_integral_term():
    ref = get_reference("line", speed=5.0)
    ctl = PIDController(kp=0.0, kd=0.0, ki=0.5, i_limit=2.0)
    # a constant 3 m position error for 10 s would integrate to 0.5 * 30 = 15 m/s^2
    for k in range(1000):
        t = 0.01 * k
        s = ref.sample(t)
        a = ctl.make_step(_obs(t, s.p - np.array([0.0, 3.0, 0.0]), s.v), ref)
    np.testing.assert_allclose(a, [0.0, 2.0, 0.0], atol=1e-12)
    # it unwinds as soon as the error changes sign: not stuck at the clamp
    s = ref.sample(10.0)
    a2 = ctl.make_step(_obs(10.0, s.p + np.array([0.0, 3.0, 0.0]), s.v), ref)
    assert a2[1] == pytest.approx(2.0 - 0.5 * 3.0 * 0.01)
    # output clamp with conditional integration
    ctl2 = PIDController(kp=10.0, kd=0.0, ki=0.5, a_max=5.0, i_limit=None)
    for k in range(100):
        s = ref.sample(0.01 * k)
        a = ctl2.make_step(_obs(0.01 * k, s.p - np.array([0.0, 3.0, 0.0]), s.v), ref)
    assert a[1] == 5.0
    np.testing.assert_allclose(ctl2.integral, 0.0)  # it never integrated while saturated
    ctl2.reset()
    np.testing.assert_array_equal(ctl2.integral, 0.0)


@pytest.mark.parametrize(("name", "t"), [("sinusoid", 2.1), ("figure8", 7.3), ("helix", 3.0)])
def test_pid_fs_on_the_reference_reproduces_its_acceleration(name, t):
    # on r(t) with velocity r'(t) the FS feed-forward V' T + kappa V^2 N must equal r''(t)
    ref = get_reference(name)
    s = ref.sample(t)
    a = PIDFSController().make_step(_obs(t, s.p, s.v), ref)
    np.testing.assert_allclose(a, s.a, atol=1e-6 * max(1.0, np.linalg.norm(s.a)))


def test_pid_fs_errors_are_the_timed_errors_in_the_frame():
    ref = get_reference("figure8")
    t = 5.0
    s = ref.sample(t)
    delta_t, delta_n, delta_b = 0.2, 0.4, -0.3
    p = s.p + delta_t * s.T + delta_n * s.N + delta_b * s.B
    v = s.v + 0.1 * s.N
    ctl = PIDFSController(ki=0.0)
    e, de, st = ctl.fs_errors(_obs(t, p, v), ref)
    assert st.t == t
    np.testing.assert_allclose(e, [-delta_t, -delta_n, -delta_b], atol=1e-12)
    np.testing.assert_allclose(de, [0.0, -0.1, 0.0], atol=1e-12)
    a = ctl.make_step(_obs(t, p, v), ref)
    R = s.R
    want = R @ (10 * e + 5 * de) + (s.a @ s.T) * R[:, 0] + s.kappa * s.ds**2 * R[:, 1]
    np.testing.assert_allclose(a, want, atol=1e-9)


def test_pid_fs_is_not_fooled_by_the_figure_eight_crossing():
    # the figure-eight starts on its self-crossing: an estimate a few cm towards the other
    # branch must not read as a lap of along-track error (a projection would jump branches)
    ref = get_reference("figure8")
    s = ref.sample(0.0)
    other = ref.sample(0.5 * ref.duration)  # the same point on the other branch
    assert np.linalg.norm(other.p - s.p) < 1e-9
    p = s.p + 0.05 * other.T  # on the other branch, 5 cm off this one
    a = PIDFSController().make_step(_obs(0.0, p, s.v), ref)
    offset = np.linalg.norm(p - s.p)
    assert np.linalg.norm(a - s.a) < 1.01 * 10.0 * offset  # Kp times the small offset, no more


def test_gains_are_validated():
    with pytest.raises(ValueError, match="kp"):
        PIDController(kp=-1.0)
    with pytest.raises(ValueError, match="kd"):
        PIDFSController(kd=[1.0, np.nan, 1.0])
    with pytest.raises(ValueError, match="i_limit"):
        PIDController(i_limit=0.0)


def test_registry_names_and_errors():
    names = available_controllers()
    assert {"pid", "pid-fs", "pid-ff"} <= set(names)
    assert isinstance(make_controller("pid"), PIDController)
    assert make_controller("pid-ff").feedforward is True
    fs = make_controller("pid-fs", ControllerContext(dt=0.02, delay=0.04), kp=3.0)
    assert isinstance(fs, PIDFSController)
    with pytest.raises(ValueError, match="pid-fs"):  # lists the valid names
        make_controller("lqr")
    register_controller("test-lazy", "fsigc.control.pid:PIDController")
    try:
        with pytest.raises(TypeError):  # the lazy factory is called with the context
            make_controller("test-lazy")
        register_controller("test-lazy", lambda ctx, **kw: PIDController(kp=ctx.dt * 100))
        assert make_controller("test-lazy", ControllerContext(dt=0.05))._core.kp[0] == 5.0
    finally:
        from fsigc.control import registry

        registry._FACTORIES.pop("test-lazy", None)
    assert ControllerContext(dt=0.01, delay=0.05).delay_steps == 5


def _array_law(state, kp, ki, kd, i_limit, a_max, e, de, ff, dt):
    """The module's documented law in NumPy arrays (the original implementation's form)."""
    trial = state + e * dt
    i_term = ki * trial
    if i_limit is not None:
        i_term = np.clip(i_term, -i_limit, i_limit)
    a = kp * e + kd * de + i_term + ff
    if a_max is not None:
        winding = (np.abs(a) > a_max) & (np.sign(e) == np.sign(a))
        trial = np.where(winding, state, trial)
        a = np.clip(a, -a_max, a_max)
    if i_limit is not None:
        with np.errstate(divide="ignore"):
            lim = np.where(ki > 0, i_limit / ki, np.inf)
        trial = np.clip(trial, -lim, lim)
    return a, trial


@pytest.mark.parametrize(("i_limit", "a_max"), [(2.0, None), (None, 4.0), (0.3, 3.0), (None, None)])
def test_the_float_law_is_the_array_law_bit_for_bit(i_limit, a_max):
    """With the clamps and conditional integration active on some axes and steps."""
    kp, ki, kd = np.array([10.0, 4.0, 0.0]), np.array([0.5, 0.0, 2.0]), np.array([5.0, 1.0, 3.0])
    ctl = PIDController(kp=kp, ki=ki, kd=kd, i_limit=i_limit, a_max=a_max, feedforward=True)
    ref = get_reference("figure8")
    rng = np.random.default_rng(5)
    state = np.zeros(3)
    for k in range(400):
        t = 0.01 * k
        s = ref.sample(t)
        p = s.p + rng.normal(0, 0.5, 3) * (1 + (k // 100))
        v = s.v + rng.normal(0, 0.5, 3)
        a = ctl.make_step(_obs(t, p, v), ref)
        want, state = _array_law(
            state, kp, ki, kd, i_limit, a_max, s.p - p, s.v - v, np.asarray(s.a), 0.01
        )
        np.testing.assert_array_equal(a, want)
        np.testing.assert_array_equal(ctl.integral, state)


def test_pid_rejects_a_position_of_the_wrong_shape():
    ref = get_reference("line", speed=5.0)
    with pytest.raises(ValueError, match=r"obs\.p must have shape \(3,\)"):
        PIDController().make_step(_obs(0.0, [0.0, 0.0], [0.0, 0.0, 0.0]), ref)


def test_gains_are_read_only_copies_of_the_tuning():
    from fsigc.control.pid import PIDController, PIDFSController

    for cls in (PIDController, PIDFSController):
        ctrl = cls(kp=(1.0, 2.0, 3.0), ki=0.25, kd=4.0, i_limit=1.5, a_max=7.0)
        g = ctrl.gains
        np.testing.assert_array_equal(g.kp, [1.0, 2.0, 3.0])
        np.testing.assert_array_equal(g.ki, [0.25, 0.25, 0.25])
        np.testing.assert_array_equal(g.kd, [4.0, 4.0, 4.0])
        assert (g.i_limit, g.a_max) == (1.5, 7.0)
        g.kp[0] = 99.0  # a copy: the controller keeps its tuning
        assert ctrl.gains.kp[0] == 1.0
        assert ctrl.integral.shape == (3,)
