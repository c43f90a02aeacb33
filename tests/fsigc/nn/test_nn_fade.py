"""The fade of the NN correction towards the edge of its training box, and its report."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_nn_controller import context, sample_of

from fsigc.nn.controller import NNModelCorrection, format_summary, summary_warning
from fsigc.nn.model import DEFAULT_FEATURES, MLPModel, fade_weight, step_corrections
from fsigc.nn.weights import save


def unit_box_model(n=15, lo=0.0, hi=1.0, in_std=0.3):
    """A tiny network whose box is [lo, hi] in every feature (its outputs are irrelevant)."""
    rng = np.random.default_rng(0)
    return MLPModel(
        weights=[rng.normal(size=(4, n)), rng.normal(size=(3, 4))],
        biases=[np.zeros(4), np.zeros(3)],
        in_mean=np.zeros(n),
        in_std=np.full(n, in_std),
        out_mean=np.zeros(3),
        out_std=np.ones(3),
        box_lo=np.full(n, lo),
        box_hi=np.full(n, hi),
    )


def test_fade_weight_closed_form():
    model = unit_box_model()
    margin, fade = 0.1, 0.2  # weight 1 on [-0.1, 1.1], 0 beyond [-0.3, 1.3]
    f = np.full((6, 15), 0.5)
    f[1, 0] = 1.1  # on the widened edge: still 1
    f[2, 0] = 1.2  # half the band above: smoothstep(1/2) = 1/2
    f[3, [0, 4]] = (1.2, -0.2)  # half the band in two features: 1/4
    f[4, 3] = 1.3  # the band's end: 0
    f[5, 7] = np.nan
    w, dw = fade_weight(model, f, margin, fade)
    np.testing.assert_allclose(w, [1.0, 1.0, 0.5, 0.25, 0.0, 0.0], atol=1e-15)
    # d phi/ds at s = 1/2 is -3/2, ds/df = +-1/band
    expected = np.zeros((6, 15))
    expected[2, 0] = -1.5 / 0.2
    expected[3, 0] = 0.5 * -1.5 / 0.2
    expected[3, 4] = 0.5 * 1.5 / 0.2
    np.testing.assert_allclose(dw, expected, atol=1e-12)


def test_fade_weight_gradient_is_the_finite_difference_and_c1_at_the_band_edges():
    model = unit_box_model()
    rng = np.random.default_rng(1)
    f = rng.uniform(-0.35, 1.35, size=(40, 15))
    _, dw = fade_weight(model, f, 0.1, 0.2)
    h = 1e-6
    for j in range(15):
        step = np.zeros(15)
        step[j] = h
        wp, _ = fade_weight(model, f + step, 0.1, 0.2)
        wm, _ = fade_weight(model, f - step, 0.1, 0.2)
        np.testing.assert_allclose(dw[:, j], (wp - wm) / (2 * h), atol=1e-6)
    # the derivative vanishes on both edges of the band (C1 joins to 1 and to 0)
    edge = np.full((2, 15), 0.5)
    edge[0, 0], edge[1, 0] = 1.1 + 1e-9, 1.3 - 1e-9
    assert np.all(np.abs(fade_weight(model, edge, 0.1, 0.2)[1]) < 1e-6)


def test_zero_width_feature_fades_over_its_training_std():
    model = unit_box_model(lo=2.0, hi=2.0, in_std=0.4)  # band 0.25 * 0.4 = 0.1
    f = np.full((1, 15), 2.0)
    f[0, 2] = 2.05
    np.testing.assert_allclose(fade_weight(model, f, 0.1, 0.25)[0], [0.5])


def test_fade_rejects_bad_settings():
    model = unit_box_model()
    with pytest.raises(ValueError, match="fade"):
        fade_weight(model, np.zeros((1, 15)), 0.1, 0.0)
    with pytest.raises(ValueError, match="fade"):
        NNModelCorrection(model, fade=-1.0)


def boxed_around(model, ctx, half=1.0):
    """``model`` with its box ``half`` around the features of ``ctx``'s operating point."""
    f = NNModelCorrection(model).operating_points(ctx)[3][0]
    return MLPModel(
        weights=model.weights,
        biases=model.biases,
        in_mean=model.in_mean,
        in_std=model.in_std,
        out_mean=model.out_mean,
        out_std=model.out_std,
        box_lo=f - half,
        box_hi=f + half,
        feature_names=model.feature_names,
    )


def shifted(ctx, dv_t):
    """``ctx`` with the velocity moved by ``dv_t`` along the first stage's tangent."""
    out = context()
    out.v = ctx.v + dv_t * ctx.R[0][:, 0]
    return out


def test_correction_fades_continuously_to_the_nominal_model(small_model):
    ctx = context()
    model = boxed_around(small_model, ctx)  # width 2: widened edge at +1.2, zero at +1.7
    inside = NNModelCorrection(model)(shifted(ctx, 1.2 - 1e-7))  # fast path, weight 1
    corr = NNModelCorrection(model)
    just_out = corr(shifted(ctx, 1.2 + 1e-7))  # general path, weight 1 - O(1e-14)
    for a, b in zip(inside, just_out, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-6)
    # half-way through the band the correction is half the network's
    mid = corr(shifted(ctx, 1.45))
    full = NNModelCorrection(model, on_out_of_range="use")(shifted(ctx, 1.45))
    for a, b in zip(mid, full, strict=True):
        np.testing.assert_allclose(a, 0.5 * np.asarray(b), atol=1e-13)
    assert corr(shifted(ctx, 1.75)) is None  # beyond the band: refused
    s = corr.summary()
    assert (s["calls"], s["out_of_range"], s["refused"]) == (3, 3, 1)
    np.testing.assert_allclose(s["weight_mean"], (1.0 + 0.5 + 0.0) / 3, atol=1e-12)
    assert s["features"] == {"v_T": 3}


def test_step_corrections_with_fade_is_the_controllers_correction(small_model):
    ctx = shifted(context(), 1.45)
    model = boxed_around(small_model, context())
    dA, dB, d = NNModelCorrection(model)(ctx)
    ref = step_corrections(
        model,
        sample_of(ctx, 0, ctx.v_ref),
        ctx.v,
        ctx.a_prev,
        ctx.a_ff[0],
        0.01,
        B_nom=ctx.nominal.B[0],
        margin=0.1,
        fade=0.25,
    )
    np.testing.assert_allclose(ref.weight, 0.5, atol=1e-12)
    np.testing.assert_allclose(dA, ref.dA, atol=1e-13)
    np.testing.assert_allclose(dB, ref.dB, atol=1e-13)
    np.testing.assert_allclose(d, ref.d, atol=1e-13)


def test_nominal_policy_keeps_the_hard_refusal(small_model):
    ctx = context()
    model = boxed_around(small_model, ctx)
    corr = NNModelCorrection(model, on_out_of_range="nominal")
    assert corr(shifted(ctx, 1.25)) is None
    assert corr.summary()["refused"] == 1 and corr.summary()["weight_mean"] == 0.0


def test_summary_line_and_warning_name_the_features():
    summary = {
        "calls": 2000,
        "out_of_range": 162,
        "out_of_range_fraction": 0.081,
        "refused": 86,
        "refused_fraction": 0.043,
        "weight_mean": 0.943,
        "features": {"v_B": 150, "u_B": 12},
        "policy": "fade",
    }
    assert format_summary(summary) == (
        "NN correction: 2000 steps, 162 outside the training box (8.1 %), 86 refused "
        "(4.3 %), mean weight 0.943"
    )
    warning = summary_warning(summary)
    assert "8.1 %" in warning and "v_B (150 steps), u_B (12 steps)" in warning
    assert summary_warning({**summary, "out_of_range_fraction": 0.05}) is None


def test_simulate_reports_the_nn_counters_and_warns(tmp_path, monkeypatch, capsys, small_model):
    from fsigc.cli import main

    # a box around nothing the flight reaches: every step is refused
    tiny = MLPModel(
        weights=small_model.weights,
        biases=small_model.biases,
        in_mean=small_model.in_mean,
        in_std=small_model.in_std,
        out_mean=small_model.out_mean,
        out_std=small_model.out_std,
        box_lo=np.full(15, 1e3),
        box_hi=np.full(15, 1e3 + 1.0),
        feature_names=small_model.feature_names,
    )
    monkeypatch.setenv("FSIGC_NN_WEIGHTS", str(save(tiny, tmp_path / "w.npz")))
    out = tmp_path / "run"
    argv = ["simulate", "--path", "line", "--controller", "igc-nnmpc", "--duration", "0.3"]
    code = main([*argv, "--out", str(out), "--no-plots", "--quiet"])
    assert code == 0
    cap = capsys.readouterr()
    assert "NN correction: 30 steps, 30 outside the training box (100.0 %), 30 refused" in cap.out
    assert "warning: the NN input left its training box on 100.0 %" in cap.err
    nn = json.loads((out / "metrics.json").read_text())["nn_correction"]
    assert (nn["calls"], nn["out_of_range"], nn["refused"], nn["weight_mean"]) == (30, 30, 30, 0.0)
    assert nn["features"] == {name: 30 for name in sorted(DEFAULT_FEATURES)}


@pytest.mark.parametrize(
    ("policy", "expected"),
    [("fade", [1.0, 1.0, 0.5, 0.0]), ("nominal", [1.0, 1.0, 0.0, 0.0]), ("use", [1.0] * 4)],
)
def test_the_weight_the_loop_gives_the_correction_follows_the_policy(policy, expected):
    # box [0, 1] widened by 0.1, band 0.2: the same closed-form points as above
    corr = NNModelCorrection(unit_box_model(), margin=0.1, on_out_of_range=policy, fade=0.2)
    f = np.full((4, 15), 0.5)
    f[1, 0], f[2, 0], f[3, 0] = 1.1, 1.2, 1.3
    np.testing.assert_allclose(corr.weights(f), expected, atol=1e-15)
