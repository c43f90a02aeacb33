"""The NN model correction plugged into the IGC-MPC (IGC-NNMPC, paper Algorithm 1 steps 6-8).

:class:`NNModelCorrection` is a ``model_correction`` for
:class:`fsigc.control.mpc.IGCMPCController`: at every step it receives the controller's
:class:`~fsigc.control.mpc.CorrectionContext`, evaluates the network at the operating point
(the predicted velocity at the first stage and the last command ``a_prev``, which is the
command applied just before the new one: the newest entry of the delay FIFO) and returns the
``(ΔA, ΔB, d)`` of eq. 4-5 for the stages' nominal models (see :func:`fsigc.nn.model.
step_corrections`; held-command linearisation).

``per_stage=False`` (default, the paper's one network call per step): one correction computed
at the first stage with its nominal ``B`` and shared by the whole horizon. ``per_stage=True``:
the network is evaluated at every stage (one batched call) with the operating point carried
along the horizon: the first stage's FS velocity error and correction ``δu`` are kept in each
stage's frame, ``v_i = v_ref,i + R_i e_v``, ``u_i = a_ff,i + R_i δu``, with ``v_ref,i`` the
stage's reference speed along its tangent ``T_i``.

Outside the training box (widened by ``margin``) the network extrapolates;
``on_out_of_range`` chooses what to do: ``"fade"`` (default) multiplies the step's
linearisation ``(r, J_v, J_u)``, hence ``(ΔA, ΔB, d)``, by the C¹ weight ``w`` of
:func:`fsigc.nn.model.fade_weight` at the operating point, which falls from 1 at the widened
box to 0 a band ``fade`` (share of each feature's width) further out, so the model the MPC
predicts with and the observer measures against changes continuously with the operating
point, with no switch between the corrected and the nominal model. The weight is a
scheduling variable frozen at the operating point, not differentiated: its derivative times
the drag residual (2-3 m/s² at 25 m/s) would put a spurious coupling of the vertical command
into the tangential acceleration into ΔB (on the sinusoid, seed 20305, 5.0 m worst error with
it, 0.38 m without). ``"nominal"`` returns no correction for the step
(the former hard refusal), ``"raise"`` raises :class:`~fsigc.nn.model.NNInputError` naming the
features, ``"use"`` applies the network anyway.

``stats`` counts ``calls``, the steps whose operating point left the widened box
(``out_of_range``: faded or refused), those left with no correction at all (``refused``:
weight 0), the sum of the weights of the out-of-range steps (``weight_sum``) and, per
feature, the steps it was out of range (``features``); :meth:`NNModelCorrection.summary`
gives the fractions and the mean weight.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from fsigc.nn.inference import _folded, forward_with_jacobian, forward_with_jacobian_batch
from fsigc.nn.model import (
    DEFAULT_FEATURES,
    INPUT_FEATURES,
    PREV_INPUT_FEATURES,
    STATE_FEATURES,
    MLPModel,
    NNInputError,
    _columns,
    _select,
    fade_weight,
)

__all__ = [
    "OUT_OF_RANGE_WARNING",
    "NNModelCorrection",
    "format_summary",
    "make_igc_nnmpc",
    "summary_warning",
]

#: Share of the steps outside the training box above which the CLIs warn.
OUT_OF_RANGE_WARNING = 0.05

_POLICIES = ("fade", "nominal", "raise", "use")


class _SharedCorrection(tuple):
    """``(dA, dB, d)`` of the shared fast path, with ``velocity_rows``: the velocity rows of
    ``[dA_v | dB | d]`` (3, 7), ``dA_v`` the velocity columns of ``dA`` (its position
    columns are zero), so that the controller's observer gets the correction's velocity
    increment ``velocity_rows @ [e_v; du; 1]`` in one product."""

    def __new__(cls, parts: tuple, velocity_rows: np.ndarray) -> _SharedCorrection:
        obj = super().__new__(cls, parts)
        obj.velocity_rows = velocity_rows
        return obj


class NNModelCorrection:
    """``model_correction`` callable for the IGC-MPC from a trained :class:`MLPModel`.

    Parameters
    ----------
    model : MLPModel
        The network (see :func:`fsigc.nn.weights.load_weights`).
    margin : float
        Widening of the training box for the range check (share of each feature's width).
    on_out_of_range : {"fade", "nominal", "raise", "use"}
        Policy outside the box (see the module notes).
    per_stage : bool
        One correction per stage instead of one shared by the horizon.
    fade : float
        Width of the band beyond the widened box over which ``"fade"`` takes the weight from
        1 to 0 (share of each feature's width; positive).
    """

    def __init__(
        self,
        model: MLPModel,
        margin: float = 0.1,
        on_out_of_range: str = "fade",
        per_stage: bool = False,
        fade: float = 0.25,
    ) -> None:
        if not isinstance(model, MLPModel):
            raise TypeError(f"model must be an MLPModel, got {type(model).__name__}")
        if on_out_of_range not in _POLICIES:
            raise ValueError(f"on_out_of_range must be one of {_POLICIES}, got {on_out_of_range!r}")
        if not (np.isfinite(margin) and margin >= 0):
            raise ValueError(f"margin must be non-negative, got {margin}")
        if not (np.isfinite(fade) and fade > 0):
            raise ValueError(f"fade must be positive, got {fade}")
        self.model = model
        self.margin = float(margin)
        self.fade = float(fade)
        self.on_out_of_range = on_out_of_range
        self.per_stage = bool(per_stage)
        self._iv = model.feature_index(STATE_FEATURES)
        self._iu = model.feature_index(INPUT_FEATURES)
        has_prev = set(PREV_INPUT_FEATURES) <= set(model.feature_names)
        self._ip = model.feature_index(PREV_INPUT_FEATURES) if has_prev else None
        self._fast = tuple(model.feature_names) == DEFAULT_FEATURES
        self.stats: dict[str, Any] = {
            "calls": 0,
            "out_of_range": 0,
            "refused": 0,
            "weight_sum": 0.0,
            "features": {},
            "last_out_of_range": (),
        }

    def summary(self) -> dict[str, Any]:
        """The counters of :attr:`stats` with their shares (JSON-compatible).

        Returns
        -------
        dict
            ``calls``; ``out_of_range`` and ``refused`` (steps, see the module notes) with
            ``out_of_range_fraction`` and ``refused_fraction`` of the calls; ``weight_mean``,
            the mean weight of the correction over the calls (1 inside the box; NaN without
            calls); ``features``: per feature, the steps it was out of range (most first);
            ``policy``, ``margin`` and ``fade``.
        """
        st = self.stats
        calls = int(st["calls"])
        oor = int(st["out_of_range"])
        inside = calls - oor
        return {
            "calls": calls,
            "out_of_range": oor,
            "out_of_range_fraction": oor / calls if calls else 0.0,
            "refused": int(st["refused"]),
            "refused_fraction": int(st["refused"]) / calls if calls else 0.0,
            "weight_mean": (inside + float(st["weight_sum"])) / calls if calls else math.nan,
            "features": dict(sorted(st["features"].items(), key=lambda kv: (-kv[1], kv[0]))),
            "policy": self.on_out_of_range,
            "margin": self.margin,
            "fade": self.fade,
        }

    def weights(self, features: np.ndarray) -> np.ndarray:
        """Weight the loop gives the correction at each row of ``features``, by the policy.

        Parameters
        ----------
        features : numpy.ndarray
            Shape (n, n_features), the network's inputs.

        Returns
        -------
        numpy.ndarray
            Shape (n,): the fade weight (``"fade"``), 1 inside the widened box and 0 outside
            (``"nominal"``), or 1 everywhere (``"use"``, ``"raise"``: a ``"raise"`` loop
            stops before it flies outside).
        """
        feats = np.atleast_2d(np.asarray(features, dtype=float))
        if self.on_out_of_range == "fade":
            return fade_weight(self.model, feats, self.margin, self.fade)[0]
        if self.on_out_of_range == "nominal":
            return np.asarray(self.model.in_range(feats, self.margin), dtype=float)
        return np.ones(feats.shape[0])

    def operating_points(self, ctx: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Stage velocities, commands and reference velocities (inertial) and features.

        Returns
        -------
        v, u, v_ref : numpy.ndarray
            Shape (n, 3), n = 1 (shared) or the horizon (per stage).
        features : numpy.ndarray
            Shape (n, n_features).
        """
        R = np.asarray(ctx.R, dtype=float)
        a_ff = np.asarray(ctx.a_ff, dtype=float)
        v0 = np.asarray(ctx.v, dtype=float)
        v_ref0 = np.asarray(ctx.v_ref, dtype=float)
        a_prev = np.asarray(ctx.a_prev, dtype=float)
        # the master fills the delay FIFO with a_ref(0) before t = 0, the controller reports
        # zeros before its first command: use the first stage's feed-forward then
        u0 = a_ff[0] if not np.any(a_prev) else a_prev
        n = R.shape[0] if self.per_stage else 1
        if n == 1:
            v, u, v_ref = v0[None], u0[None], v_ref0[None]
            if self._fast:
                R0 = R[0]
                Rt = R0.T
                f = np.concatenate(
                    [
                        Rt @ v0,
                        Rt @ u0,
                        Rt @ u0,
                        Rt[:, 2],
                        [float(ctx.kappa[0]), float(ctx.tau[0]), float(ctx.speed[0])],
                    ]
                )
                return v, u, v_ref, f[None]
        else:
            e_v = R[0].T @ (v0 - v_ref0)
            du = R[0].T @ (u0 - a_ff[0])
            T = R[:, :, 0]
            # along the tangent, with the sign of the first stage's reference velocity
            sign = 1.0 if float(T[0] @ v_ref0) >= 0 else -1.0
            v_ref = sign * np.asarray(ctx.speed, dtype=float)[:, None] * T
            v_ref[0] = v_ref0
            v = v_ref + R @ e_v
            u = a_ff + R @ du
        geo = {
            "kappa": np.asarray(ctx.kappa, dtype=float)[:n],
            "tau": np.asarray(ctx.tau, dtype=float)[:n],
            "speed": np.asarray(ctx.speed, dtype=float)[:n],
        }
        cols = _columns(R[:n], v, u, u, geo)
        return v, u, v_ref, _select(cols, self.model.feature_names)

    def __call__(self, ctx: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """The corrections ``(dA, dB, d)`` for this step, or ``None`` (nominal model)."""
        self.stats["calls"] += 1
        if self._fast and not self.per_stage:
            out = self._shared_fast(ctx)
            if out is not None:
                return out
        return self._general(ctx)

    def _box(self) -> tuple[np.ndarray, np.ndarray]:
        """The widened training box, cached on the model (dropped when its arrays change)."""
        model = self.model
        cached = model.__dict__.get("_box_cache")
        if cached is None or cached[0] != self.margin:
            width = model.box_hi - model.box_lo
            lo = model.box_lo - self.margin * width
            hi = model.box_hi + self.margin * width
            cached = (self.margin, lo, hi)
            model.__dict__["_box_cache"] = cached
        return cached[1], cached[2]

    def _one_hidden(self) -> tuple[np.ndarray, ...] | None:
        """Folded layers of a one-hidden-layer network, with the input-Jacobian columns the
        correction needs combined: ``(W1, b1, W2, b2, [W1_v | W1_u + W1_uprev])``; ``None``
        for other depths. Cached on the model (dropped when its arrays change)."""
        model = self.model
        cached = model.__dict__.get("_one_hidden_cache")
        if cached is None:
            layers = _folded(model)
            if len(layers) != 2:
                cached = (None,)
            else:
                (w1, b1), (w2, b2) = layers
                w_vu = np.hstack((w1[:, 0:3], w1[:, 3:6] + w1[:, 6:9]))
                cached = (w1, b1, w2, b2, w_vu)
            model.__dict__["_one_hidden_cache"] = cached
        return None if cached[0] is None else cached

    def fast_step(
        self,
        R: np.ndarray,
        a_ff: np.ndarray,
        v: np.ndarray,
        v_ref: np.ndarray,
        a_prev: np.ndarray,
        kappa: float,
        tau: float,
        speed: float,
        B: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | Any:
        """``self(ctx)`` from the controller's arrays, without building the context.

        The IGC-MPC's hot path: ``R`` (N_p, 3, 3) and ``a_ff`` (N_p, 3) of the stages, the
        predicted velocity ``v``, the reference velocity ``v_ref``, the previous command
        ``a_prev`` (inertial, shape (3,)), the first stage's ``kappa``, ``tau`` and ``speed``
        and the nominal ``B``. Returns the corrections when the shared fast path applies (and
        counts the call), else ``NotImplemented``: the caller then builds the
        :class:`~fsigc.control.mpc.CorrectionContext` and calls the object (which counts the
        call and applies the range policy).
        """
        if (
            not self._fast
            or self.per_stage
            or type(self).__call__ is not NNModelCorrection.__call__
        ):
            return NotImplemented
        out = self._arrays_fast(R, a_ff, v, v_ref, a_prev, kappa, tau, speed, B)
        if out is None:
            return NotImplemented
        self.stats["calls"] += 1
        return out

    def compiled_kernel(self, mpc: Any) -> Any:
        """The compiled NN-to-cost kernel of this correction for ``mpc``, or ``None``.

        ``None`` when the kernel does not reproduce this correction (another depth or
        feature set, one correction per stage, a subclass with its own ``__call__``) or
        the QP (see :func:`fsigc.control.mpc_kernel.kernel_applies`).

        Returns
        -------
        fsigc.nn.compiled.NNQPKernel or None

        Raises
        ------
        fsigc.codegen.KernelError
            If the kernel applies but cannot be built or loaded.
        """
        from fsigc.control.mpc_kernel import kernel_applies
        from fsigc.nn.compiled import NNQPKernel

        if (
            not self._fast
            or self.per_stage
            or type(self).__call__ is not NNModelCorrection.__call__
            or self._one_hidden() is None
            or not kernel_applies(mpc)
        ):
            return None
        return NNQPKernel(self, mpc)

    def _shared_fast(self, ctx: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """:meth:`_arrays_fast` on a context."""
        return self._arrays_fast(
            np.asarray(ctx.R, dtype=float),
            np.asarray(ctx.a_ff, dtype=float),
            np.asarray(ctx.v, dtype=float),
            np.asarray(ctx.v_ref, dtype=float),
            np.asarray(ctx.a_prev, dtype=float),
            float(ctx.kappa[0]),
            float(ctx.tau[0]),
            float(ctx.speed[0]),
            np.asarray(ctx.nominal.B, dtype=float),
        )

    def _arrays_fast(
        self,
        R: np.ndarray,
        a_ff: np.ndarray,
        v0: np.ndarray,
        v_ref0: np.ndarray,
        a_prev: np.ndarray,
        kappa: float,
        tau: float,
        speed: float,
        B_all: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """The shared correction of a one-hidden-layer network with the default features,
        inside the box (the controller's hot path).

        The same quantities as :meth:`_general`, grouped into fewer array operations (equal
        to rounding): ``J = (W2 diag(1 - h²)) [W1_v | W1_u + W1_uprev]`` is ``[J_v | J_u]``
        directly. Returns ``None`` whenever the general path must decide (another depth,
        the operating point outside the box, anything not finite), which then repeats the
        step with every check and its named error.
        """
        net = self._one_hidden()
        if net is None:
            return None
        w1, b1, w2, b2, w_vu = net
        u0 = a_ff[0] if not any(a_prev.tolist()) else a_prev  # np.any, for a (3,) array
        R0 = R[0]
        # rows: R0^T v0, R0^T u0, the FS velocity error, the FS correction du0
        fs = np.array((v0, u0, v0 - v_ref0, u0 - a_ff[0])) @ R0
        f = np.empty(15)
        f[0:3] = fs[0]
        f[3:6] = fs[1]
        f[6:9] = fs[1]
        f[9:12] = R0[2]
        f[12] = kappa
        f[13] = tau
        f[14] = speed
        lo, hi = self._box()
        if not ((f >= lo) & (f <= hi)).all():
            return None  # out of range (or not finite): the general path applies the policy
        h = np.tanh(w1 @ f + b1)
        M = np.empty((3, 7))
        M[:, :6] = (w2 * (1.0 - h * h)) @ w_vu
        M[:, 6] = (w2 @ h + b2) - M[:, :6] @ fs[2:4].reshape(6)
        GM = (B_all if B_all.ndim == 2 else B_all[0]) @ M
        if not math.isfinite(GM.sum()):
            return None  # the general path raises naming what is not finite
        dA = np.zeros((6, 6))
        dA[:, 3:] = GM[:, :3]
        return _SharedCorrection((dA, GM[:, 3:6], GM[:, 6]), GM[3:])

    def _general(self, ctx: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        v, u, v_ref, feats = self.operating_points(ctx)
        faded = None
        if not np.all(self.model.in_range(feats, self.margin)):
            bad = sorted(
                {n for f in feats for n in self.model.out_of_range_features(f, self.margin)}
            )
            st = self.stats
            st["out_of_range"] += 1
            st["last_out_of_range"] = tuple(bad)
            counts = st["features"]
            for name in bad:
                counts[name] = counts.get(name, 0) + 1
            policy = self.on_out_of_range
            if policy == "raise":
                raise NNInputError(f"operating point outside the trained range in {bad}")
            if policy == "fade":
                faded = fade_weight(self.model, feats, self.margin, self.fade)
                st["weight_sum"] += float(faded[0][0])  # the step's (first stage's) weight
                if not np.any(faded[0] > 0.0):
                    st["refused"] += 1
                    return None
            elif policy == "nominal":
                st["refused"] += 1
                return None
            else:  # "use"
                st["weight_sum"] += 1.0
        if feats.shape[0] == 1:
            y1, jac1 = forward_with_jacobian(self.model, feats[0])
            y, jac = y1[None], jac1[None]
        else:
            y, jac = forward_with_jacobian_batch(self.model, feats)
        if faded is not None:
            # the linearisation scaled by the weight at the operating point
            w = faded[0]
            jac = w[:, None, None] * jac
            y = w[:, None] * y
        j_v = jac[:, :, self._iv]
        j_u = jac[:, :, self._iu]
        if self._ip is not None:
            j_u = j_u + jac[:, :, self._ip]
        R = np.asarray(ctx.R, dtype=float)
        a_ff = np.asarray(ctx.a_ff, dtype=float)
        B_all = np.asarray(ctx.nominal.B, dtype=float)
        n = feats.shape[0]
        Rn = R[:n]
        B = B_all if B_all.ndim == 2 else B_all[:n]
        # operating point in each stage's error coordinates, then discrete_corrections for all
        # stages at once: [ΔA_v | ΔB | d] = B_i [J_v | J_u | r - J_v e_v0 - J_u δu0]
        e_v0 = np.einsum("nji,nj->ni", Rn, v - v_ref)
        du0 = np.einsum("nji,nj->ni", Rn, u - a_ff[:n])
        M = np.empty((n, 3, 7))
        M[:, :, :3] = j_v
        M[:, :, 3:6] = j_u
        M[:, :, 6] = y - np.einsum("nij,nj->ni", j_v, e_v0) - np.einsum("nij,nj->ni", j_u, du0)
        GM = B @ M
        if not np.all(np.isfinite(GM)):
            raise NNInputError("the NN corrections are not finite")
        dA = np.zeros((n, 6, 6))
        dA[:, :, 3:] = GM[:, :, :3]
        dB = GM[:, :, 3:6]
        d = GM[:, :, 6]
        if n == 1:
            return dA[0], dB[0], d[0]
        return dA, dB, d


def format_summary(summary: dict[str, Any]) -> str:
    """One line of :meth:`NNModelCorrection.summary` for a report.

    Examples
    --------
    ``NN correction: 2000 steps, 162 outside the training box (8.1 %), 86 refused (4.3 %),
    mean weight 0.943``
    """
    calls = summary["calls"]
    if not calls:
        return "NN correction: never called"
    return (
        f"NN correction: {calls} steps, {summary['out_of_range']} outside the training box "
        f"({100 * summary['out_of_range_fraction']:.1f} %), {summary['refused']} refused "
        f"({100 * summary['refused_fraction']:.1f} %), mean weight {summary['weight_mean']:.3f}"
    )


def summary_warning(summary: dict[str, Any], threshold: float = OUT_OF_RANGE_WARNING) -> str | None:
    """A warning when more than ``threshold`` of the steps left the training box, else ``None``.

    The warning names the features that were out of range, with their step counts.
    """
    if not summary["calls"] or summary["out_of_range_fraction"] <= threshold:
        return None
    feats = ", ".join(f"{k} ({v} steps)" for k, v in summary["features"].items())
    return (
        f"the NN input left its training box on {100 * summary['out_of_range_fraction']:.1f} % "
        f"of the steps (more than {100 * threshold:g} %): the correction was faded or refused "
        f"there (policy {summary['policy']!r}); features out of range: {feats or 'none'}. "
        "Train on data covering this flight (`fsigc train`)."
    )


def make_igc_nnmpc(context: Any, **options: Any) -> Any:
    """Registry factory: the IGC-MPC with the NN model correction (IGC-NNMPC).

    Parameters
    ----------
    context : fsigc.control.registry.ControllerContext
        The loop (passed to :func:`fsigc.control.mpc.make_igc_mpc`).
    **options
        ``weights`` (path of the weights file; default
        :func:`fsigc.nn.weights.default_weights_path`), ``margin``, ``on_out_of_range``,
        ``per_stage``, ``fade`` (see :class:`NNModelCorrection`); the rest are
        :class:`fsigc.control.mpc_settings.MPCSettings` fields. ``disturbance_observer``
        defaults to 3 rad/s with ``disturbance_observer_model="corrected"``: the MPC's own
        observer measures the velocity against the NN-corrected model of each step, so it
        estimates only the residual the network does not explain (mass error, wind, ...) and
        not the one it predicts (no double compensation); where the correction is faded
        (outside its box) it measures against the same faded model the MPC predicts with.

    Returns
    -------
    fsigc.control.mpc.IGCMPCController
        Named ``"igc-nnmpc"``; its correction is ``controller.model_correction``.

    Raises
    ------
    fsigc.nn.weights.WeightsError
        If the weights file is missing or invalid.
    """
    from fsigc.control.mpc import make_igc_mpc
    from fsigc.nn.model import DEFAULT_FEATURES
    from fsigc.nn.weights import load_weights

    weights: str | os.PathLike[str] | None = options.pop("weights", None)
    nn_opts = {
        k: options.pop(k)
        for k in ("margin", "on_out_of_range", "per_stage", "fade")
        if k in options
    }
    model = load_weights(weights)
    missing = [f for f in (*STATE_FEATURES, *INPUT_FEATURES) if f not in model.feature_names]
    if missing:
        raise NNInputError(
            f"weights lack the features {missing} the correction needs "
            f"(default features: {list(DEFAULT_FEATURES)})"
        )
    # the observer against the nominal model would estimate the residual the network
    # predicts as well (compensated twice: sinusoid 0.210 m mean, 5.87 m worst max); against
    # the corrected model it takes only the remainder. 3 rad/s, the IGC-MPC's bandwidth: with
    # the trained network (4 seeds x 30 s) mismatch mean 0.427 m without the observer, 0.186 /
    # 0.120 / 0.095 m at 1 / 2 / 3 rad/s, sinusoid 0.045 m without, 0.054 m at 1, 2 and 3;
    # 10 seeds x 60 s at 3 rad/s: mismatch 0.097 m mean (0.445 m without), sinusoid 0.056 m
    # mean, 0.182 m worst max
    options.setdefault("disturbance_observer", 3.0)
    options.setdefault("disturbance_observer_model", "corrected")
    ctrl = make_igc_mpc(context, model_correction=NNModelCorrection(model, **nn_opts), **options)
    ctrl.name = "igc-nnmpc"
    return ctrl
