"""Dispersion specs: named errors, draws as pure functions of (seed, index), the distributions
against scipy's, a draw's effect on the run configuration in closed form; the result store,
the summary and the Clopper–Pearson interval against closed forms."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats

from fsigc.experiments.dispersion import DispersionError, apply_draw, draw, parse_dispersions
from fsigc.experiments.montecarlo import CampaignSpec, CampaignSpecError
from fsigc.experiments.results import ResultStore, clopper_pearson, summarize


@pytest.mark.parametrize(
    ("spec", "needle"),
    [
        ({"weight": {"dist": "fixed", "value": 1}}, "unknown dispersion parameter 'weight'"),
        ({"mass": {"dist": "gauss", "mean": 2, "std": 1}}, "unknown distribution 'gauss'"),
        ({"mass": {"dist": "uniform", "low": -1.0, "high": 3.0}}, "mass (plant mass, kg) must"),
        ({"mass": {"dist": "uniform", "low": 0.0, "high": 3.0}}, "must be > 0"),
        ({"mass": {"dist": "normal", "mean": 2.5, "std": 0.2}}, "unbounded below"),
        ({"mass": {"dist": "choice", "values": [2.0, -2.0]}}, "must be > 0"),
        ({"tau_act": {"dist": "normal", "mean": 0.01, "std": 0.01, "low": -0.01}}, "must be >= 0"),
        ({"delay_steps": {"dist": "uniform", "low": 1, "high": 5}}, "whole number"),
        ({"delay_steps": {"dist": "integers", "low": 1.5, "high": 5}}, "integer low and high"),
        ({"mass": {"dist": "uniform", "low": 3.0, "high": 2.0}}, "low must not exceed high"),
        ({"mass": {"dist": "uniform", "low": 2.0}}, "uniform needs high"),
        ({"mass": {"dist": "uniform", "low": 2.0, "high": 3.0, "mode": 1}}, "argument 'mode'"),
        ({"mass": {"dist": "uniform", "low": 2.0, "high": math.inf}}, "high must be finite"),
        ({"mass": {"dist": "lognormal", "median": -1.0, "sigma": 0.1}}, "median must be > 0"),
        ({"mass": 2.5}, "expected {'dist'"),
    ],
)  # fmt: skip
def test_bad_dispersions_are_named_errors(spec, needle):
    with pytest.raises(DispersionError) as info:
        parse_dispersions(spec)
    assert needle in str(info.value)
    assert isinstance(info.value, ValueError)


SPEC = {
    "mass": {"dist": "uniform", "low": 2.0, "high": 3.0},
    "tau_act": {"dist": "normal", "mean": 0.015, "std": 0.01, "low": 0.0, "high": 0.03},
    "delay_steps": {"dist": "integers", "low": 2, "high": 6},
    "pos_std": {"dist": "lognormal", "median": 0.1, "sigma": 0.5},
    "inertia_scale": {"dist": "choice", "values": [0.5, 1.0, 2.0]},
}


def test_draws_are_a_pure_function_of_seed_and_index():
    d = parse_dispersions(SPEC, seed=3)
    forward = [draw(d, i) for i in range(20)]
    # any subset, in any order, in a fresh spec object gives the same values
    again = parse_dispersions(json.loads(json.dumps(SPEC)), seed=3)
    assert [draw(again, i) for i in (17, 4, 0)] == [forward[17], forward[4], forward[0]]
    # another seed gives other draws; adding a parameter leaves the others unchanged
    assert draw(parse_dispersions(SPEC, seed=4), 0) != forward[0]
    more = parse_dispersions({**SPEC, "wind_speed": {"dist": "fixed", "value": 2.0}}, seed=3)
    assert {k: v for k, v in draw(more, 5).items() if k != "wind_speed"} == forward[5]
    assert d.run_seed(5) == 8


def test_draws_follow_their_distributions():
    d = parse_dispersions(SPEC, seed=0)
    values = [draw(d, i) for i in range(3000)]
    col = {k: np.array([v[k] for v in values]) for k in SPEC}
    ks = stats.kstest(col["mass"], stats.uniform(loc=2.0, scale=1.0).cdf)
    assert ks.pvalue > 1e-3
    a, b = (0.0 - 0.015) / 0.01, (0.03 - 0.015) / 0.01
    ks = stats.kstest(col["tau_act"], stats.truncnorm(a, b, loc=0.015, scale=0.01).cdf)
    assert ks.pvalue > 1e-3 and col["tau_act"].min() >= 0 and col["tau_act"].max() <= 0.03
    ks = stats.kstest(col["pos_std"], stats.lognorm(s=0.5, scale=0.1).cdf)
    assert ks.pvalue > 1e-3
    counts = np.bincount(col["delay_steps"].astype(int), minlength=7)[2:]
    assert stats.chisquare(counts).pvalue > 1e-3 and counts.sum() == 3000
    assert set(col["inertia_scale"]) == {0.5, 1.0, 2.0}
    assert all(isinstance(v["delay_steps"], int) for v in values)


def test_a_draw_reaches_the_run_configuration():
    config = {"dt": 0.01, "plant_params": {"drag_quad": 0.02}, "wind": (3.0, 0.0, 0.5),
              "sensor": {}}  # fmt: skip
    values = {"mass": 2.7, "inertia_scale": 2.0, "wind_direction": 90.0, "delay_steps": 7,
              "pos_std": 0.3, "offset_z": -0.5}  # fmt: skip
    cfg, offset = apply_draw(config, values, {"Jxx": 0.1, "Jyy": 0.1, "Jzz": 0.2})
    assert cfg["plant_params"] == {"drag_quad": 0.02, "mass": 2.7, "Jxx": 0.2, "Jyy": 0.2,
                                   "Jzz": 0.4}  # fmt: skip
    # the direction alone turns the scenario's 3 m/s wind to +y, keeping its vertical part
    np.testing.assert_allclose(cfg["wind"], (0.0, 3.0, 0.5), atol=1e-15)
    assert cfg["delay"] == pytest.approx(0.07) and cfg["sensor"] == {"pos_std": 0.3}
    assert offset == (0.0, 0.0, -0.5)
    assert config["plant_params"] == {"drag_quad": 0.02}  # the scenario is not altered


def test_campaign_spec_fields_are_checked():
    base = {"scenario": "sinusoid", "controllers": ["pid"], "runs": 3}
    assert CampaignSpec.from_dict(base).duration == 60.0
    for change, needle in (
        ({"runs": 0}, "runs"),
        ({"duration": -1}, "duration"),
        ({"seed": -2}, "seed"),
        ({"skip": 100.0, "duration": 2.0}, "skip"),
        ({"colour": 1}, "unknown spec field 'colour'"),
        ({"bound": {"bound_m": 0}}, "bound_m"),
        ({"controller_options": {"igc-mpc": {}}}, "not flown"),
    ):
        with pytest.raises(CampaignSpecError, match=needle):
            CampaignSpec.from_dict({**base, **change})
    with pytest.raises(ValueError, match="unknown controller"):
        CampaignSpec.from_dict({**base, "controllers": ["nope"]})
    with pytest.raises(ValueError, match="unknown scenario"):
        CampaignSpec.from_dict({**base, "scenario": "nope"})


def test_clopper_pearson_against_closed_forms():
    # k = 0 and k = n have closed forms: (alpha/2)^(1/n)
    lo, hi = clopper_pearson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** (1 / 10), rel=1e-12)
    lo, hi = clopper_pearson(20, 20, confidence=0.9)
    assert hi == 1.0 and lo == pytest.approx(0.05 ** (1 / 20), rel=1e-12)
    # 5 of 10 at 95 %: the textbook interval [0.1871, 0.8129]
    lo, hi = clopper_pearson(5, 10)
    assert (round(lo, 4), round(hi, 4)) == (0.1871, 0.8129)
    with pytest.raises(ValueError, match="k must be"):
        clopper_pearson(11, 10)


def test_result_store_drops_a_torn_line_and_appends_whole_lines(tmp_path):
    path = tmp_path / "runs.jsonl"
    store = ResultStore(path)
    with store:
        store.append({"draw": 0, "controller": "pid", "x": 1.5})
    path.write_bytes(path.read_bytes() + b'{"draw": 1, "contr')  # a write cut by a kill
    assert store.read() == [{"draw": 0, "controller": "pid", "x": 1.5}]
    with store:
        store.append({"draw": 1, "controller": "pid", "x": float("nan")})
    lines = path.read_text().splitlines()
    assert len(lines) == 2 and json.loads(lines[1])["draw"] == 1


def test_summary_matches_numpy():
    rng = np.random.default_rng(0)
    means, maxes = rng.random(50), 1 + rng.random(50)
    rows = [
        {
            "draw": i,
            "controller": "pid",
            "status": "ok",
            "metrics": {"mean": float(means[i]), "max": float(maxes[i])},
        }
        for i in range(50)
    ]
    rows.append({"draw": 50, "controller": "pid", "status": "failed", "error": "x"})
    (s,) = summarize(rows, ["pid"])
    assert s["runs"] == 51 and s["failed"] == 1
    assert s["mean"] == pytest.approx(means.mean()) and s["p50"] == pytest.approx(np.median(means))
    assert s["p95"] == pytest.approx(np.percentile(means, 95))
    assert s["worst"] == maxes.max() and s["worst_draw"] == int(np.argmax(maxes))
