"""``fsigc campaign``: a Monte Carlo campaign of dispersed flights on Dask.

``fsigc campaign SPEC.json --out DIR``, or without a spec file ``fsigc campaign --scenario NAME
--controllers a,b --runs N [--duration T] [--seed S] --out DIR``: N draws (a run seed and the
dispersed parameters of the spec), each flown by every controller through the plant FMU.

The spec (JSON)::

    {"scenario": "sinusoid", "controllers": ["pid", "igc-mpc"], "runs": 200, "duration": 20,
     "seed": 0, "dispersions": {"mass": {"dist": "uniform", "low": 2.2, "high": 2.8},
                                "wind_speed": {"dist": "uniform", "low": 0, "high": 4}},
     "bound": {"bound_m": 0.4, "per_step_probability": 0.999}}

Options given on the command line replace the spec's fields. Dispersed parameters and
distributions: ``fsigc.experiments.dispersion``. ``--certificate DIR`` takes the bound from an
``fsigc certify`` output: every run counts its steps inside it, and the summary gives the
fraction over all runs with a Clopper–Pearson interval, against the certificate's stated
per-step probability.

Execution: ``--jobs K`` (default: the machine's cores) starts a local Dask cluster of K
processes with one thread each; ``--jobs 0`` flies in this process; ``--scheduler
tcp://host:8786`` uses an existing cluster (``dask scheduler`` and ``dask worker`` started as
Dask documents, the workers importing the same fsigc). Each worker loads the FMU once.

Output: ``DIR/spec.json``, ``DIR/runs.jsonl`` (one row per run, appended as each run finishes:
seed, drawn parameters, metrics, status, error), then ``summary.json``, ``table.txt`` and the
figures ``error_cdf.png``, ``error_vs_params.png``, ``worst_runs.png``. A run that raises is
retried once and, if it fails again, recorded with its error. Ctrl-C, a lost worker or a lost
scheduler keep every finished run; ``--resume`` flies only the missing ones (same spec).

Exit status: 0 every run finished (failed runs are reported in the table; they are results), 2
bad input (named, nothing flown), 1 runs left unfinished (lost workers: ``--resume``), 130
interrupted.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

__all__ = ["register", "run"]


def _epilog() -> str:
    from fsigc.experiments.dispersion import DISTRIBUTIONS, PARAMETERS

    lines = ["dispersed parameters (the range each must stay in):"]
    for name, p in PARAMETERS.items():
        lo = "" if p.low == -float("inf") else f"{'>' if p.low_open else '>='} {p.low:g}"
        lines.append(f"  {name:<15} {p.unit:<8} {p.what}" + (f" ({lo})" if lo else ""))
    lines.append("distributions:")
    for name, (req, opt) in DISTRIBUTIONS.items():
        args = ", ".join([*req, *(f"[{o}]" for o in opt)])
        lines.append(f'  {{"dist": "{name}", {args}}}')
    return "\n".join(lines)


def register(subparsers: Any) -> None:
    """Add the ``campaign`` command."""
    p = subparsers.add_parser(
        "campaign",
        help="Monte Carlo campaign of dispersed flights on Dask (local or a cluster)",
        description=__doc__,
        epilog=_epilog(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("spec", nargs="?", type=Path, default=None, help="campaign spec (JSON)")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--scenario", default=None, help="scenario name (replaces the spec's)")
    p.add_argument("--controllers", default=None, help="comma-separated controller names")
    p.add_argument("--runs", type=int, default=None, help="number of draws")
    p.add_argument("--duration", type=float, default=None, help="flight time [s]")
    p.add_argument("--seed", type=int, default=None, help="campaign seed (default 0)")
    p.add_argument("--skip", type=float, default=None, help="metrics skip this transient [s]")
    p.add_argument(
        "--certificate",
        type=Path,
        default=None,
        help="fsigc certify output (directory or summary.json): count steps in its bound",
    )
    group = p.add_mutually_exclusive_group()
    group.add_argument(
        "--jobs",
        type=int,
        default=None,
        help="local Dask workers (default: the cores; 0: in this process)",
    )
    group.add_argument("--scheduler", default=None, help="address of a running Dask scheduler")
    p.add_argument("--batch-size", type=int, default=None, help="runs per Dask task")
    p.add_argument("--resume", action="store_true", help="fly only the runs DIR lacks")
    p.add_argument("--no-plots", action="store_true", help="do not write the figures")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _spec_data(args: argparse.Namespace) -> dict[str, Any]:
    from fsigc.experiments.montecarlo import CampaignSpecError, bound_from_certificate, load_spec

    data: dict[str, Any] = load_spec(args.spec) if args.spec is not None else {}
    if args.scenario is not None:
        data["scenario"] = args.scenario
    if args.controllers is not None:
        data["controllers"] = [c.strip() for c in args.controllers.split(",") if c.strip()]
    for key in ("runs", "duration", "seed", "skip"):
        if getattr(args, key) is not None:
            data[key] = getattr(args, key)
    if args.certificate is not None:
        data["bound"] = bound_from_certificate(args.certificate)
    if args.spec is None:
        missing = [k for k in ("scenario", "controllers", "runs") if k not in data]
        if missing:
            raise CampaignSpecError(
                f"give a SPEC.json or --{' --'.join(missing)} (missing: {', '.join(missing)})"
            )
    return data


def _report(result: Any, out: Path, plots: bool) -> list[Path]:
    import json

    from fsigc.experiments.results import bound_fraction, format_summary, summarize

    spec = result.spec
    summary = summarize(result.rows, spec.controllers)
    text = format_summary(summary)
    lines = [text]
    bounds = {}
    if spec.bound is not None:
        for name in spec.controllers:
            frac = bound_fraction(result.rows, name)
            if frac is None:
                continue
            bounds[name] = frac
            lo, hi = frac["interval"]
            stated = spec.bound.get("per_step_probability")
            lines.append(
                f"{name}: {frac['inside']} of {frac['steps']} steps inside the bound "
                f"{spec.bound['bound_m']:.4g} m: {frac['fraction']:.5f} (95 % Clopper–Pearson "
                f"[{lo:.5f}, {hi:.5f}])"
                + ("" if stated is None else f"; stated per-step probability >= {stated:g}")
            )
    failures = [r for r in result.rows if r["status"] != "ok"]
    for r in failures[:5]:
        lines.append(f"failed: draw {r['draw']} {r['controller']} seed {r['seed']}: {r['error']}")
    if len(failures) > 5:
        lines.append(f"... {len(failures) - 5} more failed runs in runs.jsonl")
    report = "\n".join(lines)
    paths = [out / "table.txt", out / "summary.json"]
    paths[0].write_text(report + "\n")
    paths[1].write_text(
        json.dumps(
            {"spec": spec.as_dict(), "controllers": summary, "bound_fraction": bounds},
            indent=1,
            allow_nan=True,
        )
        + "\n"
    )
    print(report)
    if plots:
        from fsigc.experiments.mc_figures import write_figures

        paths += write_figures(result, summary, out)
    return paths


def run(args: argparse.Namespace) -> int:
    """Carry out ``fsigc campaign``; returns the exit status."""
    import os

    from fsigc.cli._common import check_out_dir
    from fsigc.experiments.montecarlo import CampaignSpec, run_dispersion_campaign

    out: Path = args.out
    state: dict[str, Any] = {"flown": 0, "failed": 0, "started": False, "before": 0}
    bar: list[Any] = []

    def start(todo: int, before: int) -> None:
        state.update(started=True, before=before, todo=todo)
        if before:
            print(f"fsigc campaign: {before} runs already in {out}; flying the {todo} missing",
                  file=sys.stderr)  # fmt: skip
        if not args.quiet and todo:
            from tqdm import tqdm

            bar.append(tqdm(total=todo, unit="run", desc="campaign", file=sys.stderr))

    def row(r: dict[str, Any]) -> None:
        state["flown"] += 1
        state["failed"] += r["status"] != "ok"
        if bar:
            bar[0].set_postfix(failed=state["failed"], refresh=False)
            bar[0].update(1)

    try:
        check_out_dir(out)
        spec = CampaignSpec.from_dict(_spec_data(args))
        jobs = args.jobs if args.jobs is not None else (os.cpu_count() or 1)
        if jobs < 0:
            raise ValueError(f"--jobs must be >= 0, got {jobs}")
        result = run_dispersion_campaign(
            spec, out, workers=jobs, scheduler=args.scheduler, resume=args.resume,
            batch_size=args.batch_size, on_row=row, on_start=start,
        )  # fmt: skip
    except KeyboardInterrupt:
        if bar:
            bar[0].close()
        what = "nothing flown"
        if state["started"]:
            from fsigc.experiments.results import ResultStore, latest_rows

            # counted on disk: a row written just before the interrupt is kept and counted
            kept = len(latest_rows(ResultStore(out / "runs.jsonl").read()))
            what = f"kept the {kept} finished runs in {out / 'runs.jsonl'}; --resume flies the rest"
        print(f"fsigc campaign: interrupted; {what}", file=sys.stderr)
        return 130
    except ValueError as err:
        if bar:
            bar[0].close()
        print(f"fsigc campaign: error: {err}", file=sys.stderr)
        return 2
    if bar:
        bar[0].close()
    _report(result, out, plots=not args.no_plots and result.complete)
    total = spec.runs * len(spec.controllers)
    print(
        f"{result.flown} runs flown in {result.wall_time:.1f} s wall "
        f"({len(result.rows)} of {total} in {out / 'runs.jsonl'})"
    )
    if not result.complete:
        print(
            f"fsigc campaign: {total - len(result.rows)} runs unfinished ({result.lost} lost: "
            "a worker or the scheduler went away): run again with --resume"
            + (f"\n  Dask: {result.lost_reason[:300]}" if result.lost_reason else ""),
            file=sys.stderr,
        )
        return 1
    return 0
