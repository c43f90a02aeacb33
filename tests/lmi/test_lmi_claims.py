"""Every field a certificate states is re-derived by the checker or refused.

Each tampered certificate gets a fresh digest, so that only the re-derivation can catch it;
the untampered certificate passing is the reference.
"""

import copy
import json

import numpy as np
import pytest
from lmi_cases import sg_system

from lmi import (
    CertificateError,
    Delay,
    DelaySystem,
    LmiInputError,
    SumTerm,
    bound_sum,
    certify,
    exact,
    gaussian_bound,
    peak_gain,
    ultimate_bound,
    verify_certificate,
    verify_certificates,
)
from lmi.certificate import Certificate, Verdict, content_digest, save_certificates
from lmi.check import recheck
from lmi.cli import main
from lmi.continuous import delay_independent_interval, jensen_interval
from lmi.solve import solve_program

#: x' = -x + 2 x(t - h): the characteristic root of s + 1 = 2 e^{-sh} is real and positive
#: for every h >= 0 (f(s) = s + 1 - 2 e^{-sh} has f(0) = -1 < 0 and f -> inf).
UNSTABLE = {"name": "x' = -x + 2 x(t-h)", "domain": "continuous", "A": [[-1.0]], "Ad": [[2.0]]}


def _redigest(data):
    data["digest"] = content_digest(data)
    return data


def _refused(data, field, earlier=None):
    with pytest.raises(CertificateError) as err:
        verify_certificate(_redigest(data), earlier)
    assert err.value.field == field, str(err.value)
    return err.value


@pytest.fixture(scope="module")
def stability():
    return certify(sg_system(), "wirtinger", 5.0).to_dict()


@pytest.fixture(scope="module")
def ellipsoid():
    sys = DelaySystem(A=[[0.5]], Ad=[[0.2]], E=[[1.0]], C=[[2.0]], domain="discrete")
    cert = ultimate_bound(sys, 1.0, 2, "jensen").to_dict()
    assert cert["verdict"] == "CERTIFIED"
    return cert


def test_the_unstable_example_is_unstable_at_every_delay():
    # independent reference (spectral discretisation): a root in the right half-plane
    for h in (0.0, 0.5, 0.75, 1.0, 3.0):
        assert exact.rightmost_root(np.array([[-1.0]]), np.array([[2.0]]), h).real > 0.1


@pytest.mark.parametrize("criterion", ["delay-independent", "jensen", "wirtinger"])
def test_negative_rate_is_refused_at_certify_time(tmp_path, capsys, criterion):
    doc = UNSTABLE | {"criterion": criterion, "delay": {"min": 0.5, "max": 1, "rate": -100}}
    path = tmp_path / "sys.json"
    path.write_text(json.dumps(doc))
    assert main(["certify", str(path)]) == 2
    err = capsys.readouterr()
    assert "delay.rate" in err.err and ">= 0" in err.err
    assert "CERTIFIED" not in err.out
    with pytest.raises(LmiInputError) as exc:
        certify(DelaySystem(A=[[-1.0]], Ad=[[2.0]], domain="continuous"), criterion,
                (0.5, 1.0, -100.0))  # fmt: skip
    assert exc.value.field == "delay.rate"


@pytest.mark.parametrize("builder", ["delay-independent", "jensen"])
def test_negative_rate_certificate_is_refused_by_check(tmp_path, capsys, builder):
    """The vacuous LMIs are feasible (the solver finds matrices that pass the re-check of
    those LMIs), so only the rate's validation stops the forged claim."""
    system = DelaySystem(A=[[-1.0]], Ad=[[2.0]], domain="continuous")
    if builder == "delay-independent":
        program = delay_independent_interval(system, -100.0)
    else:
        program = jensen_interval(system, 0.5, 1.0, -100.0)
    out = solve_program(program, reuse=False)
    check = recheck(program, out.values, 1e-9)
    assert check.passed  # the negative rate makes the LMIs hold for an unstable system
    forged = Certificate(
        kind="stability", system=system.to_dict(),
        delay={"min": 0.5, "max": 1.0, "rate": -100.0}, criterion=builder,
        verdict=Verdict.CERTIFIED, required_margin=1e-9, margins=dict(check.margins),
        matrices=dict(out.values),
    )  # fmt: skip
    with pytest.raises(CertificateError) as err:
        verify_certificate(forged.to_dict())
    assert err.value.field == "delay.rate"
    path = tmp_path / "forged.json"
    save_certificates(path, [forged])
    assert main(["check", str(path)]) == 2
    assert "delay.rate" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("rate", "ok"),
    [(0.0, True), (0.5, True), (1.0, True), (7.5, True), (None, True), (-1e-9, False),
     (float("nan"), False), (float("inf"), False), ("fast", False), (True, False)],
)  # fmt: skip
def test_rate_values(rate, ok):
    if ok:
        assert Delay.interval(0.5, 1.0, rate).rate == rate
    else:
        with pytest.raises(LmiInputError) as err:
            Delay.interval(0.5, 1.0, rate)
        assert err.value.field == "delay.rate"


def test_rate_semantics():
    sys = sg_system()
    # rate >= 1: Jensen and Wirtinger hold for any delay in the interval (no rate term)
    fast = certify(sys, "jensen", (0.5, 1.0, 1.5))
    unknown = certify(sys, "jensen", (0.5, 1.0))
    assert fast.certified and unknown.certified
    assert set(fast.matrices) == set(unknown.matrices)  # no S3
    with pytest.raises(LmiInputError, match="rate"):
        certify(sys, "delay-independent", (0.5, 1.0, 1.0))
    # min == max: the constant delay (dh/dt = 0 <= any rate >= 0)
    same = certify(sys, "wirtinger", (2.0, 2.0, 0.0))
    const = certify(sys, "wirtinger", 2.0)
    assert same.certified and set(same.matrices) == set(const.matrices)
    # a rate belongs to a time-varying delay
    with pytest.raises(LmiInputError) as err:
        Delay.from_json({"value": 2.0, "rate": 0.5})
    assert err.value.field == "delay.rate"
    with pytest.raises(LmiInputError) as err:
        Delay(2.0, 2.0, False, 0.5)
    assert err.value.field == "delay.rate"


def test_required_margin_above_the_measured_one_is_refused(stability):
    assert verify_certificate(stability).certified
    data = copy.deepcopy(stability)
    measured = min(data["margins"].values())
    data["required_margin"] = 10 * measured  # the matrices clear 1e-9, not this
    _refused(data, "matrices")
    data = copy.deepcopy(stability)
    data["required_margin"] = 1e-13  # below what the checker accepts
    _refused(data, "required_margin")


@pytest.mark.parametrize("factor", [1 + 1e-4, 1 - 1e-3, 1.05])
def test_stored_margin_off_by_more_than_1e6_is_refused(stability, factor):
    data = copy.deepcopy(stability)
    key = sorted(data["margins"])[0]
    data["margins"][key] *= factor
    _refused(data, f"margins.{key}")


def test_stored_margin_within_round_off_is_accepted(stability):
    data = copy.deepcopy(stability)
    for key in data["margins"]:
        data["margins"][key] *= 1 + 1e-9
    assert verify_certificate(_redigest(data)).certified


@pytest.mark.parametrize("value", ["inf", "-inf", "nan", "1e-3", True, None])
def test_non_numeric_or_infinite_margin_is_refused(stability, value):
    data = copy.deepcopy(stability)
    key = sorted(data["margins"])[0]
    data["margins"][key] = value
    _refused(data, f"margins.{key}")


def test_extra_or_missing_margin_is_refused(stability):
    data = copy.deepcopy(stability)
    data["margins"]["lmi:extra"] = 1.0
    _refused(data, "margins.lmi:extra")
    data = copy.deepcopy(stability)
    key = sorted(data["margins"])[0]
    data["margins"].pop(key)
    assert "missing" in str(_refused(data, f"margins.{key}"))


@pytest.mark.parametrize(
    ("key", "value"),
    [("iss_gain", lambda v: v * (1 + 1e-6)), ("iss_gain", lambda v: 0.5 * v),
     ("state", lambda v: v * (1 - 1e-6)), ("decay", lambda v: v * 0.9),
     ("decay", lambda v: "0.5"), ("state", lambda v: "-inf"), ("iss_gain", lambda v: None)],
)  # fmt: skip
def test_tampered_ellipsoid_bound_is_refused(ellipsoid, key, value):
    assert verify_certificate(ellipsoid).certified
    data = copy.deepcopy(ellipsoid)
    data["bounds"][key] = value(data["bounds"][key])
    _refused(data, f"bounds.{key}")


def test_decay_is_rederived_from_the_multiplier(ellipsoid):
    b, p = ellipsoid["bounds"], ellipsoid["parameters"]
    assert b["decay"] == pytest.approx(1.0 - p["lam"], rel=1e-12)  # discrete: rho = 1 - lam
    data = copy.deepcopy(ellipsoid)
    data["bounds"].pop("decay")
    _refused(data, "bounds.decay")


@pytest.mark.parametrize(
    ("where", "key"),
    [("bounds", "guaranteed_for_all_delays"), ("matrices", "Z")],
)
def test_fields_nothing_rederives_are_refused(stability, ellipsoid, where, key):
    for cert in (stability, ellipsoid):
        data = copy.deepcopy(cert)
        data[where][key] = 1.0 if where == "bounds" else [[1.0]]
        _refused(data, f"{where}.{key}")
    data = copy.deepcopy(stability)
    data["claim"] = "stable for every delay"
    _refused(data, "claim")


def test_caller_annotations_are_named_as_not_rederived(ellipsoid):
    data = copy.deepcopy(ellipsoid)
    data["parameters"]["channel"] = "w"
    data["parameters"]["one_axis_of_three"] = {"how": ["any", "JSON"]}
    report = verify_certificate(_redigest(data))
    assert report.certified
    assert "annotations, not re-derived: channel, one_axis_of_three" in report.summary
    data["parameters"]["lam"] = "0.5"  # a parameter the checker uses is never an annotation
    _refused(data, "parameters.lam")


def test_gaussian_fields():
    g = gaussian_bound([[0.5, 0.1], [0.0, 0.3]], [[1.0], [0.5]], sigma=0.1, probability=0.9)
    cert = g.to_dict()
    assert verify_certificate(cert).certified
    for key, value in (("radius", "-inf"), ("radius", -1.0), ("spectral_radius", "0.5"),
                       ("residual", 1e-3), ("error_bound", "inf")):  # fmt: skip
        data = copy.deepcopy(cert)
        data["bounds"][key] = value
        _refused(data, f"bounds.{key}")
    data = copy.deepcopy(cert)
    data["margins"]["spectral"] = "inf"
    _refused(data, "margins.spectral")
    data = copy.deepcopy(cert)
    data["bounds"]["note"] = 1.0
    _refused(data, "bounds.note")


def test_peak_gain_fields():
    cert = peak_gain([[0.5, 0.2], [0.0, 0.4]], [[1.0], [0.3]], [[1.0, 0.0]]).to_dict()
    assert verify_certificate(cert).certified
    for key, change in (("partial", lambda v: v * 0.5), ("tail", lambda v: 2 * v + 1e-3),
                        ("spectral_radius", lambda v: 0.1), ("tail_fraction", lambda v: 0.0),
                        ("gain", lambda v: "inf")):  # fmt: skip
        data = copy.deepcopy(cert)
        data["bounds"][key] = change(data["bounds"][key])
        _refused(data, f"bounds.{key}")
    data = copy.deepcopy(cert)
    data["parameters"]["statement"] = "sup ||y|| <= gain * sup ||w|| for any A"
    _refused(data, "parameters.statement")


def test_sum_component_bounds_are_rederived(ellipsoid):
    items = [Certificate.from_dict(ellipsoid)]
    total = bound_sum(items, [SumTerm(0, "state", 2.0)]).to_dict()
    docs = [ellipsoid, total]
    assert all(r.certified for r in verify_certificates(docs))
    data = copy.deepcopy(total)
    data["bounds"]["component_bounds"][0] *= 0.5
    _refused(data, "bounds.component_bounds[0]", ([ellipsoid["digest"]],
             [verify_certificate(ellipsoid)]))  # fmt: skip
    data = copy.deepcopy(total)
    data["bounds"]["claim"] = 0.0
    _refused(data, "bounds.claim", ([ellipsoid["digest"]], [verify_certificate(ellipsoid)]))
