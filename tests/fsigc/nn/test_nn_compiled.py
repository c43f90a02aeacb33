"""The compiled NN-to-cost kernel against step_corrections and numpy's condensation."""

from __future__ import annotations

import numpy as np
import pytest
from test_nn_controller import context, sample_of, wide

from fsigc.control.fs_model import StageModels, transport_models
from fsigc.control.mpc_qp import CondensedMPC
from fsigc.control.mpc_settings import MPCSettings
from fsigc.nn.compiled import NNQPKernel
from fsigc.nn.controller import NNModelCorrection
from fsigc.nn.model import MLPModel, step_corrections


def kernel_inputs(ctx, R1, e0):
    geometry = np.array([ctx.kappa[0], ctx.tau[0], ctx.speed[0]])
    return (
        ctx.R[0].reshape(9), R1.reshape(9), ctx.a_ff[0], ctx.v, ctx.v_ref, ctx.a_prev,
        geometry, e0,
    )  # fmt: skip


def reference_cost(model, ctx, R1, e0, mpc):
    """step_corrections (the NN's own formulation) on the transport model, condensed by numpy."""
    A, B = transport_models(np.stack((ctx.R[0], R1)), mpc.settings.dt)
    corr = step_corrections(
        model, sample_of(ctx, 0, ctx.v_ref), ctx.v, ctx.a_prev, ctx.a_ff[0], 0.01, B_nom=B[0]
    )
    models = StageModels(A[0], B[0]).corrected(corr.dA, corr.dB, corr.d)
    R_st = np.stack([ctx.R[0]] * mpc.n_p)
    return mpc.qp(e0, models, R_st, np.zeros((mpc.n_p, 3))), corr


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_cost_and_velocity_rows_equal_the_numpy_path(small_model, seed):
    model = wide(small_model)
    mpc = CondensedMPC(MPCSettings(Q=(50.0, 80.0, 100.0, 5.0, 8.0, 10.0)))
    correction = NNModelCorrection(model)
    kernel = correction.compiled_kernel(mpc)
    assert isinstance(kernel, NNQPKernel)
    rng = np.random.default_rng(seed)
    ctx = context(n=mpc.n_p, seed=seed)
    R1 = ctx.R[1]
    e0 = rng.normal(0.0, 0.3, 6)
    H, f, corr = kernel(*kernel_inputs(ctx, R1, e0))
    ref, step = reference_cost(model, ctx, R1, e0, mpc)
    np.testing.assert_allclose(H, ref.H, rtol=0, atol=1e-11 * np.abs(ref.H).max())
    np.testing.assert_allclose(f, ref.f, rtol=0, atol=1e-11 * np.abs(ref.f).max())
    rows = np.hstack((step.dA[3:, 3:], step.dB[3:], step.d[3:, None]))
    np.testing.assert_allclose(corr.velocity_rows, rows, rtol=0, atol=1e-12)
    assert correction.stats["calls"] == 1


def test_outside_the_box_or_not_finite_it_leaves_the_step_to_numpy(small_model):
    mpc = CondensedMPC(MPCSettings())
    correction = NNModelCorrection(small_model)
    kernel = correction.compiled_kernel(mpc)
    far = context(n=mpc.n_p)
    far.v = far.v + np.array([1e3, 0.0, 0.0])
    assert kernel(*kernel_inputs(far, far.R[1], np.zeros(6))) is None
    nan = context(n=mpc.n_p)
    nan.v = np.array([np.nan, 0.0, 0.0])
    assert kernel(*kernel_inputs(nan, nan.R[1], np.zeros(6))) is None
    assert correction.stats["calls"] == 0  # the numpy path counts, with its policy


def test_corrections_it_does_not_reproduce_have_no_kernel(small_model):
    mpc = CondensedMPC(MPCSettings())
    assert NNModelCorrection(small_model, per_stage=True).compiled_kernel(mpc) is None
    assert (
        NNModelCorrection(small_model).compiled_kernel(CondensedMPC(MPCSettings(model="ltv")))
        is None
    )

    class Scaled(NNModelCorrection):
        def __call__(self, ctx):
            out = super().__call__(ctx)
            return None if out is None else tuple(0.5 * a for a in out)

    assert Scaled(small_model).compiled_kernel(mpc) is None


def speed_edge(model):
    """``wide(model)`` with the reference speed boxed to [0, 15] m/s: the sinusoid's speed,
    25.5 m/s at t = 0 and 14.4 m/s at t = 2 s, crosses the fade band (16.5 to 20.25 m/s)."""
    from fsigc.nn.model import MLPModel

    base = wide(model)
    j = list(model.feature_names).index("speed")
    lo, hi = np.array(base.box_lo), np.array(base.box_hi)
    lo[j], hi[j] = 0.0, 15.0
    return MLPModel(
        weights=base.weights, biases=base.biases, in_mean=base.in_mean, in_std=base.in_std,
        out_mean=base.out_mean, out_std=base.out_std, box_lo=lo, box_hi=hi,
        feature_names=base.feature_names,
    )  # fmt: skip


@pytest.mark.parametrize("box", ["wide", "own", "edge"])
def test_the_nnmpc_flies_alike_on_both_paths(small_model, tmp_path, box):
    from fsigc.control.registry import ControllerContext
    from fsigc.nn.controller import make_igc_nnmpc
    from fsigc.nn.weights import save
    from fsigc.paths import get_reference
    from fsigc.simulation import simulate

    # wide: every step inside the box (the kernel's); own: every step outside (numpy's);
    # edge: faded, then inside (the numpy path, then the kernel)
    net = {"wide": wide, "own": lambda m: m, "edge": speed_edge}[box](small_model)
    path = save(net, tmp_path / "w.npz")
    logs, ctrls = [], []
    for kernel in ("auto", "numpy"):
        ctrl = make_igc_nnmpc(ControllerContext(), weights=path, kernel=kernel)
        logs.append(simulate(get_reference("sinusoid"), ctrl, 2.0, seed=4).log)
        ctrls.append(ctrl)
    assert [c.kernel for c in ctrls] == ["compiled", "numpy"]
    np.testing.assert_allclose(logs[0]["a_des"], logs[1]["a_des"], rtol=0, atol=1e-9)
    fast, slow = (c.model_correction.stats for c in ctrls)
    assert fast["calls"] == slow["calls"] and fast["out_of_range"] == slow["out_of_range"]
    if box == "edge":
        summary = ctrls[0].model_correction.summary()
        assert 0 < fast["out_of_range"] < fast["calls"] and fast["refused"] < fast["out_of_range"]
        assert 0.0 < fast["weight_sum"] < fast["out_of_range"]  # some steps partly weighted
        assert summary == ctrls[1].model_correction.summary()
    else:
        assert fast["out_of_range"] == (0 if box == "wide" else fast["calls"])


def test_a_replaced_network_is_followed(small_model):
    mpc = CondensedMPC(MPCSettings())
    model = wide(small_model)
    correction = NNModelCorrection(model)
    kernel = correction.compiled_kernel(mpc)
    ctx = context(n=mpc.n_p)
    e0 = np.full(6, 0.1)
    kernel(*kernel_inputs(ctx, ctx.R[1], e0))
    bigger = MLPModel(
        weights=[3.0 * w for w in model.weights], biases=model.biases, in_mean=model.in_mean,
        in_std=model.in_std, out_mean=model.out_mean, out_std=model.out_std,
        box_lo=model.box_lo, box_hi=model.box_hi, feature_names=model.feature_names,
    )  # fmt: skip
    correction.model = bigger
    H, f, _ = kernel(*kernel_inputs(ctx, ctx.R[1], e0))
    ref, _ = reference_cost(bigger, ctx, ctx.R[1], e0, mpc)
    np.testing.assert_allclose(H, ref.H, rtol=0, atol=1e-11 * np.abs(ref.H).max())
    np.testing.assert_allclose(f, ref.f, rtol=0, atol=1e-11 * np.abs(ref.f).max())
    rng = np.random.default_rng(0)
    narrow = MLPModel(
        weights=[rng.normal(0, 0.3, (4, 15)), rng.normal(0, 0.3, (3, 4))],
        biases=[np.zeros(4), np.zeros(3)], in_mean=model.in_mean, in_std=model.in_std,
        out_mean=model.out_mean, out_std=model.out_std, box_lo=model.box_lo,
        box_hi=model.box_hi, feature_names=model.feature_names,
    )  # fmt: skip
    correction.model = narrow  # another width: this kernel no longer fits, numpy decides
    assert kernel(*kernel_inputs(ctx, ctx.R[1], e0)) is None
    correction.model = model
    correction.per_stage = True
    assert kernel(*kernel_inputs(ctx, ctx.R[1], e0)) is None


def test_the_nnmpc_s_usual_step_is_the_c_step(small_model, tmp_path, monkeypatch):
    from fsigc.control.mpc_step import FEASIBLE, CompiledMPCStep
    from fsigc.control.registry import ControllerContext
    from fsigc.nn.controller import make_igc_nnmpc
    from fsigc.nn.weights import save
    from fsigc.paths import get_reference
    from fsigc.simulation import simulate

    status = []
    inner = CompiledMPCStep.__call__
    monkeypatch.setattr(
        CompiledMPCStep, "__call__", lambda tail, *a: status.append(inner(tail, *a)) or status[-1]
    )
    path = save(wide(small_model), tmp_path / "w.npz")
    ctrl = make_igc_nnmpc(ControllerContext(), weights=path)
    simulate(get_reference("sinusoid"), ctrl, 1.0, seed=4)
    assert ctrl._tail is not None and ctrl._tail.residual  # the observer's residual in C
    assert status == [FEASIBLE] * 100
    assert ctrl.model_correction.stats["calls"] == 100


def test_outside_the_box_the_kernel_runs_once_per_step(small_model, tmp_path, monkeypatch):
    from fsigc.control.mpc_step import OUT_OF_BOX, CompiledMPCStep
    from fsigc.control.registry import ControllerContext
    from fsigc.nn.controller import make_igc_nnmpc
    from fsigc.nn.weights import save
    from fsigc.paths import get_reference
    from fsigc.simulation import simulate

    status, python_calls = [], []
    inner_step, inner_kernel = CompiledMPCStep.__call__, NNQPKernel.__call__
    monkeypatch.setattr(
        CompiledMPCStep, "__call__", lambda t, *a: status.append(inner_step(t, *a)) or status[-1]
    )
    monkeypatch.setattr(
        NNQPKernel, "__call__", lambda k, *a: python_calls.append(1) or inner_kernel(k, *a)
    )
    path = save(small_model, tmp_path / "w.npz")  # its own box: the flight leaves it
    ctrl = make_igc_nnmpc(ControllerContext(), weights=path)
    simulate(get_reference("sinusoid"), ctrl, 1.0, seed=4)
    assert status.count(OUT_OF_BOX) > 50 and python_calls == []
    stats = ctrl.model_correction.stats
    assert stats["out_of_range"] == status.count(OUT_OF_BOX)  # the numpy path's policy ran
