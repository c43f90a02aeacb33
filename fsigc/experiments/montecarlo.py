"""Dispersion campaigns: N draws of a scenario's parameters, each flown by every controller.

A :class:`CampaignSpec` names a scenario, the controllers, the number of draws, the flight
duration, the campaign seed and the dispersions (:mod:`fsigc.experiments.dispersion`), and
optionally a certified bound to count steps against. :func:`run_dispersion_campaign` flies the
draws that ``runs.jsonl`` in the output directory does not hold yet on an
:class:`~fsigc.experiments.engine.Engine` and appends one row per run as it finishes::

    {"draw": 3, "controller": "pid", "seed": 3, "params": {"mass": 2.61, ...},
     "status": "ok", "attempts": 1, "error": null, "first_error": null,
     "metrics": {"mean": ..., "std": ..., "max": ..., "rms": ..., "path_mean": ...,
                 "path_max": ...},
     "counters": {...}, "steps": 200, "steps_inside": 200, "wall_time": 0.02}

Draw ``i`` is a pure function of ``(seed, i)``, and every run of a draw is a pure function of
the draw and the controller, so a resumed campaign, any subset of draws, and any number of
workers give the same rows bit for bit (``wall_time`` aside), provided the numerical libraries
run single-threaded in every process (as ``fsigc``'s command line and Dask's workers set them:
a multi-threaded BLAS may round a few products differently).
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fsigc.experiments.campaign import (
    _NN,
    CampaignError,
    _fly,
    _resolve_controllers,
    _Task,
    check_weights,
    controller_counters,
)
from fsigc.experiments.dispersion import Dispersion, apply_draw, parse_dispersions
from fsigc.experiments.engine import Engine, Outcome, worker_plant
from fsigc.experiments.results import ResultStore, latest_rows
from fsigc.experiments.scenarios import Scenario, get_scenario

__all__ = [
    "CampaignSpec",
    "CampaignSpecError",
    "DispersionCampaign",
    "fly_draw",
    "load_spec",
    "run_dispersion_campaign",
]

SPEC_FILE = "spec.json"
RUNS_FILE = "runs.jsonl"
_SPEC_KEYS = ("scenario", "controllers", "runs", "duration", "seed", "skip",
              "controller_options", "dispersions", "bound")  # fmt: skip


class CampaignSpecError(ValueError):
    """A campaign spec field that is missing, of the wrong type or out of range."""


@dataclass(frozen=True)
class CampaignSpec:
    """What a dispersion campaign flies.

    Attributes
    ----------
    scenario : str
        A scenario of :func:`~fsigc.experiments.scenarios.get_scenario`.
    controllers : list of str
        Registry names.
    runs : int
        Number of draws ``0 .. runs-1``.
    duration : float
        Flight duration [s] (default: the scenario's).
    seed : int
        Campaign seed; draw ``i`` flies with the run seed ``seed + i``.
    skip : float
        Initial transient left out of the metrics [s].
    controller_options : dict
        Controller → factory options.
    dispersions : dict
        Parameter → distribution (:func:`~fsigc.experiments.dispersion.parse_dispersions`).
    bound : dict or None
        ``{"bound_m": B, "per_step_probability": p}``: each run counts the steps with
        ``‖e‖ <= B`` (``steps_inside``).
    """

    scenario: str
    controllers: list[str]
    runs: int
    duration: float
    seed: int = 0
    skip: float = 0.0
    controller_options: dict[str, dict[str, Any]] = field(default_factory=dict)
    dispersions: dict[str, Any] = field(default_factory=dict)
    bound: dict[str, float] | None = None

    @property
    def dispersion(self) -> Dispersion:
        """The parsed dispersions."""
        return parse_dispersions(self.dispersions, self.seed)

    def as_dict(self) -> dict[str, Any]:
        """The JSON form (``spec.json``)."""
        return {k: getattr(self, k) for k in _SPEC_KEYS}

    @staticmethod
    def from_dict(data: Mapping[str, Any]) -> CampaignSpec:
        """Check a spec mapping (JSON) and return it.

        Raises
        ------
        CampaignSpecError
            An unknown or missing field, a wrong type or range.
        ScenarioError, DispersionError, CampaignError
            An unknown scenario, bad dispersions, unknown controllers.
        """
        if not isinstance(data, Mapping):
            raise CampaignSpecError(f"a campaign spec must be a JSON object, got {data!r}")
        unknown = sorted(set(data) - set(_SPEC_KEYS))
        if unknown:
            raise CampaignSpecError(
                f"unknown spec field {unknown[0]!r}; valid: {', '.join(_SPEC_KEYS)}"
            )
        for key in ("scenario", "controllers", "runs"):
            if key not in data:
                raise CampaignSpecError(f"the spec needs {key!r}")
        scn = get_scenario(data["scenario"])
        controllers = _resolve_controllers(data["controllers"])
        runs = data["runs"]
        if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
            raise CampaignSpecError(f"runs must be a positive integer, got {runs!r}")
        duration = data.get("duration")
        duration = scn.duration if duration is None else duration
        if isinstance(duration, bool) or not isinstance(duration, int | float):
            raise CampaignSpecError(f"duration must be a number of seconds, got {duration!r}")
        dt = scn.sim_config().dt
        n_steps = math.floor(duration / dt + 1e-9) if math.isfinite(duration) else 0
        if not (math.isfinite(duration) and duration > 0 and 1 <= n_steps <= 1_000_000):
            raise CampaignSpecError(
                f"duration must be between one control period ({dt:g} s) and 1000000 periods, "
                f"got {duration}"
            )
        seed = data.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise CampaignSpecError(f"seed must be a non-negative integer, got {seed!r}")
        skip = data.get("skip", 0.0)
        last = (n_steps - 1) * dt
        if (
            isinstance(skip, bool)
            or not isinstance(skip, int | float)
            or not (math.isfinite(skip) and 0 <= skip <= last + 1e-12)
        ):
            raise CampaignSpecError(f"skip must be in [0, {last:g}] s, got {skip!r}")
        options = data.get("controller_options") or {}
        if not isinstance(options, Mapping) or not all(
            isinstance(v, Mapping) for v in options.values()
        ):
            raise CampaignSpecError("controller_options must map controllers to option objects")
        stray = sorted(set(options) - set(controllers))
        if stray:
            raise CampaignSpecError(f"controller_options for controllers not flown: {stray}")
        bound = data.get("bound")
        if bound is not None:
            bound = _check_bound(bound)
        dispersions = dict(data.get("dispersions") or {})
        parse_dispersions(dispersions, seed)
        return CampaignSpec(
            scn.name,
            controllers,
            int(runs),
            float(duration),
            int(seed),
            float(skip),
            {k: dict(v) for k, v in options.items()},
            dispersions,
            bound,
        )


def _check_bound(bound: Any) -> dict[str, float]:
    if not isinstance(bound, Mapping) or "bound_m" not in bound:
        raise CampaignSpecError(f"bound must be {{'bound_m': B, ...}}, got {bound!r}")
    b = bound["bound_m"]
    if isinstance(b, bool) or not isinstance(b, int | float) or not (math.isfinite(b) and b > 0):
        raise CampaignSpecError(f"bound.bound_m must be a positive number of metres, got {b!r}")
    out = {"bound_m": float(b)}
    p = bound.get("per_step_probability")
    if p is not None:
        if isinstance(p, bool) or not isinstance(p, int | float) or not 0 < p <= 1:
            raise CampaignSpecError(f"bound.per_step_probability must be in (0, 1], got {p!r}")
        out["per_step_probability"] = float(p)
    return out


def bound_from_certificate(path: str | os.PathLike[str]) -> dict[str, float]:
    """The certified bound of an ``fsigc certify`` output (its ``summary.json``).

    Raises
    ------
    CampaignSpecError
        A missing or unreadable summary, or one without ``ultimate_bound_m``.
    """
    p = Path(path)
    p = p / "summary.json" if p.is_dir() else p
    try:
        summary = json.loads(p.read_text())
        return _check_bound(
            {
                "bound_m": summary["ultimate_bound_m"],
                "per_step_probability": summary["disturbance"]["per_step_probability"],
            }
        )
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise CampaignSpecError(
            f"certificate {path}: not a readable fsigc certify summary ({exc})"
        ) from None


def load_spec(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a spec file (JSON object); :class:`CampaignSpecError` if it cannot be read."""
    try:
        data = json.loads(Path(path).read_text())
    except OSError as exc:
        raise CampaignSpecError(f"spec {path}: {exc.strerror or exc}") from None
    except json.JSONDecodeError as exc:
        raise CampaignSpecError(f"spec {path} is not JSON: {exc.msg} (line {exc.lineno})") from None
    if not isinstance(data, dict):
        raise CampaignSpecError(f"spec {path} must hold a JSON object")
    return data


@dataclass(frozen=True)
class Flight:
    """One run of a dispersion campaign, as sent to a worker."""

    draw: int
    task: _Task
    params: dict[str, float]
    bound_m: float | None


def _flight_row(flight: Flight) -> dict[str, Any]:
    return {
        "draw": flight.draw,
        "controller": flight.task.controller,
        "seed": flight.task.seed,
        "params": dict(flight.params),
    }


def fly_draw(flight: Flight) -> dict[str, Any]:
    """Fly one run on this process's plant and return its metrics (the worker's function)."""
    import numpy as np

    from fsigc.metrics import compute_metrics

    res, ctrl, reference = _fly(flight.task)
    log = res.log
    m = compute_metrics(log, reference, skip=flight.task.skip)
    path = m.get("path_distance") or {}
    out: dict[str, Any] = {
        "metrics": {
            **{k: m["error_norm"][k] for k in ("mean", "std", "max", "rms")},
            "path_mean": path.get("mean"),
            "path_max": path.get("max"),
        },
        "counters": controller_counters(ctrl),
        "steps": int(m["samples"]),
        "wall_time": float(res.timing["total"]),
    }
    if flight.bound_m is not None:
        t = np.asarray(log["t"], dtype=float)
        e = np.linalg.norm(np.asarray(log["e"], dtype=float), axis=1)[t >= flight.task.skip - 1e-12]
        out["steps_inside"] = int(np.count_nonzero(e <= flight.bound_m))
    return out


def flights(spec: CampaignSpec, draws: Sequence[int] | None = None) -> list[Flight]:
    """Every run of ``spec`` (or of the given draws), draw by draw, controller by controller.

    Each draw's configuration is built and checked here (a value the simulation refuses is a
    ``ValueError`` naming the draw), before anything flies.
    """
    scn = get_scenario(spec.scenario)
    disp = spec.dispersion
    opts = {k: dict(v) for k, v in spec.controller_options.items()}
    if _NN in spec.controllers:
        nn = opts.setdefault(_NN, {})
        nn["weights"] = str(check_weights(nn.get("weights")))
    defaults = worker_plant(scn.sim_config().fmi_version).start_values
    out = []
    for i in range(spec.runs) if draws is None else draws:
        values = disp.draw(i)
        config, offset = apply_draw(scn.config, values, defaults)
        try:
            drawn = scn.with_changes(config=config)
            cfg = drawn.sim_config(seed=disp.run_seed(i))
        except ValueError as exc:
            raise CampaignSpecError(f"draw {i} ({values}): {exc}") from None
        if cfg.delay_steps > math.floor(spec.duration / cfg.dt + 1e-9):
            raise CampaignSpecError(f"draw {i}: delay {cfg.delay:g} s exceeds the duration")
        for name in spec.controllers:
            task = _Task(drawn, name, opts.get(name, {}), disp.run_seed(i), spec.duration,
                         False, spec.skip, offset)  # fmt: skip
            bound = None if spec.bound is None else spec.bound["bound_m"]
            out.append(Flight(i, task, values, bound))
    return out


def check_controllers(spec: CampaignSpec) -> None:
    """Build each controller once with its options (an unknown option is a named error)."""
    from fsigc.control.registry import ControllerContext, make_controller

    cfg = get_scenario(spec.scenario).sim_config()
    ctx = ControllerContext(dt=cfg.dt, delay=cfg.delay)
    for name in spec.controllers:
        opts = dict(spec.controller_options.get(name, {}))
        if name == _NN:
            opts.setdefault("weights", str(check_weights(opts.get("weights"))))
        try:
            make_controller(name, ctx, **opts)
        except TypeError as exc:
            raise CampaignError(f"controller {name!r} rejects the options {opts}: {exc}") from exc


@dataclass
class DispersionCampaign:
    """The outcome of :func:`run_dispersion_campaign`.

    Attributes
    ----------
    spec : CampaignSpec
    rows : list of dict
        Every finished run (this invocation's and earlier ones'), by draw then controller.
    flown : int
        Runs flown by this invocation.
    lost : int
        Runs whose worker was lost and that Dask could not finish (run them with resume).
    wall_time : float
        Wall time of this invocation's flights [s].
    lost_reason : str or None
        What Dask said of the first lost batch (e.g. ``KilledWorker: ...``).
    """

    spec: CampaignSpec
    rows: list[dict[str, Any]]
    flown: int
    lost: int
    wall_time: float
    lost_reason: str | None = None

    @property
    def complete(self) -> bool:
        """Every run of the spec has a row."""
        return len(self.rows) == self.spec.runs * len(self.spec.controllers)


def _sorted_rows(rows: Mapping[tuple[int, str], dict[str, Any]], spec: CampaignSpec) -> list:
    order = {c: i for i, c in enumerate(spec.controllers)}
    keep = [r for (d, c), r in rows.items() if d < spec.runs and c in order]
    return sorted(keep, key=lambda r: (r["draw"], order[r["controller"]]))


def prepare_out_dir(spec: CampaignSpec, out: Path, resume: bool) -> ResultStore:
    """Check ``out`` for this campaign and write ``spec.json``; the store of its rows.

    Without ``resume`` the directory must be missing, empty, or hold no campaign; with it,
    a campaign already there must have the same spec (``runs`` aside).

    Raises
    ------
    CampaignSpecError
        A campaign of another spec in ``out``, or rows without ``resume``.
    """
    spec_path, runs_path = out / SPEC_FILE, out / RUNS_FILE
    if out.is_dir() and any(out.iterdir()) and not resume:
        raise CampaignSpecError(
            f"{out} is not empty: pass --resume to finish the campaign there, or use an empty --out"
        )
    if resume and spec_path.is_file():
        try:
            old = json.loads(spec_path.read_text())
        except (OSError, ValueError) as exc:
            raise CampaignSpecError(f"{spec_path} cannot be read: {exc}") from None
        new = json.loads(json.dumps(spec.as_dict()))
        diff = sorted(k for k in _SPEC_KEYS if k != "runs" and old.get(k) != new.get(k))
        if diff:
            raise CampaignSpecError(
                f"{out} holds a campaign with another spec ({', '.join(diff)} differ): resume "
                "it with the same spec, or use another --out"
            )
    elif resume and runs_path.is_file():
        raise CampaignSpecError(f"{out} has {RUNS_FILE} but no {SPEC_FILE}: cannot resume it")
    out.mkdir(parents=True, exist_ok=True)
    tmp = spec_path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(spec.as_dict(), indent=1) + "\n")
    os.replace(tmp, spec_path)
    return ResultStore(runs_path)


def _row_of(flight: Flight, outcome: Outcome) -> dict[str, Any]:
    row = _flight_row(flight)
    row.update(
        status="ok" if outcome.ok else "failed",
        attempts=outcome.attempts,
        error=outcome.error,
        first_error=outcome.first_error,
    )
    if outcome.ok:
        row.update(outcome.value)
    return row


def run_dispersion_campaign(
    spec: CampaignSpec,
    out: str | os.PathLike[str],
    *,
    workers: int = 0,
    scheduler: str | None = None,
    resume: bool = False,
    batch_size: int | None = None,
    on_row: Callable[[dict[str, Any]], None] | None = None,
    on_start: Callable[[int, int], None] | None = None,
) -> DispersionCampaign:
    """Fly what ``out/runs.jsonl`` lacks of ``spec`` and append each run's row as it finishes.

    Parameters
    ----------
    spec : CampaignSpec
    out : path-like
        Output directory (``spec.json``, ``runs.jsonl``).
    workers : int
        0: in this process; ``K``: a local Dask cluster of ``K`` processes.
    scheduler : str, optional
        A running Dask scheduler's address (its workers fly the runs).
    resume : bool
        Continue the campaign in ``out`` (same spec): only the missing runs fly.
    batch_size : int, optional
        Runs per Dask task (default: see :meth:`Engine.map`).
    on_row : callable, optional
        Called with each new row once it is on disk.
    on_start : callable, optional
        Called with ``(runs to fly, runs already on disk)`` once every check has passed.

    Returns
    -------
    DispersionCampaign

    Raises
    ------
    CampaignSpecError, CampaignError, DispersionError, EngineError
        Bad settings, found before any flight (nothing is written then).
    KeyboardInterrupt
        Passed on; every row written before it stays in ``runs.jsonl``.
    """
    out = Path(out)
    check_controllers(spec)
    all_flights = flights(spec)
    store = prepare_out_dir(spec, out, resume)
    have = latest_rows(store.read())
    todo = [f for f in all_flights if (f.draw, f.task.controller) not in have]
    lost = [0]
    reason: list[str] = []
    flown = [0]
    engine = Engine(workers=workers, scheduler=scheduler)
    if on_start is not None:
        on_start(len(todo), len(all_flights) - len(todo))

    def record(outcome: Outcome) -> None:
        flight = todo[outcome.key]
        if outcome.lost:
            lost[0] += 1
            if not reason:
                reason.append(outcome.error or "")
            return
        row = _row_of(flight, outcome)
        store.append(row)
        have[(flight.draw, flight.task.controller)] = row
        flown[0] += 1
        if on_row is not None:
            on_row(row)

    t0 = time.perf_counter()
    try:
        with store, engine:
            engine.map(fly_draw, list(enumerate(todo)), batch_size=batch_size, retries=1,
                       on_outcome=record)  # fmt: skip
    finally:
        wall = time.perf_counter() - t0
    return DispersionCampaign(
        spec, _sorted_rows(have, spec), flown[0], lost[0], wall, reason[0] if reason else None
    )


def refly(spec: CampaignSpec, draw: int, controller: str) -> tuple[Any, Any]:
    """Fly one run of the campaign again in this process: ``(log, reference)``.

    Every run is a pure function of the draw and the controller, so this is the run of the
    campaign (the figures of the worst runs use it).
    """
    (flight,) = [f for f in flights(spec, [draw]) if f.task.controller == controller]
    res, _ctrl, reference = _fly(flight.task)
    return res.log, reference


def scenario_of(spec: CampaignSpec) -> Scenario:
    """The campaign's scenario."""
    return get_scenario(spec.scenario)
