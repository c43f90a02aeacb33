"""Real-time factor of the co-simulation loop and its wall-time split per control period.

Run: ``.venv/bin/python benchmarks/bench_cosim.py [--duration 10] [--repeat 5] [--json]``.

Everything in one process, on the paper's sinusoid at 100 Hz with 5 FMU sub-steps per control
period; the configurations are interleaved over ``repeat`` rounds (the machine is shared: a load
change then hits every row alike) and the median of each is reported.

Baselines (the same number of FMU sub-steps, constant hover inputs):

* ``fmpy bare``: fmpy's own ``setReal``/``doStep``/``getReal`` on an ``FMU2Slave`` (no fsigc
  code: the reference the ratios are taken against);
* ``PlantFMU step+outputs`` and ``PlantFMU advance``: the plant wrapper's two paths.

Closed loops (:class:`fsigc.simulation.Simulation`):

* ``stub loop``: a constant controller, the pass-through estimator and a noise-free sensor, so
  that nearly all the time is the master, the attitude layer and the FMU;
* ``PID, pass-through`` and ``PID, SH-RAKF``: the paper's PID with the pass-through estimator
  and with the default square-root Sage–Husa filter;
* ``..., python inner loop``: the stub loop and ``PID, SH-RAKF`` again with
  ``inner_loop="python"`` (the attitude sub-steps and FMU calls in Python, not in the compiled
  inner loop of :mod:`fsigc.simulation.inner_loop`): the baseline of that loop.

Reported per row: wall time, real-time factor (simulated seconds per wall second, and per CPU
second of the process), ratio of the wall time to ``fmpy bare``, and for the closed loops the
``SimResult.timing`` split in µs per control period — including ``fmu+attitude+master``, the
part this loop owns (its budget: at most 70 µs per period) — and the PID's controller time.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import tempfile
import time
from typing import Any

import fsigc.cli  # noqa: F401  (first: one BLAS thread, as the fsigc command runs)

# isort: split
import numpy as np

HOVER = 2.5 * 9.81
PARTS = ("fmu", "attitude", "master", "controller", "estimator", "sensor")
GOAL_FAM_US = 70.0


def _fmpy_bare(fmu_file: str, n_sub: int, h: float) -> tuple[float, float]:
    """``n_sub`` fmpy set/doStep/get cycles: (wall, cpu) seconds."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from fsigc.simulation.plant import INPUTS, OUTPUTS

    md = read_model_description(fmu_file)
    tmp = tempfile.mkdtemp(prefix="fsigc-bench-cosim-")
    try:
        slave = FMU2Slave(
            guid=md.guid,
            unzipDirectory=extract(fmu_file, unzipdir=tmp),
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName="bench",
        )
        vr = {v.name: v.valueReference for v in md.modelVariables}
        u_vr, y_vr = [vr[n] for n in INPUTS], [vr[n] for n in OUTPUTS]
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.setReal([vr["z0"], vr["thrust0"]], [10.0, HOVER])
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        u = [HOVER, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        t = 0.0
        c0, w0 = time.process_time(), time.perf_counter()
        for _ in range(n_sub):
            slave.setReal(u_vr, u)
            slave.doStep(t, h)
            slave.getReal(y_vr)
            t += h
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        slave.terminate()
        slave.freeInstance()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return wall, cpu


def _plant_bare(plant: Any, n_sub: int, h: float, fast: bool) -> tuple[float, float]:
    """``n_sub`` sub-steps through PlantFMU (``advance`` or ``step`` + ``outputs``)."""
    plant.start({"z0": 10.0, "thrust0": HOVER})
    u = [HOVER, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    if fast:
        buf = plant.input_buffer
        for i, x in enumerate(u):
            buf[i] = x
    c0, w0 = time.process_time(), time.perf_counter()
    if fast:
        for _ in range(n_sub):
            plant.advance(h)
    else:
        for _ in range(n_sub):
            plant.step(u, h)
            plant.outputs()
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    plant.stop()
    return wall, cpu


class _Hold:
    """Stub controller: a constant small acceleration."""

    name = "hold"

    def reset(self) -> None:
        pass

    def make_step(self, obs: Any, reference: Any) -> np.ndarray:
        return np.array([0.1, 0.0, 0.0])


class _Exact:
    """Stub sensor: the true position and velocity."""

    pos_std = vel_std = 0.1

    def measure(self, t: float, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.concatenate((p, v))


def _loop(label: str, ref: Any, cfg: Any, plant: Any, duration: float) -> dict[str, float]:
    from fsigc.control.pid import PIDController
    from fsigc.simulation import PassThroughEstimator, Simulation

    inner = "python" if label.endswith("python inner loop") else "auto"
    if label.startswith("stub loop"):
        sim = Simulation(
            ref,
            _Hold(),
            cfg,
            fmu=plant,
            estimator=PassThroughEstimator(),
            sensor=_Exact(),
            inner_loop=inner,
        )
    elif label == "PID, pass-through":
        sim = Simulation(ref, PIDController(), cfg, fmu=plant, estimator=PassThroughEstimator())
    else:
        sim = Simulation(ref, PIDController(), cfg, fmu=plant, inner_loop=inner)
    c0 = time.process_time()
    timing = dict(sim.run(duration).timing)
    timing["cpu"] = time.process_time() - c0
    return timing


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run")
    parser.add_argument("--repeat", type=int, default=5, help="interleaved rounds")
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    args = parser.parse_args(argv)

    from fsigc.fmu.locate import fmu_path
    from fsigc.paths import get_reference
    from fsigc.simulation import PlantFMU, SimConfig

    cfg = SimConfig()
    fmu_file = fmu_path(fmi_version=2)
    plant = PlantFMU(fmu_file)
    ref = get_reference("sinusoid")
    n_steps = int(args.duration / cfg.dt + 1e-9)
    n_sub, h = n_steps * cfg.substeps, cfg.dt / cfg.substeps
    bare: dict[str, list[tuple[float, float]]] = {
        "fmpy bare": [],
        "PlantFMU step+outputs": [],
        "PlantFMU advance": [],
    }
    loops: dict[str, list[dict[str, float]]] = {
        "stub loop": [],
        "PID, pass-through": [],
        "PID, SH-RAKF": [],
        "stub loop, python inner loop": [],
        "PID, SH-RAKF, python inner loop": [],
    }
    try:
        _loop("stub loop", ref, cfg, plant, 0.5)  # warm-up (imports, first-call costs)
        for _ in range(args.repeat):
            bare["fmpy bare"].append(_fmpy_bare(str(fmu_file), n_sub, h))
            bare["PlantFMU step+outputs"].append(_plant_bare(plant, n_sub, h, fast=False))
            if hasattr(plant, "advance"):  # absent before the fast loop (for comparisons)
                bare["PlantFMU advance"].append(_plant_bare(plant, n_sub, h, fast=True))
            for label in loops:
                loops[label].append(_loop(label, ref, cfg, plant, args.duration))
    finally:
        plant.close()

    base = statistics.median(w for w, _ in bare["fmpy bare"])
    results: dict[str, dict[str, float]] = {}
    for label, runs in bare.items():
        if not runs:
            continue
        wall = statistics.median(w for w, _ in runs)
        cpu = statistics.median(c for _, c in runs)
        results[label] = {
            "wall_s": wall,
            "real_time_factor": n_steps * cfg.dt / wall,
            "real_time_factor_cpu": n_steps * cfg.dt / cpu,
            "ratio_to_fmpy_bare": wall / base,
            "fmu_us_per_period": wall / n_steps * 1e6,
        }
    for label, runs in loops.items():
        med = {k: statistics.median(r[k] for r in runs) for k in (*PARTS, "total", "cpu")}
        fam = statistics.median(sum(r[k] for k in ("fmu", "attitude", "master")) for r in runs)
        row = {
            "wall_s": med["total"],
            "real_time_factor": n_steps * cfg.dt / med["total"],
            "real_time_factor_cpu": n_steps * cfg.dt / med["cpu"],
            "ratio_to_fmpy_bare": med["total"] / base,
            "fmu+attitude+master_us_per_period": fam / n_steps * 1e6,
        }
        for part in PARTS:
            row[f"{part}_us_per_period"] = med[part] / n_steps * 1e6
        results[label] = row

    if args.json:
        print(json.dumps({"duration": args.duration, "repeat": args.repeat, "results": results}))
        return 0
    print(
        f"simulated {args.duration:g} s per run ({n_steps} periods x {cfg.substeps} FMU "
        f"sub-steps), median of {args.repeat} interleaved rounds"
    )
    for label, row in results.items():
        line = (
            f"{label:<32} wall {row['wall_s']:7.3f} s  RTF {row['real_time_factor']:6.1f} "
            f"(CPU {row['real_time_factor_cpu']:6.1f})  x{row['ratio_to_fmpy_bare']:.2f} fmpy bare"
        )
        print(line)
        if label in loops:
            fam = row["fmu+attitude+master_us_per_period"]
            mark = "met" if fam <= GOAL_FAM_US else "missed"
            split = ", ".join(f"{p} {row[f'{p}_us_per_period']:.1f}" for p in PARTS)
            print(f"{'':<32} us/period: {split}")
            print(f"{'':<32} fmu+attitude+master {fam:.1f} us/period (goal <= 70: {mark})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
