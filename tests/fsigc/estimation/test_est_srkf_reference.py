"""The robust adaptive filter step by step against a covariance-form reference.

``ReferenceFilter`` is a plain Kalman filter on ``P`` (not a factor), written from the
filter's documented settings (``fsigc.estimation.srkf`` module notes) without any of its
helpers:

* groups are updated one after the other, each with only its finite entries;
* ``d² = νᵀ (H P Hᵀ + R)⁻¹ ν`` is tested against ``χ²_{1-α}(n_f)``; a flagged sample is
  either dropped (``"reject"``) or used with ``R`` scaled by ``λ = d² / χ²_{1-α}``
  (``"inflate"``), and feeds no adaptation;
* the sample that follows ``max_consecutive_outliers`` flagged samples of a group (missing
  samples of the group do not break the run) is used after ``P ← λ P``, with ``R`` unscaled;
* after all groups, each complete and accepted group adapts
  ``R ← (1 − d) R + d (ε εᵀ + H P⁺ Hᵀ + r_floor R₀)`` with ``d = (1 − b) / (1 − b^{k+1})``.

The square-root filter carries ``S`` with ``P = S Sᵀ`` and ``R = S_r S_rᵀ``, so scaling ``P``
or ``R`` by ``λ`` means scaling the factor by ``√λ``: a factor scaled by ``λ`` scales the
covariance by ``λ²``, which these tests tell apart at every step.
"""

import numpy as np
import pytest
import scipy.stats

from fsigc.estimation import SquareRootKalmanFilter, make_uav_filter

TOL = 1e-10


class ReferenceFilter:
    """Covariance-form Sage–Husa robust Kalman filter (Joseph update)."""

    def __init__(
        self,
        a,
        b,
        h,
        q,
        r,
        x0,
        p0,
        *,
        groups,
        adaptive=False,
        forgetting=0.99,
        robust=None,
        significance=1e-3,
        max_consecutive_outliers=10,
        r_floor=1e-6,
    ):
        self.a, self.b, self.h, self.q = a, b, h, q
        self.x, self.p = np.array(x0, dtype=float), np.array(p0, dtype=float)
        self.groups = [np.asarray(g) for g in groups]
        self.r = [r[np.ix_(g, g)].copy() for g in self.groups]
        self.floor = [r_floor * rg for rg in self.r]
        self.adaptive, self.forget, self.robust = adaptive, forgetting, robust
        self.alpha, self.limit = significance, max_consecutive_outliers
        self.n_adapted = [0] * len(self.groups)
        self.run = [0] * len(self.groups)
        self.lambdas = []  # λ of every flagged sample

    @property
    def R(self):
        m = self.h.shape[0]
        out = np.zeros((m, m))
        for g, rg in zip(self.groups, self.r, strict=True):
            out[np.ix_(g, g)] = rg
        return out

    def _kalman(self, h, r, z):
        s = h @ self.p @ h.T + r
        k = np.linalg.solve(s, h @ self.p).T
        self.x = self.x + k @ (z - h @ self.x)
        i_kh = np.eye(self.x.size) - k @ h
        self.p = i_kh @ self.p @ i_kh.T + k @ r @ k.T

    def step(self, z, u):
        """Predict with ``u``, update with ``z``; return ``(used, outlier, nis, reset)``."""
        self.x = self.a @ self.x + (0.0 if self.b is None else self.b @ u)
        self.p = self.a @ self.p @ self.a.T + self.q
        m, ng = self.h.shape[0], len(self.groups)
        used, outlier = np.zeros(m, dtype=bool), np.zeros(m, dtype=bool)
        nis, reset = np.full(ng, np.nan), np.zeros(ng, dtype=bool)
        learn = []
        for j, g in enumerate(self.groups):
            fin = np.isfinite(z[g])
            if not fin.any():
                continue
            idx = g[fin]
            h, r, zf = self.h[idx], self.r[j][np.ix_(fin, fin)], z[idx]
            nu = zf - h @ self.x
            d2 = float(nu @ np.linalg.solve(h @ self.p @ h.T + r, nu))
            nis[j] = d2
            threshold = scipy.stats.chi2.ppf(1.0 - self.alpha, idx.size)
            flagged = self.robust is not None and d2 > threshold
            lam = d2 / threshold
            if flagged:
                self.lambdas.append(lam)
            if flagged and (self.limit is None or self.run[j] < self.limit):
                self.run[j] += 1
                outlier[idx] = True
                if self.robust == "reject":
                    continue
                r = lam * r  # inflate R by λ
            elif flagged:
                self.p = lam * self.p  # reset: inflate P by λ, R as it is
                self.run[j] = 0
                reset[j] = True
            else:
                self.run[j] = 0
            used[idx] = True
            self._kalman(h, r, zf)
            if self.adaptive and not flagged and fin.all():
                learn.append(j)
        for j in learn:
            g = self.groups[j]
            d = (1.0 - self.forget) / (1.0 - self.forget ** (self.n_adapted[j] + 1))
            self.n_adapted[j] += 1
            eps = z[g] - self.h[g] @ self.x
            sample = np.outer(eps, eps) + self.h[g] @ self.p @ self.h[g].T + self.floor[j]
            self.r[j] = (1.0 - d) * self.r[j] + d * sample
        return used, outlier, nis, reset


def _assert_matches(f, ref, result, expected, k):
    used, outlier, nis, reset = expected
    np.testing.assert_array_equal(result.used, used, err_msg=f"used at step {k}")
    np.testing.assert_array_equal(result.outlier, outlier, err_msg=f"outlier at step {k}")
    np.testing.assert_array_equal(result.reset, reset, err_msg=f"reset at step {k}")
    np.testing.assert_allclose(result.nis, nis, rtol=TOL, err_msg=f"d² at step {k}")
    np.testing.assert_allclose(
        f.x, ref.x, rtol=0, atol=TOL * (1.0 + np.abs(ref.x).max()), err_msg=f"x at step {k}"
    )
    np.testing.assert_allclose(
        f.P, ref.p, rtol=0, atol=TOL * np.abs(ref.p).max(), err_msg=f"P at step {k}"
    )
    np.testing.assert_allclose(
        f.R, ref.R, rtol=0, atol=TOL * np.abs(ref.R).max(), err_msg=f"R at step {k}"
    )


def _system(rng, n=8, p=2, selecting=True):
    a = rng.normal(size=(n, n))
    a /= 1.02 * np.max(np.abs(np.linalg.eigvals(a)))  # stable but slow
    b = rng.normal(size=(n, p))
    g = rng.normal(size=(n, n))
    q = 0.02 * g @ g.T
    if selecting:  # H picks states 2..6: the all-groups step (numpy or compiled) applies
        h = np.zeros((5, n))
        h[:, 2:7] = np.eye(5)
    else:
        h = rng.normal(size=(5, n))
    r = np.diag(rng.uniform(0.05, 0.5, size=5))
    r[0, 1] = r[1, 0] = 0.3 * np.sqrt(r[0, 0] * r[1, 1])  # correlated within group 0
    return a, b, h, q, r


def _measurements(rng, a, b, h, q, r, steps):
    """Inputs and measurements with outliers, runs of outliers and missing samples."""
    n = a.shape[0]
    chol_q, chol_r = np.linalg.cholesky(q), np.linalg.cholesky(r)
    x = np.zeros(n)
    for k in range(steps):
        u = rng.normal(size=b.shape[1])
        x = a @ x + b @ u + chol_q @ rng.normal(size=n)
        z = h @ x + chol_r @ rng.normal(size=5)
        if k % 17 == 5:
            z[rng.integers(5)] += 15.0  # one outlier (20 to 70 σ)
        if 100 <= k < 108:
            z[2:5] += 12.0  # a run in group 1: flagged, then the reset
        if 200 <= k < 207:
            z[0:2] -= 10.0  # a run in group 0, interrupted by an absent group at 203
        if k == 203:
            z[0:2] = np.nan
        if k % 11 == 3:
            z[0:2] = np.nan  # group 0 absent
        if k % 13 == 7:
            z[3] = np.nan  # group 1 partly present
            if k % 2:
                z[4] += 15.0  # ... and an outlier in it
        if k % 50 == 20:
            z[:] = np.nan  # no sample: prediction only
        yield z, u


class _Counted:
    """Wraps the filter's all-groups step to count the steps it took and handed back."""

    def __init__(self, step):
        self.step, self.done, self.handed_back = step, 0, 0

    def __call__(self, z, u):
        out = self.step(z, u)
        if out is None:
            self.handed_back += 1
        else:
            self.done += 1
        return out


def _run(kernel, steps=320, seed=3, selecting=True, **options):
    rng = np.random.default_rng(seed)
    a, b, h, q, r = _system(rng, selecting=selecting)
    x0, p0 = rng.normal(size=8), np.diag(rng.uniform(0.5, 2.0, size=8))
    opts = dict(groups=[[0, 1], [2, 3, 4]], forgetting=0.95, **options)
    f = SquareRootKalmanFilter(a, b, h, q, r, x0, p0, kernel=kernel, **opts)
    ref = ReferenceFilter(a, b, h, q, r, x0, p0, **opts)
    counted = None
    if f._full_step is not None:
        counted = f._full_step = _Counted(f._full_step)
    flagged = resets = partial_flagged = 0
    for k, (z, u) in enumerate(_measurements(rng, a, b, h, q, r, steps)):
        result = f.step(z, u)
        expected = ref.step(z, u)
        _assert_matches(f, ref, result, expected, k)
        flagged += int(expected[1].any())
        resets += int(expected[3].sum())
        partial_flagged += int(expected[1][3:].any() and np.isnan(z[3]))
    return f, counted, flagged, resets, partial_flagged, max(ref.lambdas, default=0.0)


@pytest.mark.parametrize("kernel", ["numpy", "compiled"])
@pytest.mark.parametrize("adaptive", [True, False])
@pytest.mark.parametrize("robust", ["inflate", "reject"])
def test_robust_steps_equal_the_covariance_reference(robust, adaptive, kernel):
    f, counted, flagged, resets, partial_flagged, lam_max = _run(
        kernel, adaptive=adaptive, robust=robust, max_consecutive_outliers=3
    )
    assert f.kernel == kernel
    # the sequence exercised what it is meant to
    assert flagged > 30 and partial_flagged >= 3 and lam_max > 10.0
    assert resets >= 2  # both runs of outliers end in a reset
    assert counted.done > 150 and counted.handed_back > 20  # all-groups step, both outcomes


@pytest.mark.parametrize("kernel", ["numpy", "compiled"])
@pytest.mark.parametrize("robust", [None, "inflate", "reject"])
def test_without_a_run_limit_the_filter_never_resets(robust, kernel):
    _f, _c, flagged, resets, _p, _l = _run(
        kernel, adaptive=True, robust=robust, max_consecutive_outliers=None
    )
    assert resets == 0
    assert (flagged > 30) == (robust is not None)


@pytest.mark.parametrize("robust", ["inflate", "reject"])
def test_general_measurement_matrix_equals_the_reference(robust):
    """An ``H`` that mixes states: no all-groups step, every update is the sequential one."""
    _f, counted, flagged, resets, _p, _l = _run(
        "auto",
        selecting=False,
        seed=8,
        adaptive=True,
        robust=robust,
        max_consecutive_outliers=2,
        significance=1e-2,
    )
    assert counted is None
    assert flagged > 30 and resets >= 2


@pytest.mark.parametrize("kernel", ["numpy", "compiled"])
@pytest.mark.parametrize("mode", ["inflate", "reject"])
def test_uav_filter_on_gnss_jumps_equals_the_reference(mode, kernel):
    """The UAV filter's own model and settings, a GNSS stream with a position jump."""
    rng = np.random.default_rng(21)
    kf = make_uav_filter(0.02, robust=mode, max_consecutive_outliers=4, kernel=kernel)
    f = kf.filter
    assert f.kernel == kernel
    m = kf.model
    h = np.zeros((6, m.A.shape[0]))
    h[:, :6] = np.eye(6)
    ref = ReferenceFilter(
        m.A,
        m.B,
        h,
        m.Q,
        f.R,
        f.x,
        f.P,
        groups=[[0, 1, 2], [3, 4, 5]],
        adaptive=True,
        robust=mode,
        max_consecutive_outliers=4,
    )
    pos = np.zeros(3)
    vel = np.array([3.0, 1.0, 0.0])
    resets = 0
    for k in range(300):
        u = np.array([0.5 * np.sin(0.05 * k), 0.2, 0.0])
        vel = vel + 0.02 * u
        pos = pos + 0.02 * vel
        z = np.concatenate((pos, vel)) + 0.1 * rng.normal(size=6)
        if k >= 150:
            z[0:3] += 8.0  # the fix jumps and stays: the filter must reset to it
        if k % 25 == 7:
            z[3 + rng.integers(3)] += 5.0
        if k % 10 == 4:
            z[3:6] = np.nan  # velocity at a lower rate
        if k % 31 == 0:
            z[1] = np.nan
        expected = ref.step(z, u)
        if k % 2:
            _assert_matches(f, ref, f.step(z, u), expected, k)
        else:  # the state-only step takes the same decisions
            x = kf.step_state(z, u)
            np.testing.assert_allclose(x, ref.x, rtol=0, atol=TOL * (1.0 + np.abs(ref.x).max()))
            np.testing.assert_allclose(f.P, ref.p, rtol=0, atol=TOL * np.abs(ref.p).max())
            np.testing.assert_allclose(f.R, ref.R, rtol=0, atol=TOL * np.abs(ref.R).max())
        resets += int(expected[3].sum())
    assert resets >= 1
    np.testing.assert_allclose(f.x[0:3], pos + 8.0, atol=0.5)  # locked on to the new fix


@pytest.mark.parametrize("kernel", ["numpy", "compiled"])
def test_scalar_inflation_and_reset_in_closed_form(kernel):
    """One state, one measurement: the robust update and the reset written out by hand."""
    p0, q, r = 2.0, 0.1, 0.5
    threshold = scipy.stats.chi2.ppf(1.0 - 1e-3, 1)
    f = SquareRootKalmanFilter(
        [[1.0]],
        None,
        [[1.0]],
        [[q]],
        [[r]],
        [0.0],
        [[p0]],
        robust="inflate",
        max_consecutive_outliers=1,
        kernel=kernel,
    )
    assert f.kernel == kernel
    # flagged sample: R → λ R with λ = d² / χ²
    z1, p = 10.0, p0 + q
    d2 = z1**2 / (p + r)
    lam = d2 / threshold
    res = f.step([z1], None)
    x1 = p * z1 / (p + lam * r)
    p1 = p * lam * r / (p + lam * r)
    assert res.outlier[0] and res.used[0] and not res.reset[0]
    np.testing.assert_allclose(res.nis, [d2], rtol=1e-13)
    np.testing.assert_allclose(f.x, [x1], rtol=1e-13)
    np.testing.assert_allclose(f.P, [[p1]], rtol=1e-13)
    # second flagged sample in a row: P → λ P, then the plain update with R
    z2, p = 40.0, p1 + q
    d2 = (z2 - x1) ** 2 / (p + r)
    lam = d2 / threshold
    res = f.step([z2], None)
    x2 = x1 + lam * p * (z2 - x1) / (lam * p + r)
    p2 = lam * p * r / (lam * p + r)
    assert res.reset[0] and res.used[0] and not res.outlier[0]
    np.testing.assert_allclose(res.nis, [d2], rtol=1e-13)
    np.testing.assert_allclose(f.x, [x2], rtol=1e-13)
    np.testing.assert_allclose(f.P, [[p2]], rtol=1e-13)
    # with R unscaled, the sample's d² against the inflated prior stays above the threshold
    assert threshold < (z2 - x1) ** 2 / (lam * p + r) < d2
