"""Pieces of verification.certify: the exact model reductions before the ellipsoid LMI."""

from __future__ import annotations

import math

import numpy as np

import lmi
from fsigc.control.registry import ControllerContext, make_controller
from fsigc.paths.analytic import Helix
from verification.certify import (
    _axis_units,
    _gain_channel,
    _isotropic,
    _smaller,
    minimal_part,
)
from verification.linear import lifted_loop, loop_model


def _bound(F, E, C):
    ell = lmi.ultimate_bound(lmi.DelaySystem(A=F, E=E, C=C), 1.0, 0, "delay-independent",
                             objective="outputs")  # fmt: skip
    assert ell.certified
    P = np.asarray(ell.matrices["P"])
    return math.sqrt(np.linalg.eigvalsh(C @ np.linalg.solve(P, C.T)).max())


def test_minimal_part_drops_modes_that_neither_reach_nor_are_seen():
    """A stable 2-state system padded with an undriven and an unseen mode: the reduction gives
    back 2 states, the same Markov parameters and the same ellipsoid bound (lmi on both)."""
    F0 = np.array([[0.9, 0.2], [-0.1, 0.8]])
    E0 = np.array([[0.0], [1.0]])
    C0 = np.array([[1.0, 0.0]])
    F = np.zeros((4, 4))
    F[:2, :2] = F0
    F[2, 2] = 0.5  # not driven by w
    F[3, 3] = 0.7  # driven, never reaches y
    F[3, :2] = [0.3, 0.1]
    F[0, 2] = 0.4  # the undriven mode feeds the output side (decays)
    E = np.vstack([E0, [[0.0], [1.0]]])
    C = np.hstack([C0, [[0.0, 0.0]]])
    Fm, Em, Cm, T = minimal_part(F, E, C)
    assert Fm.shape == (2, 2) and T.shape == (4, 2)
    for k in range(8):
        full = C @ np.linalg.matrix_power(F, k) @ E
        red = Cm @ np.linalg.matrix_power(Fm, k) @ Em
        assert np.allclose(full, red, atol=1e-12)
    assert abs(_bound(Fm, Em, Cm) - _bound(F0, E0, C0)) < 1e-3 * _bound(F0, E0, C0)


def test_pid_loop_is_isotropic_and_the_mpc_loop_on_a_turn_is_not():
    s0, s1 = Helix(10.0, 0.0, 0.5, 10.0).sample(0.0), Helix(10.0, 0.0, 0.5, 10.0).sample(0.01)
    pid = lifted_loop(loop_model(make_controller("pid", ControllerContext()), s0, s1, 5, dt=0.01))
    one = _isotropic(pid.F, pid.Ew, pid.C)
    assert one is not None
    F1, _, _ = one
    # the full loop is the one-axis loop on each axis: same spectrum, three times
    assert np.allclose(np.sort(np.abs(np.linalg.eigvals(pid.F))),
                       np.sort(np.repeat(np.abs(np.linalg.eigvals(F1)), 3)), atol=1e-9)  # fmt: skip
    mpc = lifted_loop(loop_model(make_controller("igc-mpc", ControllerContext()), s0, s1, 5))
    assert _isotropic(mpc.F, mpc.Ew, mpc.C) is None


def _impulse_sum(F, E, C, terms):
    X, total = E.copy(), 0.0
    for _ in range(terms):
        total += np.linalg.norm(C @ X, 2)
        X = F @ X
    return total


def test_channel_gain_on_the_reduced_loop_is_the_full_loops_gain():
    """The peak gain certified on one axis of the isotropic PID loop, and on the minimal part of
    the (not isotropic) MPC loop, against a brute-force impulse-response sum of the full lifted
    loop; for the PID's single-input, single-output axis it is below the ellipsoid's peak."""
    helix = Helix(10.0, 0.0, 0.5, 10.0)
    s0, s1 = helix.sample(0.0), helix.sample(0.01)
    pid = lifted_loop(loop_model(make_controller("pid-fs", ControllerContext()), s0, s1, 5,
                                 dt=0.01))  # fmt: skip
    pg = _gain_channel(pid, pid.Ew, "pid w")
    assert pg is not None and pg.parameters["one_axis_of_three"]
    full = _impulse_sum(pid.F, pid.Ew, pid.C, 40_000)  # rho ~ 0.9995: 0.9995^40000 ~ 2e-9
    assert full <= pg.bounds["gain"] <= full * (1 + 1e-3)
    F1, E1, C1 = _isotropic(pid.F, pid.Ew, pid.C)
    assert E1.shape[1] == 1 and C1.shape[0] == 1  # one input, one output per axis: exact gain
    assert pg.bounds["gain"] <= _bound(*minimal_part(F1, E1, C1)[:3]) * (1 + 1e-6)
    mpc = lifted_loop(loop_model(make_controller("igc-mpc", ControllerContext()), s0, s1, 5))
    for E in (mpc.Ew, mpc.Eeta):
        pg = _gain_channel(mpc, E, "mpc")
        assert pg is not None and not pg.parameters["one_axis_of_three"]
        full = _impulse_sum(mpc.F, E, mpc.C, 5_000)
        assert full <= pg.bounds["gain"] <= full * (1 + 1e-3)


def test_the_smaller_verified_unit_bound_is_used():
    u = _smaller((2, 0.5), (4, 0.2))
    assert (u.index, u.kind, u.value) == (4, "peak-gain", 0.2)
    assert u.term(3.0, "w").bound == "gain" and u.term(3.0, "w").weight == 3.0
    u = _smaller((2, 0.1), (4, 0.2))
    assert (u.kind, u.term(3.0, "w").bound, u.term(3.0, "w").per_unit) == (
        "ellipsoid",
        "output_norm",
        True,
    )
    assert _smaller((2, 0.1), None).kind == "ellipsoid"


def _fake(outputs_key, values, one_axis):
    from types import SimpleNamespace

    return SimpleNamespace(parameters={"one_axis_of_three": one_axis},
                           bounds={outputs_key: values})  # fmt: skip


def test_per_axis_units_take_the_smaller_bound_of_that_output_row():
    ell = _fake("outputs", [0.3, 0.1, 0.5], False)
    pg = _fake("output_gains", [0.2, 0.2, 0.2], False)
    units = _axis_units(ell, 2, pg, 4)
    assert [(u.index, u.kind, u.value) for u in units] == [
        (4, "peak-gain", 0.2), (2, "ellipsoid", 0.1), (4, "peak-gain", 0.2)]  # fmt: skip
    terms = [u.term(3.0, "x") for u in units]
    assert [(t.bound, t.per_unit) for t in terms] == [
        ("gain:0", False), ("output:1", True), ("gain:2", False)]  # fmt: skip
    # no peak gain: the ellipsoid's rows
    assert [u.term(1.0, "").bound for u in _axis_units(ell, 2, None, None)] == [
        "output:0", "output:1", "output:2"]  # fmt: skip


def test_per_axis_units_of_a_one_axis_certificate_use_its_single_output():
    """Solved on one axis of an isotropic loop: output 0 is every axis's bound."""
    ell = _fake("outputs", [0.4, 0.4, 0.4], True)  # _solve_unit repeats the one-axis bound
    pg = _fake("output_gains", [0.25], True)
    units = _axis_units(ell, 1, pg, 3)
    assert [u.term(1.0, "").bound for u in units] == ["gain:0"] * 3
    assert [u.value for u in units] == [0.25] * 3
    pg_big = _fake("output_gains", [0.9], True)
    assert [u.term(1.0, "").bound for u in _axis_units(ell, 1, pg_big, 3)] == ["output:0"] * 3
