"""State estimators the master can put between the sensor and the controller.

An estimator sees, once per control period, the GNSS measurement ``z = (p, v)`` (shape (6,),
NaN where the sensor gave no sample) and the acceleration command applied to the plant over the
period that just ended, and returns the position/velocity estimate the controller is given.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = ["Estimate", "Estimator", "KalmanEstimator", "PassThroughEstimator"]


@dataclass(frozen=True)
class Estimate:
    """Position and velocity estimate (inertial ENU) and optional extras for the controller."""

    p: np.ndarray
    v: np.ndarray
    extra: dict[str, Any] = field(default_factory=dict)


@runtime_checkable
class Estimator(Protocol):
    """The estimator block of the master."""

    name: str

    def reset(self, t0: float, p0: np.ndarray, v0: np.ndarray) -> None:
        """Start a run from the known initial position and velocity."""

    def step(self, t: float, z: np.ndarray, u: np.ndarray) -> Estimate:
        """Predict from the last call's time to ``t`` with ``u`` [m/s²], then update with ``z``.

        The first call after :meth:`reset` comes at the reset time: no prediction then.
        ``z`` may hold NaN (no sample): then only the prediction is used.
        """


class PassThroughEstimator:
    """Hand the measurement on as the estimate; predict with the applied command without one.

    Each component of ``z`` that is finite replaces the estimate; a missing one (NaN: no
    sample, dropout) is predicted by constant-acceleration kinematics,
    :math:`p \\leftarrow p + v\\,dt + \\tfrac12 u\\,dt^2`, :math:`v \\leftarrow v + u\\,dt`.

    The prediction spans the time since the previous call (none on the first call after
    :meth:`reset`).
    """

    name = "passthrough"

    def __init__(self) -> None:
        self._t = 0.0
        self._p = np.zeros(3)
        self._v = np.zeros(3)

    def reset(self, t0: float, p0: np.ndarray, v0: np.ndarray) -> None:
        self._t = float(t0)
        self._p = np.array(p0, dtype=float)
        self._v = np.array(v0, dtype=float)

    def step(self, t: float, z: np.ndarray, u: np.ndarray) -> Estimate:
        """Predict over the time since the last call with ``u``, then take ``z``'s samples.

        Raises
        ------
        ValueError
            If ``z`` is not of shape (6,), ``u`` not of shape (3,), or ``t`` is before the
            previous call.
        """
        z = np.asarray(z, dtype=float)
        if z.shape != (6,):
            raise ValueError(f"z must have shape (6,) (p, v; NaN for no sample), got {z.shape}")
        u = np.asarray(u, dtype=float)
        if u.shape != (3,):
            raise ValueError(f"u must have shape (3,), got {u.shape}")
        dt = float(t) - self._t
        if dt < 0:
            raise ValueError(f"t={t} is before the previous estimator step at {self._t}")
        self._t = float(t)
        p = self._p + self._v * dt + 0.5 * dt * dt * u
        v = self._v + u * dt
        zp, zv = z[:3], z[3:6]
        p = np.where(np.isfinite(zp), zp, p)
        v = np.where(np.isfinite(zv), zv, v)
        self._p, self._v = p, v
        return Estimate(p.copy(), v.copy())


class KalmanEstimator:
    """The square-root Sage–Husa adaptive robust filter (:mod:`fsigc.estimation`) as a block.

    Parameters
    ----------
    dt : float
        Control (filter) period [s].
    **filter_options
        Keyword arguments of :func:`fsigc.estimation.make_uav_filter` (``pos_std``,
        ``vel_std``, ``accel_noise_std``, ``estimate_disturbance``, ...).

    Notes
    -----
    Initial state: the filter starts from the state given to :meth:`reset` — in the master the
    *true* initial position and velocity of the plant (the vehicle starts where it believes it
    is, not from a first noisy measurement) — with initial standard deviations ``p0_std``,
    ``v0_std`` equal to the sensor's ``pos_std``, ``vel_std`` unless given. This is a mild
    idealisation of a vehicle that has been tracking before ``t = 0``: the initial estimate
    error is zero, and its assumed uncertainty one measurement's worth.

    The filter always predicts before it updates; so that its first update lands at the reset
    time ``t0`` it is started one period earlier, at ``p0 - v0 dt`` with velocity ``v0`` (the
    first prediction then uses the first applied command). The disturbance estimate, when the
    filter has one, is handed on as ``extra["d"]``. The step runs
    :meth:`fsigc.estimation.UavKalmanFilter.step_state`: the filter's diagnostics (covariance
    and ``R`` diagonals, NIS, flags) are not computed, as the master does not use them.
    """

    name = "sh-rakf"

    def __init__(self, dt: float, **filter_options: Any) -> None:
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be positive, got {dt}")
        self.dt = float(dt)
        self.options = dict(filter_options)
        self._kf: Any = None
        self._t = 0.0

    def reset(self, t0: float, p0: np.ndarray, v0: np.ndarray) -> None:
        from fsigc.estimation import make_uav_filter

        opts = dict(self.options)
        opts.setdefault("p0_std", opts.get("pos_std", 0.1))
        opts.setdefault("v0_std", opts.get("vel_std", 0.1))
        p0 = np.asarray(p0, dtype=float)
        v0 = np.asarray(v0, dtype=float)
        self._kf = make_uav_filter(self.dt, p0=p0 - v0 * self.dt, v0=v0, **opts)
        self._step_state = self._kf.step_state
        self._has_d = self._kf.estimates_disturbance
        self._t = float(t0) - self.dt

    def step(self, t: float, z: np.ndarray, u: np.ndarray) -> Estimate:
        if self._kf is None:
            raise RuntimeError("KalmanEstimator.step called before reset")
        if abs((float(t) - self._t) - self.dt) > 1e-9 * max(1.0, abs(t)):
            raise ValueError(f"t={t}: the filter runs at dt={self.dt} s, last step at t={self._t}")
        self._t = float(t)
        x = self._step_state(z, u)  # the diagnostics of UavKalmanFilter.step are not used
        extra = {"d": x[6:9]} if self._has_d else {}
        return Estimate(x[0:3], x[3:6], extra)
