"""Plainly unstable systems are NOT CERTIFIED (a necessary condition fails), solver
failures on stable systems stay INCONCLUSIVE."""

import importlib

import numpy as np
import pytest
from lmi_cases import GKC_A, GKC_AD

from lmi import DelaySystem, Verdict, certify, ultimate_bound
from lmi.solve import SolveOutcome


def _lifted_rho(a, ad, d):
    # independent reference: the characteristic polynomial z^(d+1) - a z^d - ad (scalar)
    return max(abs(np.roots([1.0, -a] + [0.0] * (d - 1) + [-ad]))) if d else abs(a + ad)


@pytest.mark.parametrize("criterion", ["delay-independent", "jensen", "wirtinger"])
@pytest.mark.parametrize("delay", [0, 3, (1, 4)])
def test_discrete_with_unstable_a_plus_ad_is_not_certified(criterion, delay):
    A = np.array([[1.05, 0.1], [0.0, 0.9]])
    Ad = np.array([[0.1, 0.0], [0.0, 0.05]])
    # A + Ad and every constant delay have a real root above 1 (first row: 1.05 + 0.1)
    assert max(abs(np.linalg.eigvals(A + Ad))) > 1
    cert = certify(DelaySystem(A=A, Ad=Ad, domain="discrete"), criterion, delay)
    assert cert.verdict is Verdict.NOT_CERTIFIED
    assert "necessary condition" in cert.solver["message"]


def test_interval_names_the_unstable_constant_delay():
    a, ad = 0.6, -0.5  # stable for d <= 5, unstable from d = 6 (roots of the polynomial)
    rhos = [_lifted_rho(a, ad, d) for d in range(9)]
    assert max(rhos[:6]) < 1 < min(rhos[6:])
    cert = certify(DelaySystem(A=[[a]], Ad=[[ad]], domain="discrete"), "wirtinger", (2, 8))
    assert cert.verdict is Verdict.NOT_CERTIFIED
    assert "unstable at delay 6" in cert.solver["message"]


@pytest.mark.parametrize(
    ("criterion", "delay"),
    [
        ("jensen", 0.0),
        ("wirtinger", 1.0),
        ("wirtinger", (0.0, 1.0, 0.5)),
        ("bessel-legendre-2", 0.5),
    ],
)
def test_continuous_right_half_plane_is_not_certified(criterion, delay):
    # x' = A x + Ad x(t-h) with A + Ad = [[0.5, 1], [0, -1]] and a tiny delayed part: the
    # root near 0.5 stays in the right half-plane for every delay in [0, 1]
    A = np.array([[0.5, 1.0], [0.0, -1.0]])
    Ad = np.array([[1e-3, 0.0], [0.0, -1e-3]])
    cert = certify(DelaySystem(A=A, Ad=Ad, domain="continuous"), criterion, delay)
    assert cert.verdict is Verdict.NOT_CERTIFIED
    msg = cert.solver["message"]
    assert "necessary condition" in msg
    assert "right half-plane" in msg or "needs A + Ad Hurwitz" in msg


def test_criterion_needing_delay_free_stability_says_so():
    # GKC: unstable at h = 0, stable at h = 1 (exact interval (0.10017, 1.71786))
    sys = DelaySystem(A=GKC_A, Ad=GKC_AD, domain="continuous")
    assert np.max(np.linalg.eigvals(GKC_A + GKC_AD).real) > 0
    jensen = certify(sys, "jensen", 1.0)
    assert jensen.verdict is Verdict.NOT_CERTIFIED
    assert "needs A + Ad Hurwitz" in jensen.solver["message"]
    # Wirtinger's augmented functional does not need it, and certifies h = 1
    assert certify(sys, "wirtinger", 1.0).certified


def _failing_solver(*args, **kwargs):
    return SolveOutcome("error", None, {}, "CLARABEL", message="simulated solver failure")


def test_solver_failure_on_stable_system_stays_inconclusive(monkeypatch):
    stable = DelaySystem(A=[[0.5, 0.1], [0.0, 0.4]], Ad=[[0.1, 0.0], [0.0, 0.1]])
    unstable = DelaySystem(A=[[1.5, 0.1], [0.0, 0.4]], Ad=[[0.1, 0.0], [0.0, 0.1]])
    assert certify(stable, "jensen", 2).certified  # the real solver certifies it
    # the module, not the function that lmi/__init__ re-exports under the same name
    monkeypatch.setattr(importlib.import_module("lmi.certify"), "solve_program", _failing_solver)
    failed = certify(stable, "jensen", 2)
    assert failed.verdict is Verdict.INCONCLUSIVE
    assert failed.solver["message"] == "simulated solver failure"
    plain = certify(unstable, "jensen", 2)
    assert plain.verdict is Verdict.NOT_CERTIFIED
    assert "necessary condition" in plain.solver["message"]
    assert "simulated solver failure" in plain.solver["message"]


def test_stable_but_not_certifiable_keeps_the_solver_verdict():
    # GKC at h = 1 is stable: Wirtinger over the interval [0.2, 1] is not certified by the
    # LMI, but no necessary condition fails (every constant delay in it is stable)
    sys = DelaySystem(A=GKC_A, Ad=GKC_AD, domain="continuous")
    cert = certify(sys, "wirtinger", (0.2, 1.0))
    assert not cert.certified
    assert "necessary" not in cert.solver["message"]


def test_unstable_ellipsoid_states_the_reason():
    sys = DelaySystem(A=[[0.9]], Ad=[[0.3]], E=[[1.0]], domain="discrete")
    cert = ultimate_bound(sys, 1.0, 2)
    assert _lifted_rho(0.9, 0.3, 2) > 1
    assert cert.verdict is Verdict.NOT_CERTIFIED
    assert "unstable at delay 2" in cert.solver["message"]
