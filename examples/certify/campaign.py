"""Campaign behind the figures of ``fsigc certify`` (long: minutes, not a test).

Usage::

    .venv/bin/fsigc certify --controller igc-mpc --scenario sinusoid --out build/certify/igc-mpc
    .venv/bin/python examples/certify/campaign.py build/certify/igc-mpc --runs 100 --duration 10
    .venv/bin/python examples/certify/campaign.py build/certify/igc-mpc --runs 1000 --jobs 2

1. Monte Carlo: ``--runs`` seeded co-simulations (seeds from 20000, disjoint from the data seeds
   of ``fsigc certify``) of the certified controller (igc-mpc, igc-nnmpc, pid, pid-ff, pid-fs)
   on the certified scenario; for every bound in the certificate (the split bound it uses, the
   peak bound it reports) the fraction of time the tracking error stays inside, with its 95 %
   Clopper–Pearson interval (steps taken as independent trials; consecutive steps of a flight
   are correlated, so the interval is optimistic), to compare with the stated per-step
   probability, and the ratio of the bound to the worst observed error (tightness). The runs
   fly on the campaign engine (``fsigc.experiments.engine``): ``--jobs K`` local Dask workers,
   or ``--scheduler ADDRESS`` an existing Dask cluster; each worker loads the FMU once.
2. Delay sweep: the controller tuned for the nominal delay (its predictor kept at the nominal
   number of commands, :class:`verification.monitor.AssumedDelayController`) flown with larger
   actual delays; the maximum error per delay, to compare with the certified maximum delay.

Writes ``campaign.json`` next to the certificate and prints a summary.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from fsigc.control.registry import ControllerContext
from fsigc.experiments.engine import Engine, worker_plant
from fsigc.experiments.results import clopper_pearson
from fsigc.paths import get_reference
from fsigc.simulation import SimConfig, Simulation, SimulationError
from verification.certify import build_controller
from verification.monitor import AssumedDelayController


def _run(name, opts, ref, ctx, delay, seed, duration, assumed=None):
    ctrl = build_controller(name, ctx, **opts)
    if assumed is not None:
        ctrl = AssumedDelayController(ctrl, assumed)
    cfg = SimConfig(dt=ctx.dt, delay=delay, seed=seed)
    try:
        log = Simulation(ref, ctrl, cfg, fmu=worker_plant(cfg.fmi_version)).run(duration).log
    except SimulationError as err:
        log = err.log
        return np.linalg.norm(np.asarray(log["e"]), axis=1), False
    e = np.linalg.norm(np.asarray(log["e"]), axis=1)
    return e, bool(np.all(np.isfinite(e)))


def _mc_run(job: tuple) -> tuple[np.ndarray, bool]:
    """One Monte Carlo flight on a worker: the error norm per step and whether it completed."""
    name, opts, scenario, dt, delay, seed, duration = job
    ctx = ControllerContext(dt=dt, delay=delay)
    return _run(name, opts, get_reference(scenario), ctx, delay, seed, duration)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cert_dir", type=Path)
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--delays", default="5,10,15,20,22,24,26,28,30,35,40")
    ap.add_argument("--delay-duration", type=float, default=20.0)
    ap.add_argument("--skip-mc", action="store_true")
    ap.add_argument("--jobs", type=int, default=1, help="local Dask workers (1: this process)")
    ap.add_argument("--scheduler", default=None, help="address of a running Dask scheduler")
    ap.add_argument("--skip-sweep", action="store_true", help="no delay sweep")
    ap.add_argument(
        "--option", action="append", default=[], metavar="KEY=VALUE",
        help="controller option added to the certificate's (numbers only), repeatable",
    )  # fmt: skip
    args = ap.parse_args()
    summary = json.loads((args.cert_dir / "summary.json").read_text())
    inp = summary["inputs"]
    name, scenario = inp["controller"], inp["scenario"]
    opts = dict(inp.get("options", {}))
    for kv in args.option:
        key, _, value = kv.partition("=")
        opts[key] = float(value)
    ctx = ControllerContext(dt=inp["dt"], delay=inp["delay"])
    ref = get_reference(scenario)
    bound = summary["ultimate_bound_m"]
    dist = summary["disturbance"]
    # every bound the certificate reports (split: used by default; peak: noise at its quantile)
    bounds = {k: v["ultimate_bound_m"] for k, v in dist.get("bounds", {}).items()
              if isinstance(v, dict) and "ultimate_bound_m" in v}  # fmt: skip
    bounds.setdefault(dist.get("bound_used", "used"), bound)
    out: dict = {"controller": name, "scenario": scenario, "bound_m": bound,
                 "bound_used": dist.get("bound_used"), "bounds_m": bounds}  # fmt: skip
    if not args.skip_mc:
        jobs = [(name, opts, scenario, inp["dt"], inp["delay"], 20_000 + i, args.duration)
                for i in range(args.runs)]  # fmt: skip
        workers = 0 if args.jobs == 1 else args.jobs
        with Engine(workers=workers, scheduler=args.scheduler) as engine:
            outcomes = sorted(engine.map(_mc_run, list(enumerate(jobs))), key=lambda o: o.key)
        errs, worst = [], 0.0
        for o in outcomes:
            if not o.ok:
                raise SystemExit(f"run {o.key} (seed {20_000 + o.key}) raised: {o.error}")
            e, ok = o.value
            errs.append(e)
            worst = max(worst, float(np.max(e)))
            if not ok:
                print(f"run {o.key} (seed {20_000 + o.key}) failed")
        all_e = np.concatenate(errs)
        per_bound = {}
        for kind, b in bounds.items():
            inside = int(np.count_nonzero(all_e <= b))
            per_bound[kind] = {
                "bound_m": b, "fraction_inside": inside / all_e.size,
                "clopper_pearson_95": list(clopper_pearson(inside, int(all_e.size))),
                "worst_run_fraction_inside": float(min(np.mean(e <= b) for e in errs)),
                "tightness": b / worst,
            }  # fmt: skip
        out["monte_carlo"] = {
            "runs": args.runs, "duration_s": args.duration,
            "seeds": [20_000, 20_000 + args.runs - 1],
            "worst_error_m": worst, "p99_error_m": float(np.quantile(all_e, 0.99)),
            "stated_probability": dist["per_step_probability"], "bounds": per_bound,
            "fraction_inside": per_bound[dist.get("bound_used", "used")]["fraction_inside"],
            "tightness": bound / worst,
        }  # fmt: skip
        print(f"Monte Carlo {args.runs} x {args.duration:g} s: worst error {worst:.4g} m")
        for kind, r in per_bound.items():
            lo, hi = r["clopper_pearson_95"]
            print(f"  {kind} bound {r['bound_m']:.4g} m: error inside for "
                  f"{100 * r['fraction_inside']:.3f} % of the time (95 % Clopper-Pearson "
                  f"[{100 * lo:.3f}, {100 * hi:.3f}] %; stated >= "
                  f"{100 * dist['per_step_probability']:.2f} %), worst run "
                  f"{100 * r['worst_run_fraction_inside']:.2f} %; bound / worst = "
                  f"{r['tightness']:.2f}")  # fmt: skip
    n0 = round(inp["delay"] / inp["dt"])
    sweep = []
    for d in () if args.skip_sweep else (int(x) for x in args.delays.split(",")):
        e, ok = _run(name, opts, ref, ctx, d * inp["dt"], 30_000, args.delay_duration, n0)
        sweep.append({"delay_steps": d, "delay_s": d * inp["dt"], "completed": ok,
                      "max_error_m": float(np.max(e)), "mean_error_m": float(np.mean(e)),
                      "final_error_m": float(e[-1])})  # fmt: skip
        print(f"actual delay {d * inp['dt']:.2f} s (tuned {n0 * inp['dt']:.2f} s): "
              f"max |e| {np.max(e):.4g} m, mean {np.mean(e):.4g} m"
              + ("" if ok else " (run failed)"))  # fmt: skip
    out["delay_sweep"] = sweep
    out["certified_max_delay"] = summary["max_delay"]
    md = summary["max_delay"]
    print(f"certified: exact constant-delay range up to {md.get('exact_s')} s; LMI interval "
          f"{md.get('lmi_s')} s")  # fmt: skip
    (args.cert_dir / "campaign.json").write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
