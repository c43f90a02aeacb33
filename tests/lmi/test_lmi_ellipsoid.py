"""Ultimate bounds against exact worst-case peaks (closed forms and l1 norms)."""

from pathlib import Path

import numpy as np
import pytest
from lmi_cases import impulse_l1

from lmi import (
    CertificateError,
    DelaySystem,
    LmiInputError,
    load_certificates,
    ultimate_bound,
    verify_certificate,
)
from lmi.certificate import content_digest


@pytest.mark.parametrize(("a", "e", "w_bar"), [(0.5, 1.0, 1.0), (-0.8, 0.3, 2.0), (0.9, 2.0, 0.1)])
def test_scalar_discrete_bound_is_exact(a, e, w_bar):
    sys = DelaySystem(A=[[a]], E=[[e]], domain="discrete")
    cert = ultimate_bound(sys, w_bar)
    exact = e * w_bar / (1 - abs(a))
    assert cert.certified
    assert cert.bounds["state"] >= exact * (1 - 1e-9)  # sound
    assert cert.bounds["state"] == pytest.approx(exact, rel=1e-5)  # and tight
    assert cert.bounds["iss_gain"] == pytest.approx(e / (1 - abs(a)), rel=1e-5)
    assert cert.bounds["decay"] == pytest.approx(abs(a), abs=1e-3)
    assert verify_certificate(cert.to_dict()).certified


def test_scalar_continuous_bound_is_exact():
    # x' = a x + e w, |w| <= w_bar: limsup |x| = e w_bar / |a|
    sys = DelaySystem(A=[[-2.0]], E=[[0.5]], domain="continuous")
    cert = ultimate_bound(sys, 3.0)
    assert cert.certified
    assert cert.bounds["state"] == pytest.approx(0.5 * 3.0 / 2.0, rel=1e-5)


def _scalar_delayed(a, b):
    return DelaySystem(A=[[a]], Ad=[[b]], E=[[1.0]], C=[[1.0]], domain="discrete")


@pytest.mark.parametrize("criterion", ["delay-independent", "jensen"])
@pytest.mark.parametrize(("a", "b", "d"), [(0.5, 0.2, 2), (0.3, -0.4, 3), (0.6, 0.25, 1)])
def test_delayed_bound_is_sound_against_l1_norm(criterion, a, b, d):
    sys = _scalar_delayed(a, b)
    cert = ultimate_bound(sys, 1.0, d, criterion)
    assert cert.certified
    peak = impulse_l1(sys.A, sys.Ad, sys.E[:, 0], sys.C[0], d, 2000)
    assert cert.bounds["outputs"][0] >= peak * (1 - 1e-9)
    assert cert.bounds["state"] >= peak * (1 - 1e-9)
    assert cert.bounds["state"] < 10 * peak  # not vacuous


def test_sampled_loop_output_bound_sound_and_outputs_objective_tighter():
    A = np.array([[1.0, 0.1], [0.0, 1.0]])
    Ad = np.array([[-0.005, -0.0075], [-0.1, -0.15]])
    e = np.array([0.005, 0.1])
    sys = DelaySystem(A=A, Ad=Ad, E=e[:, None], C=[[1.0, 0.0]], domain="discrete")
    by_state = ultimate_bound(sys, 0.5, 3, "jensen")
    by_output = ultimate_bound(sys, 0.5, 3, "jensen", objective="outputs")
    peak = 0.5 * impulse_l1(A, Ad, e, np.array([1.0, 0.0]), 3, 4000)
    for cert in (by_state, by_output):
        assert cert.certified
        assert cert.bounds["outputs"][0] >= peak
    assert by_output.bounds["outputs"][0] <= by_state.bounds["outputs"][0] * (1 + 1e-6)


def test_unstable_system_gets_no_bound():
    sys = DelaySystem(A=[[1.1]], E=[[1.0]], domain="discrete")
    cert = ultimate_bound(sys, 1.0)
    assert cert.verdict.value == "NOT CERTIFIED"
    assert cert.bounds == {} and cert.matrices == {}


@pytest.mark.parametrize("criterion", ["delay-independent", "jensen"])
def test_varying_delay_bound_covers_every_constant_delay_and_switching(criterion):
    a, b, d1, d2 = 0.4, 0.15, 1, 4
    sys = _scalar_delayed(a, b)
    cert = ultimate_bound(sys, 1.0, (d1, d2), criterion)
    assert cert.certified
    assert verify_certificate(cert.to_dict()).certified
    bound = cert.bounds["state"]
    # a bound valid for every delay sequence covers each constant delay's exact peak
    for d in range(d1, d2 + 1):
        assert bound >= impulse_l1(sys.A, sys.Ad, sys.E[:, 0], sys.C[0], d, 2000)
    # falsifier: random switching delays and bang-bang disturbances from rest
    rng = np.random.default_rng(7)
    x = [0.0] * (d2 + 1)
    peak = 0.0
    for _ in range(20000):
        dk = int(rng.integers(d1, d2 + 1))
        x.append(a * x[-1] + b * x[-1 - dk] + float(rng.choice([-1.0, 1.0])))
        peak = max(peak, abs(x[-1]))
    assert peak <= bound
    # with a, b > 0 the worst case over all delay sequences is w = 1: 1 / (1 - a - b)
    assert bound >= 1.0 / (1.0 - a - b)


def test_continuous_delayed_bounds_against_exact_peak():
    # x' = -2x + 0.5 x(t-h) + w, |w| <= 1, from rest: x = int e^{-2(t-s)} (0.5 x(s-h) + w) ds
    # gives sup|x| <= (0.5 sup|x| + 1)/2, i.e. sup|x| <= 2/3, attained by w = 1 (any delay)
    sys = DelaySystem(A=[[-2.0]], Ad=[[0.5]], E=[[1.0]], domain="continuous")
    const = ultimate_bound(sys, 1.0, 0.3, "jensen")
    vary = ultimate_bound(sys, 1.0, (0.1, 0.3, 0.5), "jensen")
    di = ultimate_bound(sys, 1.0, (0.1, 0.3, 0.5), "delay-independent")
    for cert in (const, vary, di):
        assert cert.certified
        assert cert.bounds["state"] >= 2.0 / 3.0
        assert verify_certificate(cert.to_dict()).certified
    assert const.bounds["state"] <= 1.05 * 2.0 / 3.0
    assert vary.bounds["state"] <= 1.05 * 2.0 / 3.0


_LOOP_A = np.array([[1.0, 0.1], [0.0, 1.0]])
_LOOP_AD = np.array([[-0.005, -0.0075], [-0.1, -0.15]])
_LOOP_E = np.array([[0.005], [0.1]])


def _loop(e_scale):
    return DelaySystem(A=_LOOP_A, Ad=_LOOP_AD, E=_LOOP_E * e_scale, C=[[1.0, 0.0]])


@pytest.mark.parametrize(("e_scale", "w_bar"), [(1e-3, 500.0), (1e-6, 5e5), (1e3, 5e-4)])
def test_bounds_do_not_depend_on_how_w_bar_e_is_split(e_scale, w_bar):
    # the same disturbance set {E w : |w| <= w_bar}: identical bounds (solver tolerance)
    ref = ultimate_bound(_loop(1.0), 0.5, 3, "jensen")
    cert = ultimate_bound(_loop(e_scale), w_bar, 3, "jensen")
    assert ref.certified and cert.certified
    assert cert.bounds["state"] == pytest.approx(ref.bounds["state"], rel=1e-5)
    assert cert.bounds["outputs"][0] == pytest.approx(ref.bounds["outputs"][0], rel=1e-5)
    assert cert.bounds["iss_gain"] == pytest.approx(ref.bounds["state"] / w_bar, rel=1e-5)
    # sound against the exact worst-case peak of the output (l1 norm of the impulse response)
    peak = 0.5 * impulse_l1(_LOOP_A, _LOOP_AD, _LOOP_E[:, 0], np.array([1.0, 0.0]), 3, 4000)
    assert cert.bounds["outputs"][0] >= peak * (1 - 1e-9)
    assert verify_certificate(cert.to_dict()).certified


def test_bounds_are_in_the_callers_units():
    # x' = a x + e w: by linearity a 1e4 times larger E gives a 1e4 times larger bound
    small = ultimate_bound(DelaySystem(A=[[0.7]], E=[[1e-2]]), 1.0)
    large = ultimate_bound(DelaySystem(A=[[0.7]], E=[[1e2]]), 1.0)
    assert small.bounds["state"] == pytest.approx(1e-2 / 0.3, rel=1e-5)
    assert large.bounds["state"] == pytest.approx(1e2 / 0.3, rel=1e-5)
    # the stored P is the caller's: 1 / bound^2 for a scalar state
    assert large.matrices["P"][0, 0] == pytest.approx(1.0 / large.bounds["state"] ** 2, rel=1e-12)


def test_pre_normalisation_certificate_still_verifies():
    # written by the ultimate_bound of commit 67a314f (no "scaling" parameter)
    data = load_certificates(Path(__file__).parent / "data" / "ellipsoid_v1.json")[0]
    assert "scaling" not in data["parameters"]
    assert verify_certificate(data).certified


@pytest.mark.parametrize("value", [3.0, -0.5, 0.0, "x", 2.0**600, 2.0**-600])
def test_scaling_must_be_a_power_of_two(value):
    data = ultimate_bound(DelaySystem(A=[[0.7]], E=[[1e2]]), 1.0).to_dict()
    data["parameters"]["scaling"]["state"] = value
    data["digest"] = content_digest(data)
    with pytest.raises(CertificateError, match="scaling"):
        verify_certificate(data)


def test_tampered_scaling_is_rejected():
    data = ultimate_bound(_loop(1e-3), 500.0, 3, "jensen").to_dict()
    data["parameters"]["scaling"]["disturbance"] *= 4.0
    data["digest"] = content_digest(data)
    with pytest.raises(CertificateError, match="margin"):
        verify_certificate(data)


def _delay_free(domain):
    rng = np.random.default_rng(11)
    A = rng.normal(size=(4, 4))
    A *= 0.9 / np.max(np.abs(np.linalg.eigvals(A)))
    if domain == "continuous":
        A = A - np.eye(4)
    return DelaySystem(A=A, E=rng.normal(size=(4, 2)), C=rng.normal(size=(2, 4)), domain=domain)


@pytest.mark.parametrize("domain", ["discrete", "continuous"])
@pytest.mark.parametrize("objective", ["state", "outputs"])
def test_delay_free_lyapunov_route_matches_the_sdp(domain, objective):
    sys = _delay_free(domain)
    lyap = ultimate_bound(sys, 0.7, 0, "delay-independent", objective=objective)
    sdp = ultimate_bound(sys, 0.7, 0, "delay-independent", objective=objective, method="lmi")
    assert lyap.certified and sdp.certified
    assert lyap.solver["name"] == "LYAPUNOV"
    key = "state" if objective == "state" else "outputs"
    a, b = np.atleast_1d(lyap.bounds[key]), np.atleast_1d(sdp.bounds[key])
    # the Lyapunov solution is the smallest ellipsoid of its multiplier: not worse than
    # the SDP's beyond the strict-margin inflation (~1e-5 here), the same to 2e-3
    assert np.sum(a**2) <= np.sum(b**2) * (1 + 2e-4)
    assert a == pytest.approx(b, rel=2e-3)
    assert verify_certificate(lyap.to_dict()).certified


def test_delay_free_lyapunov_bound_is_sound_against_l1_norm():
    M = np.array([[0.6, 0.5, 0.0], [0.0, 0.5, 0.4], [-0.2, 0.0, 0.7]])
    e, c = np.array([1.0, 0.0, 0.5]), np.array([1.0, -1.0, 0.0])
    sys = DelaySystem(A=M, E=e[:, None], C=c[None, :])
    cert = ultimate_bound(sys, 2.0, objective="outputs")
    assert cert.certified and cert.solver["name"] == "LYAPUNOV"
    peak = 2.0 * impulse_l1(M, np.zeros((3, 3)), e, c, 0, 3000)
    assert peak <= cert.bounds["outputs"][0] <= 3 * peak


def test_method_is_validated():
    sys = DelaySystem(A=[[0.5]], E=[[1.0]])
    with pytest.raises(LmiInputError) as info:
        ultimate_bound(sys, 1.0, method="fast")
    assert info.value.field == "method"
    with pytest.raises(LmiInputError) as info:
        ultimate_bound(sys, 1.0, 2, method="lyapunov")
    assert info.value.field == "method"


def test_varying_delay_output_objective_is_certified_and_sound():
    # regression: with E normalised by w_bar ||E|| only, P was ~1e-3 and this SDP search
    # ended on a spurious multiplier; the rough-bound scaling keeps P of order one
    by_output = ultimate_bound(_loop(1.0), 0.5, (1, 4), "jensen", objective="outputs")
    by_state = ultimate_bound(_loop(1.0), 0.5, (1, 4), "jensen")
    assert by_output.certified and by_state.certified
    assert by_output.bounds["outputs"][0] <= by_state.bounds["outputs"][0] * (1 + 1e-6)
    for d in range(1, 5):
        peak = 0.5 * impulse_l1(_LOOP_A, _LOOP_AD, _LOOP_E[:, 0], np.array([1.0, 0.0]), d, 4000)
        assert by_output.bounds["outputs"][0] >= peak
    assert verify_certificate(by_output.to_dict()).certified
