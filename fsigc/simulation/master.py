"""The co-simulation master: plant FMU, disturbance, sensor, estimator, controller, delay, log.

One control step ``k`` (period ``dt``, time ``t_k = k dt``):

1. read the plant's outputs (true state) at ``t_k``;
2. the sensor measures the true position and velocity (NaN when it gives no sample);
3. the estimator predicts with the command applied over the last period and updates with the
   measurement (with ``true_state=True`` the controller gets the true state instead);
4. the controller gets an :class:`~fsigc.control.base.Observation` — the estimate and the
   ``d = delay / dt`` commands already issued but not yet applied (oldest first; read-only
   arrays, the FIFO's own entries) — and issues ``a_des``;
5. the input-delay FIFO: the command issued at step ``k`` is applied over
   ``[t_{k+d}, t_{k+d+1})``; before ``t = 0`` the FIFO holds the reference acceleration
   ``a_ref(0)`` (the vehicle is taken to have been flying the reference);
6. a disturbance acceleration is drawn (Gaussian, ``noise_acc`` std per axis, held over the
   control period), plus the optional steady wind, and injected through ``a_ext``;
7. the FMU is advanced in ``substeps`` communication steps of ``dt / substeps``; at each the
   shared attitude layer (:class:`~fsigc.control.attitude.AttitudeController`) turns the
   applied ``a_des`` into thrust and torques on the *true* attitude and rates (an onboard
   attitude loop with its own IMU; only guidance/control sees the delay and the estimate).

Initial state: on the reference at ``t = 0`` with the reference velocity, level, heading the
yaw reference, at rest in rotation, with the hover thrust of the plant's actual mass
(``thrust0 = mass · g``). The estimator is reset to that true initial position and velocity
(see :class:`~fsigc.simulation.estimators.KalmanEstimator` for the filter's initial
uncertainty); a supplied sensor is reset (``reset()``) at the start of each run.

Randomness: one :class:`numpy.random.Generator` per source (disturbance, sensor) spawned with
:class:`numpy.random.SeedSequence` from the run's seed, so the same seed gives the same log bit
for bit and adding a source does not shift the others (a supplied sensor draws from its own
generator).

Speed: the loop works on Python floats (the plant's outputs come back as a list from
:meth:`~fsigc.simulation.plant.PlantFMU.advance`, which calls the FMI functions directly), the
attitude layer's per-period stage (:meth:`~fsigc.control.attitude.AttitudeController.setpoint`)
runs once per control period and only its sub-step stage at every FMU step, the disturbance is
drawn in blocks (the same stream as one draw per step), and the log is written into
preallocated arrays; the columns that follow from others (the reference and the errors against
it, ``a_applied``, ``a_cmd``) are computed once at the end, vectorised, with the same
elementwise operations (the reference through its ``sample_many``). Step 7 runs, by default,
as one compiled C function per control period (:mod:`fsigc.simulation.inner_loop`: the attitude
sub-step's arithmetic and the FMU's own FMI functions, the same floats bit for bit and the same
errors); the ``inner_loop`` option of :class:`Simulation` chooses.

Errors: an FMI call that fails raises :class:`~fsigc.simulation.errors.SimulationError` naming
the time and the function, with the log of the complete steps so far in ``err.log`` (and written
to ``log_path`` when one is given); so does an exception raised inside the sensor, the
estimator, the controller or the fault hook (the stage is named, e.g. ``"sensor.measure"``, and
the original exception is the ``__cause__``); a sensor output that is not of shape (6,) is a
``SimulationError`` too (stage ``"sensor.measure"``); a controller output that is not a
finite 3-vector raises :class:`~fsigc.simulation.errors.ControllerOutputError` (a
``SimulationError`` and a ``ValueError``, also with the partial log). The delay
must be a whole number of control periods: anything else is rejected (``ValueError`` naming
``delay``) rather than silently rounded.

Refused before the flight, nothing written (``ValueError`` naming the field): a run of more
than :data:`MAX_STEPS` periods (its log is preallocated), a delay longer than the run (its
FIFO holds ``delay / dt`` commands), and ``plant_params`` the FMU itself refuses
(:class:`~fsigc.fmu.plant.PlantParameterError`, e.g. ``mass`` <= 0 or ``tau_act`` < 0: a
scratch instance is started with them first). Ctrl-C (``KeyboardInterrupt``) is passed on with
the log of the complete steps in its ``log`` attribute, written to ``log_path`` as for a
failure.
"""

from __future__ import annotations

import os
import time as _time
import warnings
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from math import isfinite
from pathlib import Path
from typing import Any

import numpy as np

from fsigc.control.attitude import AttitudeController, VehicleParams
from fsigc.control.base import Controller, Observation
from fsigc.simulation.errors import ControllerOutputError, SimulationError
from fsigc.simulation.estimators import Estimate, Estimator, KalmanEstimator
from fsigc.simulation.inner_loop import (
    BUILD_FAILED,
    INNER_LOOPS,
    CompiledInnerLoop,
    InnerLoopError,
    inner_loop_blocker,
)
from fsigc.simulation.log import COLUMNS, SimLog
from fsigc.simulation.plant import OUTPUTS, PARAMETERS, PlantFMU

__all__ = ["MAX_STEPS", "SimConfig", "SimResult", "Simulation", "simulate"]

MAX_STEPS = 1_000_000
"""Most control periods of one run (10 000 s at the default 100 Hz). The log is preallocated:
a run of ``MAX_STEPS`` holds about 0.9 GB in memory and writes about 1.3 GB of CSV, so a longer
``duration`` (or a ``delay`` of more periods, the FIFO's length) is refused, not attempted."""

_IDX = {n: i for i, n in enumerate(OUTPUTS)}
_SL_P = slice(_IDX["x"], _IDX["z"] + 1)
_SL_V = slice(_IDX["vx"], _IDX["vz"] + 1)
_SL_Q = slice(_IDX["qw"], _IDX["qz"] + 1)
_SL_E = slice(_IDX["roll"], _IDX["yaw"] + 1)
_SL_W = slice(_IDX["wx"], _IDX["wz"] + 1)
_I_T = _IDX["thrust"]
_SL_TAU = slice(_IDX["torque_x"], _IDX["torque_z"] + 1)
_Y_COLUMNS = {
    "p": _SL_P, "v": _SL_V, "q": _SL_Q, "euler": _SL_E, "omega": _SL_W, "thrust": _I_T,
    "torque": _SL_TAU,
}  # fmt: skip
"""Log columns that are plant outputs, and where they sit in the output vector."""

SENSOR_KEYS = (
    "pos_std", "vel_std", "rate_hz", "pos_rate_hz", "dropout_prob", "outlier_prob",
    "outlier_sigma",
)  # fmt: skip
"""Settings of :class:`fsigc.estimation.sensors.GnssSensor` accepted in ``SimConfig.sensor``."""

FaultHook = Callable[[float, np.ndarray], np.ndarray]
"""``hook(t, inputs) -> inputs``: may alter the 7 FMU inputs of a sub-step (fault injection)."""


@dataclass(frozen=True)
class SimConfig:
    """Settings of one co-simulation run.

    Attributes
    ----------
    dt : float
        Control period [s] (default 0.01: a 100 Hz guidance/control loop).
    substeps : int
        FMU communication steps (and attitude-loop evaluations) per control period.
    delay : float
        Input delay on ``a_des`` [s]; a whole multiple of ``dt``.
    noise_acc : float
        Standard deviation per axis of the Gaussian disturbance acceleration [m/s²].
    wind : tuple of float or None
        Steady wind velocity [m/s]: adds the difference between the plant's drag on the air
        speed ``v - wind`` and on ``v`` (with the plant's drag coefficients, evaluated on the true
        velocity at the start of each control period).
    const_acc : tuple of float or None
        A constant extra acceleration [m/s²] (another way to model a steady wind).
    sensor : dict
        Keyword arguments of :class:`fsigc.estimation.sensors.GnssSensor` (defaults: 0.1 m,
        0.1 m/s, 100 Hz).
    true_state : bool
        Give the controller the true state instead of the estimate (for comparisons).
    plant_params : dict
        Overrides of the FMU's parameters (e.g. ``{"mass": 3.0, "drag_lin": 0.2}``).
    fmi_version : int
        2 or 3.
    yaw_ref : float
        Heading reference [rad].
    seed : int
        Seed of every random source of the run.
    """

    dt: float = 0.01
    substeps: int = 5
    delay: float = 0.05
    noise_acc: float = 0.5
    wind: tuple[float, float, float] | None = None
    const_acc: tuple[float, float, float] | None = None
    sensor: dict[str, Any] = field(default_factory=dict)
    true_state: bool = False
    plant_params: dict[str, float] = field(default_factory=dict)
    fmi_version: int = 2
    yaw_ref: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt must be a positive number of seconds, got {self.dt}")
        if int(self.substeps) != self.substeps or self.substeps < 1:
            raise ValueError(f"substeps must be a positive integer, got {self.substeps}")
        if not (np.isfinite(self.delay) and self.delay >= 0):
            raise ValueError(f"delay must be a non-negative number of seconds, got {self.delay}")
        steps = self.delay / self.dt
        if steps > MAX_STEPS:
            raise ValueError(
                f"delay={self.delay} s is more than MAX_STEPS={MAX_STEPS} control periods "
                f"dt={self.dt} s"
            )
        if abs(steps - round(steps)) > 1e-9 * max(1.0, steps):
            lo = np.floor(steps) * self.dt
            raise ValueError(
                f"delay={self.delay} s is not a whole number of control periods dt={self.dt} s "
                f"(nearest: {lo:.6g} or {lo + self.dt:.6g} s)"
            )
        if not (np.isfinite(self.noise_acc) and self.noise_acc >= 0):
            raise ValueError(f"noise_acc must be non-negative, got {self.noise_acc}")
        for name in ("wind", "const_acc"):
            val = getattr(self, name)
            if val is not None and (len(val) != 3 or not np.all(np.isfinite(val))):
                raise ValueError(f"{name} must be three finite numbers, got {val}")
        if self.fmi_version not in (2, 3):
            raise ValueError(f"fmi_version must be 2 or 3, got {self.fmi_version}")
        if not np.isfinite(self.yaw_ref):
            raise ValueError(f"yaw_ref must be finite, got {self.yaw_ref}")
        if int(self.seed) != self.seed or self.seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {self.seed}")
        bad_sensor = sorted(set(self.sensor) - set(SENSOR_KEYS))
        if bad_sensor:
            raise ValueError(
                f"unknown sensor settings {bad_sensor}; valid: {', '.join(SENSOR_KEYS)}"
            )
        unknown = sorted(set(self.plant_params) - set(PARAMETERS))
        if unknown:
            raise ValueError(
                f"unknown plant_params {unknown}; valid: {', '.join(PARAMETERS)} "
                "(the initial state is set by the master)"
            )
        for name, value in self.plant_params.items():
            if not (isinstance(value, int | float) and isfinite(value)):
                raise ValueError(f"plant_params[{name!r}] must be a finite number, got {value!r}")

    @property
    def delay_steps(self) -> int:
        """The input delay in control periods."""
        return round(self.delay / self.dt)


@dataclass
class SimResult:
    """The outcome of a run: the log, the wall time split and the configuration."""

    log: SimLog
    timing: dict[str, float]
    config: SimConfig


class Simulation:
    """A reusable closed loop: the FMU is read and extracted once, instantiated per run.

    Parameters
    ----------
    reference : fsigc.paths.Reference
        The timed reference r(t).
    controller : Controller
        The high-level controller.
    config : SimConfig, optional
        Run settings.
    estimator : Estimator, optional
        Defaults to :class:`~fsigc.simulation.estimators.KalmanEstimator` (the square-root
        Sage–Husa filter) with the noise levels of the sensor actually used: a supplied
        ``sensor``'s ``pos_std`` and ``vel_std`` attributes, else its ``std`` (six entries
        ``[p, v]``; the largest of each three), else — for a sensor that states neither —
        ``config.sensor``'s (default 0.1 m, 0.1 m/s).
    attitude : AttitudeController, optional
        Defaults to the shared layer with the nominal vehicle.
    fmu : str, pathlib.Path or PlantFMU, optional
        The plant; by default ``fsigc.fmu.locate.fmu_path(fmi_version)``.
    sensor : object, optional
        Anything with ``measure(t, p, v) -> (6,)``; default ``GnssSensor(**config.sensor)``
        seeded from the run's seed (a fresh one per run). A supplied sensor is reused: its
        ``reset()``, if it has one, is called at the start of every run; its random state is
        its own (the run's seed does not reach it), so two runs repeat each other only if its
        ``reset`` restarts its random source too (:class:`~fsigc.estimation.GnssSensor`'s
        keeps its generator running).
    fault_hook : callable, optional
        ``hook(t, inputs) -> inputs`` applied to the FMU inputs at every sub-step (tests).
    inner_loop : {"auto", "compiled", "python"}, optional
        How the attitude sub-steps and FMU steps of a control period run: ``"compiled"`` as one
        C call (:class:`~fsigc.simulation.inner_loop.CompiledInnerLoop`; the same results bit
        for bit and the same errors as the Python loop, in less time), ``"python"`` in the
        master's Python loop, ``"auto"`` (default) compiled where it can
        (:func:`~fsigc.simulation.inner_loop.inner_loop_blocker`: a C compiler, the attitude
        layer's own ``setpoint``/``substep``, no ``fault_hook``, a ``PlantFMU`` plant), else
        Python. Checked at the start of every run; ``"compiled"`` where it cannot run raises
        :class:`~fsigc.simulation.inner_loop.InnerLoopError` (a ``ValueError``) naming the
        condition. The run's ``log.meta["inner_loop"]`` says which ran. Timing: with the
        compiled loop ``timing["attitude"]`` is the per-period stage (``setpoint``) only and
        ``timing["fmu"]`` the compiled sub-steps (attitude sub-steps included).
    """

    def __init__(
        self,
        reference: Any,
        controller: Controller,
        config: SimConfig | None = None,
        *,
        estimator: Estimator | None = None,
        attitude: AttitudeController | None = None,
        fmu: str | os.PathLike[str] | PlantFMU | None = None,
        sensor: Any = None,
        fault_hook: FaultHook | None = None,
        inner_loop: str = "auto",
    ) -> None:
        self.config = config if config is not None else SimConfig()
        if inner_loop not in INNER_LOOPS:
            raise ValueError(
                f"inner_loop must be one of {', '.join(INNER_LOOPS)}, got {inner_loop!r}"
            )
        self.inner_loop = inner_loop
        if not isinstance(controller, Controller):
            raise TypeError(f"controller must implement fsigc.control.Controller, got {controller}")
        self.reference = reference
        self.controller = controller
        if estimator is None:
            pos_std, vel_std = _sensor_stds(sensor, self.config.sensor)
            estimator = KalmanEstimator(self.config.dt, pos_std=pos_std, vel_std=vel_std)
        self.estimator = estimator
        self.attitude = attitude if attitude is not None else AttitudeController(VehicleParams())
        if isinstance(fmu, PlantFMU):
            if fmu.fmi_version != self.config.fmi_version:
                raise ValueError(
                    f"fmu is FMI {fmu.fmi_version}, config.fmi_version={self.config.fmi_version}"
                )
            self.plant = fmu
        else:
            if fmu is None:
                from fsigc.fmu.locate import fmu_path

                fmu = fmu_path(fmi_version=self.config.fmi_version)
            self.plant = PlantFMU(fmu, fmi_version=self.config.fmi_version)
        self._sensor = sensor
        self.fault_hook = fault_hook

    def _use_compiled_inner_loop(self) -> bool:
        """Resolve :attr:`inner_loop` for a run (``InnerLoopError`` if "compiled" cannot run)."""
        mode = self.inner_loop
        if mode not in INNER_LOOPS:  # the attribute may have been reassigned
            raise ValueError(f"inner_loop must be one of {', '.join(INNER_LOOPS)}, got {mode!r}")
        if mode == "python":
            return False
        why = inner_loop_blocker(self.attitude, self.plant, self.fault_hook)
        if why is None:
            return True
        if mode == "compiled":
            raise InnerLoopError(f"inner_loop='compiled' cannot run: {why}")
        if why.startswith(BUILD_FAILED) and not _warned["inner_loop"]:
            _warned["inner_loop"] = True
            warnings.warn(
                f"the compiled inner loop is unavailable, using Python: {why}",
                RuntimeWarning,
                stacklevel=3,
            )
        return False

    def plant_parameters(self) -> dict[str, float]:
        """The plant's parameter values in this run (FMU start values plus overrides)."""
        out = {n: self.plant.start_values[n] for n in PARAMETERS if n in self.plant.start_values}
        out.update({k: float(v) for k, v in self.config.plant_params.items()})
        return out

    def initial_state(self) -> dict[str, float]:
        """Initial-state parameters: on r(0) with the reference velocity, level, hover thrust."""
        s0 = self.reference.sample(0.0)
        par = self.plant_parameters()
        psi = self.config.yaw_ref
        p0, v0 = np.asarray(s0.p, dtype=float), np.asarray(s0.v, dtype=float)
        return {
            "x0": p0[0], "y0": p0[1], "z0": p0[2],
            "vx0": v0[0], "vy0": v0[1], "vz0": v0[2],
            "qw0": np.cos(psi / 2), "qx0": 0.0, "qy0": 0.0, "qz0": np.sin(psi / 2),
            "wx0": 0.0, "wy0": 0.0, "wz0": 0.0,
            "thrust0": par["mass"] * par["g"],
        }  # fmt: skip

    def _make_sensor(self, rng: np.random.Generator) -> Any:
        """The run's sensor: the supplied one, reset, or a fresh GnssSensor on ``rng``."""
        if self._sensor is not None:
            reset = getattr(self._sensor, "reset", None)
            if callable(reset):
                try:
                    reset()
                except Exception as exc:
                    raise SimulationError(repr(exc), 0.0, "sensor.reset") from exc
            return self._sensor
        from fsigc.estimation.sensors import GnssSensor

        return GnssSensor(**self.config.sensor, rng=rng)

    def run(
        self,
        duration: float,
        *,
        log_path: str | os.PathLike[str] | None = None,
        progress: Callable[[int], None] | None = None,
        meta: Mapping[str, Any] | None = None,
    ) -> SimResult:
        """Fly the closed loop for ``duration`` seconds.

        Parameters
        ----------
        duration : float
            Simulated time [s], positive; rounded down to whole control periods.
        log_path : path, optional
            Where to write the CSV log (also written, partial, when the run fails).
        progress : callable, optional
            Called with the number of control steps just completed (e.g. a tqdm ``update``).
        meta : mapping, optional
            Extra entries for ``log.meta``.

        Returns
        -------
        SimResult

        Raises
        ------
        ValueError
            On a non-positive or non-finite duration, a duration shorter than ``dt`` or of
            more than :data:`MAX_STEPS` periods, a delay longer than the duration.
        fsigc.fmu.plant.PlantParameterError
            A ``plant_params`` value the FMU refuses (a ``ValueError`` naming it), before
            anything is flown or written.
        InnerLoopError
            With ``inner_loop="compiled"`` where the compiled inner loop cannot run (a
            ``ValueError``; see :class:`Simulation`).
        SimulationError
            When an FMI call fails mid-run, or the sensor, estimator, controller or fault hook
            raises, or the sensor returns a measurement not of shape (6,) (partial log in
            ``err.log``; the stage in ``err.function``).
        ControllerOutputError
            When the controller returns a non-finite or wrongly shaped ``a_des``.
        KeyboardInterrupt
            Passed on, with the log of the complete steps in its ``log`` attribute (and
            written to ``log_path``).
        """
        cfg = self.config
        if not (np.isfinite(duration) and duration > 0):
            raise ValueError(f"duration must be a positive number of seconds, got {duration}")
        n_steps = int(np.floor(duration / cfg.dt + 1e-9))
        if n_steps < 1:
            raise ValueError(
                f"duration={duration} s is shorter than one control period dt={cfg.dt}"
            )
        if n_steps > MAX_STEPS:
            raise ValueError(
                f"duration={duration} s is more than MAX_STEPS={MAX_STEPS} control periods "
                f"dt={cfg.dt} s (at most {MAX_STEPS * cfg.dt:g} s)"
            )
        if cfg.delay_steps > n_steps:
            raise ValueError(
                f"delay={cfg.delay} s must not exceed the run's duration={duration} s "
                "(no command issued would ever be applied)"
            )
        if cfg.plant_params:
            self.plant.check_parameters(cfg.plant_params)
        ref = self.reference
        ss = np.random.SeedSequence(int(cfg.seed))
        rng_dist, rng_sensor = (np.random.default_rng(s) for s in ss.spawn(2))
        par = self.plant_parameters()
        mass, c1, c2 = par["mass"], par["drag_lin"], par["drag_quad"]
        wind = None if cfg.wind is None else np.asarray(cfg.wind, dtype=float)
        const_acc = np.zeros(3) if cfg.const_acc is None else np.asarray(cfg.const_acc, float)
        dt, nsub = cfg.dt, int(cfg.substeps)
        h = dt / nsub
        d = cfg.delay_steps
        att = self.attitude
        yaw_ref = cfg.yaw_ref
        hook = self.fault_hook
        true_state = cfg.true_state
        compiled = self._use_compiled_inner_loop()

        # The loop works on Python floats and lists (NumPy's per-call overhead dwarfs 3-vector
        # arithmetic). What the log needs is kept compactly: the plant outputs, measurements,
        # estimates and disturbances in preallocated arrays, the commands in _Rows; the
        # reference columns and a_cmd are computed once, vectorised, by finish().
        y_buf = np.full((n_steps, len(OUTPUTS)), np.nan)
        z_buf = np.full((n_steps, 6), np.nan)
        ph_buf = np.full((n_steps, 3), np.nan)
        vh_buf = np.full((n_steps, 3), np.nan)
        dist_buf = np.full((n_steps, 3), np.nan)
        issued = _Rows(3)  # a_des, read-only arrays shared with the FIFO
        cmds = _Rows(4)  # thrust and torques of the first sub-step
        t_fmu = t_ctrl = t_est = t_att = t_sens = 0.0
        log_meta = {
            "controller": getattr(self.controller, "name", type(self.controller).__name__),
            "estimator": "true-state" if cfg.true_state else self.estimator.name,
            "dt": dt, "substeps": nsub, "delay": cfg.delay, "noise_acc": cfg.noise_acc,
            "seed": cfg.seed, "fmi_version": cfg.fmi_version, "plant_params": par,
            "inner_loop": "compiled" if compiled else "python",
        }  # fmt: skip
        log_meta.update(meta or {})
        done = 0
        a0 = np.zeros(3)

        def finish(source: Any = ref) -> SimLog:
            data = _log_columns(
                done, dt, d, a0, source, y_buf, z_buf, ph_buf, vh_buf, dist_buf, issued, cmds,
                att,
            )  # fmt: skip
            log = SimLog(data, meta=log_meta)
            log.meta["steps"] = done
            if log_path is not None:
                log.to_csv(log_path)
            return log

        perf = _time.perf_counter
        wall0 = perf()
        plant = self.plant
        controller, estimator = self.controller, self.estimator
        setpoint, substep = att.setpoint, att.substep
        add_issued, add_cmd = issued.rows.append, cmds.rows.append
        try:
            sensor = self._make_sensor(rng_sensor)
            measure = sensor.measure
            plant.start({**par, **self.initial_state()}, t0=0.0)
            controller.reset()
            s0 = ref.sample(0.0)
            a0 = _frozen(np.array(s0.a, dtype=float))
            # read-only entries: the controller sees the FIFO itself (obs.pending), not copies
            fifo: deque[np.ndarray] = deque(a0 for _ in range(d))
            u_prev = a0
            cu = plant.input_buffer
            advance = plant.advance
            # the plant's fast path is bound now: the compiled loop takes its pointers, if
            # advance() calls exactly them (a subclass may wrap the calls it binds)
            if compiled and not plant.fast_path_intact():
                if self.inner_loop == "compiled":
                    raise InnerLoopError(
                        "inner_loop='compiled' cannot run: the plant wraps the FMI calls "
                        "advance() makes (its bound calls are not the FMI functions)"
                    )
                compiled = False
                log_meta["inner_loop"] = "python"
            period = CompiledInnerLoop(plant, att, nsub, h).period if compiled else None
            y = plant.outputs().tolist()
            estimator.reset(0.0, np.array(y[0:3]), np.array(y[3:6]))
            dist: list[list[float]] = []
            for k in range(n_steps):
                t = k * dt
                y_buf[k] = y
                kb = k % _NOISE_BLOCK
                if kb == 0:
                    # a block of draws is the same stream as one draw of 3 per step
                    nb = min(_NOISE_BLOCK, n_steps - k)
                    block = const_acc + cfg.noise_acc * rng_dist.standard_normal((nb, 3))
                    dist_buf[k : k + nb] = block
                    dist = block.tolist()
                # sensor and estimator
                c0 = perf()
                try:
                    z = np.asarray(measure(t, np.array(y[0:3]), np.array(y[3:6])), dtype=float)
                except Exception as exc:
                    raise SimulationError(repr(exc), t, "sensor.measure") from exc
                if z.shape != (6,):
                    raise SimulationError(
                        f"the sensor returned z of shape {z.shape}; shape (6,) (p, v) is required",
                        t,
                        "sensor.measure",
                    )
                c1_ = perf()
                try:
                    est: Estimate = estimator.step(t, z, u_prev.copy())  # FIFO entry: read-only
                except Exception as exc:
                    raise SimulationError(repr(exc), t, "estimator.step") from exc
                c2_ = perf()
                t_sens += c1_ - c0
                t_est += c2_ - c1_
                if true_state:
                    p_obs, v_obs, extra = np.array(y[0:3]), np.array(y[3:6]), {}
                else:
                    p_obs, v_obs, extra = est.p, est.v, dict(est.extra)
                obs = Observation(
                    t=t, p=p_obs.copy(), v=v_obs.copy(), pending=tuple(fifo), dt=dt, extra=extra
                )
                c0 = perf()
                try:
                    a_raw = controller.make_step(obs, ref)
                except Exception as exc:
                    raise SimulationError(repr(exc), t, "controller.make_step") from exc
                t_ctrl += perf() - c0
                a_des = np.array(a_raw, dtype=float)
                if a_des.shape != (3,) or not all(map(isfinite, a_des.tolist())):
                    raise ControllerOutputError(
                        f"controller {log_meta['controller']!r} returned a_des={a_raw!r}; "
                        "a finite array of shape (3,) is required",
                        t,
                        "controller.make_step",
                    )
                fifo.append(_frozen(a_des))
                a_app = fifo.popleft()
                # disturbance, held over the control period
                dx, dy, dz = dist[kb]
                if wind is not None:
                    w0, w1, w2 = _wind_acc(np.array(y[3:6]), wind, c1, c2, mass).tolist()
                    dx, dy, dz = dx + w0, dy + w1, dz + w2
                    dist_buf[k] = dx, dy, dz
                # attitude loop on the true state, FMU sub-steps
                c0 = perf()
                ax, ay, az = a_app.tolist()
                sp = setpoint(ax, ay, az, yaw_ref)
                cu[4], cu[5], cu[6] = dx, dy, dz
                if period is not None:
                    # compiled: "attitude" is the setpoint, "fmu" the sub-steps (both layers)
                    c1_ = perf()
                    t_att += c1_ - c0
                    cmd0, y = period(sp)
                    add_cmd(cmd0)
                    t_fmu += perf() - c1_
                else:
                    for j in range(nsub):
                        thrust, tx, ty, tz = substep(sp, y[6:10], y[13:16])
                        c1_ = perf()
                        t_att += c1_ - c0
                        if j == 0:
                            add_cmd((thrust, tx, ty, tz))
                        if hook is None:
                            cu[0], cu[1], cu[2], cu[3] = thrust, tx, ty, tz
                            y = advance(h)
                        else:
                            u = np.array([thrust, tx, ty, tz, dx, dy, dz])
                            try:
                                u = np.asarray(hook(t + j * h, u), dtype=float)
                            except Exception as exc:
                                raise SimulationError(repr(exc), t + j * h, "fault_hook") from exc
                            c1_ = perf()  # the hook's time is the master's
                            plant.step(u, h)
                            y = plant.outputs().tolist()
                        c0 = perf()
                        t_fmu += c0 - c1_
                # log what held at t_k (the plant outputs and the disturbance are in already)
                add_issued(a_des)
                z_buf[k] = z
                ph_buf[k] = p_obs
                vh_buf[k] = v_obs
                done = k + 1
                u_prev = a_app
                if kb == _NOISE_BLOCK - 1:
                    issued.flush()
                    cmds.flush()
                if progress is not None:
                    progress(1)
        except SimulationError as err:
            try:
                err.log = finish()
            except Exception as exc:  # e.g. the reference that failed the run fails again
                log_meta["reference_error"] = repr(exc)
                err.log = finish(_UnavailableReference())
                err.add_note(f"the partial log's reference columns are NaN: {exc!r}")
            raise
        except KeyboardInterrupt as stop:
            # Ctrl-C: the complete steps are kept as for a failure (and written to log_path)
            try:
                stop.log = finish()  # type: ignore[attr-defined]
            except Exception:  # the interrupt matters more than the partial log
                stop.log = None  # type: ignore[attr-defined]
            raise
        finally:
            plant.stop()
        log = finish()
        wall = perf() - wall0
        timing = {
            "fmu": t_fmu, "controller": t_ctrl, "estimator": t_est, "attitude": t_att,
            "sensor": t_sens, "total": wall,
        }  # fmt: skip
        timing["master"] = wall - sum(
            timing[k] for k in ("fmu", "controller", "estimator", "attitude", "sensor")
        )
        timing["sim_time"] = n_steps * dt
        return SimResult(log=log, timing=timing, config=cfg)


_NOISE_BLOCK = 256
"""Control periods per block of disturbance draws (and per flush of the command rows)."""

_warned = {"inner_loop": False}
"""Warn once per process that "auto" falls back to the Python inner loop for want of a build."""


def _frozen(a: np.ndarray) -> np.ndarray:
    """``a`` made read-only (FIFO entries are shared with the controller and the log)."""
    a.flags.writeable = False
    return a


class _Rows:
    """Rows of ``width`` floats appended one at a time, kept in NumPy blocks (compact)."""

    __slots__ = ("blocks", "rows", "width")

    def __init__(self, width: int) -> None:
        self.width = width
        self.rows: list[Any] = []
        self.blocks: list[np.ndarray] = []

    def flush(self) -> None:
        """Move the appended rows into a block (``rows`` stays the same list object)."""
        if self.rows:
            self.blocks.append(np.array(self.rows, dtype=float).reshape(-1, self.width))
            self.rows.clear()

    def array(self, n: int) -> np.ndarray:
        """The first ``n`` rows, shape (n, width)."""
        self.flush()
        if not self.blocks:
            return np.empty((0, self.width))
        if len(self.blocks) > 1:
            self.blocks[:] = [np.concatenate(self.blocks)]
        return self.blocks[0][:n].copy()


class _UnavailableReference:
    """Stand-in for a reference that cannot be sampled any more: NaN columns, so that a failed
    run still returns the rest of its partial log."""

    @staticmethod
    def sample_many(ts: np.ndarray) -> dict[str, np.ndarray]:
        n = len(ts)
        nan = np.full((n, 3), np.nan)
        return {"p": nan, "v": nan, "a": nan, "R": np.full((n, 3, 3), np.nan)}


def _reference_columns(ref: Any, ts: np.ndarray) -> tuple[np.ndarray, ...]:
    """``p, v, a`` (n, 3) and ``R`` (n, 3, 3) of the reference at the times ``ts``.

    One vectorised ``sample_many`` when the reference has one (every
    :class:`fsigc.paths.Reference` does; on the paper's paths it equals ``sample`` to the bit,
    elsewhere to rounding), else ``sample`` per time.
    """
    n = len(ts)
    many = getattr(ref, "sample_many", None)
    if n and callable(many):
        d = many(ts)
        cols = tuple(np.asarray(d[k], dtype=float) for k in ("p", "v", "a", "R"))
    else:
        samples = [ref.sample(t) for t in ts.tolist()]
        cols = tuple(
            np.array([np.asarray(getattr(s, k), dtype=float) for s in samples])
            for k in ("p", "v", "a", "R")
        )
    shapes = ((n, 3), (n, 3), (n, 3), (n, 3, 3))
    return tuple(c.reshape(shape) for c, shape in zip(cols, shapes, strict=True))


def _log_columns(
    n: int,
    dt: float,
    d: int,
    a0: np.ndarray,
    ref: Any,
    y_buf: np.ndarray,
    z_buf: np.ndarray,
    ph_buf: np.ndarray,
    vh_buf: np.ndarray,
    dist_buf: np.ndarray,
    issued: _Rows,
    cmds: _Rows,
    att: AttitudeController,
) -> dict[str, np.ndarray]:
    """The log's columns for the first ``n`` complete steps, from what the loop recorded.

    The derived columns repeat, on the stacked rows, the elementwise operations the loop did
    per step before: ``e = p - p_ref``, ``e_fs = R^T e`` (a stack of contiguous matrix-vector
    products, as ``R.T @ e`` was), ``a_applied`` = ``a_ref(0)`` for the first ``d`` steps and
    then ``a_des`` ``d`` steps late, ``a_cmd`` by :meth:`AttitudeController.limited_force_many`.
    """
    ts = np.arange(n) * dt
    y = y_buf[:n]
    col = {name: np.ascontiguousarray(y[:, sl]) for name, sl in _Y_COLUMNS.items()}
    p_ref, v_ref, a_ref, R = _reference_columns(ref, ts)
    e = col["p"] - p_ref
    r_t = np.ascontiguousarray(np.swapaxes(R, 1, 2))
    a_des = issued.array(n)
    a_app = np.concatenate((np.tile(a0, (min(d, n), 1)), a_des[: max(n - d, 0)]))
    cmd = cmds.array(n)
    col.update(
        t=ts,
        p_hat=ph_buf[:n].copy(),
        v_hat=vh_buf[:n].copy(),
        z=z_buf[:n].copy(),
        p_ref=p_ref,
        v_ref=v_ref,
        a_ref=a_ref,
        e=e,
        e_fs=np.matmul(r_t, e[:, :, None])[:, :, 0],
        a_des=a_des,
        a_applied=a_app,
        a_cmd=att.limited_force_many(a_app) / att.vehicle.mass
        - np.array([0.0, 0.0, att.vehicle.g]),
        thrust_cmd=cmd[:, 0].copy(),
        torque_cmd=cmd[:, 1:].copy(),
        a_dist=dist_buf[:n].copy(),
    )
    return {name: col[name] for name in COLUMNS}


def _sensor_stds(sensor: Any, settings: Mapping[str, Any]) -> tuple[float, float]:
    """Position and velocity noise std [m], [m/s] of the sensor a run will use.

    A supplied sensor's ``pos_std``/``vel_std`` attributes, else its ``std`` (six entries
    ``[p (3), v (3)]``, the largest of each three), else ``settings`` (``SimConfig.sensor``,
    which also describe the default sensor) with GnssSensor's defaults of 0.1.
    """
    pos = float(settings.get("pos_std", 0.1))
    vel = float(settings.get("vel_std", 0.1))
    if sensor is None:
        return pos, vel
    if hasattr(sensor, "pos_std") and hasattr(sensor, "vel_std"):
        return float(sensor.pos_std), float(sensor.vel_std)
    std = getattr(sensor, "std", None)
    if std is not None:
        arr = np.asarray(std, dtype=float)
        if arr.shape != (6,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
            raise ValueError(
                f"sensor.std must be six positive finite numbers [p (3), v (3)], got {std!r}"
            )
        return float(arr[:3].max()), float(arr[3:].max())
    return pos, vel


def _wind_acc(v: np.ndarray, wind: np.ndarray, c1: float, c2: float, mass: float) -> np.ndarray:
    """Extra acceleration of a steady wind: drag on the air speed minus the plant's own drag."""
    va = v - wind
    return (-(c1 + c2 * np.linalg.norm(va)) * va + (c1 + c2 * np.linalg.norm(v)) * v) / mass


def simulate(
    reference: Any,
    controller: Controller,
    duration: float,
    config: SimConfig | None = None,
    **kwargs: Any,
) -> SimResult:
    """One run: build a :class:`Simulation`, fly it for ``duration`` s, free the FMU.

    Keyword arguments go to :class:`Simulation` (``estimator``, ``attitude``, ``fmu``,
    ``sensor``, ``fault_hook``, ``inner_loop``) or, if they name a :class:`SimConfig` field, to
    the config.
    """
    cfg = config if config is not None else SimConfig()
    fields = set(SimConfig.__dataclass_fields__)
    cfg_kw = {k: kwargs.pop(k) for k in list(kwargs) if k in fields}
    log_path = kwargs.pop("log_path", None)
    if cfg_kw:
        cfg = replace(cfg, **cfg_kw)
    sim = Simulation(reference, controller, cfg, **kwargs)
    try:
        return sim.run(duration, log_path=Path(log_path) if log_path else None)
    finally:
        if not isinstance(kwargs.get("fmu"), PlantFMU):
            sim.plant.close()
