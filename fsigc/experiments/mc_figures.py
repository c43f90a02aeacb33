"""Figures of a dispersion campaign (matplotlib, PNG).

* ``error_cdf.png``: the empirical CDF over runs of each run's mean and maximum tracking error,
  one curve per controller;
* ``error_vs_params.png``: each run's maximum error against each dispersed parameter (one
  panel per parameter that varies), one colour per controller;
* ``worst_runs.png``: each controller's worst run (largest maximum error), flown again from
  its draw (runs are pure functions of the draw): the trajectory against the reference and
  ``‖e‖(t)``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["write_figures"]


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _label(name: str) -> str:
    from fsigc.experiments.table import DISPLAY_NAMES

    return DISPLAY_NAMES.get(name, name)


def _ok(rows: Sequence[Mapping[str, Any]], name: str) -> list[Mapping[str, Any]]:
    return [r for r in rows if r["controller"] == name and r["status"] == "ok"]


def error_cdf(rows: Sequence[Mapping[str, Any]], controllers: Sequence[str], path: Path) -> Path:
    """Empirical CDFs of the runs' mean and max ‖e‖, per controller."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for ax, key, title in zip(axes, ("mean", "max"), ("mean ‖e‖ of a run", "max ‖e‖ of a run"),
                              strict=True):  # fmt: skip
        for name in controllers:
            x = np.sort([r["metrics"][key] for r in _ok(rows, name)])
            if x.size:
                ax.step(x, np.arange(1, x.size + 1) / x.size, where="post", label=_label(name))
        ax.set_xscale("log")
        ax.set_xlabel(f"{title} [m]")
        ax.set_ylabel("fraction of runs")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def error_vs_params(
    rows: Sequence[Mapping[str, Any]], controllers: Sequence[str], path: Path
) -> Path | None:
    """Each run's max ‖e‖ against every dispersed parameter that varies."""
    from fsigc.experiments.dispersion import PARAMETERS

    names = sorted({k for r in rows for k in r["params"]})
    names = [n for n in names if len({r["params"].get(n) for r in rows}) > 1]
    if not names:
        return None
    plt = _plt()
    cols = min(3, len(names))
    nrows = math.ceil(len(names) / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(4.2 * cols, 3.2 * nrows), squeeze=False,
                             constrained_layout=True)  # fmt: skip
    for ax, param in zip(axes.flat, names, strict=False):
        for name in controllers:
            ok = _ok(rows, name)
            ax.scatter([r["params"][param] for r in ok], [r["metrics"]["max"] for r in ok], s=8,
                       alpha=0.6, label=_label(name))  # fmt: skip
        unit = PARAMETERS[param].unit if param in PARAMETERS else ""
        ax.set_xlabel(f"{param} [{unit}]" if unit and unit != "-" else param)
        ax.set_ylabel("max ‖e‖ [m]")
        ax.set_yscale("log")
        ax.grid(True, alpha=0.3)
    for ax in list(axes.flat)[len(names) :]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize="small")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def worst_runs(result: Any, summary: Sequence[Mapping[str, Any]], path: Path) -> Path | None:
    """Trajectory and ‖e‖(t) of each controller's worst run, flown again from its draw."""
    from fsigc.experiments.montecarlo import refly

    worst = [(s["controller"], s["worst_draw"]) for s in summary if s["worst_draw"] is not None]
    if not worst:
        return None
    plt = _plt()
    fig, axes = plt.subplots(len(worst), 2, figsize=(11, 3.2 * len(worst)), squeeze=False,
                             constrained_layout=True)  # fmt: skip
    for (name, draw), (ax_p, ax_e) in zip(worst, axes, strict=True):
        log, _ref = refly(result.spec, draw, name)
        p, r = np.asarray(log["p"]), np.asarray(log["p_ref"])
        t = np.asarray(log["t"])
        ax_p.plot(r[:, 0], r[:, 1], "k--", lw=1, label="reference")
        ax_p.plot(p[:, 0], p[:, 1], lw=1.2, label=_label(name))
        ax_p.set_xlabel("x [m]")
        ax_p.set_ylabel("y [m]")
        ax_p.set_title(f"{_label(name)}: worst run, draw {draw}")
        ax_p.axis("equal")
        ax_p.legend(fontsize="small")
        ax_e.plot(t, np.linalg.norm(np.asarray(log["e"]), axis=1))
        if result.spec.bound is not None:
            ax_e.axhline(result.spec.bound["bound_m"], color="r", ls=":", label="certified bound")
            ax_e.legend(fontsize="small")
        ax_e.set_xlabel("t [s]")
        ax_e.set_ylabel("‖e‖ [m]")
        ax_e.grid(True, alpha=0.3)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_figures(result: Any, summary: Sequence[Mapping[str, Any]], out: Path) -> list[Path]:
    """Write the campaign's figures into ``out``; the paths written."""
    rows, controllers = result.rows, result.spec.controllers
    paths = [error_cdf(rows, controllers, out / "error_cdf.png")]
    for p in (error_vs_params(rows, controllers, out / "error_vs_params.png"),
              worst_runs(result, summary, out / "worst_runs.png")):  # fmt: skip
        if p is not None:
            paths.append(p)
    return paths
