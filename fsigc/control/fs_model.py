"""Translational error dynamics in the reference's moving frame (paper eq. 2, extended).

State, input and frame
----------------------
Let the timed reference give, at time ``t``, the point :math:`r(t)`, its velocity
:math:`v_r(t)`, acceleration :math:`a_r(t)`, the frame :math:`R(t) = [T\\;N\\;B]` (columns, in
inertial coordinates) and the frame's angular velocity :math:`\\omega(t)` (inertial
coordinates, :math:`\\dot R = [\\omega]_\\times R`). The error state is the position and velocity
deviation from the *timed* reference, expressed in the frame at ``t``:

.. math::

    e = \\begin{bmatrix} e_p \\\\ e_v \\end{bmatrix}
      = \\begin{bmatrix} R^\\top (p - r) \\\\ R^\\top (v - v_r) \\end{bmatrix} \\in \\mathbb{R}^6,

components along (T, N, B): along-track, normal and binormal errors. The input ``u`` is an
acceleration correction in FS components; the command sent to the attitude layer is

.. math::

    a_{des} = a_{ff} + R\\,u, \\qquad a_{ff} = a_r + \\tfrac{dt}{2} j_r ,

where the feed-forward :math:`a_{ff}` carries the path geometry (tangential acceleration
along T, centripetal :math:`\\kappa v^2` along N; gravity is left to the attitude layer because
``a_des`` excludes it) and :math:`\\tfrac{dt}{2} j_r` centres the held command on its control
period. With :math:`\\Omega = [R^\\top\\omega]_\\times`, the frame rate in frame coordinates,
differentiating :math:`R^\\top x` gives the transport (Coriolis) terms :math:`-\\Omega e`:

.. math::

    \\dot e_p = -\\Omega e_p + e_v, \\qquad
    \\dot e_v = -\\Omega e_v + u + R^\\top (a - a_{des}) ,

where :math:`a - a_{des}` is whatever the plant adds to the command (disturbance, model error;
zero for the nominal model). For the Frenet frame :math:`R^\\top\\omega = V (\\tau, 0, \\kappa)`
(the Darboux vector), and the velocity block :math:`-\\Omega` is exactly the matrix of eq. (2)
of the paper, :math:`[[0, \\kappa V, 0], [-\\kappa V, 0, \\tau V], [0, -\\tau V, 0]]`. The model is
linear and time-varying through :math:`(\\kappa, \\tau, V)` (or, for any other moving frame,
through :math:`\\omega`).

Discretisation and corrections
------------------------------
:func:`nominal_model` freezes the frame rate at the current operating point and discretises
with a zero-order hold through python-control (``control.ss`` + ``control.c2d``).
:func:`discretise` gives the same matrices without building a python-control object, for the
controller's hot path: it evaluates the matrix exponential of the augmented matrix
``[[A, B], [0, 0]] dt`` with :func:`scipy.linalg.expm`, which is the method python-control's
``c2d(method="zoh")`` uses (through :func:`scipy.signal.cont2discrete`); the tests check that both
agree. The learned model of eq. (4)-(5) is :math:`A_k = A_{nom} + \\Delta A_k`,
:math:`B_k = B_{nom} + \\Delta B_k` plus the affine term :math:`d_k`; :class:`StageModels` holds
either one ``(A, B, d)`` for the whole horizon or one per stage.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import control
import numpy as np
import scipy.linalg

__all__ = [
    "N_INPUTS",
    "N_STATES",
    "StageModels",
    "continuous_error_model",
    "discretise",
    "double_integrator",
    "error_state",
    "feedforward",
    "frame_rate",
    "hat",
    "nominal_model",
    "nominal_models",
    "transport_models",
]

N_STATES = 6
N_INPUTS = 3


def hat(w: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrix :math:`[w]_\\times` with :math:`[w]_\\times x = w \\times x`.

    Parameters
    ----------
    w : numpy.ndarray
        Vector, shape (3,).

    Returns
    -------
    numpy.ndarray
        Shape (3, 3).
    """
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def _check_matrix(value: Any, shape: tuple[int, ...], name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


def _check_dt(dt: float) -> float:
    dt = float(dt)
    if not (np.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt must be a positive finite number, got {dt}")
    return dt


def frame_rate(sample: Any) -> np.ndarray:
    """Angular velocity of the reference frame in frame coordinates, :math:`R^\\top \\omega`.

    Parameters
    ----------
    sample : RefSample
        Reference sample with fields ``R`` (3x3, columns T, N, B) and ``omega`` (3,), inertial.

    Returns
    -------
    numpy.ndarray
        Shape (3,): components along (T, N, B) [rad/s]. For the Frenet frame this is
        ``speed * (tau, 0, kappa)``.
    """
    R = _check_matrix(sample.R, (3, 3), "sample.R")
    omega = _check_matrix(sample.omega, (3,), "sample.omega")
    return R.T @ omega


def continuous_error_model(omega_frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Continuous-time error dynamics :math:`\\dot e = A e + B u` for a frozen frame rate.

    Parameters
    ----------
    omega_frame : numpy.ndarray
        Frame angular velocity in frame coordinates, :math:`R^\\top\\omega`, shape (3,).

    Returns
    -------
    A : numpy.ndarray
        ``[[-W, I], [0, -W]]`` with ``W = hat(omega_frame)``, shape (6, 6).
    B : numpy.ndarray
        ``[[0], [I]]``, shape (6, 3).
    """
    w = _check_matrix(omega_frame, (3,), "omega_frame")
    W = hat(w)
    A = np.zeros((N_STATES, N_STATES))
    A[:3, :3] = -W
    A[:3, 3:] = np.eye(3)
    A[3:, 3:] = -W
    B = np.zeros((N_STATES, N_INPUTS))
    B[3:, :] = np.eye(3)
    return A, B


def nominal_model(sample: Any, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Discrete nominal error model at a reference sample (python-control, zero-order hold).

    Parameters
    ----------
    sample : RefSample
        Operating point (fields ``R`` and ``omega`` are used).
    dt : float
        Sampling period [s], positive.

    Returns
    -------
    A : numpy.ndarray
        Shape (6, 6).
    B : numpy.ndarray
        Shape (6, 3).

    Notes
    -----
    ``x_{k+1} = A x_k + B u_k`` is the exact zero-order-hold discretisation of
    :func:`continuous_error_model` with the frame rate frozen at ``sample``.
    """
    return _c2d_error_model(frame_rate(sample), dt)


def _c2d_error_model(omega_frame: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """python-control zero-order hold of :func:`continuous_error_model` at ``omega_frame``."""
    dt = _check_dt(dt)
    Ac, Bc = continuous_error_model(omega_frame)
    sysd = control.c2d(
        control.ss(Ac, Bc, np.eye(N_STATES), np.zeros((N_STATES, N_INPUTS))), dt, method="zoh"
    )
    return np.asarray(sysd.A), np.asarray(sysd.B)


def discretise(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation through the augmented matrix exponential.

    The same computation as ``control.c2d(..., method="zoh")`` without the python-control
    object (about ten times cheaper), for per-step use.

    Parameters
    ----------
    A : numpy.ndarray
        Continuous state matrix, shape (n, n).
    B : numpy.ndarray
        Continuous input matrix, shape (n, m).
    dt : float
        Sampling period [s], positive.

    Returns
    -------
    Ad, Bd : numpy.ndarray
        Shapes (n, n) and (n, m).
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"A must be square, got shape {A.shape}")
    if B.ndim != 2 or B.shape[0] != A.shape[0]:
        raise ValueError(f"B must have {A.shape[0]} rows, got shape {B.shape}")
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A * dt
    M[:n, n:] = B * dt
    E = scipy.linalg.expm(M)
    return E[:n, :n], E[:n, n:]


def nominal_models(omega_frames: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Discrete nominal error models for many frame rates at once (zero-order hold).

    Same matrices as :func:`nominal_model`, computed with one batched
    :func:`scipy.linalg.expm` call over the augmented matrices.

    Parameters
    ----------
    omega_frames : numpy.ndarray
        Frame rates in frame coordinates, shape (n, 3).
    dt : float
        Sampling period [s], positive.

    Returns
    -------
    A : numpy.ndarray
        Shape (n, 6, 6).
    B : numpy.ndarray
        Shape (n, 6, 3).
    """
    dt = _check_dt(dt)
    w = np.asarray(omega_frames, dtype=float)
    if w.ndim != 2 or w.shape[1] != 3:
        raise ValueError(f"omega_frames must have shape (n, 3), got {w.shape}")
    if not np.all(np.isfinite(w)):
        raise ValueError("omega_frames must be finite")
    n = w.shape[0]
    W = np.zeros((n, 3, 3))
    W[:, 0, 1], W[:, 0, 2], W[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    W[:, 1, 0], W[:, 2, 0], W[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
    M = np.zeros((n, N_STATES + N_INPUTS, N_STATES + N_INPUTS))
    M[:, :3, :3] = -W * dt
    M[:, 3:6, 3:6] = -W * dt
    M[:, :3, 3:6] = np.eye(3) * dt
    M[:, 3:6, 6:] = np.eye(3) * dt
    E = scipy.linalg.expm(M)
    return E[:, :N_STATES, :N_STATES], E[:, :N_STATES, N_STATES:]


def transport_models(R_stages: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    r"""Exact discrete error models for a command held constant in the inertial frame.

    The master holds ``a_des = a_ff + R_i u_i`` constant over each period. In inertial
    coordinates the error then evolves by the zero-order-hold double integrator
    ``(A_d, B_d)`` of :func:`double_integrator` (up to the reference's jerk residual
    :math:`dt^3 j_r / 12`); re-expressing it in the frame of the next stage gives

    .. math::

        e_{i+1} = D_i (A_d e_i + B_d u_i), \qquad
        D_i = \mathrm{diag}(\Omega_i, \Omega_i), \quad \Omega_i = R_{i+1}^\top R_i ,

    with no approximation of the frame motion (valid for any frame, even one that jumps).
    :math:`\Omega_i = \exp(-[R^\top\omega]_\times dt) + O(dt^2)`, so this is the
    discrete counterpart of :func:`continuous_error_model`; it differs from
    :func:`nominal_model` (which holds ``u`` constant in the *rotating* frame) by
    :math:`O(|\omega| dt^2)` in ``B``.

    Parameters
    ----------
    R_stages : numpy.ndarray
        Frames at the stage times ``t_0 .. t_n``, shape (n + 1, 3, 3).
    dt : float
        Period [s], positive.

    Returns
    -------
    A : numpy.ndarray
        Shape (n, 6, 6).
    B : numpy.ndarray
        Shape (n, 6, 3).
    """
    R = np.asarray(R_stages, dtype=float)
    if R.ndim != 3 or R.shape[1:] != (3, 3) or R.shape[0] < 2:
        raise ValueError(f"R_stages must have shape (n + 1, 3, 3) with n >= 1, got {R.shape}")
    Ad, Bd = _double_integrator_cached(_check_dt(dt))
    Om = np.matmul(R[1:].transpose(0, 2, 1), R[:-1])
    D = np.zeros((R.shape[0] - 1, N_STATES, N_STATES))
    D[:, :3, :3] = Om
    D[:, 3:, 3:] = Om
    return D @ Ad, D @ Bd


_DI_CACHE: dict[float, tuple[np.ndarray, np.ndarray]] = {}


def _double_integrator_cached(dt: float) -> tuple[np.ndarray, np.ndarray]:
    if dt not in _DI_CACHE:
        Ad, Bd = double_integrator(dt)
        Ad.setflags(write=False)
        Bd.setflags(write=False)
        _DI_CACHE[dt] = (Ad, Bd)
    return _DI_CACHE[dt]


def double_integrator(dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Inertial double integrator ``[p; v]`` with acceleration input, discretised (zoh).

    Parameters
    ----------
    dt : float
        Sampling period [s], positive.

    Returns
    -------
    A : numpy.ndarray
        Shape (6, 6).
    B : numpy.ndarray
        Shape (6, 3).
    """
    return _c2d_error_model(np.zeros(3), dt)


def error_state(p: np.ndarray, v: np.ndarray, sample: Any) -> np.ndarray:
    """FS error state ``[R^T (p - r); R^T (v - v_r)]`` against a timed reference sample.

    Parameters
    ----------
    p, v : numpy.ndarray
        Inertial position [m] and velocity [m/s], shape (3,).
    sample : RefSample
        Reference at the same time (fields ``p``, ``v``, ``R``).

    Returns
    -------
    numpy.ndarray
        Shape (6,).
    """
    R = np.asarray(sample.R, dtype=float)
    return np.concatenate((R.T @ (p - sample.p), R.T @ (v - sample.v)))


def feedforward(sample: Any, dt: float) -> np.ndarray:
    """Reference feed-forward acceleration held over one period, ``a_r + dt/2 j_r`` [m/s²].

    Parameters
    ----------
    sample : RefSample
        Reference at the start of the period (fields ``a`` and ``j``, inertial).
    dt : float
        Control period [s].

    Returns
    -------
    numpy.ndarray
        Inertial acceleration, gravity excluded, shape (3,). Its FS components are the
        tangential acceleration (along T) and the centripetal :math:`\\kappa V^2` (along N),
        plus the half-period jerk correction.
    """
    return np.asarray(sample.a, dtype=float) + 0.5 * dt * np.asarray(sample.j, dtype=float)


@dataclass(frozen=True)
class StageModels:
    """Prediction models of eq. (4) over a horizon: ``x_{i+1} = A_i x_i + B_i u_i + d_i``.

    Attributes
    ----------
    A : numpy.ndarray
        Shape (6, 6) (one model for every stage) or (n_stages, 6, 6).
    B : numpy.ndarray
        Shape (6, 3) or (n_stages, 6, 3).
    d : numpy.ndarray or None
        Affine term, shape (6,) or (n_stages, 6); ``None`` means zero.
    """

    A: np.ndarray
    B: np.ndarray
    d: np.ndarray | None = None

    def __post_init__(self) -> None:
        A = np.asarray(self.A, dtype=float)
        B = np.asarray(self.B, dtype=float)
        if A.shape[-2:] != (N_STATES, N_STATES) or A.ndim not in (2, 3):
            raise ValueError(f"A must have shape (6, 6) or (n, 6, 6), got {A.shape}")
        if B.shape[-2:] != (N_STATES, N_INPUTS) or B.ndim not in (2, 3):
            raise ValueError(f"B must have shape (6, 3) or (n, 6, 3), got {B.shape}")
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
            raise ValueError("A and B must be finite")
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)
        if self.d is not None:
            d = np.asarray(self.d, dtype=float)
            if d.shape[-1:] != (N_STATES,) or d.ndim not in (1, 2):
                raise ValueError(f"d must have shape (6,) or (n, 6), got {d.shape}")
            if not np.all(np.isfinite(d)):
                raise ValueError("d must be finite")
            object.__setattr__(self, "d", d)

    @classmethod
    def unchecked(cls, A: np.ndarray, B: np.ndarray, d: np.ndarray | None = None) -> StageModels:
        """Wrap float arrays of the right shapes without validation (controller hot path).

        Returns
        -------
        StageModels
        """
        obj = object.__new__(cls)
        object.__setattr__(obj, "A", A)
        object.__setattr__(obj, "B", B)
        object.__setattr__(obj, "d", d)
        return obj

    @property
    def time_varying(self) -> bool:
        """Whether any of A, B, d is given per stage."""
        return self.A.ndim == 3 or self.B.ndim == 3 or (self.d is not None and self.d.ndim == 2)

    def stacked(self, n_stages: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per-stage arrays ``(A (n,6,6), B (n,6,3), d (n,6))``, broadcasting shared ones.

        Parameters
        ----------
        n_stages : int
            Horizon length; per-stage arrays must have exactly this many stages.

        Returns
        -------
        tuple of numpy.ndarray
        """
        out = []
        for name, arr, shape in (
            ("A", self.A, (N_STATES, N_STATES)),
            ("B", self.B, (N_STATES, N_INPUTS)),
            ("d", np.zeros(N_STATES) if self.d is None else self.d, (N_STATES,)),
        ):
            if arr.ndim == len(shape) + 1 and arr.shape[0] != n_stages:
                raise ValueError(f"{name} has {arr.shape[0]} stages, the horizon has {n_stages}")
            out.append(np.broadcast_to(arr, (n_stages, *shape)))
        return out[0], out[1], out[2]

    def corrected(
        self,
        dA: np.ndarray | None = None,
        dB: np.ndarray | None = None,
        d: np.ndarray | None = None,
    ) -> StageModels:
        """Return ``(A + dA, B + dB, d_self + d)`` (eq. 4-5: nominal plus learned correction).

        Each correction may be shared or per stage; ``None`` leaves that part unchanged.

        Returns
        -------
        StageModels
        """
        A = self.A if dA is None else self.A + np.asarray(dA, dtype=float)
        B = self.B if dB is None else self.B + np.asarray(dB, dtype=float)
        if d is None:
            dd = self.d
        elif self.d is None:
            dd = np.asarray(d, dtype=float)
        else:
            dd = self.d + np.asarray(d, dtype=float)
        # the controller's hot path: float arrays of the right shapes whose sum is finite
        # (every entry finite) skip the validation
        if (
            A.ndim in (2, 3)
            and A.shape[-2:] == (N_STATES, N_STATES)
            and B.ndim in (2, 3)
            and B.shape[-2:] == (N_STATES, N_INPUTS)
            and A.dtype == np.float64
            and B.dtype == np.float64
            and (dd is None or (dd.ndim in (1, 2) and dd.shape[-1] == N_STATES))
            and math.isfinite(A.sum() + B.sum() + (0.0 if dd is None else dd.sum()))
        ):
            return StageModels.unchecked(A, B, dd)
        return StageModels(A, B, dd)
