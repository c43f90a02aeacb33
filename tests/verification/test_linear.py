"""The lifted closed-loop model against the controller itself and against closed forms."""

from __future__ import annotations

from collections import deque
from dataclasses import replace

import numpy as np
import pytest

from fsigc.control.base import Observation
from fsigc.control.registry import ControllerContext, make_controller
from fsigc.paths.analytic import Helix, Line
from verification.errors import NoLinearFormError, VerificationInputError
from verification.linear import LoopModel, delay_form, double_integrator, lifted_loop, loop_model
from verification.monitor import AssumedDelayController, LinearityMonitor

DT = 0.01


def _errors(ref, ctrl, d, x0, n_steps, inertial=False):
    """Fly ``ctrl`` on an exact double integrator with a d-step input FIFO; its errors in FS
    components (inertial ones when ``inertial``)."""
    s0 = ref.sample(0.0)
    fifo = deque(np.array(s0.a, dtype=float) for _ in range(d))
    A, B = double_integrator(DT)
    x = np.array(x0, dtype=float)
    out = []
    for k in range(n_steps):
        t = k * DT
        s = ref.sample(t)
        R = np.eye(3) if inertial else np.asarray(s.R)
        out.append(np.concatenate((R.T @ (x[:3] - s.p), R.T @ (x[3:] - s.v))))
        obs = Observation(t=t, p=x[:3].copy(), v=x[3:].copy(), pending=tuple(fifo), dt=DT)
        fifo.append(np.asarray(ctrl.make_step(obs, ref), dtype=float))
        x = A @ x + B @ fifo.popleft()
    return np.array(out)


def _fs_errors(ref, ctrl, d, x0, n_steps):
    return _errors(ref, ctrl, d, x0, n_steps)


def _response(ref, make, d, delta, n_steps):
    s0 = ref.sample(0.0)
    x0 = np.concatenate((s0.p, s0.v))
    base = _fs_errors(ref, make(), d, x0, n_steps)
    pert = _fs_errors(ref, make(), d, x0 + delta, n_steps)
    return pert - base


@pytest.mark.parametrize(
    ("ref", "observer", "d", "n"),
    [
        (Line(5.0, 30.0, 0.0, 0.0, 0.0, 10.0), 0.0, 5, 5),
        (Helix(10.0, 0.0, 0.5, 10.0), 0.0, 5, 5),
        (Helix(10.0, 0.0, 0.5, 10.0), 3.0, 5, 5),
        (Helix(10.0, 0.0, 0.5, 10.0), 3.0, 8, 5),
        (Helix(10.0, 0.0, 0.5, 10.0), 0.0, 3, 5),
    ],
)
def test_lifted_model_reproduces_the_controllers_perturbation_response(ref, observer, d, n):
    """Perturbed minus nominal run of the real IGC-MPC equals the lifted model's response."""
    ctx = ControllerContext(dt=DT, delay=d * DT)

    def make():
        c = make_controller("igc-mpc", ctx, disturbance_observer=observer)
        return AssumedDelayController(c, n) if n != d else c

    delta = np.array([0.02, -0.01, 0.015, 0.01, 0.02, -0.01])
    n_steps = 150
    got = _response(ref, make, d, delta, n_steps)
    ctrl = make_controller("igc-mpc", ctx, disturbance_observer=observer)
    model = loop_model(ctrl, ref.sample(0.0), ref.sample(DT), d, assumed=n)
    lifted = lifted_loop(model)
    R0 = np.asarray(ref.sample(0.0).R)
    z = np.zeros(lifted.n)
    z[:3], z[3:6] = R0.T @ delta[:3], R0.T @ delta[3:]
    if model.observer:
        z[lifted.slices["vprev"]] = z[3:6]
    pred = []
    for _ in range(n_steps):
        pred.append(z[:6].copy())
        z = lifted.F @ z
    pred = np.array(pred)
    scale = np.abs(got).max()
    assert np.abs(pred - got).max() <= 1e-6 * scale


def test_exact_predictor_spectrum_is_the_lqr_spectrum_plus_zeros():
    """With n = d and no observer the lifted spectrum is eig(DA - DBK) and 3d zeros."""
    ref = Helix(10.0, 0.0, 0.5, 10.0)
    ctrl = make_controller("igc-mpc", ControllerContext(), disturbance_observer=0.0)
    model = loop_model(ctrl, ref.sample(1.0), ref.sample(1.0 + DT), 5)
    F = lifted_loop(model).F
    A, B = double_integrator(DT)
    D = np.kron(np.eye(2), model.Omega)
    ref_eig = np.linalg.eigvals(D @ A - D @ B @ model.K)
    # the characteristic polynomial of F is that of the LQR loop times lambda^(3d)
    char = np.poly(F)
    expect = np.concatenate((np.poly(ref_eig), np.zeros(15)))
    assert np.allclose(char.real, expect.real, atol=1e-9)


def test_delay_form_at_zero_extra_delay_is_the_lifted_loop():
    ref = Line(5.0, 0.0, 0.0, 0.0, 0.0, 10.0)
    ctrl = make_controller("igc-mpc", ControllerContext())
    s = ref.sample(0.0)
    model = loop_model(ctrl, s, s, 6, assumed=5)  # observer on: memory n + 1 = 6
    A0, Ad, _, _, M = delay_form(model)
    assert M == 6
    assert np.allclose(A0 + Ad, lifted_loop(model).F, atol=1e-12)
    # h extra periods: the lifted loop with delay M + h has the same characteristic roots
    h = 3
    big = lifted_loop(model.with_delay(M + h)).spectral_radius()
    n = A0.shape[0]
    lift = np.zeros(((h + 1) * n, (h + 1) * n))
    lift[:n, :n] = A0
    lift[:n, h * n :] = Ad
    lift[n:, :-n] = np.eye(h * n)
    assert abs(np.max(np.abs(np.linalg.eigvals(lift))) - big) < 1e-7


def test_monitor_sees_inactive_constraints_on_a_gentle_path():
    ref = Helix(10.0, 0.0, 0.5, 10.0)
    ctrl = make_controller("igc-mpc", ControllerContext())
    mon = LinearityMonitor(ctrl)
    _fs_errors(ref, ctrl, 5, np.concatenate((ref.sample(0.0).p, ref.sample(0.0).v)), 30)
    assert mon.steps == 30 and mon.inactive == 30


def test_monitor_sees_active_constraints_on_a_violent_path():
    """A 40 m/s^2 centripetal demand exceeds the tilt limit: constraints must be active."""
    ref = Helix(10.0, 0.0, 2.0, 10.0)
    ctrl = make_controller("igc-mpc", ControllerContext())
    mon = LinearityMonitor(ctrl)
    _fs_errors(ref, ctrl, 5, np.concatenate((ref.sample(0.0).p, ref.sample(0.0).v)), 30)
    assert mon.steps == 30 and mon.inactive < 30


def test_monitor_counts_the_compiled_steps_as_the_numpy_ones():
    """Started 2 m off a gentle helix: saturated at first, then linear; the monitor sees the
    same steps whether the cost comes from the compiled kernel or from numpy."""
    ref = Helix(10.0, 0.0, 0.5, 10.0)
    counts = []
    for kernel in ("auto", "numpy"):
        ctrl = make_controller("igc-mpc", ControllerContext(), kernel=kernel)
        mon = LinearityMonitor(ctrl)
        _fs_errors(ref, ctrl, 5, np.concatenate((ref.sample(0.0).p + 2.0, ref.sample(0.0).v)), 60)
        counts.append((ctrl.kernel, mon.steps, mon.inactive, mon.failed))
    (k1, *c1), (k2, *c2) = counts
    assert (k1, k2) == ("compiled", "numpy") and c1 == c2
    assert 0 < c1[1] < c1[0] == 60  # some steps constrained, some not


class _Bangbang:
    """A controller with no linear form (a relay on the along-x error)."""

    name = "bang-bang"

    def reset(self):
        pass

    def make_step(self, obs, reference):
        return np.sign(reference.sample(obs.t).p - obs.p)


def test_bad_inputs_are_named():
    s = Line(5.0, 0.0, 0.0, 0.0, 0.0, 10.0).sample(0.0)
    with pytest.raises(NoLinearFormError, match=r"controller.*no linear form"):
        loop_model(_Bangbang(), s, s, 5)
    mpc = make_controller("igc-mpc", ControllerContext(), use_disturbance_estimate=True)
    with pytest.raises(NoLinearFormError, match="use_disturbance_estimate"):
        loop_model(mpc, s, s, 5)
    with pytest.raises(VerificationInputError, match="dt"):
        loop_model(make_controller("pid", ControllerContext()), s, s, 5)  # period unknown
    with pytest.raises(VerificationInputError, match="delay"):
        LoopModel(DT, -1, 5, np.zeros((3, 6)))
    with pytest.raises(VerificationInputError, match="K"):
        LoopModel(DT, 5, 5, np.zeros((3, 5)))
    ctrl = make_controller("igc-mpc", ControllerContext())
    model = loop_model(ctrl, Helix(10.0, 0.0, 0.5, 10.0).sample(0.0),
                       Helix(10.0, 0.0, 0.5, 10.0).sample(DT), 5)  # fmt: skip
    with pytest.raises(NoLinearFormError, match="Omega"):
        delay_form(model)


def _small_net():
    from fsigc.nn.model import DEFAULT_FEATURES, MLPModel

    rng = np.random.default_rng(3)
    nf = len(DEFAULT_FEATURES)
    return MLPModel(
        weights=[0.3 * rng.standard_normal((6, nf)), 0.3 * rng.standard_normal((3, 6))],
        biases=[0.1 * rng.standard_normal(6), np.zeros(3)], in_mean=np.zeros(nf),
        in_std=5.0 * np.ones(nf), out_mean=np.zeros(3), out_std=np.ones(3),
        box_lo=-100 * np.ones(nf), box_hi=100 * np.ones(nf),
    )  # fmt: skip


def _predict(lifted, R0, delta, n_steps):
    z = np.zeros(lifted.n)
    z[:3], z[3:6] = R0.T @ delta[:3], R0.T @ delta[3:]
    out = []
    for _ in range(n_steps):
        out.append(z[:6].copy())
        z = lifted.F @ z
    return np.array(out)


def test_nn_corrected_gain_reproduces_the_controllers_response():
    """IGC-NNMPC with a small random network on an exact double integrator: the controller
    side of the linear form (the gain of the NN-corrected model) against the real controller.

    The plant here is the double integrator itself, so the lifted model is built with the NN's
    gain and no plant correction; the nominal gain misses the response by far more.
    """
    from fsigc.nn.controller import NNModelCorrection

    net = _small_net()
    ref = Helix(10.0, 0.0, 0.5, 10.0)
    ctx = ControllerContext()

    def make():
        return make_controller("igc-mpc", ctx, disturbance_observer=0.0,
                               model_correction=NNModelCorrection(net))  # fmt: skip

    delta = 1e-3 * np.array([2.0, -1.0, 1.5, 1.0, 2.0, -1.0])
    n_steps = 120
    got = _response(ref, make, 5, delta, n_steps)
    model = loop_model(make(), ref.sample(0.0), ref.sample(DT), 5)
    assert np.abs(model.dB).max() > 1e-4  # the correction does change the model
    R0 = np.asarray(ref.sample(0.0).R)
    ctrl_side = LoopModel(DT, 5, 5, model.K, Omega=model.Omega)
    err = np.abs(_predict(lifted_loop(ctrl_side), R0, delta, n_steps) - got).max()
    K_nom = loop_model(make_controller("igc-mpc", ctx, disturbance_observer=0.0),
                       ref.sample(0.0), ref.sample(DT), 5).K  # fmt: skip
    nominal = LoopModel(DT, 5, 5, K_nom, Omega=model.Omega)
    err_nom = np.abs(_predict(lifted_loop(nominal), R0, delta, n_steps) - got).max()
    assert err < 0.1 * err_nom


def test_nn_loop_with_the_observer_on_the_corrected_model():
    """The IGC-NNMPC default: the own observer against the NN-corrected model (rprev state)."""
    from fsigc.nn.controller import NNModelCorrection

    net = _small_net()
    ref = Helix(10.0, 0.0, 0.5, 10.0)
    ctx = ControllerContext()

    def make(model_kind="corrected"):
        return make_controller("igc-mpc", ctx, disturbance_observer=3.0,
                               disturbance_observer_model=model_kind,
                               model_correction=NNModelCorrection(net))  # fmt: skip

    delta = 1e-3 * np.array([2.0, -1.0, 1.5, 1.0, 2.0, -1.0])
    n_steps = 150
    got = _response(ref, make, 5, delta, n_steps)
    model = loop_model(make(), ref.sample(0.0), ref.sample(DT), 5)
    assert model.observer_corrected
    R0 = np.asarray(ref.sample(0.0).R)
    scale = np.abs(got).max()

    def err(m):
        lifted = lifted_loop(m)
        z = np.zeros(lifted.n)
        z[:3], z[3:6] = R0.T @ delta[:3], R0.T @ delta[3:]
        z[lifted.slices["vprev"]] = z[3:6]
        out = []
        for _ in range(n_steps):
            out.append(z[:6].copy())
            z = lifted.F @ z
        return np.abs(np.array(out) - got).max() / scale

    ctrl_side = replace(model, plant_corrected=False)
    blind = replace(ctrl_side, observer_corrected=False)
    assert err(ctrl_side) < 0.2 * err(blind)


@pytest.mark.parametrize(
    ("name", "ref", "d", "gains"),
    [
        ("pid", Line(5.0, 30.0, 0.0, 0.0, 0.0, 10.0), 5, {}),
        ("pid", Helix(10.0, 0.0, 0.5, 10.0), 5, {"ki": 2.0}),
        ("pid-ff", Helix(10.0, 0.0, 0.5, 10.0), 3, {}),
        ("pid-fs", Helix(10.0, 0.0, 0.5, 10.0), 5, {}),
        ("pid-fs", Helix(10.0, 2.0, 0.5, 10.0), 5,
         {"kp": (10.0, 6.0, 14.0), "kd": (5.0, 4.0, 6.0), "ki": (0.5, 2.0, 0.3)}),
        ("pid-fs", Helix(10.0, 0.0, 0.5, 10.0), 0, {"ki": 1.5}),
    ],
)  # fmt: skip
def test_pid_lifted_model_reproduces_the_controllers_perturbation_response(name, ref, d, gains):
    """Perturbed minus nominal run of the real PID / PID+FS equals the lifted PID loop's."""
    ctx = ControllerContext(dt=DT, delay=d * DT)
    model = loop_model(make_controller(name, ctx, **gains), ref.sample(0.0), ref.sample(DT), d,
                       dt=DT)  # fmt: skip
    # the PID+FS with equal gains per axis is modelled (exactly) in inertial coordinates
    inertial = model.frame == "inertial"
    assert inertial == (name != "pid-fs" or len(gains.get("kp", ())) != 3)
    delta = np.array([0.02, -0.01, 0.015, 0.01, 0.02, -0.01])
    n_steps = 300
    s0 = ref.sample(0.0)
    x0 = np.concatenate((s0.p, s0.v))
    base = _errors(ref, make_controller(name, ctx, **gains), d, x0, n_steps, inertial)
    pert = _errors(ref, make_controller(name, ctx, **gains), d, x0 + delta, n_steps, inertial)
    got = pert - base
    lifted = lifted_loop(model)
    R0 = np.eye(3) if inertial else np.asarray(s0.R)
    pred = _predict(lifted, R0, delta, n_steps)
    assert np.abs(pred - got).max() <= 1e-6 * np.abs(got).max()
    # the integral state matters: without it the response is missed by far more
    no_int = lifted_loop(model.with_gain(np.hstack([model.Kp, model.Kd, 0 * model.Ki])))
    assert np.abs(_predict(no_int, R0, delta, n_steps) - got).max() > 1e-4 * np.abs(got).max()


def test_pid_spectrum_is_that_of_the_scalar_delayed_pid_recursion():
    """Inertial PID with equal gains, delay d: the lifted loop's characteristic polynomial is
    the cube of the one of a single axis written out by hand as a scalar recursion."""
    d = 5
    kp, kd, ki = 10.0, 5.0, 0.5
    ctrl = make_controller("pid", ControllerContext(), kp=kp, kd=kd, ki=ki)
    s = Line(5.0, 0.0, 0.0, 0.0, 0.0, 10.0).sample(0.0)
    F = lifted_loop(loop_model(ctrl, s, s, d, dt=DT)).F
    # one axis: state [p, v, u_{k-1}, ..., u_{k-d}, xi_{k-1}]
    n = 3 + d
    G = np.zeros((n, n))
    G[0, 0], G[0, 1], G[0, 1 + d] = 1.0, DT, 0.5 * DT**2
    G[1, 1], G[1, 1 + d] = 1.0, DT
    G[2, 0], G[2, 1], G[2, -1] = -(kp + ki * DT), -kd, ki  # u_k with xi_k = xi_{k-1} - p dt
    for j in range(1, d):
        G[2 + j, 1 + j] = 1.0
    G[-1, 0], G[-1, -1] = -DT, 1.0
    one = np.poly(G)
    assert np.allclose(np.poly(F), np.convolve(np.convolve(one, one), one), atol=1e-8)


def test_pid_delay_form_matches_the_lifted_loop_at_every_delay():
    ctrl = make_controller("pid", ControllerContext())
    s = Line(5.0, 0.0, 0.0, 0.0, 0.0, 10.0).sample(0.0)
    model = loop_model(ctrl, s, s, 5, dt=DT)
    A0, Ad, _, _, M = delay_form(model)
    assert M == 0
    n = A0.shape[0]
    for h in (0, 1, 5, 9):
        big = lifted_loop(model.with_delay(h)).spectral_radius()
        if h == 0:
            rho = np.max(np.abs(np.linalg.eigvals(A0 + Ad)))
        else:
            lift = np.zeros(((h + 1) * n, (h + 1) * n))
            lift[:n, :n] = A0
            lift[:n, h * n :] = Ad
            lift[n:, :-n] = np.eye(h * n)
            rho = np.max(np.abs(np.linalg.eigvals(lift)))
        assert abs(rho - big) < 1e-7


@pytest.mark.parametrize("name", ["pid", "pid-ff", "pid-fs"])
def test_pid_deterministic_response_is_the_noise_free_run(name):
    """The computed response to the feed-forward deficit is the real PID's error on an exact
    double integrator (noise-free, from the reference); only the reference's O(dt^3) jerk term
    of the position update is not in the model (a few 1e-6 m)."""
    from verification.linear import deterministic_response

    ref = Helix(10.0, 0.0, 0.5, 10.0)
    ctx = ControllerContext()
    s0 = ref.sample(0.0)
    got = _errors(ref, make_controller(name, ctx), 5, np.concatenate((s0.p, s0.v)), 800, True)
    model = loop_model(make_controller(name, ctx), s0, ref.sample(DT), 5, dt=DT)
    _, ep = deterministic_response(model, ref, 8.0)
    assert np.abs(got[:, :3]).max() > 5e-3  # a visible lag (0.27 m without feed-forward)
    assert np.abs(ep - got[:, :3]).max() < 2e-5
    _, wrong = deterministic_response(model.with_delay(4), ref, 8.0)
    assert np.abs(wrong - got[:, :3]).max() > 1e-4


def test_pid_monitor_sees_the_integral_clamp():
    from verification.monitor import make_monitor

    ref = Helix(10.0, 0.0, 0.5, 10.0)
    s0 = ref.sample(0.0)
    x0 = np.concatenate((s0.p, s0.v))
    free = make_controller("pid", ControllerContext())
    mon = make_monitor(free)
    _errors(ref, free, 5, x0 + 0.1, 100, True)
    assert mon.steps == 100 and mon.inactive == 100
    # i_limit below what ki * integral reaches on this lag: the clamp acts
    tight = make_controller("pid", ControllerContext(), ki=5.0, i_limit=0.05)
    mon = make_monitor(tight)
    _errors(ref, tight, 5, x0 + 0.1, 100, True)
    assert mon.steps == 100 and mon.inactive < 100


def test_pid_monitor_sees_the_output_clamp_with_feedforward():
    """The inertial PID clips its whole output, feed-forward included (fsigc.control.pid)."""
    from verification.monitor import make_monitor

    ref = Helix(10.0, 0.0, 0.5, 10.0)
    s0 = ref.sample(0.0)
    x0 = np.concatenate((s0.p, s0.v))
    a_ref = float(np.abs(s0.a).max())
    assert a_ref > 1.0  # the helix needs a real centripetal feed-forward
    for a_max, clamped in ((0.8 * a_ref, True), (10.0 * a_ref, False)):
        ctrl = make_controller("pid-ff", ControllerContext(), a_max=a_max)
        mon = make_monitor(ctrl)
        _errors(ref, ctrl, 5, x0, 100, True)
        assert mon.steps == 100
        assert (mon.inactive < 100) == clamped


def test_nn_loop_at_a_faded_operating_point_is_the_faded_loop():
    """Half-way through the fade band (the reference speed beyond the widened box) the
    linear form carries half the network's correction, and that gain, not the unfaded one,
    is the controller's response."""
    from fsigc.nn.controller import NNModelCorrection
    from fsigc.nn.model import DEFAULT_FEATURES, MLPModel

    net = _small_net()
    ref = Helix(10.0, 0.0, 0.5, 10.0)
    j = DEFAULT_FEATURES.index("speed")
    hi = np.array(net.box_hi)
    lo = np.array(net.box_lo)
    # width 1: weight 1 up to hi + 0.1, 0 from hi + 0.35; the speed half-way, at hi + 0.225
    hi[j] = float(ref.sample(0.0).speed) - 0.225
    lo[j] = hi[j] - 1.0
    faded_net = MLPModel(
        weights=net.weights, biases=net.biases, in_mean=net.in_mean, in_std=net.in_std,
        out_mean=net.out_mean, out_std=net.out_std, box_lo=lo, box_hi=hi,
    )  # fmt: skip
    ctx = ControllerContext()

    def make(policy="fade"):
        corr = NNModelCorrection(faded_net, on_out_of_range=policy)
        return make_controller("igc-mpc", ctx, disturbance_observer=0.0, model_correction=corr)

    model = loop_model(make(), ref.sample(0.0), ref.sample(DT), 5, check_range=False)
    full = loop_model(make("use"), ref.sample(0.0), ref.sample(DT), 5, check_range=False)
    np.testing.assert_allclose(model.info["nn_weight"], 0.5, atol=1e-12)
    np.testing.assert_allclose(model.dB, 0.5 * full.dB, atol=1e-14)
    np.testing.assert_allclose(model.dA, 0.5 * full.dA, atol=1e-14)
    delta = 1e-3 * np.array([2.0, -1.0, 1.5, 1.0, 2.0, -1.0])
    n_steps = 120
    got = _response(ref, make, 5, delta, n_steps)
    R0 = np.asarray(ref.sample(0.0).R)

    def err(m):
        side = LoopModel(DT, 5, 5, m.K, Omega=m.Omega)
        return np.abs(_predict(lifted_loop(side), R0, delta, n_steps) - got).max()

    assert err(model) < 0.1 * err(full)
