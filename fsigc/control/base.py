"""The one protocol between the co-simulation master and a high-level controller.

A high-level controller (PID, PID+FS, IGC-MPC, IGC-NNMPC) turns what the vehicle knows of itself
(an :class:`Observation`, normally the state estimator's output) and the timed reference into a
desired inertial acceleration ``a_des`` [m/s², ENU, gravity excluded: the specific force asked of
the rotors is ``a_des + g e_z``]. The master delays that command (the input delay FIFO) and hands
it to the shared attitude layer, which turns it into thrust and body torques for the plant FMU.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class Observation:
    """What a controller sees at one control step.

    Attributes
    ----------
    t : float
        Simulation time [s].
    p : numpy.ndarray
        Position estimate, inertial ENU frame (z up) [m], shape (3,).
    v : numpy.ndarray
        Velocity estimate, inertial frame [m/s], shape (3,).
    pending : tuple of numpy.ndarray
        Commands already issued but not yet applied because of the input delay, oldest first
        (the master's FIFO); a controller that compensates the delay predicts over them.
        The co-simulation master hands out the FIFO's own arrays, read-only: copy before
        changing one.
    dt : float
        Control period [s].
    extra : dict
        Optional estimator outputs (e.g. an estimated disturbance acceleration ``"d"``).
    """

    t: float
    p: np.ndarray
    v: np.ndarray
    pending: tuple[np.ndarray, ...] = ()
    dt: float = 0.01
    extra: dict[str, Any] = field(default_factory=dict)


@runtime_checkable
class Controller(Protocol):
    """A high-level controller block (``setup`` once, then ``make_step`` every period)."""

    name: str

    def reset(self) -> None:
        """Forget all internal state (integrators, warm starts) before a new run."""

    def make_step(self, obs: Observation, reference: Any) -> np.ndarray:
        """Return the desired inertial acceleration ``a_des`` [m/s²], shape (3,).

        ``reference`` is the run's timed reference (``fsigc.paths.Reference``).
        """


def as_vector3(value: Sequence[float] | np.ndarray, name: str) -> np.ndarray:
    """Return ``value`` as a finite float array of shape (3,), or raise naming ``name``."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr}")
    return arr
