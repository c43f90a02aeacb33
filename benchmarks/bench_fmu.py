"""Cost of one control cycle of the plant FMU through fmpy, next to the raw C step.

A control cycle is what the co-simulation master does every 0.01 s: set the 7 inputs, one
doStep of 0.01 s (10 RK4 sub-steps at the default h_max), read the 20 outputs. The baselines,
measured in the same run on the same FMU binary:

- ``C doStep``: a small C driver, compiled here, that dlopens the FMU's shared library and
  times fmi2DoStep alone (no Python, no get/set);
- ``C cycle``: the same driver doing set 7 + doStep + get 20;
- ``ctypes doStep``: fmi2DoStep called from Python through ctypes, without get/set;

next to fmpy's own high-level calls and fsigc's :class:`~fsigc.simulation.plant.PlantFMU`
(``step`` + ``outputs``, and ``advance``, the co-simulation master's path).

Run: ``.venv/bin/python benchmarks/bench_fmu.py [--cycles N] [--repeats R]``. Prints the median
over repeats of microseconds per cycle and the ratio to the raw C step.
"""

from __future__ import annotations

import argparse
import ctypes
import shutil
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from fsigc.fmu import fmu_path
from fsigc.fmu.build import CFLAGS, source_dir
from fsigc.fmu.reference import INPUTS, OUTPUTS

H = 0.01

DRIVER = r"""
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c,
                   fmi2String m, ...) {
    (void)e; (void)n; (void)s; (void)c;
    fprintf(stderr, "%s\n", m);
}

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

#define LOAD(name) name##TYPE *p_##name = (name##TYPE *)dlsym(lib, #name); \
    if (!p_##name) { fprintf(stderr, "missing %s\n", #name); return 2; }

int main(int argc, char **argv) {
    void *lib;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c;
    fmi2ValueReference uvr[7] = {1, 2, 3, 4, 5, 6, 7}, yvr[20];
    fmi2Real u[7] = {25.0, 0.01, -0.01, 0.005, 0.1, -0.1, 0.0}, y[20];
    long n, k;
    int mode, i;
    double t = 0.0, t0, t1;
    if (argc != 5) return 2;
    lib = dlopen(argv[1], RTLD_NOW);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 2; }
    n = atol(argv[3]);
    mode = atoi(argv[4]); /* 0: doStep only, 1: set + doStep + get */
    for (i = 0; i < 20; i++) yvr[i] = 40 + i;
    {
        LOAD(fmi2Instantiate) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
        LOAD(fmi2ExitInitializationMode) LOAD(fmi2DoStep) LOAD(fmi2SetReal) LOAD(fmi2GetReal)
        LOAD(fmi2FreeInstance)
        c = p_fmi2Instantiate("bench", fmi2CoSimulation, argv[2], "", &cb, fmi2False, fmi2False);
        if (!c) return 3;
        p_fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
        p_fmi2EnterInitializationMode(c);
        p_fmi2ExitInitializationMode(c);
        p_fmi2SetReal(c, uvr, 7, u);
        t0 = now();
        for (k = 0; k < n; k++) {
            if (mode) p_fmi2SetReal(c, uvr, 7, u);
            if (p_fmi2DoStep(c, t, 0.01, fmi2True) != fmi2OK) return 4;
            if (mode) p_fmi2GetReal(c, yvr, 20, y);
            t += 0.01;
        }
        t1 = now();
        p_fmi2FreeInstance(c);
    }
    printf("%.6f\n", (t1 - t0) / (double)n * 1e6);
    return 0;
}
"""


def compile_driver(workdir: Path) -> Path:
    src = workdir / "driver.c"
    src.write_text(DRIVER)
    exe = workdir / "driver"
    flags = [f for f in CFLAGS if f not in ("-Werror", "-Wpedantic", "-fvisibility=hidden")]
    cmd = ["cc", *flags, f"-I{source_dir() / 'include'}", str(src), "-o", str(exe), "-ldl"]
    subprocess.run(cmd, check=True)
    return exe


def c_timing(exe: Path, lib: Path, guid: str, cycles: int, mode: int) -> float:
    done = subprocess.run(
        [str(exe), str(lib), guid, str(cycles), str(mode)], capture_output=True, text=True
    )
    if done.returncode != 0:
        raise RuntimeError(f"C driver failed ({done.returncode}): {done.stderr}")
    return float(done.stdout)


def fmpy_cycle(fmu: Path, unzipdir: str, cycles: int) -> float:
    md = read_model_description(str(fmu))
    is3 = md.fmiVersion.startswith("3")
    cls = FMU3Slave if is3 else FMU2Slave
    slave = cls(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier="Quadrotor")
    vr = {v.name: v.valueReference for v in md.modelVariables}
    u_vr, y_vr = [vr[n] for n in INPUTS], [vr[n] for n in OUTPUTS]
    u = [25.0, 0.01, -0.01, 0.005, 0.1, -0.1, 0.0]
    slave.instantiate()
    if is3:
        slave.enterInitializationMode()
        set_real, get_real = slave.setFloat64, slave.getFloat64
    else:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        set_real, get_real = slave.setReal, slave.getReal
    slave.exitInitializationMode()
    t = 0.0
    t0 = time.perf_counter()
    for _ in range(cycles):
        set_real(u_vr, u)
        slave.doStep(t, H)
        get_real(y_vr)
        t += H
    elapsed = time.perf_counter() - t0
    slave.terminate()
    slave.freeInstance()
    return elapsed / cycles * 1e6


def ctypes_do_step(fmu: Path, unzipdir: str, cycles: int) -> float:
    """fmi2DoStep through ctypes with argtypes declared, on an fmpy-instantiated slave."""
    md = read_model_description(str(fmu))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier="Quadrotor")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    slave.setReal([1], [25.0])
    lib = ctypes.CDLL(str(Path(unzipdir) / "binaries" / "linux64" / "Quadrotor.so"))
    do_step = lib.fmi2DoStep
    do_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
    do_step.restype = ctypes.c_int
    component = slave.component
    t = 0.0
    t0 = time.perf_counter()
    for _ in range(cycles):
        if do_step(component, t, H, 1) != 0:
            raise RuntimeError("fmi2DoStep failed")
        t += H
    elapsed = time.perf_counter() - t0
    slave.freeInstance()
    return elapsed / cycles * 1e6


def plant_cycle(fmu: Path, cycles: int, fast: bool) -> float:
    """fsigc's PlantFMU: ``step`` + ``outputs``, or ``advance`` (inputs in its ctypes buffer)."""
    from fsigc.simulation.plant import PlantFMU

    plant = PlantFMU(fmu)
    u = [25.0, 0.01, -0.01, 0.005, 0.1, -0.1, 0.0]
    try:
        plant.start({})
        buf = plant.input_buffer
        for i, x in enumerate(u):
            buf[i] = x
        t0 = time.perf_counter()
        if fast:
            for _ in range(cycles):
                plant.advance(H)
        else:
            for _ in range(cycles):
                plant.step(u, H)
                plant.outputs()
        elapsed = time.perf_counter() - t0
    finally:
        plant.close()
    return elapsed / cycles * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=5000, help="cycles per repeat")
    parser.add_argument("--repeats", type=int, default=7, help="repeats (median reported)")
    args = parser.parse_args()
    fmu2, fmu3 = fmu_path(2), fmu_path(3)
    guid = read_model_description(str(fmu2)).guid
    work = Path(tempfile.mkdtemp(prefix="fsigc-bench-fmu-"))
    try:
        exe = compile_driver(work)
        # extracted once: overwriting a shared library that is still mapped would crash
        unzip2 = extract(str(fmu2), unzipdir=str(work / "fmi2"))
        unzip3 = extract(str(fmu3), unzipdir=str(work / "fmi3"))
        lib = Path(unzip2) / "binaries" / "linux64" / "Quadrotor.so"
        runs: dict[str, list[float]] = {
            "C doStep (raw)": [],
            "C cycle: set 7 + doStep + get 20": [],
            "ctypes doStep only": [],
            "fmpy FMI 2 cycle: set 7 + doStep + get 20": [],
            "fmpy FMI 3 cycle: set 7 + doStep + get 20": [],
            "PlantFMU cycle: step + outputs": [],
            "PlantFMU cycle: advance": [],
        }
        for _ in range(args.repeats):  # interleaved, so load changes hit every row alike
            runs["C doStep (raw)"].append(c_timing(exe, lib, guid, args.cycles, 0))
            runs["C cycle: set 7 + doStep + get 20"].append(
                c_timing(exe, lib, guid, args.cycles, 1)
            )
            runs["ctypes doStep only"].append(ctypes_do_step(fmu2, unzip2, args.cycles))
            runs["fmpy FMI 2 cycle: set 7 + doStep + get 20"].append(
                fmpy_cycle(fmu2, unzip2, args.cycles)
            )
            runs["fmpy FMI 3 cycle: set 7 + doStep + get 20"].append(
                fmpy_cycle(fmu3, unzip3, args.cycles)
            )
            runs["PlantFMU cycle: step + outputs"].append(plant_cycle(fmu2, args.cycles, False))
            runs["PlantFMU cycle: advance"].append(plant_cycle(fmu2, args.cycles, True))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    base = statistics.median(runs["C doStep (raw)"])
    print(f"{args.cycles} cycles x {args.repeats} repeats, h = {H} s (10 RK4 sub-steps)")
    print(f"{'path':<44} {'median us':>10} {'min us':>8} {'x raw C':>8}")
    for name, values in runs.items():
        med = statistics.median(values)
        print(f"{name:<44} {med:>10.3f} {min(values):>8.3f} {med / base:>8.1f}")
    spread = np.ptp(runs["C doStep (raw)"]) / base
    print(f"raw C step: (max - min) / median over repeats = {100 * spread:.0f} %")


if __name__ == "__main__":
    main()
