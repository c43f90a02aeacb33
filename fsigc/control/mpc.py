"""IGC-MPC: model predictive path following in the reference's Frenet–Serret frame.

One control step (:meth:`IGCMPCController.make_step`), paper Algorithm 1 without the network:

1. **Delay compensation.** The commands still in the input-delay FIFO (``obs.pending``, oldest
   first; ``pending[0]`` is applied over the current period) are exact accelerations of the
   inertial double integrator (plus the estimated disturbance ``obs.extra["d"]`` if given), so
   the estimated state is predicted over them, ``x' = Φ_n x + Γ_n a_pending``, with the
   zero-order-hold double integrator of python-control (``n = len(pending)``). The command
   issued now is applied from ``t_0 = t + n dt``; the optimisation starts there.
2. **Guidance.** The error is taken against the *timed* reference (as in the paper,
   :math:`e_k = x_k - x_{ref,k}`): ``e_0 = [R^T (p' - r(t_0)); R^T (v' - v_r(t_0))]`` in the frame
   at ``t_0`` (see :mod:`fsigc.control.fs_model`). The estimated position is also projected onto
   the path (``reference.project`` from the previous foot point advanced by ``dt``) for the
   diagnostics in :attr:`IGCMPCController.stats` (``path_distance``) and
   :attr:`IGCMPCController.last_projection`; the projection does not enter the control, so
   the step only logs ``p`` and the projections run, in order and with the same hints, when
   those diagnostics are read.
3. **Prediction model.** The FS error model of every stage of the horizon (``model="ltv"``)
   or of the first stage for the whole horizon (``model="lti"``), the paper's "linearised and
   discretised around the current operating point", optionally corrected by a learned
   ``(ΔA, ΔB, d)`` (eq. 4-5) through ``model_correction``.
4. **Optimisation.** Eqs. (6)-(7) (:mod:`fsigc.control.mpc_qp`): condensed QP solved by DAQP,
   or the same problem through CasADi Opti + Ipopt (``solver="ipopt"``), with the tilt/thrust
   polytope at every stage and optional soft position bounds.
5. **Command.** ``a_des = a_ff(t_0) + R(t_0) u_0`` with the reference feed-forward
   ``a_ff = a_r + (dt/2 + lead) j_r`` (``lead = settings.feedforward_lead``, 0 by default: a
   first-order inversion of the inner attitude loop's lag for the reference part), minus the
   estimated disturbance if ``disturbance_feedforward``.

Disturbance. With ``settings.use_disturbance_estimate`` the estimator's ``obs.extra["d"]`` is
used when present. Otherwise, with ``settings.disturbance_observer > 0`` (a bandwidth [rad/s],
3 by default), the controller estimates the lumped disturbance (drag, inner-loop lag, mass
error, wind) itself from the velocity and the command applied over the last period,
:math:`\\hat d \\leftarrow \\hat d + \\alpha ((v_k - v_{k-1})/dt - a_{k-1} - \\hat d)`,
:math:`\\alpha = 1 - e^{-\\omega_d dt}`.
With a ``model_correction`` the observer's prediction of the velocity uses the corrected model
of that step (``settings.disturbance_observer_model = "corrected"``, the default): the
correction's ``(ΔA, ΔB, d)`` of the first stage, evaluated at the measured velocity and the
applied command, adds its acceleration :math:`r_{k-1}` to :math:`a_{k-1}`, so :math:`\\hat d`
is only the residual the correction does not explain (a step without correction adds
nothing). The pending commands of the delay compensation are still predicted with
:math:`a + \\hat d` alone (adding :math:`r_{k-1}` there diverged on one of four seeds of the
sinusoid with the trained network at 3 rad/s).

Fallback. If the solver does not report an optimal finite solution (DAQP exit flag other than
1, e.g. an infeasible problem; Ipopt failure), the step uses, in this order: the previous
optimal plan shifted to the current stage (if it still covers it), else the saturated LQR move
``u = -K_{lqr} e_0`` with the DARE gain of the non-rotating model; either way the specific
force is then saturated into the admissible set (vertical component first). Every fallback is
counted in ``stats["fallbacks"]`` and named in ``stats["last_status"]``.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from fsigc.control.base import Observation, as_vector3
from fsigc.control.fs_model import (
    StageModels,
    double_integrator,
    nominal_models,
    transport_models,
)
from fsigc.control.mpc_constraints import saturate_specific_force
from fsigc.control.mpc_qp import CondensedMPC, MPCSolution
from fsigc.control.mpc_settings import MPCSettings
from fsigc.control.mpc_step import OUT_OF_BOX

__all__ = [
    "CorrectionContext",
    "IGCMPCController",
    "MPCSettings",
    "make_igc_mpc",
]

_EZ = np.array([0.0, 0.0, 1.0])
_ZERO3 = np.zeros(3)


@dataclass(frozen=True)
class CorrectionContext:
    """What a learned model correction (eq. 5) is given at each step.

    Attributes
    ----------
    t0 : float
        Time of the first stage (after the delay) [s].
    e0 : numpy.ndarray
        Predicted error at the first stage, shape (6,).
    p, v : numpy.ndarray
        Predicted inertial position and velocity at ``t0`` (after the pending commands),
        shape (3,).
    v_ref : numpy.ndarray
        Inertial reference velocity at ``t0``, shape (3,).
    v_fs : numpy.ndarray
        Predicted velocity in FS components at ``t0``, ``R_0^T v'``, shape (3,).
    v_ref_fs : numpy.ndarray
        Reference velocity in FS components at ``t0``, shape (3,).
    u_prev : numpy.ndarray
        The correction ``u`` issued at the previous step (zeros at the first), shape (3,).
    a_prev : numpy.ndarray
        The previous ``a_des`` (inertial; zeros at the first), shape (3,).
    R : numpy.ndarray
        Stage frames, shape (N_p, 3, 3).
    a_ff : numpy.ndarray
        Stage feed-forward, inertial, shape (N_p, 3).
    omega_frame : numpy.ndarray
        Stage frame rates in frame coordinates, shape (N_p, 3).
    kappa, tau, speed : numpy.ndarray
        Stage curvature, torsion and reference speed, shape (N_p,).
    nominal : StageModels
        The nominal models the correction is added to.
    """

    t0: float
    e0: np.ndarray
    p: np.ndarray
    v: np.ndarray
    v_ref: np.ndarray
    v_fs: np.ndarray
    v_ref_fs: np.ndarray
    u_prev: np.ndarray
    a_prev: np.ndarray
    R: np.ndarray
    a_ff: np.ndarray
    omega_frame: np.ndarray
    kappa: np.ndarray
    tau: np.ndarray
    speed: np.ndarray
    nominal: StageModels

    @classmethod
    def _fast(cls, **fields: Any) -> CorrectionContext:
        # the hot path: a frozen dataclass's __init__ goes through object.__setattr__ per field
        obj = object.__new__(cls)
        obj.__dict__.update(fields)
        return obj


#: ``correction(ctx) -> (dA, dB, d)`` (each may be ``None``; shared or per stage) or ``None``.
ModelCorrection = Callable[[CorrectionContext], Any]


class _Stats(dict):
    """The controller's ``stats``: a dict whose ``path_distance`` is brought up to date on
    read (the projections are replayed lazily, see :meth:`IGCMPCController._project_pending`).

    Writes and reads of the other counters cost what a dict's do; any read that can see
    ``path_distance`` (that key, iteration, ``items``, ``values``, ``copy``, ``dict(stats)``,
    comparison, ``repr``) first runs the pending projections.
    """

    __slots__ = ("_sync",)

    def __init__(self, sync: Callable[[], None], *args: Any) -> None:
        super().__init__(*args)
        self._sync = sync

    def __reduce__(self) -> Any:
        # pickled / deep-copied as the plain dict it shows (not bound to the controller)
        self._sync()
        return (dict, (dict.copy(self),))

    def __getitem__(self, key: Any) -> Any:
        if key == "path_distance":
            self._sync()
        return dict.__getitem__(self, key)

    def get(self, key: Any, default: Any = None) -> Any:
        if key == "path_distance":
            self._sync()
        return dict.get(self, key, default)

    def __iter__(self) -> Any:
        self._sync()
        return dict.__iter__(self)

    def keys(self) -> Any:
        self._sync()
        return dict.keys(self)

    def items(self) -> Any:
        self._sync()
        return dict.items(self)

    def values(self) -> Any:
        self._sync()
        return dict.values(self)

    def copy(self) -> dict[str, Any]:
        self._sync()
        return dict(dict.items(self))

    def __eq__(self, other: object) -> bool:
        self._sync()
        return dict.__eq__(self, other)

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        self._sync()
        return dict.__repr__(self)


def _finite(x: np.ndarray) -> bool:
    """Whether every entry of the 1-D float array ``x`` is finite (one dot product)."""
    return math.isfinite(x @ x) or bool(np.isfinite(x).all())


def _stage_row(smp: Any, half: float) -> np.ndarray:
    """One stage's cached row: p, v, feed-forward a + half·j, frame rate in the frame, κ, τ,
    speed and the flattened frame R (the layout of :class:`_StageBuffer`)."""
    R = smp.R
    return np.concatenate(
        (
            smp.p,
            smp.v,
            smp.a + half * smp.j,
            R.T @ smp.omega,
            (smp.kappa, smp.tau, smp.speed),
            R.reshape(9),
        )
    )


class _StageBuffer:
    """Reference data on the control grid, filled once per grid index (a ring buffer).

    One row per grid index: ``p (0:3), v (3:6), a_ff (6:9), R^T ω (9:12), kappa, tau, speed
    (12:15), R row-major (15:24)``. The first ``window`` slots are mirrored after the last, so
    a step's ``horizon + 1`` stages are one slice (:meth:`rows`); the usual step fills the
    coming ``cap / 2`` stages in one vectorised batch (:meth:`prefetch`).
    """

    P, V, AFF, WB, KAPPA, TAU, SPEED, R = (
        slice(0, 3),
        slice(3, 6),
        slice(6, 9),
        slice(9, 12),
        12,
        13,
        14,
        slice(15, 24),
    )
    GEO = slice(12, 15)  # kappa, tau, speed
    WIDTH = 24

    def __init__(self, capacity: int, dt: float, lead: float = 0.0, window: int = 0) -> None:
        self.cap = capacity
        self.dt = dt
        self.lead = lead
        self.keys = np.full(capacity, -(2**62), dtype=np.int64)
        # the first `window` rows are mirrored after the last one, so that any `window`
        # consecutive slots are one slice (see `rows`)
        self.window = window
        self.data = np.zeros((capacity + window, self.WIDTH))
        self.A = np.zeros((capacity, 6, 6))
        self.B = np.zeros((capacity, 6, 3))
        self.has_model = np.zeros(capacity, dtype=bool)
        self._ahead = np.arange(capacity // 2)

    def clear(self) -> None:
        self.keys[:] = -(2**62)
        self.has_model[:] = False

    def fill(self, reference: Any, idx: np.ndarray, t_anchor: float) -> None:
        slots = idx % self.cap
        ts = t_anchor + idx * self.dt
        half = 0.5 * self.dt + self.lead
        if len(idx) > 2 and hasattr(reference, "sample_many"):
            smp = reference.sample_many(ts)
            R = np.asarray(smp["R"], dtype=float)
            rows = np.column_stack(
                (
                    smp["p"],
                    smp["v"],
                    np.asarray(smp["a"]) + half * np.asarray(smp["j"]),
                    np.einsum("nji,nj->ni", R, np.asarray(smp["omega"], dtype=float)),
                    smp["kappa"],
                    smp["tau"],
                    smp["speed"],
                    R.reshape(-1, 9),
                )
            )
        elif len(idx) == 1:
            row = _stage_row(reference.sample(float(ts[0])), half)
            if not np.isfinite(row).all():
                raise ValueError(f"reference sample is not finite at t = {float(ts[0])}")
            slot = int(slots[0])
            self.data[slot] = row
            if slot < self.window:
                self.data[slot + self.cap] = row
            self.keys[slot] = idx[0]
            self.has_model[slot] = False
            return
        else:
            rows = np.empty((len(idx), self.WIDTH))
            for i, t in enumerate(ts.tolist()):
                rows[i] = _stage_row(reference.sample(t), half)
        if not np.isfinite(rows).all():
            bad = ts[~np.isfinite(rows).all(axis=1)]
            raise ValueError(f"reference sample is not finite at t = {bad[:3].tolist()}")
        self.data[slots] = rows
        mirror = slots < self.window
        if mirror.any():
            self.data[slots[mirror] + self.cap] = rows[mirror]
        self.keys[slots] = idx
        self.has_model[slots] = False

    def rows(self, first_slot: int) -> np.ndarray:
        """Copy of the ``window`` rows from slot ``first_slot`` on (wrapping around)."""
        return self.data[first_slot : first_slot + self.window].copy()

    def prefetch(self, reference: Any, first: int, t_anchor: float) -> None:
        """Fill grid index ``first`` and up to ``cap / 2 - 1`` more after it, in one batch.

        One vectorised ``sample_many`` costs about as much as a few scalar samples, so the
        usual step (one new stage) fills the coming stages ahead; the rows ahead are not in
        the current window (it spans ``horizon + 1 < cap / 2`` slots). A reference without
        ``sample_many``, or a batch that fails (a non-finite sample, a stage beyond a user
        reference's domain: any exception), falls back to the one stage (which raises naming
        its time if it is the bad one).
        """
        if not hasattr(reference, "sample_many"):
            self.fill(reference, np.array([first]), t_anchor)
            return
        try:
            self.fill(reference, first + self._ahead, t_anchor)
        except Exception:  # a stage ahead may be outside a user reference's domain
            self.fill(reference, np.array([first]), t_anchor)

    def models(self, slots: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        need = slots[~self.has_model[slots]]
        if need.size:
            A, B = nominal_models(self.data[need, self.WB], self.dt)
            self.A[need] = A
            self.B[need] = B
            self.has_model[need] = True
        return self.A[slots], self.B[slots]


class IGCMPCController:
    """Integrated guidance and control by MPC in the Frenet–Serret frame (paper eqs. 2-7).

    Parameters
    ----------
    settings : MPCSettings, optional
        All settings; keyword ``options`` override its fields (or build it when omitted).
        Unknown keywords raise ``TypeError`` naming them.
    model_correction : callable, optional
        ``model_correction(ctx: CorrectionContext) -> (dA, dB, d)`` or ``None``: the learned
        correction of eq. (5), added to the nominal model at every step.
    **options
        Fields of :class:`MPCSettings`.

    Attributes
    ----------
    stats : dict
        ``solves`` (solver calls), ``fallbacks`` (steps that used a fallback), ``last_status``
        (solver status, prefixed by ``"fallback: shifted plan"`` or ``"fallback: saturated
        LQR"`` when one was used), ``last_exitflag``, ``solve_time`` (last solver call [s]),
        ``iterations``, ``slack`` (soft-bound slack), ``path_distance`` (distance to the path
        from the projection [m], NaN without it).
    last_projection : Projection or None
        The last projection of ``obs.p`` onto the path.
    """

    name = "igc-mpc"

    def __init__(
        self,
        settings: MPCSettings | None = None,
        *,
        model_correction: ModelCorrection | None = None,
        **options: Any,
    ) -> None:
        if settings is None:
            settings = MPCSettings(**options)
        elif not isinstance(settings, MPCSettings):
            raise TypeError(f"settings must be MPCSettings, got {type(settings).__name__}")
        elif options:
            settings = settings.replace(**options)
        if model_correction is not None and not callable(model_correction):
            raise TypeError("model_correction must be callable")
        self.settings = settings
        self._model_correction = model_correction
        self.mpc = CondensedMPC(settings)
        self._Ad, self._Bd = double_integrator(settings.dt)
        self._Dm = np.zeros((6, 6))
        self._predictors: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._fused: dict[int, np.ndarray] = {}
        # prefetching cap / 2 stages ahead needs horizon + 1 + cap / 2 <= cap
        cap = 1 << max(6, math.ceil(math.log2(2 * (settings.horizon + 16))))
        self._buf = _StageBuffer(
            cap, settings.dt, settings.feedforward_lead, window=settings.horizon + 1
        )
        self._obs_gain = 1.0 - math.exp(-settings.disturbance_observer * settings.dt)
        self._filt_gain = 1.0 - math.exp(-settings.disturbance_filter * settings.dt)
        self._horizon_range = np.arange(settings.horizon + 1)
        # the compiled cost kernel (None: numpy), decided by reset() or the first step
        self._kernel: Any = None
        self._tail: Any = None  # the C step around the kernel (fsigc.control.mpc_step)
        self._kernel_ready = False
        self._constructed = False
        self.reset()
        self._constructed = True

    def __getstate__(self) -> dict[str, Any]:
        # a copy decides its own kernel (ctypes handles and buffers do not copy)
        state = self.__dict__.copy()
        state["_kernel"] = None
        state["_tail"] = None
        state["_kernel_ready"] = False
        return state

    # ------------------------------------------------------------------ lifecycle
    def reset(self) -> None:
        """Forget the reference cache, the last plan, the projection hint and the counters.

        Also readies the compiled cost kernel (built on first use, see
        ``MPCSettings.kernel``) so that the first step does not pay for it; a new
        controller does that at its first ``reset()`` or step.
        """
        if self._constructed and not self._kernel_ready:
            self._resolve_kernel()
        self._buf.clear()
        self._ref: Any = None  # the reference the stage cache was filled from
        self._t_anchor: float | None = None
        self._plan: tuple[int, np.ndarray] | None = None
        self._k0_prev = -(2**62)
        self._u_prev = np.zeros(3)
        self._a_prev = np.zeros(3)
        self._proj_t: float | None = None
        # projections not run yet: rows (p, t) of the current hint chain, replayed on read
        self._proj_log = np.empty((256, 4))
        self._proj_n = 0  # rows logged
        self._proj_done = 0  # rows replayed
        self._proj_ref: Any = None
        self._proj_fresh = True  # the next projection starts a new hint chain
        self._obs_prev: tuple[float, np.ndarray, np.ndarray] | None = None
        self._d_obs = np.zeros(3)
        self._d_filt: np.ndarray | None = None
        self._last_projection: Any = None
        self.stats: dict[str, Any] = _Stats(
            self._project_pending,
            {
                "solves": 0,
                "fallbacks": 0,
                "last_status": "",
                "last_exitflag": 0,
                "solve_time": 0.0,
                "iterations": 0,
                "slack": 0.0,
                "path_distance": float("nan"),
            },
        )

    @property
    def model_correction(self) -> ModelCorrection | None:
        """The learned correction of eq. (5), or ``None``; setting it re-decides the kernel."""
        return self._model_correction

    @model_correction.setter
    def model_correction(self, value: ModelCorrection | None) -> None:
        if value is not None and not callable(value):
            raise TypeError("model_correction must be callable")
        self._model_correction = value
        # a compiled kernel belongs to the correction it was built for
        self._kernel = None
        self._tail = None
        self._kernel_ready = False

    @property
    def kernel(self) -> str | None:
        """How the condensed cost is built: ``"compiled"`` or ``"numpy"`` (see
        ``MPCSettings.kernel``); ``None`` until ``reset()`` or the first step decides.

        With ``"compiled"``, a step whose NN input leaves the training box still takes the
        numpy path (it applies the out-of-range policy; the correction's ``stats`` count
        those steps).
        """
        if not self._kernel_ready:
            return None
        return "numpy" if self._kernel is None else "compiled"

    def _resolve_kernel(self) -> Any:
        """Build (or reuse) the compiled cost kernel, or ``None`` for the numpy path.

        Numpy, silently, where the kernel does not reproduce the configuration (documented
        in ``MPCSettings.kernel``); with ``kernel="auto"`` a kernel that fails to build
        warns and falls back; with ``"compiled"`` both raise (and the next step tries again).
        """
        from fsigc.codegen import KernelError
        from fsigc.control.mpc_kernel import TransportQPKernel

        mode = self.settings.kernel
        kernel = None
        factory = getattr(self.model_correction, "compiled_kernel", None)
        obstacle = self.settings.compiled_kernel_obstacle()
        if obstacle is None and self.model_correction is not None and factory is None:
            obstacle = "the model correction has no compiled form (no compiled_kernel)"
        if mode == "numpy" or (obstacle is not None and mode == "auto"):
            pass
        elif obstacle is not None:
            raise ValueError(f"kernel='compiled' is not possible: {obstacle}")
        else:
            try:
                kernel = TransportQPKernel(self.mpc) if factory is None else factory(self.mpc)
            except KernelError as exc:
                if mode == "compiled":
                    raise
                warnings.warn(
                    f"{self.name}: the condensed cost is built with numpy, the compiled "
                    f"kernel failed: {exc}",
                    RuntimeWarning,
                    stacklevel=3,
                )
            if kernel is None and mode == "compiled":
                raise ValueError(
                    "kernel='compiled' is not possible: the model correction has no "
                    "compiled form for these settings (compiled_kernel returned None)"
                )
        self._kernel = kernel
        self._tail = None if kernel is None else self._build_tail(kernel, mode)
        self._kernel_ready = True
        return kernel

    def _build_tail(self, kernel: Any, mode: str) -> Any:
        """The C step around ``kernel`` (:mod:`fsigc.control.mpc_step`), or ``None``: the
        kernel then runs with the numpy step around it (warned with ``"auto"``)."""
        from fsigc.control.mpc_step import CompiledMPCStep, MPCStepError

        if not hasattr(kernel, "layout"):
            return None  # a correction's own kernel without the C step's interface
        buf = self._buf
        columns = {"R": buf.R, "AFF": buf.AFF, "V": buf.V, "GEO": buf.GEO, "WIDTH": buf.WIDTH}
        try:
            s = self.settings
            residual = (
                self.model_correction is not None
                and s.disturbance_observer > 0.0
                and s.disturbance_observer_model == "corrected"
            )
            if residual and not kernel.layout.velocity_rows:
                return None  # the observer needs the correction's rows: the numpy step
            return CompiledMPCStep(kernel, self.mpc, buf.data, columns, residual=residual)
        except MPCStepError as exc:
            if mode == "compiled":
                raise ValueError(f"kernel='compiled' is not possible: {exc}") from exc
            warnings.warn(
                f"{self.name}: the step around the compiled kernel runs in numpy: {exc}",
                RuntimeWarning,
                stacklevel=4,
            )
            return None

    @property
    def last_projection(self) -> Any:
        """The last projection of ``obs.p`` onto the path (``None`` before the first)."""
        self._project_pending()
        return self._last_projection

    def _project_pending(self) -> None:
        """Run the projections logged since the last read, in order, with the same hints.

        The projection only feeds diagnostics (``stats["path_distance"]``,
        :attr:`last_projection`), so the step logs ``(p, t)`` and the projections run when
        those are read: the same calls (each hint is the previous foot point advanced by
        ``dt``, ``t`` at the start of a chain) give the same values. A new chain (new
        reference, :meth:`reset`) drops the rows of the old one, whose results would only be
        overwritten.
        """
        n = self._proj_n
        i = self._proj_done
        if i >= n:
            return
        log = self._proj_log
        ref = self._proj_ref
        dt = self.settings.dt
        proj = None
        try:
            for k in range(i, n):
                t = float(log[k, 3])
                hint = t if self._proj_t is None else self._proj_t + dt
                proj = ref.project(log[k, :3], t_hint=hint)
                self._proj_t = float(proj.t)
                self._proj_done = k + 1
        except Exception as exc:  # a diagnostic must not make the stats unreadable
            # recorded, not raised: the control never used the projection, and a read of
            # ``stats`` (print, dict, pickle) must not fail long after the step
            dict.__setitem__(self.stats, "path_distance", math.nan)
            dict.__setitem__(
                self.stats, "projection_error", f"t = {t:.6g} s: {type(exc).__name__}: {exc}"
            )
            self._last_projection = None
            self._proj_n = self._proj_done = 0
            self._proj_fresh = True  # restart the hint chain at the next step
            return
        self._last_projection = proj
        dict.__setitem__(self.stats, "path_distance", float(proj.distance))
        # replayed rows are not needed again (the chain goes on from ``_proj_t``)
        self._proj_n = self._proj_done = 0

    @property
    def disturbance_estimate(self) -> np.ndarray:
        """The own observer's current estimate :math:`\\hat d` [m/s², inertial], a copy.

        Zeros while the observer is off or has not had two consecutive steps yet.
        """
        return self._d_obs.copy()

    # ------------------------------------------------------------------ linear structure
    def delay_predictor(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Inertial predictor over ``n`` pending commands: ``x' = Φ x + Γ vec(a_pending)``.

        Parameters
        ----------
        n : int
            Number of pending commands (the delay in periods).

        Returns
        -------
        Phi : numpy.ndarray
            ``A_d^n`` of the zero-order-hold double integrator, shape (6, 6).
        Gamma : numpy.ndarray
            ``[A_d^{n-1} B_d, ..., B_d]``, shape (6, 3 n) (oldest command first).
        """
        if int(n) != n or n < 0:
            raise ValueError(f"n must be a non-negative integer, got {n}")
        n = int(n)
        if n not in self._predictors:
            Phi = np.eye(6)
            cols = []
            for _ in range(n):
                cols.insert(0, Phi @ self._Bd)
                Phi = self._Ad @ Phi
            Gamma = np.hstack(cols) if cols else np.zeros((6, 0))
            self._predictors[n] = (Phi, Gamma)
        return self._predictors[n]

    def _fused_predictor(self, n: int) -> np.ndarray:
        M = self._fused.get(n)
        if M is None:
            Phi, Gam = self.delay_predictor(n)
            Gsum = Gam.reshape(6, n, 3).sum(axis=1) if n else np.zeros((6, 3))
            M = np.hstack((Phi, Gam, Gsum))
            self._fused[n] = M
        return M

    def first_move_gain(self, models: StageModels | None = None) -> np.ndarray:
        """Unconstrained first move ``u_0 = -K e_0`` of the MPC.

        ``e_0`` is the FS error at ``t_0 = t + n dt``, after the prediction over the ``n``
        pending commands. Without frame rotation (a straight reference, ``R`` constant,
        ``model="lti"`` or ``"ltv"`` alike) and without active constraints or a disturbance
        estimate the whole step is linear:

        .. math::

            e_0 = \\Phi_n e + \\Gamma_n\\,\\mathrm{vec}(R^\\top (a_{pending} - a_{ff})),
            \\qquad a_{des} = a_{ff}(t_0) - R K e_0,

        with :math:`(\\Phi_n, \\Gamma_n)` from :meth:`delay_predictor` and ``e`` the error at
        ``t``; ``R^T (a - a_ff)`` are the pending corrections in FS components. With a
        disturbance estimate :math:`\\hat d` (the default own observer, or ``obs.extra["d"]``)
        and ``disturbance_feedforward`` the pending commands are predicted with
        :math:`a + \\hat d` and the command is :math:`a_{des} = a_{ff} - \\hat d - R K e_0`; the
        observer adds three states,
        :math:`\\hat d_{k+1} = \\hat d_k + \\alpha ((v_k - v_{k-1})/dt - a_{k-1} - \\hat d_k)`
        with :math:`\\alpha = 1 - e^{-\\omega_d dt}` and :math:`a_{k-1}` the command applied
        over the last period (``pending[0]`` of the previous step).

        Parameters
        ----------
        models : StageModels, optional
            Prediction model; default the non-rotating nominal model.

        Returns
        -------
        numpy.ndarray
            ``K``, shape (3, 6).
        """
        return self.mpc.first_move_gain(models)

    # ------------------------------------------------------------------ the step
    def _check_obs(self, obs: Observation) -> tuple:
        """``(t, p, v, pending, d_hat, w)`` of a checked observation.

        ``w = [p, v, pending (flat), 0, 0, 0]`` is the predictor's input with a slot for the
        disturbance (one array built and one finiteness test for the three fields; the
        field is named only when the test fails). ``pending`` is a view of ``w`` or ``None``.
        """
        try:
            t = float(obs.t)
        except (TypeError, ValueError):
            raise ValueError(f"obs.t must be a number, got {obs.t!r}") from None
        if not math.isfinite(t):
            raise ValueError(f"obs.t must be finite, got {t}")
        p = np.asarray(obs.p, dtype=float)
        v = np.asarray(obs.v, dtype=float)
        if p.shape != (3,) or v.shape != (3,):
            as_vector3(p, "obs.p")  # raises naming the field
            as_vector3(v, "obs.v")
        dt = self.settings.dt
        if not abs(float(obs.dt) - dt) <= 1e-9 * dt:
            raise ValueError(f"obs.dt = {obs.dt} differs from the MPC's settings.dt = {dt}")
        pending = None
        n = len(obs.pending)
        if n:
            pa = np.asarray(obs.pending, dtype=float)
            if pa.ndim != 2 or pa.shape[1] != 3:
                raise ValueError(
                    f"obs.pending must be a sequence of (3,) commands, got shape {pa.shape}"
                )
            w = np.concatenate((p, v, pa.reshape(-1), _ZERO3))
            pending = w[6:-3].reshape(n, 3)
        else:
            w = np.concatenate((p, v, _ZERO3))
        # one dot product: finite iff every entry is, unless it overflows (then the entries
        # are looked at)
        if not _finite(w):
            as_vector3(p, "obs.p")
            as_vector3(v, "obs.v")
            if not np.isfinite(w[6:]).all():
                raise ValueError("obs.pending must be finite")
        d_hat = obs.extra.get("d") if obs.extra else None
        if d_hat is not None:
            # checked even when not used
            if not (
                type(d_hat) is np.ndarray
                and d_hat.dtype == np.float64
                and d_hat.shape == (3,)
                and math.isfinite(d_hat @ d_hat)
            ):
                d_hat = as_vector3(d_hat, 'obs.extra["d"]')
            if not self.settings.use_disturbance_estimate:
                d_hat = None
        return t, p, v, pending, d_hat, w

    def _observe_disturbance(self, t: float, v: np.ndarray) -> np.ndarray:
        """First-order disturbance observer on the velocity (used without ``extra["d"]``)."""
        dt = self.settings.dt
        prev = self._obs_prev
        if prev is not None and abs(t - prev[0] - dt) <= 1e-6 * dt:
            # in floats: the same IEEE operations, entry by entry, as the array expression
            # d += g ((v - v_prev) / dt - a_prev - d), without five 3-vector temporaries
            g = self._obs_gain
            d = self._d_obs
            d0, d1, d2 = d.tolist()
            v0, v1, v2 = v.tolist()
            p0, p1, p2 = prev[1].tolist()
            a0, a1, a2 = prev[2].tolist()
            d[0] = d0 + g * (((v0 - p0) / dt - a0) - d0)
            d[1] = d1 + g * (((v1 - p1) / dt - a1) - d1)
            d[2] = d2 + g * (((v2 - p2) / dt - a2) - d2)
        return self._d_obs.copy()

    def _grid(self, reference: Any, t: float) -> int:
        dt = self.settings.dt
        if self._ref is not reference or self._t_anchor is None:
            self._buf.clear()
            self._k0_prev = -(2**62)
            self._ref = reference
            self._t_anchor = t
            self._plan = None
            self._proj_fresh = True  # the hint chain restarts at the next projection
        k = round((t - self._t_anchor) / dt)
        if abs(t - self._t_anchor - k * dt) > 1e-6 * dt:
            self._buf.clear()
            self._k0_prev = -(2**62)
            self._t_anchor = t
            self._plan = None
            k = 0
        return k

    def make_step(self, obs: Observation, reference: Any) -> np.ndarray:
        """Return the desired inertial acceleration ``a_des`` [m/s², gravity excluded].

        Parameters
        ----------
        obs : Observation
            Estimated position/velocity, pending commands, optional ``extra["d"]``.
        reference : Reference
            The timed reference (``sample``, optionally ``sample_many``, and ``project``).

        Returns
        -------
        numpy.ndarray
            Shape (3,).

        Raises
        ------
        ValueError
            Non-finite or misshaped observation fields (named), a control period different
            from ``settings.dt``, a non-finite reference sample.
        """
        s = self.settings
        t, p, v, pending, d_hat, w = self._check_obs(obs)
        pending_raw = pending
        observer = d_hat is None and s.disturbance_observer > 0.0
        residual = (
            observer
            and self.model_correction is not None
            and s.disturbance_observer_model == "corrected"
        )
        if observer:
            d_hat = self._observe_disturbance(t, v)
        elif d_hat is not None and s.disturbance_filter > 0.0:
            if self._d_filt is None:
                self._d_filt = d_hat.copy()
            else:
                self._d_filt += self._filt_gain * (d_hat - self._d_filt)
            d_hat = self._d_filt.copy()
        if not s.delay_compensation:
            pending = None
        n = 0
        if pending is None:
            x = w[:6]
        else:
            n = pending.shape[0]
            M = self._fused_predictor(n)  # [Phi | Gamma | sum of Gamma's blocks]
            if d_hat is not None:
                w[-3:] = d_hat
        k0 = self._grid(reference, t) + n
        buf = self._buf
        cap = buf.cap
        n_p = s.horizon
        s0 = k0 % cap
        keys = buf.keys
        if k0 == self._k0_prev + 1 and keys[(s0 + n_p - 1) % cap] == k0 + n_p - 1:
            # the usual step: the window moved by one, only its last stage is new
            if keys[(s0 + n_p) % cap] != k0 + n_p:
                buf.prefetch(reference, k0 + n_p, self._t_anchor)
        else:
            idx = k0 + self._horizon_range
            missing = keys[idx % cap] != idx
            if missing.any():
                buf.fill(reference, idx[missing], self._t_anchor)
        self._k0_prev = k0
        kernel = self._kernel if self._kernel_ready else self._resolve_kernel()
        tail = self._tail
        # what a C step that did not finish leaves: its kernel outputs (the solve goes to
        # DAQP), or that the NN features left the box (the numpy path; no kernel again)
        tail_terms: tuple[Any, Any, Any] | None = None
        out_of_box = False
        if (
            tail is not None
            and pending is not None
            and (d_hat is None or s.disturbance_feedforward)
            and tail.data is buf.data
            and not self._solver_wrapped()
            and (self.model_correction is None or kernel.usable())
        ):
            tw = tail.bind_predictor(M)
            tw[:] = w
            if kernel.layout.a_prev is not None:
                tail.a_prev[:] = self._a_prev
            status = tail(s0, d_hat is not None)
            if status == 0:
                return self._finish_compiled(
                    tail, kernel, k0, t, p, v, pending_raw, reference, observer, residual
                )
            if status == OUT_OF_BOX:
                out_of_box = True
            else:  # active constraints or a Hessian DAQP must judge: the same cost terms
                corr = kernel.accept()[2] if self.model_correction is not None else None
                tail_terms = (kernel.H, kernel.f, corr)
        if pending is not None:
            x = M @ w  # the delay prediction (the C step makes its own)
        D = buf.rows(s0)
        R_all = D[:, buf.R].reshape(-1, 3, 3)
        R_st = R_all[:-1]
        aff = D[:-1, buf.AFF]
        R0 = R_all[0]
        e0 = (x - D[0, :6]).reshape(2, 3) @ R0
        e0 = e0.reshape(6)
        lti = s.model == "lti"
        terms = None
        if kernel is not None and (d_hat is None or s.disturbance_feedforward) and not out_of_box:
            if d_hat is not None:
                aff = aff - d_hat
            if tail_terms is not None:
                terms = tail_terms
            elif self.model_correction is None:
                H_u, f_u = kernel(D[0, buf.R], D[1, buf.R], e0)
                terms = (H_u, f_u, None)
            else:
                terms = kernel(
                    D[0, buf.R], D[1, buf.R], aff[0], x[3:], D[0, buf.V], self._a_prev,
                    D[0, buf.GEO], e0,
                )  # fmt: skip
            if terms is None and d_hat is not None:
                aff = D[:-1, buf.AFF]  # the numpy path below subtracts d_hat itself
        if terms is not None:
            corr = terms[2]
        elif s.discretisation == "transport" and lti:
            # transport_models for the first stage alone: diag(Om, Om) (A_d, B_d)
            Dm = self._Dm
            Om = R_all[1].T @ R0
            Dm[:3, :3] = Om
            Dm[3:, 3:] = Om
            A, B = Dm @ self._Ad, Dm @ self._Bd
            models = StageModels.unchecked(A, B)
        else:
            if s.discretisation == "transport":
                A, B = transport_models(R_all, s.dt)
            else:
                slots = (k0 + self._horizon_range[:-1]) % cap
                A, B = buf.models(slots[:1] if lti else slots)
            models = StageModels.unchecked(A[0], B[0]) if lti else StageModels.unchecked(A, B)
        if terms is None and d_hat is not None:
            if s.disturbance_feedforward:
                aff = aff - d_hat
            else:
                d_fs = np.einsum("nji,j->ni", R_st, d_hat)
                models = StageModels.unchecked(
                    models.A, models.B, np.einsum("...ij,...j->...i", B, d_fs)
                )
        if terms is None:
            corr = None
        if terms is None and self.model_correction is not None:
            models, corr = self._corrected(
                models,
                t_first=float(self._t_anchor + k0 * s.dt),
                e0=e0,
                x=x,
                D=D,
                R_st=R_st,
                aff=aff,
            )
        if s.projection:
            self._log_projection(p, t, reference)
        if terms is None:
            sol = self.mpc.solve(e0, models, R_st, aff)
        elif terms is tail_terms:  # the C step already refused the unconstrained optimum
            sol = self.mpc.solve_cost(terms[0], terms[1], R_st, aff, unconstrained_refused=True)
        else:
            sol = self.mpc.solve_cost(terms[0], terms[1], R_st, aff)
        self._record(sol)
        if sol.ok:
            u0 = sol.u[0]
            self._plan = (k0, sol.u)
            a_des = aff[0] + R0 @ u0
        else:
            u0, source = self._fallback_input(k0, e0)
            self.stats["fallbacks"] += 1
            self.stats["last_status"] = f"fallback: {source} ({sol.status})"
            f = saturate_specific_force(
                aff[0] + R0 @ u0 + s.g * _EZ,
                s.tilt_max,
                s.specific_force_min,
                s.specific_force_max,
            )
            a_des = f - s.g * _EZ
            u0 = R0.T @ (a_des - aff[0])
        self._u_prev = u0
        self._a_prev = a_des
        if observer:
            applied = pending_raw[0] if pending_raw is not None else a_des
            if residual and corr is not None:
                applied = applied + self._correction_acceleration(
                    corr, p, v, applied, D, R_all, aff[0]
                )
            self._obs_prev = (t, v, applied)
        return a_des

    def _log_projection(self, p: np.ndarray, t: float, reference: Any) -> None:
        """Diagnostics only: logged here, projected when read (:meth:`_project_pending`)."""
        if self._proj_fresh:
            self._proj_fresh = False
            self._proj_n = self._proj_done = 0
            self._proj_t = None
            self._proj_ref = reference
        log = self._proj_log
        m = self._proj_n
        if m == log.shape[0]:
            log = self._proj_log = np.concatenate((log, np.empty_like(log)))
        row = log[m]
        row[:3] = p
        row[3] = t
        self._proj_n = m + 1

    def _solver_wrapped(self) -> bool:
        """Whether ``mpc.solve`` or ``mpc.solve_cost`` is replaced on the instance (e.g. by
        :class:`verification.monitor.LinearityMonitor`): then every step calls them."""
        d = self.mpc.__dict__
        return "solve_cost" in d or "solve" in d

    def _finish_compiled(
        self,
        tail: Any,
        kernel: Any,
        k0: int,
        t: float,
        p: np.ndarray,
        v: np.ndarray,
        pending_raw: np.ndarray,
        reference: Any,
        observer: bool,
        residual: bool,
    ) -> np.ndarray:
        """The rest of a step whose C step found a feasible unconstrained optimum: what the
        numpy step does after its solve, with the C step's command."""
        s = self.settings
        out = tail.out
        U = tail.z.reshape(self.mpc.n_c, 3).copy()
        sol = MPCSolution._fast(U, True, "optimal", 1, float(out[18]), 0.0, 1)
        if self.model_correction is not None:
            kernel.count_call()
        if s.projection:
            self._log_projection(p, t, reference)
        self._record(sol)
        self._plan = (k0, U)
        a_des = out[15:18].copy()
        self._u_prev = U[0]
        self._a_prev = a_des
        if observer:
            applied = pending_raw[0]
            if residual:
                applied = applied + out[19:22]  # _correction_acceleration, by the C step
            self._obs_prev = (t, v, applied)
        return a_des

    def _correction_acceleration(
        self,
        corr: tuple[Any, Any, Any],
        p: np.ndarray,
        v: np.ndarray,
        applied: np.ndarray,
        D: np.ndarray,
        R_all: np.ndarray,
        aff0: np.ndarray,
    ) -> np.ndarray:
        """Inertial acceleration the learned correction adds over the coming period.

        The first stage's correction ``(ΔA, ΔB, d)`` (the one in the QP) evaluated at the
        measured state ``(p, v)`` and the command ``applied`` over ``[t, t + dt]``, in the
        first stage's error coordinates: its velocity rows are the extra velocity increment
        over one period in the next stage's frame, ``R_1 Δe_v / dt`` the mean acceleration.
        """
        R0 = R_all[0]
        rows = getattr(corr, "velocity_rows", None)
        if rows is not None:
            # a correction that gives the velocity rows of [dA_v | dB | d] (the NN's shared
            # one, dA zero on the position columns): [R0^T (v - v_ref); R0^T du; 1] in one
            w = np.array((v, applied))
            w[0] -= D[0, 3:6]
            w[1] -= aff0
            z = np.empty(7)
            z[:6] = (w @ R0).reshape(6)
            z[6] = 1.0
            return R_all[1] @ (rows @ z) / self.settings.dt
        dA, dB, d = corr
        dv = None  # the sum of the terms present (zeros without any)
        if dA is not None:
            dA = np.asarray(dA, dtype=float)
            dA0 = dA[0] if dA.ndim == 3 else dA
            # [R0^T (p - p_ref); R0^T (v - v_ref)] in one product
            e = ((np.concatenate((p, v)) - D[0, 0:6]).reshape(2, 3) @ R0).reshape(6)
            dv = dA0[3:] @ e
        if dB is not None:
            dB = np.asarray(dB, dtype=float)
            dB0 = dB[0] if dB.ndim == 3 else dB
            term = dB0[3:] @ ((applied - aff0) @ R0)
            dv = term if dv is None else dv + term
        if d is not None:
            d = np.asarray(d, dtype=float)
            term = (d[0] if d.ndim == 2 else d)[3:]
            dv = term if dv is None else dv + term
        if dv is None:
            dv = np.zeros(3)
        return R_all[1] @ dv / self.settings.dt

    def _record(self, sol: MPCSolution) -> None:
        st = self.stats
        # one C-level update (the _Stats read hook is for path_distance only)
        dict.update(
            st,
            solves=dict.__getitem__(st, "solves") + 1,
            last_status=sol.status,
            last_exitflag=sol.exitflag,
            solve_time=sol.solve_time,
            iterations=sol.iterations,
            slack=sol.slack,
        )

    def _fallback_input(self, k0: int, e0: np.ndarray) -> tuple[np.ndarray, str]:
        if self._plan is not None:
            k_plan, U = self._plan
            j = k0 - k_plan
            if 0 < j < self.settings.horizon:
                return U[self.mpc.stage_input[j]], "shifted plan"
        return -self.mpc.K_lqr @ e0, "saturated LQR"

    def _corrected(
        self,
        models: StageModels,
        *,
        t_first: float,
        e0: np.ndarray,
        x: np.ndarray,
        D: np.ndarray,
        R_st: np.ndarray,
        aff: np.ndarray,
    ) -> tuple[StageModels, tuple[Any, Any, Any] | None]:
        buf = self._buf
        D = D[:-1]
        fast = getattr(self.model_correction, "fast_step", None)
        if fast is not None:
            # a correction that can work from the arrays (the NN's): no context to build
            out = fast(
                R_st,
                aff,
                x[3:],
                D[0, buf.V],
                self._a_prev,
                float(D[0, buf.KAPPA]),
                float(D[0, buf.TAU]),
                float(D[0, buf.SPEED]),
                models.B,
            )
            if out is not NotImplemented:
                return self._apply_correction(models, out)
        R0 = R_st[0]
        ctx = CorrectionContext._fast(
            t0=t_first,
            e0=e0,
            p=x[:3].copy(),
            v=x[3:].copy(),
            v_ref=D[0, buf.V].copy(),
            v_fs=R0.T @ x[3:],
            v_ref_fs=R0.T @ D[0, buf.V],
            u_prev=self._u_prev.copy(),
            a_prev=self._a_prev.copy(),
            R=R_st,
            a_ff=aff,
            omega_frame=D[:, buf.WB],
            kappa=D[:, buf.KAPPA],
            tau=D[:, buf.TAU],
            speed=D[:, buf.SPEED],
            nominal=models,
        )
        return self._apply_correction(models, self.model_correction(ctx))

    @staticmethod
    def _apply_correction(
        models: StageModels, out: Any
    ) -> tuple[StageModels, tuple[Any, Any, Any] | None]:
        if out is None:
            return models, None
        try:
            dA, dB, d = out
        except (TypeError, ValueError):
            raise ValueError("model_correction must return (dA, dB, d) or None") from None
        # a tuple is kept as it is (it may carry the velocity rows, see
        # _correction_acceleration)
        return models.corrected(dA, dB, d), out if isinstance(out, tuple) else (dA, dB, d)


def make_igc_mpc(context: Any, **options: Any) -> IGCMPCController:
    """Registry factory: an :class:`IGCMPCController` for the loop described by ``context``.

    The control period and gravity come from ``context``; unless given in ``options`` the
    specific-force limits are the vehicle's thrust limits per unit nominal mass, the upper one
    with a 10 % margin (``0.9 thrust_max / mass``) and the lower one at least 2 m/s².

    Parameters
    ----------
    context : ControllerContext
        ``dt``, ``delay`` and ``vehicle`` (``mass``, ``g``, ``thrust_min``, ``thrust_max``).
    **options
        Fields of :class:`MPCSettings`.

    Returns
    -------
    IGCMPCController
    """
    veh = context.vehicle
    options.setdefault("dt", float(context.dt))
    options.setdefault("g", float(veh.g))
    options.setdefault("specific_force_max", 0.9 * float(veh.thrust_max) / float(veh.mass))
    options.setdefault("specific_force_min", max(2.0, float(veh.thrust_min) / float(veh.mass)))
    return IGCMPCController(**options)
