"""``fsigc compare``: fly several controllers on one scenario and the same seeds; the table.

Prints the Table-1-like summary (mean over seeds ± sample std over seeds of each run's mean,
std, max and RMS of the tracking-error norm, the control input's std, solver fallbacks and NN
refusals) and writes into ``--out``: ``table.csv``, ``table.json``, ``runs.json``,
``runs.csv``, the logs of seed 0 (``logs/``) and the figures ``trajectories.png``,
``errors.png``, ``controls.png``, ``summary.png``.

IGC-NNMPC needs the weights written by ``fsigc train`` (default file:
``fsigc.nn.weights.default_weights_path()``, or ``--weights FILE``); without them the command
stops before flying anything and says so (it does not train on its own: training takes minutes
and its settings belong to ``fsigc train``).

The output directory: each run's record (``runs/<controller>_seed<k>.json``, and the log of
seed 0 in ``logs/``) is written as soon as the run finishes; the table, ``runs.json``,
``runs.csv`` and the figures when all have. ``--out`` must be empty, missing, or a directory
written by ``fsigc compare``: the files an earlier campaign wrote there (and only those: see
``fsigc.experiments.output``) are removed before flying, so no figure or log of an earlier
campaign with more seeds or other controllers is left to pass for this one's. A directory
holding anything else is refused, nothing deleted.

Execution: ``--jobs K`` flies the runs on a local Dask cluster of K worker processes (one
thread each, the FMU loaded once per worker; ``fsigc.experiments.engine``), ``--scheduler
ADDRESS`` on an existing Dask cluster; the table is the same bit for bit either way.

Ctrl-C stops the campaign: the finished runs stay on disk (``runs/``, ``logs/``, and
``runs.json`` and ``runs.csv`` of the finished runs); no table or figure is written; exit
status 130.

Exit status: 0 on success, 2 on bad input (unknown scenario or controller, seeds < 1,
a duration that is not positive or too long, --skip leaving no logged step, missing weights,
an unusable --out), 1 when a run fails mid-flight (the runs finished before it are kept as on
Ctrl-C), 130 interrupted.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

__all__ = ["register", "run"]


def _scalar(text: str) -> Any:
    low = text.strip().lower()
    if low in ("true", "false"):
        return low == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def _controller_option(text: str) -> tuple[str, str, Any]:
    name, sep, rest = text.partition(":")
    key, sep2, value = rest.partition("=")
    if not (sep and sep2 and name.strip() and key.strip()):
        raise argparse.ArgumentTypeError(
            f"expected CONTROLLER:KEY=VALUE (e.g. igc-mpc:horizon=20), got {text!r}"
        )
    return name.strip(), key.strip(), _scalar(value)


def _epilog() -> str:
    from fsigc.experiments.scenarios import list_scenarios

    lines = ["scenarios:"]
    for s in list_scenarios():
        lines.append(f"  {s.name:<14} {s.description} ({s.duration:g} s)")
    return "\n".join(lines)


def register(subparsers: Any) -> None:
    """Add the ``compare`` command."""
    p = subparsers.add_parser(
        "compare",
        help="compare controllers on a scenario over several seeds (the paper's Table 1)",
        description=__doc__,
        epilog=_epilog(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--scenario", required=True, help="scenario name (listed below)")
    p.add_argument("--seeds", type=int, default=10, help="number of seeds 0..N-1 (default 10)")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument(
        "--controllers",
        default="pid,pid-fs,igc-mpc,igc-nnmpc",
        help="comma-separated controller names (default pid,pid-fs,igc-mpc,igc-nnmpc)",
    )
    p.add_argument(
        "--duration", type=float, default=None, help="flight time [s] (default: the scenario's)"
    )
    p.add_argument("--weights", type=Path, default=None, help="NN weights file for igc-nnmpc")
    p.add_argument(
        "--controller-option",
        action="append",
        type=_controller_option,
        default=[],
        metavar="CONTROLLER:KEY=VALUE",
        help="factory option of one controller (repeatable), e.g. igc-nnmpc:disturbance_observer=3",
    )
    p.add_argument(
        "--jobs",
        type=int,
        default=1,
        help="local Dask workers, one process each (default 1: in this process)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        help="address of a running Dask scheduler (tcp://host:8786) whose workers fly the runs",
    )
    p.add_argument("--skip", type=float, default=0.0, help="metrics skip this transient [s]")
    p.add_argument("--no-plots", action="store_true", help="do not write the figures")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _keep_partial(runs: list[Any], out: Path, total: int, controllers: list[str]) -> str:
    """Write runs.json and runs.csv of the finished runs; the sentence saying what was kept."""
    from fsigc.experiments import write_runs
    from fsigc.experiments.output import write_run

    if not runs:
        return f"no run had finished; nothing kept in {out}"
    for record in runs:  # a run whose own files the interrupt cut short
        if not (out / "runs" / f"{record.controller}_seed{record.seed}.json").is_file():
            write_run(record, out)
    order = {name: i for i, name in enumerate(controllers)}
    write_runs(sorted(runs, key=lambda r: (order.get(r.controller, len(order)), r.seed)), out)
    return (
        f"kept the {len(runs)} finished runs of {total} in {out} (runs/, logs/, runs.json, "
        "runs.csv); no table or figures written"
    )


def run(args: argparse.Namespace) -> int:
    """Carry out ``fsigc compare``; returns the exit status."""
    from fsigc.cli._common import check_out_dir
    from fsigc.experiments import format_campaign, run_campaign, write_campaign
    from fsigc.experiments.output import clear_outputs, write_run
    from fsigc.simulation import SimulationError

    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    options: dict[str, dict[str, Any]] = {}
    for name, key, value in args.controller_option:
        options.setdefault(name, {})[key] = value
    out: Path = args.out
    finished: list[Any] = []
    total = [0]
    prepared = [False]

    def start(n_runs: int) -> None:
        # called once the settings are checked, before the first flight
        total[0] = n_runs
        removed = clear_outputs(out)
        out.mkdir(parents=True, exist_ok=True)
        prepared[0] = True
        if removed:
            print(
                f"fsigc compare: removed {len(removed)} files of an earlier campaign in {out}",
                file=sys.stderr,
            )

    written = [0]

    def keep(record: Any) -> None:
        finished.append(record)  # first: an interrupt while writing still keeps it
        written[0] += len(write_run(record, out))

    try:
        check_out_dir(out)
        result = run_campaign(
            args.scenario,
            controllers,
            seeds=args.seeds,
            duration=args.duration,
            controller_options=options,
            weights=args.weights,
            jobs=args.jobs,
            scheduler=args.scheduler,
            skip=args.skip,
            progress=not args.quiet and sys.stderr.isatty(),
            on_run=keep,
            on_start=start,
        )
    except KeyboardInterrupt:
        kept = (
            _keep_partial(finished, out, total[0], controllers) if prepared[0] else "nothing flown"
        )
        print(f"fsigc compare: interrupted; {kept}", file=sys.stderr)
        return 130
    except SimulationError as err:
        kept = _keep_partial(finished, out, total[0], controllers)
        print(f"fsigc compare: run failed: {err}\n  {kept}", file=sys.stderr)
        return 1
    except ValueError as err:
        # bad settings are found before the first flight; should a run still raise one, the
        # runs finished before it are kept as on an interrupt
        kept = f"\n  {_keep_partial(finished, out, total[0], controllers)}" if finished else ""
        print(f"fsigc compare: error: {err}{kept}", file=sys.stderr)
        return 2
    paths = write_campaign(result, out, figures=not args.no_plots, per_run=False)
    print(format_campaign(result))
    print(
        f"{len(result.runs)} runs in {result.wall_time:.1f} s wall; wrote "
        f"{len(paths) + written[0]} files into {out}"
    )
    return 0
