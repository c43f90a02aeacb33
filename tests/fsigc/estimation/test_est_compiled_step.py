"""The compiled all-groups step (:mod:`fsigc.estimation.srkf_compiled`) against the numpy one.

The numpy step is itself checked against an independent covariance-form filter in
``test_est_fast_path.py`` (which, with the default ``kernel="auto"``, now also runs the compiled
step). Here both kernels run side by side on long random runs with outliers and missing
samples and must agree at every step; then the fallbacks and the build's failure modes.
"""

import hashlib
import warnings

import numpy as np
import pytest

import fsigc.estimation.srkf as srkf
from fsigc.estimation import SquareRootKalmanFilter, make_uav_filter
from fsigc.estimation.srkf_compiled import (
    CompiledStepError,
    build_step_library,
    compiled_full_step,
)


def _system(rng, n=8, p=2):
    a = rng.normal(size=(n, n))
    a /= 1.02 * np.max(np.abs(np.linalg.eigvals(a)))
    b = rng.normal(size=(n, p))
    g = rng.normal(size=(n, n))
    q = 0.02 * g @ g.T
    h = np.zeros((5, n))
    h[:, 2:7] = np.eye(5)  # picks states 2..6: the all-groups step applies
    r = np.diag(rng.uniform(0.05, 0.5, size=5))
    r[0, 1] = r[1, 0] = 0.3 * np.sqrt(r[0, 0] * r[1, 1])  # correlated within group 1
    return a, b, h, q, r


def _pair(seed, **kw):
    rng = np.random.default_rng(seed)
    a, b, h, q, r = _system(rng)
    x0, p0 = rng.normal(size=8), np.diag(rng.uniform(0.5, 2.0, size=8))
    args = (a, b, h, q, r, x0, p0)
    opts = dict(groups=[[0, 1], [2, 3, 4]], **kw)
    fc = SquareRootKalmanFilter(*args, kernel="compiled", **opts)
    fn = SquareRootKalmanFilter(*args, kernel="numpy", **opts)
    assert (fc.kernel, fn.kernel) == ("compiled", "numpy")
    return rng, (a, b, h, q), fc, fn


def _assert_same(fc, fn):
    scale = 1.0 + np.abs(fn.x).max()
    np.testing.assert_allclose(fc.x, fn.x, rtol=1e-12, atol=1e-12 * scale)
    np.testing.assert_allclose(fc.P, fn.P, rtol=1e-12, atol=1e-13 * np.abs(fn.P).max())
    np.testing.assert_allclose(fc.R, fn.R, rtol=1e-12, atol=1e-13 * np.abs(fn.R).max())
    for gc, gn in zip(fc._groups, fn._groups, strict=True):
        assert (gc.n_adapted, gc.consecutive) == (gn.n_adapted, gn.consecutive)
        assert gc.bpow == gn.bpow


@pytest.mark.parametrize("adaptive", [True, False])
@pytest.mark.parametrize("robust", [None, "inflate", "reject"])
def test_compiled_step_equals_numpy_step_on_long_random_runs(adaptive, robust):
    rng, (a, b, h, q), fc, fn = _pair(
        7, adaptive=adaptive, robust=robust, forgetting=0.98, max_consecutive_outliers=4
    )
    x_true = np.zeros(8)
    chol_q = np.linalg.cholesky(q)
    flagged = missing = 0
    for k in range(3000):
        u = rng.normal(size=2)
        x_true = a @ x_true + b @ u + chol_q @ rng.normal(size=8)
        z = h @ x_true + rng.normal(size=5) * 0.3
        if k % 37 == 5:
            z[rng.integers(5)] += 40.0  # outlier
        if 1500 <= k < 1506:
            z[2:5] += 25.0  # a run of outliers in group 2: the reset after 4
        if k % 23 == 3:
            z[0:2] = np.nan  # group absent
            missing += 1
        elif k % 29 == 11:
            z[3] = np.nan  # group partly present: the general path
            missing += 1
        rc, rn = fc.step(z, u), fn.step(z, u)
        np.testing.assert_allclose(rc.nis, rn.nis, rtol=1e-10)
        np.testing.assert_array_equal(rc.used, rn.used)
        np.testing.assert_array_equal(rc.outlier, rn.outlier)
        np.testing.assert_array_equal(rc.reset, rn.reset)
        flagged += int(rn.outlier.any())
        _assert_same(fc, fn)
    assert missing > 200
    if robust is not None:
        assert flagged > 50  # the test paths were exercised
    if adaptive:  # outliers and absent groups leave the groups adapted unequally often
        assert fc._groups[0].n_adapted != fc._groups[1].n_adapted


def test_compiled_uav_filter_equals_numpy_on_a_gnss_stream():
    rng = np.random.default_rng(11)
    kc = make_uav_filter(0.01, kernel="compiled")
    kn = make_uav_filter(0.01, kernel="numpy")
    assert (kc.filter.kernel, kn.filter.kernel) == ("compiled", "numpy")
    p = v = np.zeros(3)
    for k in range(4000):
        u = np.array([np.sin(0.01 * k), np.cos(0.013 * k), 0.1])
        v = v + 0.01 * u
        p = p + 0.01 * v
        z = np.concatenate((p, v)) + rng.normal(size=6) * 0.1
        if k % 97 == 13:
            z[rng.integers(6)] += 5.0
        if k % 41 == 2:
            z[3:] = np.nan
        xc, xn = kc.step_state(z, u), kn.step_state(z, u)
        np.testing.assert_allclose(xc, xn, rtol=1e-12, atol=1e-12)
    _assert_same(kc.filter, kn.filter)


def test_overflowing_step_falls_back_and_raises_the_numpy_error():
    eye = np.eye(2)
    for kernel in ("compiled", "numpy"):
        f = SquareRootKalmanFilter(
            eye, 10.0 * eye, eye, eye, eye, np.zeros(2), eye, adaptive=True, kernel=kernel
        )
        assert f.kernel == kernel
        with np.errstate(over="ignore"), pytest.raises(FloatingPointError, match="non-finite"):
            f.step(np.zeros(2), np.full(2, 1e308))  # finite input, the prediction overflows


def test_singular_innovation_factor_falls_back_and_raises_the_numpy_error():
    n = 3
    a, h = np.eye(n), np.eye(n)
    q = np.diag([0.0, 0.0, 1.0])  # no process noise on the measured states 0, 1
    h = h[:2]
    for kernel in ("compiled", "numpy"):
        f = SquareRootKalmanFilter(
            a, None, h, q, np.eye(2), np.zeros(n), np.eye(n), kernel=kernel, adaptive=True
        )
        assert f.kernel == kernel
        f._S[...] = np.diag([0.0, 0.0, 1.0])  # no prior uncertainty on the measured states
        f._sr_all[...] = 0.0  # and a collapsed R: the innovation factor is singular
        with pytest.raises(FloatingPointError, match="R has lost definiteness"):
            f.step(np.ones(2))


def test_flagged_step_leaves_the_filter_to_the_sequential_path():
    _rng, _m, fc, fn = _pair(4, adaptive=True, robust="reject")
    z = np.zeros(5)
    for f in (fc, fn):
        f.step(z, np.zeros(2))
    x, s, r = fc.x, fc.S, fc.R
    # the compiled closure alone: a flagged group returns None and writes nothing
    assert fc._full_step(np.full(5, 1e3), np.zeros(2)) is None
    np.testing.assert_array_equal(fc.x, x)
    np.testing.assert_array_equal(fc.S, s)
    np.testing.assert_array_equal(fc.R, r)


def test_kernel_option_errors_and_pass_through():
    a = np.eye(3)
    with pytest.raises(ValueError, match="kernel must be one of"):
        SquareRootKalmanFilter(a, None, a, a, a, np.zeros(3), a, kernel="fast")
    h = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # states 0 and 2: not a range
    with pytest.raises(ValueError, match="kernel='compiled' needs"):
        SquareRootKalmanFilter(a, None, h, a, np.eye(2), np.zeros(3), a, kernel="compiled")
    f = SquareRootKalmanFilter(a, None, h, a, np.eye(2), np.zeros(3), a)  # auto: numpy here
    assert f.kernel == "numpy"
    with pytest.raises(CompiledStepError, match="H to pick a range of states"):
        compiled_full_step(f, lambda z, u: None)
    f = SquareRootKalmanFilter(a, None, a, a, a, np.zeros(3), a, groups=[[2], [0, 1]])
    assert f.kernel == "numpy"  # groups out of order
    with pytest.raises(CompiledStepError, match="consecutive ranges of z"):
        compiled_full_step(f, lambda z, u: None)
    assert make_uav_filter(0.01, kernel="numpy").filter.kernel == "numpy"
    assert make_uav_filter(0.01).filter.kernel == "compiled"  # auto, where it applies


def test_missing_compiler_warns_once_with_auto_and_raises_with_compiled(monkeypatch):
    monkeypatch.setenv("CC", "/nonexistent/bin/cc")
    monkeypatch.setattr(srkf, "_warned_build", False)
    with pytest.raises(CompiledStepError, match="cannot run the C compiler"):
        make_uav_filter(0.01, kernel="compiled")
    with pytest.warns(RuntimeWarning, match="compiled filter step is unavailable"):
        kf = make_uav_filter(0.01)
    assert kf.filter.kernel == "numpy"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # only once per process
        assert make_uav_filter(0.01).filter.kernel == "numpy"
    kf.step(np.zeros(6), np.zeros(3))  # and the numpy step runs


def test_truncated_cached_library_is_rebuilt_not_loaded(tmp_path):
    path = build_step_library(tmp_path)
    stamp = path.with_name(path.name + ".sha256")
    good = path.read_bytes()
    assert stamp.read_text().strip() == hashlib.sha256(good).hexdigest()
    path.write_bytes(good[: len(good) // 3])  # a copy cut short
    again = build_step_library(tmp_path)
    assert again == path
    assert hashlib.sha256(path.read_bytes()).hexdigest() == stamp.read_text().strip()
    assert len(path.read_bytes()) > len(good) // 3
    kf = make_uav_filter(0.01, kernel="numpy").filter
    step = compiled_full_step(kf, kf._full_step, out_dir=tmp_path)  # loads the rebuilt one
    assert step(np.zeros(6), np.zeros(3)) is not None


def test_c_source_is_package_data():
    from pathlib import Path

    root = Path(srkf.__file__).resolve().parents[2]
    text = (root / "pyproject.toml").read_text(encoding="utf-8")
    assert "estimation/srkf_step.c" in text
    assert (Path(srkf.__file__).with_name("srkf_step.c")).is_file()


@pytest.mark.parametrize("kernel", ["compiled", "numpy"])
def test_a_filter_refuses_to_be_copied_rather_than_share_its_state(kernel):
    """Both steps are bound to the filter's own arrays: a copy would step the original."""
    import copy
    import pickle

    kf = make_uav_filter(0.01, p0=np.zeros(3), v0=np.zeros(3), kernel=kernel).filter
    with pytest.raises(TypeError, match="cannot be copied"):
        copy.deepcopy(kf)
    with pytest.raises(TypeError, match="cannot be pickled"):
        pickle.dumps(kf)
