"""The compiled condensed cost against numpy's condensation, and how the controller picks it."""

from __future__ import annotations

import numpy as np
import pytest

import fsigc.codegen as codegen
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
        scale_H = np.abs(ref.H).max()
        np.testing.assert_allclose(H, ref.H, rtol=0, atol=1e-12 * scale_H)
        np.testing.assert_allclose(f, ref.f, rtol=0, atol=1e-12 * np.abs(ref.f).max())


def test_it_applies_only_to_what_it_reproduces():
    assert kernel_applies(CondensedMPC(MPCSettings()))
    for change in (
        {"model": "ltv"},
        {"discretisation": "c2d"},
        {"control_horizon": 5},
        {"soft_position_bound": (1.0, 1.0, 1.0)},
        {"solver": "ipopt"},
        {"horizon": 21, "control_horizon": 21},
    ):
        mpc = CondensedMPC(MPCSettings(**change))
        assert not kernel_applies(mpc), change
        with pytest.raises(ValueError, match="compiled kernel needs"):
            TransportQPKernel(mpc)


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
    assert ltv.kernel is None  # decided at the first step
    assert ltv._resolve_kernel() is None and ltv.kernel == "numpy"  # silently, as documented
    with pytest.raises(ValueError, match="kernel='compiled' is not possible"):
        IGCMPCController(model="ltv", kernel="compiled")._resolve_kernel()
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
    with pytest.raises(codegen.KernelError, match="cannot run the C compiler"):
        strict._resolve_kernel()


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
