"""Command line: ``fsigc-lmi certify|check|max-delay`` (also ``python -m lmi``).

Exit codes
----------
``certify``: 0 every certificate CERTIFIED, 1 some NOT CERTIFIED or INCONCLUSIVE,
2 bad input: a malformed system file (duplicate keys, numbers beyond double range, a delay,
entry or disturbance bound outside its documented range, a negative delay rate, a margin
below what ``check`` accepts), a ``--out`` that cannot be written (checked before solving),
or an SDP whose estimated memory exceeds ``--memory-limit``.
``check``: 0 every certificate re-verified as CERTIFIED, 1 well-formed but not claiming
CERTIFIED, 2 malformed (invalid JSON incl. NaN/Infinity and duplicate keys, unknown kind,
a field of the wrong type, non-finite or too large for a float, a field the checker does not
re-derive) or tampered (digest, matrices, margins, required margin, bounds, decay rate or
delay rate do not match or are out of range; a weighted sum whose stated total is below the
one recomputed from its components; a peak gain below the recomputed one).
``max-delay``: 0 a delay was certified, 1 none, 2 bad input (including ``--tol`` not finite
or outside [1e-9, 0.5], ``--max-solves`` not positive). ``check`` of a ``max-delay --out``
file re-derives each claimed interval from the stored certificates (exit 2 if they do not
cover it).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Sequence

from lmi.certificate import (
    Certificate,
    check_output_path,
    load_certificates,
    save_certificates,
)
from lmi.certify import certify
from lmi.errors import LmiInputError
from lmi.maxdelay import DEFAULT_MAX_SOLVES, max_delay
from lmi.size import DEFAULT_MEMORY_LIMIT
from lmi.system import Delay, Task, load_task
from lmi.verify import verify_certificates

__all__ = ["main"]


def _delay_text(delay: Delay) -> str:
    if delay.is_constant:
        return f"constant {delay.lower:g}"
    rate = "unknown rate" if delay.rate is None else f"rate <= {delay.rate:g}"
    return f"time-varying in [{delay.lower:g}, {delay.upper:g}], {rate}"


def _describe(cert: Certificate) -> str:
    lines = [
        f"{cert.kind} ({cert.criterion}): {cert.verdict.value}"
        + (f"  min relative margin {cert.min_margin:.2e} (required {cert.required_margin:.0e})"
           if cert.margins else ""),
        f"  solver {cert.solver.get('name')} status {cert.solver.get('status')}"
        + (f": {cert.solver['message']}" if cert.solver.get("message") else ""),
    ]  # fmt: skip
    if cert.bounds:
        b = cert.bounds
        out = ", ".join(f"|c{i + 1}'x| <= {v:.6g}" for i, v in enumerate(b.get("outputs", [])))
        lines.append(
            f"  ultimate bound ||x|| <= {b['state']:.6g}" + (f", {out}" if out else "")
            + f"; ISS gain {b['iss_gain']:.6g}; V decay {b['decay']:.6g}"
        )  # fmt: skip
    t = cert.timings
    lines.append(f"  time: solver {1e3 * t.get('solve', math.nan):.1f} ms, "
                 f"wall {1e3 * t.get('wall', math.nan):.1f} ms (compilation included)")  # fmt: skip
    return "\n".join(lines)


def _task(args: argparse.Namespace) -> Task:
    task = load_task(args.system)
    if getattr(args, "criterion", None):
        task = Task(task.system, task.delay, args.criterion, task.disturbance_bound,
                    task.solver, task.margin, task.options)  # fmt: skip
    if getattr(args, "solver", None):
        task = Task(task.system, task.delay, task.criterion, task.disturbance_bound,
                    args.solver, task.margin, task.options)  # fmt: skip
    return task


def _memory_limit(args: argparse.Namespace) -> float | None:
    gib = args.memory_limit
    if gib is None:
        return DEFAULT_MEMORY_LIMIT
    if gib == 0:
        return None
    if not (math.isfinite(gib) and gib > 0):
        raise LmiInputError("--memory-limit", f"must be a positive number of GiB or 0, got {gib}")
    return gib * 2**30


def _cmd_certify(args: argparse.Namespace) -> int:
    if args.out is not None:
        check_output_path(args.out)  # before any solve: a bad --out costs nothing
    limit = _memory_limit(args)
    task = _task(args)
    delay = task.delay or Delay.constant(0)
    sys_ = task.system
    print(
        f"system {sys_.name or args.system}: {sys_.domain}, n = {sys_.n}; "
        f"delay {_delay_text(delay)}"
    )
    certs = [certify(sys_, task.criterion, delay, margin=task.margin, solver=task.solver,
                     memory_limit=limit)]  # fmt: skip
    if task.disturbance_bound is not None:
        from lmi.ellipsoid import ultimate_bound  # scipy.optimize: only when a bound is asked

        crit = task.options.get("ellipsoid_criterion", "jensen")
        certs.append(ultimate_bound(sys_, task.disturbance_bound, delay, crit,
                                    margin=task.margin, solver=task.solver,
                                    memory_limit=limit))  # fmt: skip
    for c in certs:
        print(_describe(c))
    if args.out:
        save_certificates(args.out, certs)
        print(f"certificate written to {args.out}")
    return 0 if all(c.certified for c in certs) else 1


def _cmd_check(args: argparse.Namespace) -> int:
    code = 0
    for i, report in enumerate(verify_certificates(load_certificates(args.certificate))):
        print(f"[{i}] {report.summary}")
        if not report.certified:
            code = 1
    return code


def _cmd_max_delay(args: argparse.Namespace) -> int:
    if args.out is not None:
        check_output_path(args.out)  # before the search: a bad --out costs nothing
    task = _task(args)
    d = task.delay
    varying = d is not None and d.varying
    lower = 0.0 if d is None or d.is_constant else d.lower
    rate = d.rate if varying else None
    res = max_delay(task.system, task.criterion, lower=lower, varying=varying, rate=rate,
                    tol=args.tol, margin=task.margin, solver=task.solver,
                    max_solves=args.max_solves, scan_max=args.scan_max)  # fmt: skip
    print(res.describe())
    if args.out:
        save_certificates(args.out, [*res.certificates, res.claim()])
        print(f"certificates and the claim written to {args.out} (re-check: fsigc-lmi check)")
    return 0 if res.found else 1


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="fsigc-lmi", description="Lyapunov-Krasovskii LMI certificates"
    )
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser("certify", help="certify stability (and an ultimate bound) of SYSTEM.json")
    c.add_argument("system")
    c.add_argument("--out", help="write the certificate JSON here")
    c.add_argument("--criterion", help="override the file's criterion")
    c.add_argument("--solver", help="override the file's solver")
    c.add_argument(
        "--memory-limit", type=float, metavar="GIB",
        help=f"refuse an SDP whose estimated memory exceeds this many GiB "
        f"(default {DEFAULT_MEMORY_LIMIT / 2**30:g}; 0: no limit)",
    )  # fmt: skip
    k = sub.add_parser("check", help="re-verify CERT.json without solving")
    k.add_argument("certificate")
    m = sub.add_parser("max-delay", help="largest delay the criterion certifies")
    m.add_argument("system")
    m.add_argument("--criterion", help="override the file's criterion")
    m.add_argument("--solver", help="override the file's solver")
    m.add_argument(
        "--tol",
        type=float,
        default=1e-4,
        help="relative resolution of the interval ends (1e-9 to 0.5)",
    )
    m.add_argument(
        "--max-solves",
        type=int,
        default=DEFAULT_MAX_SOLVES,
        help=f"cap on the number of LMI solves (default {DEFAULT_MAX_SOLVES})",
    )
    m.add_argument(
        "--scan-max",
        type=float,
        default=None,
        help="look for further stability intervals up to this delay",
    )
    m.add_argument("--out", help="write the certificates and the claim (delay-cover) here")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (see the module docstring)."""
    args = _parser().parse_args(argv)
    try:
        code = {"certify": _cmd_certify, "check": _cmd_check, "max-delay": _cmd_max_delay}[
            args.command
        ](args)
        sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's exit
        return code
    except LmiInputError as exc:
        print(f"error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # the reader went away (``| head``): stop quietly, and keep Python's exit-time flush
        # of stdout from raising again
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
