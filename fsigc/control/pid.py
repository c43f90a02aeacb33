"""The PID baselines of the paper: PID on inertial errors, and PID on Frenet–Serret errors.

Both implement :class:`fsigc.control.base.Controller` and return a desired inertial acceleration
(gravity excluded); the shared attitude layer does the rest.

* :class:`PIDController` — per inertial axis, on the error against the *timed* reference
  ``r(t)``: :math:`a = K_p e + K_i \\int e + K_d \\dot e` with :math:`e = r(t) - \\hat p`,
  :math:`\\dot e = \\dot r(t) - \\hat v`. Defaults are the paper's PID (Table 1):
  ``Kp = 10, Ki = 0.5, Kd = 5`` and no acceleration feed-forward (the paper's PID has none;
  with ``feedforward=True`` the reference acceleration is added).
* :class:`PIDFSController` — the same law on the timed reference's errors expressed in its FS
  frame (along-track, normal, binormal), plus the FS reference generation (speed along ``T``
  and centripetal :math:`\\kappa v^2` feed-forward), mapped back to an inertial command.

Anti-windup (both): the integral contribution is clamped per axis to ``i_limit`` [m/s²], and
when an output limit ``a_max`` is given the integrator of a saturated axis stops while the error
would push it further into saturation (conditional integration).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from fsigc.control.base import Observation

__all__ = ["PIDController", "PIDFSController", "PIDGains"]


@dataclass(frozen=True)
class PIDGains:
    """A PID baseline's tuning, as used by its law (read only: copies).

    Attributes
    ----------
    kp, ki, kd : numpy.ndarray
        Gains per axis (inertial for :class:`PIDController`, FS for :class:`PIDFSController`)
        [1/s², 1/s³, 1/s].
    i_limit : float or None
        Clamp on the integral contribution per axis [m/s²].
    a_max : float or None
        Per-axis output clamp [m/s²].
    """

    kp: np.ndarray
    ki: np.ndarray
    kd: np.ndarray
    i_limit: float | None
    a_max: float | None


def _gains(value: float | Sequence[float], name: str, allow_zero: bool = True) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    if not np.all(np.isfinite(arr)) or np.any(arr < 0) or (not allow_zero and np.any(arr == 0)):
        raise ValueError(f"{name} must be non-negative finite gains (scalar or 3), got {value}")
    return arr


def _positive_or_none(value: float | None, name: str) -> float | None:
    if value is None:
        return None
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be positive (or None), got {value}")
    return float(value)


def _path_speed(sample: Any) -> float:
    """Signed path speed ``ds/dt`` of a reference sample (``speed`` when not given)."""
    ds = getattr(sample, "ds", None)
    return float(sample.speed if ds is None else ds)


class _PIDCore:
    """Integrator with clamping and conditional integration, shared by both controllers."""

    def __init__(
        self,
        kp: float | Sequence[float],
        ki: float | Sequence[float],
        kd: float | Sequence[float],
        i_limit: float | None,
        a_max: float | None,
    ) -> None:
        self.kp = _gains(kp, "kp")
        self.ki = _gains(ki, "ki")
        self.kd = _gains(kd, "kd")
        self.i_limit = _positive_or_none(i_limit, "i_limit")
        self.a_max = _positive_or_none(a_max, "a_max")
        self.integral = np.zeros(3)

    def reset(self) -> None:
        self.integral = np.zeros(3)

    def gains(self) -> PIDGains:
        return PIDGains(self.kp.copy(), self.ki.copy(), self.kd.copy(), self.i_limit, self.a_max)

    def law(self, e: np.ndarray, de: np.ndarray, ff: np.ndarray, dt: float) -> np.ndarray:
        """PID output (in the frame of ``e``) after integrating ``e`` over ``dt``."""
        return np.array(
            self.law3(
                np.asarray(e, dtype=float).tolist(),
                np.asarray(de, dtype=float).tolist(),
                np.asarray(ff, dtype=float).tolist(),
                dt,
            )
        )

    def law3(
        self, e: list[float], de: list[float], ff: list[float] | None, dt: float
    ) -> list[float]:
        """:meth:`law` on three-element lists of floats (``ff=None``: no feed-forward).

        Per axis, in the order of the array expression it replaces, so the result is the same
        to the bit: ``a = kp e + kd de + clip(ki (I + e dt)) + ff``, then the output clamp with
        conditional integration and the clamp of the stored integral.
        """
        kp, ki, kd = self.kp.tolist(), self.ki.tolist(), self.kd.tolist()
        integ = self.integral.tolist()
        il, am = self.i_limit, self.a_max
        out = [0.0, 0.0, 0.0]
        new = [0.0, 0.0, 0.0]
        for i in range(3):
            ei = e[i]
            trial = integ[i] + ei * dt
            it = ki[i] * trial
            if il is not None:
                it = _clip(it, il)
            a = kp[i] * ei + kd[i] * de[i] + it
            if ff is not None:
                a = a + ff[i]
            if am is not None:
                # the integrator of a saturated axis stops while e pushes it further out
                if abs(a) > am and _sign(ei) == _sign(a):
                    trial = integ[i]
                a = _clip(a, am)
            if il is not None:
                lim = il / ki[i] if ki[i] > 0 else math.inf
                trial = _clip(trial, lim)
            out[i] = a
            new[i] = trial
        self.integral = np.array(new)
        return out


def _clip(x: float, lim: float) -> float:
    """``np.clip(x, -lim, lim)`` for a float (NaN stays NaN)."""
    return lim if x > lim else (-lim if x < -lim else x)


def _sign(x: float) -> float:
    """``np.sign`` for a float."""
    return 1.0 if x > 0 else (-1.0 if x < 0 else x)


def _vec3(value: Any, name: str) -> list[float]:
    """``value`` as three floats, or ``ValueError`` naming ``name``."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got {arr.shape}")
    return arr.tolist()


class PIDController:
    """PID on the inertial position error against the timed reference ``r(t)``.

    Parameters
    ----------
    kp, ki, kd : float or sequence of 3 floats
        Gains per inertial axis [1/s², 1/s³, 1/s]; defaults are the paper's PID
        (``Kp = 10, Ki = 0.5, Kd = 5``).
    feedforward : bool
        Add the reference acceleration :math:`\\ddot r(t)` (off by default, as in the paper).
    i_limit : float or None
        Clamp on the integral contribution per axis [m/s²].
    a_max : float or None
        Per-axis output clamp [m/s²] (None: no clamp; the attitude layer still limits tilt and
        thrust).
    name : str
        Controller name in logs and tables.
    """

    def __init__(
        self,
        kp: float | Sequence[float] = 10.0,
        ki: float | Sequence[float] = 0.5,
        kd: float | Sequence[float] = 5.0,
        feedforward: bool = False,
        i_limit: float | None = 2.0,
        a_max: float | None = None,
        name: str = "pid",
    ) -> None:
        self._core = _PIDCore(kp, ki, kd, i_limit, a_max)
        self.feedforward = bool(feedforward)
        self.name = name

    @property
    def gains(self) -> PIDGains:
        """The gains and clamps (copies)."""
        return self._core.gains()

    @property
    def integral(self) -> np.ndarray:
        """The integrator state :math:`\\int e\\,dt` per inertial axis [m s]."""
        return self._core.integral.copy()

    def reset(self) -> None:
        """Zero the integrator."""
        self._core.reset()

    def make_step(self, obs: Observation, reference: Any) -> np.ndarray:
        """Desired inertial acceleration [m/s²] for one control period."""
        s = reference.sample(obs.t)
        rp, rv = _vec3(s.p, "reference p"), _vec3(s.v, "reference v")
        p, v = _vec3(obs.p, "obs.p"), _vec3(obs.v, "obs.v")
        e = [rp[0] - p[0], rp[1] - p[1], rp[2] - p[2]]
        de = [rv[0] - v[0], rv[1] - v[1], rv[2] - v[2]]
        # without feed-forward the array law added zeros: x + 0.0 == x except for -0.0
        ff = _vec3(s.a, "reference a") if self.feedforward else [0.0, 0.0, 0.0]
        return np.array(self._core.law3(e, de, ff, obs.dt))


class PIDFSController:
    """PID on Frenet–Serret errors with FS reference generation.

    The errors are those of the timed reference :math:`r(t)` expressed in its frame
    :math:`R(t) = [T, N, B]` (the frame IGC-MPC regulates in), with the signed path speed
    :math:`V_r(t) = ds/dt` and tangential acceleration :math:`\\dot V_r(t)`:

    .. math::

       e_{FS} = R^\\top (r(t) - \\hat p),\\quad
       \\dot e_{FS} = R^\\top (V_r T - \\hat v),\\quad
       a_{des} = R\\,(K_p e_{FS} + K_d \\dot e_{FS} + I) + \\dot V_r T + \\kappa V_r^2 N

    so :math:`e_T` is the along-track lag, :math:`e_N, e_B` the cross-track errors, and ``I``
    the clamped integral term. The frame comes from the timed reference rather than from the
    projection of :math:`\\hat p` onto the path, because at a self-crossing (the figure-eight
    starts on one) the nearest point is ambiguous and a projection onto the other branch
    would read as an along-track error of a whole lap. The integrator accumulates
    :math:`R e_{FS}` in inertial coordinates (so a change of the frame does not rotate the
    stored integral) and is applied as :math:`R\\,\\mathrm{diag}(K_i) R^\\top \\int R e_{FS}`.

    Parameters
    ----------
    kp, ki, kd : float or sequence of 3 floats
        Gains per FS axis ``(T, N, B)``; defaults as the paper's PID.
    feedforward : bool
        The FS reference generation (tangential and centripetal feed-forward); on by default.
    i_limit, a_max : float or None
        As in :class:`PIDController` (``a_max`` applies per FS axis).
    name : str
        Controller name.
    """

    def __init__(
        self,
        kp: float | Sequence[float] = 10.0,
        ki: float | Sequence[float] = 0.5,
        kd: float | Sequence[float] = 5.0,
        feedforward: bool = True,
        i_limit: float | None = 2.0,
        a_max: float | None = None,
        name: str = "pid-fs",
    ) -> None:
        self._core = _PIDCore(kp, ki, kd, i_limit, a_max)
        self.feedforward = bool(feedforward)
        self.name = name
        self._int_inertial = np.zeros(3)

    @property
    def gains(self) -> PIDGains:
        """The gains and clamps per FS axis (copies)."""
        return self._core.gains()

    @property
    def integral(self) -> np.ndarray:
        """The integrator state per FS axis of the last step's frame [m s]."""
        return self._core.integral.copy()

    def reset(self) -> None:
        """Zero the integrator."""
        self._core.reset()
        self._int_inertial = np.zeros(3)

    def fs_errors(self, obs: Observation, reference: Any) -> tuple[np.ndarray, np.ndarray, Any]:
        """FS position and velocity errors ``(e_FS, de_FS, sample)`` at ``obs``.

        ``sample`` is the timed reference's :class:`~fsigc.paths.RefSample` at ``obs.t``.
        """
        st = reference.sample(obs.t)
        R = np.asarray(st.R, dtype=float)
        e = R.T @ (np.asarray(st.p, dtype=float) - obs.p)
        de = R.T @ (_path_speed(st) * R[:, 0] - obs.v)
        return e, de, st

    def make_step(self, obs: Observation, reference: Any) -> np.ndarray:
        """Desired inertial acceleration [m/s²] for one control period."""
        e, de, st = self.fs_errors(obs, reference)
        R = np.asarray(st.R, dtype=float)
        # the integrator lives in inertial coordinates; express it in today's FS frame
        self._core.integral = R.T @ self._int_inertial
        a_fs = np.array(self._core.law3(e.tolist(), de.tolist(), [0.0, 0.0, 0.0], obs.dt))
        self._int_inertial = R @ self._core.integral
        a = R @ a_fs
        if self.feedforward:
            V = _path_speed(st)
            Vdot = float(np.asarray(st.a, dtype=float) @ np.asarray(st.T, dtype=float))
            a = a + Vdot * R[:, 0] + float(st.kappa) * V * V * R[:, 1]
        return a
