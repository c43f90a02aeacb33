"""Closed-loop linearisation of the IGC-(NN)MPC at a frozen operating point.

Model
-----
At an operating point of the reference the frame turns by the constant rotation
:math:`\\Omega = R_{k+1}^\\top R_k` per period (exact on a circle or a helix, frozen
elsewhere). In the frame at step ``k`` the plant is the MPC's own FS error model (the
zero-order-hold double integrator transported by :math:`D = \\mathrm{diag}(\\Omega, \\Omega)`,
:func:`fsigc.control.fs_model.transport_models`), plus the NN's :math:`(\\Delta A, \\Delta B)`
for the IGC-NNMPC, driven by the command issued ``d`` periods earlier:

.. math::

    e_{k+1} = (D A + \\Delta A)\\, e_k + (D B + \\Delta B)\\, m_{k-d} + D B\\, w_k ,

with ``m_j`` the command's correction :math:`a_j - a_{ff}(t_{j+n})` re-expressed in the
current frame and ``w`` the lumped acceleration disturbance (FS components). The controller
sees ``x̂ = x + η`` (estimation error ``η``), predicts over the ``n`` commands it believes
pending (``n = d`` in the co-simulation, where the master hands it the FIFO; ``n`` fixed by
tuning for the delay-mismatch analysis) with the nominal double integrator, and applies the
unconstrained first move :math:`u_k = -K e_0` (:meth:`IGCMPCController.first_move_gain` for the
MPC's model at the operating point),

.. math::

    e_0 = D^n \\Big(A^n \\hat e_k + \\sum_{i=0}^{n-1} A^{n-1-i} B\\,(m_{k-n+i} + \\hat d_k)\\Big),
    \\qquad m_k = -\\hat d_k + (\\Omega^\\top)^n u_k ,

where :math:`\\hat d` is the MPC's own disturbance observer (when on),
:math:`\\hat d_k = \\hat d_{k-1}
+ \\alpha((\\hat v_k - \\hat v_{k-1})/dt - a_{k-1} - \\hat d_{k-1})`.
The lifted state is ``z = [e (6); m_{k-1}, ..., m_{k-M} (3M); d̂ (3); Ω ê_{v,k-1} (3)]``
(the last two only with the observer), every vector in the frame at ``k``:

.. math::

    z_{k+1} = F z_k + E_w w_k + E_\\eta \\eta_k .

:func:`lifted_loop` builds ``F`` (any ``d``, ``n``, ``Ω``), and :func:`delay_form` the same loop
written as a delay system :math:`z_{k+1} = A_0 z_k + A_d z_{k-h} + E w_k` for the delay
mismatch (actual delay ``M + h``, ``M`` the controller's memory) in the form :mod:`lmi` takes;
that form needs :math:`\\Omega = I` (a straight operating point), because with rotation the
delayed memory would have to be turned by :math:`\\Omega^h`.

Assumptions (checked along simulated runs by :mod:`verification.monitor`): no active force
constraint (the MPC then applies exactly this linear law), no solver fallback, a reference
whose frame rate varies slowly (frozen :math:`\\Omega`), and for ``d != n`` the feed-forward
timing error :math:`a_{ff}(t_{k-d+n}) - a_{ff}(t_k)` (of order :math:`|n - d|\\,dt\\,|j_r|`) is
not part of the model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from verification.errors import NoLinearFormError, OperatingPointError, VerificationInputError

__all__ = [
    "LiftedLoop",
    "LoopModel",
    "PIDLoopModel",
    "delay_form",
    "deterministic_response",
    "double_integrator",
    "feedforward_deficit",
    "lifted_loop",
    "loop_model",
    "pid_loop_model",
]


def double_integrator(dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold double integrator ``[p; v]`` (3 axes), closed form.

    Parameters
    ----------
    dt : float
        Period [s].

    Returns
    -------
    A, B : numpy.ndarray
        Shapes (6, 6) and (6, 3).
    """
    eye = np.eye(3)
    A = np.block([[eye, dt * eye], [np.zeros((3, 3)), eye]])
    B = np.vstack([0.5 * dt * dt * eye, dt * eye])
    return A, B


def _blk(Om: np.ndarray) -> np.ndarray:
    D = np.zeros((6, 6))
    D[:3, :3] = Om
    D[3:, 3:] = Om
    return D


@dataclass(frozen=True)
class LoopModel:
    """Data of the linear closed loop at one operating point.

    Attributes
    ----------
    dt : float
        Control period [s].
    delay : int
        Plant input delay ``d`` [periods].
    assumed : int
        Commands the controller predicts over, ``n`` (``delay`` unless mismatched).
    K : numpy.ndarray
        First-move gain, shape (3, 6).
    alpha : float
        Observer gain :math:`1 - e^{-\\omega_d dt}` (0: no observer).
    Omega : numpy.ndarray
        Frame rotation per period :math:`R_{k+1}^T R_k`, shape (3, 3).
    dA, dB : numpy.ndarray
        Plant corrections (the NN's ΔA, ΔB; zero for the nominal model), (6, 6) and (6, 3).
    info : dict
        Where the data came from (operating point, controller settings).
    observer_corrected : bool
        The observer measures against the corrected model (``disturbance_observer_model =
        "corrected"``): it also subtracts the correction's acceleration
        :math:`r_k = R_{k+n+1} [\\Delta A\\, e'
        + \\Delta B\\, R_{k+n}^T(a_{k-n} - a_{ff,0})]_v / dt`
        of the previous step (``e'`` the estimated state against the reference at
        ``t_{k+n}``), one more lifted state ``rprev``.
    plant_corrected : bool
        Add ``dA, dB`` to the plant (default: the NN is taken to describe the plant); False
        keeps them in the controller only (for tests on an exact double integrator).
    """

    dt: float
    delay: int
    assumed: int
    K: np.ndarray
    alpha: float = 0.0
    Omega: np.ndarray = field(default_factory=lambda: np.eye(3))
    dA: np.ndarray = field(default_factory=lambda: np.zeros((6, 6)))
    dB: np.ndarray = field(default_factory=lambda: np.zeros((6, 3)))
    info: dict[str, Any] = field(default_factory=dict)
    observer_corrected: bool = False
    plant_corrected: bool = True

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise VerificationInputError("dt", f"must be positive, got {self.dt}")
        for name in ("delay", "assumed"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or v < 0:
                raise VerificationInputError(name, f"must be a non-negative integer, got {v!r}")
            object.__setattr__(self, name, int(v))
        for name, shape in (("K", (3, 6)), ("Omega", (3, 3)), ("dA", (6, 6)), ("dB", (6, 3))):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.shape != shape or not np.all(np.isfinite(arr)):
                raise VerificationInputError(name, f"must be a finite {shape} matrix")
            object.__setattr__(self, name, arr)
        if not (math.isfinite(self.alpha) and 0.0 <= self.alpha < 1.0):
            raise VerificationInputError("alpha", f"must lie in [0, 1), got {self.alpha}")

    @property
    def observer(self) -> bool:
        """Whether the disturbance observer is part of the loop."""
        return self.alpha > 0.0

    def memory(self, delay: int | None = None) -> int:
        """Command memory ``M`` the lifted state needs for plant delay ``delay``."""
        d = self.delay if delay is None else int(delay)
        return max(d, self.assumed + (1 if self.observer else 0), 1)

    def with_delay(self, delay: int) -> LoopModel:
        """The same controller with another plant delay (the controller's ``n`` unchanged)."""
        return LoopModel(self.dt, delay, self.assumed, self.K, self.alpha, self.Omega,
                         self.dA, self.dB, dict(self.info), self.observer_corrected,
                         self.plant_corrected)  # fmt: skip

    def with_gain(self, K: np.ndarray) -> LoopModel:
        """The same loop with another gain (e.g. a scaled one)."""
        return LoopModel(self.dt, self.delay, self.assumed, K, self.alpha, self.Omega,
                         self.dA, self.dB, dict(self.info), self.observer_corrected,
                         self.plant_corrected)  # fmt: skip

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary."""
        return {
            "dt": self.dt, "delay": self.delay, "assumed": self.assumed,
            "K": self.K.tolist(), "alpha": self.alpha, "Omega": self.Omega.tolist(),
            "dA": self.dA.tolist(), "dB": self.dB.tolist(), "info": self.info,
            "observer_corrected": self.observer_corrected,
        }  # fmt: skip


@dataclass(frozen=True)
class PIDLoopModel:
    """Data of the linear closed loop of the PID baselines at one operating point.

    The law (:mod:`fsigc.control.pid`) in the error ``x = [p - r; v - v_r]`` (in the frame of
    the controller: inertial for ``PIDController``, the reference's FS frame for
    ``PIDFSController``), estimate ``x̂ = x + η``, integral state ``ξ`` (the controller's
    :math:`\\int (r - \\hat p)\\,dt`, in the same frame):

    .. math::

        \\xi_k = \\xi_{k-1} - \\hat x_{p,k}\\, dt, \\qquad
        a_k = -K_p \\hat x_{p,k} - K_d \\hat x_{v,k} + K_i \\xi_k + a_{ff,k},

    the command applied ``d`` periods later (PID predicts nothing). With the memory slots
    holding the linear part ``u_j = a_j - a_{ff,j}``, the plant in the frame at ``k`` is

    .. math::

        x_{k+1} = D (A x_k + B u_{k-d} + B (w_k + q_k)), \\qquad
        q_k = a_{ff}(t_{k-d}) - a_r(t_k) - \\tfrac{dt}{2} j_r(t_k),

    so the feed-forward deficit ``q`` (the whole reference acceleration for the PID without
    feed-forward; the ``d``-period timing error of the PID+FS's) enters exactly like the
    acceleration disturbance; it is a known, bounded signal of the scenario
    (:func:`feedforward_deficit`). The inertial PID's loop is time-invariant (``Ω = I``
    exactly); the PID+FS's is frozen at ``Ω`` like the MPC's. Linear while the integral clamp
    ``i_limit`` and the output clamp ``a_max`` are inactive (checked by
    :class:`verification.monitor.PIDLinearityMonitor`).

    Attributes
    ----------
    dt : float
        Control period [s].
    delay : int
        Plant input delay ``d`` [periods].
    Kp, Kd, Ki : numpy.ndarray
        Gain matrices (3, 3) (diagonal from the controller's per-axis gains).
    Omega : numpy.ndarray
        Frame rotation per period (identity for the inertial PID).
    frame : {"inertial", "fs"}
        Frame of the law.
    feedforward : bool
        Whether the controller adds the reference acceleration.
    info : dict
        Where the data came from.
    """

    dt: float
    delay: int
    Kp: np.ndarray
    Kd: np.ndarray
    Ki: np.ndarray
    Omega: np.ndarray = field(default_factory=lambda: np.eye(3))
    frame: str = "inertial"
    feedforward: bool = False
    info: dict[str, Any] = field(default_factory=dict)

    assumed = 0
    alpha = 0.0
    observer = False
    observer_corrected = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise VerificationInputError("dt", f"must be positive, got {self.dt}")
        d = self.delay
        if isinstance(d, bool) or int(d) != d or d < 0:
            raise VerificationInputError("delay", f"must be a non-negative integer, got {d!r}")
        object.__setattr__(self, "delay", int(d))
        for name in ("Kp", "Kd", "Ki", "Omega"):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.shape != (3, 3) or not np.all(np.isfinite(arr)):
                raise VerificationInputError(name, "must be a finite (3, 3) matrix")
            object.__setattr__(self, name, arr)
        if self.frame not in ("inertial", "fs"):
            raise VerificationInputError("frame", f"must be 'inertial' or 'fs', got {self.frame!r}")

    @property
    def K(self) -> np.ndarray:
        """``[K_p, K_d, K_i]``, shape (3, 9) (what ``with_gain`` takes)."""
        return np.hstack([self.Kp, self.Kd, self.Ki])

    def memory(self, delay: int | None = None) -> int:
        """Command slots ``M`` the lifted state needs for plant delay ``delay``."""
        return max(self.delay if delay is None else int(delay), 1)

    def with_delay(self, delay: int) -> PIDLoopModel:
        """The same controller with another plant delay."""
        return replace(self, delay=int(delay), info=dict(self.info))

    def with_gain(self, K: np.ndarray) -> PIDLoopModel:
        """The same loop with gains ``K = [K_p, K_d, K_i]`` (3, 9)."""
        K = np.asarray(K, dtype=float)
        if K.shape != (3, 9):
            raise VerificationInputError("K", f"must have shape (3, 9), got {K.shape}")
        return replace(self, Kp=K[:, :3], Kd=K[:, 3:6], Ki=K[:, 6:], info=dict(self.info))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary."""
        return {
            "kind": "pid", "dt": self.dt, "delay": self.delay, "Kp": self.Kp.tolist(),
            "Kd": self.Kd.tolist(), "Ki": self.Ki.tolist(), "Omega": self.Omega.tolist(),
            "frame": self.frame, "feedforward": self.feedforward, "info": self.info,
        }  # fmt: skip


def _pid_layout(M: int) -> dict[str, slice]:
    return {"e": slice(0, 6), "mem": slice(6, 6 + 3 * M), "xi": slice(6 + 3 * M, 9 + 3 * M)}


def _pid_step_matrices(model: PIDLoopModel, M: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(F, Ew, Eeta)`` of the PID loop, ``z = [x; u_{k-1..k-M}; ξ_{k-1}]`` (frame at k)."""
    dt, d, Om = model.dt, model.delay, model.Omega
    lay = _pid_layout(M)
    nz = 9 + 3 * M
    A, B = double_integrator(dt)
    D = _blk(Om)

    def step(z: np.ndarray, w: np.ndarray, eta: np.ndarray) -> np.ndarray:
        e = z[lay["e"]]
        e_hat = e + eta
        xi = z[lay["xi"]] - e_hat[:3] * dt
        u = -model.Kp @ e_hat[:3] - model.Kd @ e_hat[3:] + model.Ki @ xi
        applied = u if d == 0 else z[6 + 3 * (d - 1) : 9 + 3 * (d - 1)]
        out = np.zeros(nz)
        out[lay["e"]] = D @ (A @ e + B @ (applied + w))
        out[6:9] = Om @ u
        for j in range(1, M):
            out[6 + 3 * j : 9 + 3 * j] = Om @ z[6 + 3 * (j - 1) : 9 + 3 * (j - 1)]
        out[lay["xi"]] = Om @ xi
        return out

    zero3, zero6, zero_z = np.zeros(3), np.zeros(6), np.zeros(nz)
    eye_z, eye3, eye6 = np.eye(nz), np.eye(3), np.eye(6)
    F = np.column_stack([step(eye_z[:, i], zero3, zero6) for i in range(nz)])
    Ew = np.column_stack([step(zero_z, eye3[:, i], zero6) for i in range(3)])
    Eeta = np.column_stack([step(zero_z, zero3, eye6[:, i]) for i in range(6)])
    return F, Ew, Eeta


def _pid_delay_form(
    model: PIDLoopModel,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """``z = [x; ξ_{k-1}]``, ``z_{k+1} = A_0 z_k + A_d z_{k-h}``: actual delay ``h`` (M = 0)."""
    dt = model.dt
    A, B = double_integrator(dt)
    # u_k = Kz z_k + Keta eta_k with xi_k = xi_{k-1} - xhat_p dt
    Kz = np.hstack([-model.Kp - dt * model.Ki, -model.Kd, model.Ki])
    Keta = Kz[:, :6]
    A0 = np.zeros((9, 9))
    A0[:6, :6] = A
    A0[6:, :3] = -dt * np.eye(3)
    A0[6:, 6:] = np.eye(3)
    Ad = np.zeros((9, 9))
    Ad[:6, :] = B @ Kz
    Ew = np.vstack([B, np.zeros((3, 3))])
    Eeta = np.zeros((9, 6))
    Eeta[6:, :3] = -dt * np.eye(3)
    # the delayed command's own estimation error (B Keta eta_{k-h}) is a delayed input: not here
    del Keta
    return A0, Ad, Ew, Eeta, 0


@dataclass(frozen=True)
class LiftedLoop:
    """``z_{k+1} = F z_k + E_w w_k + E_eta eta_k`` and the layout of ``z``.

    Attributes
    ----------
    F : numpy.ndarray
        Shape (nz, nz).
    Ew : numpy.ndarray
        Acceleration-disturbance input (FS components), shape (nz, 3).
    Eeta : numpy.ndarray
        Estimation-error input ``[η_p; η_v]`` (FS), shape (nz, 6).
    C : numpy.ndarray
        Rows selecting the position error ``e_p``, shape (3, nz).
    memory : int
        Command slots ``M``.
    slices : dict of str to slice
        ``e``, ``mem`` (slot ``j`` = rows ``6 + 3 (j-1) ...``), ``dhat``, ``vprev``.
    """

    F: np.ndarray
    Ew: np.ndarray
    Eeta: np.ndarray
    C: np.ndarray
    memory: int
    slices: dict[str, slice]

    @property
    def n(self) -> int:
        """State dimension."""
        return self.F.shape[0]

    def spectral_radius(self) -> float:
        """Largest eigenvalue modulus of ``F``."""
        return float(np.max(np.abs(np.linalg.eigvals(self.F))))


def _layout(M: int, observer: bool, corrected: bool = False) -> dict[str, slice]:
    out = {"e": slice(0, 6), "mem": slice(6, 6 + 3 * M)}
    if observer:
        out["dhat"] = slice(6 + 3 * M, 9 + 3 * M)
        out["vprev"] = slice(9 + 3 * M, 12 + 3 * M)
        if corrected:
            out["rprev"] = slice(12 + 3 * M, 15 + 3 * M)
    return out


def _step_matrices(
    model: LoopModel, M: int, plant_slot: int | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Columns of the linear step map; the plant input is slot ``plant_slot`` (None: none).

    Returns ``(F, Ew, Eeta, Bslot)`` where ``Bslot`` maps a 3-vector placed as the plant input
    to the next state (used for the delay form).
    """
    dt, n, K, Om = model.dt, model.assumed, model.K, model.Omega
    corrected = model.observer and model.observer_corrected
    lay = _layout(M, model.observer, corrected)
    nz = 6 + 3 * M + (6 if model.observer else 0) + (3 if corrected else 0)
    A, B = double_integrator(dt)
    D = _blk(Om)
    Ap = D @ A + (model.dA if model.plant_corrected else 0.0)
    Bp = D @ B + (model.dB if model.plant_corrected else 0.0)
    Dn = np.linalg.matrix_power(D, n)
    Omn_T = np.linalg.matrix_power(Om.T, n)
    Omn = np.linalg.matrix_power(Om, n)
    Omn1_T = np.linalg.matrix_power(Om.T, n + 1)
    An = [np.linalg.matrix_power(A, i) for i in range(n + 1)]

    def mem(z: np.ndarray, j: int) -> np.ndarray:
        return z[6 + 3 * (j - 1) : 9 + 3 * (j - 1)]

    def step(z: np.ndarray, w: np.ndarray, eta: np.ndarray, u_plant: np.ndarray) -> np.ndarray:
        e = z[lay["e"]]
        e_hat = e + eta
        if model.observer:
            prev = mem(z, n + 1)
            dmeas = (e_hat[3:] - z[lay["vprev"]]) / dt - prev
            if corrected:
                dmeas = dmeas - z[lay["rprev"]]
            dh = z[lay["dhat"]]
            dhat = dh + model.alpha * (dmeas - dh)
        else:
            dhat = np.zeros(3)
        x = An[n] @ e_hat
        for i in range(n):
            x = x + An[n - 1 - i] @ B @ (mem(z, n - i) + dhat)
        u = -K @ (Dn @ x)
        m_new = -dhat + Omn_T @ u
        if plant_slot is None:
            m_plant = u_plant
        elif plant_slot == 0:
            m_plant = m_new + u_plant
        else:
            m_plant = mem(z, plant_slot) + u_plant
        out = np.zeros(nz)
        out[lay["e"]] = Ap @ e + Bp @ m_plant + D @ B @ w
        out[6:9] = Om @ m_new
        for j in range(1, M):
            out[6 + 3 * j : 9 + 3 * j] = Om @ mem(z, j)
        if model.observer:
            out[lay["dhat"]] = Om @ dhat
            out[lay["vprev"]] = Om @ e_hat[3:]
        if corrected:
            applied = mem(z, n) if n >= 1 else m_new
            dv = model.dA[3:] @ (Dn @ e_hat) + model.dB[3:] @ (Omn @ (applied + dhat))
            out[lay["rprev"]] = Om @ (Omn1_T @ dv / dt)
        return out

    zero3, zero6, zero_z = np.zeros(3), np.zeros(6), np.zeros(nz)
    eye_z, eye3, eye6 = np.eye(nz), np.eye(3), np.eye(6)
    F = np.column_stack([step(eye_z[:, i], zero3, zero6, zero3) for i in range(nz)])
    Ew = np.column_stack([step(zero_z, eye3[:, i], zero6, zero3) for i in range(3)])
    Eeta = np.column_stack([step(zero_z, zero3, eye6[:, i], zero3) for i in range(6)])
    Bs = np.column_stack([step(zero_z, zero3, zero6, eye3[:, i]) for i in range(3)])
    return F, Ew, Eeta, Bs


def lifted_loop(model: LoopModel | PIDLoopModel) -> LiftedLoop:
    """The delay-free lifted closed loop for the model's plant delay (see the module notes).

    Parameters
    ----------
    model : LoopModel

    Returns
    -------
    LiftedLoop
    """
    if isinstance(model, PIDLoopModel):
        M = model.memory()
        F, Ew, Eeta = _pid_step_matrices(model, M)
        C = np.zeros((3, F.shape[0]))
        C[:, :3] = np.eye(3)
        return LiftedLoop(F, Ew, Eeta, C, M, _pid_layout(M))
    M = model.memory()
    F, Ew, Eeta, _ = _step_matrices(model, M, model.delay)
    lay = _layout(M, model.observer, model.observer_corrected)
    C = np.zeros((3, F.shape[0]))
    C[:, :3] = np.eye(3)
    return LiftedLoop(F, Ew, Eeta, C, M, lay)


def delay_form(
    model: LoopModel | PIDLoopModel,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """The loop as :math:`z_{k+1} = A_0 z_k + A_d z_{k-h} + E_w w_k + E_\\eta \\eta_k`.

    The plant reads the oldest memory slot ``M`` of the state ``h`` periods back, so the actual
    delay is ``M + h`` while the controller still predicts over ``model.assumed`` commands.

    Parameters
    ----------
    model : LoopModel
        Must have ``Omega = I`` (see the module notes).

    Returns
    -------
    A0, Ad, Ew, Eeta : numpy.ndarray
    M : int
        The delay at ``h = 0``.

    Raises
    ------
    NoLinearFormError
        If ``Omega`` is not the identity.
    """
    if not np.allclose(model.Omega, np.eye(3), atol=1e-12):
        raise NoLinearFormError(
            "Omega", "the delay form needs a non-rotating operating point (Omega = I)"
        )
    if isinstance(model, PIDLoopModel):
        return _pid_delay_form(model)
    M = model.assumed + (1 if model.observer else 0)
    M = max(M, 1)
    A0, Ew, Eeta, Bs = _step_matrices(model, M, None)
    Ad = np.zeros_like(A0)
    Ad[:, 6 + 3 * (M - 1) : 9 + 3 * (M - 1)] = Bs
    return A0, Ad, Ew, Eeta, M


# ----------------------------------------------------------------------------- controllers


def _nn_correction(ctrl: Any) -> Any:
    corr = getattr(ctrl, "model_correction", None)
    if corr is None:
        return None
    from fsigc.nn.controller import NNModelCorrection

    if not isinstance(corr, NNModelCorrection):
        raise NoLinearFormError(
            "model_correction",
            f"{type(corr).__name__} has no linear form (only NNModelCorrection)",
        )
    if corr.per_stage:
        raise NoLinearFormError("per_stage", "per-stage NN corrections are not linearised")
    return corr


def loop_model(
    ctrl: Any,
    sample: Any,
    next_sample: Any,
    delay_steps: int,
    *,
    assumed: int | None = None,
    check_range: bool = True,
    dt: float | None = None,
) -> LoopModel | PIDLoopModel:
    """Linear closed-loop data of an IGC-(NN)MPC or PID controller at one reference sample.

    Parameters
    ----------
    ctrl : IGCMPCController, PIDController or PIDFSController
        The controller as built (``make_igc_mpc`` / ``make_igc_nnmpc`` / the PID factories;
        the PIDs go to :func:`pid_loop_model`, ``assumed`` and ``check_range`` unused).
    sample, next_sample : RefSample
        The reference at the operating point and one period later (give ``Ω``).
    delay_steps : int
        Plant input delay [periods].
    assumed : int, optional
        Commands the controller predicts over (default: ``delay_steps``, as in the
        co-simulation, where the controller sees the whole FIFO).
    check_range : bool
        For the IGC-NNMPC, raise if the operating point is outside the (widened) trained box.
        Without the check, the linear form is that of the loop that runs there: the
        correction scaled by its fade weight at the operating point (``info["nn_weight"]``;
        0 under the ``"nominal"`` policy, 1 under ``"use"``).
    dt : float, optional
        Control period for the PIDs (see :func:`pid_loop_model`); the MPC uses its own.

    Returns
    -------
    LoopModel

    Raises
    ------
    NoLinearFormError
        A controller other than the IGC-(NN)MPC, or settings without a linear form here.
    OperatingPointError
        The NN's features at the operating point are outside its (widened) training box.
    """
    from fsigc.control.fs_model import StageModels, nominal_models
    from fsigc.control.mpc import IGCMPCController
    from fsigc.control.pid import PIDController, PIDFSController

    if isinstance(ctrl, PIDController | PIDFSController):
        return pid_loop_model(ctrl, sample, next_sample, delay_steps, dt=dt)
    if not isinstance(ctrl, IGCMPCController):
        raise NoLinearFormError(
            "controller",
            f"{getattr(ctrl, 'name', type(ctrl).__name__)!r} has no linear form here "
            "(supported: pid, pid-ff, pid-fs, igc-mpc, igc-nnmpc)",
        )
    s = ctrl.settings
    if s.use_disturbance_estimate:
        raise NoLinearFormError(
            "use_disturbance_estimate", "the estimator's disturbance is not modelled"
        )
    if s.disturbance_observer > 0 and not s.disturbance_feedforward:
        raise NoLinearFormError(
            "disturbance_feedforward", "the observer is modelled only with feed-forward"
        )
    dt = float(s.dt)
    R0 = np.asarray(sample.R, dtype=float)
    R1 = np.asarray(next_sample.R, dtype=float)
    Om = R1.T @ R0
    A, B = double_integrator(dt)
    D = _blk(Om)
    if s.discretisation == "transport":
        Am, Bm = D @ A, D @ B
    else:
        w_fs = R0.T @ np.asarray(sample.omega, dtype=float)
        Ams, Bms = nominal_models(w_fs[None], dt)
        Am, Bm = Ams[0], Bms[0]
    dA, dB = np.zeros((6, 6)), np.zeros((6, 3))
    info: dict[str, Any] = {
        "t": float(sample.t), "kappa": float(sample.kappa), "tau": float(sample.tau),
        "speed": float(sample.speed),
        "omega_frame": (R0.T @ np.asarray(sample.omega, dtype=float)).tolist(),
        "model": s.model, "discretisation": s.discretisation,
        "Q": np.asarray(s.Q).tolist(), "R": np.asarray(s.R).tolist(), "horizon": s.horizon,
        "control_horizon": s.control_horizon, "disturbance_observer": s.disturbance_observer,
    }  # fmt: skip
    corr = _nn_correction(ctrl)
    corrected = (
        corr is not None
        and s.disturbance_observer > 0
        and getattr(s, "disturbance_observer_model", "nominal") == "corrected"
    )
    if corr is not None:
        from fsigc.nn.model import step_corrections

        a_ff = np.asarray(sample.a, dtype=float) + (0.5 * dt + s.feedforward_lead) * np.asarray(
            sample.j, dtype=float
        )
        # the loop that runs: with the default fade policy, the correction scaled by its
        # weight at the operating point
        fade = corr.fade if corr.on_out_of_range == "fade" else None
        sc = step_corrections(
            corr.model, sample, np.asarray(sample.v, float), a_ff, a_ff, dt,
            B_nom=Bm, margin=corr.margin, fade=fade,
        )  # fmt: skip
        if not sc.in_range and corr.on_out_of_range == "nominal":
            sc = replace(sc, dA=0.0 * sc.dA, dB=0.0 * sc.dB, d=0.0 * sc.d, weight=0.0)
        if check_range and not sc.in_range:
            raise OperatingPointError(
                "scenario",
                f"operating point t = {float(sample.t):.3g} s is outside the NN's trained "
                f"range in {list(sc.out_of_range)} (margin {corr.margin})",
            )
        dA, dB = sc.dA, sc.dB
        info["nn_features"] = sc.features.tolist()
        info["nn_weight"] = sc.weight
    K = ctrl.first_move_gain(StageModels(Am + dA, Bm + dB))
    alpha = 0.0
    if s.disturbance_observer > 0:
        alpha = 1.0 - math.exp(-s.disturbance_observer * dt)
    n = (int(delay_steps) if assumed is None else int(assumed)) if s.delay_compensation else 0
    return LoopModel(dt, int(delay_steps), n, K, alpha, Om, dA, dB, info, bool(corrected))


def pid_loop_model(
    ctrl: Any, sample: Any, next_sample: Any, delay_steps: int, *, dt: float | None = None
) -> PIDLoopModel:
    """Linear closed-loop data of a PID baseline (``pid``, ``pid-ff``, ``pid-fs``).

    Parameters
    ----------
    ctrl : PIDController or PIDFSController
        Gains, feed-forward and clamps are read from the controller as built.
    sample, next_sample : RefSample
        The reference at the operating point and one period later (``Ω`` of the PID+FS).
    delay_steps : int
        Plant input delay [periods].
    dt : float, optional
        Control period [s] (the PID takes it from each observation); default
        ``next_sample.t - sample.t``.

    Returns
    -------
    PIDLoopModel
    """
    from fsigc.control.pid import PIDController, PIDFSController

    if not isinstance(ctrl, PIDController | PIDFSController):
        raise NoLinearFormError("controller", f"{type(ctrl).__name__} is not a PID baseline")
    core = ctrl.gains  # gains and clamps (copies)
    if dt is None:
        dt = float(next_sample.t) - float(sample.t)
    if not (math.isfinite(dt) and dt > 0):
        raise VerificationInputError(
            "dt", f"the PID's period is not known (got {dt}): pass dt (the control period)"
        )
    dt = float(dt)
    fs = isinstance(ctrl, PIDFSController)
    # equal gains on the three FS axes: R diag(k) R^T = k I, so the PID+FS is exactly the
    # inertial PID with the reference acceleration fed forward (V' T + kappa V^2 N = a_r):
    # modelled in inertial coordinates, time-invariant (no frozen frame)
    equal = all(bool(np.all(g == g[0])) for g in (core.kp, core.kd, core.ki))
    if fs and equal:
        fs = False
    Om = np.eye(3)
    if fs:
        Om = np.asarray(next_sample.R, dtype=float).T @ np.asarray(sample.R, dtype=float)
    R0 = np.asarray(sample.R, dtype=float)
    info: dict[str, Any] = {
        "t": float(sample.t), "kappa": float(sample.kappa), "tau": float(sample.tau),
        "speed": float(sample.speed),
        "omega_frame": ((R0.T @ np.asarray(sample.omega, dtype=float)).tolist() if fs
                        else [0.0, 0.0, 0.0]),
        "controller": type(ctrl).__name__, "kp": core.kp.tolist(), "ki": core.ki.tolist(),
        "kd": core.kd.tolist(), "i_limit": core.i_limit, "a_max": core.a_max,
        "feedforward": bool(ctrl.feedforward),
        "frame_note": ("PID+FS with equal gains per FS axis: exactly the inertial PID with "
                       "feed-forward" if isinstance(ctrl, PIDFSController) and not fs else ""),
    }  # fmt: skip
    return PIDLoopModel(
        dt, int(delay_steps), np.diag(core.kp), np.diag(core.kd), np.diag(core.ki), Om,
        "fs" if fs else "inertial", bool(ctrl.feedforward), info,
    )  # fmt: skip


def feedforward_deficit(model: PIDLoopModel, reference: Any, times: np.ndarray) -> np.ndarray:
    """The PID's feed-forward deficit ``q_k`` (see :class:`PIDLoopModel`) at ``times``.

    ``q_k = a_ff(t_k - d dt) - a_r(t_k) - (dt / 2) j_r(t_k)`` with ``a_ff = a_r`` when the
    controller feeds the reference acceleration forward, else 0. Returned in inertial
    components, shape (n, 3) (its norm is frame-independent).
    """
    t = np.asarray(times, dtype=float)
    now = reference.sample_many(t)
    q = -(np.asarray(now["a"], float) + 0.5 * model.dt * np.asarray(now["j"], float))
    if model.feedforward:
        past = reference.sample_many(np.maximum(t - model.delay * model.dt, 0.0))
        q = q + np.asarray(past["a"], float)
    return q


def deterministic_response(
    model: PIDLoopModel, reference: Any, horizon: float
) -> tuple[np.ndarray, np.ndarray]:
    """Response of the linear PID loop to the scenario's feed-forward deficit ``q`` alone.

    The co-simulation starts on the reference with the FIFO full of ``a_r(0)`` and a zero
    integral, so the initial memory holds ``a_r(0) - a_ff(0)`` and ``q_k`` uses
    ``a_ff(max(t_k - d dt, 0))`` (:func:`feedforward_deficit`). Exact superposition for the
    inertial PID (``Ω = I``: the loop is time-invariant); for a rotating frame it would be the
    frozen-frame approximation, so only ``frame == "inertial"`` is accepted.

    Parameters
    ----------
    model : PIDLoopModel
    reference : Reference
    horizon : float
        Simulated time [s].

    Returns
    -------
    t, e_p : numpy.ndarray
        Times (n,) and the position-error response (n, 3).

    Raises
    ------
    NoLinearFormError
        For the PID+FS (rotating frame).
    """
    if model.frame != "inertial":
        raise NoLinearFormError("frame", "the exact deterministic response needs Omega = I")
    lifted = lifted_loop(model)
    ts = np.arange(0.0, float(horizon), model.dt)
    q = feedforward_deficit(model, reference, ts)
    z = np.zeros(lifted.n)
    a0 = np.asarray(reference.sample(0.0).a, dtype=float)
    init = a0 - (a0 if model.feedforward else 0.0)
    for j in range(1, model.delay + 1):
        z[6 + 3 * (j - 1) : 9 + 3 * (j - 1)] = init
    out = np.empty((ts.size, 3))
    F, Ew = lifted.F, lifted.Ew
    for k in range(ts.size):
        out[k] = z[:3]
        z = F @ z + Ew @ q[k]
    return ts, out
