"""The NN correction as the IGC-MPC's model_correction (IGC-NNMPC)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from fsigc.control.fs_model import nominal_models
from fsigc.nn.controller import NNModelCorrection, make_igc_nnmpc
from fsigc.nn.model import MLPModel, NNInputError, step_corrections
from fsigc.nn.weights import WeightsError, save


def rot(axis, a):
    c, s = np.cos(a), np.sin(a)
    if axis == "z":
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def context(n=5, dt=0.01, seed=0):
    rng = np.random.default_rng(seed)
    R = np.stack([rot("z", 0.3 + 0.05 * i) @ rot("x", 0.1) for i in range(n)])
    speed = 6.0 + 0.1 * np.arange(n)
    omega = np.tile([0.0, 0.0, 0.4], (n, 1))
    A, B = nominal_models(omega, dt)
    v_ref = speed[0] * R[0][:, 0]
    return SimpleNamespace(
        R=R,
        a_ff=rng.normal(size=(n, 3)),
        v=v_ref + rng.normal(0, 0.3, 3),
        v_ref=v_ref,
        a_prev=rng.normal(size=3),
        kappa=0.02 + 0.001 * np.arange(n),
        tau=np.zeros(n),
        speed=speed,
        nominal=SimpleNamespace(A=A, B=B),
    )


def wide(model):
    """The same network with a training box that contains everything used here."""
    big = np.full(model.n_features, 1e6)
    return MLPModel(
        weights=model.weights,
        biases=model.biases,
        in_mean=model.in_mean,
        in_std=model.in_std,
        out_mean=model.out_mean,
        out_std=model.out_std,
        box_lo=-big,
        box_hi=big,
        feature_names=model.feature_names,
    )


def sample_of(ctx, i, v_ref):
    return SimpleNamespace(
        R=ctx.R[i], v=v_ref, kappa=ctx.kappa[i], tau=ctx.tau[i], speed=ctx.speed[i]
    )


def test_shared_correction_is_step_corrections_at_the_first_stage(small_model):
    model = wide(small_model)
    ctx = context()
    dA, dB, d = NNModelCorrection(model)(ctx)
    ref = step_corrections(
        model,
        sample_of(ctx, 0, ctx.v_ref),
        ctx.v,
        ctx.a_prev,
        ctx.a_ff[0],
        0.01,
        B_nom=ctx.nominal.B[0],
    )
    np.testing.assert_allclose(dA, ref.dA, atol=1e-13)
    np.testing.assert_allclose(dB, ref.dB, atol=1e-13)
    np.testing.assert_allclose(d, ref.d, atol=1e-13)


def test_per_stage_corrections_carry_the_operating_point_along_the_horizon(small_model):
    model = wide(small_model)
    ctx = context()
    dA, dB, d = NNModelCorrection(model, per_stage=True)(ctx)
    assert dA.shape == (5, 6, 6) and dB.shape == (5, 6, 3) and d.shape == (5, 6)
    e_v = ctx.R[0].T @ (ctx.v - ctx.v_ref)
    du = ctx.R[0].T @ (ctx.a_prev - ctx.a_ff[0])
    for i in range(5):
        v_ref = ctx.v_ref if i == 0 else ctx.speed[i] * ctx.R[i][:, 0]
        v_i = v_ref + ctx.R[i] @ e_v
        u_i = ctx.a_ff[i] + ctx.R[i] @ du
        ref = step_corrections(
            model, sample_of(ctx, i, v_ref), v_i, u_i, ctx.a_ff[i], 0.01, B_nom=ctx.nominal.B[i]
        )
        np.testing.assert_allclose(dA[i], ref.dA, atol=1e-13)
        np.testing.assert_allclose(dB[i], ref.dB, atol=1e-13)
        np.testing.assert_allclose(d[i], ref.d, atol=1e-13)
    assert not np.allclose(d[0], d[-1])


def test_out_of_range_policies(small_model):
    ctx = context()
    ctx.v = ctx.v + np.array([1e3, 0.0, 0.0])  # far outside any training box
    nominal = NNModelCorrection(small_model)
    assert nominal(ctx) is None
    assert nominal.stats["out_of_range"] == 1
    assert (
        "v_T" in nominal.stats["last_out_of_range"] or "v_N" in nominal.stats["last_out_of_range"]
    )
    with pytest.raises(NNInputError, match="outside the trained range"):
        NNModelCorrection(small_model, on_out_of_range="raise")(ctx)
    assert NNModelCorrection(small_model, on_out_of_range="use")(ctx) is not None
    with pytest.raises(ValueError, match="on_out_of_range"):
        NNModelCorrection(small_model, on_out_of_range="clip")


def test_zero_network_flies_exactly_like_the_nominal_mpc(tmp_path):
    """A network whose output is identically zero must leave the IGC-MPC unchanged."""
    from fsigc.control.registry import ControllerContext, make_controller
    from fsigc.paths import get_reference
    from fsigc.simulation import simulate

    nf = 15
    zero = MLPModel(
        weights=[np.zeros((4, nf)), np.zeros((3, 4))],
        biases=[np.zeros(4), np.zeros(3)],
        in_mean=np.zeros(nf),
        in_std=np.ones(nf),
        out_mean=np.zeros(3),
        out_std=np.ones(3),
        box_lo=np.full(nf, -1e6),
        box_hi=np.full(nf, 1e6),
    )
    path = save(zero, tmp_path / "zero.npz")
    ref = get_reference("sinusoid")
    ctx = ControllerContext()
    nn = make_igc_nnmpc(ctx, weights=path, disturbance_observer=0.0)
    assert nn.name == "igc-nnmpc"
    plain = make_controller("igc-mpc", ctx, disturbance_observer=0.0)
    log_nn = simulate(ref, nn, 1.5, seed=3).log
    log_plain = simulate(ref, plain, 1.5, seed=3).log
    np.testing.assert_allclose(log_nn["a_des"], log_plain["a_des"], rtol=0, atol=1e-9)
    assert nn.model_correction.stats["calls"] == len(log_nn)


def test_missing_weights_are_a_named_error(tmp_path):
    from fsigc.control.registry import ControllerContext

    with pytest.raises(WeightsError, match="does not exist"):
        make_igc_nnmpc(ControllerContext(), weights=tmp_path / "none.npz")


def _arrays(ctx):
    return (
        ctx.R,
        ctx.a_ff,
        ctx.v,
        ctx.v_ref,
        ctx.a_prev,
        float(ctx.kappa[0]),
        float(ctx.tau[0]),
        float(ctx.speed[0]),
        ctx.nominal.B,
    )


def test_fast_step_from_arrays_is_the_call_on_the_context(small_model):
    # the controller's hot path against step_corrections (an independent formulation)
    model = wide(small_model)
    ctx = context()
    corr = NNModelCorrection(model)
    dA, dB, d = corr.fast_step(*_arrays(ctx))
    assert corr.stats["calls"] == 1
    ref = step_corrections(
        model, sample_of(ctx, 0, ctx.v_ref), ctx.v, ctx.a_prev, ctx.a_ff[0], 0.01,
        B_nom=ctx.nominal.B[0],
    )  # fmt: skip
    np.testing.assert_allclose(dA, ref.dA, atol=1e-13)
    np.testing.assert_allclose(dB, ref.dB, atol=1e-13)
    np.testing.assert_allclose(d, ref.d, atol=1e-13)
    # the velocity rows the controller's observer uses: [dA_v | dB | d] of step_corrections,
    # with dA zero on the position columns
    out = corr.fast_step(*_arrays(ctx))
    np.testing.assert_array_equal(ref.dA[:, :3], 0.0)
    rows = np.hstack((ref.dA[3:, 3:], ref.dB[3:], ref.d[3:, None]))
    np.testing.assert_allclose(out.velocity_rows, rows, atol=1e-13)
    # outside the box, with a NaN, or per stage: left to the call on a context (not counted)
    far = context()
    far.v = far.v + np.array([1e3, 0.0, 0.0])
    nan = context()
    nan.v = np.array([np.nan, 0.0, 0.0])
    assert NNModelCorrection(small_model).fast_step(*_arrays(far)) is NotImplemented
    assert corr.fast_step(*_arrays(nan)) is NotImplemented
    assert corr.stats["calls"] == 2
    assert NNModelCorrection(model, per_stage=True).fast_step(*_arrays(ctx)) is NotImplemented


def test_nan_operating_point_goes_through_the_policy(small_model):
    ctx = context()
    ctx.v = np.array([np.nan, 0.0, 0.0])
    corr = NNModelCorrection(wide(small_model))
    assert corr(ctx) is None  # a NaN feature is outside the box: nominal model
    assert corr.stats["out_of_range"] == 1
    with pytest.raises(NNInputError, match="finite"):
        NNModelCorrection(wide(small_model), on_out_of_range="use")(ctx)


def test_two_hidden_layers_use_the_general_path(small_model):
    rng = np.random.default_rng(1)
    m = wide(small_model)
    deep = MLPModel(
        weights=[rng.normal(0, 0.3, (8, m.n_features)), rng.normal(0, 0.3, (6, 8)),
                 rng.normal(0, 0.3, (3, 6))],
        biases=[rng.normal(0, 0.1, 8), rng.normal(0, 0.1, 6), rng.normal(0, 0.1, 3)],
        in_mean=m.in_mean, in_std=m.in_std, out_mean=m.out_mean, out_std=m.out_std,
        box_lo=m.box_lo, box_hi=m.box_hi, feature_names=m.feature_names,
    )  # fmt: skip
    ctx = context()
    corr = NNModelCorrection(deep)
    assert corr.fast_step(*_arrays(ctx)) is NotImplemented
    dA, dB, d = corr(ctx)
    ref = step_corrections(
        deep, sample_of(ctx, 0, ctx.v_ref), ctx.v, ctx.a_prev, ctx.a_ff[0], 0.01,
        B_nom=ctx.nominal.B[0],
    )  # fmt: skip
    np.testing.assert_allclose(dA, ref.dA, atol=1e-13)
    np.testing.assert_allclose(dB, ref.dB, atol=1e-13)
    np.testing.assert_allclose(d, ref.d, atol=1e-13)
