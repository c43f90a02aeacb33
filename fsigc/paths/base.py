"""Building blocks shared by every reference: result types, the error, frames, arc length.

The public classes (:class:`RefSample`, :class:`Projection`, :class:`Reference`,
:class:`PathError`) are re-exported by :mod:`fsigc.paths`; see its docstring for the frame
conventions.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.polynomial.legendre import leggauss

__all__ = ["PathError", "Projection", "RefSample", "Reference"]


class PathError(ValueError):
    """A reference path was asked for with bad input (names the field, file and line)."""


MAX_PARAMETER = 1e6
"""Largest magnitude of a reference parameter (lengths [m], speeds [m/s], times [s], angles):
beyond it the path's arithmetic overflows long before any flight could follow it."""


@dataclass(frozen=True, slots=True)
class RefSample:
    """The timed reference and its moving frame at one instant.

    Vectors are read-only numpy arrays of shape (3,) in the inertial ENU frame.

    Attributes
    ----------
    t : float
        Reference time [s].
    s : float
        Arc length from ``t = 0`` [m] (negative for ``t < 0``; for the back-and-forth
        ``sinusoid`` with ``v_f = 0`` the signed coordinate along the line, see the package notes).
    p, v, a, j : numpy.ndarray
        Position [m], velocity [m/s], acceleration [m/s²] and jerk [m/s³] of the reference.
    T, N, B : numpy.ndarray
        Unit tangent, normal and binormal of the frame used (right-handed, ``B = T × N``).
    kappa : float
        Curvature component along ``N`` [1/m]: ``dT/ds = kappa N + k_b B``.
    tau : float
        Rate of rotation of the frame about ``T`` per metre [1/m] (the torsion for the Frenet
        frame, 0 for a rotation-minimising frame).
    speed : float
        ``|v|`` [m/s].
    omega : numpy.ndarray
        Angular velocity of the frame in the inertial frame [rad/s]:
        ``omega = ds * (tau T - k_b N + kappa B)``, i.e. ``dR/dt = [omega]_x R``.
    R : numpy.ndarray
        Rotation matrix (3, 3) whose columns are ``T, N, B`` (frame to inertial).
    ds : float or None
        Signed path speed ``ds/dt = v · T`` [m/s]; ``None`` in a hand-made sample means ``speed``.
    k_b : float
        Curvature component along ``B`` [1/m] (0 except for the rotation-minimising frame of a
        non-planar waypoint spline).
    """

    t: float
    s: float
    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    j: np.ndarray
    T: np.ndarray
    N: np.ndarray
    B: np.ndarray
    kappa: float
    tau: float
    speed: float
    omega: np.ndarray
    R: np.ndarray
    ds: float | None = None
    k_b: float = 0.0


@dataclass(frozen=True, slots=True)
class Projection:
    """Nearest point of a path to a given point.

    Attributes
    ----------
    t : float
        Curve parameter of the foot point, expressed as the reference time there [s].
    s : float
        Arc length at the foot point [m].
    point : numpy.ndarray
        The foot point [m], shape (3,).
    e_t, e_n, e_b : float
        Components of ``p - point`` along ``T``, ``N`` and ``B`` at the foot point [m]
        (``e_t`` is 0 at an interior foot point).
    distance : float
        ``|p - point|`` [m].
    sample : RefSample
        The reference at ``t``.
    """

    t: float
    s: float
    point: np.ndarray
    e_t: float
    e_n: float
    e_b: float
    distance: float
    sample: RefSample


# ----------------------------------------------------------------------------------------------
# Small scalar vector helpers (pure Python: the per-call cost of numpy on 3-vectors would
# dominate the ~10 µs budget of Reference.sample).

Vec = tuple[float, float, float]


def _dot(a: Vec, b: Vec) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: Vec, b: Vec) -> Vec:
    return (
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    )


def _unit(a: Vec) -> Vec:
    n = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    return (a[0] / n, a[1] / n, a[2] / n)


def _rowdot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", a, b)


def _unit_rows(a: np.ndarray) -> np.ndarray:
    return a / np.linalg.norm(a, axis=1)[:, None]


def check_float(name: str, value: Any) -> float:
    """Return ``value`` as a finite float or raise :class:`PathError` naming ``name``."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise PathError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise PathError(f"{name} must be finite, got {value!r}")
    return x


def check_point(name: str, value: Any) -> Vec:
    """Return ``value`` as a finite 3-tuple of floats or raise :class:`PathError`."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,):
        raise PathError(f"{name} must have shape (3,), got {arr.shape}")
    x, y, z = arr.tolist()
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise PathError(f"{name} must be finite, got {arr}")
    return (x, y, z)


def horizontal_frame(d: Vec) -> tuple[Vec, Vec]:
    """Return ``(N, B)`` completing the unit direction ``d`` to a right-handed frame.

    ``N`` is horizontal, to the left of ``d`` (``e_z × d`` normalised) and ``B = d × N`` points
    up; for a vertical ``d``, ``N`` is ``e_y × d`` normalised (east-west for a vertical climb).
    """
    n = _cross((0.0, 0.0, 1.0), d)
    if math.hypot(n[0], n[1]) < 1e-9:
        n = _cross((0.0, 1.0, 0.0), d)
    n = _unit(n)
    return n, _cross(d, n)


# ----------------------------------------------------------------------------------------------
# Frames from the derivatives of the curve.


def frame_planar(v: Vec, a: Vec, b0: Vec) -> tuple:
    """Frame of a curve lying in a plane with unit normal ``b0``: ``B = b0``, signed curvature.

    Returns ``(T, N, B, kappa, tau, k_b, omega, speed)``. ``kappa = (a · N) / |v|²`` is positive
    when the curve turns towards ``N = B × T`` (counter-clockwise seen from ``+B``).
    """
    sp = math.sqrt(_dot(v, v))
    t = (v[0] / sp, v[1] / sp, v[2] / sp)
    c = _dot(b0, t)
    b = _unit((b0[0] - c * t[0], b0[1] - c * t[1], b0[2] - c * t[2]))
    n = _cross(b, t)
    kappa = _dot(a, n) / (sp * sp)
    w = sp * kappa
    return t, n, b, kappa, 0.0, 0.0, (w * b[0], w * b[1], w * b[2]), sp


def frame_planar_many(v: np.ndarray, a: np.ndarray, b0: np.ndarray) -> tuple:
    """Vectorised :func:`frame_planar` on arrays of shape (n, 3)."""
    sp = np.linalg.norm(v, axis=1)
    t = v / sp[:, None]
    b = _unit_rows(b0[None, :] - (t @ b0)[:, None] * t)
    n = np.cross(b, t)
    kappa = _rowdot(a, n) / sp**2
    zero = np.zeros_like(sp)
    return t, n, b, kappa, zero, zero, (sp * kappa)[:, None] * b, sp


def frame_frenet(v: Vec, a: Vec, j: Vec) -> tuple:
    """Frenet–Serret frame (needs ``v × a ≠ 0``); same return order as :func:`frame_planar`."""
    sp = math.sqrt(_dot(v, v))
    t = (v[0] / sp, v[1] / sp, v[2] / sp)
    c = _cross(v, a)
    cn2 = _dot(c, c)
    cn = math.sqrt(cn2)
    b = (c[0] / cn, c[1] / cn, c[2] / cn)
    n = _cross(b, t)
    kappa = cn / sp**3
    tau = _dot(c, j) / cn2
    wt, wb = sp * tau, sp * kappa
    omega = (wt * t[0] + wb * b[0], wt * t[1] + wb * b[1], wt * t[2] + wb * b[2])
    return t, n, b, kappa, tau, 0.0, omega, sp


def frame_frenet_many(v: np.ndarray, a: np.ndarray, j: np.ndarray) -> tuple:
    """Vectorised :func:`frame_frenet`."""
    sp = np.linalg.norm(v, axis=1)
    t = v / sp[:, None]
    c = np.cross(v, a)
    cn2 = _rowdot(c, c)
    cn = np.sqrt(cn2)
    b = c / cn[:, None]
    n = np.cross(b, t)
    kappa = cn / sp**3
    tau = _rowdot(c, j) / cn2
    omega = (sp * tau)[:, None] * t + (sp * kappa)[:, None] * b
    return t, n, b, kappa, tau, np.zeros_like(sp), omega, sp


# ----------------------------------------------------------------------------------------------
# Arc length


class ArcTable:
    """Arc length ``s(t) = ∫_{t0}^{t} speed`` on ``[t0, t1]``, tabulated once.

    Each of ``n`` equal intervals is integrated by 8-point Gauss–Legendre; between the nodes
    ``s`` is the cubic Hermite interpolant of the node values and of ``ds/dt = speed`` (scipy's
    ``CubicHermiteSpline``), whose error is ``h⁴ max|speed'''| / 384``. The scalar call evaluates
    that piecewise polynomial directly (a fraction of a microsecond).
    """

    def __init__(
        self, speed_many: Callable[[np.ndarray], np.ndarray], t0: float, t1: float, n: int
    ) -> None:
        from scipy.interpolate import CubicHermiteSpline  # lazily: a slow import

        edges = np.linspace(t0, t1, n + 1)
        x, w = leggauss(8)
        half = 0.5 * (t1 - t0) / n
        mids = 0.5 * (edges[:-1] + edges[1:])
        nodes = (mids[:, None] + half * x[None, :]).ravel()
        seg = (speed_many(nodes).reshape(n, 8) @ w) * half
        s = np.concatenate(([0.0], np.cumsum(seg)))
        self._pp = CubicHermiteSpline(edges, s, speed_many(edges))
        self._coef = self._pp.c.T.tolist()
        self._edges = edges.tolist()
        self.t0, self.t1, self.n, self.h = t0, t1, n, (t1 - t0) / n
        self.total = float(s[-1])

    def __call__(self, t: float) -> float:
        """Arc length at a scalar ``t`` in ``[t0, t1]``."""
        i = min(max(int((t - self.t0) / self.h), 0), self.n - 1)
        x = t - self._edges[i]
        c3, c2, c1, c0 = self._coef[i]
        return ((c3 * x + c2) * x + c1) * x + c0

    def many(self, ts: np.ndarray) -> np.ndarray:
        """Arc length at an array of times in ``[t0, t1]``."""
        return self._pp(ts)


# ----------------------------------------------------------------------------------------------
# References


def table_gap(pts: np.ndarray) -> float:
    """Largest distance between consecutive tabulated points (0 for fewer than two)."""
    if len(pts) < 2:
        return 0.0
    return float(np.max(np.linalg.norm(pts[1:] - pts[:-1], axis=1)))


def make_sample(
    t: float, s: float, p: Vec, v: Vec, a: Vec, j: Vec, frame: tuple, ds: float | None = None
) -> RefSample:
    """Assemble a :class:`RefSample` from Python floats (frame as returned by ``frame_*``)."""
    tt, n, b, kappa, tau, k_b, omega, sp = frame
    arr = np.array((p, v, a, j, tt, n, b, omega))
    arr.flags.writeable = False
    rp, rv, ra, rj, rt, rn, rb, rw = arr  # row views, in one go
    return RefSample(
        t, s, rp, rv, ra, rj, rt, rn, rb, kappa, tau, sp, rw, arr[4:7].T,
        sp if ds is None else ds, k_b,
    )  # fmt: skip


def many_dict(
    ts: np.ndarray,
    s: np.ndarray,
    p: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    j: np.ndarray,
    frame: tuple,
    ds: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Assemble the dictionary returned by :meth:`Reference.sample_many`."""
    tt, n, b, kappa, tau, k_b, omega, sp = frame
    return {
        "t": ts,
        "s": s,
        "p": p,
        "v": v,
        "a": a,
        "j": j,
        "T": tt,
        "N": n,
        "B": b,
        "kappa": kappa,
        "tau": tau,
        "speed": sp,
        "omega": omega,
        "R": np.stack((tt, n, b), axis=2),
        "ds": sp if ds is None else ds,
        "k_b": k_b,
    }


class Reference(ABC):
    """A timed reference ``r(t)`` along a path, with a continuous moving frame.

    Attributes
    ----------
    name : str
        Registry name (``"sinusoid"``, ...) or ``"waypoints"``.
    params : dict
        The parameters it was built with (defaults filled in).
    duration : float or None
        Natural duration (one period, one lap, the whole manoeuvre) [s], or ``None``.
    """

    name: str
    params: dict[str, Any]
    duration: float | None

    @abstractmethod
    def sample(self, t: float) -> RefSample:
        """Return the reference and its frame at time ``t`` [s]."""

    @abstractmethod
    def sample_many(self, ts: np.ndarray) -> dict[str, np.ndarray]:
        """Vectorised :meth:`sample`.

        Parameters
        ----------
        ts : numpy.ndarray
            Times [s], shape (n,).

        Returns
        -------
        dict
            The :class:`RefSample` fields as arrays: ``t, s, kappa, tau, speed, ds, k_b`` of
            shape (n,), ``p, v, a, j, T, N, B, omega`` of shape (n, 3), ``R`` of shape (n, 3, 3).
        """

    @abstractmethod
    def project(self, p: np.ndarray, t_hint: float | None = None) -> Projection:
        """Return the nearest point of the path (its geometry, not its timing) to ``p``.

        Parameters
        ----------
        p : numpy.ndarray
            Point [m], shape (3,).
        t_hint : float, optional
            Reference time near which to search first (e.g. the previous projection's ``t``).
            The local result is kept when it is certified nearest (closer than half the path's
            reach) or no farther than a global search's; otherwise, and when ``t_hint`` is
            ``None``, the global result is returned. On a closed path the returned ``t`` is the
            lap nearest ``t_hint`` (the first lap without a hint).

        Returns
        -------
        Projection
        """

    def _check_t(self, t: Any) -> float:
        return check_float("t", t)

    def _check_ts(self, ts: Any) -> np.ndarray:
        arr = np.asarray(ts, dtype=float)
        if arr.ndim != 1:
            raise PathError(f"ts must be one-dimensional, got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise PathError("ts must be finite")
        return arr

    def _projection_at(self, p: Vec, t: float) -> Projection:
        return self._projection_of(p, t, self.sample(t))

    def _projection_of(self, p: Vec, t: float, smp: RefSample) -> Projection:
        q = smp.p.tolist()
        w = (p[0] - q[0], p[1] - q[1], p[2] - q[2])
        tt, n, b = smp.T.tolist(), smp.N.tolist(), smp.B.tolist()
        return Projection(
            t=t,
            s=smp.s,
            point=smp.p,
            e_t=_dot(w, tt),
            e_n=_dot(w, n),
            e_b=_dot(w, b),
            distance=math.sqrt(_dot(w, w)),
            sample=smp,
        )

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.params.items())
        return f"<Reference {self.name}({args})>"


#: Reach of curves by (class, params) (see CurveReference._reach_key), bounded in size.
_REACH_MEMO: dict[tuple, float] = {}
_REACH_MEMO_SIZE = 256


class CurveReference(Reference):
    """A reference given by ``r(t)`` with analytic derivatives; projection by Newton's method.

    Subclasses provide ``_kin1(t) -> (p, v, a, j)`` (tuples of floats), ``_kin_many(ts)``
    (arrays (n, 3)), ``_s1``/``_s_many`` (arc length), ``_frame1``/``_frame_many`` (a ``frame_*``
    function of ``(t, v, a, j)``), ``_global(p) -> t`` (a global nearest-point search) and
    ``_reach_samples() -> (tx, ty, cap)`` for the reach estimate. ``_tscale`` is the time over
    which the curve changes appreciably (it limits Newton steps); ``_period`` the period of a
    closed path or ``None``.
    """

    _tscale: float = 1.0
    _period: float | None = None
    _reach_cache: float | None = None
    #: Whether ``params`` determine the curve, so that equal references (a new one per flight)
    #: share the reach, an estimate from ~10⁶ sample pairs (tens of ms).
    _params_define_curve: bool = False

    @abstractmethod
    def _kin1(self, t: float) -> tuple[Vec, Vec, Vec, Vec]: ...

    @abstractmethod
    def _kin_many(self, ts: np.ndarray) -> tuple[np.ndarray, ...]: ...

    @abstractmethod
    def _s1(self, t: float) -> float: ...

    @abstractmethod
    def _s_many(self, ts: np.ndarray) -> np.ndarray: ...

    @abstractmethod
    def _frame1(self, t: float, v: Vec, a: Vec, j: Vec) -> tuple: ...

    @abstractmethod
    def _frame_many(self, ts: np.ndarray, v: np.ndarray, a: np.ndarray, j: np.ndarray) -> tuple: ...

    @abstractmethod
    def _global(self, p: Vec, local: tuple[float, float] | None) -> float: ...

    @abstractmethod
    def _reach_samples(self) -> tuple[np.ndarray, np.ndarray, float]: ...

    # -- sampling

    def sample(self, t: float) -> RefSample:
        """Return the reference and its frame at time ``t`` [s]."""
        t = self._check_t(t)
        p, v, a, j = self._kin1(t)
        return make_sample(t, self._s1(t), p, v, a, j, self._frame1(t, v, a, j))

    def sample_many(self, ts: np.ndarray) -> dict[str, np.ndarray]:
        """Vectorised :meth:`sample` (see :meth:`Reference.sample_many`)."""
        ts = self._check_ts(ts)
        p, v, a, j = self._kin_many(ts)
        return many_dict(ts, self._s_many(ts), p, v, a, j, self._frame_many(ts, v, a, j))

    # -- projection

    def reach(self) -> float:
        """Estimated reach of the path [m] (computed once, on first use).

        Federer's formula ``inf_{x≠y} |y-x|² / (2 dist(y - x, tangent line at x))`` over
        dense samples; it is at most the smallest radius of curvature and half the narrowest
        gap between distinct parts of the path (0 for a self-crossing path). Any point closer
        than the reach has a unique nearest point, which is the only foot point that close.
        The sampled infimum, less the largest gap between samples, is returned (0 for a path
        that crosses itself).
        """
        if self._reach_cache is None:
            key = self._reach_key()
            value = _REACH_MEMO.get(key) if key is not None else None
            if value is None:
                value = self._sampled_reach()
                if key is not None:
                    if len(_REACH_MEMO) >= _REACH_MEMO_SIZE:
                        _REACH_MEMO.clear()
                    _REACH_MEMO[key] = value
            self._reach_cache = value
        return self._reach_cache

    def _reach_key(self) -> tuple | None:
        """Key under which equal curves share their reach (``None``: not shared)."""
        if not self._params_define_curve:
            return None
        try:
            items = tuple((k, float(v)) for k, v in sorted(self.params.items()))
        except (TypeError, ValueError):
            return None
        # ``params`` is a public dict: with the curve's own points in the key, an edited
        # ``params`` can never hand this curve's reach to a different curve
        points = self._kin_many(np.array([0.0, 0.37, 1.13, 2.71]))[0]
        return (type(self), items, tuple(np.asarray(points, dtype=float).ravel().tolist()))

    def _sampled_reach(self) -> float:
        """The reach estimate of :meth:`reach` from the samples (no caching)."""
        tx, ty, cap = self._reach_samples()
        px, vx = self._kin_many(tx)[:2]
        py = self._kin_many(ty)[0]
        tan = _unit_rows(vx)
        best = cap
        for k in range(0, len(tx), 64):
            w = py[None, :, :] - px[k : k + 64, None, :]
            along = np.einsum("ijk,ik->ij", w, tan[k : k + 64])
            num = np.einsum("ijk,ijk->ij", w, w)
            perp2 = np.maximum(num - along**2, 0.0)
            ok = perp2 > 1e-18 * np.maximum(num, 1e-300)
            if np.any(ok):
                best = min(best, float(np.min(num[ok] / (2.0 * np.sqrt(perp2[ok])))))
        # sampled pairs miss the true infimum by up to about the sampling gap (e.g. at a
        # self-crossing, where the reach is 0): subtract it to stay on the safe side
        gap = max(table_gap(px), table_gap(py))
        return max(0.0, best - gap)

    def _certified(self, p: Vec, t: float, d2: float) -> bool:
        """Whether the local minimum ``r(t)``, at squared distance ``d2``, is the nearest."""
        return d2 < (0.5 * self.reach()) ** 2

    def _newton(self, p: Vec, t: float) -> tuple[float, bool]:
        """Local minimum of ``|r(t) - p|²`` from ``t``; ``(t, converged to a minimum)``."""
        lim = self._tscale
        p0, p1, p2 = p
        kin1 = self._kin1
        for _ in range(40):
            r, v, a, _j = kin1(t)
            # _dot written out (this loop is on the controller's per-step path)
            w0, w1, w2 = r[0] - p0, r[1] - p1, r[2] - p2
            g = w0 * v[0] + w1 * v[1] + w2 * v[2]
            vv = v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
            h = vv + (w0 * a[0] + w1 * a[1] + w2 * a[2])
            step = -g / h if h > 0.05 * vv else -g / vv
            step = max(-lim, min(lim, step))
            t += step
            if abs(step) <= 1e-12 * (1.0 + abs(t)):
                return t, h > 0.0
        return t, False

    def _dist2(self, p: Vec, t: float) -> float:
        r = self._kin1(t)[0]
        return (r[0] - p[0]) ** 2 + (r[1] - p[1]) ** 2 + (r[2] - p[2]) ** 2

    def _best_of_table(
        self,
        p: Vec,
        ts: np.ndarray,
        pts: np.ndarray,
        local: tuple[float, float] | None = None,
        gap: float | None = None,
    ) -> float:
        """Nearest point from tabulated points ``pts = r(ts)``, refined by Newton's method.

        Candidates are the local minima of the tabulated distance, nearest first. A candidate
        is skipped when it lies next to the local result ``local = (t, d²)`` (same basin) and
        the search stops once a candidate's tabulated distance exceeds the best distance by
        more than the largest gap between tabulated points (no nearer point can lie there).
        """
        w = pts - np.asarray(p)
        d2 = np.einsum("ij,ij->i", w, w)
        if gap is None:
            gap = table_gap(pts)
        if len(d2) < 3:
            idx = np.argsort(d2)
        else:
            mid = d2[1:-1]
            loc = np.flatnonzero((mid <= d2[:-2]) & (mid <= d2[2:])) + 1
            loc = np.concatenate((loc, (0, len(d2) - 1)))
            idx = loc[np.argsort(d2[loc])]
        if local is None:
            best_t, best_d = float(ts[idx[0]]), math.inf
        else:
            best_t, best_d = local
        h = 2.0 * (ts[1] - ts[0]) if len(ts) > 1 else 0.0
        for i in idx[:6].tolist():
            ti = float(ts[i])
            if math.sqrt(d2[i]) - gap > math.sqrt(best_d):
                break
            if local is not None:
                dt = ti - local[0]
                if self._period is not None:
                    dt -= self._period * round(dt / self._period)
                if abs(dt) <= h:
                    continue
            t, _ = self._newton(p, ti)
            d = self._dist2(p, t)
            if d < best_d * (1.0 - 1e-12) - 1e-18:
                best_t, best_d = t, d
        return best_t

    def _nearest_lap(self, t: float, t_hint: float | None) -> float:
        if self._period is None:
            return t
        ref = 0.5 * self._period if t_hint is None else t_hint
        return t + self._period * round((ref - t) / self._period)

    def project(self, p: np.ndarray, t_hint: float | None = None) -> Projection:
        """Nearest point of the path to ``p`` (see :meth:`Reference.project`)."""
        q = check_point("p", p)
        local: tuple[float, float] | None = None
        if t_hint is not None:
            t, ok = self._newton(q, check_float("t_hint", t_hint))
            if ok:
                if type(self).sample is CurveReference.sample:
                    # this sample's point is _kin1's: take the distance from it (one
                    # evaluation of the curve less than _dist2 then _projection_at)
                    smp = self.sample(t)
                    r = smp.p.tolist()
                    d2 = (r[0] - q[0]) ** 2 + (r[1] - q[1]) ** 2 + (r[2] - q[2]) ** 2
                    if self._certified(q, t, d2):
                        return self._projection_of(q, t, smp)
                else:
                    d2 = self._dist2(q, t)
                    if self._certified(q, t, d2):
                        return self._projection_at(q, t)
                local = (t, d2)
        tg = self._global(q, local)
        if local is None or tg != local[0]:
            tg = self._nearest_lap(tg, t_hint)
        return self._projection_at(q, tg)
