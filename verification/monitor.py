"""Checking the linearisation's assumptions along simulated runs, and a delay-mismatch wrapper.

:class:`LinearityMonitor` wraps the ``solve`` of an :class:`~fsigc.control.mpc.IGCMPCController`
instance (not its class): at every step it builds the same condensed QP
(:meth:`CondensedMPC.qp`), solves it *without* constraints (``z = -H^{-1} f``) and records
whether that unconstrained optimum satisfies every constraint. When it does, the constrained
optimum equals it and the MPC applies exactly the linear law of :mod:`verification.linear`;
the fraction of such steps (and of solver fallbacks) is what the certificate reports.
:class:`PIDLinearityMonitor` does the same for the PID baselines: it wraps their PID core's
``law`` and records whether the integral clamp or the output clamp acted.

:class:`AssumedDelayController` keeps the controller's predictor at a fixed number of commands
``n`` whatever the actual delay: it hands the inner controller its own last ``n`` commands as
``obs.pending`` (the controller "as tuned" for ``n``), which is the loop of
:func:`verification.linear.delay_form`.
"""

from __future__ import annotations

from collections import deque
from dataclasses import replace
from typing import Any

import numpy as np

from verification.errors import VerificationInputError

__all__ = [
    "AssumedDelayController",
    "CorrectionRecorder",
    "LinearityMonitor",
    "PIDLinearityMonitor",
    "make_monitor",
]


class _StepCounts:
    """Counts shared by the monitors: ``steps``, ``inactive`` (linear law applies), ``failed``."""

    steps: int
    inactive: int
    failed: int

    @property
    def fraction_linear(self) -> float:
        """Share of steps where the linear law applies (nan before any step)."""
        return self.inactive / self.steps if self.steps else float("nan")

    def summary(self) -> dict[str, Any]:
        """Counts and fractions."""
        return {
            "steps": self.steps,
            "constraints_inactive": self.inactive,
            "solver_failures": self.failed,
            "fraction_linear": self.fraction_linear,
        }


class LinearityMonitor(_StepCounts):
    """Count the steps where the MPC's constraints are inactive (linear law applies).

    Parameters
    ----------
    ctrl : IGCMPCController
        The controller; its ``mpc.solve`` is wrapped on the instance.
    tol : float
        Constraint tolerance (relative to ``1 + |b|``).

    Attributes
    ----------
    steps, inactive, failed : int
        Solves seen, solves whose unconstrained optimum is feasible, solves not ``ok``.
    """

    def __init__(self, ctrl: Any, tol: float = 1e-9) -> None:
        mpc = getattr(ctrl, "mpc", None)
        if mpc is None or not hasattr(mpc, "qp"):
            raise VerificationInputError("controller", "has no condensed MPC to monitor")
        self.ctrl = ctrl
        self.tol = float(tol)
        self.steps = 0
        self.inactive = 0
        self.failed = 0
        inner = mpc.solve

        def solve(e0, models, R_stack, a_ff, solver=None):
            sol = inner(e0, models, R_stack, a_ff, solver)
            self._record(mpc, e0, models, R_stack, a_ff, sol)
            return sol

        mpc.solve = solve
        inner_cost = getattr(mpc, "solve_cost", None)
        if inner_cost is not None:

            def solve_cost(H_u, f_u, R_stack, a_ff):
                sol = inner_cost(H_u, f_u, R_stack, a_ff)
                self._record_cost(mpc, H_u, f_u, R_stack, a_ff, sol)
                return sol

            mpc.solve_cost = solve_cost

    def _record_cost(self, mpc: Any, H_u, f_u, R_stack, a_ff, sol) -> None:
        """:meth:`_record` of a step whose cost came from the compiled kernel."""
        self.steps += 1
        if not sol.ok:
            self.failed += 1
            return
        try:
            z = -np.linalg.solve(H_u, f_u)
        except np.linalg.LinAlgError:
            return
        A, b = mpc.force_constraints(R_stack, a_ff)
        if A.size == 0 or np.all(A @ z <= b + self.tol * (1.0 + np.abs(b))):
            self.inactive += 1

    def _record(self, mpc: Any, e0, models, R_stack, a_ff, sol) -> None:
        self.steps += 1
        if not sol.ok:
            self.failed += 1
            return
        data = mpc.qp(e0, models, R_stack, a_ff)
        try:
            z = -np.linalg.solve(data.H, data.f)
        except np.linalg.LinAlgError:
            return
        if data.A.size == 0 or np.all(data.A @ z <= data.b + self.tol * (1.0 + np.abs(data.b))):
            self.inactive += 1


class AssumedDelayController:
    """A controller that always predicts over its own last ``assumed`` commands.

    Parameters
    ----------
    inner : Controller
        The controller (e.g. the IGC-MPC).
    assumed : int
        Commands it believes pending (its tuned delay in periods).
    """

    def __init__(self, inner: Any, assumed: int) -> None:
        if isinstance(assumed, bool) or int(assumed) != assumed or assumed < 0:
            raise VerificationInputError(
                "assumed", f"must be a non-negative integer, got {assumed}"
            )
        self.inner = inner
        self.assumed = int(assumed)
        self.name = getattr(inner, "name", type(inner).__name__)
        self._hist: deque[np.ndarray] | None = None

    def reset(self) -> None:
        """Reset the inner controller and the command history."""
        self.inner.reset()
        self._hist = None

    def make_step(self, obs: Any, reference: Any) -> np.ndarray:
        """Hand the inner controller its last ``assumed`` commands as the pending ones."""
        n = self.assumed
        if self._hist is None:
            seed = obs.pending[0] if len(obs.pending) else reference.sample(obs.t).a
            self._hist = deque((np.array(seed, dtype=float) for _ in range(n)), maxlen=n or 1)
        pending = tuple(self._hist) if n else ()
        a = np.asarray(self.inner.make_step(replace(obs, pending=pending), reference), float)
        if n:
            self._hist.append(a.copy())
        return a


class PIDLinearityMonitor(_StepCounts):
    """Count the steps where a PID baseline's clamps are inactive (its linear law applies).

    Wraps ``make_step`` on the instance and reads the PID core's state after each step: the
    integral clamp acted when the stored integral sits on its limit ``i_limit / k_i`` (the
    law clips it there exactly when ``k_i (ξ + e dt)`` left ``±i_limit``); the output clamp
    when the output reached ``±a_max`` (the inertial PID's whole output, feed-forward included; the
    PID+FS's FS part, before its feed-forward).

    Parameters
    ----------
    ctrl : PIDController or PIDFSController

    Attributes
    ----------
    steps, inactive : int
        Steps seen and steps with every clamp inactive (``failed`` is always 0).
    """

    def __init__(self, ctrl: Any) -> None:
        if not (hasattr(ctrl, "gains") and hasattr(ctrl, "integral")):
            raise VerificationInputError("controller", "has no PID gains and integral to monitor")
        core = ctrl.gains
        self.ctrl = ctrl
        self.steps = 0
        self.inactive = 0
        self.failed = 0
        inner = ctrl.make_step
        fs = hasattr(ctrl, "fs_errors")

        def make_step(obs: Any, reference: Any) -> np.ndarray:
            a = inner(obs, reference)
            ok = True
            ki, il = np.asarray(core.ki, float), core.i_limit
            if il is not None:
                integral = np.asarray(ctrl.integral, float)
                ok = bool(np.all(np.abs(ki * integral) < il * (1 - 1e-12)))
            if ok and core.a_max is not None:
                # what the clamp saw: the inertial PID clips its whole output (feed-forward
                # included); the PID+FS clips its FS part, the feed-forward (= a_ref) is added after
                out = np.asarray(a, float)
                if fs:
                    s = reference.sample(obs.t)
                    if ctrl.feedforward:
                        out = out - np.asarray(s.a, float)
                    out = np.asarray(s.R, float).T @ out
                ok = bool(np.all(np.abs(out) < core.a_max * (1 - 1e-12)))
            self.steps += 1
            self.inactive += int(ok)
            return a

        ctrl.make_step = make_step


def make_monitor(ctrl: Any) -> LinearityMonitor | PIDLinearityMonitor:
    """The linearity monitor that fits the controller (MPC or PID)."""
    if hasattr(ctrl, "gains") and hasattr(ctrl, "integral"):
        return PIDLinearityMonitor(ctrl)
    return LinearityMonitor(ctrl)


class _RecordingCorrection:
    """Proxy of a model correction that records each step's ``(dA, dB, d)`` output."""

    def __init__(self, inner: Any, sink: list) -> None:
        self._inner = inner
        self._sink = sink

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)

    def __call__(self, ctx: Any) -> Any:
        out = self._inner(ctx)
        self._sink.append(out)
        return out

    def compiled_kernel(self, mpc: Any) -> None:
        """None: the recorded flight builds its cost with numpy, which sees each correction
        (the compiled kernel gives the same cost to rounding)."""
        return None

    def fast_step(self, *args: Any) -> Any:
        fast = getattr(self._inner, "fast_step", None)
        if fast is None:
            return NotImplemented
        out = fast(*args)
        if out is not NotImplemented:
            self._sink.append(out)
        return out


class CorrectionRecorder:
    """Record the learned correction ``(dA, dB, d)`` the MPC used at every step.

    Replaces the controller instance's ``model_correction`` by a proxy that forwards every
    call (and attribute) to it and keeps its output, and wraps ``make_step`` on the instance
    so that ``corrections[k]`` belongs to step ``k`` (``None`` where no correction ran). With
    these, :func:`verification.lyapunov.lifted_states` rebuilds the observer against the
    NN-corrected model (its ``rprev`` state), without touching ``fsigc.control``.

    Parameters
    ----------
    ctrl : IGCMPCController
        With a ``model_correction``.
    """

    def __init__(self, ctrl: Any) -> None:
        inner = getattr(ctrl, "model_correction", None)
        if inner is None:
            raise VerificationInputError("controller", "has no model_correction to record")
        self.corrections: list[Any] = []
        self._calls: list[Any] = []
        ctrl.model_correction = _RecordingCorrection(inner, self._calls)
        step = ctrl.make_step

        def make_step(obs: Any, reference: Any) -> np.ndarray:
            n0 = len(self._calls)
            a = step(obs, reference)
            self.corrections.append(self._calls[n0] if len(self._calls) > n0 else None)
            return a

        ctrl.make_step = make_step
