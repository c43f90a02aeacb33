"""``fsigc certify``: certified ultimate bound of the IGC-(NN)MPC or PID loop on a scenario.

Linearises the controller as built at the scenario's operating points, bounds the model error
and estimation error from held-out co-simulation data (scenario approach), the process noise as a
stationary Gaussian (split bound, default) or at a stated quantile (peak bound), and asks
:mod:`lmi` for the verdict, the delay-mismatch range and the ultimate bound (see
:mod:`verification.certify`). Writes ``certificate.json`` (re-verifiable
with ``fsigc-lmi check``), ``summary.json`` and ``lyapunov.png`` (V and ΔV along a run).

Exit codes as ``fsigc-lmi``: 0 certified, 1 not certified or inconclusive, 2 bad input.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

__all__ = ["register", "run"]


def _key_value(text: str) -> tuple[str, Any]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        return key.strip(), json.loads(value)
    except json.JSONDecodeError:
        return key.strip(), value


def _trace(out: Path, cert: Any, args: argparse.Namespace, context: Any) -> dict[str, Any]:
    import numpy as np

    from fsigc.paths import get_reference
    from fsigc.simulation import SimConfig
    from verification.certify import build_controller
    from verification.linear import lifted_loop
    from verification.lyapunov import lifted_states, lyapunov_trace, offset_run, plot_traces

    if cert.P is None:
        return {}
    ref = get_reference(args.scenario)
    from verification.monitor import make_monitor

    ctrl = build_controller(args.controller, context, **dict(args.option))
    mon = make_monitor(ctrl)
    rec = None
    if cert.models[-1].observer_corrected:
        from verification.monitor import CorrectionRecorder

        rec = CorrectionRecorder(ctrl)  # the observer's correction term, per step
    seed = args.seed0 + args.runs
    cfg = SimConfig(dt=context.dt, delay=context.delay, noise_acc=args.noise_acc, seed=seed)
    offset = (args.trace_offset, 0.0, 0.0)
    log = offset_run(ref, ctrl, args.trace_duration, cfg, offset)
    model = cert.models[-1]
    lifted = lifted_loop(model)
    settings = getattr(ctrl, "settings", None)
    z = lifted_states(log, ref, model, lifted, getattr(settings, "feedforward_lead", 0.0),
                      corrections=None if rec is None else rec.corrections)  # fmt: skip
    V, dV = lyapunov_trace(z, cert.P)
    t = np.asarray(log["t"])
    ok = np.isfinite(V[:-1]) & np.isfinite(dV)
    outside = ok & (V[:-1] > 1.0)
    title = f"{args.controller} on {args.scenario}: V = z'Pz (certified P), seed {seed}"
    plot_traces(t, V, dV, str(out / "lyapunov.png"), title)
    e = np.linalg.norm(np.asarray(log["e"]), axis=1)
    inside_V = np.flatnonzero(np.isfinite(V) & (V <= 1.0))
    entry = int(inside_V[0]) if inside_V.size else e.size
    return {
        "first_step_in_set": entry,
        "linearity": mon.summary(),
        "seed": seed,
        "duration_s": args.trace_duration,
        "initial_offset_m": list(offset),
        "steps": int(ok.sum()),
        "fraction_V_le_1": float(np.mean(V[np.isfinite(V)] <= 1.0)),
        "steps_outside": int(outside.sum()),
        "fraction_dV_negative_outside": float(np.mean(dV[outside] < 0)) if outside.any() else None,
        "fraction_dV_negative": float(np.mean(dV[ok] < 0)),
        "max_error_m": float(e.max()),
        "fraction_error_inside_bound": float(np.mean(e <= cert.ultimate_bound)),
        "fraction_error_inside_bound_after_entry": float(np.mean(e[entry:] <= cert.ultimate_bound)),
    }


def run(args: argparse.Namespace) -> int:
    """Run ``fsigc certify``; returns the exit code."""
    from fsigc.cli._common import check_out_dir

    out = Path(args.out)
    try:
        check_out_dir(out)  # before the minutes the certificate takes, not after
    except ValueError as exc:
        print(f"fsigc certify: {exc}", file=sys.stderr)
        return 2

    from fsigc.control.registry import ControllerContext
    from fsigc.nn.model import NNInputError
    from fsigc.nn.weights import WeightsError
    from lmi import LmiInputError, save_certificates
    from verification.certify import certify_loop
    from verification.errors import MissingWeightsError, VerificationInputError

    say = (lambda line: print(line, file=sys.stderr)) if args.verbose else None
    try:
        context = ControllerContext(dt=args.dt, delay=args.delay)
        if abs(context.delay_steps * args.dt - args.delay) > 1e-9:
            raise VerificationInputError("--delay", f"{args.delay} s is not a multiple of --dt")
        cert = certify_loop(
            args.controller, args.scenario, context=context, options=dict(args.option),
            duration=args.duration, runs=args.runs, seed0=args.seed0, stride=args.stride,
            epsilon=args.epsilon, beta=args.beta, noise_probability=args.noise_probability,
            noise_acc=args.noise_acc, nn_bound=args.nn_bound, gain_scale=args.gain_scale,
            bound=args.bound, delay_search=args.delay_search,
            delay_range=not args.no_delay_range, progress=say,
        )  # fmt: skip
    except MissingWeightsError as exc:
        print(f"fsigc certify: {exc}", file=sys.stderr)
        return 2
    except (VerificationInputError, LmiInputError, WeightsError, NNInputError) as exc:
        print(f"fsigc certify: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    save_certificates(out / "certificate.json", cert.certificates)
    summary = cert.summary()
    if not args.no_trace:
        summary["lyapunov"] = _trace(out, cert, args, context)
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=float) + "\n")
    d = cert.disturbance
    md = cert.max_delay
    print(f"controller {args.controller} on {args.scenario}: {cert.verdict.value}")
    if not d:
        rho = ", ".join(f"{r:.6f}" for r in cert.assumptions.get("spectral_radius", []))
        print(f"the linearised loop is not certified stable (spectral radius {rho}); "
              "no bound computed")  # fmt: skip
        print(f"written: {out / 'certificate.json'}, {out / 'summary.json'}")
        return 0 if cert.certified else 1
    lmi_rng = md.get("lmi_s")
    print(
        "maximum delay (controller tuned for "
        f"{md['nominal_steps'] * args.dt:.3g} s): exact {md['exact_s']:.3g} s"
        + (f"; LMI certified [{lmi_rng[0]:.3g}, {lmi_rng[1]:.3g}] s (time-varying)"
           if lmi_rng else "; LMI: not certified / not run")
    )  # fmt: skip
    ub = cert.ultimate_bound
    # the FS axes, or inertial x, y, z for a non-isotropic inertial PID loop
    names = d.get("bounds", {}).get("channels", {}).get("axes", ["T", "N", "B"])
    print(
        f"ultimate bound: ||e_p|| <= {ub:.4g} m"
        + ("" if math.isnan(ub) else
           f" (per axis {', '.join(names)}: " + ", ".join(f"{b:.4g}" for b in cert.axis_bounds)
           + " m)")
    )  # fmt: skip
    for kind in ("split", "peak"):
        b = d.get("bounds", {}).get(kind)
        if b is None:
            continue
        used = " (used)" if kind == d["bound_used"] else " (reported, not used)"
        parts = f"{b['w_part_m']:.4g} (w) + {b['eta_part_m']:.4g} (eta)"
        if kind == "split":
            parts += f" + {b['noise_radius_m']:.4g} (Gaussian noise radius)"
        if b["feedforward_response_m"]:
            parts += f" + {b['feedforward_response_m']:.4g} (feed-forward deficit response)"
        print(f"  {kind} bound{used}: {b['verdict']}, ||e_p|| <= {b['ultimate_bound_m']:.4g} m"
              f" = {parts}")  # fmt: skip
    ch = d.get("bounds", {}).get("channels", {})
    if "used" in ch:
        print("  per-unit ||e_p|| bounds [m per unit input], the smaller used: "
              + "; ".join(f"{c}: ellipsoid {ch[f'{c}_ellipsoid_unit_m']:.4g}, peak gain "
                          f"{ch[f'{c}_gain_unit_m']:.4g} -> {ch['used'][c]['kind']} "
                          f"[{ch['used'][c]['certificate_index']}]"
                          for c in ("w", "eta")))  # fmt: skip
    sums = [(k, d["bounds"][k]["certificate_index"]) for k in ("split", "peak")
            if "certificate_index" in d.get("bounds", {}).get(k, {})]  # fmt: skip
    if sums:
        where = ", ".join(f"{k} bound = [{i}]" for k, i in sums)
        print(f"  re-derived by `fsigc-lmi check` from the certificates it sums: {where} "
              "(the input bounds w, eta are assumptions)")  # fmt: skip
    axis_sums = [(k, d["bounds"][k]) for k in ("split", "peak")
                 if "axis_certificate_indices" in d.get("bounds", {}).get(k, {})]  # fmt: skip
    if axis_sums:
        where = "; ".join(
            f"{k} " + ", ".join(f"{ax} {v:.4g} m = [{i}]" for ax, v, i in
                                zip(names, b["axis_bounds_m"], b["axis_certificate_indices"],
                                    strict=True))
            for k, b in axis_sums
        )  # fmt: skip
        print(f"  per-axis bounds, re-derived sums too: {where}")
    print(f"disturbance: {d['statement']}")
    if "feedforward_deficit" in d:
        ff = d["feedforward_deficit"]
        print(f"feed-forward deficit of the PID: ||q|| <= {ff['max_norm']:.4g} m/s^2, "
              f"{ff['treatment']}")  # fmt: skip
    print(
        f"model error bound ({d['model']}, {d['used']}): "
        f"{d['model_residual']['value']:.4g} m/s^2 from {d['model_residual']['n']} samples"
        + (f"; Lipschitz bound {d['lipschitz']['bound']:.4g} m/s^2 (L = "
           f"{d['lipschitz']['used']:.4g}, covering radius {d['lipschitz']['covering_radius']:.3g})"
           if "lipschitz" in d else "")
    )  # fmt: skip
    lin = cert.assumptions["linearity"]
    print(
        f"linearity: constraints / clamps inactive in {100 * lin['fraction_linear']:.2f} % of "
        f"{lin['steps']} steps, {lin['solver_failures']} solver failures"
    )
    lyap = summary.get("lyapunov") or {}
    if "skipped" in lyap:
        print(f"Lyapunov trace: skipped ({lyap['skipped']})")
    elif lyap:
        print(
            f"Lyapunov trace: dV < 0 in {100 * (lyap['fraction_dV_negative_outside'] or 0):.1f} % "
            f"of the {lyap['steps_outside']} steps outside V <= 1 (start {args.trace_offset:g} m "
            f"off); after entering V <= 1 the error stays inside the bound "
            f"{100 * lyap['fraction_error_inside_bound_after_entry']:.2f} % of the time"
        )
    print(f"written: {out / 'certificate.json'}, {out / 'summary.json'}")
    return 0 if cert.certified else 1


def register(subparsers: Any) -> None:
    """Add the ``certify`` command."""
    p = subparsers.add_parser(
        "certify",
        help="certify the ultimate bound of a controller's loop on a scenario (LMIs + data)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--controller", required=True, help="igc-mpc, igc-nnmpc, pid, pid-ff or pid-fs")
    p.add_argument("--scenario", required=True, help="reference name (sinusoid, figure8, ...)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--dt", type=float, default=0.01, help="control period [s] (0.01)")
    p.add_argument("--delay", type=float, default=0.05, help="nominal input delay [s] (0.05)")
    p.add_argument("--runs", type=int, default=5, help="held-out data runs (5)")
    p.add_argument("--duration", type=float, default=30.0, help="seconds per data run (30)")
    p.add_argument("--seed0", type=int, default=10_000, help="first data seed (10000)")
    p.add_argument("--stride", type=int, default=10, help="keep every STRIDE-th step (10)")
    p.add_argument("--epsilon", type=float, default=1e-2, help="scenario violation level")
    p.add_argument("--beta", type=float, default=1e-6, help="scenario confidence parameter")
    p.add_argument(
        "--noise-probability", type=float, default=0.999, help="process-noise norm quantile"
    )
    p.add_argument("--noise-acc", type=float, default=0.5, help="process noise std [m/s^2]")
    p.add_argument("--nn-bound", choices=("scenario", "lipschitz"), default="scenario")
    p.add_argument(
        "--bound", choices=("split", "peak"), default="split",
        help="ultimate bound the certificate uses: split (bounded part + Gaussian noise "
        "radius, default) or peak (noise at its quantile every step)",
    )  # fmt: skip
    p.add_argument("--gain-scale", type=float, default=1.0, help="scale the gain (what-if)")
    p.add_argument("--no-delay-range", action="store_true", help="skip the delay-mismatch LMI")
    p.add_argument(
        "--delay-search", choices=("quick", "full"), default="quick",
        help="delay-mismatch intervals tried: half the exact limit first (quick) or the exact "
        "limit first (full, one more slow solve)",
    )  # fmt: skip
    p.add_argument("--no-trace", action="store_true", help="skip the Lyapunov trace run")
    p.add_argument("--trace-duration", type=float, default=20.0, help="trace run length [s]")
    p.add_argument(
        "--trace-offset", type=float, default=1.5, help="initial x offset of the trace run [m]"
    )
    p.add_argument(
        "--option", action="append", type=_key_value, default=[], metavar="KEY=VALUE",
        help="controller option (repeatable), e.g. --option disturbance_observer=0",
    )  # fmt: skip
    p.add_argument("-v", "--verbose", action="store_true", help="progress on stderr")
    p.set_defaults(func=run)
