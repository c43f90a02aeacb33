"""The UAV's state estimator: translational model + GNSS + square-root adaptive robust filter.

One line builds it from what the co-simulation knows (control period, sensor stds, how much
unmodelled acceleration and disturbance to expect)::

    kf = make_uav_filter(dt=0.01, pos_std=0.1, vel_std=0.1, accel_noise_std=1.0)
    est = kf.step(z, u)     # z from GnssSensor.measure (NaN allowed), u = applied a_des (3,)
    obs = Observation(t, est.p, est.v, extra={"d": est.d})

``u`` is the acceleration applied over the period that ends at the time of ``z`` (inertial ENU,
gravity excluded, as in :mod:`fsigc.control.base`): after an input delay, the delayed command
that actually reached the vehicle.  Measurements are grouped per sensor channel — position
``z[0:3]`` and velocity ``z[3:6]`` — each with its own χ² test and Sage–Husa counter, so a
position fix at 10 Hz and velocity at 100 Hz (NaN in between) are both handled.

The defaults of ``accel_noise_std`` (1 m/s²), ``disturbance_rate_std`` (0.5 m/s² per √s) and
``disturbance_std`` (2 m/s²) are starting points, not values tuned on the co-simulation.  They
matter for the adaptation too: the adapted ``R`` is unbiased only when ``Q`` is right
(:mod:`fsigc.estimation.srkf`).

Cost: ``benchmarks/bench_estimation.py`` times ``step`` against a textbook covariance-form
filter on the same model in the same process; ratios and the command are in that file's
docstring.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fsigc.estimation.linalg import as_vector
from fsigc.estimation.models import DiscreteModel, translational_model
from fsigc.estimation.srkf import ROBUST_MODES, SquareRootKalmanFilter

__all__ = ["UavEstimate", "UavKalmanFilter", "make_uav_filter"]

_GROUPS = ((0, 1, 2), (3, 4, 5))


@dataclass(frozen=True)
class UavEstimate:
    """Filter output after one step.

    Attributes
    ----------
    p : numpy.ndarray
        Position estimate, ENU [m], shape (3,).
    v : numpy.ndarray
        Velocity estimate [m/s], shape (3,).
    d : numpy.ndarray or None
        Disturbance-acceleration estimate [m/s²], shape (3,); ``None`` without that state.
    cov_diag : numpy.ndarray
        Diagonal of the state covariance, shape (6,) or (9,) in the order ``p, v(, d)``.
    r_diag : numpy.ndarray
        Diagonal of the (adapted) measurement-noise covariance, shape (6,) [m², (m/s)²].
    outlier : numpy.ndarray
        Boolean (6,): measurement entries flagged by the innovation test this step.
    used : numpy.ndarray
        Boolean (6,): entries that entered the state this step.
    nis : numpy.ndarray
        Normalised innovation squared of the position and velocity groups, shape (2,); NaN
        when the group had no sample.
    reset : numpy.ndarray
        Boolean (2,): the position / velocity channel ended a run of outliers this step and
        its sample was accepted after inflating the covariance.
    """

    p: np.ndarray
    v: np.ndarray
    d: np.ndarray | None
    cov_diag: np.ndarray
    r_diag: np.ndarray
    outlier: np.ndarray
    used: np.ndarray
    nis: np.ndarray
    reset: np.ndarray


class UavKalmanFilter:
    """Square-root adaptive robust Kalman filter on the UAV's translational model.

    Parameters
    ----------
    dt : float
        Filter (control) period [s], > 0.
    pos_std, vel_std : float, optional
        Measurement noise std per axis, initial ``R`` when adaptive [m], [m/s]. Default 0.1.
    accel_noise_std : float, optional
        Std of the unmodelled acceleration averaged over one period [m/s²]
        (:func:`fsigc.estimation.models.translational_model`). Default 1.0.
    estimate_disturbance : bool, optional
        Add a random-walk disturbance-acceleration state ``d``. Default ``True``.
    disturbance_rate_std : float, optional
        Std of the disturbance's change per second [m/s² per √s]. Default 0.5.
    disturbance_std : float, optional
        Initial std of ``d`` [m/s²]. Default 2.0.
    adaptive : bool, optional
        Sage–Husa adaptation of ``R`` (:mod:`fsigc.estimation.srkf`). Default ``True``.
    robust : bool or {"inflate", "reject"}, optional
        χ² innovation test; ``True`` means ``"inflate"``. Default ``True``.
    forgetting : float, optional
        Sage–Husa forgetting factor ``b`` in (0, 1); memory ≈ ``1/(1−b)`` samples per channel.
        Default 0.99.
    significance : float, optional
        False-alarm probability of the χ² test per sample. Default 1e-3.
    max_consecutive_outliers : int or None, optional
        After this many consecutive outliers of a channel, inflate ``P`` and accept its next
        sample (:mod:`fsigc.estimation.srkf`). Default 10.
    r_floor : float, optional
        Lower bound of the adapted ``R`` as a fraction of the initial one. Default 1e-6.
    p0, v0 : array_like, optional
        Initial position and velocity estimate (default zeros).
    p0_std, v0_std : float, optional
        Initial std of position and velocity [m], [m/s]. Default 10.
    kernel : {"auto", "compiled", "numpy"}, optional
        Implementation of the filter's usual step (:class:`SquareRootKalmanFilter`).
        Default ``"auto"``.
    """

    def __init__(
        self,
        dt: float,
        pos_std: float = 0.1,
        vel_std: float = 0.1,
        accel_noise_std: float = 1.0,
        *,
        estimate_disturbance: bool = True,
        disturbance_rate_std: float = 0.5,
        disturbance_std: float = 2.0,
        adaptive: bool = True,
        robust: bool | str = True,
        forgetting: float = 0.99,
        significance: float = 1e-3,
        max_consecutive_outliers: int | None = 10,
        r_floor: float = 1e-6,
        p0: object | None = None,
        v0: object | None = None,
        p0_std: float = 10.0,
        v0_std: float = 10.0,
        kernel: str = "auto",
    ) -> None:
        for name, value in (
            ("pos_std", pos_std),
            ("vel_std", vel_std),
            ("disturbance_std", disturbance_std),
            ("p0_std", p0_std),
            ("v0_std", v0_std),
        ):
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be positive and finite, got {value}")
        if robust is True:
            mode: str | None = "inflate"
        elif robust is False or robust is None:
            mode = None
        elif robust in ROBUST_MODES:
            mode = str(robust)
        else:
            raise ValueError(f"robust must be a bool or one of {ROBUST_MODES}, got {robust!r}")
        self.model: DiscreteModel = translational_model(
            dt, accel_noise_std, disturbance_rate_std if estimate_disturbance else None
        )
        n = self.model.A.shape[0]
        self._has_d = bool(estimate_disturbance)
        h = np.zeros((6, n))
        h[:, :6] = np.eye(6)
        r = np.diag(np.repeat([pos_std**2, vel_std**2], 3))
        x0 = np.zeros(n)
        x0[0:3] = np.zeros(3) if p0 is None else as_vector(p0, "p0", 3)
        x0[3:6] = np.zeros(3) if v0 is None else as_vector(v0, "v0", 3)
        stds = [p0_std] * 3 + [v0_std] * 3 + ([disturbance_std] * 3 if self._has_d else [])
        self.filter = SquareRootKalmanFilter(
            self.model.A,
            self.model.B,
            h,
            self.model.Q,
            r,
            x0,
            np.diag(np.square(stds)),
            groups=_GROUPS,
            adaptive=adaptive,
            forgetting=forgetting,
            robust=mode,
            significance=significance,
            max_consecutive_outliers=max_consecutive_outliers,
            r_floor=r_floor,
            kernel=kernel,
        )

    @property
    def dt(self) -> float:
        """Filter period [s]."""
        return self.model.dt

    @property
    def estimates_disturbance(self) -> bool:
        """Whether the state holds a disturbance acceleration."""
        return self._has_d

    def step(self, z: object, u: object) -> UavEstimate:
        """Predict over one period with ``u``, then update with ``z``.

        Parameters
        ----------
        z : array_like, shape (6,)
            ``[p (3), v (3)]`` measurement; NaN entries are missing samples.
        u : array_like, shape (3,)
            Acceleration applied over the period just ended [m/s²], finite.

        Returns
        -------
        UavEstimate
            The filtered estimate at the time of ``z``.
        """
        f = self.filter
        used, outlier, nis, reset = f._step(z, u)  # type: ignore[misc]
        x = f._x.copy()
        return UavEstimate(
            p=x[0:3],
            v=x[3:6],
            d=x[6:9] if self._has_d else None,
            cov_diag=f.covariance_diagonal(),
            r_diag=f.r_diagonal(),
            outlier=outlier,
            used=used,
            nis=nis,
            reset=reset,
        )

    def step_state(self, z: object, u: object) -> np.ndarray:
        """:meth:`step` without the diagnostics: the same update, returning only the state.

        Parameters
        ----------
        z : array_like, shape (6,)
            ``[p (3), v (3)]`` measurement; NaN entries are missing samples.
        u : array_like, shape (3,)
            Acceleration applied over the period just ended [m/s²], finite.

        Returns
        -------
        numpy.ndarray
            Copy of the filtered state ``[p (3), v (3)(, d (3))]``.
        """
        self.filter._step(z, u, diagnostics=False)
        return self.filter._x.copy()


def make_uav_filter(
    dt: float,
    pos_std: float = 0.1,
    vel_std: float = 0.1,
    accel_noise_std: float = 1.0,
    estimate_disturbance: bool = True,
    adaptive: bool = True,
    robust: bool | str = True,
    forgetting: float = 0.99,
    **kwargs: object,
) -> UavKalmanFilter:
    """Build the UAV filter in one line; see :class:`UavKalmanFilter` for every parameter.

    Parameters
    ----------
    dt : float
        Filter period [s].
    pos_std, vel_std : float, optional
        GNSS noise std per axis [m], [m/s] (e.g. ``sensor.pos_std``, ``sensor.vel_std``).
    accel_noise_std : float, optional
        Unmodelled acceleration std per period [m/s²].
    estimate_disturbance, adaptive : bool, optional
        Disturbance state; Sage–Husa adaptation of ``R``.
    robust : bool or {"inflate", "reject"}, optional
        χ² innovation test.
    forgetting : float, optional
        Sage–Husa forgetting factor in (0, 1).
    **kwargs
        Further keyword arguments of :class:`UavKalmanFilter`.

    Returns
    -------
    UavKalmanFilter
    """
    return UavKalmanFilter(
        dt,
        pos_std,
        vel_std,
        accel_noise_std,
        estimate_disturbance=estimate_disturbance,
        adaptive=adaptive,
        robust=robust,
        forgetting=forgetting,
        **kwargs,  # type: ignore[arg-type]
    )
