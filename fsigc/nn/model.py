"""The learned correction of the FS prediction model (paper eq. 5), as plain numpy data.

Parametrisation
---------------
The network does not output the entries of ΔA, ΔB and d separately. It outputs one physical
quantity, the *residual acceleration* the nominal model misses, in FS-frame components,

.. math::

    r(f) = a_{obs} - a_{nom}, \\qquad a_{nom} = u ,

where ``f`` is the feature vector (FS-frame velocity, the applied acceleration ``u`` and its
previous value, gravity direction and path geometry; see :data:`DEFAULT_FEATURES`) and ``u`` is
the acceleration command applied during the step, in FS components. Drag ``-(c1 v + c2 |v| v)/m``,
a thrust-scale error from the unknown mass, the actuator lag and a steady wind all appear in ``r``.

The corrections of eq. 4 are the affine (first-order Taylor) expansion of ``r`` about the
operating point ``f0`` (Algorithm 1 step 6: current velocity and previous input ``u_{k-1}``):

.. math::

    r \\approx r(f_0) + J_v (v - v_0) + J_u (u - u_0), \\qquad
    J_v = \\partial r / \\partial v ,\\;
    J_u = \\partial r / \\partial u + \\partial r / \\partial u_{prev} ,

so the velocity block of ΔA is ``J_v`` (drag linearisation: full 3×3, because quadratic drag
couples the axes through ``|v|``), ΔB is ``J_u`` (input-effectiveness error from mass and lag)
and d is the constant part ``r(f_0) - J_v v_0 - J_u u_0`` (wind, gravity-scale error, the
part of the drag not captured by the linear term). :func:`discrete_corrections` turns these
acceleration-level quantities into the 6-state error model's ``(ΔA, ΔB, d)`` through the
stage's nominal input matrix; :func:`step_corrections` does the whole of step 6 for
``fsigc.control.fs_model``'s error coordinates.

``J_u`` is by default the *held-command* Jacobian (the command at ``u_0`` for this step and the
previous one, ``uprev = u``): a per-stage model has no ``u_{i-1}`` state, and on the FMU the
actuator and attitude lag make the same-step derivative ``∂r/∂u`` nearly ``-I`` (the command
acts mostly one step later), which as a ΔB would cancel the input of every stage; the held
derivative is the input-effectiveness error of a command kept over consecutive steps
(``MLPModel.linearise(..., input_jacobian="step")`` gives the other one).

In closed-loop data the velocity barely leaves the reference, so ``∂r/∂v`` is weakly
determined and a free fit uses ``v`` as a proxy of the hidden lag state, returning a ΔA of the
wrong sign; training penalises ``∂r/∂v`` (``TrainConfig.jacobian_penalty``) to keep it small.

Why not learn ΔA, ΔB, d as separate outputs: the features contain ``v`` and ``u`` themselves,
so any ``ΔB u`` could equally be written into ``d(f)``; the one-step loss cannot tell them apart
and the split would be arbitrary. A single residual is identifiable from the data, and its
Jacobian is by construction the consistent linearisation (and is cheap: one extra matrix product
for a one-hidden-layer network).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "DEFAULT_FEATURES",
    "INPUT_FEATURES",
    "OUTPUT_NAMES",
    "PREV_INPUT_FEATURES",
    "STATE_FEATURES",
    "MLPModel",
    "NNInputError",
    "StepCorrection",
    "discrete_corrections",
    "fade_weight",
    "features_at",
    "step_corrections",
]

#: FS-frame velocity components [m/s]: the state entries the Jacobian ΔA is taken against.
STATE_FEATURES: tuple[str, ...] = ("v_T", "v_N", "v_B")
#: FS components of the acceleration command applied during the step [m/s²] (ΔB columns).
INPUT_FEATURES: tuple[str, ...] = ("u_T", "u_N", "u_B")
#: FS components of the command applied one step earlier [m/s²].
PREV_INPUT_FEATURES: tuple[str, ...] = ("uprev_T", "uprev_N", "uprev_B")
#: Default feature vector, in order. ``up_*`` are the FS components of the inertial vertical
#: e_z (a thrust-scale error acts along the specific force, which contains ``g e_z``);
#: ``uprev_*`` the command applied one step earlier (actuator lag); ``kappa``, ``tau`` the
#: path curvature and torsion [1/m]; ``speed`` the reference speed [m/s].
DEFAULT_FEATURES: tuple[str, ...] = (
    *STATE_FEATURES,
    *INPUT_FEATURES,
    *PREV_INPUT_FEATURES,
    "up_T",
    "up_N",
    "up_B",
    "kappa",
    "tau",
    "speed",
)
#: The network's outputs: residual acceleration in FS components [m/s²].
OUTPUT_NAMES: tuple[str, ...] = ("r_T", "r_N", "r_B")

ACTIVATIONS = ("tanh",)


def _frozen(value: Any) -> np.ndarray:
    arr = np.array(value, dtype=float)
    arr.setflags(write=False)
    return arr


class NNInputError(ValueError):
    """A feature vector (or the network's output for it) is malformed or not finite."""


@dataclass
class MLPModel:
    """A trained MLP with its scaling, feature names and training box.

    The network maps standardised features ``z = (f - in_mean) / in_std`` through
    ``len(weights) - 1`` tanh hidden layers and a linear output layer to standardised
    outputs ``y``; the physical output is ``out_mean + out_std * y``.

    Attributes
    ----------
    weights : sequence of numpy.ndarray
        Layer matrices, ``weights[i]`` of shape (n_{i+1}, n_i) (torch's ``Linear`` layout).
        Stored as a tuple of read-only copies (as are all arrays of the model): assign a new
        value to change one.
    biases : sequence of numpy.ndarray
        Layer biases, ``biases[i]`` of shape (n_{i+1},).
    in_mean, in_std : numpy.ndarray
        Feature standardisation, shape (n_features,); ``in_std > 0``.
    out_mean, out_std : numpy.ndarray
        Output de-standardisation, shape (n_outputs,); ``out_std > 0``.
    box_lo, box_hi : numpy.ndarray
        Smallest and largest value of each feature seen in training (the trained range).
    feature_names : tuple of str
        Name of each feature, in order.
    output_names : tuple of str
        Name of each output, in order.
    activation : str
        Hidden-layer activation; only ``"tanh"``.
    report : dict
        The training report (JSON-compatible), empty if unknown.
    """

    weights: Sequence[np.ndarray]
    biases: Sequence[np.ndarray]
    in_mean: np.ndarray
    in_std: np.ndarray
    out_mean: np.ndarray
    out_std: np.ndarray
    box_lo: np.ndarray
    box_hi: np.ndarray
    feature_names: tuple[str, ...] = DEFAULT_FEATURES
    output_names: tuple[str, ...] = OUTPUT_NAMES
    activation: str = "tanh"
    report: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.weights = tuple(_frozen(w) for w in self.weights)
        self.biases = tuple(_frozen(b) for b in self.biases)
        for name in ("in_mean", "in_std", "out_mean", "out_std", "box_lo", "box_hi"):
            setattr(self, name, _frozen(getattr(self, name)))
        self.feature_names = tuple(self.feature_names)
        self.output_names = tuple(self.output_names)
        self.validate()

    def __setattr__(self, name: str, value: Any) -> None:
        # arrays are stored read-only and layers as tuples, so replacing an attribute is the
        # only way to change the network: it drops the folded layers cached by inference
        if name in ("weights", "biases"):
            value = tuple(_frozen(v) for v in value)
        elif name in ("in_mean", "in_std", "out_mean", "out_std", "box_lo", "box_hi"):
            value = _frozen(value)
        self.__dict__.pop("_folded_cache", None)
        self.__dict__.pop("_lin_index", None)
        self.__dict__.pop("_box_cache", None)
        self.__dict__.pop("_one_hidden_cache", None)
        object.__setattr__(self, name, value)

    # -- structure -------------------------------------------------------------------------

    @property
    def layer_sizes(self) -> tuple[int, ...]:
        """Widths from input to output, e.g. ``(15, 20, 3)``."""
        return (self.weights[0].shape[1], *(w.shape[0] for w in self.weights))

    @property
    def n_features(self) -> int:
        """Number of input features."""
        return self.layer_sizes[0]

    @property
    def n_outputs(self) -> int:
        """Number of outputs."""
        return self.layer_sizes[-1]

    def validate(self) -> None:
        """Check shapes, names, finiteness and scaling; raise ``ValueError`` naming the field."""
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {ACTIVATIONS}, got {self.activation!r}")
        if len(self.weights) == 0 or len(self.weights) != len(self.biases):
            raise ValueError(
                f"weights and biases must be non-empty lists of equal length, got "
                f"{len(self.weights)} and {len(self.biases)}"
            )
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            if w.ndim != 2:
                raise ValueError(f"weights[{i}] must be 2-D, got shape {w.shape}")
            if b.shape != (w.shape[0],):
                raise ValueError(f"biases[{i}] must have shape ({w.shape[0]},), got {b.shape}")
            if i > 0 and w.shape[1] != self.weights[i - 1].shape[0]:
                raise ValueError(
                    f"weights[{i}] has {w.shape[1]} inputs but layer {i - 1} has "
                    f"{self.weights[i - 1].shape[0]} outputs"
                )
            for name, arr in ((f"weights[{i}]", w), (f"biases[{i}]", b)):
                if not np.all(np.isfinite(arr)):
                    raise ValueError(f"{name} contains non-finite values")
        nf, no = self.n_features, self.n_outputs
        for name, n in (
            ("in_mean", nf),
            ("in_std", nf),
            ("box_lo", nf),
            ("box_hi", nf),
            ("out_mean", no),
            ("out_std", no),
        ):
            arr = getattr(self, name)
            if arr.shape != (n,):
                raise ValueError(f"{name} must have shape ({n},), got {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} contains non-finite values")
        for name in ("in_std", "out_std"):
            if np.any(getattr(self, name) <= 0.0):
                raise ValueError(f"{name} must be positive")
        if np.any(self.box_lo > self.box_hi):
            raise ValueError("box_lo must not exceed box_hi")
        if len(self.feature_names) != nf or len(set(self.feature_names)) != nf:
            raise ValueError(
                f"feature_names must be {nf} distinct names, got {list(self.feature_names)}"
            )
        if len(self.output_names) != no or len(set(self.output_names)) != no:
            raise ValueError(
                f"output_names must be {no} distinct names, got {list(self.output_names)}"
            )

    def feature_index(self, names: Sequence[str]) -> np.ndarray:
        """Return the positions of ``names`` in the feature vector (``KeyError`` if absent)."""
        missing = [n for n in names if n not in self.feature_names]
        if missing:
            raise KeyError(f"features {missing} are not inputs of this model")
        return np.array([self.feature_names.index(n) for n in names], dtype=int)

    # -- evaluation (numpy, see fsigc.nn.inference) ----------------------------------------

    def predict(self, features: np.ndarray) -> np.ndarray:
        """Residual acceleration for ``features`` of shape (n_features,) or (n, n_features)."""
        from fsigc.nn.inference import forward

        return forward(self, features)

    def predict_with_jacobian(self, features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Output (n_outputs,) and its Jacobian (n_outputs, n_features) at one feature vector."""
        from fsigc.nn.inference import forward_with_jacobian

        return forward_with_jacobian(self, features)

    def linearise(
        self, features: np.ndarray, input_jacobian: str = "held"
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Residual ``r`` and its Jacobians ``J_v`` (w.r.t. v_T..v_B) and ``J_u``.

        Parameters
        ----------
        features : numpy.ndarray
            One feature vector, shape (n_features,), the operating point.
        input_jacobian : {"held", "step"}
            ``"step"``: ``J_u = ∂r/∂u`` (u_T..u_B), the effect of the command on the
            acceleration of the same step only. ``"held"``: ``∂r/∂u + ∂r/∂u_prev``, the
            effect of a command held over consecutive steps (what a per-stage prediction
            model needs, since there ``u_{i-1}`` is not a state); the same as ``"step"`` for
            a model without the ``uprev_*`` features. See the package notes.

        Returns
        -------
        r : numpy.ndarray
            Residual acceleration, shape (3,) [m/s²].
        J_v : numpy.ndarray
            ``∂r/∂v``, shape (3, 3) [1/s].
        J_u : numpy.ndarray
            Shape (3, 3) [-].
        """
        if input_jacobian not in ("held", "step"):
            raise ValueError(f"input_jacobian must be 'held' or 'step', got {input_jacobian!r}")
        r, jac = self.predict_with_jacobian(features)
        idx = self.__dict__.get("_lin_index")
        if idx is None:
            prev = PREV_INPUT_FEATURES
            idx = (
                self.feature_index(STATE_FEATURES),
                self.feature_index(INPUT_FEATURES),
                self.feature_index(prev) if set(prev) <= set(self.feature_names) else None,
            )
            self.__dict__["_lin_index"] = idx
        j_u = jac[:, idx[1]]
        if input_jacobian == "held" and idx[2] is not None:
            j_u = j_u + jac[:, idx[2]]
        return r, jac[:, idx[0]], j_u

    def in_range(self, features: np.ndarray, margin: float = 0.0) -> bool | np.ndarray:
        """Whether features lie inside the training box, widened by ``margin`` of its width.

        Parameters
        ----------
        features : numpy.ndarray
            Shape (n_features,) or (n, n_features).
        margin : float
            Relative widening of each feature's ``[box_lo, box_hi]`` interval (0.1 = 10 % of
            the width on each side); must be non-negative.

        Returns
        -------
        bool or numpy.ndarray
            One bool for a single vector, a bool array of shape (n,) for a batch. Non-finite
            features are out of range.
        """
        if not (np.isfinite(margin) and margin >= 0.0):
            raise ValueError(f"margin must be a finite non-negative number, got {margin}")
        f = np.asarray(features, dtype=float)
        if f.shape[-1:] != (self.n_features,) or f.ndim not in (1, 2):
            raise NNInputError(
                f"features must have shape ({self.n_features},) or (n, {self.n_features}), "
                f"got {f.shape}"
            )
        width = self.box_hi - self.box_lo
        lo, hi = self.box_lo - margin * width, self.box_hi + margin * width
        inside = np.all((f >= lo) & (f <= hi), axis=-1)
        return bool(inside) if f.ndim == 1 else inside

    def out_of_range_features(self, features: np.ndarray, margin: float = 0.0) -> list[str]:
        """Names of the features of one vector that lie outside the (widened) training box."""
        f = np.asarray(features, dtype=float)
        if f.shape != (self.n_features,):
            raise NNInputError(f"features must have shape ({self.n_features},), got {f.shape}")
        width = self.box_hi - self.box_lo
        bad = ~((f >= self.box_lo - margin * width) & (f <= self.box_hi + margin * width))
        return [n for n, b in zip(self.feature_names, bad, strict=True) if b]


def _smoothstep_down(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``phi(s) = 1 - 3 s^2 + 2 s^3`` on [0, 1] (1 below, 0 above) and its derivative.

    ``phi'`` vanishes at both ends, so a weight built from it is C¹ across the band's edges.
    """
    s = np.clip(s, 0.0, 1.0)
    return 1.0 - s * s * (3.0 - 2.0 * s), 6.0 * s * (s - 1.0)


def fade_weight(
    model: MLPModel, features: np.ndarray, margin: float, fade: float
) -> tuple[np.ndarray, np.ndarray]:
    """Weight in [0, 1] of the correction at ``features`` and its gradient (C¹).

    Inside the training box widened by ``margin`` (share of each feature's width, as
    :meth:`MLPModel.in_range`) the weight is 1; beyond it, each feature ``j`` whose value lies
    a distance ``x_j`` outside contributes the factor ``phi(x_j / b_j)``, with ``b_j`` the fade
    band (``fade`` times the feature's width, its training standard deviation for a feature of
    zero width) and ``phi`` the cubic smoothstep from 1 to 0; the weight is the product of
    the factors. So the weight reaches 0 a band beyond the widened box, continuously and with
    a continuous derivative: a correction scaled by it has no jump anywhere.

    Parameters
    ----------
    model : MLPModel
        The network (its box, widths and ``in_std``).
    features : numpy.ndarray
        Shape (n, n_features); a row with a non-finite entry has weight 0.
    margin : float
        Widening of the box where the weight is 1 (non-negative).
    fade : float
        Width of the band where it falls to 0, as a share of each feature's width (positive).

    Returns
    -------
    w : numpy.ndarray
        Shape (n,).
    dw_df : numpy.ndarray
        ``∂w/∂f``, shape (n, n_features) (zero where ``w`` is 0 or 1).
    """
    if not (math.isfinite(margin) and margin >= 0.0):
        raise ValueError(f"margin must be a finite non-negative number, got {margin}")
    if not (math.isfinite(fade) and fade > 0.0):
        raise ValueError(f"fade must be a finite positive number, got {fade}")
    f = np.asarray(features, dtype=float)
    if f.ndim != 2 or f.shape[1] != model.n_features:
        raise NNInputError(f"features must have shape (n, {model.n_features}), got {f.shape}")
    width = model.box_hi - model.box_lo
    lo = model.box_lo - margin * width
    hi = model.box_hi + margin * width
    band = fade * np.where(width > 0.0, width, model.in_std)
    finite = np.isfinite(f).all(axis=1)
    f = np.where(np.isfinite(f), f, 0.0)
    below, above = lo - f, f - hi
    side = np.where(above > 0.0, 1.0, np.where(below > 0.0, -1.0, 0.0))
    phi, dphi = _smoothstep_down(np.maximum(np.maximum(below, above), 0.0) / band)
    w = np.prod(phi, axis=1) * finite
    # d w / d f_j = phi_j' (d s_j / d f_j) prod_{i != j} phi_i; where w > 0 every phi_i > 0
    safe = np.where(phi > 0.0, phi, 1.0)
    dw = np.where(w[:, None] > 0.0, w[:, None] * dphi * side / (band * safe), 0.0)
    return w, dw


def _columns(
    R: np.ndarray, v: np.ndarray, u_app: np.ndarray, u_prev: np.ndarray, geo: dict[str, Any]
) -> dict[str, np.ndarray]:
    """Every known feature column for frames R (n, 3, 3) and inertial vectors (n, 3)."""
    v_fs = np.einsum("nji,nj->ni", R, v)
    u_fs = np.einsum("nji,nj->ni", R, u_app)
    up_fs = np.einsum("nji,nj->ni", R, u_prev)
    z_fs = R[:, 2, :]  # R^T e_z: the third row of R
    cols: dict[str, np.ndarray] = {}
    for j, ax in enumerate("TNB"):
        cols[f"v_{ax}"] = v_fs[:, j]
        cols[f"u_{ax}"] = u_fs[:, j]
        cols[f"uprev_{ax}"] = up_fs[:, j]
        cols[f"up_{ax}"] = z_fs[:, j]
    for name in ("kappa", "tau", "speed"):
        cols[name] = np.asarray(geo[name], dtype=float)
    cols["speed_abs"] = np.linalg.norm(v, axis=1)
    return cols


def features_at(
    sample: Any,
    v: np.ndarray,
    u: np.ndarray,
    u_prev: np.ndarray,
    feature_names: Sequence[str] = DEFAULT_FEATURES,
) -> np.ndarray:
    """The feature vector at one control step, as the controller forms it.

    Parameters
    ----------
    sample : fsigc.paths.RefSample
        The reference at the step (frame ``R``, ``kappa``, ``tau``, ``speed``).
    v : numpy.ndarray
        Inertial velocity [m/s], shape (3,).
    u : numpy.ndarray
        Inertial acceleration command about which to linearise (Algorithm 1: the previous
        one, ``u_{k-1}``) [m/s²], shape (3,).
    u_prev : numpy.ndarray
        The command applied one step before ``u`` [m/s²], shape (3,).
    feature_names : sequence of str
        Which features, in order (those of the model).

    Returns
    -------
    numpy.ndarray
        Shape (len(feature_names),).
    """
    if tuple(feature_names) == DEFAULT_FEATURES:
        # the controller's per-step path: the same columns as _columns, without the batching
        Rt = np.asarray(sample.R, dtype=float).T
        vecs = [Rt @ np.asarray(x, dtype=float) for x in (v, u, u_prev)]
        geo1 = [float(sample.kappa), float(sample.tau), float(sample.speed)]
        return np.concatenate([*vecs, Rt[:, 2], geo1])
    R = np.asarray(sample.R, dtype=float)[None]
    geo = {k: np.array([float(getattr(sample, k))]) for k in ("kappa", "tau", "speed")}
    arrs = [np.asarray(x, dtype=float).reshape(1, 3) for x in (v, u, u_prev)]
    cols = _columns(R, *arrs, geo)
    return _select(cols, feature_names)[0]


def _select(cols: dict[str, np.ndarray], names: Sequence[str]) -> np.ndarray:
    unknown = [n for n in names if n not in cols]
    if unknown:
        raise ValueError(f"feature_names has unknown features {unknown}; known: {sorted(cols)}")
    return np.column_stack([cols[n] for n in names])


@functools.lru_cache(maxsize=16)
def _zoh_input(dt: float) -> np.ndarray:
    G = np.vstack([0.5 * dt * dt * np.eye(3), dt * np.eye(3)])
    G.setflags(write=False)
    return G


def discrete_corrections(
    r: np.ndarray,
    J_v: np.ndarray,
    J_u: np.ndarray,
    v_lin: np.ndarray,
    u_lin: np.ndarray,
    dt: float,
    B_nom: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Corrections (ΔA, ΔB, d) of the 6-state FS error model from a linearised residual.

    The residual acceleration ``r + J_v (v - v_lin) + J_u (u - u_lin)`` is an extra FS
    acceleration held over the step, so it enters the discrete model exactly as the input
    does, through the stage's nominal input matrix ``G`` (``B_nom``; by default the
    zero-order-hold double integrator ``[dt²/2 I; dt I]``; pass the ``B`` of
    ``fsigc.control.fs_model.nominal_model`` or ``transport_models`` to include the frame
    rotation over the step):

    .. math::

        ΔA = G J_v [0\\; I], \\quad ΔB = G J_u, \\quad
        d = G (r - J_v v_{lin} - J_u u_{lin}) ,

    valid when the model's velocity state is the FS velocity ``v`` and its input the applied
    FS acceleration ``u``. A model whose state is the velocity *error* ``e_v = v - v_ref`` and
    whose input is a correction ``δu = u - a_ff`` gets the same ΔA, ΔB and
    ``d + G (J_v v_ref + J_u a_ff)`` (pass ``v_lin - v_ref``, ``u_lin - a_ff``).

    Parameters
    ----------
    r : numpy.ndarray
        Residual acceleration at the operating point, shape (3,).
    J_v, J_u : numpy.ndarray
        Its Jacobians w.r.t. velocity and input, shape (3, 3).
    v_lin, u_lin : numpy.ndarray
        Velocity and input at the operating point, shape (3,), in the model's coordinates.
    dt : float
        Step [s], positive (used when ``B_nom`` is omitted).
    B_nom : numpy.ndarray, optional
        The nominal discrete input matrix of the stage, shape (6, 3).

    Returns
    -------
    dA : numpy.ndarray
        Shape (6, 6), non-zero only in the velocity columns.
    dB : numpy.ndarray
        Shape (6, 3).
    d : numpy.ndarray
        Shape (6,).
    """
    named = (("r", r, (3,)), ("J_v", J_v, (3, 3)), ("J_u", J_u, (3, 3)))
    named += (("v_lin", v_lin, (3,)), ("u_lin", u_lin, (3,)))
    arrs = [np.asarray(val, dtype=float) for _, val, _ in named]
    for (name, _, shape), a in zip(named, arrs, strict=True):
        if a.shape != shape:
            raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    r_, jv, ju, v0, u0 = arrs
    if B_nom is None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be a positive finite number, got {dt}")
        G = _zoh_input(float(dt))
    else:
        G = np.asarray(B_nom, dtype=float)
        if G.shape != (6, 3):
            raise ValueError(f"B_nom must be a finite (6, 3) matrix, got shape {G.shape}")
    M = np.empty((3, 7))
    M[:, :3] = jv
    M[:, 3:6] = ju
    M[:, 6] = r_ - jv @ v0 - ju @ u0
    GM = G @ M
    dA = np.zeros((6, 6))
    dA[:, 3:] = GM[:, :3]
    dB = GM[:, 3:6]
    d = GM[:, 6]
    # a non-finite input makes some output non-finite; only then look for the culprit
    if not math.isfinite(GM.sum()):
        for (name, _, _), a in (*zip(named, arrs, strict=True), (("B_nom", None, None), G)):
            if not np.all(np.isfinite(a)):
                raise ValueError(f"{name} must be finite")
        raise ValueError("the corrections overflow (inputs too large)")
    return dA, dB, d


@dataclass(frozen=True)
class StepCorrection:
    """The NN's corrections of the FS error model at one control step.

    Attributes
    ----------
    dA : numpy.ndarray
        ΔA, shape (6, 6).
    dB : numpy.ndarray
        ΔB, shape (6, 3).
    d : numpy.ndarray
        d, shape (6,).
    features : numpy.ndarray
        The feature vector the network was evaluated at.
    in_range : bool
        Whether ``features`` lie in the (widened) training box.
    out_of_range : tuple of str
        Names of the features outside it.
    weight : float
        The fade weight applied to the correction (1 without ``fade``; see
        :func:`fade_weight`).
    """

    dA: np.ndarray
    dB: np.ndarray
    d: np.ndarray
    features: np.ndarray
    in_range: bool
    out_of_range: tuple[str, ...]
    weight: float = 1.0


def step_corrections(
    model: MLPModel,
    sample: Any,
    v: np.ndarray,
    u_lin: np.ndarray,
    a_ff: np.ndarray,
    dt: float,
    *,
    B_nom: np.ndarray | None = None,
    margin: float = 0.0,
    mode: str = "held",
    u_lin_prev: np.ndarray | None = None,
    fade: float | None = None,
) -> StepCorrection:
    """Algorithm 1 step 6 for the error model of ``fsigc.control.fs_model``.

    The error state is ``e = [R^T (p - r); R^T (v - v_r)]`` and the input the correction
    ``δu`` of ``a_des = a_ff + R δu``. The network is linearised at the current velocity and
    the last command ``u_lin`` (inertial; normally ``u_{k-1}``); in error coordinates the
    operating point is ``e_v0 = R^T (v - v_r)``, ``δu0 = R^T (u_lin - a_ff)``, and
    :func:`discrete_corrections` gives the matrices.

    Parameters
    ----------
    model : MLPModel
        The trained network (default features).
    sample : fsigc.paths.RefSample
        Reference at the step (``R``, ``v``, ``kappa``, ``tau``, ``speed``).
    v : numpy.ndarray
        Inertial velocity (estimate) [m/s], shape (3,).
    u_lin : numpy.ndarray
        Inertial command about which to linearise [m/s²], shape (3,).
    a_ff : numpy.ndarray
        Inertial feed-forward of the stage [m/s²], shape (3,).
    dt : float
        Control period [s].
    B_nom : numpy.ndarray, optional
        The stage's nominal input matrix (see :func:`discrete_corrections`).
    margin : float
        Widening of the training box for the range check (see :meth:`MLPModel.in_range`).
    mode : {"held", "step"}
        ``"held"`` (default, for every stage of a horizon): the operating point is the command
        ``u_lin`` held (``uprev = u_lin``) and ``ΔB`` uses the held-command Jacobian
        ``∂r/∂u + ∂r/∂u_prev``. ``"step"``: the exact one-step linearisation with the
        previous command ``u_lin_prev`` (required) and ``ΔB`` from ``∂r/∂u`` alone; on the
        FMU the actuator and attitude lag make that ``ΔB`` cancel most of ``B`` (the command
        acts mostly one step later), so it suits a one-step prediction, not a horizon.
    u_lin_prev : numpy.ndarray, optional
        The command before ``u_lin`` (``mode="step"`` only).
    fade : float, optional
        Scale the linearisation by the weight ``w`` of :func:`fade_weight` at the operating
        point (band ``fade``, weight 1 inside the box widened by ``margin``), as the
        IGC-NNMPC's default correction does: ``(w r, w J_v, w J_u)``. Without it, the plain
        network.

    Returns
    -------
    StepCorrection
        The corrections are computed even out of range; the caller decides what to do.
    """
    if mode == "held":
        if u_lin_prev is not None:
            raise ValueError("u_lin_prev is only used with mode='step'")
        u_prev = u_lin
    elif mode == "step":
        if u_lin_prev is None:
            raise ValueError("mode='step' needs u_lin_prev")
        u_prev = u_lin_prev
    else:
        raise ValueError(f"mode must be 'held' or 'step', got {mode!r}")
    f = features_at(sample, v, u_lin, u_prev, model.feature_names)
    r, j_v, j_u = model.linearise(f, input_jacobian=mode)
    weight = 1.0
    if fade is not None:
        weight = float(fade_weight(model, f[None], margin, fade)[0][0])
        r, j_v, j_u = weight * r, weight * j_v, weight * j_u
    R = np.asarray(sample.R, dtype=float)
    e_v0 = R.T @ (np.asarray(v, dtype=float) - np.asarray(sample.v, dtype=float))
    du0 = R.T @ (np.asarray(u_lin, dtype=float) - np.asarray(a_ff, dtype=float))
    dA, dB, d = discrete_corrections(r, j_v, j_u, e_v0, du0, dt, B_nom)
    bad = tuple(model.out_of_range_features(f, margin))
    return StepCorrection(dA, dB, d, f, not bad, bad, weight)
