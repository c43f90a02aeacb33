"""IGC-NNMPC against IGC-MPC on waypoint paths never used in training.

For each waypoint file of ``benchmarks/paths`` (a closed 3-D trefoil knot, an open climbing
spiral, an open descending slalom) and each speed, flies both controllers on the nominal plant
(default ``SimConfig``, seed given) for the path's duration (at most ``--max-duration``) and
prints the mean and maximum tracking error of both and the NN correction's counters (steps
outside the training box and refused, mean weight, features out of range).

    PYTHONPATH=. .venv/bin/python benchmarks/bench_nn_paths.py --speeds 3,6,12,25
    PYTHONPATH=. .venv/bin/python benchmarks/bench_nn_paths.py --weights build/nn/weights.npz
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from fsigc.control.registry import ControllerContext
from fsigc.paths import load_waypoints
from fsigc.simulation import SimConfig, SimulationError, simulate
from verification.certify import build_controller

HERE = Path(__file__).resolve().parent / "paths"


def fly(name, ref, duration, seed, options, plant):
    ctx = ControllerContext(dt=0.01, delay=0.05)
    ctrl = build_controller(name, ctx, **options)
    cfg = SimConfig(dt=ctx.dt, delay=ctx.delay, seed=seed, plant_params=dict(plant))
    try:
        log = simulate(ref, ctrl, duration, cfg).log
        ok = True
    except SimulationError as err:
        log, ok = err.log, False
    e = np.linalg.norm(np.asarray(log["e"]), axis=1)
    out = {"mean": float(e.mean()), "max": float(e.max()), "ok": ok}
    corr = getattr(ctrl, "model_correction", None)
    if corr is not None:
        out["nn"] = corr.summary()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--paths", default="knot,spiral,slalom")
    ap.add_argument("--speeds", default="3,6,12,25")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--max-duration", type=float, default=30.0)
    ap.add_argument("--weights", default=None)
    ap.add_argument("--plant-param", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--nn-option", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    opts: dict = {"weights": args.weights} if args.weights else {}
    for kv in args.nn_option:
        k, _, v = kv.partition("=")
        opts[k] = v if v in ("true", "false") or not v.replace(".", "").isdigit() else float(v)
    plant = {k: float(v) for k, _, v in (kv.partition("=") for kv in args.plant_param)}
    rows, calls, out_total = [], 0, 0
    for name in args.paths.split(","):
        for speed in (float(s) for s in args.speeds.split(",")):
            ref = load_waypoints(HERE / f"{name}.json", speed=speed)
            dur = min(args.max_duration, ref.duration or args.max_duration)
            a = fly("igc-mpc", ref, dur, args.seed, {}, plant)
            b = fly("igc-nnmpc", ref, dur, args.seed, opts, plant)
            nn = b["nn"]
            calls += nn["calls"]
            out_total += nn["out_of_range"]
            feats = ", ".join(f"{k} {v}" for k, v in list(nn["features"].items())[:3])
            print(
                f"{name:7s} {speed:4.0f} m/s {dur:5.1f} s: mean IGC-MPC {a['mean']:.3f} m, "
                f"IGC-NNMPC {b['mean']:.3f} m (max {a['max']:.3f} / {b['max']:.3f}); NN outside "
                f"box {100 * nn['out_of_range_fraction']:5.1f} %, refused "
                f"{100 * nn['refused_fraction']:5.1f} %, weight {nn['weight_mean']:.3f} [{feats}]",
                flush=True,
            )
            rows.append({"path": name, "speed": speed, "igc-mpc": a, "igc-nnmpc": b})
    ratio = np.array([r["igc-nnmpc"]["mean"] / r["igc-mpc"]["mean"] for r in rows])
    print(
        f"all: NN outside box on {100 * out_total / max(calls, 1):.1f} % of {calls} steps; "
        f"IGC-NNMPC / IGC-MPC mean error: median {np.median(ratio):.3f}, worst {ratio.max():.3f}"
    )
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
