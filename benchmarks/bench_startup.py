"""Start-up time of the light commands, against a bare ``import numpy, scipy.linalg``.

A listing or a description should cost about what the interpreter and numpy cost, not what
python-control, scipy.signal, cvxpy, torch, casadi or matplotlib cost. Measured, each as a
fresh process (wall time from spawn to exit, output discarded):

- ``bare``: ``python -c "import numpy, scipy.linalg"`` (the baseline);
- ``fsigc paths``: the reference listing;
- ``fsigc fmu info FMU``: the variable table of the built FMI 2 plant;
- ``fsigc-lmi check CERT``: the re-check of a certificate written once, before timing, by
  ``fsigc-lmi certify examples/lmi/seuret2013_constant.json``.

The runs are interleaved (one of each per round), so that a change in the machine's load hits
all of them alike. Prints best and median over the rounds and each command's ratio to the
baseline's (the target: within about 3x).

Run: ``.venv/bin/python benchmarks/bench_startup.py [--rounds N]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _script(name: str) -> str:
    """The console script next to this interpreter (the venv's), else fail loudly."""
    path = Path(sys.executable).with_name(name)
    if not path.is_file():
        raise SystemExit(f"{path} not found: install the package (scripts/setup) first")
    return str(path)


def _wall(cmd: list[str]) -> float:
    """Wall time of one run of ``cmd`` [s]; a failing command stops the benchmark."""
    t0 = time.perf_counter()
    done = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, check=False)
    dt = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} exited {done.returncode}: {done.stderr.decode()}")
    return dt


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=7, help="runs of each command (default 7)")
    args = p.parse_args()

    from fsigc.fmu.locate import fmu_path

    fmu = fmu_path(fmi_version=2)
    with tempfile.TemporaryDirectory() as tmp:
        cert = Path(tmp) / "cert.json"
        system = ROOT / "examples" / "lmi" / "seuret2013_constant.json"
        subprocess.run(
            [_script("fsigc-lmi"), "certify", str(system), "--out", str(cert)],
            stdout=subprocess.DEVNULL,
            check=True,
        )
        commands = {
            "bare import numpy, scipy.linalg": [
                sys.executable, "-c", "import numpy, scipy.linalg",
            ],
            "fsigc paths": [_script("fsigc"), "paths"],
            "fsigc fmu info": [_script("fsigc"), "fmu", "info", str(fmu)],
            "fsigc-lmi check": [_script("fsigc-lmi"), "check", str(cert)],
        }  # fmt: skip
        for cmd in commands.values():  # warm the file cache and the byte-code caches
            _wall(cmd)
        times: dict[str, list[float]] = {name: [] for name in commands}
        for _ in range(args.rounds):
            for name, cmd in commands.items():
                times[name].append(_wall(cmd))

    base = "bare import numpy, scipy.linalg"
    b_best, b_med = min(times[base]), statistics.median(times[base])
    load = os.getloadavg()
    print(
        f"start-up wall time, {args.rounds} interleaved rounds; load average "
        f"{load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} cores"
    )
    print(f"{'command':<34} {'best s':>7} {'median s':>9} {'best/bare':>10} {'median/bare':>12}")
    for name, ts in times.items():
        best, med = min(ts), statistics.median(ts)
        print(f"{name:<34} {best:7.3f} {med:9.3f} {best / b_best:10.2f} {med / b_med:12.2f}")


if __name__ == "__main__":
    main()
