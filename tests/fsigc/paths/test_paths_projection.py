"""Projection onto the path: known offsets along N and B, and a brute-force nearest point."""

from __future__ import annotations

import numpy as np
import pytest
from paths_cases import REFS

from fsigc.paths import PathError, get_reference
from fsigc.paths.waypoints import waypoint_reference


def _offset_cases(ref, n=12):
    dur = ref.duration or 10.0
    rng = np.random.default_rng(7)
    ts = np.linspace(0.05 * dur, 0.95 * dur, n)
    # well inside half the reach: the foot point is then unique and is the sample itself; for
    # a self-crossing path (reach 0) 0.5 m, the sample times staying far from the crossings
    reach = ref.reach() if hasattr(ref, "reach") else 5.0
    lim = 0.4 * min(reach, 5.0) if reach > 0.0 else 0.5
    offs = rng.uniform(-lim, lim, size=(n, 2))
    return ts, offs


@pytest.mark.parametrize("label", sorted(REFS))
@pytest.mark.parametrize("with_hint", [True, False])
def test_projection_recovers_offsets_along_n_and_b(label, with_hint):
    ref = REFS[label]
    ts, offs = _offset_cases(ref)
    for t, (en, eb) in zip(ts, offs, strict=True):
        smp = ref.sample(float(t))
        p = smp.p + en * smp.N + eb * smp.B
        hint = float(t) + 0.3 * (ref.duration or 10.0) / 20.0 if with_hint else None
        pr = ref.project(p, hint)
        if ref.name == "sinusoid" and ref.params["v_f"] == 0.0:
            # one point of the segment is passed twice per period: compare the geometry
            assert pr.s == pytest.approx(smp.s, abs=1e-9)
        else:
            period = getattr(ref, "_period", None)
            laps = 0
            if period is not None and not with_hint:  # a closed path: any lap will do
                laps = round((pr.t - t) / period)
            assert pr.t - laps * (period or 0.0) == pytest.approx(t, abs=1e-7)
            lap_length = ref.sample(period).s - ref.sample(0.0).s if period else 0.0
            assert pr.s == pytest.approx(smp.s + laps * lap_length, abs=1e-6)
            assert pr.sample.s == pr.s
        assert pr.e_n == pytest.approx(en, abs=1e-7)
        assert pr.e_b == pytest.approx(eb, abs=1e-7)
        assert pr.e_t == pytest.approx(0.0, abs=1e-7)
        assert pr.distance == pytest.approx(np.hypot(en, eb), abs=1e-7)
        np.testing.assert_allclose(pr.point, smp.p, atol=1e-6)


@pytest.mark.parametrize("label", sorted(REFS))
def test_projection_distance_equals_brute_force_minimum(label):
    """Random points up to ~15 m from the path: the distance equals a dense brute-force
    minimum, whatever the hint (none, right, or half a period off)."""
    ref = REFS[label]
    dur = ref.duration or 10.0
    # a window holding every point of the path within |p - r(t)| of p
    lo, hi = (-30.0, 40.0) if ref.name == "line" else (-1.0 * dur, 2.0 * dur)
    grid = ref.sample_many(np.linspace(lo, hi, 200_001))["p"]
    rng = np.random.default_rng(11)
    for _ in range(6):
        t = rng.uniform(0.0, dur)
        p = ref.sample(t).p + rng.normal(size=3) * 6.0
        d_ref = float(np.min(np.linalg.norm(grid - p, axis=1)))
        for hint in (None, t, t + 0.5 * dur):
            pr = ref.project(p, hint)
            assert pr.distance <= d_ref + 1e-6, (hint, pr.distance, d_ref)
            assert pr.distance >= d_ref - 1e-3, (hint, pr.distance, d_ref)  # grid resolution
            np.testing.assert_allclose(np.linalg.norm(p - pr.point), pr.distance, rtol=1e-12)
            np.testing.assert_allclose(
                [pr.e_t, pr.e_n, pr.e_b], pr.sample.R.T @ (p - pr.point), atol=1e-12
            )


def test_figure8_keeps_the_hinted_branch_at_the_crossing():
    ref = REFS["figure8"]
    P = ref.duration
    smp = ref.sample(0.0)  # the crossing, also passed at t = P/2
    p = smp.p + 0.05 * smp.B  # straight above the crossing: equidistant from both branches
    assert ref.project(p, 0.02).t == pytest.approx(0.0, abs=1e-9)
    assert ref.project(p, 0.5 * P + 0.02).t == pytest.approx(0.5 * P, abs=1e-9)
    assert ref.project(p, 3 * P - 0.02).t == pytest.approx(3 * P, abs=1e-9)  # the lap hinted
    # off the crossing the nearest branch wins whatever the hint
    q = ref.sample(0.3 * P)
    p = q.p + 0.5 * q.N
    assert ref.project(p, 0.7 * P).t == pytest.approx(0.3 * P, abs=1e-7)
    assert ref.project(p).t == pytest.approx(0.3 * P, abs=1e-7)


def test_back_and_forth_segment_projection():
    A, w = 50.0, 0.5
    ref = get_reference("sinusoid", v_f=0.0)
    pr = ref.project(np.array([20.0, 3.0, 8.0]), t_hint=0.5)
    assert pr.t == pytest.approx(np.arcsin(20.0 / A) / w)
    assert (pr.e_t, pr.e_n, pr.e_b) == pytest.approx((0.0, 3.0, -2.0))
    pr = ref.project(np.array([20.0, 3.0, 8.0]), t_hint=5.0)  # the pass on the way back
    assert pr.t == pytest.approx((np.pi - np.arcsin(20.0 / A)) / w)
    pr = ref.project(np.array([60.0, 0.0, 10.0]))  # beyond the end of the segment
    assert pr.t == pytest.approx(np.pi / 2 / w)
    assert (pr.e_t, pr.distance) == pytest.approx((10.0, 10.0))


def test_open_spline_projects_beyond_its_ends_onto_the_tangent_extension():
    ref = waypoint_reference([[0, 0, 5], [10, 0, 5], [20, 5, 5]], speed=2.0)
    end = ref.sample(ref.duration)
    p = end.p + 7.0 * end.T + 1.0 * end.N
    pr = ref.project(p, ref.duration)
    assert pr.t == pytest.approx(ref.duration + 3.5)
    assert (pr.e_t, pr.e_n, pr.e_b) == pytest.approx((0.0, 1.0, 0.0), abs=1e-9)
    start = ref.sample(0.0)
    pr = ref.project(start.p - 4.0 * start.T, None)
    assert pr.t == pytest.approx(-2.0)


def test_projection_rejects_bad_points():
    ref = REFS["sinusoid"]
    with pytest.raises(PathError, match="p must have shape"):
        ref.project(np.zeros(2))
    with pytest.raises(PathError, match="p must be finite"):
        ref.project(np.array([0.0, np.nan, 1.0]))
    with pytest.raises(PathError, match="t_hint"):
        ref.project(np.zeros(3), t_hint=float("inf"))
    with pytest.raises(PathError, match="t must be finite"):
        ref.sample(float("nan"))


def test_reach_is_shared_by_equal_curves_only():
    # a helix's reach is the smaller of its radius of curvature (r^2 + c^2) / r and half the
    # distance between turns, pi c; equal parameters give the value computed from the
    # samples, other parameters their own
    a = get_reference("helix", radius=10.0, c=1.0, omega=0.5, altitude=5.0)
    b = get_reference("helix", radius=10.0, c=1.0, omega=0.5, altitude=5.0)
    c = get_reference("helix", radius=4.0, c=2.0, omega=0.5, altitude=5.0)
    assert a.reach() == b.reach() == b._sampled_reach()
    assert 0.9 * np.pi < a.reach() <= np.pi
    assert 0.9 * 5.0 < c.reach() <= 5.0


def test_edited_params_never_share_a_reach_with_another_curve():
    # params is a public dict: editing it does not change the curve, so it must not let this
    # curve's reach be handed to a genuinely different curve with those parameters
    from fsigc.paths.analytic import Helix

    wide = Helix(2.0, 5.0, 1.0, 10.0)
    wide.params["c"] = 0.05
    wide.reach()
    tight = Helix(2.0, 0.05, 1.0, 10.0)
    assert tight.reach() == tight._sampled_reach()
    assert tight.reach() < np.pi * 0.05  # half the distance between turns
