"""Lifted states rebuilt from a log follow the lifted model; V decreases outside the set."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

from fsigc.control.base import Observation
from fsigc.control.registry import ControllerContext, make_controller
from fsigc.paths.analytic import Helix
from verification.linear import double_integrator, lifted_loop, loop_model
from verification.lyapunov import lifted_states, lyapunov_trace

DT = 0.01


def _log(ref, ctrl, d, x0, n):
    """A noise-free run on an exact double integrator, as a log mapping."""
    fifo = deque(np.array(ref.sample(0.0).a, dtype=float) for _ in range(d))
    A, B = double_integrator(DT)
    x = np.array(x0, dtype=float)
    cols = {k: [] for k in ("t", "p", "v", "p_hat", "v_hat", "a_des", "a_applied")}
    for k in range(n):
        t = k * DT
        obs = Observation(t=t, p=x[:3].copy(), v=x[3:].copy(), pending=tuple(fifo), dt=DT)
        a = np.asarray(ctrl.make_step(obs, ref), dtype=float)
        fifo.append(a)
        app = fifo.popleft()
        for key, val in (("t", t), ("p", x[:3]), ("v", x[3:]), ("p_hat", x[:3]),
                         ("v_hat", x[3:]), ("a_des", a), ("a_applied", app)):  # fmt: skip
            cols[key].append(np.array(val, dtype=float))
        x = A @ x + B @ app
    return {k: np.array(v) for k, v in cols.items()}


@pytest.mark.parametrize("observer", [0.0, 3.0])
def test_rebuilt_states_follow_the_lifted_model(observer):
    ref = Helix(10.0, 0.0, 0.5, 10.0)
    ctx = ControllerContext()
    ctrl = make_controller("igc-mpc", ctx, disturbance_observer=observer)
    s0 = ref.sample(0.0)
    x0 = np.concatenate((s0.p, s0.v)) + np.array([0.3, -0.2, 0.1, 0.2, 0.1, -0.3])
    log = _log(ref, ctrl, 5, x0, 200)
    model = loop_model(make_controller("igc-mpc", ctx, disturbance_observer=observer),
                       ref.sample(0.0), ref.sample(DT), 5)  # fmt: skip
    lifted = lifted_loop(model)
    z = lifted_states(log, ref, model, lifted)
    ok = np.all(np.isfinite(z[:-1]), axis=1) & np.all(np.isfinite(z[1:]), axis=1)
    assert ok.sum() > 150
    pred = z[:-1][ok] @ lifted.F.T
    resid = np.abs(pred - z[1:][ok]).max()
    # what remains is the loop's affine reference term (a few 1e-6 m/s^2 in the new command,
    # the same with and without the 0.3 m perturbation); a wrong plant delay misses by 50 times more
    assert resid <= 1e-5 * np.nanmax(np.abs(z))
    wrong = lifted_loop(model.with_delay(6))
    zw = lifted_states(log, ref, model.with_delay(6), wrong)
    okw = np.all(np.isfinite(zw[:-1]), axis=1) & np.all(np.isfinite(zw[1:]), axis=1)
    assert np.abs(zw[:-1][okw] @ wrong.F.T - zw[1:][okw]).max() > 1e-4 * np.nanmax(np.abs(z))


def test_lyapunov_trace_of_a_quadratic_form():
    rng = np.random.default_rng(0)
    z = rng.standard_normal((50, 4))
    P = np.diag([1.0, 2.0, 3.0, 4.0])
    V, dV = lyapunov_trace(z, P)
    assert np.allclose(V, [zz @ P @ zz for zz in z])
    assert np.allclose(dV, V[1:] - V[:-1])


def _one_step_residual(z, F):
    ok = np.all(np.isfinite(z[:-1]), axis=1) & np.all(np.isfinite(z[1:]), axis=1)
    return np.abs(z[:-1][ok] @ F.T - z[1:][ok]).max(), int(ok.sum())


def test_rebuilt_states_with_the_observer_on_the_corrected_model():
    """Observer against the corrected model with a constant correction (ΔA, ΔB): the lifted
    model is then exact, and the states rebuilt with the recorded corrections follow it;
    without the correction's acceleration in the observer they do not."""
    from fsigc.control.fs_model import StageModels
    from verification.linear import LoopModel, double_integrator
    from verification.monitor import CorrectionRecorder

    rng = np.random.default_rng(5)
    dA = np.zeros((6, 6))
    dA[3:, :] = 1e-3 * rng.standard_normal((3, 6))
    dB = np.zeros((6, 3))
    dB[3:, :] = 1e-3 * rng.standard_normal((3, 3))

    def correction(ctx):
        return dA, dB, None

    ref = Helix(10.0, 0.0, 0.5, 10.0)
    ctx = ControllerContext()

    def make():
        return make_controller("igc-mpc", ctx, disturbance_observer=3.0,
                               disturbance_observer_model="corrected",
                               model_correction=correction)  # fmt: skip

    s0, s1 = ref.sample(0.0), ref.sample(DT)
    x0 = np.concatenate((s0.p, s0.v))
    Om = np.asarray(s1.R).T @ np.asarray(s0.R)
    A, B = double_integrator(DT)
    D = np.kron(np.eye(2), Om)
    K = make().first_move_gain(StageModels(D @ A + dA, D @ B + dB))
    model = LoopModel(DT, 5, 5, K, 1.0 - np.exp(-3.0 * DT), Om, dA, dB,
                      observer_corrected=True, plant_corrected=False)  # fmt: skip
    lifted = lifted_loop(model)
    # perturbed minus nominal run: the loop's affine reference term (dA acts on the state
    # against the reference n periods ahead) cancels
    zs, blind = [], []
    for delta in (np.zeros(6), np.array([0.3, -0.2, 0.1, 0.2, 0.1, -0.3])):
        ctrl = make()
        rec = CorrectionRecorder(ctrl)
        log = _log(ref, ctrl, 5, x0 + delta, 200)
        assert len(rec.corrections) == 200 and all(c is not None for c in rec.corrections)
        zs.append(lifted_states(log, ref, model, lifted, corrections=rec.corrections))
        blind.append(lifted_states(log, ref, model, lifted, corrections=[None] * 200))
    dz = zs[1] - zs[0]
    good, n_ok = _one_step_residual(dz, lifted.F)
    assert n_ok > 150
    scale = np.nanmax(np.abs(dz))
    assert good <= 1e-6 * scale
    bad, _ = _one_step_residual(blind[1] - blind[0], lifted.F)
    assert bad > 1e-3 * scale
