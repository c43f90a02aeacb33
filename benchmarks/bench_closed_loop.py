"""Wall time of one IGC-MPC / IGC-NNMPC control step, and the closed loop's real-time factor.

Run: ``.venv/bin/python benchmarks/bench_closed_loop.py [--duration 20] [--ipopt-duration 5]
[--rounds 3] [--json]``.

Everything in one process, on the ``sinusoid`` scenario of :mod:`fsigc.experiments` (the
paper's case: 0.5 m/s² noise, 0.05 s delay, GNSS at 100 Hz) with the plant FMU at 100 Hz:

* **control step**: the estimator's step (SH-RAKF) plus the controller's ``make_step``
  (delay prediction, projection onto the path, NN correction, condensed QP by DAQP, command),
  timed with ``perf_counter`` around each call *inside* the closed loop (the observations are
  the real ones), for ``igc-mpc`` and ``igc-nnmpc``;
* **reference step**: the same two controllers with ``solver="ipopt"`` (the same problem as a
  CasADi Opti multiple-shooting NLP solved by Ipopt: the analogue of the paper's fmincon),
  flown for ``--ipopt-duration`` seconds;
* **closed loop**: the master's real-time factor (simulated seconds per wall second: FMU,
  sensor, estimator, controller, attitude layer, log) without the timing wrappers, for
  ``pid``, ``igc-mpc`` and ``igc-nnmpc``;
* **numpy baseline**: the control step and the closed loop of ``igc-mpc`` and ``igc-nnmpc``
  (and the closed loop of ``pid``) again with ``kernel="numpy"`` for the controller and the
  filter and ``inner_loop="python"`` for the master (the condensed cost, the step around it
  and the filter step built by numpy, the attitude sub-steps and FMU calls in Python, not by
  the compiled code of :mod:`fsigc.control.mpc_kernel`, :mod:`fsigc.control.mpc_step`,
  :mod:`fsigc.nn.compiled`, :mod:`fsigc.estimation.srkf_compiled` and
  :mod:`fsigc.simulation.inner_loop`), and the ratio of the two.

Next to the wall times, ``total_cpu`` is the same step on the thread's CPU clock
(``time.thread_time``) and the closed loop's real-time factor is also given on the process's CPU
time: on a loaded machine these leave out the time spent waiting for a core.

The configurations are interleaved over ``--rounds`` rounds and the samples pooled (the machine
is shared: interleaving spreads its load over all of them). Reported: median and 95th
percentile of the step [µs], the ratio of the reference's median to the fast step's, and the
real-time factors; the performance targets (step ≤ 150 µs median, ≥ 10x faster than the reference,
closed loop ≥ 100x real time) are marked met or missed.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from typing import Any

import fsigc.cli  # noqa: F401  (first: one BLAS thread, as the fsigc command runs)

# isort: split
import numpy as np

_PARTS = ("total", "total_cpu", "controller", "estimator")

TARGET_STEP_US = 150.0
TARGET_RATIO = 10.0
TARGET_RTF = 100.0


class _TimedController:
    """Controller wrapper recording the wall time of every ``make_step``."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.name = inner.name
        self.times: list[float] = []
        self.cpu: list[float] = []

    def reset(self) -> None:
        self.inner.reset()

    def make_step(self, obs: Any, reference: Any) -> np.ndarray:
        c0, t0 = time.thread_time(), time.perf_counter()
        out = self.inner.make_step(obs, reference)
        self.times.append(time.perf_counter() - t0)
        self.cpu.append(time.thread_time() - c0)
        return out


class _TimedEstimator:
    """Estimator wrapper recording the wall time of every ``step``."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.name = inner.name
        self.times: list[float] = []
        self.cpu: list[float] = []

    def reset(self, t0: float, p0: np.ndarray, v0: np.ndarray) -> None:
        self.inner.reset(t0, p0, v0)

    def step(self, t: float, z: np.ndarray, u: np.ndarray) -> Any:
        c0, t0 = time.thread_time(), time.perf_counter()
        out = self.inner.step(t, z, u)
        self.times.append(time.perf_counter() - t0)
        self.cpu.append(time.thread_time() - c0)
        return out


def _fly(
    scn,
    plant,
    name: str,
    duration: float,
    seed: int,
    timed: bool,
    filter_options: dict[str, Any] | None = None,
    inner_loop: str = "auto",
    **options: Any,
):
    """One closed-loop flight; ``options`` go to the controller, ``filter_options`` to the
    estimator (:class:`fsigc.simulation.KalmanEstimator`, e.g. ``{"kernel": "numpy"}``),
    ``inner_loop`` to the :class:`fsigc.simulation.Simulation`."""
    from fsigc.control.attitude import AttitudeController, VehicleParams
    from fsigc.control.registry import ControllerContext, make_controller
    from fsigc.simulation import KalmanEstimator, Simulation

    cfg = scn.sim_config(seed=seed)
    vehicle = VehicleParams()
    att = AttitudeController(vehicle)
    ctx = ControllerContext(dt=cfg.dt, delay=cfg.delay, vehicle=vehicle, attitude=att)
    ctrl = make_controller(name, ctx, **options)
    est = KalmanEstimator(cfg.dt, **(filter_options or {}))
    if timed:
        ctrl, est = _TimedController(ctrl), _TimedEstimator(est)
    sim = Simulation(
        scn.reference(), ctrl, cfg, estimator=est, attitude=att, fmu=plant, inner_loop=inner_loop
    )
    c0 = time.process_time()
    res = sim.run(duration)
    res.timing["cpu"] = time.process_time() - c0
    return res, ctrl, est


def _pct(samples: list[float]) -> dict[str, float]:
    x = np.asarray(samples) * 1e6
    return {
        "median_us": float(np.median(x)),
        "p95_us": float(np.percentile(x, 95)),
        "n": int(x.size),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=20.0, help="s per fast-step run")
    parser.add_argument("--ipopt-duration", type=float, default=5.0, help="s per Ipopt run")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds")
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    args = parser.parse_args(argv)

    from fsigc.experiments import check_weights, get_scenario
    from fsigc.fmu.locate import fmu_path
    from fsigc.simulation import PlantFMU

    check_weights()  # IGC-NNMPC needs `fsigc train`'s weights: fail early with the message
    scn = get_scenario("sinusoid")
    plant = PlantFMU(fmu_path(fmi_version=2))
    steps: dict[str, dict[str, list[float]]] = {}
    rtf: dict[str, list[float]] = {}
    rtf_cpu: dict[str, list[float]] = {}
    fallbacks: dict[str, int] = {}
    configs = [
        ("igc-mpc", "daqp", args.duration, "auto"),
        ("igc-nnmpc", "daqp", args.duration, "auto"),
        ("igc-mpc", "daqp", args.duration, "numpy"),
        ("igc-nnmpc", "daqp", args.duration, "numpy"),
        ("igc-mpc", "ipopt", args.ipopt_duration, "auto"),
        ("igc-nnmpc", "ipopt", args.ipopt_duration, "auto"),
    ]
    loops = [
        ("pid", {}),
        ("igc-mpc", {}),
        ("igc-nnmpc", {}),
        ("pid numpy", {}),
        ("igc-mpc numpy", {"kernel": "numpy"}),
        ("igc-nnmpc numpy", {"kernel": "numpy"}),
    ]
    try:
        for rnd in range(args.rounds):
            for name, solver, dur, kernel in configs:
                key = f"{name} {solver}" + (" numpy" if kernel == "numpy" else "")
                _res, ctrl, est = _fly(
                    scn, plant, name, dur, rnd, True, {"kernel": kernel},
                    "python" if kernel == "numpy" else "auto", solver=solver, kernel=kernel,
                )  # fmt: skip
                rec = steps.setdefault(key, {p: [] for p in _PARTS})
                c, e = ctrl.times, est.times
                rec["controller"] += c
                rec["estimator"] += e
                rec["total"] += [a + b for a, b in zip(c, e, strict=True)]
                rec["total_cpu"] += [a + b for a, b in zip(ctrl.cpu, est.cpu, strict=True)]
                fallbacks[key] = fallbacks.get(key, 0) + int(ctrl.inner.stats["fallbacks"])
            for name, options in loops:
                ctrl_name = name.split()[0]
                baseline = name.endswith("numpy")
                numpy = {"kernel": "numpy"} if baseline else {}
                res, _c, _e = _fly(
                    scn, plant, ctrl_name, args.duration, rnd, False, numpy,
                    "python" if baseline else "auto", **options,
                )  # fmt: skip
                rtf.setdefault(name, []).append(res.timing["sim_time"] / res.timing["total"])
                rtf_cpu.setdefault(name, []).append(res.timing["sim_time"] / res.timing["cpu"])
    finally:
        plant.close()

    results: dict[str, Any] = {"steps": {}, "closed_loop": {}, "targets": {}}
    for key, rec in steps.items():
        results["steps"][key] = {part: _pct(v) for part, v in rec.items()}
        results["steps"][key]["fallbacks"] = fallbacks[key]
    for name, vals in rtf.items():
        results["closed_loop"][name] = {
            "real_time_factor_median": statistics.median(vals),
            "real_time_factor_min": min(vals),
            "cpu_real_time_factor_median": statistics.median(rtf_cpu[name]),
            "runs": len(vals),
        }
    targets = {}
    for name in ("igc-mpc", "igc-nnmpc"):
        fast = results["steps"][f"{name} daqp"]["total"]["median_us"]
        fast_cpu = results["steps"][f"{name} daqp"]["total_cpu"]["median_us"]
        ref = results["steps"][f"{name} ipopt"]["total"]["median_us"]
        loop = results["closed_loop"][name]["real_time_factor_median"]
        targets[name] = {
            "step_median_us": fast,
            "step_met": fast <= TARGET_STEP_US,
            "step_cpu_median_us": fast_cpu,
            "ratio_ipopt_to_daqp": ref / fast,
            "ratio_met": ref / fast >= TARGET_RATIO,
            "real_time_factor": loop,
            "rtf_met": loop >= TARGET_RTF,
            "ratio_step_numpy_over_compiled": results["steps"][f"{name} daqp numpy"]["total"][
                "median_us"
            ]
            / fast,
            "ratio_rtf_compiled_over_numpy": loop
            / results["closed_loop"][f"{name} numpy"]["real_time_factor_median"],
        }
    results["targets"] = targets
    results["settings"] = vars(args)

    if args.json:
        print(json.dumps(results, indent=2))
        return 0
    print(
        f"control step on the sinusoid scenario ({args.rounds} rounds; "
        f"{args.duration:g} s per DAQP run, {args.ipopt_duration:g} s per Ipopt run)"
    )
    print(f"{'configuration':<22}{'part':<12}{'median µs':>11}{'p95 µs':>10}{'n':>8}")
    for key, rec in results["steps"].items():
        for part in _PARTS:
            st = rec[part]
            print(f"{key:<22}{part:<12}{st['median_us']:11.1f}{st['p95_us']:10.1f}{st['n']:8d}")
        print(f"{'':<22}fallbacks {rec['fallbacks']}")
    print("\nclosed loop with the FMU at 100 Hz (median real-time factor over the rounds)")
    for name, st in results["closed_loop"].items():
        print(
            f"{name:<12} {st['real_time_factor_median']:8.1f}x real time "
            f"(worst {st['real_time_factor_min']:.1f}x; on CPU time "
            f"{st['cpu_real_time_factor_median']:.1f}x)"
        )
    print("\nperformance targets")
    for name, tg in targets.items():
        print(
            f"{name:<12} step {tg['step_median_us']:.1f} µs "
            f"({'met' if tg['step_met'] else 'MISSED'}: <= {TARGET_STEP_US:g}; "
            f"CPU {tg['step_cpu_median_us']:.1f} µs); "
            f"Ipopt/DAQP {tg['ratio_ipopt_to_daqp']:.1f}x "
            f"({'met' if tg['ratio_met'] else 'MISSED'}: >= {TARGET_RATIO:g}); "
            f"closed loop {tg['real_time_factor']:.1f}x "
            f"({'met' if tg['rtf_met'] else 'MISSED'}: >= {TARGET_RTF:g})"
        )
        print(
            f"{'':<12} compiled code against numpy and Python: step "
            f"{tg['ratio_step_numpy_over_compiled']:.2f}x faster, closed loop "
            f"{tg['ratio_rtf_compiled_over_numpy']:.2f}x faster"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
