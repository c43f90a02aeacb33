"""The all-groups fast step (``H`` picks states, contiguous groups) against independent code.

The reference is a covariance-form Kalman filter with the Sage–Husa residual-form update of
``R`` written from the formulas of :mod:`fsigc.estimation.srkf` (no square roots, no QR), and a
re-derivation of the GNSS sensor's documented random-draw order.
"""

import numpy as np
import pytest

from fsigc.estimation import GnssSensor, SquareRootKalmanFilter, make_uav_filter


class SageHusaReference:
    """Covariance-form KF, joint update of the present groups, then R_g ← (1−d)R_g + d(…)."""

    def __init__(self, a, b, h, q, r, x0, p0, groups, forgetting, r_floor):
        self.a, self.b, self.h, self.q = a, b, h, q
        self.x, self.p, self.r = x0.astype(float), p0.astype(float), r.astype(float)
        self.groups = [np.asarray(g) for g in groups]
        self.floor = [r_floor * r[np.ix_(g, g)] for g in self.groups]
        self.count = [0] * len(groups)
        self.bf = forgetting

    def step(self, z, u):
        self.x = self.a @ self.x + self.b @ u
        self.p = self.a @ self.p @ self.a.T + self.q
        present = [j for j, g in enumerate(self.groups) if np.isfinite(z[g]).all()]
        if not present:
            return np.full(len(self.groups), np.nan)
        rows = np.concatenate([self.groups[j] for j in present])
        h, r = self.h[rows], self.r[np.ix_(rows, rows)]
        s = h @ self.p @ h.T + r
        nu = z[rows] - h @ self.x
        gain = np.linalg.solve(s, h @ self.p).T
        self.x = self.x + gain @ nu
        i_kh = np.eye(self.x.size) - gain @ h
        self.p = i_kh @ self.p @ i_kh.T + gain @ r @ gain.T
        nis = np.full(len(self.groups), np.nan)
        nis[present[0]] = nu[: self.groups[present[0]].size] @ np.linalg.solve(
            s[: self.groups[present[0]].size, : self.groups[present[0]].size],
            nu[: self.groups[present[0]].size],
        )
        for j in present:
            g = self.groups[j]
            d = (1 - self.bf) / (1 - self.bf ** (self.count[j] + 1))
            self.count[j] += 1
            eps = z[g] - self.h[g] @ self.x
            sample = np.outer(eps, eps) + self.h[g] @ self.p @ self.h[g].T + self.floor[j]
            self.r[np.ix_(g, g)] = (1 - d) * self.r[np.ix_(g, g)] + d * sample
        self.total_nis = nu @ np.linalg.solve(s, nu)
        return nis


def _system(rng, n=7, p=2):
    a = rng.normal(size=(n, n))
    a /= 1.05 * np.max(np.abs(np.linalg.eigvals(a)))
    b = rng.normal(size=(n, p))
    g = rng.normal(size=(n, n))
    q = 0.05 * g @ g.T
    h = np.zeros((5, n))
    h[:, 1:6] = np.eye(5)  # picks states 1..5: the fast path applies
    r = np.diag(rng.uniform(0.05, 0.5, size=5))
    r[0, 1] = r[1, 0] = 0.2 * np.sqrt(r[0, 0] * r[1, 1])
    return a, b, h, q, r


@pytest.mark.parametrize("seed", [0, 1])
def test_fast_step_equals_covariance_form_sage_husa(seed):
    rng = np.random.default_rng(seed)
    a, b, h, q, r = _system(rng)
    groups = [[0, 1], [2, 3, 4]]
    x0, p0 = rng.normal(size=7), np.diag(rng.uniform(0.5, 2.0, size=7))
    kw = dict(groups=groups, adaptive=True, forgetting=0.97, r_floor=1e-4)
    f = SquareRootKalmanFilter(a, b, h, q, r, x0, p0, **kw)
    assert f._full_step is not None  # the case under test
    ref = SageHusaReference(a, b, h, q, r, x0, p0, groups, 0.97, 1e-4)
    x_true = np.zeros(7)
    for k in range(800):
        u = rng.normal(size=2)
        x_true = a @ x_true + b @ u + rng.multivariate_normal(np.zeros(7), q)
        z = h @ x_true + rng.normal(size=5) * np.sqrt(2.0 * np.diag(r))  # R is learnt
        if k % 11 == 4:
            z[0:2] = np.nan  # first group absent: the subset path, adapting group 2 only
        res = f.step(z, u)
        nis = ref.step(z, u)
        if k % 11 != 4:
            assert res.nis[0] == pytest.approx(nis[0], rel=1e-8)
            assert res.nis.sum() == pytest.approx(ref.total_nis, rel=1e-8)
            assert res.used.all() and not res.outlier.any()
    np.testing.assert_allclose(f.x, ref.x, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(f.P, ref.p, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(f.R, ref.r, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(f.r_diagonal(), np.diag(ref.r), rtol=1e-8)
    # the learnt R is about twice the initial one (the sensor noise was doubled)
    assert 1.5 < np.mean(np.diag(ref.r) / np.diag(r)) < 2.5


def test_bad_inputs_on_the_fast_path_leave_the_filter_unchanged():
    kf = make_uav_filter(0.01)
    f = kf.filter
    assert f._full_step is not None
    kf.step(np.zeros(6), np.zeros(3))
    x, s, r = f.x, f.S, f.R
    with pytest.raises(ValueError, match="u must be finite"):
        kf.step(np.zeros(6), [0.0, np.nan, 0.0])
    with pytest.raises(ValueError, match="u must be finite"):
        kf.step_state(np.zeros(6), [np.inf, -np.inf, 0.0])  # inf − inf: a NaN sum
    with pytest.raises(ValueError, match="z must be finite or NaN"):
        kf.step([0.0, 0.0, np.inf, 0.0, 0.0, 0.0], np.zeros(3))
    np.testing.assert_array_equal(f.x, x)
    np.testing.assert_array_equal(f.S, s)
    np.testing.assert_array_equal(f.R, r)


def test_finite_input_whose_sum_overflows_is_accepted():
    """The one-sum finiteness check must not reject large finite values."""
    f = SquareRootKalmanFilter(
        np.eye(2), 1e-10 * np.eye(2), np.eye(2), np.eye(2), np.eye(2), np.zeros(2), np.eye(2)
    )
    f.predict([1e308, 1e308])  # the sum overflows to inf, every entry is finite
    np.testing.assert_allclose(f.x, [1e298, 1e298], rtol=1e-12)


def test_step_state_is_step_without_the_diagnostics():
    rng = np.random.default_rng(3)
    a, b = make_uav_filter(0.01, forgetting=0.95), make_uav_filter(0.01, forgetting=0.95)
    for k in range(300):
        z = rng.normal(size=6) * 0.1 + 0.01 * k
        if k % 7 == 0:
            z[rng.integers(6)] = np.nan  # partial groups take the general path
        if k % 50 == 9:
            z[1] += 5.0  # an outlier: the fast result is discarded and redone
        u = rng.normal(size=3)
        est = a.step(z, u)
        x = b.step_state(z, u)
        np.testing.assert_array_equal(np.concatenate((est.p, est.v, est.d)), x)


def test_sensor_draws_follow_the_documented_order():
    """Each call draws 6 normals then 10 uniforms from the generator, whatever is due."""
    seed, dt = 5, 0.01
    s = GnssSensor(pos_std=0.3, vel_std=0.2, pos_rate_hz=10.0, outlier_prob=0.1, rng=seed)
    rng = np.random.default_rng(seed)
    p, v = np.array([1.0, -2.0, 3.0]), np.array([0.1, 0.2, -0.3])
    std = np.array([0.3] * 3 + [0.2] * 3)
    for k in range(300):
        z = s.measure(k * dt, p, v)
        noise, draws = rng.standard_normal(6), rng.random(10)
        expect = np.concatenate((p, v)) + std * noise
        for c, rows in enumerate((slice(0, 3), slice(3, 6))):
            if c == 0 and k % 10:
                expect[rows] = np.nan  # position at 10 Hz
            elif draws[2 + c] < 0.1:
                signs = np.where(draws[4 + 3 * c : 7 + 3 * c] < 0.5, -1.0, 1.0)
                expect[rows] += 20.0 * std[rows] * signs
        np.testing.assert_array_equal(z, expect)
