"""IGC-NNMPC against IGC-MPC where the NN input sits at the edge of its training box.

Flies the sinusoid (nominal plant, the loop of ``examples/certify/campaign.py``: default
``SimConfig`` with the given seed, controllers from the registry with their defaults) for
each seed and prints, per seed, the maximum tracking error of both controllers and the NN
correction's counters (steps outside the trusted box, steps fully refused, mean weight).

    PYTHONPATH=. .venv/bin/python benchmarks/bench_nn_edge.py --seeds 20297 --duration 20
    PYTHONPATH=. .venv/bin/python benchmarks/bench_nn_edge.py --first 20000 --count 50
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

from fsigc.control.registry import ControllerContext
from fsigc.paths import get_reference
from fsigc.simulation import SimConfig, SimulationError, simulate
from verification.certify import build_controller


def fly(name: str, seed: int, duration: float, path: str, options: dict) -> dict:
    """One run: max and mean error, the NN counters."""
    ctx = ControllerContext(dt=0.01, delay=0.05)
    ctrl = build_controller(name, ctx, **options)
    cfg = SimConfig(dt=ctx.dt, delay=ctx.delay, seed=seed)
    try:
        log = simulate(get_reference(path), ctrl, duration, cfg).log
        ok = True
    except SimulationError as err:
        log, ok = err.log, False
    e = np.linalg.norm(np.asarray(log["e"]), axis=1)
    out = {"max": float(np.max(e)), "mean": float(np.mean(e)), "ok": ok}
    corr = getattr(ctrl, "model_correction", None)
    if corr is not None:
        st = corr.stats
        out.update(
            calls=int(st["calls"]),
            out_of_range=int(st["out_of_range"]),
            refused=int(st.get("refused", st["out_of_range"])),
            weight_mean=float(corr.summary()["weight_mean"])
            if hasattr(corr, "summary")
            else math.nan,
        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="", help="comma-separated seeds")
    ap.add_argument("--first", type=int, default=20000)
    ap.add_argument("--count", type=int, default=0)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--path", default="sinusoid")
    ap.add_argument("--nn-option", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--json", default=None, help="write the per-seed figures here")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",") if s]
    seeds += list(range(args.first, args.first + args.count))
    nn_opts: dict = {}
    for kv in args.nn_option:
        k, _, v = kv.partition("=")
        try:
            nn_opts[k] = float(v)
        except ValueError:
            nn_opts[k] = v
    rows = []
    t0 = time.perf_counter()
    for seed in seeds:
        a = fly("igc-mpc", seed, args.duration, args.path, {})
        b = fly("igc-nnmpc", seed, args.duration, args.path, nn_opts)
        rows.append({"seed": seed, "igc-mpc": a, "igc-nnmpc": b})
        print(
            f"seed {seed}: max IGC-MPC {a['max']:.3f} m, IGC-NNMPC {b['max']:.3f} m "
            f"(mean {a['mean']:.3f} / {b['mean']:.3f} m; NN outside box {b['out_of_range']}, "
            f"refused {b['refused']} of {b['calls']}, mean weight {b['weight_mean']:.3f})",
            flush=True,
        )
    mx_a = np.array([r["igc-mpc"]["max"] for r in rows])
    mx_b = np.array([r["igc-nnmpc"]["max"] for r in rows])
    mn_a = np.array([r["igc-mpc"]["mean"] for r in rows])
    mn_b = np.array([r["igc-nnmpc"]["mean"] for r in rows])
    print(
        f"{len(rows)} seeds x {args.duration:g} s on {args.path}: worst max IGC-MPC "
        f"{mx_a.max():.3f} m, IGC-NNMPC {mx_b.max():.3f} m; mean of means {mn_a.mean():.4f} / "
        f"{mn_b.mean():.4f} m; runs of IGC-NNMPC above 0.407 m: {int(np.sum(mx_b > 0.407))}; "
        f"({time.perf_counter() - t0:.0f} s)"
    )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
