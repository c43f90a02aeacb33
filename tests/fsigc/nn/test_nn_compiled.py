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
from fsigc.nn.model import step_corrections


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
