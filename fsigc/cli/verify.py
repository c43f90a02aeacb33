"""``fsigc verify DIR``: re-verify a certification directory, summary and loop included.

``fsigc-lmi check DIR/certificate.json`` re-verifies the certificates without fsigc; this
command does that too, checks that ``DIR/summary.json`` copies them faithfully (the rules are
in :mod:`verification.summary_check`: verdict, inputs and assumptions, each bound against the
``sum`` certificate written for it), and then that they certify the loop the summary names
(:mod:`verification.loop_check`): the loop is re-derived from the controller and scenario, and
the recorded models, the stability LMIs and every bound sum's input channels must be its own;
the linearity counts are cross-checked. ``--rerun`` also re-runs the data co-simulations and
re-derives the data-based bounds and counts (as long as the certify's data phase).

Exit codes as ``fsigc-lmi check``: 0 every copy checked and every certificate CERTIFIED, 1
well-formed but some copies name no certificate or some certificates are not CERTIFIED (e.g. a
loop not certified stable), 2 a copy that disagrees, a loop that is not the re-derived one, or
a file that fails (named).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["register", "run"]


def run(args: argparse.Namespace) -> int:
    """Run ``fsigc verify``; returns the exit code."""
    from lmi import CertificateError
    from verification.summary_check import SummaryMismatchError, check_summary_files

    d = Path(args.directory)
    try:
        result = check_summary_files(d)
        rerun = []
        if args.rerun:
            import json

            from verification.loop_check import check_data

            say = (lambda line: print(line, file=sys.stderr)) if args.verbose else None
            summary = json.loads((d / "summary.json").read_text(encoding="utf-8"))
            rerun = check_data(summary, say)
    except (SummaryMismatchError, CertificateError) as exc:
        print(f"fsigc verify: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    reports = result.reports
    failed = [i for i, r in enumerate(reports) if not r.certified]
    if args.verbose:
        for i, r in enumerate(reports):
            print(f"[{i}] {r.summary}")
    state = "all CERTIFIED" if not failed else f"not CERTIFIED: {failed}"
    print(f"{d / 'certificate.json'}: {len(reports)} certificates re-verified, {state}")
    print(f"{d / 'summary.json'}: {len(result.checked)} checks against the certificates "
          "and the re-derived loop")  # fmt: skip
    for line in result.checked:
        print(f"  {line}")
    for line in result.unchecked:
        print(f"  NOT CHECKED: {line}")
    for line in rerun:
        print(f"  {line}")
    return 0 if result.complete and not failed else 1


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``fsigc verify``."""
    p = sub.add_parser(
        "verify",
        help="re-verify a certify directory: certificate.json, the copies in summary.json and "
        "the loop they certify",
        description=__doc__.splitlines()[0],
    )
    p.add_argument("directory", help="the --out directory of fsigc certify")
    p.add_argument(
        "--rerun", action="store_true",
        help="also re-run the data co-simulations and re-derive the data-based bounds",
    )  # fmt: skip
    p.add_argument("-v", "--verbose", action="store_true", help="one line per certificate")
    p.set_defaults(func=run)
