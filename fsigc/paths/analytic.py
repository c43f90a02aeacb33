"""The analytic references: sinusoid, figure-eight, climb, helix and line.

Each gives ``r(t)`` and its first three derivatives in closed form; the arc length is either
closed-form or tabulated by Gauss–Legendre quadrature (:class:`~fsigc.paths.base.ArcTable`).
"""

from __future__ import annotations

import math
from abc import abstractmethod

import numpy as np

from fsigc.paths.base import (
    ArcTable,
    CurveReference,
    PathError,
    Projection,
    Reference,
    RefSample,
    Vec,
    check_float,
    check_point,
    frame_frenet,
    frame_frenet_many,
    frame_planar,
    frame_planar_many,
    horizontal_frame,
    make_sample,
    many_dict,
    table_gap,
)

__all__ = ["BackAndForth", "Climb", "Figure8", "Helix", "Line", "Sinusoid"]

TWO_PI = 2.0 * math.pi


def _positive(ref: str, name: str, value: float) -> float:
    if not value > 0.0:
        raise PathError(f"{ref}: {name} must be > 0, got {value}")
    return value


class _PlanarCurve(CurveReference):
    """A curve in the plane normal to ``_b0``: frame with ``B = _b0`` and signed curvature."""

    _b0: Vec = (0.0, 0.0, 1.0)

    def _frame1(self, t: float, v: Vec, a: Vec, j: Vec) -> tuple:
        return frame_planar(v, a, self._b0)

    def _frame_many(self, ts, v, a, j) -> tuple:
        return frame_planar_many(v, a, np.asarray(self._b0))


class _AxisSearch:
    """Global search for curves advancing along a unit axis ``e`` as ``r·e = e0 + k t``.

    Any point of the path closer to ``p`` than the point ``r(t*)`` with the same axis coordinate
    lies in ``|t - t*| ≤ |p - r(t*)| / |k|``: that interval is sampled every ``h`` and the best
    local minima are refined by Newton's method.
    """

    def _axis_global(
        self: CurveReference,
        p: Vec,
        e: Vec,
        e0: float,
        k: float,
        h: float,
        local: tuple[float, float] | None,
    ) -> float:
        ts_ = ((p[0] * e[0] + p[1] * e[1] + p[2] * e[2]) - e0) / k
        half = math.sqrt(self._dist2(p, ts_)) / abs(k) + h
        n = min(math.ceil(2.0 * half / h) + 1, 400_001)
        ts = np.linspace(ts_ - half, ts_ + half, n)
        return self._best_of_table(p, ts, self._kin_many(ts)[0], local)


SINUSOID_MIN_VF_RATIO = 0.02
"""Smallest ``v_f / (A ω)`` a :class:`Sinusoid` accepts (0.5 m/s for ``A = 50``, ``ω = 0.5``)."""


class Sinusoid(_PlanarCurve, _AxisSearch):
    """The paper's sinusoid ``x = A sin(ω t)``, advancing ``y = v_f t`` at altitude ``z``.

    The shape depends on ``v_f / (A ω)`` alone, and degenerates as it goes to 0: the curvature
    at the turns is ``A ω² / v_f²`` and the global projection searches a time window that grows
    as ``1 / v_f``. So ``v_f`` must be at least ``SINUSOID_MIN_VF_RATIO · A ω`` (0.02 A ω;
    0.5 m/s with the defaults ``A = 50`` m, ``ω = 0.5`` rad/s: turn radius 2 cm). For
    ``v_f = 0`` use :class:`BackAndForth` (``get_reference("sinusoid", v_f=0)``), the
    back-and-forth line with a frame of the path's geometry.
    """

    _params_define_curve = True

    def __init__(self, A: float, omega: float, v_f: float, altitude: float) -> None:
        _positive("sinusoid", "A", A)
        _positive("sinusoid", "omega", omega)
        v_min = SINUSOID_MIN_VF_RATIO * A * omega
        if not v_f >= v_min:
            raise PathError(
                f"sinusoid: v_f must be 0 (the back-and-forth line) or >= "
                f"{SINUSOID_MIN_VF_RATIO:g} A omega = {v_min:.6g} m/s, got {v_f}: below that "
                "the turns are near-cusps"
            )
        self.name = "sinusoid"
        self.params = {"A": A, "omega": omega, "v_f": v_f, "altitude": altitude}
        self._A, self._w, self._vf, self._z = A, omega, v_f, altitude
        self._P = TWO_PI / omega
        self.duration = self._P
        self._tscale = self._P / 64.0
        self._arc = ArcTable(
            lambda ts: np.linalg.norm(self._kin_many(ts)[1], axis=1), 0.0, self._P, 2048
        )

    def _kin1(self, t: float):
        A, w = self._A, self._w
        sn, cs = math.sin(w * t), math.cos(w * t)
        return (
            (A * sn, self._vf * t, self._z),
            (A * w * cs, self._vf, 0.0),
            (-A * w * w * sn, 0.0, 0.0),
            (-A * w**3 * cs, 0.0, 0.0),
        )

    def _kin_many(self, ts: np.ndarray):
        A, w = self._A, self._w
        sn, cs = np.sin(w * ts), np.cos(w * ts)
        z, o = np.zeros_like(ts), np.ones_like(ts)
        return (
            np.stack((A * sn, self._vf * ts, self._z * o), axis=1),
            np.stack((A * w * cs, self._vf * o, z), axis=1),
            np.stack((-A * w * w * sn, z, z), axis=1),
            np.stack((-A * w**3 * cs, z, z), axis=1),
        )

    def _s1(self, t: float) -> float:
        k = math.floor(t / self._P)
        return k * self._arc.total + self._arc(t - k * self._P)

    def _s_many(self, ts: np.ndarray) -> np.ndarray:
        k = np.floor(ts / self._P)
        return k * self._arc.total + self._arc.many(ts - k * self._P)

    def _global(self, p: Vec, local=None) -> float:
        return self._axis_global(p, (0.0, 1.0, 0.0), 0.0, self._vf, self._P / 400.0, local)

    def _reach_samples(self):
        P = self._P
        return (
            np.linspace(0.0, P, 600, endpoint=False),
            np.linspace(-P, 2 * P, 1800),
            self._vf * P / 2.0,
        )


class Figure8(_PlanarCurve):
    """Lemniscate of Gerono ``x = a sin φ, y = (a/2) sin 2φ, φ = 2π t / period`` at altitude."""

    _params_define_curve = True

    def __init__(self, size: float, period: float, altitude: float) -> None:
        _positive("figure8", "size", size)
        _positive("figure8", "period", period)
        self.name = "figure8"
        self.params = {"size": size, "period": period, "altitude": altitude}
        self._a, self._W, self._z = size, TWO_PI / period, altitude
        self._period = self.duration = period
        self._tscale = period / 64.0
        self._arc = ArcTable(
            lambda ts: np.linalg.norm(self._kin_many(ts)[1], axis=1), 0.0, period, 2048
        )
        self._table_t = np.linspace(0.0, period, 1024, endpoint=False)
        self._table_p = self._kin_many(self._table_t)[0]
        self._table_gap = table_gap(np.vstack((self._table_p, self._table_p[:1])))

    def _kin1(self, t: float):
        a, W = self._a, self._W
        ph = W * t
        s1, c1, s2, c2 = math.sin(ph), math.cos(ph), math.sin(2 * ph), math.cos(2 * ph)
        return (
            (a * s1, 0.5 * a * s2, self._z),
            (a * W * c1, a * W * c2, 0.0),
            (-a * W * W * s1, -2.0 * a * W * W * s2, 0.0),
            (-a * W**3 * c1, -4.0 * a * W**3 * c2, 0.0),
        )

    def _kin_many(self, ts: np.ndarray):
        a, W = self._a, self._W
        ph = W * ts
        s1, c1, s2, c2 = np.sin(ph), np.cos(ph), np.sin(2 * ph), np.cos(2 * ph)
        z = np.zeros_like(ts)
        return (
            np.stack((a * s1, 0.5 * a * s2, self._z + z), axis=1),
            np.stack((a * W * c1, a * W * c2, z), axis=1),
            np.stack((-a * W * W * s1, -2.0 * a * W * W * s2, z), axis=1),
            np.stack((-a * W**3 * c1, -4.0 * a * W**3 * c2, z), axis=1),
        )

    def _s1(self, t: float) -> float:
        k = math.floor(t / self._period)
        return k * self._arc.total + self._arc(t - k * self._period)

    def _s_many(self, ts: np.ndarray) -> np.ndarray:
        k = np.floor(ts / self._period)
        return k * self._arc.total + self._arc.many(ts - k * self._period)

    def _global(self, p: Vec, local=None) -> float:
        return self._best_of_table(p, self._table_t, self._table_p, local, self._table_gap)

    def _reach_samples(self):
        ts = np.linspace(0.0, self._period, 800, endpoint=False)
        return ts, ts, math.inf


def _septic(x: float) -> tuple[float, float, float, float]:
    """C³ smooth step on [0, 1] and its first three derivatives (0 and 1 outside)."""
    if x <= 0.0:
        return 0.0, 0.0, 0.0, 0.0
    if x >= 1.0:
        return 1.0, 0.0, 0.0, 0.0
    y = 1.0 - x
    return (
        x**4 * (35.0 - 84.0 * x + 70.0 * x * x - 20.0 * x**3),
        140.0 * x**3 * y**3,
        420.0 * x * x * y * y * (1.0 - 2.0 * x),
        840.0 * x * y * (1.0 - 5.0 * x + 5.0 * x * x),
    )


def _septic_many(x: np.ndarray) -> tuple[np.ndarray, ...]:
    inside = (x > 0.0) & (x < 1.0)
    xi = np.where(inside, x, 0.0)
    y = 1.0 - xi
    s0 = np.where(x >= 1.0, 1.0, xi**4 * (35.0 - 84.0 * xi + 70.0 * xi**2 - 20.0 * xi**3))
    s1 = np.where(inside, 140.0 * xi**3 * y**3, 0.0)
    s2 = np.where(inside, 420.0 * xi**2 * y**2 * (1.0 - 2.0 * xi), 0.0)
    s3 = np.where(inside, 840.0 * xi * y * (1.0 - 5.0 * xi + 5.0 * xi**2), 0.0)
    return s0, s1, s2, s3


class Climb(_PlanarCurve, _AxisSearch):
    """Level flight at ``speed`` along ``heading`` with a C³ (septic) altitude step ``height``.

    ``z = altitude + height · σ((t - t_start) / t_transition)`` with
    ``σ(x) = 35x⁴ - 84x⁵ + 70x⁶ - 20x⁷`` (0 before, 1 after): position, velocity, acceleration
    and jerk are continuous. The curve lies in the vertical plane of the heading; ``B`` is the
    horizontal right-hand normal ``d × e_z``, so ``N`` points up in level flight and ``kappa > 0``
    while the path bends upward.
    """

    _params_define_curve = True

    def __init__(
        self,
        speed: float,
        height: float,
        altitude: float,
        t_start: float,
        t_transition: float,
        heading: float,
    ) -> None:
        _positive("climb", "speed", speed)
        _positive("climb", "t_transition", t_transition)
        self.name = "climb"
        self.params = {
            "speed": speed,
            "height": height,
            "altitude": altitude,
            "t_start": t_start,
            "t_transition": t_transition,
            "heading": heading,
        }
        psi = math.radians(heading)
        self._d = (math.cos(psi), math.sin(psi), 0.0)
        self._b0 = (self._d[1], -self._d[0], 0.0)
        self._V, self._h, self._z = speed, height, altitude
        self._ts, self._Tt = t_start, t_transition
        self._te = t_start + t_transition
        self.duration = max(self._te + max(t_start, 0.0), t_transition)
        self._tscale = t_transition / 32.0
        self._arc = ArcTable(
            lambda ts: np.linalg.norm(self._kin_many(ts)[1], axis=1), self._ts, self._te, 1024
        )

    def _kin1(self, t: float):
        V, h, Tt = self._V, self._h, self._Tt
        dx, dy, _ = self._d
        s0, s1, s2, s3 = _septic((t - self._ts) / Tt)
        return (
            (V * t * dx, V * t * dy, self._z + h * s0),
            (V * dx, V * dy, h * s1 / Tt),
            (0.0, 0.0, h * s2 / Tt**2),
            (0.0, 0.0, h * s3 / Tt**3),
        )

    def _kin_many(self, ts: np.ndarray):
        V, h, Tt = self._V, self._h, self._Tt
        dx, dy, _ = self._d
        s0, s1, s2, s3 = _septic_many((ts - self._ts) / Tt)
        z, o = np.zeros_like(ts), np.ones_like(ts)
        return (
            np.stack((V * ts * dx, V * ts * dy, self._z + h * s0), axis=1),
            np.stack((V * dx * o, V * dy * o, h * s1 / Tt), axis=1),
            np.stack((z, z, h * s2 / Tt**2), axis=1),
            np.stack((z, z, h * s3 / Tt**3), axis=1),
        )

    def _s1(self, t: float) -> float:
        if t <= self._ts:
            return self._V * t
        if t >= self._te:
            return self._V * self._ts + self._arc.total + self._V * (t - self._te)
        return self._V * self._ts + self._arc(t)

    def _s_many(self, ts: np.ndarray) -> np.ndarray:
        mid = self._V * self._ts + self._arc.many(np.clip(ts, self._ts, self._te))
        after = self._V * self._ts + self._arc.total + self._V * (ts - self._te)
        return np.where(ts <= self._ts, self._V * ts, np.where(ts >= self._te, after, mid))

    def _global(self, p: Vec, local=None) -> float:
        return self._axis_global(p, self._d, 0.0, self._V, self._Tt / 64.0, local)

    def _reach_samples(self):
        tm = self._Tt + abs(self._h) / self._V + 1.0
        tx = np.linspace(self._ts - tm, self._te + tm, 600)
        ty = np.linspace(self._ts - 2 * tm, self._te + 2 * tm, 1200)
        cap = self._V * tm / 2.0
        if self._h != 0.0:
            cap = min(cap, (self._V * tm) ** 2 / (2.0 * abs(self._h)))
        else:
            cap = math.inf
        return tx, ty, cap


class Helix(CurveReference, _AxisSearch):
    """Helix ``(r cos ωt, r sin ωt, altitude + c ω t)``: pitch ``2π c``, Frenet frame.

    Closed forms: ``κ = r / (r² + c²)``, ``τ = c / (r² + c²)``, ``|v| = ω √(r² + c²)``.
    """

    _params_define_curve = True

    def __init__(self, radius: float, c: float, omega: float, altitude: float) -> None:
        _positive("helix", "radius", radius)
        _positive("helix", "omega", omega)
        self.name = "helix"
        self.params = {"radius": radius, "c": c, "omega": omega, "altitude": altitude}
        self._r, self._c, self._w, self._z = radius, c, omega, altitude
        self._sp = omega * math.hypot(radius, c)
        P = TWO_PI / omega
        self.duration = P
        self._tscale = P / 64.0
        if c == 0.0:
            self._period = P
            self._table_t = np.linspace(0.0, P, 512, endpoint=False)
            self._table_p = self._kin_many(self._table_t)[0]
            self._table_gap = table_gap(np.vstack((self._table_p, self._table_p[:1])))

    def _kin1(self, t: float):
        r, c, w = self._r, self._c, self._w
        sn, cs = math.sin(w * t), math.cos(w * t)
        return (
            (r * cs, r * sn, self._z + c * w * t),
            (-r * w * sn, r * w * cs, c * w),
            (-r * w * w * cs, -r * w * w * sn, 0.0),
            (r * w**3 * sn, -r * w**3 * cs, 0.0),
        )

    def _kin_many(self, ts: np.ndarray):
        r, c, w = self._r, self._c, self._w
        sn, cs = np.sin(w * ts), np.cos(w * ts)
        z, o = np.zeros_like(ts), np.ones_like(ts)
        return (
            np.stack((r * cs, r * sn, self._z + c * w * ts), axis=1),
            np.stack((-r * w * sn, r * w * cs, c * w * o), axis=1),
            np.stack((-r * w * w * cs, -r * w * w * sn, z), axis=1),
            np.stack((r * w**3 * sn, -r * w**3 * cs, z), axis=1),
        )

    def _s1(self, t: float) -> float:
        return self._sp * t

    def _s_many(self, ts: np.ndarray) -> np.ndarray:
        return self._sp * ts

    def _frame1(self, t: float, v: Vec, a: Vec, j: Vec) -> tuple:
        return frame_frenet(v, a, j)

    def _frame_many(self, ts, v, a, j) -> tuple:
        return frame_frenet_many(v, a, j)

    def _global(self, p: Vec, local=None) -> float:
        if self._period is not None:
            return self._best_of_table(p, self._table_t, self._table_p, local, self._table_gap)
        return self._axis_global(
            p, (0.0, 0.0, 1.0), self._z, self._c * self._w, self.duration / 200.0, local
        )

    def _reach_samples(self):
        P = self.duration
        if self._period is not None:
            ts = np.linspace(0.0, P, 400, endpoint=False)
            return ts, ts, math.inf
        return (
            np.linspace(0.0, P, 400, endpoint=False),
            np.linspace(-P, 2 * P, 1200),
            math.pi * abs(self._c),
        )


class _FixedFrameLine(Reference):
    """A straight path ``p0 + σ(t) d`` with a constant frame (``κ = τ = 0``, ``ω = 0``).

    ``s = σ(t)`` is the signed coordinate along ``d``; ``ds = σ'(t)`` may change sign.
    """

    def _setup_line(self, p0: Vec, d: Vec) -> None:
        self._p0, self._d = p0, d
        self._n, self._bn = horizontal_frame(d)

    @abstractmethod
    def _law1(self, t: float) -> tuple[float, float, float, float]: ...

    @abstractmethod
    def _law_many(self, ts: np.ndarray) -> tuple[np.ndarray, ...]: ...

    @abstractmethod
    def _time_of(self, sigma: float, t_hint: float | None) -> float: ...

    _range: tuple[float, float] = (-math.inf, math.inf)

    def sample(self, t: float) -> RefSample:
        """Return the reference and its (constant) frame at time ``t`` [s]."""
        t = self._check_t(t)
        s0, s1, s2, s3 = self._law1(t)
        (px, py, pz), d = self._p0, self._d
        frame = (d, self._n, self._bn, 0.0, 0.0, 0.0, (0.0, 0.0, 0.0), abs(s1))
        return make_sample(
            t,
            s0,
            (px + s0 * d[0], py + s0 * d[1], pz + s0 * d[2]),
            (s1 * d[0], s1 * d[1], s1 * d[2]),
            (s2 * d[0], s2 * d[1], s2 * d[2]),
            (s3 * d[0], s3 * d[1], s3 * d[2]),
            frame,
            ds=s1,
        )

    def sample_many(self, ts: np.ndarray) -> dict[str, np.ndarray]:
        """Vectorised :meth:`sample` (see :meth:`Reference.sample_many`)."""
        ts = self._check_ts(ts)
        s0, s1, s2, s3 = self._law_many(ts)
        d = np.asarray(self._d)
        n = len(ts)
        z = np.zeros(n)
        frame = (
            np.tile(d, (n, 1)),
            np.tile(self._n, (n, 1)),
            np.tile(self._bn, (n, 1)),
            z,
            z,
            z,
            np.zeros((n, 3)),
            np.abs(s1),
        )
        p = np.asarray(self._p0) + s0[:, None] * d
        return many_dict(ts, s0, p, s1[:, None] * d, s2[:, None] * d, s3[:, None] * d, frame, ds=s1)

    def project(self, p: np.ndarray, t_hint: float | None = None) -> Projection:
        """Nearest point of the line (segment) to ``p``, in closed form."""
        q = check_point("p", p)
        hint = None if t_hint is None else check_float("t_hint", t_hint)
        w = (q[0] - self._p0[0], q[1] - self._p0[1], q[2] - self._p0[2])
        sigma = w[0] * self._d[0] + w[1] * self._d[1] + w[2] * self._d[2]
        sigma = min(max(sigma, self._range[0]), self._range[1])
        return self._projection_at(q, self._time_of(sigma, hint))


class Line(_FixedFrameLine):
    """Straight flight at ``speed`` from ``(x0, y0, altitude)`` along ``heading``/``climb``.

    ``d = (cos γ cos ψ, cos γ sin ψ, sin γ)``; ``N`` is horizontal to the left, ``B = T × N``.
    """

    def __init__(
        self, speed: float, heading: float, climb: float, x0: float, y0: float, altitude: float
    ) -> None:
        _positive("line", "speed", speed)
        if not -90.0 <= climb <= 90.0:
            raise PathError(f"line: climb must be in [-90, 90] degrees, got {climb}")
        self.name = "line"
        self.params = {
            "speed": speed,
            "heading": heading,
            "climb": climb,
            "x0": x0,
            "y0": y0,
            "altitude": altitude,
        }
        self.duration = None
        psi, gam = math.radians(heading), math.radians(climb)
        d = (math.cos(gam) * math.cos(psi), math.cos(gam) * math.sin(psi), math.sin(gam))
        self._setup_line((x0, y0, altitude), d)
        self._V = speed

    def _law1(self, t: float):
        return self._V * t, self._V, 0.0, 0.0

    def _law_many(self, ts: np.ndarray):
        z = np.zeros_like(ts)
        return self._V * ts, self._V + z, z, z

    def _time_of(self, sigma: float, t_hint: float | None) -> float:
        return sigma / self._V


class BackAndForth(_FixedFrameLine):
    """The literal sinusoid with ``v_f = 0``: ``x = A sin(ω t)`` on the line ``y = 0, z = h``.

    The speed vanishes at the reversals, so the frame is that of the path's geometry, the
    segment ``[-A, A] × {0} × {h}``: ``T = +e_x`` always (the motion is ``ds = A ω cos ω t`` along
    it, of either sign), ``N = e_y``, ``B = e_z``; ``s = x`` is the signed coordinate.
    """

    def __init__(self, A: float, omega: float, altitude: float) -> None:
        _positive("sinusoid", "A", A)
        _positive("sinusoid", "omega", omega)
        self.name = "sinusoid"
        self.params = {"A": A, "omega": omega, "v_f": 0.0, "altitude": altitude}
        self._A, self._w = A, omega
        self.duration = TWO_PI / omega
        self._range = (-A, A)
        self._setup_line((0.0, 0.0, altitude), (1.0, 0.0, 0.0))

    def _law1(self, t: float):
        A, w = self._A, self._w
        sn, cs = math.sin(w * t), math.cos(w * t)
        return A * sn, A * w * cs, -A * w * w * sn, -A * w**3 * cs

    def _law_many(self, ts: np.ndarray):
        A, w = self._A, self._w
        sn, cs = np.sin(w * ts), np.cos(w * ts)
        return A * sn, A * w * cs, -A * w * w * sn, -A * w**3 * cs

    def _time_of(self, sigma: float, t_hint: float | None) -> float:
        P = self.duration
        u = math.asin(max(-1.0, min(1.0, sigma / self._A)))
        cands = (u / self._w, (math.pi - u) / self._w)
        if t_hint is None:
            return min(c % P for c in cands)
        shifted = [c + P * round((t_hint - c) / P) for c in cands]
        return min(shifted, key=lambda c: abs(c - t_hint))
