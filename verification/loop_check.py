"""Check a certification against the loop re-derived from the controller and scenario it names.

:mod:`verification.summary_check` ties ``summary.json`` to ``certificate.json``, and
``fsigc-lmi check`` re-derives every certificate from its own matrices; neither knows which
loop the matrices should be, so a file rewritten consistently (the digests are unkeyed) could
certify another loop, or sum fewer input channels than the loop has. :func:`check_loop`
rebuilds the loop from ``inputs`` (controller, options, period, delay, gain scale, scenario,
data duration; the NN weights file by its SHA-256) exactly as :func:`verification.certify.
certify_loop` builds it, and requires:

* **models**: each recorded linear model (``inputs.models``: gain, frame rotation, the NN's
  ΔA, ΔB, observer, settings) is the re-derived one, at the re-derived operating points;
* **stability**: the first certificates are the stability LMIs of those lifted loops (their
  ``A`` is the lifted ``F``); the delay-mismatch certificate, if any, is that of the
  re-derived delay form, over the interval ``max_delay.lmi_steps`` states;
* **channels**: every ``sum`` the summary names (split and peak, headline and per axis)
  covers every input channel of the loop at the most turning operating point: the
  acceleration input ``E_w`` (weight ``w_bar_det`` / ``w_bar_acc``), the estimation error
  ``E_eta`` (``eta_bar``) and, in the split bound, the process noise through ``E_w`` (a
  Gaussian certificate of standard deviation ``noise_acc`` at probability
  ``noise_probability``). A term counts for a channel only if its certificate's system has
  the loop's impulse response from that channel to ``e_p`` (the Markov parameters
  ``C F^j E``, compared over enough steps to fix the transfer function: certify stores a
  reduced realisation, possibly one axis of three, possibly with extra helper inputs), and
  only for the output it bounds (``||e_p||`` for the headline, row ``i`` for axis ``i``);
  its input bound is the term's weight times the certificate's own scale (the ellipsoid's
  ``w_bar`` unless per unit, the Gaussian's ``sigma``). The PID's feed-forward deficit is
  re-derived too: its computed response (inertial PID) must be an offset of the sum, its
  maximum (PID+FS) part of ``w_bar_det``;
* **linearity** (:func:`check_linearity`): the monitor's counts (steps, steps with the linear
  law, solver failures) are consistent with each other, with the fraction stated and with
  the data runs (one step per control period of every run).

What stays an assumption: the data-based bounds ``w_bar`` and ``eta_bar`` and the counts
themselves, which only re-running the data co-simulations re-derives.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from verification.summary_check import SummaryMismatchError

__all__ = [
    "LoopMismatchError",
    "RederivedLoop",
    "check_data",
    "check_linearity",
    "check_loop",
    "rederive",
]

#: Relative tolerance of a re-derived matrix against a recorded one (same code, other BLAS).
MATRIX_RTOL = 1e-9
#: Relative tolerance of a certificate's impulse response against the loop's (certify's
#: reduction drops directions below 1e-9 of the largest singular value).
MARKOV_RTOL = 1e-7
#: Relative slack of a term's input bound below the stated assumption (rounding of a copy).
WEIGHT_RTOL = 1e-12


class LoopMismatchError(SummaryMismatchError):
    """The certification does not belong to the loop its inputs name, or leaves part of it out
    (field: the summary or certificate field that differs)."""


@dataclass
class RederivedLoop:
    """The loop of a certification rebuilt from its inputs.

    Attributes
    ----------
    controller : Any
        The controller as built.
    reference : Any
        The scenario's reference.
    context : Any
        ``ControllerContext`` (period, nominal delay).
    models : list
        The linear models at the operating points (straightest, most turning).
    operating_times : list of float
        Times of the operating points [s].
    what : str
        ``"<controller> on <scenario>"``, for messages.
    gain_scale : float
        The what-if factor on the first-move gain.
    options : dict
        The controller options the loop was built with (the weights file's path included).
    """

    controller: Any
    reference: Any
    context: Any
    models: list[Any]
    operating_times: list[float]
    what: str
    gain_scale: float = 1.0
    options: dict[str, Any] = dataclasses.field(default_factory=dict)


def _field(inputs: Any, path: str) -> Any:
    """``inputs`` at a dotted path, or a named error (field ``inputs.<path>``)."""
    node = inputs
    for key in path.split("."):
        if not isinstance(node, dict) or key not in node:
            raise LoopMismatchError(
                f"inputs.{path}", "missing: the loop cannot be re-derived without it"
            )
        node = node[key]
    return node


def _number(doc: Any, path: str, base: str = "inputs") -> float:
    """A finite number of ``doc`` at a dotted path (field ``<base>.<path>``)."""
    node = doc
    for key in path.split("."):
        if not isinstance(node, dict) or key not in node:
            raise LoopMismatchError(f"{base}.{path}", "missing")
        node = node[key]
    if isinstance(node, bool) or not isinstance(node, int | float) or not math.isfinite(node):
        raise LoopMismatchError(f"{base}.{path}", f"expected a finite number, got {node!r}")
    return float(node)


def _weights_path(inputs: dict[str, Any], options: dict[str, Any]) -> str:
    """The weights file with the recorded digest (the options' path, else the recorded one)."""
    from fsigc.nn.weights import default_weights_path

    rec = _field(inputs, "weights")
    want = rec.get("sha256") if isinstance(rec, dict) else None
    if not isinstance(want, str):
        raise LoopMismatchError("inputs.weights.sha256", "missing")
    seen = []
    for cand in dict.fromkeys([str(options.get("weights") or default_weights_path()),
                               str(rec.get("path", ""))]):  # fmt: skip
        p = Path(cand)
        if not cand or not p.is_file():
            continue
        digest = hashlib.sha256(p.read_bytes()).hexdigest()
        if digest == want:
            return str(p)
        seen.append(f"{p} has SHA-256 {digest[:16]}...")
    if seen:
        raise LoopMismatchError(
            "inputs.weights.sha256",
            f"the loop was certified with weights {want[:16]}..., but {'; '.join(seen)}",
        )
    raise LoopMismatchError(
        "inputs.weights",
        f"no weights file with SHA-256 {want[:16]}... at {rec.get('path')!r} or the default "
        "path (set FSIGC_NN_WEIGHTS): the loop cannot be re-derived",
    )


def rederive(inputs: dict[str, Any]) -> RederivedLoop:
    """Rebuild the loop a certification names, as :func:`~verification.certify.certify_loop`.

    Parameters
    ----------
    inputs : dict
        The summary's ``inputs`` (controller, scenario, options, dt, delay, gain_scale,
        data.duration; ``weights`` for the IGC-NNMPC).

    Returns
    -------
    RederivedLoop

    Raises
    ------
    LoopMismatchError
        A missing input, a weights file that is absent or not the certified one, or a
        controller / scenario that cannot be built (the message says why).
    """
    from fsigc.control.registry import ControllerContext
    from fsigc.paths import get_reference
    from verification.certify import build_controller, operating_points
    from verification.errors import MissingWeightsError, VerificationInputError
    from verification.linear import loop_model

    if not isinstance(inputs, dict):
        raise LoopMismatchError("inputs", "expected an object")
    name = _field(inputs, "controller")
    scenario = _field(inputs, "scenario")
    options = _field(inputs, "options") or {}
    if not isinstance(options, dict):
        raise LoopMismatchError("inputs.options", "expected an object")
    options = dict(options)
    dt, delay = _number(inputs, "dt"), _number(inputs, "delay")
    gain_scale, duration = _number(inputs, "gain_scale"), _number(inputs, "data.duration")
    what = f"{name} on {scenario}"
    if name == "igc-nnmpc":
        options["weights"] = _weights_path(inputs, options)
    try:
        context = ControllerContext(dt=dt, delay=delay)
        ref = get_reference(scenario)
        ctrl = build_controller(name, context, **options)
        if name != "igc-nnmpc" and getattr(ctrl, "model_correction", None) is not None:
            # a learned correction reached through the options: its file must be named too
            options["weights"] = _weights_path(inputs, options)
            ctrl = build_controller(name, context, **options)
        ops = operating_points(ref, duration, context.dt)
        d0 = int(context.delay_steps)
        models = []
        for t_op in ops["t"]:
            m = loop_model(ctrl, ref.sample(t_op), ref.sample(t_op + context.dt), d0,
                           dt=context.dt)  # fmt: skip
            models.append(m.with_gain(gain_scale * m.K) if gain_scale != 1.0 else m)
    except (MissingWeightsError, VerificationInputError, KeyError, ValueError, TypeError) as exc:
        raise LoopMismatchError("inputs", f"cannot rebuild the loop of {what}: {exc}") from None
    return RederivedLoop(ctrl, ref, context, models, list(ops["t"]), what, gain_scale, options)


def _numeric(value: Any) -> np.ndarray | None:
    """A nested list of numbers as a float array (None if it is not one)."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None
    is_bool = isinstance(value, bool) or (
        isinstance(value, list) and np.asarray(value).dtype == bool
    )
    return None if is_bool or arr.dtype == object else arr


def _differs(got: Any, want: Any, path: str) -> str | None:
    """Where a recorded JSON value differs from the re-derived one (None: the same)."""
    if isinstance(want, dict):
        if not isinstance(got, dict):
            return f"{path}: expected an object"
        if set(got) != set(want):
            extra, lost = sorted(set(got) - set(want)), sorted(set(want) - set(got))
            return f"{path}: keys differ (recorded only {extra}, re-derived only {lost})"
        for k in want:
            out = _differs(got[k], want[k], f"{path}.{k}")
            if out:
                return out
        return None
    b = _numeric(want) if isinstance(want, list | tuple) and want else None
    if b is not None:
        a = _numeric(got)
        if a is None or a.shape != b.shape:
            return f"{path}: {str(got)[:40]}, re-derived a {b.shape} array"
        scale, diff = float(np.max(np.abs(b))), float(np.max(np.abs(a - b)))
        if not diff <= MATRIX_RTOL * max(scale, 1e-300):
            return f"{path}: differs by up to {diff:.3g} (largest re-derived entry {scale:.3g})"
        return None
    if isinstance(want, float | int) and not isinstance(want, bool):
        if isinstance(got, bool) or not isinstance(got, int | float):
            return f"{path}: {got!r}, re-derived {want!r}"
        if not abs(got - want) <= MATRIX_RTOL * max(abs(want), 1e-300):
            return f"{path}: {got!r}, re-derived {want!r}"
        return None
    if isinstance(want, list | tuple):
        if not isinstance(got, list) or len(got) != len(want):
            return f"{path}: {str(got)[:40]}, re-derived {str(want)[:40]}"
        for i, (g, w) in enumerate(zip(got, want, strict=True)):
            out = _differs(g, w, f"{path}[{i}]")
            if out:
                return out
        return None
    return None if got == want else f"{path}: {str(got)[:40]}, re-derived {str(want)[:40]}"


def _system(cert: dict[str, Any], index: int) -> Any:
    from lmi import DelaySystem, LmiInputError

    try:
        return DelaySystem.from_dict(cert.get("system"))
    except LmiInputError as exc:
        raise LoopMismatchError(f"certificate [{index}].system", str(exc)) from None


def _markov(A: np.ndarray, E: np.ndarray, C: np.ndarray, k: int) -> list[np.ndarray]:
    out, X = [], E
    for _ in range(k):
        out.append(C @ X)
        X = A @ X
    return out


@dataclass(frozen=True)
class _Match:
    """A certificate whose system is one input channel of the loop."""

    one_axis: bool  # the certificate is one of three identical axes (a single output)


def _channel_match(sys_c: Any, F: np.ndarray, E: np.ndarray, C: np.ndarray) -> _Match | str:
    """Whether ``sys_c`` has the impulse response of ``(F, E, C)`` (else why not)."""
    if not sys_c.discrete or np.any(sys_c.Ad != 0):
        return "not a delay-free discrete system"
    if sys_c.E is None:
        return "has no input matrix"
    Cc = np.eye(sys_c.n) if sys_c.C is None else sys_c.C
    one_axis = Cc.shape[0] * 3 == C.shape[0]
    if Cc.shape[0] != C.shape[0] and not one_axis:
        return f"has {Cc.shape[0]} outputs, e_p has {C.shape[0]}"
    m = E.shape[1] // 3 if one_axis else E.shape[1]
    if sys_c.E.shape[1] < m:
        return f"has {sys_c.E.shape[1]} inputs, the channel {m}"
    # equal Markov parameters up to the sum of both orders: equal transfer functions
    k = F.shape[0] + sys_c.n
    ref = _markov(F, E, C, k)
    got = _markov(sys_c.A, sys_c.E[:, :m], Cc, k)
    if one_axis:
        got = [np.kron(x, np.eye(3)) for x in got]
    scale = max(float(np.linalg.norm(x, 2)) for x in ref)
    diff = max(float(np.linalg.norm(a - b, 2)) for a, b in zip(got, ref, strict=True))
    if not diff <= MARKOV_RTOL * max(scale, 1e-300):
        return f"its impulse response differs from the channel's by {diff:.3g} (of {scale:.3g})"
    return _Match(one_axis)


def _bound_ok(kind: str, bound: Any, axis: int | None, match: _Match) -> bool:
    """The term's bound is of the output the sum bounds (``||e_p||`` or axis ``axis``)."""
    if not isinstance(bound, str):
        return False
    if axis is None:
        return bound == {"ellipsoid": "output_norm", "peak-gain": "gain",
                         "gaussian": "radius"}.get(kind)  # fmt: skip
    row = 0 if match.one_axis else axis
    names = {"ellipsoid": ("output",), "peak-gain": ("gain",),
             "gaussian": ("output", "simultaneous")}.get(kind, ())  # fmt: skip
    return bound in {f"{n}:{row}" for n in names}


#: Channels and what each is called in messages.
_NAMES = {"w": "acceleration input (E_w)", "eta": "estimation error (E_eta)",
          "noise": "process noise (Gaussian, through E_w)"}  # fmt: skip


def _input_bound(cert: dict[str, Any], term: dict[str, Any]) -> float:
    """The input bound a term covers: its weight times the certificate's own scale."""
    w = float(term.get("weight", 0.0))
    params = cert.get("parameters") or {}
    if cert.get("kind") == "gaussian":
        return w * float(params.get("sigma", 0.0))
    if cert.get("kind") == "ellipsoid" and not term.get("per_unit", False):
        return w * float(params.get("w_bar", 0.0))
    return w


def _check_sum(
    index: int, field: str, axis: int | None, kind: str, certs: list[dict[str, Any]],
    loop: Any, dist: dict[str, Any], what: str, offset_need: float,
) -> str:  # fmt: skip
    """One sum covers every channel of ``loop`` with at least the stated input bounds."""
    cert = certs[index]
    params = cert.get("parameters") or {}
    terms = params.get("terms") if isinstance(params.get("terms"), list) else []
    d = "disturbance"
    need = {"w": _number(dist, "w_bar_det" if kind == "split" else "w_bar_acc", d),
            "eta": _number(dist, "eta_bar", d)}  # fmt: skip
    if kind == "split":
        need["noise"] = _number(dist, "noise_acc", d)
    p_noise = _number(dist, "noise_probability", d)
    chans = {"w": loop.Ew, "eta": loop.Eeta}
    covered: dict[str, float] = {}
    for k, term in enumerate(terms):
        j = term.get("index") if isinstance(term, dict) else None
        if isinstance(j, bool) or not isinstance(j, int) or not 0 <= j < index:
            continue  # lmi's check refuses it
        comp = certs[j]
        ckind = comp.get("kind")
        if ckind not in ("ellipsoid", "peak-gain", "gaussian"):
            continue
        sys_c = _system(comp, j)
        why = {}
        for chan, E in chans.items():
            match = _channel_match(sys_c, loop.F, E, loop.C)
            if not isinstance(match, _Match):
                why[chan] = match
                continue
            if ckind == "gaussian":
                chan = "noise" if chan == "w" else chan
                prob = float((comp.get("parameters") or {}).get("probability", 0.0))
                if chan != "noise" or prob < p_noise:
                    continue
            if not _bound_ok(ckind, term.get("bound"), axis, match):
                raise LoopMismatchError(
                    f"{field}: certificate [{index}].parameters.terms[{k}].bound",
                    f"{term.get('bound')!r} of [{j}] does not bound "
                    f"{'||e_p||' if axis is None else f'axis {axis} of e_p'}",
                )
            covered[chan] = covered.get(chan, 0.0) + _input_bound(comp, term)
        if len(why) == len(chans):
            # a term of no channel of this loop: a bound of another system
            label = (comp.get("parameters") or {}).get("channel")
            chan = label if label in why else next(iter(why))
            raise LoopMismatchError(
                f"{field}: certificate [{index}].parameters.terms[{k}]",
                f"[{j}] ({ckind}) is no input channel of the loop re-derived from {what}: as "
                f"the {_NAMES[chan]} channel, {why[chan]}",
            )
    for chan, bar in need.items():
        got = covered.get(chan)
        if got is None:
            raise LoopMismatchError(
                field,
                f"certificate [{index}] ({params.get('name', '')!r}) leaves out the "
                f"{_NAMES[chan]} channel of the loop re-derived from {what}: no term bounds it",
            )
        if got < bar * (1.0 - WEIGHT_RTOL):
            raise LoopMismatchError(
                field,
                f"certificate [{index}] bounds the {_NAMES[chan]} channel for an input of "
                f"{got:.6g}, below the stated bound {bar:.6g}",
            )
    offsets = params.get("offsets") if isinstance(params.get("offsets"), list) else []
    total_off = sum(float(o.get("value", 0.0)) for o in offsets if isinstance(o, dict))
    if total_off < offset_need * (1.0 - 1e-9):
        raise LoopMismatchError(
            field,
            f"certificate [{index}] adds {total_off:.6g} m for the PID's feed-forward deficit, "
            f"the re-derived response is {offset_need:.6g} m",
        )
    return f"{field}: [{index}] covers every input channel of the re-derived loop"


def _feedforward(rd: RederivedLoop, inputs: dict[str, Any]) -> tuple[float, float]:
    """The PID's re-derived feed-forward deficit: (its maximum as a bounded input, response)."""
    from verification.linear import (
        PIDLoopModel,
        deterministic_response,
        feedforward_deficit,
        lifted_loop,
    )

    worst = rd.models[-1]
    if not isinstance(worst, PIDLoopModel):
        return 0.0, 0.0
    dt = rd.context.dt
    duration, skip = _number(inputs, "data.duration"), _number(inputs, "data.skip")
    if worst.frame != "inertial":
        ts = np.arange(max(skip, int(rd.context.delay_steps) * dt), duration, dt)
        q = feedforward_deficit(worst, rd.reference, ts)
        return float(np.max(np.linalg.norm(q, axis=1))), 0.0
    rho = lifted_loop(worst).spectral_radius()
    horizon = min(max(duration, 5.0 * dt / max(1.0 - rho, 1e-9)), 600.0)
    t_q, ep_q = deterministic_response(worst, rd.reference, horizon)
    nq = np.linalg.norm(ep_q, axis=1)
    return 0.0, float(nq[t_q >= skip].max())


def _role_name(cert: dict[str, Any]) -> str:
    params = cert.get("parameters")
    return str(params.get("name", "")) if isinstance(params, dict) else ""


def _check_models(rd: RederivedLoop, inputs: dict[str, Any]) -> None:
    recorded = inputs.get("models")
    if not isinstance(recorded, list) or len(recorded) != len(rd.models):
        raise LoopMismatchError(
            "inputs.models", f"expected {len(rd.models)} operating points (re-derived {rd.what})"
        )
    for i, (got, m) in enumerate(zip(recorded, rd.models, strict=True)):
        out = _differs(got, m.to_dict(), f"inputs.models[{i}]")
        if out:
            path, _, why = out.partition(": ")
            raise LoopMismatchError(path, f"{why}, not the loop re-derived from {rd.what}")


def _check_stability(rd: RederivedLoop, certs: list[dict[str, Any]]) -> None:
    from verification.linear import lifted_loop

    for i, m in enumerate(rd.models):
        if i >= len(certs) or certs[i].get("kind") != "stability":
            raise LoopMismatchError(f"certificate [{i}]", "expected the stability certificate "
                                    f"of operating point {i}")  # fmt: skip
        sys_c = _system(certs[i], i)
        F = lifted_loop(m).F
        if sys_c.A.shape != F.shape or np.any(sys_c.Ad != 0):
            raise LoopMismatchError(f"certificate [{i}].system", f"is not the lifted loop of "
                                    f"{rd.what} at t = {rd.operating_times[i]:g} s")  # fmt: skip
        diff = float(np.max(np.abs(sys_c.A - F)))
        if not diff <= MATRIX_RTOL * max(float(np.max(np.abs(F))), 1e-300):
            raise LoopMismatchError(
                f"certificate [{i}].system.A",
                f"differs from the lifted loop re-derived from {rd.what} at t = "
                f"{rd.operating_times[i]:g} s by up to {diff:.3g}",
            )


def _check_delay(rd: RederivedLoop, certs: list[dict[str, Any]], summary: dict[str, Any]) -> str:
    from verification.linear import delay_form, loop_model

    jensen = [i for i, c in enumerate(certs) if c.get("kind") == "stability"
              and c.get("criterion") == "jensen"]  # fmt: skip
    md = summary.get("max_delay") or {}
    if not jensen:
        if md.get("lmi_steps") is not None:
            raise LoopMismatchError("max_delay.lmi_steps", "no delay-mismatch certificate holds it")
        return ""
    if len(jensen) > 1:
        raise LoopMismatchError(f"certificate [{jensen[1]}]", "a second delay-mismatch certificate")
    i = jensen[0]
    d0 = int(rd.context.delay_steps)
    s_op = rd.reference.sample(rd.models[0].info["t"])
    m_flat = loop_model(rd.controller, s_op, s_op, d0, dt=rd.context.dt)  # frozen frame
    if rd.gain_scale != 1.0:
        m_flat = m_flat.with_gain(rd.gain_scale * m_flat.K)
    A0, Ad, _, _, M = delay_form(m_flat)
    sys_c = _system(certs[i], i)
    for name, got, want in (("A", sys_c.A, A0), ("Ad", sys_c.Ad, Ad)):
        if got.shape != want.shape or not float(np.max(np.abs(got - want))) <= MATRIX_RTOL * max(
            float(np.max(np.abs(want))), 1e-300
        ):
            raise LoopMismatchError(f"certificate [{i}].system.{name}",
                                    f"is not the delay form re-derived from {rd.what}")  # fmt: skip
    delay = certs[i].get("delay") or {}
    lo, h = delay.get("min", 0), delay.get("max")
    if lo != 0 or not isinstance(h, int | float) or md.get("lmi_steps") != [M, M + h]:
        raise LoopMismatchError(
            "max_delay.lmi_steps",
            f"{md.get('lmi_steps')}, but certificate [{i}] covers delays {M} + [0, {h}] periods",
        )
    return f"delay-mismatch certificate [{i}] = the re-derived delay form, delays {md['lmi_steps']}"


def check_linearity(summary: dict[str, Any]) -> list[str]:
    """Cross-check the linearity monitor's counts the summary states.

    ``assumptions.linearity`` (the data runs) and ``lyapunov.linearity`` (the trace run):
    non-negative integer ``steps``, ``constraints_inactive`` and ``solver_failures`` with
    ``constraints_inactive + solver_failures <= steps`` (a failed solve is never counted as
    linear), ``fraction_linear = constraints_inactive / steps``, and for the data runs one step
    per control period of each run (``runs * floor(duration / dt)``; the trace run's
    ``lyapunov.duration_s`` likewise), an NN out-of-range fraction in [0, 1].

    Parameters
    ----------
    summary : dict
        The parsed ``summary.json``.

    Returns
    -------
    list of str
        One line per block checked.

    Raises
    ------
    LoopMismatchError
        An inconsistent count (field: its path).
    """
    lines = []
    inputs = summary.get("inputs") or {}
    blocks = [("assumptions.linearity", (summary.get("assumptions") or {}).get("linearity")),
              ("lyapunov.linearity", (summary.get("lyapunov") or {}).get("linearity"))]  # fmt: skip
    for base, lin in blocks:
        if not lin:  # no data run (a loop not certified stable) or no trace run
            continue
        if not isinstance(lin, dict):
            raise LoopMismatchError(base, "expected an object")
        counts = {}
        for key in ("steps", "constraints_inactive", "solver_failures"):
            v = lin.get(key)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise LoopMismatchError(f"{base}.{key}", f"expected a count, got {v!r}")
            counts[key] = v
        steps, inactive, failed = (counts[k] for k in ("steps", "constraints_inactive",
                                                       "solver_failures"))  # fmt: skip
        if inactive + failed > steps:
            raise LoopMismatchError(
                base, f"{inactive} linear steps and {failed} solver failures in {steps} steps"
            )
        frac = lin.get("fraction_linear")
        want = inactive / max(steps, 1) if base.startswith("assumptions") else (
            inactive / steps if steps else math.nan)  # fmt: skip
        same = isinstance(frac, float | int) and (frac == want or (
            isinstance(frac, float) and math.isnan(frac) and math.isnan(want)))  # fmt: skip
        if not same:
            raise LoopMismatchError(
                f"{base}.fraction_linear", f"{frac!r}, but {inactive} / {steps} = {want!r}"
            )
        if base.startswith("assumptions"):
            data = inputs.get("data") or {}
            runs, duration, dt = data.get("runs"), data.get("duration"), inputs.get("dt")
            if not all(isinstance(x, int | float) for x in (runs, duration, dt)):
                raise LoopMismatchError("inputs.data", "runs, duration or dt missing")
            expect = int(runs) * math.floor(float(duration) / float(dt) + 1e-9)
            if steps != expect:
                raise LoopMismatchError(
                    f"{base}.steps",
                    f"{steps}, but {runs} runs of {duration:g} s at {dt:g} s have {expect} "
                    "control steps (the monitor must see every step)",
                )
            nn = lin.get("nn_out_of_range_fraction")
            if nn is not None and not (isinstance(nn, float | int) and 0.0 <= nn <= 1.0):
                raise LoopMismatchError(f"{base}.nn_out_of_range_fraction", f"{nn!r}")
        else:
            dur, dt = (summary.get("lyapunov") or {}).get("duration_s"), inputs.get("dt")
            if isinstance(dur, int | float) and isinstance(dt, int | float) and dt > 0:
                expect = math.floor(float(dur) / float(dt) + 1e-9)
                if steps != expect:
                    raise LoopMismatchError(
                        f"{base}.steps",
                        f"{steps}, but the trace run of {dur:g} s at {dt:g} s has {expect} "
                        "control steps (the monitor must see every step)",
                    )
        lines.append(f"{base}: {inactive} of {steps} steps linear, {failed} solver failures "
                     f"(fraction {want:.6g}), consistent")  # fmt: skip
    return lines


def check_loop(summary: dict[str, Any], certs: list[dict[str, Any]]) -> list[str]:
    """Check a certification against the loop re-derived from its inputs (module notes).

    Call after :func:`verification.summary_check.check_summary` (which ties the summary to
    the certificates and re-verifies them).

    Parameters
    ----------
    summary : dict
        The parsed ``summary.json``.
    certs : list of dict
        The raw certificates.

    Returns
    -------
    list of str
        One line per check passed.

    Raises
    ------
    LoopMismatchError
        A model, certificate system or sum that is not the re-derived loop's, or that leaves
        out one of its input channels; an inconsistent linearity count; inputs that cannot
        rebuild the loop (missing, another weights file).
    """
    from verification.linear import lifted_loop

    inputs = summary.get("inputs")
    rd = rederive(inputs)
    _check_models(rd, inputs)
    lines = [f"inputs.models = the loop re-derived from {rd.what} at t = "
             + ", ".join(f"{t:g}" for t in rd.operating_times) + " s"]  # fmt: skip
    _check_stability(rd, certs)
    lines.append(f"certificates [0]-[{len(rd.models) - 1}] = the stability LMIs of those loops")
    delay_line = _check_delay(rd, certs, summary)
    if delay_line:
        lines.append(delay_line)
    lines += check_linearity(summary)
    lin = (summary.get("assumptions") or {}).get("linearity") or {}
    has_nn = getattr(rd.controller, "model_correction", None) is not None
    if lin and has_nn != ("nn_out_of_range_fraction" in lin):
        raise LoopMismatchError(
            "assumptions.linearity.nn_out_of_range_fraction",
            ("missing, but" if has_nn else "stated, but not") + f" {rd.what} has an NN",
        )
    rho = (summary.get("assumptions") or {}).get("spectral_radius")
    if rho is not None:  # stated when the loop is not certified stable
        want = [lifted_loop(m).spectral_radius() for m in rd.models]
        out = _differs(rho, want, "assumptions.spectral_radius")
        if out:
            path, _, why = out.partition(": ")
            raise LoopMismatchError(path, f"{why} (the loops re-derived from {rd.what})")
        lines.append("assumptions.spectral_radius = the re-derived loops' spectral radii")
    dist = summary.get("disturbance") or {}
    bounds = dist.get("bounds") or {}
    if not bounds:
        return lines
    loop = lifted_loop(rd.models[-1])
    q_bar, e_q = _feedforward(rd, inputs)
    d = "disturbance"
    if q_bar:
        lip = dist.get("used") == "lipschitz"
        w_model = _number(dist, "lipschitz.bound" if lip else "model_residual.value", d)
        if _number(dist, "w_bar_det", d) < (w_model + q_bar) * (1.0 - 1e-9):
            raise LoopMismatchError(
                "disturbance.w_bar_det",
                f"{dist['w_bar_det']!r}, below the model error bound {w_model:.6g} plus the "
                f"re-derived feed-forward deficit {q_bar:.6g} m/s^2",
            )
    from verification.bounds import gaussian_norm_quantile

    w_acc = _number(dist, "w_bar_det", d) + gaussian_norm_quantile(
        _number(dist, "noise_acc", d), 3, _number(dist, "noise_probability", d)
    )
    if _number(dist, "w_bar_acc", d) < w_acc * (1.0 - 1e-9):
        raise LoopMismatchError(
            "disturbance.w_bar_acc", f"{dist['w_bar_acc']!r}, below w_bar_det plus the noise "
            f"quantile = {w_acc:.6g}"
        )  # fmt: skip
    n_sums = 0
    named_sums: set[int] = set()
    for kind in ("split", "peak"):
        entry = bounds.get(kind)
        if not isinstance(entry, dict) or entry.get("certificate_index") is None:
            continue
        base = f"disturbance.bounds.{kind}"
        named = [(f"{base}.ultimate_bound_m", entry["certificate_index"], None)]
        named += [(f"{base}.axis_bounds_m[{j}]", k, j)
                  for j, k in enumerate(entry.get("axis_certificate_indices") or [])]  # fmt: skip
        for field, index, axis in named:
            _check_sum(index, field, axis, kind, certs, loop, dist, rd.what, e_q)
            named_sums.add(index)
            n_sums += 1
    for i, c in enumerate(certs):
        if c.get("kind") == "sum" and i not in named_sums:
            # fsigc-lmi check would print it as a bound of this loop
            raise LoopMismatchError(
                f"certificate [{i}]",
                f"a sum ({_role_name(c)!r}) that no bound of the summary names",
            )
    if e_q or q_bar:
        lines.append(
            "feed-forward deficit of the PID re-derived: "
            + (f"response {e_q:.6g} m, an offset of every sum" if e_q
               else f"max {q_bar:.6g} m/s^2, inside w_bar_det")
        )  # fmt: skip
    channels = "w, eta" + (", noise" if bounds.get("split", {}).get("certificate_index")
                           is not None else "")  # fmt: skip
    lines.append(f"{n_sums} bound sums cover every input channel of the re-derived loop "
                 f"({channels}) with the stated input bounds")  # fmt: skip
    return lines


#: Relative tolerance of a re-run scenario bound against the stated one (same seeds; another
#: machine's floating point may differ in the last digits).
DATA_RTOL = 1e-6


def check_data(summary: dict[str, Any], progress: Callable[[str], None] | None = None) -> list[str]:
    """Re-run the data co-simulations and re-derive the data-based bounds and counts.

    The same runs as :func:`~verification.certify.certify_loop` (controller rebuilt by
    :func:`rederive`, seeds ``seed0 ...``, the stated noise, stride and transient): the
    linearity counts must be the stated ones exactly, the scenario bounds of the model
    residual (``w_model``) and of the estimation error (``eta_bar``) the stated ones within
    :data:`DATA_RTOL`, and ``w_bar_det`` / ``eta_bar`` at least those bounds. A Lipschitz
    model bound (``--nn-bound lipschitz``) is not re-derived.

    Parameters
    ----------
    summary : dict
        The parsed ``summary.json``.
    progress : callable, optional
        Receives one line per run.

    Returns
    -------
    list of str
        One line per re-derived value.

    Raises
    ------
    LoopMismatchError
        A re-derived count or bound that differs from the stated one.
    """
    from verification.bounds import scenario_bound
    from verification.certify import _collect, _residuals

    dist = summary.get("disturbance") or {}
    if not dist:
        return ["no data runs to re-run (the loop is not certified stable)"]
    inputs = summary.get("inputs") or {}
    rd = rederive(inputs)
    d = "disturbance"
    runs = int(_number(inputs, "data.runs"))
    seed0 = int(_number(inputs, "data.seed0"))
    duration, skip = _number(inputs, "data.duration"), _number(inputs, "data.skip")
    stride = int(_number(dist, "stride", d))
    eps = _number(dist, "model_residual.epsilon", d)
    beta = _number(dist, "model_residual.beta", d)
    corr = getattr(rd.controller, "model_correction", None)
    corr = corr if getattr(corr, "model", None) is not None else None
    try:
        logs, _, lin, _ = _collect(
            str(inputs["controller"]), rd.reference, rd.context, dict(rd.options), runs,
            duration, seed0, _number(dist, "noise_acc", d), progress,
        )  # fmt: skip
        res, eta, _ = _residuals(logs, rd.reference, corr, stride, skip)
    except (RuntimeError, ValueError) as exc:  # a simulation that fails, bad settings
        raise LoopMismatchError(
            "inputs.data", f"the data runs of {rd.what} cannot be re-run: {exc}"
        ) from None
    stated = (summary.get("assumptions") or {}).get("linearity") or {}
    for key in ("steps", "constraints_inactive", "solver_failures"):
        if stated.get(key) != lin[key]:
            raise LoopMismatchError(
                f"assumptions.linearity.{key}",
                f"{stated.get(key)!r}, but the re-run data runs give {lin[key]}",
            )
    lines = [
        f"re-run of {runs} data runs: linearity {lin['constraints_inactive']} of "
        f"{lin['steps']} steps, {lin['solver_failures']} solver failures, as stated"
    ]
    for key, samples, bar in (("model_residual", res, None), ("estimation_error", eta, "eta_bar")):
        b = scenario_bound(samples, eps, beta, f"{key} samples")
        got = _number(dist, f"{key}.value", d)
        if b.n != dist[key].get("n") or not abs(got - b.value) <= DATA_RTOL * b.value:
            raise LoopMismatchError(
                f"disturbance.{key}.value",
                f"{got!r} from {dist[key].get('n')} samples, but the re-run data give "
                f"{b.value!r} from {b.n}",
            )
        if bar is not None and _number(dist, bar, d) < b.value * (1.0 - DATA_RTOL):
            raise LoopMismatchError(f"disturbance.{bar}", f"below the re-run bound {b.value!r}")
        lines.append(f"disturbance.{key}.value = {b.value:.6g} from {b.n} re-run samples")
    if dist.get("used") == "lipschitz":
        lines.append("disturbance.lipschitz.bound: not re-derived")
    else:
        w_det = _number(dist, "w_bar_det", d)
        if w_det < _number(dist, "model_residual.value", d) * (1.0 - DATA_RTOL):
            raise LoopMismatchError("disturbance.w_bar_det", "below the model residual bound")
    return lines
