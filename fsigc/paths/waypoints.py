"""Smooth splines through waypoints, re-parametrised by arc length, flown at constant speed.

Construction
------------
1. A cubic spline ``C(u)`` through the waypoints with the chord length as parameter
   (``scipy.interpolate.CubicSpline``; natural ends, or periodic for a closed path).
2. Its arc length ``s(u)`` by 8-point Gauss–Legendre quadrature on a fine subdivision
   (at least 16 pieces per waypoint interval).
3. The quintic interpolating spline ``P(s)`` (``make_interp_spline``, ``k = 5``) through the
   points ``C(u_i)`` at their arc lengths ``s_i``: it passes through every waypoint, has
   continuous jerk and ``|P'(s)| = 1`` to about 1e-7 (the unit-speed re-parametrisation).
4. The timed reference is ``r(t) = P(V t)`` (``V`` the speed); an open path continues along
   straight lines tangent at its ends (for ``t < 0`` and ``t > L / V``), a closed one repeats.

Rejected input
--------------
Besides too few, non-finite, too large (a coordinate beyond ``MAX_COORDINATE`` = 1e6 m) or
repeated points, or a speed beyond ``MAX_PARAMETER`` (1e6): a waypoint where the polygon turns
by more than ``MAX_TURN_DEG`` (170°), i.e. the path goes back on itself, and any sequence whose
chord-length spline nearly stops (``|C'(u)| < MIN_SPLINE_SPEED`` = 0.05, against 1 on a
straight stretch; a symmetric turn by θ gives ``cos(θ/2)``, and strongly uneven spacing can
give a near-cusp between waypoints). At such a point the unit-speed path would turn on the
spot: the tangent flips with unbounded curvature and the nearest-point projection is ill-posed.

Frame
-----
Coplanar waypoints: the planar frame of :mod:`fsigc.paths` (``B`` the plane's normal, pointing
up, or, for a vertical plane, to the right of the initial direction; signed ``κ``, ``τ = 0``).
Collinear waypoints: the constant frame of a ``line``. Otherwise a rotation-minimising (Bishop)
frame: the normal is transported along the path without twist by the double-reflection method
(Wang, Jüttler, Zheng and Liu, ACM TOG 2008) on the fine nodes, starting horizontal to the left
of the initial tangent, and interpolated by the same quintic spline; at evaluation it is
re-orthogonalised against the exact tangent. On a closed path the transported normal does not
return to itself after a lap: the closing angle is spread evenly along the path (a constant
small ``τ``). There ``κ`` and ``k_b`` are the curvature vector's components along ``N`` and
``B``, ``τ`` the frame's actual twist rate (≈ 0), and ``omega`` its exact angular velocity.
"""

from __future__ import annotations

import json
import math
import re
from bisect import bisect_right
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.polynomial.legendre import leggauss

from fsigc.paths.base import (
    MAX_PARAMETER,
    CurveReference,
    PathError,
    RefSample,
    Vec,
    _cross,
    _dot,
    check_float,
    frame_planar,
    frame_planar_many,
    horizontal_frame,
    make_sample,
    many_dict,
    table_gap,
)

if TYPE_CHECKING:
    from scipy.interpolate import CubicSpline

__all__ = ["MAX_COORDINATE", "SplineReference", "load_waypoints", "waypoint_reference"]

_PLANAR_TOL = 1e-9
MAX_TURN_DEG = 170.0
"""Largest turn of the waypoint polygon at a waypoint [deg]; a sharper one is a reversal."""
MIN_SPLINE_SPEED = 0.05
"""Smallest ``|C'(u)|`` of the chord-length spline (1 on a straight stretch) accepted."""
MAX_COORDINATE = 1e6
"""Largest ``|x|``, ``|y|``, ``|z|`` of a waypoint [m] (1000 km: the frame is a local ENU one;
larger finite values would overflow the spline's arithmetic)."""


def _rmf_normals(x: np.ndarray, t: np.ndarray, r0: np.ndarray) -> np.ndarray:
    """Rotation-minimising normals at points ``x`` with unit tangents ``t`` (double reflection)."""
    out = np.empty_like(x)
    out[0] = r0
    xs, ts = x.tolist(), t.tolist()
    r = r0.tolist()
    for i in range(len(xs) - 1):
        v1 = [xs[i + 1][k] - xs[i][k] for k in range(3)]
        c1 = _dot(v1, v1)
        f = 2.0 / c1 * _dot(v1, r)
        r_l = [r[k] - f * v1[k] for k in range(3)]
        f = 2.0 / c1 * _dot(v1, ts[i])
        t_l = [ts[i][k] - f * v1[k] for k in range(3)]
        v2 = [ts[i + 1][k] - t_l[k] for k in range(3)]
        c2 = _dot(v2, v2)
        if c2 > 0.0:
            f = 2.0 / c2 * _dot(v2, r_l)
            r = [r_l[k] - f * v2[k] for k in range(3)]
        else:
            r = r_l
        out[i + 1] = r
    return out


def _check_speed(
    c: CubicSpline,
    u: np.ndarray,
    nodes: np.ndarray,
    speed_u: np.ndarray,
    labels: list[str],
    source: str,
) -> None:
    """Reject a chord-length spline whose speed ``|C'(u)|`` (nominally 1) nearly vanishes.

    There the path has a near-cusp: the unit-speed curve turns on the spot, with unbounded
    curvature and frame rate. ``nodes`` (the quadrature nodes) and the knots ``u`` are checked.
    """
    n = len(labels)
    knot_speed = np.linalg.norm(c(u, 1), axis=1)
    worst_knot = int(np.argmin(knot_speed))
    i_min = int(np.argmin(speed_u))
    if knot_speed[worst_knot] <= speed_u.flat[i_min]:
        if knot_speed[worst_knot] >= MIN_SPLINE_SPEED:
            return
        where = f"at {labels[worst_knot % n]}"
        value = float(knot_speed[worst_knot])
    else:
        value = float(speed_u.flat[i_min])
        if value >= MIN_SPLINE_SPEED:
            return
        u_min = float(nodes.flat[i_min])
        k = min(int(np.searchsorted(u, u_min, side="right")) - 1, len(u) - 2)
        where = f"between {labels[k % n]} and {labels[(k + 1) % n]}"
    raise PathError(
        f"{source}: the spline through the waypoints nearly stops {where} (speed ratio "
        f"{value:.3g} < {MIN_SPLINE_SPEED}): a near-cusp, where the path turns on the spot; "
        "space the waypoints more evenly or add some to round the turn"
    )


class SplineReference(CurveReference):
    """A smooth spline through waypoints, flown at constant speed (see the module notes).

    Raises :class:`~fsigc.paths.base.PathError` when the chord-length spline nearly stops
    (``|C'(u)| < MIN_SPLINE_SPEED``, a near-cusp), naming the waypoint or the interval by
    ``labels`` (default ``"waypoint k"``).
    """

    def __init__(
        self,
        waypoints: np.ndarray,
        speed: float,
        closed: bool,
        source: str,
        labels: list[str] | None = None,
    ) -> None:
        # scipy.interpolate takes ~0.7 s to import: only a waypoint path needs it
        from scipy.interpolate import BSpline, CubicSpline, PPoly, make_interp_spline

        w = np.asarray(waypoints, dtype=float)
        self.name = "waypoints"
        self.params = {"source": source, "speed": speed, "closed": closed, "n": len(w)}
        self._V, self._closed = speed, closed
        n = len(w)
        chord = np.linalg.norm(np.diff(w if not closed else np.vstack((w, w[:1])), axis=0), axis=1)
        u = np.concatenate(([0.0], np.cumsum(chord)))
        if closed:
            c = CubicSpline(u, np.vstack((w, w[:1])), bc_type="periodic")
        else:
            c = CubicSpline(u, w, bc_type="natural")
        m = max(16, math.ceil(4000 / max(n - 1, 1)))
        uf = np.concatenate(
            [np.linspace(u[k], u[k + 1], m, endpoint=False) for k in range(len(u) - 1)] + [u[-1:]]
        )
        gx, gw = leggauss(8)
        half = 0.5 * np.diff(uf)
        mids = 0.5 * (uf[:-1] + uf[1:])
        nodes = mids[:, None] + half[:, None] * gx[None, :]
        speed_u = np.linalg.norm(c(nodes.ravel(), 1), axis=1).reshape(nodes.shape)
        if labels is None:
            labels = [f"waypoint {k}" for k in range(n)]
        _check_speed(c, u, nodes, speed_u, list(labels), source)
        sf = np.concatenate(([0.0], np.cumsum((speed_u @ gw) * half)))
        xf = c(uf)
        xf[m * np.arange(len(u))] = np.vstack((w, w[:1])) if closed else w
        tf = c(uf, 1)
        tf /= np.linalg.norm(tf, axis=1)[:, None]
        self._L = L = float(sf[-1])
        self._t_end = L / speed
        self.duration = self._t_end

        centred = w - w.mean(axis=0)
        _u, sv, vt = np.linalg.svd(centred, full_matrices=False)
        sv = np.concatenate((sv, np.zeros(3 - len(sv))))
        scale = max(float(sv[0]), 1e-300)
        t0 = tuple(tf[0].tolist())
        if n == 2 or sv[1] <= _PLANAR_TOL * scale:
            self._mode = "planar"
            self._b0 = horizontal_frame(t0)[1]
        elif sv[2] <= _PLANAR_TOL * scale:
            self._mode = "planar"
            nrm = vt[2] / np.linalg.norm(vt[2])
            if abs(nrm[2]) > 1e-9:
                sign = np.sign(nrm[2])
            else:
                right = np.cross(tf[0], (0.0, 0.0, 1.0))
                sign = np.sign(nrm @ right) if np.linalg.norm(right) > 1e-9 else 1.0
                if sign == 0.0:
                    sign = 1.0
            self._b0 = tuple((sign * nrm).tolist())
        else:
            self._mode = "rmf"
        cols = [xf]
        if self._mode == "rmf":
            nf = _rmf_normals(xf, tf, np.asarray(horizontal_frame(t0)[0]))
            if closed:
                # spread the holonomy: rotate about T by -phi * s / L
                phi = math.atan2(float(np.cross(nf[-1], nf[0]) @ tf[0]), float(nf[-1] @ nf[0]))
                ang = phi * sf / L
                bf = np.cross(tf, nf)
                nf = np.cos(ang)[:, None] * nf + np.sin(ang)[:, None] * bf
                nf[-1] = nf[0]
            cols.append(nf)
        y = np.hstack(cols)
        if closed:
            y[-1] = y[0]
        spl = make_interp_spline(sf, y, k=5, bc_type="periodic" if closed else None)
        pieces = [PPoly.from_spline(BSpline(spl.t, spl.c[:, k], spl.k)) for k in range(y.shape[1])]
        x = pieces[0].x
        keep = np.flatnonzero((x[:-1] >= 0.0) & (x[1:] <= L) & (x[1:] > x[:-1]))
        self._brk = np.append(x[keep], L)
        coef = np.stack([pc.c[:, keep] for pc in pieces], axis=2)  # (6, nseg, ncol)
        self._pp = PPoly(coef, self._brk)
        self._dpp = [self._pp.derivative(k) for k in (1, 2, 3)]
        self._brk_list = self._brk.tolist()
        self._coef = [
            [tuple(coef[:, i, k].tolist()) for k in range(coef.shape[2])] for i in range(len(keep))
        ]
        self._ncol = y.shape[1]
        ends = self._pp(np.array([0.0, L]))
        d_ends = self._dpp[0](np.array([0.0, L]))
        self._p_ends = ends[:, :3]
        self._t_ends = d_ends[:, :3] / np.linalg.norm(d_ends[:, :3], axis=1)[:, None]
        if self._mode == "rmf":
            ne = ends[:, 3:6] - np.sum(ends[:, 3:6] * self._t_ends, axis=1)[:, None] * self._t_ends
            self._n_ends = ne / np.linalg.norm(ne, axis=1)[:, None]
        self._u_knots_s = sf[m * np.arange(len(u))]
        self.waypoint_times = self._u_knots_s[:n] / speed
        self._period = self._t_end if closed else None
        self._tscale = max(float(np.min(np.diff(self._u_knots_s))) / speed / 2.0, 1e-6)
        nt = max(1024, 8 * n)
        if closed:
            self._table_t = np.linspace(0.0, self._t_end, nt, endpoint=False)
        else:
            self._table_t = np.linspace(0.0, self._t_end, nt)
        self._table_p = self._pp(self._table_t * speed)[:, :3]
        self._table_gap = table_gap(
            np.vstack((self._table_p, self._table_p[:1])) if closed else self._table_p
        )

    # -- evaluation of the piecewise polynomial

    def _eval1(self, s: float) -> tuple[list[float], list[float], list[float], list[float]]:
        i = min(max(bisect_right(self._brk_list, s) - 1, 0), len(self._coef) - 1)
        x = s - self._brk_list[i]
        p, d1, d2, d3 = [], [], [], []
        for c0, c1, c2, c3, c4, c5 in self._coef[i]:
            p.append((((((c0 * x + c1) * x + c2) * x + c3) * x + c4) * x) + c5)
            d1.append((((5.0 * c0 * x + 4.0 * c1) * x + 3.0 * c2) * x + 2.0 * c3) * x + c4)
            d2.append(((20.0 * c0 * x + 12.0 * c1) * x + 6.0 * c2) * x + 2.0 * c3)
            d3.append((60.0 * c0 * x + 24.0 * c1) * x + 6.0 * c2)
        return p, d1, d2, d3

    def _wrap(self, t: float) -> float:
        s = self._V * t
        if self._closed:
            s -= self._L * math.floor(s / self._L)
        return s

    def _kin1(self, t: float):
        return self._state1(t)[:4]

    def _state1(self, t: float):
        """``(p, v, a, j, extra)`` with ``extra = (s, P', P'', Ñ, Ñ')`` or ``None`` outside."""
        V, s = self._V, self._wrap(t)
        if not self._closed and (s < 0.0 or s > self._L):
            k = 0 if s < 0.0 else 1
            e = self._p_ends[k].tolist()
            d = self._t_ends[k].tolist()
            ds = s - (0.0 if k == 0 else self._L)
            p = (e[0] + ds * d[0], e[1] + ds * d[1], e[2] + ds * d[2])
            return p, (V * d[0], V * d[1], V * d[2]), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), k
        q, d1, d2, d3 = self._eval1(s)
        v2, v3 = V * V, V * V * V
        return (
            (q[0], q[1], q[2]),
            (V * d1[0], V * d1[1], V * d1[2]),
            (v2 * d2[0], v2 * d2[1], v2 * d2[2]),
            (v3 * d3[0], v3 * d3[1], v3 * d3[2]),
            (q, d1, d2),
        )

    def _rmf_frame1(self, v: Vec, extra: Any) -> tuple:
        sp = math.sqrt(_dot(v, v))
        if isinstance(extra, int):  # straight extension beyond an end
            t = tuple(self._t_ends[extra].tolist())
            n = tuple(self._n_ends[extra].tolist())
            return t, n, _cross(t, n), 0.0, 0.0, 0.0, (0.0, 0.0, 0.0), sp
        q, d1, d2 = extra
        pn = math.sqrt(d1[0] ** 2 + d1[1] ** 2 + d1[2] ** 2)
        t = (d1[0] / pn, d1[1] / pn, d1[2] / pn)
        tp = (d2[0], d2[1], d2[2])
        c = _dot(tp, t)
        tp = ((tp[0] - c * t[0]) / pn, (tp[1] - c * t[1]) / pn, (tp[2] - c * t[2]) / pn)
        nt, ntp = (q[3], q[4], q[5]), (d1[3], d1[4], d1[5])
        c = _dot(nt, t)
        qv = (nt[0] - c * t[0], nt[1] - c * t[1], nt[2] - c * t[2])
        qn = math.sqrt(_dot(qv, qv))
        n = (qv[0] / qn, qv[1] / qn, qv[2] / qn)
        b = _cross(t, n)
        twist = (_dot(ntp, b) - c * _dot(tp, b)) / qn
        kn, kb = _dot(tp, n), _dot(tp, b)
        V = self._V
        w = (
            V * (twist * t[0] - kb * n[0] + kn * b[0]),
            V * (twist * t[1] - kb * n[1] + kn * b[1]),
            V * (twist * t[2] - kb * n[2] + kn * b[2]),
        )
        return t, n, b, kn / pn, twist / pn, kb / pn, w, sp

    def _frame1(self, t: float, v: Vec, a: Vec, j: Vec) -> tuple:
        if self._mode == "planar":
            return frame_planar(v, a, self._b0)
        return self._rmf_frame1(v, self._state1(t)[4])

    def sample(self, t: float) -> RefSample:
        """Return the reference and its frame at time ``t`` [s]."""
        t = self._check_t(t)
        p, v, a, j, extra = self._state1(t)
        if self._mode == "planar":
            frame = frame_planar(v, a, self._b0)
        else:
            frame = self._rmf_frame1(v, extra)
        return make_sample(t, self._V * t, p, v, a, j, frame)

    # -- vectorised

    def _eval_many(self, ts: np.ndarray):
        s = self._V * ts
        if self._closed:
            s = s - self._L * np.floor(s / self._L)
        sc = np.clip(s, 0.0, self._L)
        vals = [self._pp(sc)] + [d(sc) for d in self._dpp]
        lo, hi = s < 0.0, s > self._L
        for mask, k, s0 in ((lo, 0, 0.0), (hi, 1, self._L)):
            if np.any(mask):
                ds = (s[mask] - s0)[:, None]
                vals[0][mask, :3] = self._p_ends[k] + ds * self._t_ends[k]
                vals[1][mask, :3] = self._t_ends[k]
                vals[2][mask] = 0.0
                vals[3][mask] = 0.0
                if self._mode == "rmf":
                    vals[0][mask, 3:] = self._n_ends[k]
                    vals[1][mask, 3:] = 0.0
        return vals

    def _kin_many(self, ts: np.ndarray):
        q, d1, d2, d3 = self._eval_many(ts)
        V = self._V
        return q[:, :3], V * d1[:, :3], V**2 * d2[:, :3], V**3 * d3[:, :3]

    def _frame_many(self, ts, v, a, j) -> tuple:
        if self._mode == "planar":
            return frame_planar_many(v, a, np.asarray(self._b0))
        q, d1, d2, _d3 = self._eval_many(ts)
        sp = np.linalg.norm(v, axis=1)
        pn = np.linalg.norm(d1[:, :3], axis=1)
        t = d1[:, :3] / pn[:, None]
        tp = d2[:, :3] - np.sum(d2[:, :3] * t, axis=1)[:, None] * t
        tp /= pn[:, None]
        nt, ntp = q[:, 3:], d1[:, 3:]
        c = np.sum(nt * t, axis=1)
        qv = nt - c[:, None] * t
        qn = np.linalg.norm(qv, axis=1)
        n = qv / qn[:, None]
        b = np.cross(t, n)
        twist = (np.sum(ntp * b, axis=1) - c * np.sum(tp * b, axis=1)) / qn
        kn, kb = np.sum(tp * n, axis=1), np.sum(tp * b, axis=1)
        w = self._V * (twist[:, None] * t - kb[:, None] * n + kn[:, None] * b)
        return t, n, b, kn / pn, twist / pn, kb / pn, w, sp

    def _s1(self, t: float) -> float:
        return self._V * t

    def _s_many(self, ts: np.ndarray) -> np.ndarray:
        return self._V * ts

    def sample_many(self, ts: np.ndarray) -> dict[str, np.ndarray]:
        """Vectorised :meth:`sample` (see :meth:`Reference.sample_many`)."""
        ts = self._check_ts(ts)
        p, v, a, j = self._kin_many(ts)
        return many_dict(ts, self._V * ts, p, v, a, j, self._frame_many(ts, v, a, j))

    # -- projection

    def _global(self, p: Vec, local=None) -> float:
        t = self._best_of_table(p, self._table_t, self._table_p, local, self._table_gap)
        if self._closed:
            return t
        best_t, best_d = t, self._dist2(p, t)
        for k, t_edge in ((0, 0.0), (1, self._t_end)):
            e, d = self._p_ends[k], self._t_ends[k]
            along = float((np.asarray(p) - e) @ d)
            if (k == 0 and along < 0.0) or (k == 1 and along > 0.0):
                tr = t_edge + along / self._V
                dr = self._dist2(p, tr)
                if dr < best_d:
                    best_t, best_d = tr, dr
        return best_t

    def _ray_dist2(self, p: Vec, k: int) -> float:
        """Squared distance from ``p`` to the straight extension beyond end ``k`` (inf if the
        nearest point of that ray is its base, a point of the spline itself)."""
        e, d = self._p_ends[k].tolist(), self._t_ends[k].tolist()
        w = (p[0] - e[0], p[1] - e[1], p[2] - e[2])
        along = _dot(w, d)
        if (k == 0 and along >= 0.0) or (k == 1 and along <= 0.0):
            return math.inf
        return _dot(w, w) - along * along

    def _certified(self, p: Vec, t: float, d2: float) -> bool:
        """The reach is that of the spline proper; its straight extensions are checked apart."""
        if self._closed:
            return super()._certified(p, t, d2)
        return (
            0.0 <= t <= self._t_end
            and super()._certified(p, t, d2)
            and self._ray_dist2(p, 0) >= d2
            and self._ray_dist2(p, 1) >= d2
        )

    def _reach_samples(self):
        n = min(4000, max(800, 8 * self.params["n"]))
        ts = np.linspace(0.0, self._t_end, n, endpoint=not self._closed)
        return ts, ts, math.inf


# ----------------------------------------------------------------------------------------------
# Input


def _validate(
    points: list[tuple[float, float, float]],
    labels: list[str],
    speed: float,
    closed: bool,
    source: str,
) -> tuple[np.ndarray, list[str]]:
    """Check the waypoints (count, finiteness, repeats, reversals); return them as (n, 3)."""
    if not speed > 0.0:
        raise PathError(f"{source}: speed must be > 0, got {speed}")
    if speed > MAX_PARAMETER:
        raise PathError(f"{source}: speed must be at most {MAX_PARAMETER:g} m/s, got {speed}")
    w = np.asarray(points, dtype=float).reshape(-1, 3)
    for k, row in enumerate(w):
        if not np.all(np.isfinite(row)):
            raise PathError(
                f"{source}: {labels[k]}: waypoint coordinates must be finite, got {row}"
            )
        if np.any(np.abs(row) > MAX_COORDINATE):
            raise PathError(
                f"{source}: {labels[k]}: waypoint coordinates must be at most "
                f"{MAX_COORDINATE:g} m in magnitude, got {row}"
            )
    if closed and len(w) >= 2 and np.array_equal(w[0], w[-1]):
        w, labels = w[:-1], labels[:-1]
    need = 3 if closed else 2
    if len(w) < need:
        kind = "a closed path" if closed else "a path"
        raise PathError(f"{source}: {kind} needs at least {need} waypoints, got {len(w)}")
    scale = 1.0 + float(np.max(np.abs(w)))
    gaps = np.linalg.norm(np.diff(w, axis=0), axis=1)
    for k in np.flatnonzero(gaps <= 1e-12 * scale).tolist():
        raise PathError(
            f"{source}: {labels[k + 1]} repeats the previous waypoint ({labels[k]}): {w[k]}"
        )
    ring = np.vstack((w, w[:1])) if closed else w
    d = np.diff(ring, axis=0)
    d /= np.linalg.norm(d, axis=1)[:, None]
    if closed:
        d = np.vstack((d[-1:], d))  # the turn at waypoint 0 comes from the closing leg
        at = range(len(w))
    else:
        at = range(1, len(w) - 1)
    cos_turn = np.clip(np.sum(d[:-1] * d[1:], axis=1), -1.0, 1.0)
    for k, c in zip(at, cos_turn.tolist(), strict=True):
        turn = math.degrees(math.acos(c))
        if turn > MAX_TURN_DEG:
            raise PathError(
                f"{source}: the path reverses at {labels[k]} {w[k]} (turn of {turn:.1f} deg > "
                f"{MAX_TURN_DEG:g} deg): the spline would stop there; add waypoints to round the "
                "turn or fly it as two paths"
            )
    return w, labels


def waypoint_reference(
    waypoints: Any, speed: float = 5.0, closed: bool = False, source: str = "waypoints"
) -> SplineReference:
    """Build the spline reference through an array of waypoints.

    Parameters
    ----------
    waypoints : array_like
        Points [m], shape (n, 3), n >= 2 (>= 3 distinct if ``closed``).
    speed : float
        Constant speed along the path [m/s], > 0.
    closed : bool
        Close the path (periodic spline); a last waypoint equal to the first is dropped.
    source : str
        Name used in error messages and ``params``.

    Returns
    -------
    SplineReference

    Raises
    ------
    PathError
        Too few, non-finite or repeated (consecutive duplicate) waypoints, a reversal (a
        turn of the waypoint polygon over ``MAX_TURN_DEG`` = 170°) or another near-cusp of the
        spline (see the module notes), or bad speed.
    """
    speed = check_float(f"{source}: speed", speed)
    try:
        arr = np.asarray(waypoints, dtype=float)
    except (TypeError, ValueError):
        raise PathError(f"{source}: waypoints must be numbers of shape (n, 3)") from None
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise PathError(f"{source}: waypoints must have shape (n, 3), got {arr.shape}")
    labels = [f"waypoint {k}" for k in range(len(arr))]
    w, labels = _validate([tuple(r) for r in arr.tolist()], labels, speed, bool(closed), source)
    return SplineReference(w, speed, bool(closed), source, labels)


_SPLIT = re.compile(r"[,;\s]+")


def _read_csv(path: Path) -> tuple[list, list[str]]:
    points, labels = [], []
    header_allowed = True
    for lineno, raw in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        fields = [f for f in _SPLIT.split(line) if f]
        try:
            values = [float(f) for f in fields]
        except ValueError:
            if header_allowed:
                header_allowed = False
                continue
            raise PathError(
                f"{path}:{lineno}: expected three numbers x, y, z, got {line!r}"
            ) from None
        header_allowed = False
        if len(values) != 3:
            raise PathError(f"{path}:{lineno}: expected three numbers x, y, z, got {line!r}")
        if not all(math.isfinite(x) for x in values):
            raise PathError(f"{path}:{lineno}: waypoint coordinates must be finite, got {line!r}")
        points.append(tuple(values))
        labels.append(f"line {lineno}")
    return points, labels


def _read_json(path: Path) -> tuple[list, list[str], dict[str, Any]]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise PathError(f"{path}:{exc.lineno}: invalid JSON: {exc.msg}") from None
    options: dict[str, Any] = {}
    if isinstance(data, dict):
        unknown = sorted(set(data) - {"waypoints", "speed", "closed"})
        if unknown:
            raise PathError(
                f"{path}: unknown key {unknown[0]!r} (expected waypoints, speed, closed)"
            )
        if "waypoints" not in data:
            raise PathError(f"{path}: missing key 'waypoints'")
        if "speed" in data:
            options["speed"] = check_float(f"{path}: speed", data["speed"])
        if "closed" in data:
            if not isinstance(data["closed"], bool):
                raise PathError(f"{path}: closed must be true or false, got {data['closed']!r}")
            options["closed"] = data["closed"]
        data = data["waypoints"]
    if not isinstance(data, list):
        raise PathError(f"{path}: waypoints must be a list of [x, y, z]")
    points, labels = [], []
    for k, item in enumerate(data):
        label = f"waypoints[{k}]"
        if (
            not isinstance(item, list)
            or len(item) != 3
            or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in item)
        ):
            raise PathError(f"{path}: {label}: expected three numbers [x, y, z], got {item!r}")
        if not all(math.isfinite(x) for x in item):
            raise PathError(f"{path}: {label}: waypoint coordinates must be finite, got {item}")
        points.append(tuple(float(x) for x in item))
        labels.append(label)
    return points, labels, options


def load_waypoints(
    path: str | Path, speed: float | None = None, closed: bool | None = None
) -> SplineReference:
    """Read waypoints from a file and return the spline reference through them.

    Parameters
    ----------
    path : str or pathlib.Path
        ``.csv`` (one ``x, y, z`` per line; commas, semicolons or blanks; an optional header
        line; blank lines and ``#`` comments skipped) or ``.json`` (``[[x, y, z], ...]`` or
        ``{"waypoints": [...], "speed": ..., "closed": ...}``).
    speed : float, optional
        Constant speed [m/s]; default the file's ``speed`` (JSON) or 5.0.
    closed : bool, optional
        Closed path; default the file's ``closed`` (JSON) or ``False``.

    Returns
    -------
    SplineReference

    Raises
    ------
    PathError
        Missing, unreadable (a directory, no permission, not UTF-8 text) or malformed file
        (naming the line or entry), too few, non-finite, too large or repeated waypoints, a
        reversal or near-cusp (naming the line or entry), bad speed.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in (".csv", ".json"):
        raise PathError(f"{p}: waypoint files must end in .csv or .json")
    if p.is_dir():
        raise PathError(f"{p}: a directory, not a waypoint file")
    if not p.is_file():
        raise PathError(f"{p}: no such waypoint file")
    options: dict[str, Any] = {}
    try:
        if suffix == ".csv":
            points, labels = _read_csv(p)
        else:
            points, labels, options = _read_json(p)
    except UnicodeDecodeError as exc:
        raise PathError(f"{p}: not a text file (UTF-8): {exc.reason} at byte {exc.start}") from None
    except OSError as exc:
        raise PathError(f"{p}: cannot read the waypoint file: {exc.strerror or exc}") from None
    sp = check_float(f"{p}: speed", speed) if speed is not None else options.get("speed", 5.0)
    cl = bool(closed) if closed is not None else options.get("closed", False)
    w, labels = _validate(points, labels, sp, cl, str(p))
    return SplineReference(w, sp, cl, str(p), labels)
