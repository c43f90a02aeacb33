"""Weighted sums of verified bounds: re-derived from the components, forgeries rejected."""

import copy
import json
import math
import re
from fractions import Fraction

import numpy as np
import pytest
from scipy import linalg, stats

import lmi.peak
import lmi.weighted_sum
from lmi import (
    CertificateError,
    DelaySystem,
    LmiInputError,
    SumTerm,
    Verdict,
    bound_sum,
    certify,
    gaussian_bound,
    peak_bound,
    ultimate_bound,
    verify_certificate,
    verify_certificates,
)
from lmi.certificate import content_digest, load_certificates
from lmi.cli import main
from lmi.weighted_sum import STATED_MARGIN, SUM_FORMAT, SUM_RTOL

A2 = np.array([[0.6, 0.3], [-0.2, 0.5]])
E2 = np.array([[40.0], [100.0]])  # large: the ellipsoid is solved in rescaled units
C2 = np.array([[1.0, 0.0], [1.0, -2.0]])
W_BAR = 0.5


def _redigest(data):
    data["digest"] = content_digest(data)
    return data


def _check(doc):
    return list(verify_certificates(doc))


@pytest.fixture(scope="module")
def components():
    """[stability, ellipsoid (scaled units), gaussian] as raw dictionaries."""
    stab = certify(DelaySystem(A=A2, domain="discrete"), "delay-independent", 0)
    ell = ultimate_bound(DelaySystem(A=A2, E=E2, C=C2), W_BAR, 0, "delay-independent",
                         objective="outputs")  # fmt: skip
    assert ell.certified and ell.parameters["scaling"]["state"] != 1.0
    g = gaussian_bound([[0.5]], [[1.0]], sigma=0.2, probability=0.95)
    return [stab.to_dict(), ell.to_dict(), g.to_dict()]


TERMS = [SumTerm(1, "output_norm", 3.0, per_unit=True, label="channel 1"),
         SumTerm(2, "radius", 2.0, label="noise")]  # fmt: skip


@pytest.fixture(scope="module")
def doc(components):
    s = bound_sum(components, TERMS, offsets={"computed response": 0.25}, name="total")
    return [*components, s.to_dict()]


def _reference_peak(P, C):
    """sqrt of the largest generalised eigenvalue of (C^T C, P): = lam_max(C P^-1 C^T)."""
    return math.sqrt(float(linalg.eigh(C.T @ C, P, eigvals_only=True)[-1]))


def test_peak_bound_against_an_independent_route_and_an_attained_point():
    rng = np.random.default_rng(7)
    for n, m in ((1, 1), (4, 2), (12, 3)):
        M = rng.standard_normal((n, n))
        P = M @ M.T + 1e-3 * np.eye(n)
        C = rng.standard_normal((m, n))
        ref = _reference_peak(P, C)
        got = peak_bound(P, C)
        assert ref <= got <= ref * (1 + 1e-6)
        # the maximiser x* = P^-1 C^T u / sqrt(u' C P^-1 C^T u) is on the ellipsoid's boundary
        G = C @ np.linalg.solve(P, C.T)
        lam, U = np.linalg.eigh(G)
        x = np.linalg.solve(P, C.T @ U[:, -1]) / math.sqrt(lam[-1])
        assert x @ P @ x == pytest.approx(1.0, rel=1e-9)
        assert np.linalg.norm(C @ x) <= got
        # C = None: the state bound 1 / sqrt(lam_min(P))
        state = 1.0 / math.sqrt(float(linalg.eigh(P, eigvals_only=True)[0]))
        assert state <= peak_bound(P) <= state * (1 + 1e-6)


def test_peak_bound_refuses_an_indefinite_P():
    with pytest.raises(CertificateError, match=r"matrices\.P"):
        peak_bound(np.diag([1.0, -1e-3]), np.eye(2))


def test_consistent_sum_is_accepted_and_matches_closed_forms(doc):
    reports = _check(doc)
    assert all(r.certified for r in reports)
    assert reports[-1].kind == "sum" and "re-checked" in reports[-1].summary
    s = doc[-1]
    # independent reference: the ellipsoid's output peak from its stored P by another route,
    # per unit of w_bar; the scalar Gaussian's exact radius z_(0.975) * sigma / sqrt(1 - a^2)
    P = np.array(doc[1]["matrices"]["P"])
    peak = _reference_peak(P, C2) / W_BAR
    radius = stats.norm.ppf(0.975) * 0.2 / math.sqrt(0.75)
    exact = 3.0 * peak + 2.0 * radius + 0.25
    recomputed = reports[-1].verified["total"]
    assert exact <= recomputed <= exact * (1 + 1e-6)
    # stated with the builder's upward margin, so the checker needs no downward tolerance
    assert recomputed * (1 + STATED_MARGIN) <= s["bounds"]["total"]
    assert s["bounds"]["total"] <= recomputed * (1 + STATED_MARGIN) * (1 + 1e-15)
    assert s["parameters"]["sum_format"] == SUM_FORMAT


def test_per_unit_is_the_bound_divided_by_w_bar(components):
    one = bound_sum(components, [SumTerm(1, "output_norm", 1.0)]).bounds["total"]
    unit = bound_sum(components, [SumTerm(1, "output_norm", 1.0, per_unit=True)]).bounds["total"]
    assert unit == pytest.approx(one / W_BAR, rel=1e-15)
    # the LMI is linear in w_bar: a certificate at w_bar = 1 gives about the same unit bound
    at_one = ultimate_bound(DelaySystem(A=A2, E=E2, C=C2), 1.0, 0, "delay-independent",
                            objective="outputs").to_dict()  # fmt: skip
    ref = bound_sum([at_one], [SumTerm(0, "output_norm", 1.0, per_unit=True)]).bounds["total"]
    assert unit == pytest.approx(ref, rel=1e-4)


def test_cli_prints_the_sum_and_exits_0(tmp_path, doc, capsys):
    path = tmp_path / "cert.json"
    path.write_text(json.dumps({"certificates": doc}))
    assert main(["check", str(path)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[-1].startswith("[3] sum/weighted-sum: CERTIFIED re-checked, total: stated ")
    assert "[1] ellipsoid output_norm per unit" in out[-1] and "computed response" in out[-1]


def test_forged_total_is_rejected_even_with_a_new_digest(tmp_path, doc, capsys):
    bad = copy.deepcopy(doc)
    recomputed = _check(doc)[-1].verified["total"]
    bad[-1]["bounds"]["total"] = 0.9 * recomputed
    _redigest(bad[-1])
    with pytest.raises(CertificateError, match=r"bounds\.total") as err:
        _check(bad)
    assert f"{recomputed!r}" in str(err.value) and "[1] ellipsoid" in str(err.value)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"certificates": bad}))
    assert main(["check", str(path)]) == 2
    assert "CertificateError" in capsys.readouterr().err
    # a total above the recomputed one is conservative: accepted
    ok = copy.deepcopy(doc)
    ok[-1]["bounds"]["total"] = 1.5 * recomputed
    assert _check([*ok[:-1], _redigest(ok[-1])])[-1].certified


def test_changed_weight_is_rejected(doc):
    up = copy.deepcopy(doc)
    up[-1]["parameters"]["terms"][0]["weight"] = 3.5  # the stated total no longer covers it
    with pytest.raises(CertificateError, match=r"bounds\.total"):
        _check([*up[:-1], _redigest(up[-1])])
    down = copy.deepcopy(doc)
    down[-1]["parameters"]["terms"][0]["weight"] = 2.5  # the stated term is not w * b
    with pytest.raises(CertificateError, match=r"bounds.terms\[0\]"):
        _check([*down[:-1], _redigest(down[-1])])


@pytest.mark.parametrize(("index", "field", "bound"), [(1, "outputs", "output:1"),
                                                       (2, "radius", "radius")])  # fmt: skip
def test_forged_component_bound_field_does_not_fool_the_sum(components, index, field, bound):
    """A component's stored bound lowered within its own check's tolerance (digest redone):
    the component still verifies, but a sum stated from the stored field is refused, because
    the sum is recomputed from the verified P / covariance."""
    comps = copy.deepcopy(components)
    stored = comps[index]["bounds"][field]
    if isinstance(stored, list):
        stored[1] *= 1 - 5e-10
        value = stored[1]
    else:
        value = comps[index]["bounds"][field] = stored * (1 - 5e-10)
    _redigest(comps[index])
    assert verify_certificate(comps[index]).certified
    s = bound_sum(comps, [SumTerm(index, bound, 1.0)]).to_dict()
    assert s["bounds"]["total"] > value  # the builder recomputes too
    s["bounds"]["total"] = value  # what the stored field gives
    with pytest.raises(CertificateError, match="below the recomputed"):
        _check([*comps, _redigest(s)])


def test_missing_component_is_rejected(doc):
    bad = copy.deepcopy(doc)
    bad[-1]["parameters"]["terms"][1]["index"] = 3  # the sum itself
    with pytest.raises(CertificateError, match=r"component \[3\] is missing"):
        _check([*bad[:-1], _redigest(bad[-1])])
    with pytest.raises(CertificateError, match=r"component \[1\] is missing"):
        _check([doc[0], doc[-1]])  # the components were dropped from the file


def test_uncertified_component_is_rejected(components, doc):
    unstable = ultimate_bound(DelaySystem(A=[[1.2]], E=[[1.0]], C=[[1.0]]), 1.0).to_dict()
    assert unstable["verdict"] == Verdict.NOT_CERTIFIED.value
    comps = [components[0], unstable, components[2]]
    # built over it: the sum claims NOT CERTIFIED (exit code 1, like any such claim)
    claim = bound_sum(comps, TERMS).to_dict()
    assert claim["verdict"] == Verdict.NOT_CERTIFIED.value
    assert not _check([*comps, claim])[-1].certified
    # a CERTIFIED sum pointing at it (digest redone): refused
    bad = copy.deepcopy(doc[-1])
    bad["parameters"]["terms"][0]["digest"] = unstable["digest"]
    with pytest.raises(CertificateError, match=r"component \[1\] \(ellipsoid\) is not certified"):
        _check([*comps, _redigest(bad)])


def test_wrong_kind_and_digest_mismatch_are_rejected(components, doc):
    bad = copy.deepcopy(doc)
    bad[-1]["parameters"]["terms"][0]["index"] = 0  # the stability certificate
    with pytest.raises(CertificateError, match="kind"):
        _check([*bad[:-1], _redigest(bad[-1])])
    with pytest.raises(LmiInputError, match="no bound to sum"):
        bound_sum(components, [SumTerm(0, "state", 1.0)])
    # another (valid) ellipsoid in place of the one the sum was made from
    other = copy.deepcopy(doc)
    other[1]["system"]["name"] = "renamed"
    _redigest(other[1])
    assert verify_certificate(other[1]).certified
    with pytest.raises(CertificateError, match="digest differs"):
        _check(other)


@pytest.mark.parametrize("weight", [-1.0, "nan", "inf", True])
def test_bad_weight_is_refused_with_a_named_error(components, doc, weight):
    bad = copy.deepcopy(doc)
    bad[-1]["parameters"]["terms"][1]["weight"] = weight
    with pytest.raises(CertificateError, match=r"parameters.terms\[1\].weight"):
        _check([*bad[:-1], _redigest(bad[-1])])
    if weight == -1.0:
        with pytest.raises(LmiInputError, match=r"terms\[0\].weight.*non-negative"):
            bound_sum(components, [SumTerm(1, "state", -1.0)])
        with pytest.raises(LmiInputError, match="offsets"):
            bound_sum(components, TERMS, offsets={"x": -0.1})


def test_unknown_bound_and_lone_sum(components, doc):
    with pytest.raises(LmiInputError, match="unknown bound"):
        bound_sum(components, [SumTerm(1, "radius", 1.0)])
    with pytest.raises(LmiInputError, match="output 2 of 2"):
        bound_sum(components, [SumTerm(1, "output:2", 1.0)])
    with pytest.raises(LmiInputError, match="per_unit"):
        bound_sum(components, [SumTerm(2, "radius", 1.0, per_unit=True)])
    with pytest.raises(CertificateError, match="whole file"):
        verify_certificate(doc[-1])


def test_ellipsoid_bound_names(components):
    P = np.array(components[1]["matrices"]["P"])
    lam_min = float(linalg.eigh(P, eigvals_only=True)[0])
    state = bound_sum(components, [SumTerm(1, "state", 1.0)]).bounds["total"]
    assert 1 / math.sqrt(lam_min) <= state <= (1 + 1e-6) / math.sqrt(lam_min)
    c = C2[1]
    out1 = bound_sum(components, [SumTerm(1, "output:1", 1.0)]).bounds["total"]
    ref = math.sqrt(c @ linalg.solve(P, c))
    assert ref <= out1 <= ref * (1 + 1e-6)


def test_recomputed_total_is_above_the_exact_sum_of_its_float_terms(components):
    """Outward rounding: the recomputed terms and total are upper bounds of the exact
    (rational) products and sum of the float component bounds, weights and offsets."""
    terms = [SumTerm(1, "output:0", 0.1), SumTerm(2, "radius", 1 / 3),
             SumTerm(1, "state", 1.7, per_unit=True)]  # fmt: skip
    offsets = {"a": 0.3, "b": 1e-5}
    s = bound_sum(components, terms, offsets=offsets).to_dict()
    report = _check([*components, s])[-1]
    comp = s["bounds"]["component_bounds"]
    exact_parts = [Fraction(t.weight) * Fraction(b) for t, b in zip(terms, comp, strict=True)]
    for part, exact in zip(s["bounds"]["terms"], exact_parts, strict=True):
        assert Fraction(part) >= exact
    exact_total = sum(exact_parts) + sum(Fraction(v) for v in offsets.values())
    assert Fraction(report.verified["total"]) >= exact_total
    assert Fraction(s["bounds"]["total"]) >= exact_total * (1 + Fraction(STATED_MARGIN))


def test_peak_bound_refuses_a_solve_off_by_more_than_its_inflation(monkeypatch):
    """The round-off safety test of peak_bound is what makes a wrong solve harmless: a
    linear solve perturbed far beyond the inflation (1e-6 relative, P well conditioned)
    must be refused, one perturbed within it (1e-14) still gives an upper bound."""
    rng = np.random.default_rng(3)
    M = rng.standard_normal((4, 4))
    P = M @ M.T + np.eye(4)
    C = rng.standard_normal((2, 4))
    ref = _reference_peak(P, C)
    exact_solve = np.linalg.solve
    for scale, refused in ((1 - 1e-6, True), (1 - 1e-14, False)):
        monkeypatch.setattr(lmi.peak.np.linalg, "solve",
                            lambda a, b, s=scale: s * exact_solve(a, b))  # fmt: skip
        if refused:
            with pytest.raises(CertificateError, match=r"matrices\.P.*cannot be certified"):
                peak_bound(P, C)
        else:
            assert ref <= peak_bound(P, C) <= ref * (1 + 1e-6)
        monkeypatch.undo()


def test_stated_total_needs_no_downward_tolerance(components, doc):
    recomputed = _check(doc)[-1].verified["total"]
    # one float below the recomputed total: refused (format 2 has no downward tolerance)
    low = copy.deepcopy(doc[-1])
    low["bounds"]["total"] = math.nextafter(recomputed, 0.0)
    with pytest.raises(CertificateError, match=r"bounds\.total: stated .* below the recomputed"):
        _check([*doc[:-1], _redigest(low)])
    equal = copy.deepcopy(doc[-1])
    equal["bounds"]["total"] = recomputed
    assert _check([*doc[:-1], _redigest(equal)])[-1].certified
    # a sum of a Gaussian radius alone (no peak_bound inflation) is stated with a margin too
    g = bound_sum(components, [SumTerm(2, "radius", 1.0)]).to_dict()
    got = _check([*components, g])[-1].verified["total"]
    assert g["bounds"]["total"] >= got * (1 + STATED_MARGIN) > got


def _legacy(sum_cert, total):
    """The sum as written before sum_format existed (total = the recomputed one, no margin)."""
    old = copy.deepcopy(sum_cert)
    del old["parameters"]["sum_format"]
    old["bounds"]["total"] = total
    return _redigest(old)


def test_format_1_sums_keep_the_old_relative_tolerance_and_say_so(doc):
    recomputed = _check(doc)[-1].verified["total"]
    exact = _check([*doc[:-1], _legacy(doc[-1], recomputed)])[-1]
    assert exact.certified and "sum format 1" not in exact.summary
    within = _check([*doc[:-1], _legacy(doc[-1], recomputed * (1 - 0.5 * SUM_RTOL))])[-1]
    assert within.certified and "sum format 1: stated total accepted within" in within.summary
    with pytest.raises(CertificateError, match=r"bounds\.total.*sum format 1"):
        _check([*doc[:-1], _legacy(doc[-1], recomputed * (1 - 2 * SUM_RTOL))])
    for fmt in (3, True, "2"):
        bad = copy.deepcopy(doc[-1])
        bad["parameters"]["sum_format"] = fmt
        with pytest.raises(CertificateError, match=r"parameters\.sum_format: unknown"):
            _check([*doc[:-1], _redigest(bad)])


def _cli_check(tmp_path, capsys, text):
    path = tmp_path / "cert.json"
    path.write_text(text)
    code = main(["check", str(path)])
    return code, capsys.readouterr().err


def _set(path, value):
    def edit(cert):
        *keys, last = path
        for k in keys:
            cert = cert[k]
        cert[last] = value

    return edit


HUGE = 10**400  # a valid JSON integer, too large for a float


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (_set(("parameters", "terms", 0, "weight"), HUGE),
         r"parameters\.terms\[0\]\.weight: integer too large"),
        (_set(("bounds", "total"), HUGE), r"bounds\.total: integer too large"),
        (_set(("bounds", "terms", 1), HUGE), r"bounds\.terms\[1\]: integer too large"),
        (_set(("parameters", "offsets", 0, "value"), HUGE),
         r"parameters\.offsets\[0\]: integer too large"),
        (_set(("parameters", "terms", 0, "bound"), "output:\u00b2"),  # superscript two
         r"parameters\.terms\[0\]\.bound: unknown bound 'output:\u00b2'"),
        (_set(("parameters", "terms", 0, "bound"), "output:\u0661"),  # Arabic-Indic one
         r"parameters\.terms\[0\]\.bound: unknown bound 'output:\u0661'"),
        (_set(("parameters",), [1, 2]), r"parameters: expected a JSON object, got list"),
        (_set(("bounds",), [1.0]), r"bounds: expected a JSON object, got list"),
        (_set(("parameters", "terms", 0), [1]), r"parameters\.terms\[0\]: expected an object"),
        (_set(("required_margin",), HUGE), r"required_margin: integer too large for a float"),
        (_set(("kind",), "summ"), r"kind: unknown kind 'summ'; known: \[.*'sum'"),
    ],
)  # fmt: skip
def test_malformed_sum_fields_exit_2_with_a_named_error(tmp_path, capsys, doc, edit, message):
    bad = copy.deepcopy(doc)
    edit(bad[-1])
    _redigest(bad[-1])
    with pytest.raises(CertificateError, match=message):
        _check(bad)
    code, err = _cli_check(tmp_path, capsys, json.dumps({"certificates": bad}))
    assert code == 2
    assert re.search(r"error: CertificateError: " + message, err), err


def test_output_index_in_ascii_digits_is_still_accepted(components):
    assert bound_sum(components, [SumTerm(1, "output:01", 1.0)]).certified


@pytest.mark.parametrize(
    ("token", "message"),
    [("NaN", "non-finite number NaN"), ("Infinity", "non-finite number Infinity"),
     ("-Infinity", "non-finite number -Infinity"), ("1" + "0" * 5000, "digits"),
     ("[" * 100_000 + "]" * 100_000, "nesting too deep")],
)  # fmt: skip
def test_json_the_loader_cannot_take_exits_2_with_a_named_error(
    tmp_path, capsys, doc, token, message
):
    text = json.dumps({"certificates": doc}).replace('"weight": 3.0', f'"weight": {token}', 1)
    assert token in text
    with pytest.raises(CertificateError, match=r"^json: .*" + re.escape(message)):
        path = tmp_path / "direct.json"
        path.write_text(text)
        load_certificates(path)
    code, err = _cli_check(tmp_path, capsys, text)
    assert code == 2
    assert "error: CertificateError: json: " in err and message in err


def test_non_finite_number_in_a_dictionary_is_a_named_error(doc):
    bad = copy.deepcopy(doc)
    bad[-1]["bounds"]["total"] = math.nan
    with pytest.raises(CertificateError, match=r"^certificate: non-finite number"):
        _check(bad)
