"""Benchmark of the lmi package: time per LMI solve and of a full maximum-delay search.

Run: ``.venv/bin/python benchmarks/bench_lmi.py [--repeat N]``

For each criterion the script measures, as medians over ``--repeat`` runs,

* the solver-reported time (Clarabel) and the total wall time of one ``lmi.certify`` call
  when the cvxpy problem is compiled afresh (``reuse=False``) and when a cached compiled
  problem is reused with new Parameter values (``reuse=True``);
* the wall time of a complete ``lmi.max_delay`` search with and without reuse.

Speeds are reported as ratios against the baseline measured in the same process
(no-reuse / reuse), since absolute times depend on the (shared) machine.

``--ellipsoid N [N ...]`` times ``lmi.ultimate_bound`` on random stable discrete systems of
those sizes (3-column E, 3 output rows; ``--ellipsoid-delays`` adds the delayed Jensen
case) with the default path (``method="auto"``: a Lyapunov equation per multiplier for a
zero delay) against the SDP multiplier search of the previous version
(``method="lmi", reuse=False``), both in this process; the bounds of both are printed.
``--profile N [N ...]`` times one SDP of that search (compilation vs solver).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from lmi import Delay, DelaySystem, certify, max_delay, ultimate_bound
from lmi.solve import clear_cache

SG = DelaySystem(A=[[-2.0, 0.0], [0.0, -0.9]], Ad=[[-1.0, 0.0], [-1.0, -1.0]], domain="continuous")
LOOP = DelaySystem(
    A=[[1.0, 0.1], [0.0, 1.0]], Ad=[[-0.005, -0.0075], [-0.1, -0.15]], domain="discrete"
)

CASES = [
    ("continuous", "delay-independent", SG, Delay.constant(1.0), Delay.constant(1.1)),
    ("continuous", "jensen", SG, Delay.constant(3.0), Delay.constant(3.1)),
    ("continuous", "wirtinger", SG, Delay.constant(5.0), Delay.constant(5.1)),
    ("continuous", "bessel-legendre-3", SG, Delay.constant(6.0), Delay.constant(6.1)),
    ("continuous", "jensen", SG, Delay.interval(0.0, 1.5), Delay.interval(0.0, 1.6)),
    ("continuous", "wirtinger", SG, Delay.interval(0.0, 1.5), Delay.interval(0.0, 1.6)),
    ("discrete", "delay-independent", LOOP, Delay.constant(3), Delay.constant(4)),
    ("discrete", "jensen", LOOP, Delay.constant(3), Delay.constant(4)),
    ("discrete", "wirtinger", LOOP, Delay.constant(3), Delay.constant(4)),
    ("discrete", "jensen", LOOP, Delay.interval(1, 4), Delay.interval(1, 5)),
    ("discrete", "wirtinger", LOOP, Delay.interval(1, 4), Delay.interval(1, 5)),
]


def _delay_text(d: Delay) -> str:
    return f"h={d.lower:g}" if d.is_constant else f"[{d.lower:g},{d.upper:g}]"


def per_solve(repeat: int) -> None:
    print(f"one LMI solve (median of {repeat}; ms)")
    header = f"{'domain':<10} {'criterion':<17} {'delay':<9} {'solver':>7} {'fresh wall':>10} "
    print(header + f"{'reuse wall':>10} {'fresh/reuse':>11}  verdict")
    for domain, crit, sys, d0, d1 in CASES:
        fresh_wall, fresh_solve, reuse_wall = [], [], []
        verdict = ""
        for _ in range(repeat):
            clear_cache()
            t = time.perf_counter()
            c = certify(sys, crit, d0, reuse=False)
            fresh_wall.append(time.perf_counter() - t)
            fresh_solve.append(c.timings["solve"])
            certify(sys, crit, d0, reuse=True)  # compile into the cache
            t = time.perf_counter()
            c = certify(sys, crit, d1, reuse=True)  # new delay, same structure
            reuse_wall.append(time.perf_counter() - t)
            verdict = c.verdict.value
        fw, rw = statistics.median(fresh_wall), statistics.median(reuse_wall)
        solve_ms = 1e3 * statistics.median(fresh_solve)
        print(
            f"{domain:<10} {crit:<17} {_delay_text(d0):<9} {solve_ms:7.2f}"
            f" {1e3 * fw:10.1f} {1e3 * rw:10.1f} {fw / rw:11.1f}  {verdict}"
        )


def searches(repeat: int) -> None:
    print(f"\nfull maximum-delay search (median of {repeat})")
    print(f"{'system':<32} {'criterion':<17} {'max delay':>10} {'solves':>6} "
          f"{'no reuse s':>10} {'reuse s':>8} {'ratio':>6}")  # fmt: skip
    runs = [
        ("SG13 ex.1 constant", SG, "jensen", {}),
        ("SG13 ex.1 constant", SG, "wirtinger", {}),
        ("SG13 ex.1 constant", SG, "bessel-legendre-3", {}),
        ("SG13 ex.1 varying, no rate", SG, "wirtinger", {"varying": True}),
        ("sampled loop constant", LOOP, "wirtinger", {}),
        ("sampled loop varying [1,d]", LOOP, "wirtinger", {"varying": True, "lower": 1}),
    ]
    for name, sys, crit, kw in runs:
        times = {True: [], False: []}
        res = None
        for _ in range(repeat):
            for reuse in (False, True):
                clear_cache()
                t = time.perf_counter()
                res = max_delay(sys, crit, reuse=reuse, **kw)
                times[reuse].append(time.perf_counter() - t)
        no, yes = statistics.median(times[False]), statistics.median(times[True])
        print(f"{name:<32} {crit:<17} {res.upper:10.5g} {res.n_solves:6d} {no:10.3f} "
              f"{yes:8.3f} {no / yes:6.1f}")  # fmt: skip


def scaling(sizes: list[int]) -> None:
    """Solver time against the state dimension (one fresh solve each, seconds)."""
    print("\nscaling with the state dimension n (discrete, one solve, seconds of solver time)")
    crits = [
        ("delay-independent", Delay.constant(3)),
        ("jensen", Delay.constant(3)),
        ("wirtinger", Delay.constant(3)),
        ("jensen", Delay.interval(1, 4)),
        ("wirtinger", Delay.interval(1, 4)),
    ]
    print(f"{'n':>3} " + " ".join(f"{c + ' ' + _delay_text(d):>24}" for c, d in crits))
    rng = np.random.default_rng(0)
    for n in sizes:
        A = np.eye(n) + 0.01 * rng.normal(size=(n, n)) - 0.05 * np.eye(n)
        Ad = 0.01 * rng.normal(size=(n, n))
        sys = DelaySystem(A=A, Ad=Ad, domain="discrete")
        cells = []
        for crit, d in crits:
            c = certify(sys, crit, d, reuse=False)
            cells.append(f"{c.timings['solve']:.3f} {c.verdict.value[:4]}")
        print(f"{n:>3} " + " ".join(f"{cell:>24}" for cell in cells))


def random_loop(n: int, seed: int = 0) -> DelaySystem:
    """Random stable discrete system like a lifted loop: 3-column E, 3 output rows."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    A *= 0.95 / np.max(np.abs(np.linalg.eigvals(A)))
    Ad = 0.02 * rng.normal(size=(n, n))
    f = 0.95 / np.max(np.abs(np.linalg.eigvals(A + Ad)))  # delay-free spectral radius 0.95
    A, Ad = f * A, f * Ad
    E, C = rng.normal(size=(n, 3)), rng.normal(size=(3, n))
    return DelaySystem(A=A, Ad=Ad, E=E, C=C, domain="discrete", name=f"random n={n}")


def _timed(fn, *args, **kwargs):
    t = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - t


def _bound_text(cert, key: str) -> str:
    value = cert.bounds.get(key)
    if value is None:
        return cert.verdict.value
    return " ".join(f"{v:.6g}" for v in np.atleast_1d(value))


def ellipsoid(sizes: list[int], delays: bool, criteria: list[str], objectives: list[str]) -> None:
    """ultimate_bound: default path against the previous SDP search, same process."""
    print("\nultimate_bound (seconds; baseline = method='lmi', reuse=False, same process)")
    print(f"{'n':>3} {'criterion':<17} {'delay':<7} {'objective':<8} {'new s':>8} "
          f"{'base s':>8} {'ratio':>7} {'solves new/base':>15}  bound new / base")  # fmt: skip
    cases = [(c, Delay.constant(0)) for c in criteria]
    if delays:
        cases.append(("jensen", Delay.interval(5, 10)))
    for n in sizes:
        sys = random_loop(n)
        for crit, d in cases:
            for objective in objectives:
                clear_cache()
                new, t_new = _timed(ultimate_bound, sys, 1.0, d, crit, objective=objective)
                clear_cache()
                base, t_base = _timed(ultimate_bound, sys, 1.0, d, crit, objective=objective,
                                      method="lmi", reuse=False)  # fmt: skip
                key = "state" if objective == "state" else "outputs"
                print(f"{n:>3} {crit:<17} {_delay_text(d):<7} {objective:<8} {t_new:8.3f} "
                      f"{t_base:8.2f} {t_base / t_new:7.0f} "
                      f"{new.solver['n_solves']:>7}/{base.solver['n_solves']:<7}  "
                      f"{_bound_text(new, key)} / {_bound_text(base, key)}")  # fmt: skip


def profile(sizes: list[int], delays: bool) -> None:
    """One SDP of the ellipsoid search: cvxpy compilation against solver time."""
    from lmi.reachable import build_reachable
    from lmi.solve import solve_program

    print("\none ellipsoid SDP (objective mode, lam = 0.05, compiled afresh; seconds)")
    head = f"{'n':>3} {'criterion':<17} {'delay':<7} {'wall':>8} {'solver':>8}"
    print(head + f" {'compile+':>9}  status")
    cases = [("delay-independent", Delay.constant(0))]
    if delays:
        cases.append(("jensen", Delay.interval(5, 10)))
    for n in sizes:
        sys = random_loop(n)
        for crit, d in cases:
            clear_cache()
            prog = build_reachable(sys, crit, d, 1.0, 0.05, "state")
            out = solve_program(prog, mode="objective", reuse=False)
            rest = out.wall_time - out.solve_time
            print(f"{n:>3} {crit:<17} {_delay_text(d):<7} {out.wall_time:8.2f} "
                  f"{out.solve_time:8.2f} {rest:9.2f}  {out.status}")  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument(
        "--sizes", type=int, nargs="*", default=[2, 4, 6], help="state dimensions to scale"
    )
    p.add_argument(
        "--ellipsoid", type=int, nargs="*", default=[], help="sizes for ultimate_bound only"
    )
    p.add_argument(
        "--ellipsoid-delays", action="store_true", help="add jensen, delay (5, 10) (slow)"
    )
    p.add_argument("--profile", type=int, nargs="*", default=[], help="sizes: one SDP each")
    p.add_argument("--ellipsoid-criteria", nargs="*", default=["delay-independent", "jensen"])
    p.add_argument("--ellipsoid-objectives", nargs="*", default=["state", "outputs"])
    args = p.parse_args()
    np.set_printoptions(precision=4)
    if args.profile:
        profile(args.profile, args.ellipsoid_delays)
    if args.ellipsoid:
        ellipsoid(args.ellipsoid, args.ellipsoid_delays, args.ellipsoid_criteria,
                  args.ellipsoid_objectives)  # fmt: skip
    if args.profile or args.ellipsoid:
        return
    per_solve(args.repeat)
    searches(max(1, args.repeat // 2))
    if args.sizes:
        scaling(args.sizes)


if __name__ == "__main__":
    main()
