"""The Table-1-like summary of a campaign: aggregation over seeds, text, CSV and JSON.

For every controller and every quantity ``q`` of a run (below), the table gives the statistics
of ``q`` over the campaign's seeds: ``mean``, ``std`` (the sample standard deviation,
``ddof = 1``; 0 for a single seed), ``min`` and ``max``. Quantities per run:

=================  ========================================================================
``err_mean``       mean of the tracking-error norm ``‖e(t)‖ = ‖p(t) - r(t)‖`` [m]
``err_std``        its (population) standard deviation over the run [m]
``err_max``        its maximum over the run [m] (the table's "worst" is the max over seeds)
``err_rms``        its root mean square [m]
``u_std``          total standard deviation of the issued ``a_des``,
                   ``sqrt(σ_x² + σ_y² + σ_z²)`` (the root of the covariance trace) [m/s²]
``u_peak``         peak of ``‖a_des‖`` [m/s²]
``dist_mean``      mean distance to the path (projection) [m], when computed
``rtf``            real-time factor of the closed loop (simulated / wall seconds)
=================  ========================================================================

Counters (summed over the seeds) where the controller exposes them: ``solves`` and
``fallbacks`` (IGC-MPC's solver fallbacks), ``nn_calls`` and ``nn_out_of_range`` (steps where the
NN's input left its widened training box, so that its correction was faded or refused: the
``out_of_range`` of :meth:`fsigc.nn.controller.NNModelCorrection.summary`, as ``fsigc
simulate`` reports it). The text table shows them with their share of the steps and warns
(:func:`nn_warnings`) about a controller above
:data:`fsigc.nn.controller.OUT_OF_RANGE_WARNING` (5 %).
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # the records are only read here; campaign imports the flight code
    from fsigc.experiments.campaign import RunRecord

__all__ = [
    "COUNTERS",
    "DISPLAY_NAMES",
    "QUANTITIES",
    "aggregate",
    "format_table",
    "nn_warnings",
    "run_quantities",
    "run_record",
    "table_rows_flat",
    "write_runs",
    "write_table",
]

QUANTITIES = ("err_mean", "err_std", "err_max", "err_rms", "u_std", "u_peak", "dist_mean", "rtf")
"""Per-run quantities aggregated over the seeds (see the module notes)."""

COUNTERS = ("solves", "fallbacks", "nn_calls", "nn_out_of_range")
"""Controller counters summed over the seeds, when exposed."""

DISPLAY_NAMES = {
    "pid": "PID",
    "pid-ff": "PID+FF",
    "pid-fs": "PID+FS",
    "igc-mpc": "IGC-MPC",
    "igc-nnmpc": "IGC-NNMPC",
}
"""Registry name → the paper's label."""


def run_quantities(metrics: Mapping[str, Any], real_time_factor: float = float("nan")) -> dict:
    """The per-run quantities of :data:`QUANTITIES` from one run's metrics.

    Parameters
    ----------
    metrics : mapping
        :func:`fsigc.metrics.compute_metrics` output.
    real_time_factor : float
        The run's simulated seconds per wall second.
    """
    en = metrics["error_norm"]
    ctl = metrics["control"]
    dist = metrics.get("path_distance")
    return {
        "err_mean": float(en["mean"]),
        "err_std": float(en["std"]),
        "err_max": float(en["max"]),
        "err_rms": float(en["rms"]),
        "u_std": float(np.sqrt(sum(float(s) ** 2 for s in ctl["std"].values()))),
        "u_peak": float(ctl["norm_peak"]),
        "dist_mean": float(dist["mean"]) if dist else float("nan"),
        "rtf": float(real_time_factor),
    }


def _spread(values: Sequence[float]) -> dict[str, float]:
    x = np.asarray(values, dtype=float)
    return {
        "mean": float(np.mean(x)),
        "std": float(np.std(x, ddof=1)) if x.size > 1 else 0.0,
        "min": float(np.min(x)),
        "max": float(np.max(x)),
    }


def aggregate(runs: Sequence[Any], controllers: Sequence[str] | None = None) -> list[dict]:
    """One table row per controller from the campaign's runs.

    Parameters
    ----------
    runs : sequence of RunRecord
        Each with ``controller``, ``seed``, ``metrics``, ``counters`` and
        ``real_time_factor``.
    controllers : sequence of str, optional
        Row order (default: order of first appearance).

    Returns
    -------
    list of dict
        ``{"controller", "label", "runs", "seeds", <quantity>: {"mean", "std", "min", "max"},
        <counter>: total or None}`` per controller.

    Raises
    ------
    ValueError
        No runs, or a controller listed without runs.
    """
    if not runs:
        raise ValueError("runs must not be empty")
    if controllers is None:
        controllers = list(dict.fromkeys(r.controller for r in runs))
    rows = []
    for name in controllers:
        mine = [r for r in runs if r.controller == name]
        if not mine:
            raise ValueError(f"controller {name!r} has no runs")
        q = [run_quantities(r.metrics, r.real_time_factor) for r in mine]
        row: dict[str, Any] = {
            "controller": name,
            "label": DISPLAY_NAMES.get(name, name),
            "runs": len(mine),
            "seeds": [int(r.seed) for r in mine],
        }
        for key in QUANTITIES:
            row[key] = _spread([qi[key] for qi in q])
        for key in COUNTERS:
            vals = [r.counters[key] for r in mine if key in r.counters]
            row[key] = int(sum(vals)) if len(vals) == len(mine) else None
        rows.append(row)
    return rows


def table_rows_flat(rows: Sequence[Mapping[str, Any]]) -> tuple[list[str], list[list[Any]]]:
    """Header and rows of the CSV form: ``<quantity>_<stat>`` columns, then the counters."""
    header = ["controller", "label", "runs"]
    header += [f"{q}_{s}" for q in QUANTITIES for s in ("mean", "std", "min", "max")]
    header += list(COUNTERS)
    out = []
    for row in rows:
        line: list[Any] = [row["controller"], row["label"], row["runs"]]
        line += [row[q][s] for q in QUANTITIES for s in ("mean", "std", "min", "max")]
        line += ["" if row[c] is None else row[c] for c in COUNTERS]
        out.append(line)
    return header, out


def _pm(d: Mapping[str, float], digits: int) -> str:
    return f"{d['mean']:.{digits}f} ± {d['std']:.{digits}f}"


#: Share of NN steps outside the training box above which the table warns (the value of
#: ``fsigc.nn.controller.OUT_OF_RANGE_WARNING``, repeated so this module does not import the NN).
NN_WARNING = 0.05


def _nn_cell(row: Mapping[str, Any]) -> str:
    n_out, calls = row["nn_out_of_range"], row["nn_calls"]
    if n_out is None:
        return "-"
    if not calls:
        return str(n_out)
    return f"{n_out} ({100 * n_out / calls:.1f} %)"


def nn_warnings(rows: Sequence[Mapping[str, Any]], threshold: float = NN_WARNING) -> list[str]:
    """One warning per controller whose NN input left its training box on more than
    ``threshold`` of its steps (summed over the seeds)."""
    out = []
    for row in rows:
        n_out, calls = row.get("nn_out_of_range"), row.get("nn_calls")
        if n_out is not None and calls and n_out / calls > threshold:
            out.append(
                f"warning: {row['label']}: the NN input left its training box on "
                f"{100 * n_out / calls:.1f} % of the steps (more than {100 * threshold:g} %; "
                "its correction was faded or refused there): `fsigc simulate` on one seed "
                "names the features out of range; train on data covering this flight "
                "(`fsigc train`)"
            )
    return out


def format_table(rows: Sequence[Mapping[str, Any]], title: str = "", digits: int = 3) -> str:
    """A plain-text table in the layout of the paper's Table 1 (with our columns added).

    Each cell ``a ± b`` is the mean over the seeds ± the sample standard deviation over the
    seeds; "worst" is the largest per-run maximum over the seeds.
    """
    head = (
        "Controller",
        "Mean error (m)",
        "Std dev (m)",
        "Max error (m)",
        "worst (m)",
        "RMS (m)",
        "u std (m/s²)",
        "fallbacks",
        "NN outside box",
    )
    body = [
        [
            row["label"],
            _pm(row["err_mean"], digits),
            _pm(row["err_std"], digits),
            _pm(row["err_max"], digits),
            f"{row['err_max']['max']:.{digits}f}",
            _pm(row["err_rms"], digits),
            _pm(row["u_std"], digits),
            "-" if row["fallbacks"] is None else str(row["fallbacks"]),
            _nn_cell(row),
        ]
        for row in rows
    ]
    # every column as wide as its widest cell, two spaces apart
    widths = [max(len(c) for c in col) + 2 for col in zip(head, *body, strict=True)]
    lines = [title] if title else []
    for cells in (head, *body):
        lines.append("".join(f"{c:<{w}}" for c, w in zip(cells, widths, strict=True)).rstrip())
    n = rows[0]["runs"] if rows else 0
    lines.append(
        f"({n} seeds per controller; a ± b = mean over seeds ± sample std over seeds; "
        "worst = max over seeds; fallbacks = MPC solver fallbacks, NN outside box = steps with "
        "the NN input outside its training box (correction faded or refused), summed over "
        "seeds, with their share of the steps)"
    )
    lines += nn_warnings(rows)
    return "\n".join(lines)


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    return str(obj)


def write_table(
    rows: Sequence[Mapping[str, Any]],
    out_dir: str | os.PathLike[str],
    extra: Mapping[str, Any] | None = None,
) -> list[Path]:
    """Write ``table.csv`` and ``table.json`` (rows plus ``extra``, e.g. the settings)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    header, flat = table_rows_flat(rows)
    csv_path = out / "table.csv"
    with csv_path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for line in flat:
            w.writerow([repr(v) if isinstance(v, float) else v for v in line])
    json_path = out / "table.json"
    payload = {**(extra or {}), "table": list(rows)}
    json_path.write_text(json.dumps(payload, indent=2, default=_json_default) + "\n")
    return [csv_path, json_path]


def run_record(r: RunRecord) -> dict[str, Any]:
    """One run as the JSON object ``runs.json`` and ``runs/<controller>_seed<k>.json`` hold."""
    return {
        "controller": r.controller,
        "seed": int(r.seed),
        "wall_time": r.wall_time,
        "sim_time": r.sim_time,
        "real_time_factor": r.real_time_factor,
        "counters": dict(r.counters),
        "metrics": r.metrics,
    }


def write_runs(runs: Sequence[Any], out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write every run's metrics and counters: ``runs.json`` (full) and ``runs.csv`` (flat)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    records = [run_record(r) for r in runs]
    json_path = out / "runs.json"
    json_path.write_text(json.dumps(records, indent=2, default=_json_default) + "\n")
    csv_path = out / "runs.csv"
    with csv_path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["controller", "seed", *QUANTITIES, *COUNTERS])
        for r in runs:
            q = run_quantities(r.metrics, r.real_time_factor)
            w.writerow(
                [r.controller, r.seed, *(repr(q[k]) for k in QUANTITIES)]
                + [r.counters.get(c, "") for c in COUNTERS]
            )
    return [json_path, csv_path]
