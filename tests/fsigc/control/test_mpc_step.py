"""The C step around the compiled kernel against the numpy formulas and the numpy step."""

from __future__ import annotations

import collections

import numpy as np
import pytest

import fsigc.control.mpc_step as mpc_step
from fsigc.control.mpc_step import ACTIVE, FEASIBLE, CompiledMPCStep
from fsigc.control.registry import ControllerContext, make_controller
from fsigc.lapack import LapackPointerError
from fsigc.paths import get_reference
from fsigc.simulation import SimConfig, simulate


class _Spy:
    """Records every C step's status and checks its outputs against numpy on the spot."""

    def __init__(self, monkeypatch, ctrl):
        self.ctrl = ctrl
        self.status = collections.Counter()
        self.worst = 0.0
        inner = CompiledMPCStep.__call__
        spy = self

        def call(tail, first_row, has_d):
            status = inner(tail, first_row, has_d)
            spy.status[status] += 1
            if status == FEASIBLE:
                spy.check(tail, first_row, has_d)
            return status

        monkeypatch.setattr(CompiledMPCStep, "__call__", call)

    def check(self, tail, first_row, has_d):
        """x, e0, aff_0, the optimum and a_des of the step, by numpy from the same inputs."""
        ctrl, buf = self.ctrl, self.ctrl._buf
        w = tail.w
        d = w[-3:] if has_d else np.zeros(3)
        D = buf.data[first_row : first_row + ctrl.settings.horizon + 1]
        R = D[:, buf.R].reshape(-1, 3, 3)
        x = tail._M @ w
        e0 = ((x - D[0, :6]).reshape(2, 3) @ R[0]).reshape(6)
        aff = D[:-1, buf.AFF] - d
        H, f = tail.kernel.H, tail.kernel.f
        z = -np.linalg.solve(H, f)
        a_des = aff[0] + R[0] @ z[:3]
        # the force rows the C step checked, written out as DAQP gets them
        A, b = ctrl.mpc.force_constraints(R[:-1], aff)
        assert np.all(A @ z <= b + 1e-9 * (1 + np.abs(b)))
        out = tail.out
        for got, want in ((out[0:6], x), (out[6:12], e0), (out[12:15], aff[0]), (tail.z, z)):
            self.worst = max(self.worst, float(np.max(np.abs(got - want))))
        self.worst = max(self.worst, float(np.max(np.abs(out[15:18] - a_des))))


def fly(name, seconds=2.0, reference="sinusoid", **options):
    ctrl = make_controller(name, ControllerContext(), **options)
    res = simulate(get_reference(reference), ctrl, seconds, SimConfig(seed=2))
    return ctrl, res.log


def test_the_usual_step_is_one_c_call_with_numpys_values(monkeypatch):
    ctrl = make_controller("igc-mpc", ControllerContext())
    spy = _Spy(monkeypatch, ctrl)
    simulate(get_reference("sinusoid"), ctrl, 2.0, SimConfig(seed=2))
    assert ctrl._tail is not None
    assert spy.status == {FEASIBLE: ctrl.stats["solves"]} and ctrl.stats["solves"] == 200
    assert spy.worst < 1e-9


def test_active_constraints_go_to_daqp_and_fly_as_the_numpy_step(monkeypatch):
    # a tilt limit the figure-eight's turns reach: the unconstrained optimum is refused by
    # the C step's check and DAQP solves those steps, as on the numpy path
    opts = {"tilt_max_deg": 7.0}
    fast = make_controller("igc-mpc", ControllerContext(), **opts)
    spy = _Spy(monkeypatch, fast)
    log_fast = simulate(get_reference("figure8"), fast, 3.0, SimConfig(seed=2)).log
    slow, log_slow = fly("igc-mpc", 3.0, "figure8", kernel="numpy", **opts)
    assert spy.status[ACTIVE] > 0 and spy.status[FEASIBLE] > 0
    assert spy.worst < 1e-9
    np.testing.assert_allclose(log_fast["a_des"], log_slow["a_des"], rtol=0, atol=1e-9)
    assert fast.stats["solves"] == slow.stats["solves"]
    assert fast.stats["fallbacks"] == slow.stats["fallbacks"]


def test_a_wrapped_solver_sees_every_step(monkeypatch):
    from verification.monitor import LinearityMonitor

    ctrl = make_controller("igc-mpc", ControllerContext())
    spy = _Spy(monkeypatch, ctrl)
    monitor = LinearityMonitor(ctrl)
    simulate(get_reference("sinusoid"), ctrl, 1.0, SimConfig(seed=2))
    assert sum(spy.status.values()) == 0  # the Python step: the monitor's solve_cost runs
    assert monitor.steps == ctrl.stats["solves"] == 100


def test_without_lapack_it_warns_under_auto_and_refuses_under_compiled(monkeypatch):
    def missing(*_args, **_kwargs):
        raise LapackPointerError("scipy's LAPACK has no dposv")

    monkeypatch.setattr(mpc_step, "lapack_pointer", missing)
    with pytest.warns(RuntimeWarning, match="runs in numpy: scipy's LAPACK has no dposv"):
        ctrl, log = fly("igc-mpc", 1.0)
    assert ctrl.kernel == "compiled" and ctrl._tail is None
    _, log_numpy = fly("igc-mpc", 1.0, kernel="numpy")
    np.testing.assert_allclose(log["a_des"], log_numpy["a_des"], rtol=0, atol=1e-9)
    strict = make_controller("igc-mpc", ControllerContext(), kernel="compiled")
    with pytest.raises(ValueError, match=r"kernel='compiled' is not possible: .*no dposv"):
        strict.reset()  # where the kernel is readied


def test_a_layout_the_c_code_would_overrun_is_refused():
    from types import SimpleNamespace

    from fsigc.control.mpc_step import KernelLayout, MPCStepError

    ctrl = make_controller("igc-mpc", ControllerContext())
    ctrl.reset()
    k, buf = ctrl._kernel, ctrl._buf
    cols = {"R": buf.R, "AFF": buf.AFF, "V": buf.V, "GEO": buf.GEO, "WIDTH": buf.WIDTH}

    def step(layout, **extra):
        fake = SimpleNamespace(compiled=k.compiled, H=k.H, f=k.f, layout=layout, **extra)
        return CompiledMPCStep(fake, ctrl.mpc, buf.data, cols, residual=True)

    assert step(KernelLayout(r0=0, r1=9, e0=18)) is not None  # the kernel's own: accepted
    with pytest.raises(MPCStepError, match=r"e0=20 \(\+6\) is outside its input of 24"):
        step(KernelLayout(r0=0, r1=9, e0=20))
    with pytest.raises(MPCStepError, match="velocity_rows needs box"):
        step(KernelLayout(r0=0, r1=9, e0=18, velocity_rows=True))
    with pytest.raises(MPCStepError, match="extra has 5"):
        step(
            KernelLayout(r0=0, r1=9, e0=18, box=True, velocity_rows=True),
            features=np.zeros(3),
            extra=np.zeros(5),
        )


def test_a_step_left_to_daqp_reuses_the_c_steps_cost_terms(monkeypatch):
    # after an active-constraint status the Python step takes the kernel outputs the C step
    # computed: the kernel's own Python call never runs, and the flight is numpy's
    from fsigc.control.mpc_kernel import TransportQPKernel

    calls = []
    inner = TransportQPKernel.__call__
    monkeypatch.setattr(
        TransportQPKernel, "__call__", lambda k, *a: calls.append(1) or inner(k, *a)
    )
    opts = {"tilt_max_deg": 7.0}
    fast = make_controller("igc-mpc", ControllerContext(), **opts)
    spy = _Spy(monkeypatch, fast)
    log = simulate(get_reference("figure8"), fast, 2.0, SimConfig(seed=2)).log
    _, log_numpy = fly("igc-mpc", 2.0, "figure8", kernel="numpy", **opts)
    assert spy.status[ACTIVE] > 0 and calls == []
    np.testing.assert_allclose(log["a_des"], log_numpy["a_des"], rtol=0, atol=1e-9)
