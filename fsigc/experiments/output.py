"""Everything a campaign writes: the table, the per-run metrics, the kept logs and the figures.

Files in the output directory:

=====================  ======================================================================
``table.csv``          one row per controller (:func:`fsigc.experiments.table.table_rows_flat`)
``table.json``         the same rows with the scenario and campaign settings
``runs.json``          every run's full metrics and counters; ``runs.csv`` the per-run table
``runs/``              ``<controller>_seed<k>.json``: each run's record, written when it ends
``logs/``              ``<controller>_seed<k>.csv`` for the kept seeds (SimLog CSV)
``trajectories.png``   3-D trajectories of the first kept seed (paper Fig. 1)
``errors.png``         error components per controller (paper Fig. 2)
``controls.png``       control inputs per controller (paper Fig. 4)
``summary.png``        mean and max error per controller over the seeds
=====================  ======================================================================

These are the names a campaign owns (:data:`OWNED_FILES`, and in ``runs/`` and ``logs/`` the
names ``<controller>_seed<k>.json`` / ``.csv``). :func:`clear_outputs` removes exactly them
before a new campaign writes into a directory, so that no file of an earlier campaign (more
seeds, other controllers) can pass for part of the new one; a directory holding anything else
is refused (:class:`OutputDirError`), so nothing of the user's is ever deleted.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import asdict
from pathlib import Path
from typing import Any

from fsigc.experiments.campaign import CampaignResult, RunRecord
from fsigc.experiments.table import (
    DISPLAY_NAMES,
    _json_default,
    aggregate,
    format_table,
    run_record,
    write_runs,
    write_table,
)

__all__ = [
    "OWNED_FILES",
    "OutputDirError",
    "campaign_summary",
    "campaign_title",
    "clear_outputs",
    "format_campaign",
    "write_campaign",
    "write_run",
]

OWNED_FILES = (
    "table.csv",
    "table.json",
    "runs.json",
    "runs.csv",
    "trajectories.png",
    "errors.png",
    "controls.png",
    "summary.png",
)
"""Files a campaign writes at the top of its output directory."""

_OWNED_DIRS = {"runs": re.compile(r".+_seed\d+\.json"), "logs": re.compile(r".+_seed\d+\.csv")}


class OutputDirError(ValueError):
    """An output directory a campaign cannot write into (a file, or foreign contents)."""


def clear_outputs(out_dir: str | os.PathLike[str]) -> list[Path]:
    """Remove what an earlier campaign wrote into ``out_dir``; refuse a directory of others'.

    Parameters
    ----------
    out_dir : path-like
        The campaign's output directory; it need not exist.

    Returns
    -------
    list of pathlib.Path
        The files removed (empty for a missing or empty directory).

    Raises
    ------
    OutputDirError
        If ``out_dir`` is an existing file, or holds anything that is not a campaign's output
        (the first such entry is named); nothing is removed then.
    """
    out = Path(out_dir)
    if not out.exists():
        return []
    if not out.is_dir():
        raise OutputDirError(f"{out} is an existing file, not a directory")
    owned: list[Path] = []
    for entry in sorted(out.iterdir()):
        pattern = _OWNED_DIRS.get(entry.name)
        if entry.is_file() and entry.name in OWNED_FILES:
            owned.append(entry)
        elif pattern is not None and entry.is_dir():
            for item in sorted(entry.iterdir()):
                if not (item.is_file() and pattern.fullmatch(item.name)):
                    raise OutputDirError(
                        f"{out} holds {item}, which is not an output of fsigc compare: use an "
                        "empty directory (or one written by fsigc compare)"
                    )
                owned.append(item)
        else:
            raise OutputDirError(
                f"{out} holds {entry}, which is not an output of fsigc compare: use an empty "
                "directory (or one written by fsigc compare)"
            )
    for path in owned:
        path.unlink()
    for name in _OWNED_DIRS:
        if (out / name).is_dir():
            (out / name).rmdir()
    return owned


def write_run(record: RunRecord, out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write one finished run: ``runs/<controller>_seed<k>.json`` and its log if kept.

    The JSON holds what ``runs.json`` holds for the run; the log goes to
    ``logs/<controller>_seed<k>.csv``, and is written first: the JSON marks a complete run.
    Each file is written under a temporary name and renamed, so an interrupted write leaves no
    truncated file (the temporary one is removed).

    Returns
    -------
    list of pathlib.Path
        The files written.
    """
    out = Path(out_dir)
    stem = f"{record.controller}_seed{record.seed}"
    paths = []
    if record.log is not None:
        (out / "logs").mkdir(parents=True, exist_ok=True)
        paths.append(_atomic(out / "logs" / f"{stem}.csv", record.log.to_csv))
    (out / "runs").mkdir(parents=True, exist_ok=True)
    text = json.dumps(run_record(record), indent=2, default=_json_default) + "\n"
    paths.append(_atomic(out / "runs" / f"{stem}.json", lambda tmp: tmp.write_text(text)))
    return paths


def _atomic(path: Path, write: Any) -> Path:
    """``write(tmp)`` then rename ``tmp`` to ``path``; no ``tmp`` is left if it is interrupted."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        write(tmp)
        tmp.replace(path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def campaign_title(result: CampaignResult) -> str:
    """``"<scenario>: <n> seeds x <T> s"`` for tables and figures."""
    return f"{result.scenario.name}: {len(result.seeds)} seeds x {result.duration:g} s"


def campaign_summary(result: CampaignResult) -> dict[str, Any]:
    """Scenario and settings of a campaign, as written next to the table."""
    scn = result.scenario
    first = scn.sim_config(seed=result.seeds[0])
    cfg = {k: v for k, v in asdict(first).items() if k != "seed"}
    return {
        "scenario": {
            "name": scn.name,
            "description": scn.description,
            "path": scn.path,
            "path_params": dict(scn.path_params),
            "sim_config": cfg,
        },
        "controllers": list(result.controllers),
        "seeds": list(result.seeds),
        "duration": result.duration,
        "wall_time": result.wall_time,
        **result.settings,
    }


def write_campaign(
    result: CampaignResult,
    out_dir: str | os.PathLike[str],
    figures: bool = True,
    per_run: bool = True,
) -> list[Path]:
    """Write the table, the runs, the kept logs and (optionally) the figures into ``out_dir``.

    Parameters
    ----------
    result : CampaignResult
    out_dir : path-like
    figures : bool
        Write the PNG figures.
    per_run : bool
        Write each run's ``runs/`` record and kept log too (:func:`write_run`); ``False``
        when they were written as the runs finished.

    Returns
    -------
    list of pathlib.Path
        The files written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = aggregate(result.runs, result.controllers)
    paths = write_table(rows, out, extra=campaign_summary(result))
    paths += write_runs(result.runs, out)
    kept = [r for r in result.runs if r.log is not None]
    if per_run:
        for r in result.runs:
            paths += write_run(r, out)
    if figures and kept:
        from fsigc.experiments.figures import save_comparison_figures

        seed = kept[0].seed
        logs = result.logs(seed)
        title = f"{campaign_title(result)} (seed {seed})"
        paths += save_comparison_figures(
            logs, rows, out, title=title, summary_title=campaign_title(result)
        )
    return paths


def format_campaign(result: CampaignResult) -> str:
    """The campaign's table as text, titled."""
    rows = aggregate(result.runs, result.controllers)
    labels = ", ".join(DISPLAY_NAMES.get(c, c) for c in result.controllers)
    return format_table(rows, title=f"{campaign_title(result)} — {labels}")
