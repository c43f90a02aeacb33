"""The certified ISS / ultimate bound of the IGC-(NN)MPC and PID closed loops, end to end.

Steps of :func:`certify_loop`:

1. **Operating range.** The scenario (a named reference) is sampled over ``duration``; its
   frame rates, curvature and speed give the operating points. The loop is linearised
   (:func:`verification.linear.loop_model`; the PIDs by :func:`~verification.linear.
   pid_loop_model`) at the straightest and at the most turning point.
2. **Data.** ``runs`` co-simulations of the controller on the scenario (seeds from
   ``seed0``, disjoint from the training and Monte Carlo seeds) give held-out one-step
   transitions of the plant FMU. Every ``stride``-th step is kept (to weaken the correlation of
   consecutive steps; the scenario approach assumes i.i.d. samples). From them: the model
   residual ``a_obs - a_nom - r_NN(f) - noise`` (IGC-NNMPC; without ``r_NN`` for the others;
   the logged process noise is subtracted, so it holds no noise), whose scenario maximum is
   ``w̄_model``; the estimation error ``‖x̂ - x‖``, whose scenario maximum is ``η̄``; the share
   of steps where the linear law applies (:func:`~verification.monitor.make_monitor`).
3. **Disturbance.** For the PIDs the feed-forward deficit ``q`` (the reference acceleration
   they do not feed forward in time) is a known input of the scenario, ``q̄`` its maximum
   (0 for the MPCs, whose feed-forward is timed for the delay). By superposition on the linear
   loop, ``e = e_w + e_η + e_noise (+ e_q)``: one invariant ellipsoid per bounded channel at unit
   bound (the acceleration input ``w_model + q``, ``‖·‖ ≤ w̄_det = w̄_model + q̄``; the
   estimation error, ``‖η‖ ≤ η̄``), scaled by the channel's bound; ``e_noise`` from the
   Gaussian process noise (stationary covariance, :func:`lmi.gaussian_bound`, radius at
   probability ``p``); ``e_q`` the computed response to the inertial PID's feed-forward deficit
   (exact for its time-invariant loop). The *split* bound (used by default) is the sum; the
   *peak* bound treats the noise as bounded by its ``p``-quantile ``σ sqrt(χ²_3(p))`` at every
   step (``w̄_acc = w̄_det + w̄_noise`` in the acceleration channel). Both are *conditional*: a
   peak bound needs its inputs inside their bounds at every step up to ``k``, while a scenario
   bound only says a new sample exceeds it with probability ``≤ ε`` (confidence ``1 - β``), so
   over a run the channels' bounds are an assumption (checked by the Monte Carlo), not a
   probability. Given it, the split bound holds at every step with probability ``≥ p`` (the
   Gaussian part, valid from rest) and the peak bound, which also assumes the noise below its
   quantile, holds surely.
4. **LMIs** (:mod:`lmi`): stability of the lifted loop at each operating point
   (Lyapunov, delay-free lifted form for the nominal delay), the invariant attracting ellipsoid
   (ultimate bound, at the most turning point) with per-axis bounds on ``e_p`` and, from its
   ``P``, :math:`\\|e_p\\| \\le \\sqrt{\\lambda_{max}(C P^{-1} C^T)}`; the delay mismatch as the
   delay system of :func:`verification.linear.delay_form` (the controller's predictor tuned for
   the nominal delay, the actual delay in ``[M, M + h]``, Jensen LK functional, time-varying),
   together with the exact constant-delay range from the lifted loops' spectral radii.
5. **Peak gains.** For each bounded channel also the peak-to-peak gain
   :math:`\\sum_j \\|C F^j E\\|_2` of the same delay-free channel (:func:`lmi.peak_gain`:
   computed terms plus a certified contraction tail), the exact per-unit peak for one input
   and one output, where the ellipsoid is conservative.
6. **Headline.** The split and peak bounds are :func:`lmi.bound_sum` certificates over, per
   channel, the smaller verified per-unit ``||e_p||`` bound (the ellipsoid's peak from its
   ``P`` or the peak gain; the sum's terms name which) and the Gaussian radius, weighted by the
   stated input bounds: ``fsigc-lmi check`` recomputes each sum, so only the weights (the
   data-based bounds) remain unchecked assumptions.
7. **Per-axis bounds.** Each axis ``|e_i|`` (T, N, B) is a sum of the same form, after the
   headline sums in the file (split T, N, B, then peak T, N, B): per channel the smaller
   verified per-unit bound of output ``i`` alone (the ellipsoid's ``output:i`` or the peak
   gain of row ``i``, ``gain:i``), the Gaussian marginal radius ``output:i`` (split; each
   axis at probability ``p`` on its own, not all three at once) and the same offsets
   (``disturbance["bounds"][kind]["axis_certificate_indices"]``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import lmi
from verification.bounds import (
    covering_radius,
    gaussian_norm_quantile,
    lipschitz_lipsdp,
    lipschitz_spectral,
    scenario_bound,
    scenario_sample_count,
)
from verification.errors import InsufficientDataError, MissingWeightsError, VerificationInputError
from verification.linear import (
    LoopModel,
    PIDLoopModel,
    delay_form,
    deterministic_response,
    feedforward_deficit,
    lifted_loop,
    loop_model,
)
from verification.monitor import make_monitor

__all__ = [
    "LoopCertificate",
    "build_controller",
    "certify_loop",
    "minimal_part",
    "operating_points",
    "weights_record",
]


def build_controller(name: str, context: Any, **options: Any) -> Any:
    """Build a controller by name; ``igc-nnmpc`` from :func:`fsigc.nn.controller.make_igc_nnmpc`.

    Raises
    ------
    MissingWeightsError
        ``igc-nnmpc`` without a weights file (names it; run ``fsigc train``).
    """
    from fsigc.control.registry import available_controllers, make_controller

    if name == "igc-nnmpc" and name not in available_controllers():
        from fsigc.nn.controller import make_igc_nnmpc
        from fsigc.nn.weights import default_weights_path

        path = options.get("weights") or default_weights_path()
        if not __import__("pathlib").Path(path).is_file():
            raise MissingWeightsError(
                f"no trained NN weights at {path}: run `fsigc train` first "
                "(or set FSIGC_NN_WEIGHTS)"
            )
        return make_igc_nnmpc(context, **options)
    try:
        return make_controller(name, context, **options)
    except TypeError as exc:
        raise VerificationInputError("option", f"{name}: {exc}") from None
    except ValueError as exc:
        if "weights file" in str(exc) and "does not exist" in str(exc):
            raise MissingWeightsError(str(exc)) from None
        raise VerificationInputError("controller", str(exc)) from None


def weights_record(options: dict[str, Any]) -> dict[str, str]:
    """Which NN weights file an ``igc-nnmpc`` loop was built with: its path and SHA-256.

    The loop (the NN's ΔA, ΔB at the operating points) depends on the weights, which the
    controller options only name (or leave to :func:`fsigc.nn.weights.default_weights_path`);
    the digest lets ``fsigc verify`` rebuild the same loop, or refuse another file.

    Parameters
    ----------
    options : dict
        The controller options (``weights``: the path, optional).

    Returns
    -------
    dict
        ``path`` (absolute) and ``sha256`` (hex digest of the file's bytes).

    Raises
    ------
    MissingWeightsError
        No file at the path.
    """
    import hashlib
    from pathlib import Path

    from fsigc.nn.weights import default_weights_path

    path = Path(options.get("weights") or default_weights_path()).resolve()
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise MissingWeightsError(f"cannot read the NN weights {path}: {exc.strerror}") from None
    return {"path": str(path), "sha256": hashlib.sha256(data).hexdigest()}


def operating_points(reference: Any, duration: float, dt: float) -> dict[str, Any]:
    """Sample the reference and pick the straightest and the most turning operating point.

    Returns
    -------
    dict
        ``t`` (times of the two points), ``omega_norm`` range, ``kappa``, ``speed`` ranges,
        ``times`` (all sampled times), ``omega_norms``.
    """
    ts = np.arange(0.0, float(duration), 5 * dt)
    smp = reference.sample_many(ts)
    w = np.einsum("kji,kj->ki", np.asarray(smp["R"]), np.asarray(smp["omega"]))
    wn = np.linalg.norm(w, axis=1)
    i_min, i_max = int(np.argmin(wn)), int(np.argmax(wn))
    return {
        "t": [float(ts[i_min]), float(ts[i_max])],
        "omega_norm": [float(wn.min()), float(wn.max())],
        "kappa": [float(np.min(smp["kappa"])), float(np.max(smp["kappa"]))],
        "speed": [float(np.min(smp["speed"])), float(np.max(smp["speed"]))],
        "times": ts,
    }


@dataclass
class LoopCertificate:
    """Everything :func:`certify_loop` found (see :meth:`summary`).

    Attributes
    ----------
    verdict : lmi.Verdict
        CERTIFIED when every stability LMI and the ellipsoid certify.
    certificates : list of lmi.Certificate
        Stability per operating point, the channels' ellipsoids, their peak gains (kind
        ``"peak-gain"``, those that certify), the Gaussian radius (split bound), the
        delay-mismatch certificate, then the weighted sums (kind ``"sum"``) that
        make the split (if its Gaussian certificate is in the file) and the peak bound from
        them (``disturbance["bounds"][kind]["certificate_index"]``), then the per-axis sums:
        split T, N, B (if split is there), peak T, N, B
        (``disturbance["bounds"][kind]["axis_certificate_indices"]``).
    models : list of LoopModel
        The linear loops at the operating points.
    ultimate_bound : float
        Certified :math:`\\limsup \\|e_p\\|` [m] (nan if not certified).
    axis_bounds : list of float
        Certified per-axis bounds on ``|e_p|`` (T, N, B) [m]: the totals of the used kind's
        per-axis sums.
    max_delay : dict
        ``lmi`` (certified interval of actual delays, periods), ``exact`` (largest constant
        delay with every smaller one, from the nominal upward, stable), seconds too.
    disturbance : dict
        The bounds and the probability statement.
    assumptions : dict
        Linearity fraction, solver failures, operating range, NN range checks.
    inputs : dict
        Controller, scenario, settings.
    timings : dict
        Seconds spent on data and LMIs.
    P : numpy.ndarray or None
        The acceleration channel's invariant ellipsoid of the physical lifted state, sized so
        that ``{z' P z ≤ 1}`` reaches the certified ``‖e_p‖`` bound (the lmi certificate's
        ``P`` is for ``‖w‖ ≤ 1``); used by the Lyapunov trace.
    """

    verdict: lmi.Verdict
    certificates: list[lmi.Certificate]
    models: list[LoopModel]
    ultimate_bound: float
    axis_bounds: list[float]
    max_delay: dict[str, Any]
    disturbance: dict[str, Any]
    assumptions: dict[str, Any]
    inputs: dict[str, Any]
    timings: dict[str, float] = field(default_factory=dict)
    P: np.ndarray | None = None

    @property
    def certified(self) -> bool:
        """True if the verdict is CERTIFIED."""
        return self.verdict is lmi.Verdict.CERTIFIED

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary (no matrices)."""
        return {
            "verdict": self.verdict.value,
            "ultimate_bound_m": self.ultimate_bound,
            "axis_bounds_m": self.axis_bounds,
            "max_delay": self.max_delay,
            "disturbance": self.disturbance,
            "assumptions": self.assumptions,
            "inputs": self.inputs,
            "timings": self.timings,
        }


def _collect(
    name: str, ref: Any, context: Any, options: dict, runs: int, duration: float, seed0: int,
    noise_acc: float, progress: Callable[[str], None] | None,
) -> tuple[list[Any], list[Any], dict[str, Any], Any]:  # fmt: skip
    from fsigc.simulation import SimConfig, simulate

    logs, ctrls = [], []
    lin = {"steps": 0, "constraints_inactive": 0, "solver_failures": 0}
    nn_calls = nn_out = 0
    for i in range(runs):
        ctrl = build_controller(name, context, **options)
        mon = make_monitor(ctrl)
        cfg = SimConfig(dt=context.dt, delay=context.delay, noise_acc=noise_acc, seed=seed0 + i)
        res = simulate(ref, ctrl, duration, cfg)
        logs.append(res.log)
        ctrls.append(ctrl)
        for k in lin:
            lin[k] += mon.summary()[k]
        corr = getattr(ctrl, "model_correction", None)
        if corr is not None and hasattr(corr, "stats"):
            nn_calls += corr.stats["calls"]
            nn_out += corr.stats["out_of_range"]
        if progress is not None:
            e = np.linalg.norm(res.log["e"], axis=1)
            progress(f"data run {i + 1}/{runs} (seed {seed0 + i}): max |e| {e.max():.3f} m")
    lin["fraction_linear"] = lin["constraints_inactive"] / max(lin["steps"], 1)
    if nn_calls:
        lin["nn_out_of_range_fraction"] = nn_out / nn_calls
    return logs, ctrls, lin, ctrls[0]


def _residuals(
    logs: list[Any], ref: Any, corr: Any, stride: int, skip: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Model residual, estimation error and NN features of the data runs, every ``stride``.

    ``corr`` is the controller's NN model correction (None: the nominal model); the residual
    is what is left of the acceleration once the correction the loop applies is subtracted,
    i.e. the network's prediction times the loop's weight for it (its fade at the box edge).
    """
    from fsigc.nn.data import dataset_from_log
    from fsigc.nn.model import DEFAULT_FEATURES

    nn_model = getattr(corr, "model", None)
    names = DEFAULT_FEATURES if nn_model is None else nn_model.feature_names
    res, eta, feats = [], [], []
    for log in logs:
        ds = dataset_from_log(log, ref, names, skip=skip, disturbance_is_noise=True)
        if ds.noise is None:
            raise VerificationInputError("data", "the logs lack the injected noise a_dist")
        r = ds.target - ds.noise
        if nn_model is not None:
            r = r - corr.weights(ds.features)[:, None] * nn_model.predict(ds.features)
        t = np.asarray(log["t"])
        k = np.arange(1, t.size - 1)
        k = k[t[k] >= skip]
        err = np.hstack([np.asarray(log["p_hat"]) - np.asarray(log["p"]),
                         np.asarray(log["v_hat"]) - np.asarray(log["v"])])[k]  # fmt: skip
        sel = slice(0, None, stride)
        res.append(r[sel])
        eta.append(err[sel])
        feats.append(ds.features[sel])
    return np.vstack(res), np.vstack(eta), np.vstack(feats)


def _exact_delay_range(model: LoopModel, d_max: int) -> int:
    """Largest d such that every delay from ``model.assumed`` to d gives a stable lifted loop."""
    best = -1
    for d in range(model.assumed, d_max + 1):
        if lifted_loop(model.with_delay(d)).spectral_radius() >= 1.0:
            break
        best = d
    return best


def _isotropic(F: np.ndarray, E: np.ndarray, C: np.ndarray) -> tuple | None:
    """One axis of a loop made of three identical, uncoupled axes (or None).

    The lifted state, the inputs and the outputs are stacks of 3-vectors; when every 3×3 block
    of ``F``, ``E`` and ``C`` is a multiple of the identity (the inertial PID with equal gains
    per axis), the loop is ``F_1 ⊗ I_3`` up to a permutation, and with the rotation-invariant
    constraint ``‖w‖ ≤ w̄`` an optimal ellipsoid is ``P_1 ⊗ I_3`` (average a solution over
    rotations): the LMI of the full loop holds iff the one-axis LMI does, with the same bound.
    """

    def one(M: np.ndarray) -> np.ndarray | None:
        r, c = M.shape
        if r % 3 or c % 3:
            return None
        blocks = M.reshape(r // 3, 3, c // 3, 3).transpose(0, 2, 1, 3)
        diag = blocks[:, :, 0, 0]
        tol = 1e-12 * max(1.0, float(np.abs(M).max()))
        if np.abs(blocks - diag[:, :, None, None] * np.eye(3)).max() > tol:
            return None
        return np.ascontiguousarray(diag)

    parts = [one(F), one(E), one(C)]
    return None if any(x is None for x in parts) else tuple(parts)


def minimal_part(
    F: np.ndarray, E: np.ndarray, C: np.ndarray, rtol: float = 1e-9
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The observable part of the reachable part of ``(F, E, C)``, orthonormal coordinates.

    With ``V`` an orthonormal basis of the reachable subspace of ``(F, E)`` (F-invariant) and
    then ``W`` one of the orthogonal complement of the unobservable subspace of the reachable
    system, ``x_m = W^T V^T x`` obeys ``x_m' = F_m x_m + E_m w``, ``y = C_m x_m`` exactly for
    states in the reachable subspace (the other components are not driven by ``w``, decay in
    a stable loop and do not reach ``y``), so the ultimate bound on ``y`` is the same and the
    ellipsoid LMI is smaller. Ranks by singular values above ``rtol`` times the largest.

    Returns
    -------
    F_m, E_m, C_m, T : numpy.ndarray
        The reduced system and ``T = V W`` (full coordinates ``x ≈ T x_m``).
    """
    n = F.shape[0]
    blocks, X = [], E
    for _ in range(n):
        blocks.append(X)
        X = F @ X
    U, sv, _ = np.linalg.svd(np.hstack(blocks), full_matrices=False)
    V = U[:, : int(np.sum(sv > rtol * sv[0]))]
    Fr, Er, Cr = V.T @ F @ V, V.T @ E, C @ V
    rows, Y = [], Cr
    for _ in range(Fr.shape[0]):
        rows.append(Y)
        Y = Y @ Fr
    _, so, Vt = np.linalg.svd(np.vstack(rows), full_matrices=True)
    W = Vt[: int(np.sum(so > rtol * so[0]))].T
    return W.T @ Fr @ W, W.T @ Er, Cr @ W, V @ W


def _solve_unit(
    Lw: Any, E: np.ndarray, name: str
) -> tuple[lmi.Certificate, float, list[float], np.ndarray | None, bool]:
    F, C = Lw.F, Lw.C
    red = _isotropic(F, E, C)
    if red is not None:
        F, E, C = red
    F, E, C, T = minimal_part(F, E, C)
    ell = lmi.ultimate_bound(lmi.DelaySystem(A=F, E=E, C=C, name=name),
                             1.0, 0, "delay-independent", objective="outputs")  # fmt: skip
    ell.parameters = {
        **ell.parameters, "one_axis_of_three": red is not None,
        "reduced_states": int(F.shape[0]), "lifted_states": int(Lw.F.shape[0]),
        "reduction": "observable part of the reachable part (orthonormal coordinates)",
    }  # fmt: skip
    if not ell.certified:
        return ell, math.nan, [math.nan] * 3, None, red is not None
    P = np.asarray(ell.matrices["P"])
    lam_max = float(np.linalg.eigvalsh(C @ np.linalg.solve(P, C.T)).max())
    axis = [float(b) for b in ell.bounds["outputs"]]
    P = T @ P @ T.T  # the ellipsoid's quadratic form on the reduced coordinates x_m = T^T x
    if red is not None:
        P = np.kron(P, np.eye(3))
        axis = axis * 3
    return ell, math.sqrt(lam_max), axis, P, red is not None


def _channel(
    Lw: Any, E: np.ndarray, name: str, helper: np.ndarray | None = None
) -> tuple[lmi.Certificate, float, list[float], np.ndarray | None, bool]:
    """Invariant ellipsoid of the lifted loop for one input channel with ``‖input‖ ≤ 1``.

    The bounds scale linearly with the channel's bound (superposition), so each channel is
    solved once at unit bound; on one axis when the loop is isotropic (:func:`_isotropic`).
    When lmi's search finds no ellipsoid for the channel alone (seen for the PID's
    acceleration channel, whose slow integral mode it barely excites), the channel is solved
    together with ``c * helper`` under one joint unit bound, ``c`` = 1/8, 1/4, 1/2: the
    channel's inputs with the helper's at zero lie in that joint set, so its bound is a valid
    (conservative) bound of the channel (``parameters["helper_weight"]`` says which).

    Returns
    -------
    certificate, unit ||e_p|| bound [m] (nan if not certified), unit per-axis bounds, P of
    the full lifted state (None if not certified), whether the one-axis reduction was used
    """
    out = _solve_unit(Lw, E, name)
    if out[0].certified or helper is None:
        return out
    for c in (0.125, 0.25, 0.5):
        trial = _solve_unit(Lw, np.hstack([E, c * helper]), f"{name} (with {c:g} x helper)")
        if trial[0].certified:
            trial[0].parameters = {**trial[0].parameters, "helper_weight": c}
            return trial
    return out


def _gain_channel(Lw: Any, E: np.ndarray, name: str) -> lmi.Certificate | None:
    """Peak-to-peak gain certificate (:func:`lmi.peak_gain`) of one input channel's ``||e_p||``.

    The same delay-free lifted loop, output and reductions as the channel's ellipsoid
    (:func:`_isotropic`, :func:`minimal_part`), with the channel's input alone (never a
    helper: the gain needs no joint set). On one axis of an isotropic loop the gain is the
    full loop's: its impulse response is ``(C_1 F_1^j E_1) ⊗ I_3``, of the same 2-norm.
    None when the reduced loop is not certifiably stable (the ellipsoid is then used).
    """
    F, C = Lw.F, Lw.C
    red = _isotropic(F, E, C)
    if red is not None:
        F, E, C = red
    F, E, C, _ = minimal_part(F, E, C)
    try:
        pg = lmi.peak_gain(F, E, C, name=name)
    except lmi.UnstableSystemError:
        return None
    pg.parameters = {
        **pg.parameters, "one_axis_of_three": red is not None,
        "reduced_states": int(F.shape[0]), "lifted_states": int(Lw.F.shape[0]),
        "reduction": "observable part of the reachable part (orthonormal coordinates)",
    }  # fmt: skip
    return pg if pg.certified else None


@dataclass(frozen=True)
class _Unit:
    """The per-unit bound a channel's terms use: which certificate and bound.

    ``output`` None: the ``||e_p||`` bound (ellipsoid ``output_norm``, peak-gain ``gain``);
    an index: the bound of that output row of the certificate alone (``output:i``,
    ``gain:i``), a bound on one axis ``|e_i|``.
    """

    index: int
    kind: str  # "ellipsoid" or "peak-gain"
    value: float
    output: int | None = None

    def term(self, weight: float, label: str) -> lmi.SumTerm:
        if self.kind == "peak-gain":
            name = "gain" if self.output is None else f"gain:{self.output}"
            return lmi.SumTerm(self.index, name, weight, False, label)
        name = "output_norm" if self.output is None else f"output:{self.output}"
        return lmi.SumTerm(self.index, name, weight, True, label)


def _smaller(ell: tuple[int, float], gain: tuple[int, float] | None) -> _Unit:
    """The smaller verified per-unit bound: the ellipsoid's ``||e_p||`` peak or the gain."""
    if gain is not None and gain[1] < ell[1]:
        return _Unit(gain[0], "peak-gain", gain[1])
    return _Unit(ell[0], "ellipsoid", ell[1])


def _axis_units(ell: lmi.Certificate, i_ell: int, pg: lmi.Certificate | None,
                i_pg: int | None) -> list[_Unit]:  # fmt: skip
    """Per axis T, N, B: the smaller per-unit bound on ``|e_i|`` of a channel's certificates.

    The ellipsoid's ``output:i`` (its ``bounds["outputs"]``) or the peak gain of output row
    ``i`` (``gain:i``, ``bounds["output_gains"]``). A certificate solved on one axis of an
    isotropic loop (``parameters["one_axis_of_three"]``) has one output, the bound of every
    axis (:func:`_isotropic`). Both are never above the ``||e_p||`` bounds (one row of ``C``).
    """
    units = []
    for i in range(3):
        k = 0 if ell.parameters.get("one_axis_of_three") else i
        best = _Unit(i_ell, "ellipsoid", float(ell.bounds["outputs"][k]), k)
        if pg is not None and i_pg is not None:
            k = 0 if pg.parameters.get("one_axis_of_three") else i
            gain = float(pg.bounds["output_gains"][k])
            if gain < best.value:
                best = _Unit(i_pg, "peak-gain", gain, k)
        units.append(best)
    return units


def _det_terms(u_w: _Unit, u_eta: _Unit, w_bar: float, eta_bar: float) -> list[lmi.SumTerm]:
    """The bounded channels' terms: input bound times the channel's per-unit bound."""
    return [u_w.term(w_bar, "acceleration input bound (assumed)"),
            u_eta.term(eta_bar, "estimation error bound (assumed)")]  # fmt: skip


#: Names of the output axes of ``e_p`` (the Frenet-Serret frame), in output order.
AXES = ("T", "N", "B")
INERTIAL_AXES = ("x", "y", "z")


def certify_loop(
    controller: str,
    scenario: str,
    *,
    context: Any = None,
    options: dict[str, Any] | None = None,
    duration: float = 30.0,
    runs: int = 5,
    seed0: int = 10_000,
    stride: int = 10,
    skip: float = 1.0,
    epsilon: float = 1e-2,
    beta: float = 1e-6,
    noise_probability: float = 0.999,
    noise_acc: float = 0.5,
    nn_bound: str = "scenario",
    gain_scale: float = 1.0,
    bound: str = "split",
    delay_range: bool = True,
    delay_search: str = "quick",
    delay_scan_max: int = 80,
    progress: Callable[[str], None] | None = None,
) -> LoopCertificate:
    """Certify the IGC-(NN)MPC loop on a scenario (see the module notes).

    Parameters
    ----------
    controller : str
        ``"igc-mpc"`` or ``"igc-nnmpc"`` (others have no linear form here).
    scenario : str
        Reference name (``fsigc.paths.get_reference``).
    context : ControllerContext, optional
        Period and nominal delay (default 0.01 s, 0.05 s).
    options : dict, optional
        Controller options (factory keywords).
    duration, runs, seed0, stride, skip
        Data collection: seconds per run, runs, first seed, thinning, transient dropped [s].
    epsilon, beta : float
        Scenario violation level and confidence parameter.
    noise_probability : float
        Quantile of the Gaussian process noise norm.
    noise_acc : float
        Process-noise standard deviation per axis [m/s²].
    nn_bound : {"scenario", "lipschitz"}
        Which model-error bound the certificate uses (both are reported for the NN).
    gain_scale : float
        Multiply the first-move gain (a what-if that lowers the gain margin).
    bound : {"split", "peak"}
        The ultimate bound the certificate uses: ``"split"`` (superposition: peak bound of
        the bounded model error and estimation error plus the stationary Gaussian radius of
        the process noise, :func:`lmi.gaussian_bound`) or ``"peak"`` (everything, the noise
        at its quantile, in one peak bound).
    delay_range : bool
        Also certify the delay mismatch (one or two LK solves, slow for large states).
    delay_search : {"quick", "full"}
        Delay-mismatch interval lengths tried, largest first: half the exact limit, then 1
        period (``"quick"``), or the exact limit itself first (``"full"``, one more solve).
    delay_scan_max : int
        Largest delay [periods] of the exact scan.
    progress : callable, optional
        Receives progress lines.

    Returns
    -------
    LoopCertificate

    Raises
    ------
    NoLinearFormError, MissingWeightsError, InsufficientDataError, OperatingPointError,
    VerificationInputError
        See :mod:`verification.errors`.
    """
    from fsigc.control.registry import ControllerContext
    from fsigc.paths import get_reference

    t_start = time.perf_counter()
    say = progress or (lambda _line: None)
    if delay_search not in ("quick", "full"):
        raise VerificationInputError(
            "delay_search", f"must be 'quick' or 'full', got {delay_search!r}"
        )
    if bound not in ("split", "peak"):
        raise VerificationInputError("bound", f"must be 'split' or 'peak', got {bound!r}")
    if nn_bound not in ("scenario", "lipschitz"):
        raise VerificationInputError(
            "nn_bound", f"must be 'scenario' or 'lipschitz', got {nn_bound!r}"
        )
    if not (math.isfinite(gain_scale) and gain_scale > 0):
        raise VerificationInputError("gain_scale", f"must be positive, got {gain_scale}")
    for nm, v in (("runs", runs), ("stride", stride)):
        if isinstance(v, bool) or int(v) != v or v < 1:
            raise VerificationInputError(nm, f"must be a positive integer, got {v!r}")
    n_need = scenario_sample_count(epsilon, beta)
    context = context if context is not None else ControllerContext()
    options = dict(options or {})
    try:
        ref = get_reference(scenario)
    except (KeyError, ValueError) as exc:
        raise VerificationInputError("scenario", str(exc)) from None
    ctrl = build_controller(controller, context, **options)
    d0 = int(context.delay_steps)
    ops = operating_points(ref, duration, context.dt)
    models = []
    for t_op in ops["t"]:
        m = loop_model(ctrl, ref.sample(t_op), ref.sample(t_op + context.dt), d0, dt=context.dt)
        if gain_scale != 1.0:
            m = m.with_gain(gain_scale * m.K)
        models.append(m)
    # every sampled operating point of the NN must lie in its training box
    corr = getattr(ctrl, "model_correction", None)
    nn_model = getattr(corr, "model", None)
    # the file the NN's loop was built from, for `fsigc verify` to rebuild it
    weights = weights_record(options) if nn_model is not None else None
    if nn_model is not None:
        for t_op in ops["times"][:: max(1, len(ops["times"]) // 60)]:
            loop_model(ctrl, ref.sample(float(t_op)), ref.sample(float(t_op) + context.dt), d0)
    # --- stability first (cheap): refuse before collecting data
    t0 = time.perf_counter()
    certs: list[lmi.Certificate] = []
    verdicts = []
    for m in models:
        L_ = lifted_loop(m)
        c = lmi.certify(lmi.DelaySystem(A=L_.F, name=f"{controller}/{scenario} t={m.info['t']:g}"),
                        "delay-independent", 0)  # fmt: skip
        certs.append(c)
        verdicts.append(c.verdict)
        w_op = float(np.linalg.norm(m.info["omega_frame"]))
        say(f"stability at t = {m.info['t']:.3g} s (|omega| {w_op:.3g} rad/s): "
            f"{c.verdict.value}, spectral radius {L_.spectral_radius():.6f}")  # fmt: skip
    if not all(v is lmi.Verdict.CERTIFIED for v in verdicts):
        verdict = (lmi.Verdict.NOT_CERTIFIED if lmi.Verdict.NOT_CERTIFIED in verdicts
                   else lmi.Verdict.INCONCLUSIVE)  # fmt: skip
        inputs = {"controller": controller, "scenario": scenario, "options": options,
                  "dt": context.dt, "delay": context.delay, "gain_scale": gain_scale,
                  "data": {"runs": runs, "duration": duration, "seed0": seed0, "skip": skip},
                  "models": [m.to_dict() for m in models]}  # fmt: skip
        if weights is not None:
            inputs["weights"] = weights
        rho = [lifted_loop(m).spectral_radius() for m in models]
        return LoopCertificate(
            verdict, certs, models, math.nan, [math.nan] * 3,
            {"nominal_steps": d0, "dt": context.dt, "exact_steps": -1, "exact_s": math.nan},
            {}, {"spectral_radius": rho, "linearity": {}}, inputs,
            {"lmi": time.perf_counter() - t0, "total": time.perf_counter() - t_start},
        )  # fmt: skip
    # --- data
    per_run = max(0, int((duration - skip) / context.dt) - 1) // stride
    if per_run * runs < n_need:
        more = math.ceil(n_need / per_run) if per_run else math.inf
        raise InsufficientDataError(
            "runs",
            f"{runs} runs of {duration:g} s (stride {stride}) give {per_run * runs} samples, "
            f"but epsilon = {epsilon:g}, beta = {beta:g} need at least {n_need}: use at least "
            f"{more} runs, longer runs or a smaller stride",
        )
    t0 = time.perf_counter()
    logs, _, lin, _ = _collect(controller, ref, context, options, runs, duration, seed0,
                               noise_acc, say)  # fmt: skip
    t_data = time.perf_counter() - t0
    t0 = time.perf_counter()
    res, eta, feats = _residuals(logs, ref, corr if nn_model is not None else None, stride, skip)
    wb_model = scenario_bound(res, epsilon, beta, "model residual samples")
    eta_b = scenario_bound(eta, epsilon, beta, "estimation error samples")
    dist: dict[str, Any] = {
        "model_residual": wb_model.to_dict(),
        "model": "nominal FS model" if nn_model is None else "NN-corrected model",
        "estimation_error": eta_b.to_dict(),
        "noise_acc": noise_acc,
        "noise_probability": noise_probability,
        "noise_quantile": gaussian_norm_quantile(noise_acc, 3, noise_probability),
        "samples_needed": n_need,
        "stride": stride,
    }
    w_model = wb_model.value
    if nn_model is not None:
        z = (feats - nn_model.in_mean) / nn_model.in_std
        lo, hi = z.min(axis=0), z.max(axis=0)
        L_sdp = lipschitz_lipsdp(nn_model) if len(nn_model.weights) == 2 else math.nan
        L_sp = lipschitz_spectral(nn_model)
        L = L_sdp if math.isfinite(L_sdp) else L_sp
        rho = covering_radius(z, lo, hi)
        dist["lipschitz"] = {
            "lipsdp_neuron": L_sdp, "spectral_product": L_sp, "used": L,
            "metric": "standardised features (z = (f - in_mean) / in_std) -> m/s^2",
            "covering_radius": rho, "box": "the held-out data's box in z",
            "bound": float(np.max(np.linalg.norm(res, axis=1)) + L * rho),
            "statement": "max residual + L * covering radius: holds on the box if the plant's "
                         "residual map is constant within the covering radius of the samples "
                         "(only the NN's variation is covered); the covering radius is a Monte "
                         "Carlo estimate (from below)",
        }  # fmt: skip
        if nn_bound == "lipschitz":
            w_model = dist["lipschitz"]["bound"]
    dist["used"] = nn_bound if nn_model is not None else "scenario"
    worst = models[-1]
    q_bar, e_q = 0.0, 0.0
    if isinstance(worst, PIDLoopModel):
        ts = np.arange(max(skip, d0 * context.dt), duration, context.dt)
        q = np.linalg.norm(feedforward_deficit(worst, ref, ts), axis=1)
        ff = {"max_norm": float(q.max()), "samples": int(ts.size),
              "definition": "q = a_ff(t - d dt) - a_r(t) - dt/2 j_r(t): the reference "
                            "acceleration the PID does not feed forward (in time), a known "
                            "deterministic input of the scenario"}  # fmt: skip
        if worst.frame == "inertial":
            # exact superposition (LTI loop): its response is computed, not bounded
            rho = lifted_loop(worst).spectral_radius()
            horizon = min(max(duration, 5.0 * context.dt / max(1.0 - rho, 1e-9)), 600.0)
            t_q, ep_q = deterministic_response(worst, ref, horizon)
            nq = np.linalg.norm(ep_q, axis=1)
            e_q = float(nq[t_q >= skip].max())
            ff.update(
                treatment="deterministic response",
                response_max_m=e_q,
                horizon_s=horizon,
                after_s=skip,
                statement=f"sup over t in [{skip:g}, {horizon:.4g}] s of ||e_p|| of the "
                "linear loop driven by q alone (from the co-simulation's "
                "initial state; 5 time constants of the slowest mode or more)",
            )
        else:
            q_bar = ff["max_norm"]
            ff.update(treatment="bounded input", value=q_bar,
                      statement="max over the control steps in [skip, duration], added to the "
                                "bounded acceleration input")  # fmt: skip
        dist["feedforward_deficit"] = ff
    w_det = w_model + q_bar
    w_acc = w_det + dist["noise_quantile"]
    dist["w_bar_det"] = w_det
    dist["w_bar_acc"] = w_acc
    dist["eta_bar"] = eta_b.value
    # conditional on the bounded channels (see the module docstring): the split bound's
    # remaining randomness is the Gaussian part; the peak bound bounds the noise too
    p_step = noise_probability if bound == "split" else 1.0
    dist["per_step_probability"] = p_step
    dist["conditional_on"] = (
        f"||w_model + q|| <= {w_det:.4g} m/s^2 and ||eta|| <= {eta_b.value:.4g} at every step"
        + ("" if bound == "split" else f", and ||w_noise|| <= {dist['noise_quantile']:.4g}")
    )
    dist["confidence"] = 1.0 - 2 * beta
    dist["bound_used"] = bound
    dist["eta_treatment"] = (
        "bounded (scenario maximum): the filter's error is coloured and correlated with the "
        "process noise (a Sage-Husa adaptive filter, not a fixed linear one), so it is not a "
        "white Gaussian input of the loop"
    )
    if bound == "split":
        dist["statement"] = (
            f"e = e_det + e_noise (superposition on the linear loop). Assumed: "
            f"||w_model + q|| <= {w_det:.4g} m/s^2 and ||eta|| <= {eta_b.value:.4g} at every "
            f"step (scenario bounds: a new sample exceeds each with probability <= {epsilon:g}, "
            f"confidence >= {1 - beta:.6g}; per sample, not for every step of a run, so the "
            f"Monte Carlo checks it). Given that, e_det is inside its peak bound at every step, "
            f"and e_noise (stationary Gaussian) has ||e_p,noise|| <= radius with probability "
            f">= {noise_probability:g} at every step from rest: ||e_p|| <= bound with "
            f"probability >= {p_step:g} per step"
        )
    else:
        dist["statement"] = (
            f"Assumed: ||w|| <= {w_acc:.4g} m/s^2 (model residual plus the noise's "
            f"{noise_probability:g}-quantile) and ||eta|| <= {eta_b.value:.4g} at every step "
            f"(per sample each holds with probability >= {1 - epsilon:g}, confidence >= "
            f"{1 - 2 * beta:.6g}; not for every step of a run). Given that, ||e_p|| <= bound at "
            f"every step"
        )
    if e_q > 0:
        dist["statement"] += (
            f"; plus the computed response of the linear loop to the PID's feed-forward deficit "
            f"(at most {e_q:.4g} m, deterministic)"
        )
    Lw = lifted_loop(worst)
    ub_bound, axis = math.nan, [math.nan] * 3
    P_phys = None
    bounds_found: dict[str, Any] = {}
    sums: list[tuple[str, list[lmi.SumTerm], dict[str, float]]] = []
    axis_names = AXES
    if all(v is lmi.Verdict.CERTIFIED for v in verdicts):
        # superposition: e = e_w + e_eta (+ e_noise) (+ e_q); one unit ellipsoid per channel
        eta_bar = eta_b.value
        cw, bw, aw, Pw, iso = _channel(Lw, Lw.Ew, "ellipsoid: acceleration input, ||w|| <= 1",
                                       Lw.Eeta)  # fmt: skip
        ce, be, ae, _, _ = _channel(Lw, Lw.Eeta, "ellipsoid: estimation error, ||eta|| <= 1",
                                    Lw.Ew)  # fmt: skip
        # the rows of e_p are the FS axes, except for the inertial PID loop (inertial x, y, z);
        # an isotropic inertial loop with inputs bounded in norm bounds the error along any
        # unit direction alike, so there the FS axes hold too (and isotropic noise gives the
        # same marginal in every direction); a non-isotropic one is labelled x, y, z
        inertial = getattr(worst, "frame", None) == "inertial"  # only the PID forms have one
        axis_names = AXES if (not inertial or iso) else INERTIAL_AXES
        cw.parameters = {**cw.parameters, "channel": "w", "scale_split": w_det,
                         "scale_peak": w_acc}  # fmt: skip
        ce.parameters = {**ce.parameters, "channel": "eta", "scale": eta_bar}
        i_w, i_eta = len(certs), len(certs) + 1
        certs += [cw, ce]
        verdicts += [cw.verdict, ce.verdict]
        # the exact-up-to-a-tail peak gain of the same channels, where it certifies: each
        # channel's terms use the smaller of the two verified per-unit bounds
        t_pg = time.perf_counter()
        gains: dict[str, tuple[int, float] | None] = {}
        pgs: dict[str, lmi.Certificate | None] = {}
        for chan, E_ch, label in (("w", Lw.Ew, "acceleration input"),
                                  ("eta", Lw.Eeta, "estimation error")):  # fmt: skip
            pg = _gain_channel(Lw, E_ch, f"peak gain: {label} -> ||e_p||")
            gains[chan], pgs[chan] = None, pg
            if pg is not None:
                pg.parameters = {**pg.parameters, "channel": chan}
                gains[chan] = (len(certs), float(pg.bounds["gain"]))
                certs.append(pg)
        t_pg = time.perf_counter() - t_pg
        u_w = _smaller((i_w, bw), gains["w"])
        u_eta = _smaller((i_eta, be), gains["eta"])
        # per axis: the smaller of the ellipsoid's output:i and the peak gain of row i
        axis_units: dict[str, list[_Unit]] = {}
        for chan, c_ell, i_ell in (("w", cw, i_w), ("eta", ce, i_eta)):
            if c_ell.certified:
                g_ch = gains[chan]
                axis_units[chan] = _axis_units(c_ell, i_ell, pgs[chan],
                                               None if g_ch is None else g_ch[0])  # fmt: skip
        if "w" in axis_units:
            aw = [u.value for u in axis_units["w"]]
        if "eta" in axis_units:
            ae = [u.value for u in axis_units["eta"]]
        bw_used, be_used = u_w.value, u_eta.value
        t_g = time.perf_counter()
        g = lmi.gaussian_bound(Lw.F, Lw.Ew, Lw.C, sigma=noise_acc, probability=noise_probability)
        gcert = g.certificate()
        gcert.parameters = {**gcert.parameters, "name": "process noise (stationary Gaussian)"}
        bounds_found["channels"] = {
            "w_unit_m": bw_used, "eta_unit_m": be_used, "one_axis_reduction": iso,
            "axes": list(axis_names),
            "w_ellipsoid_unit_m": bw, "eta_ellipsoid_unit_m": be,
            "w_gain_unit_m": math.nan if gains["w"] is None else gains["w"][1],
            "eta_gain_unit_m": math.nan if gains["eta"] is None else gains["eta"][1],
            "used": {"w": {"kind": u_w.kind, "certificate_index": u_w.index},
                     "eta": {"kind": u_eta.kind, "certificate_index": u_eta.index}},
            "axis_used": {chan: [{"axis": ax, "kind": u.kind, "certificate_index": u.index,
                                  "bound": u.term(1.0, "").bound, "unit_m": u.value}
                                 for ax, u in zip(axis_names, units, strict=True)]
                          for chan, units in axis_units.items()},
            "peak_gain_seconds": t_pg,
            "gaussian": {"verdict": g.verdict.value, "radius_m": g.radius,
                         "radius_method": g.radius_method, "output_radii_m": g.output_radii,
                         "probability": noise_probability, "sigma": noise_acc,
                         "seconds": time.perf_counter() - t_g},
        }  # fmt: skip
        det_ok = cw.certified and ce.certified
        r_axis = g.output_radii or [math.nan] * 3
        bounds_found["split"] = {
            "verdict": (g.verdict if det_ok else
                        (cw.verdict if not cw.certified else ce.verdict)).value,
            "w_part_m": w_det * bw_used, "eta_part_m": eta_bar * be_used,
            "noise_radius_m": g.radius, "feedforward_response_m": e_q,
            "ultimate_bound_m": w_det * bw_used + eta_bar * be_used + g.radius + e_q,
            "axis_bounds_m": [w_det * x + eta_bar * y + r + e_q
                              for x, y, r in zip(aw, ae, r_axis, strict=True)],
        }  # fmt: skip
        bounds_found["peak"] = {
            "verdict": (cw.verdict if not cw.certified else ce.verdict).value,
            "w_part_m": w_acc * bw_used, "eta_part_m": eta_bar * be_used,
            "feedforward_response_m": e_q,
            "ultimate_bound_m": w_acc * bw_used + eta_bar * be_used + e_q,
            "axis_bounds_m": [w_acc * x + eta_bar * y + e_q for x, y in zip(aw, ae, strict=True)],
        }  # fmt: skip
        if bound == "split":
            i_noise = len(certs)
            certs.append(gcert)
            verdicts.append(g.verdict)
        if det_ok:
            # the headline bounds as lmi weighted sums of the verified components: the sums
            # are recomputed (rounded up) from the certificates, so `fsigc-lmi check` re-derives
            # them; the input bounds w_det, w_acc, eta_bar and e_q stay stated assumptions
            offsets = {"feed-forward deficit response (computed)": e_q} if e_q > 0 else {}
            specs = {}
            if bound == "split" and g.certified:
                noise = lmi.SumTerm(i_noise, "radius", 1.0, label="Gaussian noise radius")
                specs["split"] = [*_det_terms(u_w, u_eta, w_det, eta_bar), noise]
            specs["peak"] = _det_terms(u_w, u_eta, w_acc, eta_bar)
            for kind, terms in specs.items():
                b = lmi.bound_sum(certs, terms, offsets=offsets).bounds
                parts = dict(zip(("w_part_m", "eta_part_m", "noise_radius_m"), b["terms"],
                                 strict=False))  # fmt: skip
                bounds_found[kind].update(parts, ultimate_bound_m=b["total"])
                sums.append((kind, None, terms, offsets))
            # the per-axis bounds as sums too, written after the headline sums (whose
            # indices stay where they were): per kind, axes T, N, B in order
            for kind in specs:
                w_in = w_det if kind == "split" else w_acc
                totals = []
                for i, ax in enumerate(axis_names):
                    terms = _det_terms(axis_units["w"][i], axis_units["eta"][i], w_in, eta_bar)
                    if kind == "split":
                        lab = f"Gaussian noise radius of axis {ax}"
                        terms.append(lmi.SumTerm(i_noise, f"output:{i}", 1.0, label=lab))
                    totals.append(lmi.bound_sum(certs, terms, offsets=offsets).bounds["total"])
                    sums.append((kind, i, terms, offsets))
                bounds_found[kind]["axis_bounds_m"] = totals
        used = bounds_found[bound]
        if used["verdict"] == lmi.Verdict.CERTIFIED.value:
            ub_bound = float(used["ultimate_bound_m"])
            axis = [float(x) for x in used["axis_bounds_m"]]
        if Pw is not None and math.isfinite(ub_bound):
            # trace: the acceleration channel's ellipsoid, sized so that V <= 1 reaches the
            # certified ||e_p|| bound (invariant for ||w|| <= ub / bw)
            P_phys = Pw * (bw / ub_bound) ** 2
        for kind in ("split", "peak"):
            say(f"{kind} bound: {bounds_found[kind]['verdict']}, ||e_p|| <= "
                f"{bounds_found[kind]['ultimate_bound_m']:.4g} m")  # fmt: skip
    else:
        verdicts.append(lmi.Verdict.NOT_CERTIFIED)
    dist["bounds"] = bounds_found
    # --- delay
    md: dict[str, Any] = {"nominal_steps": d0, "dt": context.dt}
    straight = models[0]
    exact = _exact_delay_range(straight, delay_scan_max)
    exact_turn = _exact_delay_range(worst, delay_scan_max)
    md["exact_steps"] = min(exact, exact_turn)
    md["exact_s"] = md["exact_steps"] * context.dt if md["exact_steps"] >= 0 else math.nan
    md["exact_note"] = (
        "largest constant actual delay d such that every d' in [n, d] gives a stable lifted "
        f"loop (spectral radius < 1), controller predicting over n = {straight.assumed} "
        f"commands (nominal delay {d0}), both operating points; "
        f"scan capped at {delay_scan_max}"
    )
    if delay_range and all(v is lmi.Verdict.CERTIFIED for v in verdicts[: len(models)]):
        s_op = ref.sample(straight.info["t"])
        m_flat = loop_model(ctrl, s_op, s_op, d0, dt=context.dt)  # frozen, non-rotating frame
        if gain_scale != 1.0:
            m_flat = m_flat.with_gain(gain_scale * m_flat.K)
        A0, Ad, _, _, M = delay_form(m_flat)
        target = max(exact - M, 0)
        # each Jensen solve of the 27-33-state MPC delay form takes minutes; the full interval
        # up to the exact limit was never certified on the sinusoid, so by default start at half
        tries = (target, target // 2, 1) if delay_search == "full" else (target // 2, 1)
        for h in dict.fromkeys(tries):
            if h < 1:
                continue
            c = lmi.certify(lmi.DelaySystem(A=A0, Ad=Ad, name="delay mismatch"), "jensen", (0, h))
            say(f"delay mismatch, actual delay in [{M}, {M + h}] periods (time-varying): "
                f"{c.verdict.value}")  # fmt: skip
            if c.certified:
                certs.append(c)
                md["lmi_steps"] = [M, M + h]
                md["lmi_s"] = [M * context.dt, (M + h) * context.dt]
                break
        md["lmi_note"] = ("controller tuned for n periods, actual delay time-varying in the "
                          "interval, straight operating point (Omega = I), Jensen LK functional; "
                          "d = n itself is covered by the stability certificate")  # fmt: skip
    t_lmi = time.perf_counter() - t0
    verdict = (lmi.Verdict.CERTIFIED if all(v is lmi.Verdict.CERTIFIED for v in verdicts)
               else lmi.Verdict.NOT_CERTIFIED
               if any(v is lmi.Verdict.NOT_CERTIFIED for v in verdicts)
               else lmi.Verdict.INCONCLUSIVE)  # fmt: skip
    inputs = {
        "controller": controller, "scenario": scenario, "options": options,
        "dt": context.dt, "delay": context.delay, "gain_scale": gain_scale,
        "data": {"runs": runs, "duration": duration, "seed0": seed0, "skip": skip},
        "operating_range": {k: v for k, v in ops.items() if k != "times"},
        "models": [m.to_dict() for m in models],
    }  # fmt: skip
    if weights is not None:
        inputs["weights"] = weights
    assumptions = {
        "linearity": lin,
        "notes": [
            "constraints inactive and no solver fallback (measured: linearity)",
            "frame rate frozen at each operating point (slowly varying reference)",
            "plant = the MPC's FS error model (inner attitude/actuator lag and drag are in the "
            "measured residual w)",
            "estimator error enters as a bounded input eta",
        ],
    }
    # the summary's inputs, bounds and linearity counts, under every certificate's digest
    shared = {"fsigc": {"inputs": inputs, "disturbance": dist, "assumptions": assumptions,
                        "ultimate_bound_norm": ub_bound}}  # fmt: skip
    for k, (kind, axis_i, _, _) in enumerate(sums):  # before any digest is taken
        if axis_i is None:
            bounds_found[kind]["certificate_index"] = len(certs) + k
        else:
            bounds_found[kind].setdefault("axis_certificate_indices", []).append(len(certs) + k)
    for c in certs:
        c.parameters = {**c.parameters, **shared}
    for kind, axis_i, terms, offsets in sums:
        what = "||e_p||" if axis_i is None else f"|e_p,{axis_names[axis_i]}| (axis {axis_i})"
        label = f"{kind} bound on {what} [m]" + (" (used)" if kind == bound else "")
        total = lmi.bound_sum(certs, terms, offsets=offsets, name=label)
        total.parameters = {**total.parameters, **shared}
        certs.append(total)
    return LoopCertificate(
        verdict, certs, models, ub_bound, axis, md, dist, assumptions, inputs,
        {"data": t_data, "lmi": t_lmi, "total": time.perf_counter() - t_start},
        P_phys,
    )  # fmt: skip
