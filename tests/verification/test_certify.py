"""Pieces of verification.certify: the exact model reductions before the ellipsoid LMI."""

from __future__ import annotations

import math

import numpy as np

import lmi
from fsigc.control.registry import ControllerContext, make_controller
from fsigc.paths.analytic import Helix
from verification.certify import _isotropic, minimal_part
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
