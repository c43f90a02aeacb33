"""Time of one IGC-MPC control step (DAQP) against the Opti + Ipopt reference step.

Run: ``.venv/bin/python benchmarks/bench_mpc.py [--steps 2000] [--ipopt-steps 200] [--json]``.

The observations come from a closed-loop run on the paper's sinusoid (inertial double
integrator with the 0.05 s input-delay FIFO, 0.5 m/s² acceleration noise), recorded once; then,
in the same process and on exactly the same observations:

* ``daqp step``: :meth:`IGCMPCController.make_step` with the default settings (validation,
  delay prediction, reference cache, condensing, DAQP, command; the projection onto the
  path is only logged: it runs when ``stats["path_distance"]`` is read);
* ``ipopt step``: the same controller with ``solver="ipopt"`` (the same problem as a CasADi
  Opti multiple-shooting NLP, the analogue of the paper's fmincon) on the first
  ``--ipopt-steps`` observations; the DAQP step is also timed on that same prefix;
* ``daqp solve`` / ``ipopt solve``: the solver calls alone (``stats["solve_time"]``);
* ``nnmpc step``: the IGC-NNMPC, the same controller with the trained NN correction
  (:class:`fsigc.nn.controller.NNModelCorrection` of ``build/nn/weights.npz``, or
  ``--weights``; left out with a note when there are none), on all observations;
* ``... numpy`` steps: the same IGC-MPC and IGC-NNMPC with ``kernel="numpy"`` (the condensed
  cost built by numpy instead of the compiled kernel of :mod:`fsigc.control.mpc_kernel` and
  :mod:`fsigc.nn.compiled`), the baseline of the compiled path's speed-up;
* baselines for scale: ``PID+FF step`` (:class:`fsigc.control.pid.PIDController` with the
  reference feed-forward) and ``sample + project`` (one ``reference.sample`` and one
  ``reference.project``, the reference calls every step of the MPC makes).

Reported: median and 95th percentile [µs], the ratio ipopt/daqp of the medians on the common
prefix, and the DAQP and NN-MPC steps over each baseline. The DAQP, NN-MPC and PID+FF steps are
timed interleaved, observation by observation, over ``--rounds`` passes (samples pooled), so a
change in the machine's load hits them alike. Timings on a shared machine are noisy; compare
the ratios.
"""

from __future__ import annotations

import argparse
import json
import time

import fsigc.cli  # noqa: F401  (first: one BLAS thread, as the fsigc command runs)

# isort: split
import numpy as np


def _record(ref, n_steps: int, seed: int):
    from fsigc.control.base import Observation
    from fsigc.control.mpc import IGCMPCController

    dt, delay = 0.01, 5
    rng = np.random.default_rng(seed)
    ctrl = IGCMPCController()
    s0 = ref.sample(0.0)
    p, v = s0.p.copy(), s0.v.copy()
    fifo = [s0.a.copy() for _ in range(delay)]
    out = []
    for k in range(n_steps):
        obs = Observation(t=k * dt, p=p.copy(), v=v.copy(), pending=tuple(fifo), dt=dt)
        out.append(obs)
        fifo.append(ctrl.make_step(obs, ref))
        acc = fifo.pop(0) + 0.5 * rng.normal(size=3)
        p, v = p + dt * v + 0.5 * dt * dt * acc, v + dt * acc
    return out


def _time(ctrl, ref, observations):
    ctrl.reset()
    step, solve = [], []
    for obs in observations:
        t0 = time.perf_counter()
        ctrl.make_step(obs, ref)
        step.append(time.perf_counter() - t0)
        stats = getattr(ctrl, "stats", {})
        solve.append(stats.get("solve_time", np.nan))
    return np.array(step) * 1e6, np.array(solve) * 1e6, dict(getattr(ctrl, "stats", {}))


def _time_interleaved(ctrls, ref, observations, rounds: int):
    """Step times [µs] of several controllers, one observation at a time in turn."""
    steps = [[] for _ in ctrls]
    solves = [[] for _ in ctrls]
    for _ in range(rounds):
        for c in ctrls:
            c.reset()
        for obs in observations:
            for i, c in enumerate(ctrls):
                t0 = time.perf_counter()
                c.make_step(obs, ref)
                steps[i].append(time.perf_counter() - t0)
                solves[i].append(getattr(c, "stats", {}).get("solve_time", np.nan))
    return [
        (np.array(st) * 1e6, np.array(so) * 1e6, dict(getattr(c, "stats", {})))
        for st, so, c in zip(steps, solves, ctrls, strict=True)
    ]


def _nn_controller(weights, **options):
    """The IGC-NNMPC (``make_igc_nnmpc``'s settings on the default MPC), or None without
    weights."""
    from fsigc.control.mpc import IGCMPCController
    from fsigc.nn.controller import NNModelCorrection
    from fsigc.nn.weights import WeightsError, load_weights

    try:
        model = load_weights(weights)
    except (WeightsError, OSError) as exc:
        print(f"note: no IGC-NNMPC timing ({exc})")
        return None
    return IGCMPCController(
        model_correction=NNModelCorrection(model),
        disturbance_observer=3.0,
        disturbance_observer_model="corrected",
        **options,
    )


def _summary(x: np.ndarray) -> dict[str, float]:
    return {"median_us": float(np.median(x)), "p95_us": float(np.percentile(x, 95))}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="DAQP steps (20 s at 100 Hz)")
    parser.add_argument("--ipopt-steps", type=int, default=200, help="Ipopt steps (a prefix)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--rounds", type=int, default=2, help="interleaved passes (pooled)")
    parser.add_argument("--weights", default=None, help="NN weights (default: the trained)")
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    args = parser.parse_args(argv)
    if not 1 <= args.ipopt_steps <= args.steps:
        parser.error("need 1 <= --ipopt-steps <= --steps")

    from fsigc.control.mpc import IGCMPCController
    from fsigc.control.pid import PIDController
    from fsigc.paths import get_reference

    ref = get_reference("sinusoid")
    observations = _record(ref, args.steps, args.seed)
    daqp_ctrl = IGCMPCController()
    ipopt_ctrl = IGCMPCController(solver="ipopt")
    nn_ctrl = _nn_controller(args.weights)
    pid = PIDController(feedforward=True)
    numpy_ctrl = IGCMPCController(kernel="numpy")
    fast = [daqp_ctrl, pid, numpy_ctrl]
    if nn_ctrl is not None:
        fast += [nn_ctrl, _nn_controller(args.weights, kernel="numpy")]
    _time_interleaved(fast, ref, observations[:50], 1)  # warm-up (imports, caches)
    _time(ipopt_ctrl, ref, observations[:5])
    timed = _time_interleaved(fast, ref, observations, max(1, args.rounds))
    (d_step, d_solve, d_stats), (pid_step, _, _), (np_step, _, _) = timed[:3]
    ref_calls = []
    t_hint = None
    for obs in observations:
        t0 = time.perf_counter()
        ref.sample(obs.t)
        pr = ref.project(obs.p, t_hint=obs.t if t_hint is None else t_hint)
        ref_calls.append(time.perf_counter() - t0)
        t_hint = pr.t
    ref_calls = np.array(ref_calls) * 1e6
    prefix = observations[: args.ipopt_steps]
    i_step, i_solve, i_stats = _time(ipopt_ctrl, ref, prefix)
    dp_step, dp_solve, _ = _time(daqp_ctrl, ref, prefix)
    res = {
        "settings": {
            "horizon": daqp_ctrl.settings.horizon,
            "control_horizon": daqp_ctrl.settings.control_horizon,
            "model": daqp_ctrl.settings.model,
            "n_constraints": int(daqp_ctrl.mpc.F.shape[0] * daqp_ctrl.settings.horizon),
            "steps": args.steps,
            "ipopt_steps": args.ipopt_steps,
        },
        "daqp_step": _summary(d_step),
        "daqp_solve": _summary(d_solve),
        "daqp_step_numpy": _summary(np_step),
        "ratio_daqp_numpy_over_compiled": float(np.median(np_step) / np.median(d_step)),
        "daqp_step_prefix": _summary(dp_step),
        "ipopt_step": _summary(i_step),
        "ipopt_solve": _summary(i_solve),
        "pid_ff_step": _summary(pid_step),
        "sample_project": _summary(ref_calls),
        "ratio_step_ipopt_over_daqp": float(np.median(i_step) / np.median(dp_step)),
        "ratio_daqp_over_pid": float(np.median(d_step) / np.median(pid_step)),
        "ratio_daqp_over_sample_project": float(np.median(d_step) / np.median(ref_calls)),
        "ratio_solve_ipopt_over_daqp": float(np.median(i_solve) / np.median(dp_solve)),
        "daqp_fallbacks": int(d_stats["fallbacks"]),
        "ipopt_fallbacks": int(i_stats["fallbacks"]),
    }
    if nn_ctrl is not None:
        n_step, n_solve, n_stats = timed[3]
        nn_numpy = timed[4][0]
        res["nnmpc_step"] = _summary(n_step)
        res["nnmpc_step_numpy"] = _summary(nn_numpy)
        res["ratio_nnmpc_numpy_over_compiled"] = float(np.median(nn_numpy) / np.median(n_step))
        res["nnmpc_solve"] = _summary(n_solve)
        res["ratio_nnmpc_over_pid"] = float(np.median(n_step) / np.median(pid_step))
        res["ratio_nnmpc_over_daqp"] = float(np.median(n_step) / np.median(d_step))
        res["nnmpc_fallbacks"] = int(n_stats["fallbacks"])
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    print(
        f"IGC-MPC on the sinusoid, N_p={res['settings']['horizon']}, "
        f"N_c={res['settings']['control_horizon']}, {res['settings']['n_constraints']} "
        "force constraints"
    )
    print(f"{'':26s}{'median µs':>12s}{'p95 µs':>12s}")
    for key, label in (
        ("daqp_step", f"daqp step ({len(d_step)})"),
        ("daqp_solve", "  daqp solve alone"),
        ("daqp_step_numpy", "daqp step, numpy cost"),
        ("daqp_step_prefix", f"daqp step ({args.ipopt_steps})"),
        ("ipopt_step", f"ipopt step ({args.ipopt_steps})"),
        ("ipopt_solve", "  ipopt solve alone"),
        ("pid_ff_step", f"PID+FF step ({len(pid_step)})"),
        ("sample_project", "sample + project"),
        ("nnmpc_step", "nnmpc step"),
        ("nnmpc_solve", "  nnmpc daqp solve alone"),
        ("nnmpc_step_numpy", "nnmpc step, numpy cost"),
    ):
        if key not in res:
            continue
        print(f"{label:26s}{res[key]['median_us']:12.1f}{res[key]['p95_us']:12.1f}")
    print(f"ratio ipopt/daqp, step : {res['ratio_step_ipopt_over_daqp']:.1f}")
    print(f"ratio ipopt/daqp, solve: {res['ratio_solve_ipopt_over_daqp']:.1f}")
    print(f"ratio numpy cost / compiled, step : {res['ratio_daqp_numpy_over_compiled']:.2f}")
    print(f"ratio daqp step / PID+FF step     : {res['ratio_daqp_over_pid']:.1f}")
    print(f"ratio daqp step / sample + project: {res['ratio_daqp_over_sample_project']:.1f}")
    if "nnmpc_step" in res:
        print(f"ratio nnmpc step / PID+FF step    : {res['ratio_nnmpc_over_pid']:.1f}")
        print(f"ratio nnmpc step / daqp step      : {res['ratio_nnmpc_over_daqp']:.2f}")
        print(f"ratio numpy cost / compiled, nnmpc: {res['ratio_nnmpc_numpy_over_compiled']:.2f}")
    print(
        f"fallbacks: daqp {res['daqp_fallbacks']}, ipopt {res['ipopt_fallbacks']}"
        + (f", nnmpc {res['nnmpc_fallbacks']}" if "nnmpc_fallbacks" in res else "")
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
