"""Cost and long-run figures of the state estimator (:mod:`fsigc.estimation`).

Run: ``.venv/bin/python benchmarks/bench_estimation.py [--steps 20000] [--repeat 5]
[--long-steps 1000000] [--skip-long] [--only-step] [--json]``, or
``.venv/bin/python benchmarks/bench_estimation.py --in-loop [--duration 20] [--rounds 3]``.

Measured in one process:

* ``step``: microseconds per :meth:`UavKalmanFilter.step` on a recorded GNSS stream (position
  and velocity at 100 Hz, noise 0.1), for the default filter (adaptive + robust, 9 states), the
  filter with adaptation and robust test off, and without the disturbance state; the baseline
  is a textbook covariance-form Kalman filter on the same 9-state model written with plain
  numpy in this file (predict, ``solve`` for the gain, ``P − K H P`` then symmetrised), no
  input checks. Ratios are against that baseline; minimum over ``repeat`` interleaved runs.
* ``closed-loop use``: per-call median and 95th percentile [µs] of the filter as the co-simulation
  master calls it (:meth:`fsigc.simulation.KalmanEstimator.step`, which runs the default filter
  and returns only the estimate) on the same recorded stream, against a per-step timing of the
  textbook filter above, interleaved over ``repeat`` rounds; and of :meth:`GnssSensor.measure`
  against the bare random draws it makes per call (``standard_normal(6)`` and ``random(10)``
  from a numpy Generator).  The ratios are of the medians.
* ``R convergence``: the default filter started with ``R`` 10× too large and 10× too small,
  ``forgetting=0.999``, truth drawn from the filter's model; worst relative error of the six
  adapted variances at the end and averaged over the last third.
* ``outliers``: 3-D position RMS error with 5 % of the samples replaced by 20 σ outliers over
  the RMS of the outlier-free run (same noise sequence), for the default filter and for a plain
  Kalman filter (no adaptation, no test).
* ``long run``: ``--long-steps`` steps of (a) the badly scaled, near-perfectly measured system
  of ``tests/fsigc/estimation/test_est_numerics.py`` (repeated here), compared at the end with
  the steady state of the same recursion run in 60-digit decimal arithmetic, and (b) the UAV's
  9-state model with GNSS at 100 Hz, compared with ``scipy.linalg.solve_discrete_are``.  The
  covariance is checked positive definite every 1000 steps.
* ``--in-loop`` (only this): the filter's step with ``kernel="compiled"`` (the C step of
  :mod:`fsigc.estimation.srkf_compiled`) against ``kernel="numpy"``, in a tight loop (the
  ``step`` stream above, minimum over ``--repeat`` interleaved runs) and inside the closed
  loop (``benchmarks/bench_closed_loop.py``'s flights on the ``sinusoid`` scenario with the
  plant FMU, ``pid`` and ``igc-nnmpc``): per-period median and 95th percentile [µs] of the
  estimator block timed around each call, and the real-time factor of untimed flights
  (median over ``--rounds`` interleaved rounds).
"""

from __future__ import annotations

import argparse
import json
import time
from decimal import Decimal, localcontext
from typing import Any

import fsigc.cli  # noqa: F401  (first: one BLAS thread, as the fsigc command runs)

# isort: split
import numpy as np

from fsigc.estimation import GnssSensor, SquareRootKalmanFilter, make_uav_filter

DT = 0.01

# the badly scaled system of tests/fsigc/estimation/test_est_numerics.py
_A_WELL = np.array([[1.0, DT, 0.0], [0.0, 1.0, DT], [0.0, 0.0, 0.99]])
_T, _T_INV = np.diag([1e-6, 1.0, 1e6]), np.diag([1e6, 1.0, 1e-6])
A = _T @ _A_WELL @ _T_INV
Q = _T @ np.diag([1.0, 1e-2, 1e-4]) @ _T
H = np.array([[1.0, 0.0, 0.0]]) @ _T_INV
R = np.array([[1e-16]])
P0 = _T @ _T


def _is_pd(p: np.ndarray) -> bool:
    d = np.diag(p)
    if not (np.all(np.isfinite(p)) and np.all(d > 0)):
        return False
    try:
        np.linalg.cholesky(p / np.sqrt(np.outer(d, d)))
    except np.linalg.LinAlgError:
        return False
    return True


def _inputs(t: np.ndarray) -> np.ndarray:
    return np.stack([2.0 * np.sin(0.5 * t), 1.5 * np.cos(0.3 * t), 0.5 * np.sin(0.7 * t)], axis=1)


def truth(n: int, disturbance=(0.3, -0.2, 0.1)):
    """Noise-free flight under u(t) plus a constant disturbance, integrated exactly per step."""
    t = np.arange(n) * DT
    u = _inputs(t)
    acc = u + np.asarray(disturbance)
    p, v = np.zeros((n, 3)), np.zeros((n, 3))
    for k in range(1, n):
        v[k] = v[k - 1] + acc[k - 1] * DT
        p[k] = p[k - 1] + v[k - 1] * DT + 0.5 * acc[k - 1] * DT * DT
    return t, p, v, u


def matched_truth(n: int, kf, seed: int):
    """Truth drawn from the filter's own discrete model (process noise w ~ N(0, Q))."""
    rng = np.random.default_rng(seed)
    m = kf.model
    w, vec = np.linalg.eigh(m.Q)
    factor = vec * np.sqrt(np.clip(w, 0.0, None))
    t = np.arange(n) * DT
    u = _inputs(t)
    x = np.zeros((n, m.A.shape[0]))
    x[0, 6:9] = (0.3, -0.2, 0.1)
    for k in range(1, n):
        x[k] = m.A @ x[k - 1] + m.B @ u[k - 1] + factor @ rng.standard_normal(x.shape[1])
    return t, x[:, 0:3], x[:, 3:6], u


def run(kf, sensor, traj):
    """Position errors and adapted R diagonals of ``kf`` fed by ``sensor`` on ``traj``."""
    t, p, v, u = traj
    n = t.size
    ep, rd = np.zeros((n, 3)), np.zeros((n, 6))
    for k in range(n):
        est = kf.step(sensor.measure(t[k], p[k], v[k]), u[k - 1] if k else np.zeros(3))
        ep[k], rd[k] = est.p - p[k], est.r_diag
    return ep, rd


def rms(err: np.ndarray, start: int = 0) -> float:
    return float(np.sqrt(np.mean(np.sum(err[start:] ** 2, axis=1))))


def _stream(n: int) -> tuple[np.ndarray, np.ndarray]:
    t, p, v, u = truth(n)
    sensor = GnssSensor(rng=0)
    z = np.array([sensor.measure(t[k], p[k], v[k]) for k in range(n)])
    return z, np.vstack((np.zeros((1, 3)), u[:-1]))


def _time_filter(kf, z: np.ndarray, u: np.ndarray) -> float:
    step = kf.step
    t0 = time.perf_counter()
    for k in range(z.shape[0]):
        step(z[k], u[k])
    return (time.perf_counter() - t0) / z.shape[0] * 1e6


def _textbook_start() -> tuple[np.ndarray, ...]:
    """The textbook covariance-form filter's model (the UAV filter's) and initial state."""
    m = make_uav_filter(DT).model
    a, b, q = m.A, m.B, m.Q
    h = np.hstack((np.eye(6), np.zeros((6, 3))))
    r = 0.01 * np.eye(6)
    return a, b, q, h, r, np.zeros(9), np.diag([100.0] * 6 + [4.0] * 3)


def _time_textbook(z: np.ndarray, u: np.ndarray) -> float:
    a, b, q, h, r, x, p = _textbook_start()
    t0 = time.perf_counter()
    for k in range(z.shape[0]):
        x = a @ x + b @ u[k]
        p = a @ p @ a.T + q
        s = h @ p @ h.T + r
        gain = np.linalg.solve(s, h @ p).T
        x = x + gain @ (z[k] - h @ x)
        p = p - gain @ h @ p
        p = 0.5 * (p + p.T)  # without it this form diverges after ~13000 steps (tests)
    return (time.perf_counter() - t0) / z.shape[0] * 1e6


def _per_call_filter(z: np.ndarray, u: np.ndarray) -> np.ndarray:
    from fsigc.simulation import KalmanEstimator

    t, p, v, _ = truth(z.shape[0])
    est = KalmanEstimator(DT)
    est.reset(0.0, p[0], v[0])
    step, clock = est.step, time.perf_counter
    out = np.empty(z.shape[0])
    for k in range(z.shape[0]):
        t0 = clock()
        step(t[k], z[k], u[k])
        out[k] = clock() - t0
    return out


def _per_call_textbook(z: np.ndarray, u: np.ndarray) -> np.ndarray:
    a, b, q, h, r, x, p = _textbook_start()
    clock = time.perf_counter
    out = np.empty(z.shape[0])
    for k in range(z.shape[0]):
        t0 = clock()
        x = a @ x + b @ u[k]
        p = a @ p @ a.T + q
        s = h @ p @ h.T + r
        gain = np.linalg.solve(s, h @ p).T
        x = x + gain @ (z[k] - h @ x)
        p = p - gain @ h @ p
        p = 0.5 * (p + p.T)
        out[k] = clock() - t0
    return out


def _per_call_sensor(n: int) -> np.ndarray:
    t, p, v, _ = truth(n)
    sensor = GnssSensor(rng=0)
    measure, clock = sensor.measure, time.perf_counter
    out = np.empty(n)
    for k in range(n):
        pk, vk = p[k].copy(), v[k].copy()  # as the master hands them over
        t0 = clock()
        measure(t[k], pk, vk)
        out[k] = clock() - t0
    return out


def _per_call_draws(n: int) -> np.ndarray:
    rng = np.random.default_rng(0)
    normal, uniform, clock = rng.standard_normal, rng.random, time.perf_counter
    out = np.empty(n)
    for k in range(n):
        t0 = clock()
        normal(6)
        uniform(10)
        out[k] = clock() - t0
    return out


def bench_closed_loop_use(steps: int, repeat: int) -> dict[str, float]:
    """Per-call median / p95 [µs] of the estimator block and the sensor, with baselines."""
    z, u = _stream(steps)
    runs: dict[str, list[np.ndarray]] = {k: [] for k in ("kf", "textbook", "sensor", "draws")}
    for _ in range(repeat):  # interleaved
        runs["textbook"].append(_per_call_textbook(z, u))
        runs["kf"].append(_per_call_filter(z, u))
        runs["draws"].append(_per_call_draws(steps))
        runs["sensor"].append(_per_call_sensor(steps))
    pooled = {k: np.concatenate(v) * 1e6 for k, v in runs.items()}
    med = {k: float(np.median(v)) for k, v in pooled.items()}
    p95 = {k: float(np.percentile(v, 95)) for k, v in pooled.items()}
    return {
        "KalmanEstimator.step median": med["kf"],
        "KalmanEstimator.step p95": p95["kf"],
        "textbook KF step median (baseline)": med["textbook"],
        "textbook KF step p95": p95["textbook"],
        "KalmanEstimator.step / textbook (medians)": med["kf"] / med["textbook"],
        "GnssSensor.measure median": med["sensor"],
        "GnssSensor.measure p95": p95["sensor"],
        "bare draws median (baseline)": med["draws"],
        "GnssSensor.measure / bare draws (medians)": med["sensor"] / med["draws"],
    }


def bench_step(steps: int, repeat: int) -> dict[str, float]:
    z, u = _stream(steps)
    configs = {
        "default (adaptive, robust, 9 states)": {},
        "adaptive and robust off": {"adaptive": False, "robust": False},
        "no disturbance state": {"estimate_disturbance": False},
    }
    base = "textbook covariance KF (baseline)"
    runs: dict[str, list[float]] = {base: [], **{name: [] for name in configs}}
    for _ in range(repeat):  # interleaved, so that load changes on a shared machine hit all
        runs[base].append(_time_textbook(z, u))
        for name, kw in configs.items():
            runs[name].append(_time_filter(make_uav_filter(DT, **kw), z, u))
    out = {name: min(times) for name, times in runs.items()}
    return out


def bench_r_convergence(n: int = 30000) -> dict[str, float]:
    out = {}
    for factor in (10.0, 0.1):
        std0 = np.sqrt(0.01 * factor)
        kf = make_uav_filter(DT, std0, std0, forgetting=0.999)
        _, rd = run(kf, GnssSensor(rng=1), matched_truth(n, kf, seed=0))
        out[f"R0 = {factor:g} R: final worst rel. error"] = float(np.max(np.abs(rd[-1] / 0.01 - 1)))
        tail = rd[2 * n // 3 :].mean(0)
        out[f"R0 = {factor:g} R: last-third mean worst rel. error"] = float(
            np.max(np.abs(tail / 0.01 - 1))
        )
    return out


def bench_outliers(n: int = 20000) -> dict[str, float]:
    out = {}
    for name, kw in (("default filter", {}), ("plain KF", {"adaptive": False, "robust": False})):
        errs = []
        for p_out in (0.0, 0.05):
            kf = make_uav_filter(DT, **kw)
            ep, _ = run(kf, GnssSensor(outlier_prob=p_out, rng=11), truth(n))
            errs.append(rms(ep, 1000))
        out[f"{name}: RMS clean [m]"] = errs[0]
        out[f"{name}: RMS ratio with 5 % 20-sigma outliers"] = errs[1] / errs[0]
    return out


def _decimal_steady_state(steps: int) -> tuple[np.ndarray, float]:
    with localcontext() as ctx:
        ctx.prec = 60

        def dec(m):
            return [[Decimal(float(v)) for v in row] for row in m]

        a, q, h, r = dec(A), dec(Q), dec(H)[0], Decimal(float(R[0, 0]))
        p = dec(P0)
        rng3 = range(3)
        prev = None
        for k in range(steps):
            ap = [[sum(a[i][j] * p[j][c] for j in rng3) for c in rng3] for i in rng3]
            p = [[sum(ap[i][j] * a[c][j] for j in rng3) + q[i][c] for c in rng3] for i in rng3]
            ph = [sum(p[i][j] * h[j] for j in rng3) for i in rng3]
            s = sum(h[i] * ph[i] for i in rng3) + r
            p = [[p[i][j] - ph[i] * ph[j] / s for j in rng3] for i in rng3]
            if k == steps // 2:
                prev = np.array([[float(v) for v in row] for row in p])
        final = np.array([[float(v) for v in row] for row in p])
    drift = float(np.max(np.abs(np.diag(final) - np.diag(prev)) / np.diag(final)))
    return final, drift


def bench_long_run(steps: int) -> dict[str, float]:
    import scipy.linalg

    out = {"steps": float(steps)}
    model = make_uav_filter(DT).model
    h9 = np.hstack((np.eye(6), np.zeros((6, 3))))
    r9 = 0.01 * np.eye(6)
    p0_9 = np.diag([100.0] * 6 + [4.0] * 3)
    prior = scipy.linalg.solve_discrete_are(model.A.T, h9.T, model.Q, r9)
    gain = np.linalg.solve(h9 @ prior @ h9.T + r9, h9 @ prior).T
    cases = {
        "badly scaled": (
            SquareRootKalmanFilter(A, None, H, Q, R, np.zeros(3), P0),
            np.zeros(1),
            lambda: _decimal_steady_state(20000),
        ),
        "UAV 9-state": (
            SquareRootKalmanFilter(
                model.A, None, h9, model.Q, r9, np.zeros(9), p0_9, groups=[range(3), range(3, 6)]
            ),
            np.zeros(6),
            lambda: (prior - gain @ h9 @ prior, 0.0),
        ),
    }
    for name, (kf, z, reference) in cases.items():
        not_pd = 0
        t0 = time.perf_counter()
        for k in range(1, steps + 1):
            kf.step(z)
            if k % 1000 == 0 and not _is_pd(kf.P):
                not_pd += 1
        out[f"{name}: wall time [s]"] = time.perf_counter() - t0
        ref, drift = reference()
        rel = np.abs(np.diag(kf.P) - np.diag(ref)) / np.diag(ref)
        out[f"{name}: checks not positive definite"] = float(not_pd)
        out[f"{name}: final diag worst rel. error vs reference"] = float(np.max(rel))
        if name == "badly scaled":
            out[f"{name}: reference drift 10000 -> 20000 steps"] = drift
    return out


def bench_in_loop(duration: float, rounds: int, steps: int, repeat: int) -> dict[str, Any]:
    """Compiled against numpy filter step: tight loop and inside the closed loop."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_closed_loop import _fly  # the closed-loop benchmark's flights

    from fsigc.experiments import check_weights, get_scenario
    from fsigc.fmu.locate import fmu_path
    from fsigc.simulation import PlantFMU

    z, u = _stream(steps)
    kernels = ("compiled", "numpy")
    tight: dict[str, list[float]] = {k: [] for k in kernels}
    for _ in range(repeat):
        for k in kernels:
            kf = make_uav_filter(DT, kernel=k)
            if kf.filter.kernel != k:
                raise RuntimeError(f"kernel={k!r} not in use (got {kf.filter.kernel!r})")
            tight[k].append(_time_filter(kf, z, u))
    check_weights()
    scn = get_scenario("sinusoid")
    plant = PlantFMU(fmu_path(fmi_version=2))
    est_us: dict[str, list[float]] = {}
    rtf: dict[str, list[float]] = {}
    try:
        for rnd in range(rounds):
            for ctrl in ("pid", "igc-nnmpc"):
                for k in kernels:
                    key, fopt = f"{ctrl} {k}", {"kernel": k}
                    _res, _c, est = _fly(scn, plant, ctrl, duration, rnd, True, fopt)
                    est_us.setdefault(key, []).extend(est.times)
                    res, _c, _e = _fly(scn, plant, ctrl, duration, rnd, False, fopt)
                    rtf.setdefault(key, []).append(res.timing["sim_time"] / res.timing["total"])
    finally:
        plant.close()
    out: dict[str, Any] = {f"tight loop step {k} [us]": min(v) for k, v in tight.items()}
    for key, samples in est_us.items():
        x = np.asarray(samples) * 1e6
        out[f"{key}: estimator median [us]"] = float(np.median(x))
        out[f"{key}: estimator p95 [us]"] = float(np.percentile(x, 95))
        out[f"{key}: real-time factor median"] = float(np.median(rtf[key]))
        out[f"{key}: real-time factors"] = rtf[key]
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000, help="steps per timing run")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--long-steps", type=int, default=1_000_000)
    parser.add_argument("--skip-long", action="store_true", help="skip the long run")
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    parser.add_argument(
        "--only-step", action="store_true", help="only the timings (no convergence, outliers)"
    )
    parser.add_argument(
        "--in-loop", action="store_true", help="only compiled vs numpy step, in the closed loop"
    )
    parser.add_argument("--duration", type=float, default=20.0, help="s per --in-loop flight")
    parser.add_argument("--rounds", type=int, default=3, help="--in-loop interleaved rounds")
    args = parser.parse_args(argv)

    if args.in_loop:
        found = bench_in_loop(args.duration, args.rounds, args.steps, args.repeat)
        if args.json:
            print(json.dumps(found, indent=2))
        else:
            for k, v in found.items():
                shown = ", ".join(f"{a:.1f}" for a in v) if isinstance(v, list) else f"{v:.4g}"
                print(f"  {k:52s} {shown}")
        return 0
    results = {"step [us]": bench_step(args.steps, args.repeat)}
    base = results["step [us]"]["textbook covariance KF (baseline)"]
    results["step / baseline"] = {k: v / base for k, v in results["step [us]"].items()}
    results["closed-loop use [us]"] = bench_closed_loop_use(args.steps, args.repeat)
    if not args.only_step:
        results["R convergence"] = bench_r_convergence()
        results["outliers"] = bench_outliers()
    if not args.skip_long and not args.only_step:
        results["long run"] = bench_long_run(args.long_steps)
    if args.json:
        print(json.dumps(results, indent=2))
    else:
        for section, values in results.items():
            print(section)
            for k, v in values.items():
                print(f"  {k:58s} {v:.4g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
