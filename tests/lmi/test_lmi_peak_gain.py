"""Peak-to-peak gain certificates: closed forms, brute force, adversarial inputs, forgeries."""

import copy
import json
import math

import numpy as np
import pytest

from lmi import (
    CertificateError,
    DelaySystem,
    LmiInputError,
    SumTerm,
    UnstableSystemError,
    bound_sum,
    peak_bound,
    peak_gain,
    ultimate_bound,
    verify_certificate,
    verify_certificates,
)
from lmi.certificate import content_digest
from lmi.cli import main
from lmi.weighted_sum import STATED_MARGIN


def _redigest(data):
    data["digest"] = content_digest(data)
    return data


def _gain(cert):
    assert cert.certified, cert.solver
    return cert.bounds["gain"]


def _nonnormal(n, rho, seed):
    """A random, strongly non-normal Schur matrix with spectral radius ``rho``."""
    rng = np.random.default_rng(seed)
    T = np.triu(rng.standard_normal((n, n)), 1) * 2.0
    D = np.diag(rho * rng.uniform(-1.0, 1.0, n))
    D[0, 0] = rho
    S = rng.standard_normal((n, n)) + 3 * np.eye(n)
    return S @ (D + T) @ np.linalg.inv(S)


@pytest.mark.parametrize(("a", "e", "c"), [(0.9, 2.0, -0.5), (-0.7, 1.0, 3.0), (0.999, 0.1, 1.0)])
def test_scalar_system_matches_the_closed_form(a, e, c):
    exact = abs(c * e) / (1.0 - abs(a))
    g = _gain(peak_gain([[a]], [[e]], [[c]]))
    assert exact <= g <= exact * (1 + 1e-3)


def test_scaled_identity_and_positive_impulse_response_closed_forms():
    # A = a I: ||C A^j E|| = |a|^j ||C E||, so the sum is ||C E|| / (1 - |a|) exactly
    rng = np.random.default_rng(3)
    E, C = rng.standard_normal((3, 2)), rng.standard_normal((2, 3))
    exact = float(np.linalg.norm(C @ E, 2)) / (1 - 0.8)
    g = _gain(peak_gain(-0.8 * np.eye(3), E, C))
    assert exact <= g <= exact * (1 + 1e-3)
    # SISO with a non-negative impulse response: the gain is the DC gain C (I - A)^-1 E
    A = np.array([[0.9, 0.05], [0.0, 0.6]])
    E1, C1 = np.array([[1.0], [2.0]]), np.array([[1.0, 0.5]])
    h = [(C1 @ np.linalg.matrix_power(A, j) @ E1).item() for j in range(50)]
    assert min(h) >= 0
    dc = (C1 @ np.linalg.solve(np.eye(2) - A, E1)).item()
    g = _gain(peak_gain(A, E1, C1))
    assert dc <= g <= dc * (1 + 1e-3)


def _brute(A, E, C, terms):
    X, total = E.copy(), 0.0
    for _ in range(terms):
        total += np.linalg.svd(C @ X, compute_uv=False)[0]
        X = A @ X
    return total


def test_against_a_long_brute_force_impulse_response_sum():
    A = _nonnormal(6, 0.95, 11)
    rng = np.random.default_rng(12)
    E, C = rng.standard_normal((6, 2)), rng.standard_normal((3, 6))
    brute = _brute(A, E, C, 3000)  # 0.95^3000 ~ 1e-67: the rest is negligible
    cert = peak_gain(A, E, C)
    assert brute <= _gain(cert) <= brute * (1 + 1e-3)
    assert cert.parameters["terms"] < 3000 and cert.bounds["tail_fraction"] < 1e-3
    # identity output (C omitted): the state's gain
    brute_x = _brute(A, E, np.eye(6), 3000)
    assert brute_x <= _gain(peak_gain(A, E)) <= brute_x * (1 + 1e-3)


def _simulate(A, E, C, w):
    x, peak = np.zeros(A.shape[0]), 0.0
    for wk in w:
        x = A @ x + E @ wk
        peak = max(peak, float(np.linalg.norm(C @ x)))
    return peak


@pytest.mark.parametrize("seed", [1, 2])
def test_never_below_a_simulated_worst_case_with_adversarial_inputs(seed):
    rng = np.random.default_rng(seed)
    A = _nonnormal(5, 0.9, seed)
    # SISO: w_{N-1-j} = sign(h_j) attains sum_{j<N} |h_j| at step N, the exact gain
    E, C = rng.standard_normal((5, 1)), rng.standard_normal((1, 5))
    N = 600
    h = np.array([(C @ np.linalg.matrix_power(A, j) @ E).item() for j in range(N)])
    w = np.sign(h)[::-1].reshape(N, 1)
    worst = _simulate(A, E, C, w)
    g = _gain(peak_gain(A, E, C))
    assert worst <= g <= worst * (1 + 1e-3)
    # the SISO gain is exact, so no valid bound (an invariant ellipsoid's) is below it
    ell = ultimate_bound(DelaySystem(A=A, E=E, C=C), 1.0, 0, "delay-independent",
                         objective="outputs")  # fmt: skip
    assert ell.certified and g <= peak_bound(ell.matrices["P"], C)
    # MIMO, ||w|| <= 1: align each lag with the output direction u
    E, C = rng.standard_normal((5, 3)), rng.standard_normal((2, 5))
    u = rng.standard_normal(2)
    u /= np.linalg.norm(u)
    lags = [C @ np.linalg.matrix_power(A, j) @ E for j in range(N)]
    w = np.array([H.T @ u / np.linalg.norm(H.T @ u) for H in lags])[::-1]
    assert np.allclose(np.linalg.norm(w, axis=1), 1.0)
    assert _simulate(A, E, C, w) <= _gain(peak_gain(A, E, C))
    # random bounded inputs stay below too
    w = rng.standard_normal((2000, 3))
    w /= np.maximum(np.linalg.norm(w, axis=1, keepdims=True), 1.0)
    assert _simulate(A, E, C, w) <= _gain(peak_gain(A, E, C))


@pytest.fixture(scope="module")
def cert():
    rng = np.random.default_rng(5)
    A = _nonnormal(4, 0.97, 5)
    return peak_gain(A, rng.standard_normal((4, 2)), rng.standard_normal((2, 4))).to_dict()


def test_round_trip_and_cli_check(tmp_path, cert, capsys):
    rep = verify_certificate(copy.deepcopy(cert))
    assert rep.certified and rep.kind == "peak-gain"
    assert rep.verified["gain"] <= cert["bounds"]["gain"] * (1 + 1e-12)
    path = tmp_path / "c.json"
    path.write_text(json.dumps({"certificates": [cert]}))
    assert main(["check", str(path)]) == 0
    assert "[0] peak-gain/impulse-response-sum: CERTIFIED re-checked" in capsys.readouterr().out


def test_forged_bound_is_rejected_and_a_larger_one_accepted(tmp_path, cert, capsys):
    bad = copy.deepcopy(cert)
    bad["bounds"]["gain"] *= 0.99
    with pytest.raises(CertificateError, match=r"bounds\.gain.*below the recomputed"):
        verify_certificate(_redigest(bad))
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"certificates": [bad]}))
    assert main(["check", str(path)]) == 2
    assert "CertificateError" in capsys.readouterr().err
    ok = copy.deepcopy(cert)
    ok["bounds"]["gain"] *= 1.5
    assert verify_certificate(_redigest(ok)).certified
    # fewer terms: still a valid bound, but a larger one than stated
    few = copy.deepcopy(cert)
    few["parameters"]["terms"] = 5
    with pytest.raises(CertificateError, match=r"bounds\.gain"):
        verify_certificate(_redigest(few))


def test_forged_P_and_rate_are_rejected(cert):
    n = len(cert["matrices"]["P"])
    eye = copy.deepcopy(cert)
    eye["matrices"]["P"] = np.eye(n).tolist()  # ||A|| > lam for this non-normal A
    with pytest.raises(CertificateError, match="contraction"):
        verify_certificate(_redigest(eye))
    neg = copy.deepcopy(cert)
    P = np.array(neg["matrices"]["P"])
    lam, V = np.linalg.eigh(P)
    lam[0] = -lam[0]
    neg["matrices"]["P"] = (V @ np.diag(lam) @ V.T).tolist()
    with pytest.raises(CertificateError, match=r"matrices\.P.*not positive definite"):
        verify_certificate(_redigest(neg))
    fast = copy.deepcopy(cert)
    fast["parameters"]["lam"] = 0.9  # below rho(A) = 0.97: no P can contract at that rate
    with pytest.raises(CertificateError, match="contraction"):
        verify_certificate(_redigest(fast))
    edited = copy.deepcopy(cert)
    edited["bounds"]["gain"] *= 0.5  # digest not redone
    with pytest.raises(CertificateError, match="digest"):
        verify_certificate(edited)


def test_unstable_system_is_refused_with_a_named_error():
    with pytest.raises(UnstableSystemError, match=r"^A: spectral radius"):
        peak_gain([[1.2]], [[1.0]], [[1.0]])
    with pytest.raises(UnstableSystemError, match="A: spectral radius rho"):
        peak_gain(np.eye(2), np.ones((2, 1)))
    assert issubclass(UnstableSystemError, LmiInputError)
    with pytest.raises(LmiInputError, match=r"^E:"):
        peak_gain([[0.5]], None)
    with pytest.raises(LmiInputError, match="tail_rtol"):
        peak_gain([[0.5]], [[1.0]], tail_rtol=0.0)


def test_sum_uses_the_recomputed_gain(cert):
    s = bound_sum([cert], [SumTerm(0, "gain", 2.5, label="input bound")]).to_dict()
    reports = list(verify_certificates([cert, s]))
    assert all(r.certified for r in reports)
    # the stated total is the recomputed product with the builder's upward margin
    assert reports[1].verified["total"] == pytest.approx(2.5 * reports[0].verified["gain"],
                                                         rel=1e-14)  # fmt: skip
    assert s["bounds"]["total"] >= reports[1].verified["total"] * (1 + STATED_MARGIN)
    assert s["bounds"]["total"] == pytest.approx(2.5 * reports[0].verified["gain"], rel=1e-11)
    assert "[0] peak-gain gain" in reports[1].summary
    # a stated component gain above the recomputed one does not raise the sum's total
    up = _redigest(
        {**copy.deepcopy(cert), "bounds": {**cert["bounds"], "gain": 2 * cert["bounds"]["gain"]}}
    )
    s_up = bound_sum([up], [SumTerm(0, "gain", 1.0)]).bounds["total"]
    assert s_up == pytest.approx(reports[0].verified["gain"] * (1 + STATED_MARGIN), rel=1e-14)
    low = copy.deepcopy(s)
    low["bounds"]["total"] *= 0.99
    with pytest.raises(CertificateError, match=r"bounds\.total"):
        list(verify_certificates([cert, _redigest(low)]))
    with pytest.raises(LmiInputError, match="unknown bound"):
        bound_sum([cert], [SumTerm(0, "radius", 1.0)])


def test_math_of_the_tail_bound_on_a_slow_mode():
    """A slow mode (rho = 0.9995, like the PID's integral): the computed terms and tail still
    bracket the closed form, and the tail is a small fraction."""
    a = 0.9995
    A = np.array([[a, 1.0], [0.0, 0.5]])
    E, C = np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]])
    # h_j = C A^j E = (a^j - 0.5^j) / (a - 0.5) >= 0: the sum is the DC gain
    dc = (C @ np.linalg.solve(np.eye(2) - A, E)).item()
    cert = peak_gain(A, E, C)
    assert dc <= _gain(cert) <= dc * (1 + 1e-3)
    assert cert.bounds["tail_fraction"] < 1e-3 and math.isfinite(cert.bounds["rounding"])


def _row_sums(A, E, C, terms):
    """Brute force: sum_j |c_i A^j E| per output row i."""
    X, total = np.array(E, dtype=float), np.zeros(len(C))
    for _ in range(terms):
        total += np.linalg.norm(C @ X, axis=1)
        X = A @ X
    return total


def test_per_output_gains_against_a_brute_force_row_sum():
    """Row i's gain bounds sum_j ||c_i A^j E||, tightly, and is below the all-outputs gain (here
    the rows differ in scale, so the per-output gains differ from each other)."""
    rng = np.random.default_rng(8)
    A, E = _nonnormal(5, 0.95, 8), rng.standard_normal((5, 2))
    C = rng.standard_normal((3, 5)) * np.array([[0.1], [1.0], [10.0]])
    cert = peak_gain(A, E, C)
    outs = cert.bounds["output_gains"]
    ref = _row_sums(A, E, C, 3000)  # 0.95^3000 ~ 1e-67
    assert len(outs) == 3
    for g, r in zip(outs, ref, strict=True):
        assert r <= g <= r * (1 + 1e-3)
        assert g <= cert.bounds["gain"]
    # the checker recomputes them: its verified values are the stated ones (same arithmetic)
    rep = verify_certificate(cert.to_dict())
    assert rep.verified["output_gains"] == pytest.approx(outs, rel=1e-12)


def test_a_single_output_is_its_own_gain():
    rng = np.random.default_rng(9)
    A, E, C = _nonnormal(4, 0.9, 9), rng.standard_normal((4, 2)), rng.standard_normal((1, 4))
    cert = peak_gain(A, E, C)
    # one row: the same terms (vector vs matrix 2-norm, which may differ in the last bit)
    assert cert.bounds["output_gains"] == pytest.approx([cert.bounds["gain"]], rel=1e-14)


def test_forged_per_output_gain_is_rejected_and_an_old_certificate_still_checks(tmp_path, cert):
    bad = copy.deepcopy(cert)
    bad["bounds"]["output_gains"][1] *= 0.9
    with pytest.raises(CertificateError, match=r"bounds\.output_gains\[1\].*below the recomputed"):
        verify_certificate(_redigest(bad))
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"certificates": [bad]}))
    assert main(["check", str(path)]) == 2
    short = copy.deepcopy(cert)
    short["bounds"]["output_gains"] = short["bounds"]["output_gains"][:1]
    with pytest.raises(CertificateError, match=r"bounds\.output_gains.*expected 2 numbers"):
        verify_certificate(_redigest(short))
    # written before the per-output gains existed: no field, still valid, gain:i recomputed
    old = copy.deepcopy(cert)
    del old["bounds"]["output_gains"]
    rep = verify_certificate(_redigest(old))
    assert rep.certified
    assert rep.verified["output_gains"] == pytest.approx(cert["bounds"]["output_gains"], rel=1e-12)


def test_sum_of_a_per_output_gain_uses_the_recomputed_row_gain(cert):
    """ "gain:i" in a sum: the checker's row-i gain, not a stored field; forged totals fail."""
    A = np.array(cert["system"]["A"])
    E, C = np.array(cert["system"]["E"]), np.array(cert["system"]["outputs"])
    ref = _row_sums(A, E, C, 3000)  # rho 0.97: 0.97^3000 ~ 1e-40
    s = bound_sum([cert], [SumTerm(0, "gain:1", 2.0, label="axis 1")]).to_dict()
    reports = list(verify_certificates([copy.deepcopy(cert), s]))
    total = reports[1].verified["total"]
    assert 2.0 * ref[1] <= total <= 2.0 * ref[1] * (1 + 1e-3)
    assert total < 2.0 * reports[0].verified["gain"]  # tighter than the all-outputs gain
    # a stored per-output gain raised (digest redone) does not raise the sum's recomputed total
    up = copy.deepcopy(cert)
    up["bounds"]["output_gains"][1] *= 3.0
    s_up = bound_sum([_redigest(up)], [SumTerm(0, "gain:1", 2.0)]).bounds["total"]
    assert s_up == pytest.approx(total * (1 + STATED_MARGIN), rel=1e-14)
    forged = copy.deepcopy(s)
    forged["bounds"]["total"] = 0.999 * forged["bounds"]["total"]
    with pytest.raises(CertificateError, match=r"bounds\.total.*below the recomputed"):
        list(verify_certificates([copy.deepcopy(cert), _redigest(forged)]))
    with pytest.raises(LmiInputError, match=r"output 2 of 2"):
        bound_sum([cert], [SumTerm(0, "gain:2", 1.0)])
    with pytest.raises(LmiInputError, match=r"unknown bound 'gain:x'"):
        bound_sum([cert], [SumTerm(0, "gain:x", 1.0)])
