"""Checks the commands share: the output directory, the flight duration, the metrics skip."""

from __future__ import annotations

import math
import os
from pathlib import Path

__all__ = ["OutputDirError", "check_duration", "check_out_dir", "check_skip", "make_out_dir"]


class OutputDirError(ValueError):
    """An output directory that cannot be used (an existing file, or under one)."""


def check_out_dir(path: str | os.PathLike[str], option: str = "--out") -> Path:
    """``path`` as a directory that can be created or written into, without creating it.

    Raises
    ------
    OutputDirError
        If ``path`` or one of its parents exists and is not a directory, or ``path`` is an
        existing directory that cannot be written.
    """
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise OutputDirError(f"{option} {out} is an existing file, not a directory")
    for parent in out.parents:
        if parent.exists():
            if not parent.is_dir():
                raise OutputDirError(f"{option} {out}: {parent} is a file, not a directory")
            break
    if out.is_dir() and not os.access(out, os.W_OK | os.X_OK):
        raise OutputDirError(f"{option} {out} is a directory that cannot be written")
    return out


def make_out_dir(path: str | os.PathLike[str], option: str = "--out") -> Path:
    """Create the output directory and its parents (an OS refusal: :class:`OutputDirError`)."""
    out = check_out_dir(path, option)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputDirError(f"{option} {out}: cannot create it: {exc.strerror or exc}") from None
    return out


def check_duration(duration: float, dt: float, option: str = "--duration") -> int:
    """The number of control periods of a flight of ``duration`` s, checked.

    Raises
    ------
    ValueError
        If ``duration`` is not finite and positive, shorter than ``dt`` or longer than
        :data:`fsigc.simulation.master.MAX_STEPS` periods.
    """
    from fsigc.simulation.master import MAX_STEPS

    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"{option} must be a positive number of seconds, got {duration}")
    n = math.floor(duration / dt + 1e-9)
    if n < 1:
        raise ValueError(f"{option}={duration} s is shorter than one control period ({dt} s)")
    if n > MAX_STEPS:
        raise ValueError(
            f"{option}={duration} s is more than {MAX_STEPS} control periods of {dt} s "
            f"(at most {MAX_STEPS * dt:g} s)"
        )
    return n


def check_skip(skip: float, n_steps: int, dt: float, option: str = "--skip") -> None:
    """Check that skipping ``skip`` s still leaves logged steps (at ``t = 0, dt, ...``).

    Raises
    ------
    ValueError
        If ``skip`` is negative or not finite, or not below the time of the last logged step.
    """
    last = (n_steps - 1) * dt
    if not (math.isfinite(skip) and 0 <= skip <= last + 1e-12):
        raise ValueError(
            f"{option} must be in [0, {last:g}] s (the last logged step of the run), got {skip}"
        )
