"""max_delay claims only delays it covers as a whole, reports islands, and check re-derives it.

Ground truth is LMI-free (:mod:`lmi.exact`): the crossing delays of the characteristic
quasi-polynomial with a spectral test between them (continuous), the lifted matrix's spectral
radius (discrete).
"""

import json
import math

import numpy as np
import pytest

from lmi import (
    CertificateError,
    Delay,
    DelaySystem,
    LmiInputError,
    certify,
    exact,
    max_delay,
    save_certificates,
    verify_certificates,
)
from lmi.certificate import content_digest
from lmi.check import recheck
from lmi.cli import main
from lmi.criteria import build_stability_program
from lmi.delay_range import covered_set, range_program
from lmi.maxdelay import certify_range

#: Stable for h < 1.5693, unstable in (1.5693, 2.2164), stable again up to 4.1958.
ISLAND = {
    "domain": "continuous",
    "A": [[0, 1], [-5.458965324601013, -0.15935290885961503]],
    "Ad": [[0, 0], [0.43508723801735183, -0.0669607304854547]],
    "delay": 2.8,
    "criterion": "bessel-legendre-4",
}


def island_system() -> DelaySystem:
    return DelaySystem(A=ISLAND["A"], Ad=ISLAND["Ad"], domain="continuous")


def random_island_system(rng: np.random.Generator, n: int) -> tuple[DelaySystem, list]:
    """A lightly damped oscillator (plus a stable mode if n = 3) with a small delayed
    feedback whose exact constant-delay stability set has at least two intervals."""
    while True:
        w, z = rng.uniform(1.5, 3.0), rng.uniform(0.01, 0.06)
        A = np.array([[0.0, 1.0], [-w * w, -2 * z * w]])
        Ad = np.zeros((2, 2))
        Ad[1] = rng.normal(scale=0.4, size=2)
        if n == 3:
            A = np.block([[A, rng.normal(scale=0.2, size=(2, 1))],
                          [np.zeros((1, 2)), np.array([[-rng.uniform(0.5, 2.0)]])]])  # fmt: skip
            Ad = np.block([[Ad, np.zeros((2, 1))], [rng.normal(scale=0.2, size=(1, 3))]])
        truth = exact.stability_intervals(A, Ad, 12.0)
        if len(truth) >= 2 and truth[0][0] == 0.0 and truth[1][1] - truth[1][0] > 0.3:
            return DelaySystem(A=A, Ad=Ad, domain="continuous"), truth


def inside_truth(lo: float, hi: float, truth: list) -> bool:
    """[lo, hi] lies in one exact stability interval (no crossing delay inside)."""
    return any(a <= lo and hi <= b for a, b in truth)


def reverify(res) -> list:
    return list(verify_certificates([c.to_dict() for c in [*res.certificates, res.claim()]]))


@pytest.fixture(scope="module")
def island_result():
    return max_delay(island_system(), "bessel-legendre-4", tol=1e-3)


def test_island_example_claims_only_stable_delays_and_reports_the_island(island_result):
    sys = island_system()
    truth = exact.stability_intervals(sys.A, sys.Ad, 10.0)
    assert truth[0][1] == pytest.approx(1.5693, abs=1e-3)
    assert truth[1] == pytest.approx((2.2164, 4.1958), abs=1e-3)
    r = island_result
    assert len(r.intervals) == 2  # the first interval and the island, not one range
    (a0, b0), (a1, b1) = r.intervals
    assert a0 == 0.0 and b0 > 0.99 * truth[0][1]  # close to the exact edge
    assert truth[0][1] < a1 < b1 < truth[1][1]
    for lo, hi in r.intervals:
        assert inside_truth(lo, hi, truth), (lo, hi)
    # the unstable gap is never claimed: the old search's "0 to 4.00052" would include 2.0
    assert exact.rightmost_root(sys.A, sys.Ad, 2.0).real > 0
    assert not any(lo <= 2.0 <= hi for lo, hi in r.intervals)
    assert (r.lower, r.upper) == (a0, b0)
    text = r.describe()
    assert "also in" in text and "not certified in between" in text


def test_island_claim_is_rederived_by_check(island_result):
    reports = reverify(island_result)
    assert all(rep.certified for rep in reports)
    assert reports[-1].kind == "delay-cover"
    assert reports[-1].verified["intervals"] == island_result.intervals
    kinds = {rep.kind for rep in reports[:-1]}
    assert kinds == {"delay-range"}


def test_range_certificate_matrices_pass_the_point_lmis_inside(island_result):
    # the concavity argument, checked independently: the stored matrices of each piece pass
    # the criterion's own constant-delay LMIs at random delays of the piece
    sys = island_system()
    rng = np.random.default_rng(5)
    for cert in island_result.certificates[::3]:
        lo, hi = cert.delay["min"], cert.delay["max"]
        for h in [lo, hi, *rng.uniform(lo, hi, 3)]:
            prog = build_stability_program(sys, "bessel-legendre-4", Delay.constant(float(h)))
            assert recheck(prog, cert.matrices, 0.0).passed, (lo, hi, h)


def test_range_certificate_is_sound_against_exact():
    sys = island_system()
    good = certify_range(sys, "bessel-legendre-4", 0.5, 1.2)
    assert good.certified
    for h in np.linspace(0.5, 1.2, 8):
        assert exact.rightmost_root(sys.A, sys.Ad, float(h)).real < 0
    # both ends stable, the unstable gap in between: no range certificate
    assert certify(sys, "bessel-legendre-4", 1.0).certified
    assert certify(sys, "bessel-legendre-4", 2.6).certified
    assert not certify_range(sys, "bessel-legendre-4", 1.0, 2.6).certified


def test_range_program_refuses_what_it_cannot_prove():
    sys = island_system()
    with pytest.raises(LmiInputError, match="delay"):
        range_program(sys, "wirtinger", 2.0, 1.0)
    with pytest.raises(LmiInputError, match="domain"):
        range_program(DelaySystem(A=[[0.5]], Ad=[[0.1]], domain="discrete"), "jensen", 0, 2)
    with pytest.raises(LmiInputError, match="range"):
        range_program(sys, "wirtinger", 0.0, math.inf)


def test_random_island_systems_claims_inside_exact_intervals():
    # a larger battery: examples/lmi/island_battery.py
    islands = 0
    for seed, n, crit in ((2024, 2, "bessel-legendre-2"), (7, 3, "bessel-legendre-3"),
                          (11, 2, "bessel-legendre-2")):  # fmt: skip
        sys, truth = random_island_system(np.random.default_rng(seed), n)
        r = max_delay(sys, crit, tol=5e-2, scan_points=8, scan_max=truth[1][1])
        assert r.found and r.intervals[0][0] == 0.0
        for lo, hi in r.intervals:
            assert inside_truth(lo, hi, truth), (seed, lo, hi, truth)
        assert reverify(r)[-1].certified
        islands += len(r.intervals) > 1
    assert islands >= 1  # not vacuous: some island beyond an unstable gap is certified


def test_bad_tolerance_is_a_named_error(capsys, tmp_path):
    sys = island_system()
    for tol in (0.0, -1.0, math.nan, math.inf, -math.inf, 1e-300, 2.0):
        with pytest.raises(LmiInputError, match="tol"):
            max_delay(sys, "jensen", tol=tol)
    path = tmp_path / "island.json"
    path.write_text(json.dumps(ISLAND))
    for tol in ("0", "-1", "nan", "inf", "1e-300"):
        assert main(["max-delay", str(path), "--tol", tol]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: LmiInputError: tol:") and err.count("\n") == 1


def test_solve_cap_stops_the_search_and_keeps_what_is_covered(capsys, tmp_path):
    sys = island_system()
    r = max_delay(sys, "wirtinger", tol=1e-3, max_solves=6)
    assert r.n_solves == 6
    assert "6 LMI solves (max_solves)" in r.stopped
    assert r.found  # what was covered before the cap is kept, and re-derivable
    truth = exact.stability_intervals(sys.A, sys.Ad, 10.0)
    assert all(inside_truth(lo, hi, truth) for lo, hi in r.intervals)
    assert reverify(r)[-1].certified
    with pytest.raises(LmiInputError, match="max_solves"):
        max_delay(sys, "wirtinger", max_solves=0)
    path = tmp_path / "island.json"
    path.write_text(json.dumps(ISLAND))
    assert main(["max-delay", str(path), "--criterion", "jensen", "--max-solves", "3"]) == 0
    assert "the cap of 3 LMI solves" in capsys.readouterr().out


def test_cli_out_file_is_checked_and_tampering_refused(tmp_path, capsys):
    doc = dict(ISLAND, criterion="wirtinger")
    path, out = tmp_path / "sys.json", tmp_path / "md.json"
    path.write_text(json.dumps(doc))
    assert (
        main(["max-delay", str(path), "--tol", "1e-3", "--scan-max", "2", "--out", str(out)]) == 0
    )
    text = capsys.readouterr().out
    assert "certified for every delay in [0, " in text and "delay-range" in text
    assert main(["check", str(out)]) == 0
    assert "delay-cover/wirtinger: CERTIFIED re-derived" in capsys.readouterr().out
    good = json.loads(out.read_text())
    claim = good["certificates"][-1]
    assert claim["kind"] == "delay-cover"
    sys = island_system()
    assert exact.rightmost_root(sys.A, sys.Ad, 2.0).real > 0

    def refused(edit) -> str:
        bad = json.loads(json.dumps(good))
        edit(bad["certificates"])
        for c in bad["certificates"]:
            c["digest"] = content_digest(c)
        # a claim edited after the fact: the digest of each piece still matches
        bad["certificates"][-1]["parameters"]["terms"] = [
            dict(t, digest=bad["certificates"][t["index"]]["digest"])
            for t in bad["certificates"][-1]["parameters"]["terms"]
        ]
        bad["certificates"][-1]["digest"] = content_digest(bad["certificates"][-1])
        out.write_text(json.dumps(bad))
        assert main(["check", str(out)]) == 2
        return capsys.readouterr().err

    def widen(certs):  # claim up to 2.0, in the unstable gap
        certs[-1]["bounds"]["intervals"][0]["max"] = 2.0

    assert "not covered" in refused(widen)

    def drop_middle_piece(certs):
        by = certs[-1]["bounds"]["intervals"][0]["by"]
        by.remove(by[len(by) // 2])

    assert "not covered" in refused(drop_middle_piece)

    def stretch_piece(certs):  # a piece's range edited: its matrices do not prove it
        certs[-2]["delay"]["max"] = 2.0
        certs[-1]["bounds"]["intervals"][0]["max"] = 2.0

    assert "matrices" in refused(stretch_piece)

    # fields nothing re-derives are refused, in a piece and in the claim
    def piece_margin(certs):
        certs[-2]["margins"]["spare"] = 1.0

    assert "margins.spare" in refused(piece_margin)

    def piece_rate(certs):  # a range of constant delays has no rate
        certs[-2]["delay"]["rate"] = 0.5

    assert "delay" in refused(piece_rate)

    def piece_bound(certs):
        certs[-2]["bounds"]["upper"] = 9.0

    assert "bounds.upper" in refused(piece_bound)

    def claim_matrices(certs):
        certs[-1]["matrices"] = {"P": [[1.0]]}

    assert "matrices" in refused(claim_matrices)

    def claim_bound(certs):
        certs[-1]["bounds"]["upper"] = 9.0

    assert "bounds.upper" in refused(claim_bound)


def test_discrete_claims_every_integer_and_check_needs_each_one(tmp_path):
    # stable for d = 1..7 and 10..14 (unstable at 0, 8, 9); Wirtinger certifies 1..4
    A = [[0.3369949953498712, -0.5698494297159291], [0.39297507290260936, 0.6776009528214666]]
    Ad = [[0.39361199104349937, -0.7156183838097738],
          [0.03338300362955231, -0.05593997943168891]]  # fmt: skip
    sys = DelaySystem(A=A, Ad=Ad, domain="discrete")
    r = max_delay(sys, "wirtinger", scan_max=16, cap=30)
    assert r.found and r.lower >= 1
    for lo, hi in r.intervals:
        for d in range(int(lo), int(hi) + 1):
            assert exact.discrete_stable(sys.A, sys.Ad, d), d
    assert not exact.discrete_stable(sys.A, sys.Ad, 0)
    assert r.searched_to == 16
    items = [c.to_dict() for c in [*r.certificates, r.claim()]]
    assert list(verify_certificates(items))[-1].certified
    # remove the certificate of one integer in the middle: the claim no longer re-derives
    claim = r.claim()
    by = claim.bounds["intervals"][0]["by"]
    assert len(by) >= 3
    claim.bounds["intervals"][0]["by"] = [by[0], *by[2:]]
    items[-1] = claim.to_dict()
    with pytest.raises(CertificateError, match="not covered"):
        list(verify_certificates(items))


def test_varying_claim_is_one_interval_certificate():
    sys = island_system()
    r = max_delay(sys, "wirtinger", varying=True, tol=1e-3)
    assert r.found and r.lower == 0.0 and len(r.intervals) == 1
    truth = exact.stability_intervals(sys.A, sys.Ad, 10.0)
    assert r.upper < truth[0][1]
    (cert,) = r.certificates
    assert cert.delay["max"] == r.upper
    rep = reverify(r)[-1]
    assert rep.certified and "time-varying" in rep.summary


def test_what_one_certificate_covers():
    # a constant-delay claim: points, ranges, intervals with a rate >= 0 (dh/dt = 0)
    assert covered_set("stability", "jensen", {"value": 2.0}, False, True) == (2.0, 2.0)
    assert covered_set("delay-range", "jensen", {"min": 1, "max": 2}, False, True) == (1, 2)
    iv = {"min": 1.0, "max": 2.0, "rate": 0.0}
    assert covered_set("stability", "jensen", iv, False, True) == (1.0, 2.0)
    with pytest.raises(LmiInputError, match="rate"):  # no real delay has a negative bound
        covered_set("stability", "jensen", dict(iv, rate=-0.1), False, True)
    di = covered_set("stability", "delay-independent", {"value": 1.0}, False, True)
    assert di == (0.0, math.inf)
    assert covered_set("stability", "delay-independent", {"value": 0.0}, False, True) == (0, 0)
    # a time-varying claim: a range of constant delays does not cover it
    assert covered_set("delay-range", "jensen", {"min": 1, "max": 2}, False, False) is None
    assert covered_set("stability", "jensen", iv, False, False, rate=0.5) is None
    assert covered_set("stability", "jensen", dict(iv, rate=None), False, False, 0.5) == (1, 2)


def test_saved_file_round_trip(tmp_path, island_result):
    out = tmp_path / "md.json"
    save_certificates(out, [*island_result.certificates, island_result.claim()])
    assert main(["check", str(out)]) == 0
