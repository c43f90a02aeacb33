"""Random systems with delay islands: every interval ``max_delay`` claims is truly stable.

Lightly damped oscillators (and 3-state variants with an extra stable mode) with a small
delayed feedback, drawn with a fixed seed and kept when :func:`lmi.exact.stability_intervals`
finds at least two stability intervals of constant delays. For each, the Bessel–Legendre
search's claimed intervals are compared with the exact ones (a claim must lie inside one
exact interval: no crossing delay inside it) and the claim is re-derived from its stored
certificates as ``fsigc-lmi check`` would.

    python examples/lmi/island_battery.py --systems 12 --criterion bessel-legendre-4
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from lmi import DelaySystem, exact, max_delay, verify_certificates


def island_system(rng: np.random.Generator, n: int) -> tuple[DelaySystem, list]:
    """A system whose exact constant-delay stability set has at least two intervals."""
    while True:
        w, z = rng.uniform(1.5, 3.0), rng.uniform(0.01, 0.06)
        A = np.array([[0.0, 1.0], [-w * w, -2 * z * w]])
        Ad = np.zeros((2, 2))
        Ad[1] = rng.normal(scale=0.4, size=2)
        if n == 3:
            A = np.block([[A, rng.normal(scale=0.2, size=(2, 1))],
                          [np.zeros((1, 2)), np.array([[-rng.uniform(0.5, 2.0)]])]])  # fmt: skip
            Ad = np.block([[Ad, np.zeros((2, 1))], [rng.normal(scale=0.2, size=(1, 3))]])
        truth = exact.stability_intervals(A, Ad, 12.0)
        if len(truth) >= 2 and truth[0][0] == 0.0 and truth[1][1] - truth[1][0] > 0.3:
            return DelaySystem(A=A, Ad=Ad, domain="continuous"), truth


def main() -> int:
    """Run the battery; exit 1 if any claimed interval is not inside an exact one."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--systems", type=int, default=12)
    p.add_argument("--criterion", default="bessel-legendre-4")
    p.add_argument("--tol", type=float, default=1e-3)
    p.add_argument("--seed", type=int, default=2024)
    args = p.parse_args()
    rng = np.random.default_rng(args.seed)
    bad = islands = 0
    t0 = time.perf_counter()
    for k in range(args.systems):
        sys, truth = island_system(rng, 2 if k % 2 == 0 else 3)
        res = max_delay(sys, args.criterion, tol=args.tol, scan_max=truth[1][1])
        wrong = [(lo, hi) for lo, hi in res.intervals
                 if not any(a <= lo and hi <= b for a, b in truth)]  # fmt: skip
        reports = list(verify_certificates([c.to_dict() for c in [*res.certificates,
                                                                   res.claim()]]))  # fmt: skip
        bad += len(wrong) + (res.found and not reports[-1].certified)
        islands += len(res.intervals) > 1
        fmt = ", ".join(f"[{a:.4g}, {b:.4g}]" for a, b in truth[:3])
        got = ", ".join(f"[{a:.4g}, {b:.4g}]" for a, b in res.intervals) or "none"
        print(f"{k:2d} n={sys.n} exact {fmt}; claimed {got}; {res.n_solves} solves"
              + (f"; NOT INSIDE THE EXACT INTERVALS: {wrong}" if wrong else ""))  # fmt: skip
    print(
        f"{args.systems} systems, {islands} with a certified island beyond an unstable gap, "
        f"{bad} claims outside the exact stability intervals or not re-derived; "
        f"{time.perf_counter() - t0:.0f} s"
    )
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
