"""The compiled condensed cost against numpy's condensation, and how the controller picks it."""

from __future__ import annotations

import copy
import pickle
from collections import deque

import numpy as np
import pytest

import fsigc.codegen as codegen
from fsigc.control.base import Observation
from fsigc.control.fs_model import StageModels, transport_models
from fsigc.control.mpc import IGCMPCController
from fsigc.control.mpc_kernel import TransportQPKernel, kernel_applies
from fsigc.control.mpc_qp import CondensedMPC
from fsigc.control.mpc_settings import MPCSettings
from fsigc.control.registry import ControllerContext, make_controller
from fsigc.paths import get_reference
from fsigc.simulation import SimConfig, simulate


def random_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def random_spd(rng, n):
    m = rng.normal(size=(n, n))
    return m @ m.T + n * np.eye(n)


@pytest.mark.parametrize(
    "weights",
    [{}, {"Q": (10.0, 50.0, 80.0, 1.0, 2.0, 5.0), "R": (0.3, 1.0, 2.0)}, "dense"],
)
def test_cost_terms_equal_numpys_condensation(weights):
    rng = np.random.default_rng(4)
    if weights == "dense":
        weights = {"Q": random_spd(rng, 6), "R": random_spd(rng, 3)}
    mpc = CondensedMPC(MPCSettings(**weights))
    kernel = TransportQPKernel(mpc)
    for _ in range(4):
        R0 = random_rotation(rng)
        R1 = random_rotation(rng)  # any frame: the transport model holds for any
        e0 = rng.normal(size=6)
        A, B = transport_models(np.stack((R0, R1)), mpc.settings.dt)
        R_st = np.stack([R0] * mpc.n_p)
        ref = mpc.qp(e0, StageModels(A[0], B[0]), R_st, np.zeros((mpc.n_p, 3)))
        H, f = kernel(R0.reshape(9), R1.reshape(9), e0)
        np.testing.assert_array_equal(H, H.T)  # exactly: its buffer is read as row-major
        scale_H = np.abs(ref.H).max()
        np.testing.assert_allclose(H, ref.H, rtol=0, atol=1e-12 * scale_H)
        np.testing.assert_allclose(f, ref.f, rtol=0, atol=1e-12 * np.abs(ref.f).max())


def test_it_applies_only_to_what_it_reproduces():
    assert kernel_applies(CondensedMPC(MPCSettings()))
    for change, field in (
        ({"model": "ltv"}, "model"),
        ({"discretisation": "c2d"}, "discretisation"),
        ({"control_horizon": 5}, "control_horizon"),
        ({"soft_position_bound": (1.0, 1.0, 1.0)}, "soft_position_bound"),
        ({"solver": "ipopt"}, "solver"),
        ({"horizon": 21, "control_horizon": 21}, "horizon <= 20"),
    ):
        mpc = CondensedMPC(MPCSettings(**change))
        assert not kernel_applies(mpc), change
        with pytest.raises(ValueError, match=f"does not apply: it needs {field}"):
            TransportQPKernel(mpc)
        # asking for it is refused at once, naming the condition
        with pytest.raises(ValueError, match=f"kernel='compiled' is not possible: .*{field}"):
            MPCSettings(kernel="compiled", **change)


def fly(name, seconds=2.0, **options):
    ctrl = make_controller(name, ControllerContext(), **options)
    res = simulate(get_reference("sinusoid"), ctrl, seconds, SimConfig(seed=2))
    return ctrl, res.log


def test_the_compiled_loop_flies_as_the_numpy_one():
    fast, log_fast = fly("igc-mpc")
    slow, log_slow = fly("igc-mpc", kernel="numpy")
    assert fast.kernel == "compiled" and slow.kernel == "numpy"
    np.testing.assert_allclose(log_fast["a_des"], log_slow["a_des"], rtol=0, atol=1e-9)
    assert fast.stats["solves"] == slow.stats["solves"] > 0


def test_kernel_setting_choices():
    ltv = IGCMPCController(model="ltv")
    assert ltv.kernel is None  # decided by reset() or the first step
    ltv.reset()
    assert ltv.kernel == "numpy"  # silently, as documented
    assert IGCMPCController(kernel="numpy")._resolve_kernel() is None
    ready = IGCMPCController()
    ready.reset()
    assert ready.kernel == "compiled"
    with pytest.raises(ValueError, match="kernel must be one of"):
        MPCSettings(kernel="fast")


def test_a_kernel_that_fails_to_build_warns_and_falls_back(monkeypatch, tmp_path):
    monkeypatch.setattr(codegen, "_BUILT", {})
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    ctrl = IGCMPCController()
    with pytest.warns(RuntimeWarning, match="built with numpy.*cannot run the C compiler"):
        ctrl._resolve_kernel()
    assert ctrl.kernel == "numpy"
    strict = IGCMPCController(kernel="compiled")
    for _ in range(2):  # and again: never a silent fall-back to numpy
        with pytest.raises(codegen.KernelError, match="cannot run the C compiler"):
            strict.reset()
        assert strict.kernel is None


def test_replacing_the_correction_decides_the_kernel_again():
    ctrl = IGCMPCController()
    ctrl._resolve_kernel()
    assert ctrl.kernel == "compiled"
    ctrl.model_correction = lambda ctx: None  # no compiled form: numpy, silently
    assert ctrl.kernel is None
    ctrl._resolve_kernel()
    assert ctrl.kernel == "numpy"
    with pytest.raises(TypeError, match="callable"):
        ctrl.model_correction = 3


def test_a_copy_decides_its_own_kernel_and_flies_alike():
    ref = get_reference("sinusoid")
    s0 = ref.sample(0.0)
    obs = Observation(t=0.0, p=s0.p + 0.2, v=s0.v, pending=(s0.a,) * 5, dt=0.01)
    for when in ("before", "after"):
        ctrl = IGCMPCController()
        if when == "after":
            ctrl.make_step(obs, ref)
            assert ctrl.kernel == "compiled"
        for clone in (copy.deepcopy(ctrl), pickle.loads(pickle.dumps(ctrl))):
            assert clone.kernel is None
            fresh = IGCMPCController()
            if when == "after":
                fresh.make_step(obs, ref)
            nxt = Observation(t=0.01, p=s0.p + 0.1, v=s0.v, pending=(s0.a,) * 5, dt=0.01)
            a_clone, a_fresh = clone.make_step(nxt, ref), fresh.make_step(nxt, ref)
            np.testing.assert_allclose(a_clone, a_fresh, rtol=0, atol=1e-12)  # to rounding
            assert clone.kernel == "compiled"


def test_solve_cost_equals_solve_and_force_constraints_are_the_qps():
    rng = np.random.default_rng(7)
    mpc = CondensedMPC(MPCSettings(specific_force_max=10.3, tilt_max_deg=8.0))
    for _ in range(3):
        R0 = random_rotation(rng)
        R_st = np.stack([R0] * mpc.n_p)
        a_ff = rng.normal(0.0, 1.0, (mpc.n_p, 3))
        e0 = rng.normal(0.0, 1.0, 6)
        A, B = transport_models(np.stack((R0, R0)), mpc.settings.dt)
        models = StageModels(A[0], B[0])
        data = mpc.qp(e0, models, R_st, a_ff)
        A_in, b_in = mpc.force_constraints(R_st, a_ff)
        np.testing.assert_array_equal(A_in, data.A)
        np.testing.assert_array_equal(b_in, data.b)
        ref = mpc.solve(e0, models, R_st, a_ff)
        sol = mpc.solve_cost(data.H, data.f, R_st, a_ff)
        assert sol.ok and ref.ok and sol.iterations == ref.iterations
        np.testing.assert_allclose(sol.u, ref.u, atol=1e-12)
    with pytest.raises(ValueError, match="soft_position_bound"):
        soft = CondensedMPC(MPCSettings(soft_position_bound=(1.0, 1.0, 1.0)))
        soft.solve_cost(np.eye(30), np.zeros(30), R_st, a_ff)


def delayed_loop(steps=200, **options):
    """A delayed double integrator with an estimated disturbance in ``obs.extra["d"]``."""
    ctrl = make_controller("igc-mpc", ControllerContext(), **options)
    ref = get_reference("sinusoid")
    s0 = ref.sample(0.0)
    p, v = s0.p + np.array([0.3, -0.2, 0.1]), s0.v.copy()
    fifo = deque([s0.a] * 5)
    d_true, d_est, out = np.array([0.8, -0.5, 0.6]), np.zeros(3), []
    for k in range(steps):
        d_est = d_est + 0.05 * (d_true - d_est)
        obs = Observation(
            t=k * 0.01, p=p, v=v, pending=tuple(fifo), dt=0.01, extra={"d": d_est.copy()}
        )
        a = ctrl.make_step(obs, ref)
        out.append(a)
        fifo.append(a)
        acc = fifo.popleft() + d_true
        p, v = p + 0.01 * v + 0.5e-4 * acc, v + 0.01 * acc
    return ctrl, np.array(out)


@pytest.mark.parametrize("feedforward", [True, False])
def test_the_estimated_disturbance_takes_the_same_path_on_both(feedforward):
    opts = {"use_disturbance_estimate": True, "disturbance_feedforward": feedforward}
    fast, a_fast = delayed_loop(**opts)
    slow, a_slow = delayed_loop(kernel="numpy", **opts)
    assert fast.kernel == "compiled" and slow.kernel == "numpy"
    np.testing.assert_allclose(a_fast, a_slow, rtol=0, atol=1e-9)
