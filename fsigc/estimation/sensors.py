"""Sensor models of the co-simulation: a GNSS-like position and velocity receiver.

Usage in a control loop (one call per control period; the sensor decides which channels have
a new sample at that time)::

    gnss = GnssSensor(pos_std=0.1, vel_std=0.1, rate_hz=100.0, pos_rate_hz=10.0, rng=7)
    z = gnss.measure(t, p_true, v_true)   # shape (6,): [p (3), v (3)], NaN = no sample

Sample times
------------
Channel ``c`` (position or velocity) samples at ``t = k / f_c``, ``k = 0, 1, …``.  A call at
time ``t`` returns a sample of a channel if one of its sample instants lies in
``(t_previous_call, t]`` (with a tolerance of 1e-6 periods against rounding of ``t``), else NaN
for that channel.  Calling at a lower rate than a channel's returns only the newest sample.

Errors
------
A delivered sample is ``truth + σ n`` with ``n ~ N(0, I₃)`` per channel.  With probability
``dropout_prob`` a due sample is lost (NaN, independently per channel and sample).  With
probability ``outlier_prob`` a delivered sample is an outlier: ``outlier_sigma · σ`` is added
to each of its three axes with an independent random sign.  Every call draws the same number
of random numbers whatever is due, so two sensors with the same seed share their noise
sequence and differ only in the configured dropouts and outliers.
"""

from __future__ import annotations

import math

import numpy as np

from fsigc.estimation.linalg import as_vector

__all__ = ["GnssSensor"]


def _positive(value: float, name: str) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be positive and finite, got {value}")
    return value


def _probability(value: float, name: str) -> float:
    value = float(value)
    if not 0.0 <= value < 1.0:
        raise ValueError(f"{name} must lie in [0, 1), got {value}")
    return value


class GnssSensor:
    """GNSS-like position and velocity sensor with noise, dropouts and outliers.

    Parameters
    ----------
    pos_std : float, optional
        Position noise std per axis [m]. Default 0.1.
    vel_std : float, optional
        Velocity noise std per axis [m/s]. Default 0.1.
    rate_hz : float, optional
        Velocity sample rate, and position rate unless ``pos_rate_hz`` is given [Hz].
        Default 100.
    pos_rate_hz : float or None, optional
        Position sample rate [Hz]; ``None`` (default) uses ``rate_hz``.
    dropout_prob : float, optional
        Probability that a due sample is lost, in [0, 1). Default 0.
    outlier_prob : float, optional
        Probability that a delivered sample is an outlier, in [0, 1). Default 0.
    outlier_sigma : float, optional
        Outlier offset per axis in units of the channel's std, ≥ 0. Default 20.
    rng : numpy.random.Generator or int or None, optional
        Random generator or seed (passed to :func:`numpy.random.default_rng`).

    Attributes
    ----------
    last_outlier : numpy.ndarray
        Boolean (6,): entries of the last returned measurement that are outliers.
    """

    def __init__(
        self,
        pos_std: float = 0.1,
        vel_std: float = 0.1,
        rate_hz: float = 100.0,
        pos_rate_hz: float | None = None,
        dropout_prob: float = 0.0,
        outlier_prob: float = 0.0,
        outlier_sigma: float = 20.0,
        rng: np.random.Generator | int | None = None,
    ) -> None:
        self.pos_std = _positive(pos_std, "pos_std")
        self.vel_std = _positive(vel_std, "vel_std")
        self.rate_hz = _positive(rate_hz, "rate_hz")
        self.pos_rate_hz = (
            self.rate_hz if pos_rate_hz is None else _positive(pos_rate_hz, "pos_rate_hz")
        )
        self.dropout_prob = _probability(dropout_prob, "dropout_prob")
        self.outlier_prob = _probability(outlier_prob, "outlier_prob")
        outlier_sigma = float(outlier_sigma)
        if not (math.isfinite(outlier_sigma) and outlier_sigma >= 0.0):
            raise ValueError(f"outlier_sigma must be non-negative and finite, got {outlier_sigma}")
        self.outlier_sigma = outlier_sigma
        if rng is not None and not isinstance(rng, np.random.Generator | int | np.integer):
            raise ValueError(f"rng must be a numpy Generator, an int seed or None, got {rng!r}")
        self._rng = np.random.default_rng(rng)
        # (rate, schedule tolerance [s]) per channel
        self._rates_tols = tuple((r, 1e-6 / r) for r in (self.pos_rate_hz, self.rate_hz))
        self._std = np.repeat([self.pos_std, self.vel_std], 3)
        self._truth = np.empty(6)  # [p, v] of the current call
        self.last_outlier = np.zeros(6, dtype=bool)
        self.reset()

    @property
    def std(self) -> np.ndarray:
        """Noise std of the six entries ``[p (3), v (3)]``."""
        return self._std.copy()

    def reset(self) -> None:
        """Restart the sample schedule (the next call samples every channel); keeps the rng."""
        self._next = [0, 0]
        self._last_t = -math.inf

    def measure(self, t: float, p_true: object, v_true: object) -> np.ndarray:
        """Return the measurement at time ``t``: ``[p (3), v (3)]`` with NaN where no sample.

        Parameters
        ----------
        t : float
            Time [s], non-decreasing between calls.
        p_true : array_like, shape (3,)
            True position [m].
        v_true : array_like, shape (3,)
            True velocity [m/s].

        Returns
        -------
        numpy.ndarray
            Shape (6,).
        """
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"t must be finite, got {t}")
        if t < self._last_t:
            raise ValueError(f"t must not decrease: got {t} after {self._last_t}")
        self._last_t = t
        p = np.asarray(p_true, dtype=float)
        v = np.asarray(v_true, dtype=float)
        truth = self._truth
        if p.shape == v.shape == (3,):
            truth[:3] = p
            truth[3:] = v
        if p.shape != (3,) or v.shape != (3,) or not math.isfinite(sum(truth.tolist())):
            # the full checks name the argument (an overflowing sum just passes them)
            truth[:3] = as_vector(p_true, "p_true", 3)
            truth[3:] = as_vector(v_true, "v_true", 3)
        z = self._rng.standard_normal(6)
        draws = self._rng.random(10)  # 2 dropout, 2 outlier, 6 signs
        z *= self._std
        z += truth  # truth + σ n
        u = draws.tolist()
        outlier = np.zeros(6, dtype=bool)
        nxt = self._next
        for c, rate, tol in ((0, *self._rates_tols[0]), (1, *self._rates_tols[1])):
            rows = slice(3 * c, 3 * c + 3)
            due = t >= nxt[c] / rate - tol  # a sample instant in (previous call, t]
            if due:
                nxt[c] = math.floor((t + tol) * rate) + 1
            if not due or u[c] < self.dropout_prob:
                z[rows] = np.nan
            elif u[2 + c] < self.outlier_prob:
                signs = np.where(draws[4 + 3 * c : 7 + 3 * c] < 0.5, -1.0, 1.0)
                z[rows] += self.outlier_sigma * self._std[rows] * signs
                outlier[rows] = True
        self.last_outlier = outlier
        return z
