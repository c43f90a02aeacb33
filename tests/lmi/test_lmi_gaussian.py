"""Gaussian bound: stationary covariance against closed forms and Monte Carlo; verification."""

import copy
import json
import math

import numpy as np
import pytest
from scipy import stats

from lmi import (
    CertificateError,
    GaussianBound,
    LmiInputError,
    Verdict,
    gaussian_bound,
    load_certificates,
    save_certificates,
    verify_certificate,
)
from lmi.certificate import content_digest
from lmi.cli import main


def _redigest(data):
    data["digest"] = content_digest(data)
    return data


@pytest.mark.parametrize(("a", "e", "sigma"), [(0.5, 1.0, 1.0), (-0.9, 0.3, 2.0), (0.0, 2.0, 0.1)])
def test_scalar_covariance_and_radius_are_exact(a, e, sigma):
    g = gaussian_bound([[a]], [[e]], sigma=sigma, probability=0.95)
    var = sigma**2 * e**2 / (1 - a**2)
    assert g.verdict is Verdict.CERTIFIED
    assert g.covariance[0, 0] == pytest.approx(var, rel=1e-12)
    assert g.spectral_radius == pytest.approx(abs(a), abs=1e-15)
    # |x| <= z sqrt(var) with probability exactly 0.95 (chi2_1 quantile = z^2)
    exact = stats.norm.ppf(0.975) * math.sqrt(var)
    assert g.radius == pytest.approx(exact, rel=1e-9)
    assert g.output_radii == pytest.approx([exact], rel=1e-9)
    assert verify_certificate(g.to_dict()).certified


def test_isotropic_case_radius_is_the_chi2_quantile():
    # A = 0.6 I, E = I: Sigma = I / 0.64 and ||x||^2 / 0.64^-1 ~ chi2_3 exactly
    g = gaussian_bound(0.6 * np.eye(3), np.eye(3), probability=0.9)
    assert g.covariance == pytest.approx(np.eye(3) / 0.64, abs=1e-12)
    assert g.radius_method == "chi2"
    assert g.radius == pytest.approx(math.sqrt(stats.chi2.ppf(0.9, 3) / 0.64), rel=1e-9)


A2 = np.array([[0.8, 0.3], [-0.2, 0.7]])
E2 = np.array([[1.0, 0.0], [0.5, 1.0]])
C2 = np.array([[1.0, 0.0], [1.0, -2.0]])


def test_two_state_covariance_and_coverage_against_monte_carlo():
    sigma, p = 0.3, 0.99
    g = gaussian_bound(A2, E2, C2, sigma=sigma, probability=p)
    assert g.certified
    rng = np.random.default_rng(20261213)
    chains = 40000
    x = np.zeros((2, chains))
    for _ in range(150):  # rho(A) ~ 0.79: 0.79^300 in the covariance is negligible
        x = A2 @ x + sigma * (E2 @ rng.standard_normal((2, chains)))
    emp = np.cov(x)
    # entries of a sample covariance of 40000 draws: standard error ~ 0.7% of ||Sigma||
    assert np.abs(emp - g.covariance).max() <= 0.04 * np.abs(g.covariance).max()
    y = C2 @ x
    se = math.sqrt(p * (1 - p) / chains)  # ~5e-4
    assert np.mean(np.linalg.norm(y, axis=0) <= g.radius) >= p - 4 * se
    # the per-output radii are exact marginal quantiles: coverage p, not more, not less
    for i, r in enumerate(g.output_radii):
        assert abs(np.mean(np.abs(y[i]) <= r) - p) <= 4 * se
    assert np.mean(np.all(np.abs(y) <= np.array(g.simultaneous_radii)[:, None], axis=0)) >= (
        p - 4 * se
    )
    assert g.output_covariance == pytest.approx(C2 @ g.covariance @ C2.T, rel=1e-12)


def test_laurent_massart_radius_covers_when_it_is_chosen():
    # many small variances and one large one: the Laurent-Massart bound beats chi2_m
    lam = np.array([0.9] + [0.1] * 11)
    g = gaussian_bound(np.diag(lam), np.eye(12), probability=0.99)
    assert g.radius_method == "laurent-massart"
    var = 1.0 / (1.0 - lam**2)
    assert np.diag(g.covariance) == pytest.approx(var, rel=1e-12)
    chi2 = math.sqrt(var.max() * stats.chi2.ppf(0.99, 12))
    assert g.radius < chi2
    rng = np.random.default_rng(5)
    draws = rng.standard_normal((200000, 12)) * np.sqrt(var)
    assert np.mean(np.linalg.norm(draws, axis=1) <= g.radius) >= 0.99


@pytest.mark.parametrize(
    "A",
    [[[1.01]], [[1.0, 1.0], [0.0, 1.0]], 1.05 * np.array([[0.6, -0.8], [0.8, 0.6]])],
)
def test_unstable_system_is_not_certified(A):
    n = np.asarray(A).shape[0]
    g = gaussian_bound(A, np.ones((n, 1)))
    assert g.verdict is Verdict.NOT_CERTIFIED
    assert "no stationary distribution" in g.reason
    assert g.covariance is None and math.isinf(g.radius)
    report = verify_certificate(g.to_dict())
    assert not report.certified and report.verdict is Verdict.NOT_CERTIFIED


def test_spectral_radius_within_the_margin_is_inconclusive():
    g = gaussian_bound([[1 - 1e-12]], [[1.0]], margin=1e-9)
    assert g.verdict is Verdict.INCONCLUSIVE and "margin" in g.reason


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"A": [[0.5, 0.1]], "E": [[1.0]]}, "A"),
        ({"A": [[0.5, np.nan], [0.0, 0.5]], "E": [[1.0], [0.0]]}, "A"),
        ({"A": np.eye(2) * 0.5, "E": [[1.0]]}, "E"),
        ({"A": np.eye(2) * 0.5, "E": None}, "E"),
        ({"A": np.eye(2) * 0.5, "E": [[1.0], [np.inf]]}, "E"),
        ({"A": np.eye(2) * 0.5, "E": [[1.0], [0.0]], "C": [[1.0, 0.0, 0.0]]}, "C"),
        ({"A": [[0.5]], "E": [[1.0]], "probability": 0.0}, "probability"),
        ({"A": [[0.5]], "E": [[1.0]], "probability": 1.0}, "probability"),
        ({"A": [[0.5]], "E": [[1.0]], "probability": np.nan}, "probability"),
        ({"A": [[0.5]], "E": [[1.0]], "probability": "0.9"}, "probability"),
        ({"A": [[0.5]], "E": [[1.0]], "sigma": 0.0}, "sigma"),
        ({"A": [[0.5]], "E": [[1.0]], "sigma": -1.0}, "sigma"),
        ({"A": [[0.5]], "E": [[1.0]], "sigma": math.inf}, "sigma"),
        ({"A": [[0.5]], "E": [[1.0]], "margin": 1.5}, "margin"),
    ],
)
def test_bad_input_names_the_field(kwargs, field):
    kw = dict(kwargs)
    with pytest.raises(LmiInputError) as info:
        gaussian_bound(kw.pop("A"), kw.pop("E"), kw.pop("C", None), **kw)
    assert info.value.field == field


@pytest.fixture(scope="module")
def cert():
    return gaussian_bound(A2, E2, C2, sigma=0.3).to_dict()


def test_json_round_trip_and_cli_check(tmp_path, cert, capsys):
    back = GaussianBound.from_dict(cert)
    assert back.radius == cert["bounds"]["radius"]
    assert back.to_dict()["matrices"] == cert["matrices"]
    path = tmp_path / "g.json"
    save_certificates(path, [back.certificate()])
    assert load_certificates(path)[0]["bounds"] == cert["bounds"]
    assert main(["check", str(path)]) == 0
    assert "gaussian" in capsys.readouterr().out


def _edit(data, *keys, value=None, scale=None):
    data = copy.deepcopy(data)
    node = data
    for k in keys[:-1]:
        node = node[k]
    node[keys[-1]] = value if scale is None else np.multiply(node[keys[-1]], scale).tolist()
    return data


@pytest.mark.parametrize(
    ("keys", "edit", "field"),
    [
        (("bounds", "radius"), {"scale": 0.9}, "bounds.radius"),
        (("bounds", "outputs"), {"scale": 0.9}, "bounds.outputs"),
        (("bounds", "simultaneous"), {"scale": 0.5}, "bounds.simultaneous"),
        (("matrices", "Sigma"), {"scale": 0.99}, "matrices.Sigma"),
        (("matrices", "output_covariance"), {"scale": 0.99}, "matrices.output_covariance"),
        (("parameters", "sigma"), {"value": 0.2}, "matrices.Sigma"),
        (("system", "E"), {"scale": 0.9}, "matrices.Sigma"),
        (("margins", "spectral"), {"value": 0.5}, "margins.spectral"),
        (("bounds", "error_bound"), {"value": 1e-3}, "bounds.error_bound"),
    ],
)
def test_tampered_numbers_are_rejected(cert, keys, edit, field):
    assert verify_certificate(cert).certified
    bad = _edit(cert, *keys, **edit)
    with pytest.raises(CertificateError, match="digest"):
        verify_certificate(bad)
    with pytest.raises(CertificateError) as info:
        verify_certificate(_redigest(bad))
    assert info.value.field == field


def test_tampered_unstable_system_claiming_certified_is_rejected(cert):
    bad = _edit(cert, "system", "A", value=[[1.1, 0.0], [0.0, 0.5]])
    with pytest.raises(CertificateError) as info:
        verify_certificate(_redigest(bad))
    assert info.value.field == "margins.spectral"


def test_large_system_verified_by_the_doubling_series():
    # n > KRON_MAX_N: the verifier uses the doubling series instead of the Kronecker solve
    rng = np.random.default_rng(3)
    n = 45
    A = rng.normal(size=(n, n))
    A *= 0.9 / np.max(np.abs(np.linalg.eigvals(A)))
    E = rng.normal(size=(n, 2))
    g = gaussian_bound(A, E, rng.normal(size=(3, n)))
    assert g.certified
    # independent reference: the truncated series sum_k A^k E E^T A^kT
    ref, ak = np.zeros((n, n)), np.eye(n)
    for _ in range(2000):
        ref += ak @ E @ E.T @ ak.T
        ak = A @ ak
    assert np.abs(g.covariance - ref).max() <= 1e-9 * np.abs(ref).max()
    data = g.to_dict()
    assert verify_certificate(data).certified
    bad = _edit(data, "matrices", "Sigma", scale=1.0001)
    with pytest.raises(CertificateError, match="Sigma"):
        verify_certificate(_redigest(bad))


def test_per_output_radii_in_a_sum_are_the_recomputed_marginal_quantiles(tmp_path):
    """``output:i`` / ``simultaneous:i`` of a gaussian in a weighted sum: the checker's radii,
    against z sqrt(c_i Sigma c_i^T) from an independent Lyapunov solve; forged totals fail."""
    from scipy import linalg

    from lmi import SumTerm, bound_sum, verify_certificates

    A = np.array([[0.8, 0.3, 0.0], [0.0, 0.5, 0.2], [0.1, 0.0, -0.6]])
    E = np.array([[1.0, 0.0], [0.5, 1.0], [0.0, 0.3]])
    C = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 1.0]])
    sigma, p = 0.4, 0.99
    gc = gaussian_bound(A, E, C, sigma=sigma, probability=p).certificate()
    S = linalg.solve_discrete_lyapunov(A, sigma**2 * E @ E.T)
    std = np.sqrt(np.diag(C @ S @ C.T))
    z, z_all = stats.norm.ppf((1 + p) / 2), stats.norm.ppf((1 + p**0.5) / 2)
    ref = 1.0 * z * std[0] + 2.0 * z_all * std[1]
    s = bound_sum([gc], [SumTerm(0, "output:0", 1.0), SumTerm(0, "simultaneous:1", 2.0)])
    reports = list(verify_certificates([gc.to_dict(), s.to_dict()]))
    assert all(r.certified for r in reports)
    assert ref <= reports[1].verified["total"] <= ref * (1 + 1e-6)
    assert "[0] gaussian output:0" in reports[1].summary
    forged = s.to_dict()
    forged["bounds"]["total"] = 0.99 * forged["bounds"]["total"]
    path = tmp_path / "forged.json"
    path.write_text(json.dumps({"certificates": [gc.to_dict(), _redigest(forged)]}))
    assert main(["check", str(path)]) == 2
    with pytest.raises(LmiInputError, match=r"output 2 of 2"):
        bound_sum([gc], [SumTerm(0, "output:2", 1.0)])
