"""The comparison campaign: several controllers flown on the same scenario and the same seeds.

Every controller flies every seed of the campaign; the run with seed ``k`` gets the same random
sources as every other controller's run with seed ``k`` (the master spawns the disturbance and
the sensor generators from ``SimConfig.seed`` alone), so the controllers meet exactly the same
acceleration noise and the same GNSS noise. A fresh controller is built for every run (so its
counters, e.g. the MPC's ``stats["fallbacks"]``, are per run).

Per run, :func:`fsigc.metrics.compute_metrics` (with the path distance) and the controller's
counters (:func:`controller_counters`) are kept; :func:`fsigc.experiments.table.aggregate`
turns them into the Table-1-like summary. With ``jobs > 1`` (or a Dask ``scheduler``) the runs
go to the campaign engine (:mod:`fsigc.experiments.engine`: a local Dask cluster of ``jobs``
processes with one thread each); each worker loads the plant FMU once and reuses it for all
its runs. A run's record is the same bit for bit wherever it flies.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fsigc.control.attitude import AttitudeController, VehicleParams
from fsigc.control.registry import (
    ControllerContext,
    available_controllers,
    make_controller,
    register_controller,
)
from fsigc.experiments.scenarios import Scenario, get_scenario
from fsigc.metrics import compute_metrics
from fsigc.simulation import PlantFMU, SimLog, Simulation, SimulationError
from fsigc.simulation.master import MAX_STEPS

__all__ = [
    "DEFAULT_CONTROLLERS",
    "CampaignError",
    "CampaignResult",
    "MissingWeightsError",
    "RunRecord",
    "check_weights",
    "controller_counters",
    "resolve_seeds",
    "run_campaign",
]

DEFAULT_CONTROLLERS = ("pid", "pid-fs", "igc-mpc", "igc-nnmpc")
"""The four controllers of the paper's Table 1, in its order."""

_NN = "igc-nnmpc"
_NN_FACTORY = "fsigc.nn.controller:make_igc_nnmpc"


def _ensure_nn_registered() -> None:
    # the NN controller lives in fsigc.nn; register it when the registry does not list it yet
    if _NN not in available_controllers():
        register_controller(_NN, _NN_FACTORY)


_ensure_nn_registered()


class CampaignError(ValueError):
    """Invalid campaign settings (controllers, seeds, duration, jobs)."""


try:  # the NN's own error class, so callers catching WeightsError catch this too
    from fsigc.nn.weights import WeightsError as _WeightsBase
except ImportError:  # pragma: no cover - fsigc.nn is part of the package
    _WeightsBase = ValueError  # type: ignore[misc, assignment]


class MissingWeightsError(_WeightsBase):  # type: ignore[misc, valid-type]
    """IGC-NNMPC was requested but no trained weights file exists: run ``fsigc train``."""


@dataclass
class RunRecord:
    """One flight of the campaign.

    Attributes
    ----------
    controller : str
        Registry name of the controller.
    seed : int
        The run's seed.
    metrics : dict
        :func:`fsigc.metrics.compute_metrics` of the run.
    counters : dict
        :func:`controller_counters` after the run.
    wall_time : float
        Wall time of the closed loop [s].
    sim_time : float
        Simulated time [s].
    log : SimLog or None
        The log, kept only for the seeds in ``keep_logs``.
    """

    controller: str
    seed: int
    metrics: dict[str, Any]
    counters: dict[str, int]
    wall_time: float
    sim_time: float
    log: SimLog | None = None

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall second."""
        return self.sim_time / self.wall_time if self.wall_time > 0 else float("inf")


@dataclass
class CampaignResult:
    """All runs of a campaign and its settings.

    Attributes
    ----------
    scenario : Scenario
    controllers : list of str
    seeds : list of int
    duration : float
        Flight duration [s].
    runs : list of RunRecord
        Sorted by controller (in ``controllers`` order), then seed.
    wall_time : float
        Wall time of the whole campaign [s].
    settings : dict
        Further settings (``jobs``, ``weights``, ``skip``, ``controller_options``).
    """

    scenario: Scenario
    controllers: list[str]
    seeds: list[int]
    duration: float
    runs: list[RunRecord]
    wall_time: float
    settings: dict[str, Any] = field(default_factory=dict)

    def logs(self, seed: int | None = None) -> dict[str, SimLog]:
        """Controller → log of seed ``seed`` (default: the first seed) for the kept logs."""
        seed = self.seeds[0] if seed is None else seed
        return {r.controller: r.log for r in self.runs if r.seed == seed and r.log is not None}

    def by_controller(self) -> dict[str, list[RunRecord]]:
        """Controller → its runs (in seed order)."""
        return {c: [r for r in self.runs if r.controller == c] for c in self.controllers}


def controller_counters(controller: Any) -> dict[str, int]:
    """Integer counters a controller exposes, for the table's fallback columns.

    Reads ``controller.stats`` (``solves``, ``fallbacks``: the IGC-MPC's) and
    ``controller.model_correction.stats`` (``calls``, ``out_of_range``: the NN correction's,
    returned as ``nn_calls``, ``nn_out_of_range``). Controllers without them give ``{}``.
    """
    out: dict[str, int] = {}
    st = getattr(controller, "stats", None)
    if isinstance(st, Mapping):
        for key in ("solves", "fallbacks"):
            if key in st:
                out[key] = int(st[key])
    st = getattr(getattr(controller, "model_correction", None), "stats", None)
    if isinstance(st, Mapping):
        for key in ("calls", "out_of_range"):
            if key in st:
                out[f"nn_{key}"] = int(st[key])
    return out


def resolve_seeds(seeds: int | Sequence[int]) -> list[int]:
    """``N`` → ``[0, ..., N-1]``; a sequence → its distinct non-negative integers, in order.

    Raises
    ------
    CampaignError
        ``seeds`` < 1, an empty or repeated sequence, or a negative / non-integer seed.
    """
    if isinstance(seeds, bool):
        raise CampaignError(f"seeds must be a positive integer or a list of seeds, got {seeds!r}")
    if isinstance(seeds, int | np.integer):
        if seeds < 1:
            raise CampaignError(f"seeds must be at least 1, got {seeds}")
        return list(range(int(seeds)))
    try:
        out = [int(s) for s in seeds]
    except (TypeError, ValueError):
        raise CampaignError(
            f"seeds must be a positive integer or a list of seeds, got {seeds!r}"
        ) from None
    if not out:
        raise CampaignError("seeds must not be empty")
    if any(o != s or o < 0 for o, s in zip(out, seeds, strict=True)):
        raise CampaignError(f"seeds must be non-negative integers, got {list(seeds)}")
    if len(set(out)) != len(out):
        raise CampaignError(f"seeds must be distinct, got {out}")
    return out


def _resolve_controllers(controllers: Sequence[str]) -> list[str]:
    if isinstance(controllers, str):
        controllers = [c.strip() for c in controllers.split(",") if c.strip()]
    names = list(controllers)
    if not names:
        raise CampaignError("controllers must name at least one controller")
    valid = available_controllers()
    bad = [c for c in names if c not in valid]
    if bad:
        raise CampaignError(f"unknown controller {bad[0]!r}; valid controllers: {', '.join(valid)}")
    if len(set(names)) != len(names):
        raise CampaignError(f"controllers must be distinct, got {names}")
    return names


def check_weights(weights: str | os.PathLike[str] | None = None) -> Path:
    """The weights file IGC-NNMPC will load, checked to exist and to be valid.

    Parameters
    ----------
    weights : path-like, optional
        Default: :func:`fsigc.nn.weights.default_weights_path`.

    Raises
    ------
    MissingWeightsError
        If the file does not exist (the message says to run ``fsigc train``).
    fsigc.nn.weights.WeightsError
        If it exists but is not a valid weights file.
    """
    from fsigc.nn.weights import default_weights_path, load_weights

    path = Path(weights) if weights is not None else default_weights_path()
    if not path.is_file():
        raise MissingWeightsError(
            f"igc-nnmpc needs trained NN weights, but {path} does not exist: run `fsigc train` "
            "first (it writes the default weights file), or pass --weights FILE"
        )
    load_weights(path)
    return path


# ---------------------------------------------------------------------------- one run
_PLANTS: dict[int, PlantFMU] = {}


def _plant(fmi_version: int) -> PlantFMU:
    if fmi_version not in _PLANTS:
        from fsigc.fmu.locate import fmu_path

        _PLANTS[fmi_version] = PlantFMU(fmu_path(fmi_version=fmi_version), fmi_version=fmi_version)
    return _PLANTS[fmi_version]


def _close_plants() -> None:
    while _PLANTS:
        _PLANTS.popitem()[1].close()


@dataclass(frozen=True)
class _Task:
    scenario: Scenario
    controller: str
    options: dict[str, Any]
    seed: int
    duration: float
    keep_log: bool
    skip: float
    offset: tuple[float, float, float] | None = None  # initial position offset [m]


class _OffsetSimulation(Simulation):
    """The closed loop started ``offset`` metres off the reference (the filter knows it)."""

    def __init__(self, *args: Any, offset: tuple[float, float, float], **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.offset = tuple(float(o) for o in offset)

    def initial_state(self) -> dict[str, float]:
        state = super().initial_state()
        for axis, value in zip(("x0", "y0", "z0"), self.offset, strict=True):
            state[axis] = state[axis] + value
        return state


def _fly(task: _Task) -> tuple[Any, Any, Any]:
    """Fly one task on this process's plant: ``(SimResult, controller, reference)``."""
    cfg = task.scenario.sim_config(seed=task.seed)
    reference = task.scenario.reference()
    vehicle = VehicleParams()
    attitude = AttitudeController(vehicle)
    ctx = ControllerContext(dt=cfg.dt, delay=cfg.delay, vehicle=vehicle, attitude=attitude)
    ctrl = make_controller(task.controller, ctx, **task.options)
    plant = _plant(cfg.fmi_version)
    if task.offset is None:
        sim = Simulation(reference, ctrl, cfg, attitude=attitude, fmu=plant)
    else:
        sim = _OffsetSimulation(
            reference, ctrl, cfg, attitude=attitude, fmu=plant, offset=task.offset
        )
    meta = {"scenario": task.scenario.name, "registry_name": task.controller}
    return sim.run(task.duration, meta=meta), ctrl, reference


def _run_one(task: _Task) -> RunRecord:
    res, ctrl, reference = _fly(task)
    metrics = compute_metrics(res.log, reference, skip=task.skip)
    return RunRecord(
        controller=task.controller,
        seed=task.seed,
        metrics=metrics,
        counters=controller_counters(ctrl),
        wall_time=float(res.timing["total"]),
        sim_time=float(res.timing["sim_time"]),
        log=res.log if task.keep_log else None,
    )


class RunFailedError(SimulationError):
    """A run on a worker process failed; the message is the worker's error."""

    def __init__(self, message: str) -> None:
        RuntimeError.__init__(self, message)
        self.time = float("nan")
        self.function = "worker"
        self.log = None


def _record_of(outcome: Any) -> RunRecord:
    """The record of an engine outcome; a failed or lost run raises as a local run would."""
    if outcome.ok:
        return outcome.value
    if outcome.lost:
        raise RunFailedError(f"the run's worker was lost: {outcome.message}")
    if outcome.error_type in ("SimulationError", "ControllerOutputError", "FMUCallError"):
        raise RunFailedError(outcome.message or outcome.error)
    if outcome.error_type in ("ValueError", "PlantParameterError", "CampaignError"):
        raise CampaignError(outcome.message or outcome.error)
    raise RuntimeError(outcome.error)


# ---------------------------------------------------------------------------- campaign
def run_campaign(
    scenario: str | Scenario,
    controllers: Sequence[str] = DEFAULT_CONTROLLERS,
    seeds: int | Sequence[int] = 10,
    duration: float | None = None,
    *,
    controller_options: Mapping[str, Mapping[str, Any]] | None = None,
    weights: str | os.PathLike[str] | None = None,
    jobs: int = 1,
    keep_logs: Sequence[int] | None = None,
    skip: float = 0.0,
    progress: bool | Callable[[int], None] = False,
    on_run: Callable[[RunRecord], None] | None = None,
    on_start: Callable[[int], None] | None = None,
    scheduler: str | None = None,
) -> CampaignResult:
    """Fly every controller on every seed of a scenario.

    Parameters
    ----------
    scenario : str or Scenario
        A name of :func:`~fsigc.experiments.scenarios.get_scenario` or a scenario.
    controllers : sequence of str or str
        Registry names (a comma-separated string is split); default the paper's four.
    seeds : int or sequence of int
        ``N`` for the seeds ``0..N-1``, or the seeds themselves.
    duration : float, optional
        Flight duration [s]; default the scenario's.
    controller_options : mapping, optional
        Controller name → keyword options of its factory.
    weights : path-like, optional
        NN weights for ``igc-nnmpc`` (default :func:`fsigc.nn.weights.default_weights_path`).
    jobs : int
        1: in this process; ``K > 1``: a local Dask cluster of ``K`` worker processes
        (:class:`fsigc.experiments.engine.Engine`).
    keep_logs : sequence of int, optional
        Seeds whose logs are kept in the result (default: the first seed, for the figures).
    skip : float
        Initial transient left out of the metrics [s] (default 0).
    progress : bool or callable
        ``True`` for a tqdm bar over the runs, or a callable given 1 per finished run.
    on_run : callable, optional
        Called in this process with each :class:`RunRecord` as soon as its run finishes (in
        the order they finish), e.g. to write it to disk. On ``KeyboardInterrupt`` the
        workers are stopped and the interrupt propagates; the runs passed to ``on_run`` so far
        are the finished ones.
    on_start : callable, optional
        Called with the number of runs once every setting is checked, just before the first
        flight (e.g. to prepare the output directory; an exception it raises stops the
        campaign before anything is flown).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``): its workers fly the runs
        (``jobs`` is then ignored).

    Returns
    -------
    CampaignResult

    Raises
    ------
    ScenarioError
        Unknown scenario name.
    CampaignError
        Unknown or repeated controller, ``seeds`` < 1, non-positive ``duration`` or one of
        more than :data:`fsigc.simulation.master.MAX_STEPS` periods, ``jobs`` < 1, ``skip``
        that leaves no logged step, options for a controller that is not flown, keep_logs not
        among the seeds.
    MissingWeightsError
        ``igc-nnmpc`` requested without a weights file.
    fsigc.simulation.SimulationError
        A run failed (the message names the time and the failing call).
    """
    scn = get_scenario(scenario) if isinstance(scenario, str) else scenario
    if not isinstance(scn, Scenario):
        raise CampaignError(f"scenario must be a name or a Scenario, got {scenario!r}")
    names = _resolve_controllers(controllers)
    seed_list = resolve_seeds(seeds)
    dur = scn.duration if duration is None else duration
    try:
        dur = float(dur)
    except (TypeError, ValueError):
        raise CampaignError(f"duration must be a positive number of seconds, got {dur!r}") from None
    if not (np.isfinite(dur) and dur > 0):
        raise CampaignError(f"duration must be a positive number of seconds, got {dur}")
    dt = scn.sim_config().dt
    n_steps = int(np.floor(dur / dt + 1e-9))
    if n_steps < 1 or n_steps > MAX_STEPS:
        raise CampaignError(
            f"duration must be between one control period ({dt:g} s) and MAX_STEPS={MAX_STEPS} "
            f"periods ({MAX_STEPS * dt:g} s), got {dur}"
        )
    if isinstance(jobs, bool) or int(jobs) != jobs or jobs < 1:
        raise CampaignError(f"jobs must be an integer >= 1, got {jobs!r}")
    last = (n_steps - 1) * dt  # the last logged step: the metrics need one at t >= skip
    if not (np.isfinite(skip) and 0 <= skip <= last + 1e-12):
        raise CampaignError(f"skip must be in [0, {last:g}] s (the last logged step), got {skip}")
    opts = {k: dict(v) for k, v in (controller_options or {}).items()}
    stray = sorted(set(opts) - set(names))
    if stray:
        raise CampaignError(f"controller_options for controllers not flown: {stray}")
    keep = [seed_list[0]] if keep_logs is None else [int(s) for s in keep_logs]
    bad_keep = sorted(set(keep) - set(seed_list))
    if bad_keep:
        raise CampaignError(f"keep_logs seeds {bad_keep} are not among the seeds {seed_list}")
    weights_path = None
    if _NN in names:
        weights_path = check_weights(weights)
        opts.setdefault(_NN, {}).setdefault("weights", str(weights_path))
    # fail on bad options before flying: build each controller once
    ctx = ControllerContext(dt=scn.sim_config().dt, delay=scn.sim_config().delay)
    for name in names:
        try:
            make_controller(name, ctx, **opts.get(name, {}))
        except TypeError as exc:  # an unknown keyword of the factory
            raise CampaignError(
                f"controller {name!r} rejects the options {opts.get(name, {})}: {exc}"
            ) from exc

    tasks = [
        _Task(scn, name, opts.get(name, {}), seed, dur, seed in keep, float(skip))
        for name in names
        for seed in seed_list
    ]
    if on_start is not None:
        on_start(len(tasks))
    bar = None
    if progress is True:
        from tqdm import tqdm

        bar = tqdm(total=len(tasks), unit="run", desc=f"compare {scn.name}")
        tick: Callable[[int], None] | None = bar.update
    elif callable(progress):
        tick = progress
    else:
        tick = None
    t0 = time.perf_counter()
    records: list[RunRecord] = []

    def done(record: RunRecord) -> None:
        records.append(record)
        if on_run is not None:
            on_run(record)
        if tick is not None:
            tick(1)

    try:
        if jobs == 1 and scheduler is None:
            for task in tasks:
                done(_run_one(task))
        else:
            from fsigc.experiments.engine import Engine

            with Engine(workers=int(jobs), scheduler=scheduler) as engine:
                engine.map(
                    _run_one,
                    [(i, task) for i, task in enumerate(tasks)],
                    retries=0,
                    on_outcome=lambda outcome: done(_record_of(outcome)),
                )
    finally:
        if bar is not None:
            bar.close()
        if jobs == 1 and scheduler is None:
            _close_plants()
    wall = time.perf_counter() - t0
    order = {n: i for i, n in enumerate(names)}
    records.sort(key=lambda r: (order[r.controller], seed_list.index(r.seed)))
    settings = {
        "jobs": int(jobs),
        "weights": None if weights_path is None else str(weights_path),
        "skip": float(skip),
        "controller_options": opts,
    }
    return CampaignResult(scn, names, seed_list, dur, records, wall, settings)
