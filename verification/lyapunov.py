"""Lyapunov traces along simulated runs (paper eq. 8-9, Fig. 3) with the certified matrices.

The lifted state :math:`z_k` of :mod:`verification.linear` is rebuilt from a co-simulation log:
the FS error of the true state against the timed reference, the issued commands' corrections
``a_des_j - a_ff(t_{j+n})`` in the frame at ``k``, and (with the MPC's observer) the observer
state replayed from the logged estimate and applied command. Then
:math:`V_k = z_k^\\top P z_k` and :math:`\\Delta V_k = V_{k+1} - V_k`. The delay window of the
paper's :math:`\\sum_{j=k-\\tau}^{k-1} e_j^\\top Q e_j` lives here in the lifted state (the pending
commands), so for the delay-free lifted loop the functional has no separate sum; with ``P``
from the ellipsoid certificate the ultimate-bound set is ``{V ≤ 1}``, outside which the
certificate guarantees ``ΔV < 0`` whenever ``‖w‖ ≤ w̄``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from verification.linear import LiftedLoop, LoopModel, PIDLoopModel

__all__ = ["lifted_states", "lyapunov_trace", "offset_run", "pid_lifted_states", "plot_traces"]


def lifted_states(
    log: Any,
    reference: Any,
    model: LoopModel,
    lifted: LiftedLoop,
    lead: float = 0.0,
    corrections: Sequence[Any] | None = None,
) -> np.ndarray:
    """Lifted states ``z_k`` of a run (rows), NaN where the history is not yet available.

    Parameters
    ----------
    log : SimLog or mapping
        Columns ``t, p, v, v_hat, a_des, a_applied``.
    reference : Reference
        The run's reference.
    model : LoopModel
        The loop (``assumed`` commands, ``alpha``).
    lifted : LiftedLoop
        Its lifted form (layout).
    lead : float
        The MPC's ``feedforward_lead`` [s].
    corrections : sequence, optional
        Per step, the ``(dA, dB, d)`` the MPC's correction returned (or None), as recorded by
        :class:`~verification.monitor.CorrectionRecorder`; needed for the observer against
        the corrected model, whose measurement also subtracts the correction's acceleration
        ``r_{k-1}`` (rebuilt here as the MPC forms it: first stage, estimated state, applied
        command, over the period in the next stage's frame).

    Returns
    -------
    numpy.ndarray
        Shape (n_steps, nz).
    """
    if isinstance(model, PIDLoopModel):
        return pid_lifted_states(log, reference, model, lifted)
    corrected = model.observer and model.observer_corrected
    if corrected and corrections is None:
        from verification.errors import NoLinearFormError

        raise NoLinearFormError(
            "corrections",
            "rebuilding the observer state against the NN-corrected model needs the network's "
            "corrections of every step (verification.monitor.CorrectionRecorder)",
        )
    t = np.asarray(log["t"], dtype=float)
    dt, n, M = model.dt, model.assumed, lifted.memory
    ts = np.concatenate((t, t[-1] + dt * np.arange(1, n + 2)))
    smp = reference.sample_many(ts)
    R = np.asarray(smp["R"], dtype=float)
    aff = np.asarray(smp["a"]) + (0.5 * dt + lead) * np.asarray(smp["j"])
    p, v = np.asarray(log["p"], float), np.asarray(log["v"], float)
    a_des = np.asarray(log["a_des"], float)
    K = t.size
    # command corrections, inertial: a_j - a_ff(t_{j+n})
    da = a_des - aff[n : n + K]
    z = np.full((K, lifted.n), np.nan)
    Rt = R[:K].transpose(0, 2, 1)
    z[:, 0:3] = np.einsum("kij,kj->ki", Rt, p - smp["p"][:K])
    z[:, 3:6] = np.einsum("kij,kj->ki", Rt, v - smp["v"][:K])
    for j in range(1, M + 1):
        idx = np.arange(K) - j
        ok = idx >= 0
        z[ok, 6 + 3 * (j - 1) : 9 + 3 * (j - 1)] = np.einsum("kij,kj->ki", Rt[ok], da[idx[ok]])
    if model.observer:
        vh = np.asarray(log["v_hat"], float)
        app = np.asarray(log["a_applied"], float)
        dhat = np.zeros((K, 3))  # value after the update at step k
        r = np.zeros((K, 3))  # the correction's acceleration over [t_k, t_k+1], inertial
        ph = np.asarray(log["p_hat"], float) if corrected else None
        for k in range(K):
            if k > 0:
                meas = (vh[k] - vh[k - 1]) / dt - app[k - 1] - r[k - 1]
                dhat[k] = dhat[k - 1] + model.alpha * (meas - dhat[k - 1])
            if corrected and corrections[k] is not None:
                r[k] = _correction_acceleration(
                    corrections[k], ph[k], vh[k], app[k], smp, R, aff[k + n] - dhat[k], k + n, dt
                )
        sl_d, sl_v = lifted.slices["dhat"], lifted.slices["vprev"]
        z[0, sl_d] = 0.0
        z[1:, sl_d] = np.einsum("kij,kj->ki", Rt[1:], dhat[:-1])
        z[1:, sl_v] = np.einsum("kij,kj->ki", Rt[1:], vh[:-1] - smp["v"][: K - 1])
        if corrected:
            sl_r = lifted.slices["rprev"]
            z[0, sl_r] = 0.0
            z[1:, sl_r] = np.einsum("kij,kj->ki", Rt[1:], r[:-1])
    return z


def _correction_acceleration(
    corr: Any, p: np.ndarray, v: np.ndarray, applied: np.ndarray, smp: Any, R: np.ndarray,
    aff0: np.ndarray, i: int, dt: float,
) -> np.ndarray:  # fmt: skip
    """``R_{i+1} Δv / dt`` of the first stage's ``(dA, dB, d)`` at the estimated state."""
    dA, dB, d = corr
    R0 = R[i]
    dv = np.zeros(3)
    if dA is not None:
        dA = np.asarray(dA, dtype=float)
        dA0 = dA[0] if dA.ndim == 3 else dA
        e = np.concatenate(((p - smp["p"][i]) @ R0, (v - smp["v"][i]) @ R0))
        dv = dv + dA0[3:] @ e
    if dB is not None:
        dB = np.asarray(dB, dtype=float)
        dB0 = dB[0] if dB.ndim == 3 else dB
        dv = dv + dB0[3:] @ ((applied - aff0) @ R0)
    if d is not None:
        d = np.asarray(d, dtype=float)
        dv = dv + (d[0] if d.ndim == 2 else d)[3:]
    return R[i + 1] @ dv / dt


def lyapunov_trace(z: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``V_k = z_k' P z_k`` and ``ΔV_k = V_{k+1} - V_k`` (length one less)."""
    V = np.einsum("ki,ij,kj->k", z, P, z)
    return V, np.diff(V)


def plot_traces(t: np.ndarray, V: np.ndarray, dV: np.ndarray, path: str, title: str) -> None:
    """Write the V / ΔV figure (paper Fig. 3) to ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    a1.plot(t, V, lw=0.8)
    a1.axhline(1.0, color="r", ls="--", lw=0.8, label="ultimate-bound set V = 1")
    a1.set_ylabel("V_k")
    a1.set_yscale("log")
    a1.legend(loc="upper right")
    a1.set_title(title)
    a2.plot(t[:-1], dV, lw=0.6)
    a2.axhline(0.0, color="k", lw=0.6)
    a2.set_ylabel("ΔV_k")
    a2.set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def offset_run(
    reference: Any, controller: Any, duration: float, config: Any, offset: np.ndarray
) -> Any:
    """One co-simulation started ``offset`` [m] away from the reference (else as usual).

    Used for the Lyapunov traces: a run that starts outside the ultimate-bound set shows
    ``ΔV < 0`` there. Returns the :class:`~fsigc.simulation.SimLog`.
    """
    from fsigc.simulation import Simulation

    off = np.asarray(offset, dtype=float)

    class _Offset(Simulation):
        def initial_state(self) -> dict[str, float]:
            st = super().initial_state()
            for key, dv in zip(("x0", "y0", "z0"), off, strict=True):
                st[key] = float(st[key] + dv)
            return st

    sim = _Offset(reference, controller, config)
    try:
        return sim.run(duration).log
    finally:
        sim.plant.close()


def pid_lifted_states(
    log: Any, reference: Any, model: PIDLoopModel, lifted: LiftedLoop
) -> np.ndarray:
    """Lifted PID states ``[x; u_{k-1..k-M}; ξ_{k-1}]`` of a run (NaN before the history).

    ``x`` the true error against the timed reference, ``u_j = a_des_j - a_ff(t_j)`` the linear
    part of the issued commands and ``ξ_{k-1} = Σ_{i<k} (r_i - p̂_i) dt`` the controller's
    integral (rebuilt from the logged estimate; exact while its clamp is inactive), all in the
    frame at ``k`` (inertial for the PID, the reference's FS frame for the PID+FS).

    Parameters
    ----------
    log : SimLog or mapping
        Columns ``t, p, v, p_hat, a_des``.
    reference : Reference
    model : PIDLoopModel
    lifted : LiftedLoop

    Returns
    -------
    numpy.ndarray
        Shape (n_steps, nz).
    """
    t = np.asarray(log["t"], dtype=float)
    dt, M = model.dt, lifted.memory
    smp = reference.sample_many(t)
    K = t.size
    if model.frame == "fs":
        Rt = np.asarray(smp["R"], dtype=float).transpose(0, 2, 1)
    else:
        Rt = np.broadcast_to(np.eye(3), (K, 3, 3))
    p, v = np.asarray(log["p"], float), np.asarray(log["v"], float)
    u = np.asarray(log["a_des"], float)
    if model.feedforward:
        u = u - np.asarray(smp["a"], float)
    z = np.full((K, lifted.n), np.nan)
    z[:, 0:3] = np.einsum("kij,kj->ki", Rt, p - smp["p"])
    z[:, 3:6] = np.einsum("kij,kj->ki", Rt, v - smp["v"])
    for j in range(1, M + 1):
        idx = np.arange(K) - j
        ok = idx >= 0
        z[ok, 6 + 3 * (j - 1) : 9 + 3 * (j - 1)] = np.einsum("kij,kj->ki", Rt[ok], u[idx[ok]])
    gap = (np.asarray(smp["p"], float) - np.asarray(log["p_hat"], float)) * dt
    integ = np.vstack([np.zeros(3), np.cumsum(gap, axis=0)[:-1]])  # sum over i < k
    z[:, lifted.slices["xi"]] = np.einsum("kij,kj->ki", Rt, integ)
    return z
