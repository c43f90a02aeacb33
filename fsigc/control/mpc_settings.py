"""Settings of the IGC-MPC controller, validated once at construction."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from fsigc.control.mpc_constraints import validate_force_limits

__all__ = ["MAX_KERNEL_HORIZON", "MPCSettings"]

_MODELS = ("ltv", "lti")
_DISCRETISATIONS = ("transport", "c2d")
_SOLVERS = ("daqp", "ipopt")
_KERNELS = ("auto", "compiled", "numpy")
#: Longest horizon the compiled cost kernel is built for (its code grows as N_p²).
MAX_KERNEL_HORIZON = 20
_OBSERVER_MODELS = ("corrected", "nominal")


def _weight(value: Any, n: int, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape == (n,):
        arr = np.diag(arr)
    if arr.shape != (n, n):
        raise ValueError(
            f"{name} must be {n} diagonal entries or a {n}x{n} matrix, got {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    if not np.allclose(arr, arr.T, rtol=0.0, atol=1e-12 * max(1.0, np.abs(arr).max())):
        raise ValueError(f"{name} must be symmetric")
    if np.linalg.eigvalsh(arr).min() <= 0.0:
        raise ValueError(f"{name} must be positive definite")
    return arr


@dataclass(frozen=True)
class MPCSettings:
    """Settings of :class:`fsigc.control.mpc.IGCMPCController` (unknown keywords are rejected).

    Attributes
    ----------
    dt : float
        Control and prediction step [s].
    horizon : int
        Prediction horizon :math:`N_p` [steps] (10, as in the paper; with the DARE terminal
        weight the unconstrained move is the infinite-horizon LQR move for any horizon).
    control_horizon : int
        Control horizon :math:`N_c \\le N_p`; the input is held after :math:`N_c` moves
        (holding detunes the unconstrained gain: with ``N_c < N_p`` it is no longer the LQR
        gain).
    Q : array_like
        Stage weight on the error state ``[e_p (T,N,B); e_v (T,N,B)]``: 6 diagonal entries or a
        6x6 symmetric positive-definite matrix. Stored as a (6, 6) array.
    R : array_like
        Weight on the input correction ``u`` (3 entries or 3x3, positive definite).
    tilt_max_deg : float
        Tilt limit of the specific force [deg], in (0, 90).
    specific_force_min, specific_force_max : float
        Limits on the rotor specific force [m/s²]: ``f_z >= specific_force_min`` and
        ``|f| <= specific_force_max``. The defaults suit the default vehicle (2.5 kg, 60 N):
        24 m/s² less a 10 % margin.
    g : float
        Gravitational acceleration [m/s²].
    n_azimuth, n_rings : int
        Resolution of the polyhedral inner approximation of the admissible forces.
    soft_position_bound : array_like or None
        Optional soft bounds on ``|e_p|`` per FS axis [m] (3 entries; ``inf`` for none), enforced
        with one non-negative slack on every predicted stage.
    slack_weight, slack_weight_linear : float
        Quadratic and linear penalty on the slack.
    model : {"lti", "ltv"}
        ``"lti"``: the model at the current operating point (the first stage) for the whole
        horizon, as in the paper; ``"ltv"``: one model per stage from the reference along the
        horizon (the force constraints use every stage's frame and feed-forward either way).
    discretisation : {"transport", "c2d"}
        ``"transport"``: the exact discrete model of a command held constant in the inertial
        frame, ``e_{i+1} = diag(Ω_i, Ω_i) (A_d e_i + B_d u_i)`` with ``Ω_i = R_{i+1}^T R_i``
        (:func:`fsigc.control.fs_model.transport_models`); ``"c2d"``: the zero-order-hold
        discretisation of the continuous rotating-frame model at each stage's frame rate
        (:func:`fsigc.control.fs_model.nominal_models`, a matrix exponential per new stage;
        slower, and on a loaded machine OpenBLAS threading made that call take milliseconds).
    solver : {"daqp", "ipopt"}
        ``"daqp"``: condensed QP solved by DAQP (the real-time path); ``"ipopt"``: the same
        problem as a CasADi Opti multiple-shooting NLP solved by Ipopt (the reference, the
        analogue of the paper's fmincon).
    delay_compensation : bool
        Predict the state over the commands still in the delay FIFO before optimising.
    use_disturbance_estimate : bool
        Use ``obs.extra["d"]`` (the estimator's disturbance estimate) when present (then the
        controller's own observer is not used). Off by default: in the co-simulation of the
        paper's sinusoid with the SH-RAKF (10 seeds of 20 s), feeding its raw estimate forward
        gave a mean error of 0.13 m and early transients up to 3.9 m (3 seeds above 1 m); the
        own 3 rad/s observer on the same runs 0.059 m mean, 0.19 m max.
    disturbance_feedforward : bool
        With an estimated disturbance ``obs.extra["d"]``: cancel it in the feed-forward
        (``True``) or only carry it as the model's affine term ``d_k`` (``False``).
    projection : bool
        Project the estimated position onto the path every step (diagnostics in ``stats``).
    feedforward_lead : float
        Lead [s] added to the reference feed-forward, ``a_ff = a_r + (dt/2 + lead) j_r``: the
        first-order inversion of an inner-loop (attitude) lag ``lead`` for the reference part.
    disturbance_observer : float
        Bandwidth [rad/s] of the controller's own disturbance observer, used when no
        ``obs.extra["d"]`` is used; 0 disables it. Keep it well below ``1 / (delay + inner
        lag)``: the estimate acts through the input delay and the attitude loop (on the
        co-simulation 4 rad/s was stable, 8 rad/s diverged). Default 3 rad/s.
    disturbance_observer_model : {"corrected", "nominal"}
        The model against which the own observer measures the residual. ``"corrected"``
        (default): the model the QP used at that step, nominal plus the learned correction
        ``(ΔA, ΔB, d)`` of ``model_correction`` evaluated at the measured velocity and the
        applied command, so the observer estimates only what the correction does not explain
        (a step without correction, e.g. one the NN refused, is measured against the nominal
        model). ``"nominal"``: the inertial double integrator alone (with a correction, the
        residual it predicts is then compensated twice). Without ``model_correction`` the two
        are the same.
    disturbance_filter : float
        Bandwidth [rad/s] of a first-order low-pass on ``obs.extra["d"]`` before the MPC uses
        it (keeps the disturbance feed-forward below the inner loop's bandwidth); 0 (default)
        uses the estimate as given.
    ipopt_tol : float
        Ipopt convergence tolerance of the reference solver.
    daqp_iter_limit : int
        DAQP iteration limit.
    kernel : {"auto", "compiled", "numpy"}
        How the condensed cost is built. ``"compiled"``: by a kernel generated with CasADi
        and compiled with the machine's C compiler on first use
        (:mod:`fsigc.control.mpc_kernel`, :mod:`fsigc.nn.compiled`; cached under
        ``build/kernels``), for the configurations it reproduces (``model="lti"``,
        ``discretisation="transport"``, ``control_horizon == horizon <= 20``, no soft
        bounds, DAQP, and for the IGC-NNMPC a one-hidden-layer network with the default
        features; see :meth:`compiled_kernel_obstacle`); an error naming the failed
        condition otherwise, or if it cannot be built. With the kernel, the step around it
        (delay prediction, FS error, unconstrained optimum by LAPACK's ``dposv`` and its
        force-polytope check, command) is one compiled C call as well
        (:mod:`fsigc.control.mpc_step`, which also needs scipy's ``dposv`` pointer); steps
        with active constraints or NN features outside the training box go on in numpy.
        ``"numpy"``: by numpy. ``"auto"`` (default): the compiled code where it applies and
        can be built; numpy silently where it does not apply, and with a warning if it
        cannot be built.
    """

    dt: float = 0.01
    horizon: int = 10
    control_horizon: int = 10
    Q: Any = (100.0, 100.0, 100.0, 10.0, 10.0, 10.0)
    R: Any = (1.0, 1.0, 1.0)
    tilt_max_deg: float = 60.0
    specific_force_min: float = 2.0
    specific_force_max: float = 21.6
    g: float = 9.81
    n_azimuth: int = 8
    n_rings: int = 2
    soft_position_bound: Any = None
    slack_weight: float = 1e4
    slack_weight_linear: float = 1e3
    model: str = "lti"
    discretisation: str = "transport"
    solver: str = "daqp"
    delay_compensation: bool = True
    use_disturbance_estimate: bool = False
    disturbance_feedforward: bool = True
    projection: bool = True
    feedforward_lead: float = 0.0
    disturbance_observer: float = 3.0
    disturbance_observer_model: str = "corrected"
    disturbance_filter: float = 0.0
    ipopt_tol: float = 1e-10
    daqp_iter_limit: int = 1000
    kernel: str = "auto"

    def __post_init__(self) -> None:
        if not (np.isfinite(self.dt) and self.dt > 0.0):
            raise ValueError(f"dt must be positive, got {self.dt}")
        for name in ("horizon", "control_horizon", "daqp_iter_limit"):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
            object.__setattr__(self, name, int(value))
        if self.control_horizon > self.horizon:
            raise ValueError(
                f"control_horizon ({self.control_horizon}) must not exceed horizon ({self.horizon})"
            )
        object.__setattr__(self, "Q", _weight(self.Q, 6, "Q"))
        object.__setattr__(self, "R", _weight(self.R, 3, "R"))
        if not (np.isfinite(self.tilt_max_deg) and 0.0 < self.tilt_max_deg < 90.0):
            raise ValueError(f"tilt_max_deg must be in (0, 90), got {self.tilt_max_deg}")
        validate_force_limits(
            self.tilt_max, self.specific_force_min, self.specific_force_max, self.g
        )
        if self.soft_position_bound is not None:
            b = np.asarray(self.soft_position_bound, dtype=float)
            if b.shape != (3,) or np.any(np.isnan(b)) or np.any(b <= 0.0):
                raise ValueError(
                    f"soft_position_bound must be 3 positive numbers (inf allowed), got {b}"
                )
            object.__setattr__(self, "soft_position_bound", b)
        if not (np.isfinite(self.feedforward_lead) and 0.0 <= self.feedforward_lead < 1.0):
            raise ValueError(f"feedforward_lead must be in [0, 1) s, got {self.feedforward_lead}")
        for name in ("disturbance_observer", "disturbance_filter"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be a non-negative bandwidth [rad/s], got {value}")
        for name in ("slack_weight", "slack_weight_linear", "ipopt_tol"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be positive, got {value}")
        if self.model not in _MODELS:
            raise ValueError(f"model must be one of {_MODELS}, got {self.model!r}")
        if self.discretisation not in _DISCRETISATIONS:
            raise ValueError(
                f"discretisation must be one of {_DISCRETISATIONS}, got {self.discretisation!r}"
            )
        if self.disturbance_observer_model not in _OBSERVER_MODELS:
            raise ValueError(
                f"disturbance_observer_model must be one of {_OBSERVER_MODELS}, "
                f"got {self.disturbance_observer_model!r}"
            )
        if self.kernel not in _KERNELS:
            raise ValueError(f"kernel must be one of {_KERNELS}, got {self.kernel!r}")
        if self.kernel == "compiled" and self.compiled_kernel_obstacle() is not None:
            raise ValueError(
                f"kernel='compiled' is not possible: {self.compiled_kernel_obstacle()}"
            )
        if self.solver not in _SOLVERS:
            raise ValueError(f"solver must be one of {_SOLVERS}, got {self.solver!r}")
        for name in (
            "delay_compensation",
            "use_disturbance_estimate",
            "disturbance_feedforward",
            "projection",
        ):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be a bool, got {getattr(self, name)!r}")

    def compiled_kernel_obstacle(self) -> str | None:
        """Why the compiled cost kernel does not reproduce these settings, or ``None``.

        Returns
        -------
        str or None
            The first condition that fails, named with its field.
        """
        for failed, why in (
            (self.model != "lti", f"it needs model='lti' (got {self.model!r})"),
            (
                self.discretisation != "transport",
                f"it needs discretisation='transport' (got {self.discretisation!r})",
            ),
            (
                self.control_horizon != self.horizon,
                f"it needs control_horizon == horizon (got {self.control_horizon} and "
                f"{self.horizon})",
            ),
            (
                self.horizon > MAX_KERNEL_HORIZON,
                f"it needs horizon <= {MAX_KERNEL_HORIZON} (got {self.horizon})",
            ),
            (self.soft_position_bound is not None, "it needs soft_position_bound=None"),
            (self.solver != "daqp", f"it needs solver='daqp' (got {self.solver!r})"),
        ):
            if failed:
                return why
        return None

    @property
    def tilt_max(self) -> float:
        """Tilt limit [rad]."""
        return float(np.radians(self.tilt_max_deg))

    def replace(self, **changes: Any) -> MPCSettings:
        """Return a copy with some fields changed (validated again).

        Returns
        -------
        MPCSettings
        """
        names = {f.name for f in fields(self)}
        unknown = set(changes) - names
        if unknown:
            raise TypeError(f"unknown MPCSettings field(s): {sorted(unknown)}")
        values = {name: getattr(self, name) for name in names}
        values.update(changes)
        return MPCSettings(**values)
