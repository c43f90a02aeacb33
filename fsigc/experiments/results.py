"""Per-run results of a Monte Carlo campaign on disk (JSON lines), their summary, and bounds.

:class:`ResultStore` keeps one JSON object per line in ``runs.jsonl``, appended as each run
finishes: one ``write`` of a whole line on a file opened with ``O_APPEND``. Once ``write``
returns, the line belongs to the kernel and outlives the process (Ctrl-C, a kill); it is also
``fsync``'d to the disk at most a second later and on close, so an operating-system crash loses
at most the last second of rows. A line cut short (a write interrupted mid-way) is an
unterminated tail, which :meth:`ResultStore.read` drops and :meth:`ResultStore.open` cuts off
before the next append. A row is keyed by ``(draw, controller)``; the first row of a key wins.

:func:`summarize` gives the per-controller table (mean, p50, p95 of the runs' mean error,
the worst run's maximum error, failures); :func:`clopper_pearson` the exact binomial interval
for the fraction of steps inside a certified bound.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "ResultStore",
    "bound_fraction",
    "clopper_pearson",
    "format_summary",
    "latest_rows",
    "summarize",
]


class ResultStore:
    """The campaign's ``runs.jsonl``: rows appended whole, read back without a torn tail.

    Parameters
    ----------
    path : path-like
        The JSON-lines file (created on the first append).
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self._fd: int | None = None
        self._synced = 0.0

    def read(self) -> list[dict[str, Any]]:
        """Every complete row, in file order (an unterminated last line is left out).

        Raises
        ------
        ValueError
            A complete line that is not a JSON object (the file was edited or corrupted).
        """
        if not self.path.is_file():
            return []
        data = self.path.read_bytes()
        end = data.rfind(b"\n") + 1
        rows = []
        for number, line in enumerate(data[:end].splitlines(), start=1):
            if not line.strip():
                continue
            try:
                row = json.loads(line)
            except json.JSONDecodeError as exc:
                raise ValueError(f"{self.path}: line {number} is not JSON: {exc.msg}") from None
            if not isinstance(row, dict):
                raise ValueError(f"{self.path}: line {number} is not a JSON object")
            rows.append(row)
        return rows

    def open(self) -> None:
        """Open for appending; an unterminated last line (a torn write) is cut off first."""
        if self._fd is not None:
            return
        if self.path.is_file():
            data = self.path.read_bytes()
            end = data.rfind(b"\n") + 1
            if end != len(data):
                os.truncate(self.path, end)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)

    def append(self, row: Mapping[str, Any]) -> None:
        """Write ``row`` as one line (``fsync``'d at most a second later)."""
        if self._fd is None:
            self.open()
        line = (json.dumps(row, allow_nan=True, default=_json_default) + "\n").encode()
        view = memoryview(line)
        while view:  # a regular file takes it whole; the loop only guards a short write
            written = os.write(self._fd, view)  # type: ignore[arg-type]
            view = view[written:]
        now = time.monotonic()
        if now - self._synced > 1.0:  # an fsync per run would cost more than a short flight
            os.fsync(self._fd)  # type: ignore[arg-type]
            self._synced = now

    def close(self) -> None:
        """Flush to disk and close the file."""
        if self._fd is not None:
            os.fsync(self._fd)
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> ResultStore:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return str(obj)


def latest_rows(rows: Iterable[Mapping[str, Any]]) -> dict[tuple[int, str], dict[str, Any]]:
    """``(draw, controller)`` → row, the first row of each key."""
    out: dict[tuple[int, str], dict[str, Any]] = {}
    for row in rows:
        key = (int(row["draw"]), str(row["controller"]))
        out.setdefault(key, dict(row))
    return out


def _pct(x: np.ndarray, q: float) -> float:
    return float(np.percentile(x, q)) if x.size else float("nan")


def summarize(
    rows: Iterable[Mapping[str, Any]], controllers: Sequence[str]
) -> list[dict[str, Any]]:
    """Per-controller summary of the finished runs.

    For each controller: ``runs`` (finished), ``failed``, the mean, median (p50) and 95th
    percentile (p95) over its successful runs of each run's mean tracking error ``‖e‖``, the
    p95 of each run's maximum error, and the worst run (largest maximum error, with its draw).

    Parameters
    ----------
    rows : iterable of mapping
        Rows of :class:`ResultStore` (``status`` ``"ok"`` or ``"failed"``; ``metrics`` with
        ``mean`` and ``max`` of ``‖e‖``).
    controllers : sequence of str
        The controllers, in table order.
    """
    by: dict[str, list[Mapping[str, Any]]] = {c: [] for c in controllers}
    for row in rows:
        if row["controller"] in by:
            by[row["controller"]].append(row)
    out = []
    for name in controllers:
        ok = [r for r in by[name] if r["status"] == "ok"]
        means = np.array([r["metrics"]["mean"] for r in ok], dtype=float)
        maxes = np.array([r["metrics"]["max"] for r in ok], dtype=float)
        worst = ok[int(np.argmax(maxes))] if ok else None
        out.append(
            {
                "controller": name,
                "runs": len(by[name]),
                "failed": len(by[name]) - len(ok),
                "mean": float(np.mean(means)) if means.size else float("nan"),
                "p50": _pct(means, 50),
                "p95": _pct(means, 95),
                "max_p95": _pct(maxes, 95),
                "worst": float(maxes.max()) if maxes.size else float("nan"),
                "worst_draw": None if worst is None else int(worst["draw"]),
            }
        )
    return out


def format_summary(summary: Sequence[Mapping[str, Any]]) -> str:
    """The summary as an aligned text table (errors in metres)."""
    from fsigc.experiments.table import DISPLAY_NAMES

    head = ("Controller", "runs", "failed", "mean (m)", "p50 (m)", "p95 (m)", "max p95 (m)",
            "worst (m)", "worst draw")  # fmt: skip
    lines = [head]
    for s in summary:
        lines.append(
            (
                DISPLAY_NAMES.get(s["controller"], s["controller"]),
                str(s["runs"]),
                str(s["failed"]),
                *(f"{s[k]:.4f}" for k in ("mean", "p50", "p95", "max_p95", "worst")),
                "-" if s["worst_draw"] is None else str(s["worst_draw"]),
            )
        )
    widths = [max(len(line[i]) for line in lines) for i in range(len(head))]
    return "\n".join(
        "  ".join(
            c.ljust(w) if i == 0 else c.rjust(w)
            for i, (c, w) in enumerate(zip(line, widths, strict=True))
        )
        for line in lines
    )


def clopper_pearson(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Exact (Clopper–Pearson) two-sided interval of a binomial proportion ``k / n``.

    Raises
    ------
    ValueError
        ``n`` < 1, ``k`` outside ``[0, n]`` or ``confidence`` outside (0, 1).
    """
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    if isinstance(k, bool) or int(k) != k or not 0 <= k <= n:
        raise ValueError(f"k must be an integer in [0, n={n}], got {k!r}")
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    from scipy.stats import beta

    alpha = 1.0 - confidence
    lo = 0.0 if k == 0 else float(beta.ppf(alpha / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1 - alpha / 2, k + 1, n - k))
    return lo, hi


def bound_fraction(
    rows: Iterable[Mapping[str, Any]], controller: str, confidence: float = 0.95
) -> dict[str, Any] | None:
    """Steps inside the certified bound over every successful run of ``controller``.

    Returns ``{"steps", "inside", "fraction", "interval": (lo, hi), "confidence"}``, or None
    when no run counted steps against a bound. The interval treats the steps as independent
    trials; consecutive steps of one flight are correlated, so it is narrower than the
    uncertainty of the per-step probability across flights.
    """
    k = n = 0
    for row in rows:
        if row["controller"] == controller and row["status"] == "ok" and "steps_inside" in row:
            k += int(row["steps_inside"])
            n += int(row["steps"])
    if n == 0:
        return None
    lo, hi = clopper_pearson(k, n, confidence)
    return {"steps": n, "inside": k, "fraction": k / n, "interval": [lo, hi],
            "confidence": confidence}  # fmt: skip
