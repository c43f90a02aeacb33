"""Reachable-set (invariant, attracting ellipsoid) LMIs for bounded disturbances (numpy only).

For :math:`\\|w\\| \\le \\bar w` the ellipsoid :math:`\\mathcal E = \\{x : x^T P x \\le 1\\}`
bounds the state once a Lyapunov(–Krasovskii) functional with :math:`V \\ge x^T P x`
satisfies, for some multiplier (S-procedure),

.. math::

    V_{k+1} - \\rho V_k - (1-\\rho)\\, \\frac{w_k^T w_k}{\\bar w^2} \\le 0
    \\quad (0<\\rho<1), \\qquad
    \\dot V + \\lambda V - \\lambda\\, \\frac{w^T w}{\\bar w^2} \\le 0 \\quad (\\lambda > 0).

Then :math:`V_k \\le \\rho^k V_0 + 1 - \\rho^k`, so :math:`V \\le 1` is invariant and
attracting and :math:`\\limsup \\|x\\| \\le 1/\\sqrt{\\lambda_{\\min}(P)}`,
:math:`\\limsup |c^T x| \\le \\sqrt{c^T P^{-1} c}`. The bounds are linear in :math:`P` for a
fixed multiplier: :math:`P \\succeq \\sigma I` (maximise :math:`\\sigma`) or
:math:`\\begin{bmatrix}\\gamma_i & c_i^T\\\\ c_i & P\\end{bmatrix} \\succeq 0` (minimise
:math:`\\sum\\gamma_i`); the multiplier is searched by :mod:`lmi.ellipsoid`.

Functionals for a constant delay :math:`d` or :math:`h` (:math:`d = 0` is the delay-free
system :math:`A + A_d`; time-varying delays: see :func:`build_reachable`):

* ``"delay-independent"``: :math:`V = x^T P x + \\sum_{j=k-d}^{k-1} \\rho^{k-1-j} x_j^T Q x_j`
  (continuous: :math:`\\int_{t-h}^t e^{\\lambda(s-t)} x^T Q x`), giving

  .. math::

      A_0^T P A_0 - \\rho e_1^T P e_1 + e_1^T Q e_1 - \\rho^d e_2^T Q e_2
      - \\tfrac{1-\\rho}{\\bar w^2} e_3^T e_3 \\preceq 0,

  :math:`\\xi = [x_k; x_{k-d}; w_k]`, :math:`A_0 = [A\\; A_d\\; E]`; continuous:
  :math:`\\mathrm{He}(e_1^T P A_0) + \\lambda e_1^T P e_1 + e_1^T Q e_1
  - e^{-\\lambda h} e_2^T Q e_2 - \\tfrac{\\lambda}{\\bar w^2} e_3^T e_3 \\preceq 0`.
* ``"jensen"``: adds :math:`d \\sum_{i=-d}^{-1} \\sum_{j=k+i}^{k-1} \\rho^{k-1-j}
  \\eta_j^T R \\eta_j` (continuous: :math:`h \\int_{-h}^0 \\int_{t+\\theta}^t
  e^{\\lambda(s-t)} \\dot x^T R \\dot x`), i.e. the terms
  :math:`d^2 (A_0 - e_1)^T R (A_0 - e_1) - \\rho^d (e_1 - e_2)^T R (e_1 - e_2)`
  (continuous: :math:`h^2 A_0^T R A_0 - e^{-\\lambda h} (e_1 - e_2)^T R (e_1 - e_2)`),
  by Jensen's inequality with the weight bounded below by :math:`\\rho^d`
  (:math:`e^{-\\lambda h}`). References: E. Fridman, U. Shaked, "On reachable sets for
  linear systems with delay and bounded peak inputs", Automatica 39, 2003; Fridman,
  *Introduction to Time-Delay Systems*, 2014.
"""

from __future__ import annotations

import math

import numpy as np

from lmi.errors import LmiInputError
from lmi.spec import Block, Lmi, Program, Var
from lmi.system import Delay, DelaySystem

__all__ = [
    "ELLIPSOID_CRITERIA",
    "build_reachable",
    "ellipsoid_bounds",
    "normalisation",
    "normalised_system",
]

ELLIPSOID_CRITERIA = ("delay-independent", "jensen")


def _validate(system: DelaySystem, criterion: str, delay: Delay, w_bar: float, lam: float) -> None:
    if criterion not in ELLIPSOID_CRITERIA:
        raise LmiInputError(
            "criterion", f"ellipsoid analysis supports {ELLIPSOID_CRITERIA}, got {criterion!r}"
        )
    if system.E is None:
        raise LmiInputError("E", "the ellipsoid analysis needs the disturbance matrix E")
    if not isinstance(delay, Delay):
        raise LmiInputError("delay", f"expected a Delay, got {type(delay).__name__}")
    delay.check_domain(system.domain)
    if not (math.isfinite(w_bar) and w_bar > 0):
        raise LmiInputError("disturbance_bound", f"must be positive, got {w_bar}")
    if not (math.isfinite(lam) and lam > 0 and (not system.discrete or lam < 1)):
        raise LmiInputError("lam", f"multiplier out of range: {lam}")


def build_reachable(
    system: DelaySystem,
    criterion: str,
    delay: Delay,
    w_bar: float,
    lam: float,
    objective: str | None = "state",
) -> Program:
    """Reachable-set LMI program for multiplier ``lam`` (``1 - ρ`` in discrete time).

    Parameters
    ----------
    system : DelaySystem
        Must have ``E``; ``C`` for ``objective="outputs"``.
    criterion : {"delay-independent", "jensen"}
    delay : Delay
        Constant delay (0 for the delay-free system ``A + Ad``) or an interval (with a
        rate bound ``< 1`` for the continuous delay-independent functional).
    w_bar : float
        Bound on ``‖w‖``.
    lam : float
        Multiplier: ``λ > 0`` (continuous) or ``λ = 1 - ρ ∈ (0, 1)`` (discrete).
    objective : {"state", "outputs", None}
        Add the bound LMIs and objective; None for the dissipation LMI alone (re-check).

    Returns
    -------
    Program

    Notes
    -----
    Time-varying delay :math:`d_1 \\le d_k \\le d_2` (weights bounded below by
    :math:`\\rho^{d_2}`; continuous: :math:`e^{-\\lambda h_2}`): the delay-independent
    functional :math:`\\sum_{k-d_k}^{k-1} \\rho^{k-1-j} x_j^T Q x_j +
    \\sum_{i=-d_2+1}^{-d_1}\\sum_{j=k+i}^{k-1} \\rho^{k-1-j} x_j^T Q x_j` gives
    :math:`(1 + d_2 - d_1) e_1^T Q e_1 - \\rho^{d_2} e_2^T Q e_2`; in continuous time
    :math:`\\int_{t-h(t)}^t e^{\\lambda(s-t)} x^T Q x` with :math:`\\dot h \\le \\mu < 1`
    gives :math:`e_1^T Q e_1 - (1-\\mu) e^{-\\lambda h_2} e_2^T Q e_2`. The Jensen
    functional is that of :func:`lmi.discrete.jensen_interval` /
    :func:`lmi.continuous.jensen_interval` with the exponential weights, the segment
    :math:`[k-d_1, k]` weighted by :math:`\\rho^{d_1}` and the reciprocally convex part by
    :math:`\\rho^{d_2}`.
    """
    _validate(system, criterion, delay, w_bar, lam)
    if delay.varying and delay.lower == delay.upper:
        delay = Delay.constant(delay.lower)
    disc = system.discrete
    n, m = system.n, system.E.shape[1]
    rho = 1.0 - lam

    def weight(h: float) -> float:
        return rho ** round(h) if disc else math.exp(-lam * h)

    if delay.is_constant:
        h = delay.lower
        names, aliases = ["x", "xd", "w"], ({"xd": {"x": 1.0}} if h == 0 else None)
    else:
        h1, h2 = delay.lower, delay.upper
        if criterion == "delay-independent":
            names, aliases = ["x", "xd", "w"], None
        else:
            names, aliases = ["x", "x1", "xd", "x2", "w"], ({"x1": {"x": 1.0}} if h1 == 0 else None)
    b = Block(n, names, aliases, widths={"w": m})
    ex, exd, ew = b["x"], b["xd"], b["w"]
    A0 = system.A @ ex + system.Ad @ exd + system.E @ ew
    lmi = Lmi("dissipation", b.dim)
    variables = [Var("P", n)]
    lmis = [lmi]
    # V(k+1) - rho V(k)   or   dV/dt + lam V   for x'Px, then the delay terms; all negated
    if disc:
        lmi.add(-1, "P", A0)
        lmi.add(rho, "P", ex)
        incr = A0 - ex  # eta_k
    else:
        lmi.he(-1, "P", ex, A0)
        lmi.add(-lam, "P", ex)
        incr = A0  # x'
    lmi.const(lam / w_bar**2, ew.T @ ew)
    if delay.is_constant:
        if h > 0:
            variables.append(Var("Q", n))
            lmi.add(-1, "Q", ex)
            lmi.add(weight(h), "Q", exd)
            if criterion == "jensen":
                variables.append(Var("R", n))
                lmi.add(-(float(h) ** 2), "R", incr)
                lmi.add(weight(h), "R", ex - exd)
    elif criterion == "delay-independent":
        variables.append(Var("Q", n))
        if disc:
            lmi.add(-(1.0 + h2 - h1), "Q", ex)
            lmi.add(weight(h2), "Q", exd)
        else:
            if delay.rate is None or delay.rate >= 1:
                raise LmiInputError(
                    "delay.rate",
                    "the delay-independent functional for a time-varying delay needs a rate < 1",
                )
            lmi.add(-1, "Q", ex)
            lmi.add((1 - delay.rate) * weight(h2), "Q", exd)
    else:
        e1, e2 = b["x1"], b["x2"]
        h12 = float(h2 - h1)
        variables += [Var("Q2", n), Var("R2", n), Var("X", n, symmetric=False, positive=False)]
        if h1 > 0:
            variables += [Var("Q1", n), Var("R1", n)]
            lmi.add(-1, "Q1", ex)
            lmi.add(weight(h1), "Q1", e1)
            lmi.add(-(float(h1) ** 2), "R1", incr)
            lmi.add(weight(h1), "R1", ex - e1)
        lmi.add(-weight(h1), "Q2", e1)
        lmi.add(weight(h2), "Q2", e2)
        if not disc and delay.rate is not None and delay.rate < 1:
            variables.append(Var("Q3", n))
            lmi.add(-1, "Q3", ex)
            lmi.add((1 - delay.rate) * weight(h2), "Q3", exd)
        lmi.add(-(h12**2), "R2", incr)
        za, zb = e1 - exd, exd - e2
        lmi.add(weight(h2), "R2", za)
        lmi.add(weight(h2), "R2", zb)
        lmi.he(weight(h2), "X", za, zb)
        bb = Block(n, ["a", "b"])
        rc = Lmi("reciprocal-convexity", bb.dim)
        rc.add(1, "R2", bb["a"])
        rc.add(1, "R2", bb["b"])
        rc.he(1, "X", bb["a"], bb["b"])
        lmis.append(rc)
    obj: list[tuple[float, str]] = []
    if objective == "state":
        variables.append(Var("sigma", 1))
        bound = Lmi("state-bound", n)
        bound.add(1, "P", np.eye(n))
        for i in range(n):
            bound.add(-1, "sigma", np.eye(n)[i : i + 1])
        lmis.append(bound)
        obj = [(-1.0, "sigma")]
    elif objective == "outputs":
        if system.C is None:
            raise LmiInputError("outputs", "objective 'outputs' needs output rows C")
        for i, c in enumerate(system.C):
            name = f"gamma{i}"
            variables.append(Var(name, 1))
            blk = Lmi(f"output-bound{i}", n + 1)
            sel = np.zeros((1, n + 1))
            sel[0, 0] = 1.0
            blk.add(1, name, sel)
            blk.add(1, "P", np.hstack([np.zeros((n, 1)), np.eye(n)]))
            off = np.zeros((n + 1, n + 1))
            off[0, 1:] = c
            off[1:, 0] = c
            blk.const(1, off)
            lmis.append(blk)
            obj.append((1.0, name))
    elif objective is not None:
        raise LmiInputError("objective", f"must be 'state', 'outputs' or None, got {objective!r}")
    params = {"w_bar": w_bar, "lam": lam, "delay": delay.to_dict()}
    return Program(f"ellipsoid/{criterion}", variables, lmis, obj, params)


def ellipsoid_bounds(P: np.ndarray, C: np.ndarray | None, w_bar: float) -> dict:
    """Bounds implied by :math:`\\{x^T P x \\le 1\\}` (computed in numpy from ``P``).

    Returns
    -------
    dict
        ``state`` = :math:`1/\\sqrt{\\lambda_{\\min}(P)}`, ``outputs`` =
        :math:`[\\sqrt{c_i^T P^{-1} c_i}]`, ``iss_gain`` = ``state / w_bar`` (the
        asymptotic gain from :math:`\\|w\\|_\\infty` to :math:`\\limsup\\|x\\|`).
    """
    P = 0.5 * (np.asarray(P, float) + np.asarray(P, float).T)
    lam_min = float(np.linalg.eigvalsh(P)[0])
    state = 1.0 / math.sqrt(lam_min) if lam_min > 0 else math.inf
    outputs = []
    if C is not None:
        for c in np.atleast_2d(C):
            outputs.append(float(math.sqrt(max(c @ np.linalg.solve(P, c), 0.0))))
    return {"state": state, "outputs": outputs, "iss_gain": state / w_bar}


def _pow2(x: float) -> float:
    return 2.0 ** round(math.log2(x)) if x > 0 and math.isfinite(x) else 1.0


def normalisation(system: DelaySystem, w_bar: float) -> tuple[float, float]:
    """Scales ``(s, t)``, powers of two, with ``x = s x̂`` and ``w = t ŵ``.

    ``t ≈ w_bar`` and ``s ≈ w_bar ‖E‖₂``, so that the normalised system
    (:func:`normalised_system`) has ``‖Ê‖ ≈ 1`` and ``ŵ_bar ≈ 1`` and its Lyapunov
    matrices are of order one whatever the size of ``w_bar E``. Powers of two make the
    rescaling exact in floating point.
    """
    e_norm = float(np.linalg.norm(system.E, 2)) if system.E is not None else 0.0
    t = _pow2(w_bar)
    s = _pow2(w_bar * e_norm) if e_norm > 0 else t
    return s, t


def normalised_system(
    system: DelaySystem, w_bar: float, s: float, t: float
) -> tuple[DelaySystem, float]:
    """The system in the units ``x = s x̂``, ``w = t ŵ``: ``(Ê = E t / s, ŵ_bar = w_bar / t)``.

    Its reachable-set LMI is the congruence ``D L D`` (``D = diag(s I, ..., s I, t I)``)
    of the caller's at the Lyapunov matrices ``s² P``: feasibility and bounds are the
    same, the latter multiplied by ``s``.
    """
    E = None if system.E is None else system.E * (t / s)
    work = DelaySystem(A=system.A, Ad=system.Ad, E=E, C=system.C, domain=system.domain,
                       name=system.name)  # fmt: skip
    return work, w_bar / t
