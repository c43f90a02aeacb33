"""``fsigc simulate``: fly one controller on one reference through the plant FMU.

Prints a metrics table and writes ``metrics.json``, ``log.csv`` and the figures
(``trajectory.png``, ``errors.png``, ``controls.png``) into ``--out``. For IGC-NNMPC it also
prints and writes (``nn_correction`` in ``metrics.json``) the NN correction's counters: steps
whose input left the training box, steps refused, the mean weight, the features out of range;
more than 5 % of the steps out of range prints a warning naming those features. A run that
fails mid-way still writes the log of the steps it completed, then exits with status 1.

Every setting is checked before the flight (exit status 2, one line naming it): the duration
(finite, positive, at most ``fsigc.simulation.MAX_STEPS`` control periods), the delay (a whole
number of periods, at most the duration), ``--skip`` (it must leave logged steps), ``--out``
(not an existing file), the reference (name, parameters, waypoint file), the plant parameters
(checked by the FMU itself: e.g. ``mass`` > 0, ``tau_act`` >= 0) and the sensor settings.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

__all__ = ["register", "run"]


def _key_value(text: str) -> tuple[str, float]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        return key.strip(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{key}: {value!r} is not a number") from None


def _vector3(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    try:
        vals = tuple(float(x) for x in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected three numbers X,Y,Z, got {text!r}") from None
    if len(vals) != 3:
        raise argparse.ArgumentTypeError(f"expected three numbers X,Y,Z, got {text!r}")
    return vals  # type: ignore[return-value]


def register(subparsers: Any) -> None:
    """Add the ``simulate`` command."""
    p = subparsers.add_parser(
        "simulate",
        help="fly a controller on a reference path through the plant FMU",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--path", required=True, help="reference name (see `fsigc paths`) or file")
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="reference parameter (repeatable), e.g. --param A=50",
    )
    p.add_argument("--controller", required=True, help="controller name (pid, pid-fs, ...)")
    p.add_argument("--duration", type=float, required=True, help="simulated time [s]")
    p.add_argument("--seed", type=int, default=0, help="seed of every random source")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--dt", type=float, default=0.01, help="control period [s] (0.01)")
    p.add_argument("--substeps", type=int, default=5, help="attitude sub-steps per period (5)")
    p.add_argument(
        "--delay", type=float, default=0.05, help="input delay [s], a multiple of --dt (0.05)"
    )
    p.add_argument(
        "--noise-acc", type=float, default=0.5, help="disturbance std per axis [m/s²] (0.5)"
    )
    p.add_argument(
        "--wind", type=_vector3, default=None, help="steady wind X,Y,Z [m/s] (drag-like force)"
    )
    p.add_argument(
        "--const-acc", type=_vector3, default=None, help="constant extra acceleration X,Y,Z [m/s²]"
    )
    p.add_argument(
        "--plant-param",
        action="append",
        type=_key_value,
        default=[],
        metavar="KEY=VALUE",
        help="plant FMU parameter override (repeatable), e.g. --plant-param mass=3",
    )
    p.add_argument(
        "--sensor-param",
        action="append",
        type=_key_value,
        default=[],
        metavar="KEY=VALUE",
        help="GNSS sensor setting (repeatable): pos_std, vel_std, rate_hz, pos_rate_hz, "
        "dropout_prob, outlier_prob, outlier_sigma",
    )
    p.add_argument(
        "--estimator",
        choices=("kf", "passthrough"),
        default="kf",
        help="kf: square-root Sage–Husa filter (default); passthrough: raw GNSS",
    )
    p.add_argument("--true-state", action="store_true", help="controller sees the true state")
    p.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="FMI version (2)")
    p.add_argument("--skip", type=float, default=0.0, help="metrics skip this transient [s]")
    p.add_argument("--no-plots", action="store_true", help="do not write the figures")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _reference(spec: str, params: list[str]) -> Any:
    from fsigc.cli.paths import parse_path_spec

    return parse_path_spec(spec, params)


def _nn_summary(controller: Any) -> dict[str, Any] | None:
    """The NN correction's counters (``summary()``) of an IGC-NNMPC, else ``None``."""
    summary = getattr(getattr(controller, "model_correction", None), "summary", None)
    if summary is None:
        return None
    out = dict(summary())
    if out["calls"] == 0:
        out["weight_mean"] = None  # NaN is not JSON
    return out


def run(args: argparse.Namespace) -> int:
    """Carry out ``fsigc simulate``; returns the exit status."""
    from tqdm import tqdm

    from fsigc.cli._common import check_duration, check_out_dir, check_skip, make_out_dir
    from fsigc.control.attitude import AttitudeController, VehicleParams
    from fsigc.control.registry import ControllerContext, make_controller
    from fsigc.metrics import compute_metrics, format_metrics, write_metrics
    from fsigc.simulation import (
        KalmanEstimator,
        PassThroughEstimator,
        SimConfig,
        Simulation,
        SimulationError,
    )

    # everything is checked before the flight, so that a bad setting costs nothing and a
    # finished flight is never lost to a setting only read afterwards (--skip, --out)
    try:
        check_out_dir(args.out)
        cfg = SimConfig(
            dt=args.dt,
            substeps=args.substeps,
            delay=args.delay,
            noise_acc=args.noise_acc,
            wind=args.wind,
            const_acc=args.const_acc,
            true_state=args.true_state,
            plant_params=dict(args.plant_param),
            sensor=dict(args.sensor_param),
            fmi_version=args.fmi,
            seed=args.seed,
        )
        n_steps = check_duration(args.duration, cfg.dt)
        if cfg.delay_steps > n_steps:
            raise ValueError(f"--delay {args.delay} s must not exceed --duration {args.duration} s")
        check_skip(args.skip, n_steps, cfg.dt)
        from fsigc.estimation.sensors import GnssSensor

        GnssSensor(**cfg.sensor)  # its settings' ranges, checked by the sensor itself
        reference = _reference(args.path, args.param)
        vehicle = VehicleParams()
        attitude = AttitudeController(vehicle)
        ctx = ControllerContext(dt=cfg.dt, delay=cfg.delay, vehicle=vehicle, attitude=attitude)
        controller = make_controller(args.controller, ctx)
        if args.estimator == "kf":
            estimator: Any = KalmanEstimator(
                cfg.dt,
                pos_std=float(cfg.sensor.get("pos_std", 0.1)),
                vel_std=float(cfg.sensor.get("vel_std", 0.1)),
            )
        else:
            estimator = PassThroughEstimator()
        sim = Simulation(reference, controller, cfg, estimator=estimator, attitude=attitude)
    except ValueError as err:
        print(f"fsigc simulate: error: {err}", file=sys.stderr)
        return 2
    try:
        if cfg.plant_params:
            sim.plant.check_parameters(cfg.plant_params)
        out = make_out_dir(args.out)
    except ValueError as err:
        sim.plant.close()
        print(f"fsigc simulate: error: {err}", file=sys.stderr)
        return 2
    show = not args.quiet and sys.stderr.isatty() and n_steps >= 500
    meta = {"path": args.path, "path_params": list(args.param)}
    with tqdm(total=n_steps, disable=not show, unit="step", desc=controller.name) as bar:
        try:
            result = sim.run(
                args.duration, log_path=out / "log.csv", progress=bar.update, meta=meta
            )
        except SimulationError as err:
            bar.close()
            n = len(err.log) if err.log is not None else 0
            print(
                f"fsigc simulate: run failed: {err}\n"
                f"  the log of the {n} completed steps is in {out / 'log.csv'}",
                file=sys.stderr,
            )
            return 1
        except ValueError as err:  # e.g. a sensor setting out of range, found at start-up
            bar.close()
            print(f"fsigc simulate: error: {err}", file=sys.stderr)
            return 2
        except KeyboardInterrupt as stop:
            bar.close()
            log = getattr(stop, "log", None)
            kept = (
                f"the log of the {len(log)} completed steps is in {out / 'log.csv'}"
                if log is not None
                else "no log written"
            )
            print(f"fsigc simulate: interrupted; {kept}", file=sys.stderr)
            return 130
        finally:
            sim.plant.close()
    log = result.log
    metrics = compute_metrics(log, reference, skip=args.skip)
    settings = {
        "path": args.path,
        "path_params": list(args.param),
        "controller": controller.name,
        "estimator": "true-state" if cfg.true_state else estimator.name,
        "duration": args.duration,
        "seed": cfg.seed,
        "dt": cfg.dt,
        "substeps": cfg.substeps,
        "delay": cfg.delay,
        "noise_acc": cfg.noise_acc,
        "wind": cfg.wind,
        "const_acc": cfg.const_acc,
        "plant_params": cfg.plant_params,
        "sensor": cfg.sensor,
        "fmi_version": cfg.fmi_version,
        "real_time_factor": result.timing["sim_time"] / result.timing["total"],
    }
    extra: dict[str, Any] = {"settings": settings}
    nn = _nn_summary(controller)
    if nn is not None:
        extra["nn_correction"] = nn
    write_metrics(metrics, out / "metrics.json", **extra)
    title = f"{controller.name} on {args.path}"
    print(format_metrics(metrics, title=title))
    if nn is not None:
        from fsigc.nn.controller import format_summary, summary_warning

        print(format_summary(nn))
        warning = summary_warning(nn)
        if warning is not None:
            print(f"fsigc simulate: warning: {warning}", file=sys.stderr)
    if not args.no_plots:
        from fsigc.plotting import save_figures

        save_figures(log, out, title=title)
    print(
        f"wrote {out / 'metrics.json'}, {out / 'log.csv'}" + ("" if args.no_plots else ", figures")
    )
    return 0
