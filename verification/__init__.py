"""verification: closed-loop stability certificates of the fsigc controllers, built on ``lmi``.

* :mod:`verification.linear` — the IGC-(NN)MPC and PID loops linearised at a frozen operating
  point: lifted delay-free form (:func:`lifted_loop`) and delay form for a delay mismatch
  (:func:`delay_form`), from the controller as built (:func:`loop_model`,
  :func:`pid_loop_model`); the PIDs' feed-forward deficit and its computed response.
* :mod:`verification.bounds` — scenario bounds (Campi & Garatti), Gaussian norm quantiles,
  LipSDP-neuron and spectral-norm Lipschitz bounds of the MLP, covering radius.
* :mod:`verification.monitor` — the share of steps where the linear law applies (MPC
  constraints, :class:`LinearityMonitor`; PID clamps, :class:`PIDLinearityMonitor`), a
  controller tuned for a fixed delay (:class:`AssumedDelayController`), the per-step record
  of the MPC's learned correction (:class:`CorrectionRecorder`).
* :mod:`verification.lyapunov` — V and ΔV along simulated runs (paper Fig. 3).
* :mod:`verification.certify` — :func:`certify_loop`, the whole certificate (``fsigc certify``).
* :mod:`verification.summary_check` — ``summary.json`` against its certificates;
  :mod:`verification.loop_check` — a certification against the loop re-derived from the
  controller and scenario it names (:func:`check_loop`; :func:`check_data` re-runs the data
  runs) (``fsigc verify``).

``fsigc``'s core never imports this package; only ``fsigc.cli.certify`` does.
"""

from verification.bounds import (
    ScenarioBound,
    covering_radius,
    gaussian_norm_quantile,
    lipschitz_lipsdp,
    lipschitz_spectral,
    scenario_bound,
    scenario_sample_count,
)
from verification.certify import LoopCertificate, build_controller, certify_loop
from verification.errors import (
    InsufficientDataError,
    MissingWeightsError,
    NoLinearFormError,
    OperatingPointError,
    VerificationInputError,
)
from verification.linear import (
    LiftedLoop,
    LoopModel,
    PIDLoopModel,
    delay_form,
    deterministic_response,
    feedforward_deficit,
    lifted_loop,
    loop_model,
    pid_loop_model,
)
from verification.loop_check import LoopMismatchError, check_data, check_loop
from verification.lyapunov import lifted_states, lyapunov_trace, pid_lifted_states, plot_traces
from verification.monitor import (
    AssumedDelayController,
    CorrectionRecorder,
    LinearityMonitor,
    PIDLinearityMonitor,
    make_monitor,
)

__all__ = [
    "AssumedDelayController",
    "CorrectionRecorder",
    "InsufficientDataError",
    "LiftedLoop",
    "LinearityMonitor",
    "LoopCertificate",
    "LoopMismatchError",
    "LoopModel",
    "MissingWeightsError",
    "NoLinearFormError",
    "OperatingPointError",
    "PIDLinearityMonitor",
    "PIDLoopModel",
    "ScenarioBound",
    "VerificationInputError",
    "build_controller",
    "certify_loop",
    "check_data",
    "check_loop",
    "covering_radius",
    "delay_form",
    "deterministic_response",
    "feedforward_deficit",
    "gaussian_norm_quantile",
    "lifted_loop",
    "lifted_states",
    "lipschitz_lipsdp",
    "lipschitz_spectral",
    "loop_model",
    "lyapunov_trace",
    "make_monitor",
    "pid_lifted_states",
    "pid_loop_model",
    "plot_traces",
    "scenario_bound",
    "scenario_sample_count",
]
