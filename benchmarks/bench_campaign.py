"""Throughput of the campaign engine: flights per minute on 1 and 2 local Dask workers.

Usage::

    .venv/bin/python benchmarks/bench_campaign.py [--runs 24] [--duration 10] [--rounds 3]

The same dispersion campaign (sinusoid, PID and IGC-MPC, dispersed mass, wind, delay, sensor
noise) is flown, in each round and in this order:

1. a bare serial loop in this process: ``fly_draw`` of every flight, nothing else (the
   baseline);
2. the engine in this process (``workers=0``): the same flights with the result rows streamed
   to ``runs.jsonl`` (one fsync'd line each);
3. the engine on a local cluster of 1 worker, then of 2 workers (started before the round and
   warmed up with one flight per worker, so the timing is the campaign, not the start-up,
   which is reported apart); rows streamed to disk as they come back.

Reported: flights per minute of each, the scaling ratio 2 workers / 1 worker, and the
engine's per-run overhead against the bare loop (in this process and on one worker), the
median over the rounds. The machine is shared: ratios within a round are what to read. Wall
time depends on how much of the cores other processes leave, so the CPU time is measured too
(this process's, plus every worker's from ``os.times``): CPU seconds per flight against the
bare loop's is the engine's overhead whatever the load, and the CPU the workers got per wall
second (``cores used``) says how many cores the machine actually gave them.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fsigc.experiments.engine import Engine  # noqa: E402
from fsigc.experiments.montecarlo import (  # noqa: E402
    CampaignSpec,
    _row_of,
    flights,
    fly_draw,
)
from fsigc.experiments.results import ResultStore  # noqa: E402


def _spec(runs: int, duration: float) -> CampaignSpec:
    return CampaignSpec.from_dict(
        {
            "scenario": "sinusoid",
            "controllers": ["pid", "igc-mpc"],
            "runs": runs,
            "duration": duration,
            "dispersions": {
                "mass": {"dist": "uniform", "low": 2.2, "high": 2.8},
                "wind_speed": {"dist": "uniform", "low": 0.0, "high": 4.0},
                "wind_direction": {"dist": "uniform", "low": 0.0, "high": 360.0},
                "delay_steps": {"dist": "integers", "low": 4, "high": 6},
                "pos_std": {"dist": "lognormal", "median": 0.1, "sigma": 0.3},
            },
        }
    )


def _cpu(engine: Engine | None) -> float:
    """CPU seconds used so far by this process and the engine's workers."""
    t = os.times()
    total = t.user + t.system
    if engine is not None and engine.client is not None:
        for w in engine.client.run(os.times).values():
            total += w[0] + w[1]
    return total


def _bare(items: list) -> tuple[float, float]:
    c0, t0 = _cpu(None), time.perf_counter()
    for flight in items:
        fly_draw(flight)
    return time.perf_counter() - t0, _cpu(None) - c0


def _engine(engine: Engine, items: list, out: Path) -> tuple[float, float]:
    store = ResultStore(out)
    c0, t0 = _cpu(engine), time.perf_counter()
    with store:
        engine.map(
            fly_draw,
            list(enumerate(items)),
            on_outcome=lambda o: store.append(_row_of(items[o.key], o)),
        )
    return time.perf_counter() - t0, _cpu(engine) - c0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=24, help="draws (x 2 controllers)")
    ap.add_argument("--duration", type=float, default=10.0, help="flight time [s]")
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    spec = _spec(args.runs, args.duration)
    items = flights(spec)
    n = len(items)
    print(f"{n} flights of {args.duration:g} s (pid, igc-mpc; dispersed), {args.rounds} rounds")
    fly_draw(items[0])  # compile / load the kernels of this process
    fly_draw(items[1])
    res: dict[str, list[float]] = {"bare": [], "engine0": [], "w1": [], "w2": []}
    cpu: dict[str, list[float]] = {k: [] for k in res}
    load0 = os.getloadavg()[0]
    startup: dict[int, list[float]] = {1: [], 2: []}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            wall, c = _bare(items)
            res["bare"].append(wall)
            cpu["bare"].append(c)
            with Engine(workers=0) as e0:
                wall, c = _engine(e0, items, Path(tmp) / f"e0-{r}.jsonl")
                res["engine0"].append(wall)
                cpu["engine0"].append(c)
            for k in (1, 2):
                t0 = time.perf_counter()
                with Engine(workers=k) as ek:
                    ek.client.wait_for_workers(k)
                    ek.map(fly_draw, [(i, items[i % 2]) for i in range(2 * k)], batch_size=1)
                    startup[k].append(time.perf_counter() - t0)
                    wall, c = _engine(ek, items, Path(tmp) / f"w{k}-{r}.jsonl")
                    res[f"w{k}"].append(wall)
                    cpu[f"w{k}"].append(c)
            row = {key: v[-1] for key, v in res.items()}
            print(
                f"round {r + 1}: bare {row['bare']:.2f} s, engine in-process "
                f"{row['engine0']:.2f} s, 1 worker {row['w1']:.2f} s, 2 workers {row['w2']:.2f} s"
                f" (scaling {row['w1'] / row['w2']:.2f}x, 1-worker overhead "
                f"{100 * (row['w1'] / row['bare'] - 1):+.1f} %); CPU s: "
                + ", ".join(f"{k} {v[-1]:.2f}" for k, v in cpu.items())
                + f"; cores used by 2 workers {cpu['w2'][-1] / row['w2']:.2f}"
            )
    med = {k: statistics.median(v) for k, v in res.items()}
    fpm = {k: 60 * n / v for k, v in med.items()}
    scaling = [a / b for a, b in zip(res["w1"], res["w2"], strict=True)]
    over1 = [a / b - 1 for a, b in zip(res["w1"], res["bare"], strict=True)]
    over0 = [a / b - 1 for a, b in zip(res["engine0"], res["bare"], strict=True)]
    print(
        f"median: bare loop {fpm['bare']:.0f} flights/min, engine in-process "
        f"{fpm['engine0']:.0f}, 1 worker {fpm['w1']:.0f}, 2 workers {fpm['w2']:.0f}"
    )
    print(
        f"scaling 2 / 1 workers: {statistics.median(scaling):.2f}x (rounds: "
        f"{', '.join(f'{s:.2f}' for s in scaling)})"
    )
    print(
        f"engine overhead per run against the bare loop: in-process "
        f"{100 * statistics.median(over0):+.1f} %, on 1 worker "
        f"{100 * statistics.median(over1):+.1f} % (rounds: "
        f"{', '.join(f'{100 * o:+.1f}' for o in over1)} %)"
    )
    cpu_over = {
        k: statistics.median(a / b - 1 for a, b in zip(cpu[k], cpu["bare"], strict=True))
        for k in ("engine0", "w1", "w2")
    }
    used = [c / w for c, w in zip(cpu["w2"], res["w2"], strict=True)]
    print(
        "engine CPU per flight against the bare loop's (load-independent overhead): "
        f"in-process {100 * cpu_over['engine0']:+.1f} %, 1 worker {100 * cpu_over['w1']:+.1f} %,"
        f" 2 workers {100 * cpu_over['w2']:+.1f} % (client, scheduler and workers counted)"
    )
    print(
        f"cores the 2 workers got (CPU s per wall s): median {statistics.median(used):.2f}; "
        f"load average {load0:.1f} at the start, {os.getloadavg()[0]:.1f} at the end"
    )
    print(
        f"cluster start-up and warm-up (not in the above): 1 worker "
        f"{statistics.median(startup[1]):.1f} s, 2 workers {statistics.median(startup[2]):.1f} s"
    )


if __name__ == "__main__":
    main()
