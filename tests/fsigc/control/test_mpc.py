"""IGC-MPC: problem (DAQP vs Ipopt, vs LQR), constraints, controller behaviour, bad input."""

from __future__ import annotations

from types import SimpleNamespace

import control
import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from fsigc.control.base import Controller, Observation
from fsigc.control.fs_model import StageModels, double_integrator, nominal_model
from fsigc.control.mpc import CorrectionContext, IGCMPCController, MPCSettings, make_igc_mpc
from fsigc.control.mpc_constraints import (
    in_admissible_set,
    saturate_specific_force,
    specific_force_polytope,
)
from fsigc.control.mpc_qp import CondensedMPC

G = 9.81
EZ = np.array([0.0, 0.0, 1.0])


# ---------------------------------------------------------------------------------------------
# Analytic references written out here (independent of fsigc.paths).


class Helix:
    """(r cos wt, r sin wt, z0 + c t) with its Frenet frame; Darboux vector w e_z."""

    def __init__(self, r=20.0, c=1.0, w=0.4, z0=10.0):
        self.r, self.c, self.w, self.z0 = r, c, w, z0

    def sample(self, t):
        r, c, w = self.r, self.c, self.w
        ct, st = np.cos(w * t), np.sin(w * t)
        v = np.array([-r * w * st, r * w * ct, c])
        speed = np.hypot(r * w, c)
        T = v / speed
        N = np.array([-ct, -st, 0.0])
        B = np.cross(T, N)
        b = c / w
        return SimpleNamespace(
            t=t,
            s=speed * t,
            p=np.array([r * ct, r * st, self.z0 + c * t]),
            v=v,
            a=np.array([-r * w * w * ct, -r * w * w * st, 0.0]),
            j=np.array([r * w**3 * st, -r * w**3 * ct, 0.0]),
            T=T,
            N=N,
            B=B,
            R=np.column_stack((T, N, B)),
            kappa=r / (r * r + b * b),
            tau=b / (r * r + b * b),
            speed=speed,
            omega=np.array([0.0, 0.0, w]),
        )

    def project(self, p, t_hint=None):
        t_hint = 0.0 if t_hint is None else t_hint
        res = minimize_scalar(
            lambda t: np.sum((self.sample(t).p - p) ** 2),
            bounds=(t_hint - 2.0, t_hint + 2.0),
            method="bounded",
            options={"xatol": 1e-10},
        )
        smp = self.sample(res.x)
        return SimpleNamespace(t=res.x, distance=float(np.linalg.norm(p - smp.p)), sample=smp)


class Wiggle:
    """Constant frame (T = e_y, N = -e_x, B = e_z), forward speed V along y; from t1 on, an
    acceleration 40 sin(w (t - t1)) e_x that no admissible tilt can follow."""

    def __init__(self, amp=40.0, w=20.0, t1=0.0, V=3.0):
        self.amp, self.w, self.t1, self.V = amp, w, t1, V
        self.R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])

    def sample(self, t):
        A, w, V = self.amp, self.w, self.V
        x = max(t - self.t1, 0.0)
        on = t >= self.t1
        px = A / w * (x - np.sin(w * x) / w) if on else 0.0
        vx = A / w * (1.0 - np.cos(w * x)) if on else 0.0
        ax = A * np.sin(w * x) if on else 0.0
        jx = A * w * np.cos(w * x) if on else 0.0
        return SimpleNamespace(
            t=t,
            s=V * t,
            p=np.array([px, V * t, 10.0]),
            v=np.array([vx, V, 0.0]),
            a=np.array([ax, 0.0, 0.0]),
            j=np.array([jx, 0.0, 0.0]),
            T=self.R[:, 0],
            N=self.R[:, 1],
            B=self.R[:, 2],
            R=self.R,
            kappa=0.0,
            tau=0.0,
            speed=V,
            omega=np.zeros(3),
        )

    def project(self, p, t_hint=None):
        t = p[1] / self.V
        return SimpleNamespace(t=t, distance=float(np.linalg.norm(p - self.sample(t).p)))


def simulate(
    ctrl,
    ref,
    T,
    *,
    delay=5,
    dt=0.01,
    p_off=(0.0, 0.0, 0.0),
    d_true=None,
    d_obs=False,
    seed=None,
    noise_acc=0.0,
    lag=0.0,
    d_obs_noise=0.0,
):
    """Inertial double integrator with the master's FIFO; returns errors and commands.

    ``lag`` > 0 puts a first-order lag (time constant ``lag``) between the applied command and
    the acceleration (an inner loop), integrated in 10 sub-steps per period.
    """
    rng = np.random.default_rng(seed)
    s0 = ref.sample(0.0)
    p = s0.p + np.asarray(p_off)
    v = s0.v.copy()
    fifo = [s0.a.copy() for _ in range(delay)]
    d_true = np.zeros(3) if d_true is None else np.asarray(d_true)
    errs, cmds = [], []
    a_act = s0.a.copy()
    for k in range(round(T / dt)):
        t = k * dt
        extra = {"d": d_true + d_obs_noise * rng.normal(size=3)} if d_obs else {}
        obs = Observation(t=t, p=p.copy(), v=v.copy(), pending=tuple(fifo), dt=dt, extra=extra)
        a = ctrl.make_step(obs, ref)
        cmds.append(a)
        fifo.append(a)
        acc = fifo.pop(0) + d_true + noise_acc * rng.normal(size=3)
        if lag > 0.0:
            h = dt / 10
            for _ in range(10):
                a_act = acc + (a_act - acc) * np.exp(-h / lag)
                p = p + h * v + 0.5 * h * h * a_act
                v = v + h * a_act
        else:
            p = p + dt * v + 0.5 * dt * dt * acc
            v = v + dt * acc
        errs.append(np.linalg.norm(p - ref.sample(t + dt).p))
    return np.array(errs), np.array(cmds)


# ---------------------------------------------------------------------------------------------
# Settings


def test_settings_validation_names_the_field():
    with pytest.raises(ValueError, match="control_horizon"):
        MPCSettings(horizon=5, control_horizon=6)
    with pytest.raises(ValueError, match="horizon must be an integer"):
        MPCSettings(horizon=0)
    with pytest.raises(ValueError, match="Q must be positive definite"):
        MPCSettings(Q=(1, 1, 1, 1, 1, 0))
    with pytest.raises(ValueError, match="R must be symmetric"):
        MPCSettings(R=[[1, 0.5, 0], [0, 1, 0], [0, 0, 1]])
    with pytest.raises(ValueError, match="tilt_max_deg"):
        MPCSettings(tilt_max_deg=90.0)
    with pytest.raises(ValueError, match="specific_force_max"):
        MPCSettings(specific_force_max=9.0)
    with pytest.raises(ValueError, match="model must be"):
        MPCSettings(model="nonlinear")
    with pytest.raises(ValueError, match="solver must be"):
        MPCSettings(solver="osqp")
    with pytest.raises(ValueError, match="soft_position_bound"):
        MPCSettings(soft_position_bound=(1.0, -1.0, 1.0))
    with pytest.raises(ValueError, match="feedforward_lead"):
        MPCSettings(feedforward_lead=-0.1)
    with pytest.raises(ValueError, match="disturbance_observer"):
        MPCSettings(disturbance_observer=float("nan"))
    with pytest.raises(ValueError, match="use_disturbance_estimate"):
        MPCSettings(use_disturbance_estimate=1)
    with pytest.raises(ValueError, match="disturbance_observer_model"):
        MPCSettings(disturbance_observer_model="learned")
    with pytest.raises(TypeError, match="horizn"):
        IGCMPCController(horizn=10)
    with pytest.raises(TypeError, match="horizn"):
        MPCSettings().replace(horizn=10)


def test_registry_factory_takes_limits_from_the_vehicle():
    ctx = SimpleNamespace(
        dt=0.02,
        delay=0.04,
        vehicle=SimpleNamespace(mass=2.0, g=9.8, thrust_min=1.0, thrust_max=50.0),
    )
    c = make_igc_mpc(ctx, horizon=12, control_horizon=6)
    assert isinstance(c, Controller)
    assert c.name == "igc-mpc"
    assert c.settings.dt == 0.02 and c.settings.g == 9.8
    assert c.settings.specific_force_max == pytest.approx(0.9 * 50.0 / 2.0)
    assert c.settings.specific_force_min == pytest.approx(2.0)
    assert c.settings.horizon == 12


# ---------------------------------------------------------------------------------------------
# Admissible forces


def test_polytope_is_an_inner_approximation_that_admits_the_papers_sinusoid():
    tilt, fmin, fmax = np.radians(60.0), 2.0, 21.6
    F, h = specific_force_polytope(tilt, fmin, fmax, G)
    rng = np.random.default_rng(3)
    pts = rng.uniform([-25, -25, 0], [25, 25, 25], size=(200_000, 3))
    inside = np.all(pts @ F.T <= h, axis=1)
    assert inside.sum() > 10_000
    assert all(in_admissible_set(f, tilt, fmin, fmax) for f in pts[inside])
    # the paper's sinusoid needs 12.5 m/s^2 horizontally at 1 g vertically, in any heading
    for psi in np.linspace(0, 2 * np.pi, 73):
        f = np.array([12.5 * np.cos(psi), 12.5 * np.sin(psi), G])
        assert np.all(F @ f <= h)
    # a vertex on the cone/sphere circle lies on the boundary, hover strictly inside
    vertex = fmax * np.array([np.sin(tilt), 0.0, np.cos(tilt)])
    assert np.max(F @ vertex - h) == pytest.approx(0.0, abs=1e-9)
    assert np.max(F @ (G * EZ) - h) < -1.0
    # beyond the tilt limit is outside
    assert np.any(F @ np.array([np.tan(np.radians(61.0)) * G, 0, G]) > h)


def test_saturation_lands_in_the_admissible_set_and_keeps_inside_points():
    tilt, fmin, fmax = np.radians(50.0), 1.0, 20.0
    rng = np.random.default_rng(4)
    for f in rng.normal(scale=20.0, size=(500, 3)):
        out = saturate_specific_force(f, tilt, fmin, fmax)
        assert in_admissible_set(out, tilt, fmin, fmax)
        if in_admissible_set(f, tilt, fmin, fmax, tol=0.0):
            np.testing.assert_allclose(out, f)


# ---------------------------------------------------------------------------------------------
# The optimisation problem


def _riccati_first_gain(A, B, Q, R, P, n):
    """Backwards Riccati recursion of the finite-horizon LQR (stage cost on x_1..x_{n-1})."""
    Pk = P
    K = None
    for _ in range(n):
        K = np.linalg.solve(R + B.T @ Pk @ B, B.T @ Pk @ A)
        Pk = Q + A.T @ Pk @ (A - B @ K)
    return K


def test_unconstrained_first_move_is_the_lqr_gain():
    s = MPCSettings(horizon=15, control_horizon=15)
    mpc = CondensedMPC(s)
    K = mpc.first_move_gain()
    A, B = double_integrator(s.dt)
    K_lqr, _, _ = control.dlqr(A, B, s.Q, s.R)
    np.testing.assert_allclose(K, K_lqr, rtol=1e-9, atol=1e-9)
    # with frame rotation the terminal weight is no longer stationary: finite-horizon LQR
    smp = Helix(r=3.0, c=0.5, w=1.5).sample(0.3)
    Ar, Br = nominal_model(smp, s.dt)
    K_rot = mpc.first_move_gain(StageModels(Ar, Br))
    np.testing.assert_allclose(K_rot, _riccati_first_gain(Ar, Br, s.Q, s.R, mpc.P, 15), atol=1e-9)
    assert np.max(np.abs(K_rot - K_lqr)) > 1e-4  # the rotation does change the gain
    # the DAQP solution of the unconstrained problem applies exactly that gain
    e0 = np.array([0.05, -0.03, 0.02, 0.01, 0.0, -0.02])
    sol = mpc.solve(e0, StageModels(Ar, Br), np.broadcast_to(smp.R, (15, 3, 3)), np.zeros((15, 3)))
    assert sol.ok
    np.testing.assert_allclose(sol.u[0], -K_rot @ e0, atol=1e-9)


def test_control_horizon_gain_matches_a_least_squares_solution():
    s = MPCSettings(horizon=12, control_horizon=4, Q=(30, 20, 10, 3, 2, 1), R=(1.0, 2.0, 0.5))
    mpc = CondensedMPC(s)
    A, B = double_integrator(s.dt)
    Qh, Rh, Ph = (np.linalg.cholesky(M).T for M in (s.Q, s.R, mpc.P))

    def residual(e0, U):  # stacked weighted residuals, simulated stage by stage
        e, out = e0, []
        for i in range(12):
            e = A @ e + B @ U[min(i, 3)]
            out.append((Ph if i == 11 else Qh) @ e)
        out += [Rh @ U[j] for j in range(4)]
        return np.concatenate(out)

    K = np.zeros((3, 6))
    for col in range(6):
        e0 = np.eye(6)[col]
        base = residual(e0, np.zeros((4, 3)))
        J = np.column_stack([residual(e0, np.eye(12)[k].reshape(4, 3)) - base for k in range(12)])
        U = np.linalg.lstsq(J, -base, rcond=None)[0]
        K[:, col] = -U[:3]
    np.testing.assert_allclose(mpc.first_move_gain(), K, atol=1e-8)


def test_condensing_lti_and_ltv_paths_agree_with_simulation():
    s = MPCSettings(horizon=10, control_horizon=4)
    mpc = CondensedMPC(s)
    rng = np.random.default_rng(5)
    A = np.eye(6) + 0.01 * rng.normal(size=(6, 6))
    B = 0.01 * rng.normal(size=(6, 3))
    d = 0.01 * rng.normal(size=6)
    e0 = rng.normal(size=6)
    U = rng.normal(size=(4, 3))
    for models in (
        StageModels(A, B, d),
        StageModels(np.broadcast_to(A, (10, 6, 6)), B, d),
        StageModels(A, B, np.broadcast_to(d, (10, 6))),
    ):
        free, Gam, _ = mpc.condense(e0, models)
        pred = free + Gam @ U.reshape(-1)
        e = e0
        for i in range(10):
            e = A @ e + B @ U[min(i, 3)] + d
            np.testing.assert_allclose(pred[i], e, atol=1e-12)
    # genuinely stage-varying models
    As = np.eye(6) + 0.01 * rng.normal(size=(10, 6, 6))
    Bs = 0.01 * rng.normal(size=(10, 6, 3))
    ds = 0.01 * rng.normal(size=(10, 6))
    free, Gam, _ = mpc.condense(e0, StageModels(As, Bs, ds))
    pred = free + Gam @ U.reshape(-1)
    e = e0
    for i in range(10):
        e = As[i] @ e + Bs[i] @ U[min(i, 3)] + ds[i]
        np.testing.assert_allclose(pred[i], e, atol=1e-12)


def _random_problem(rng, n_p, time_varying):
    helix = Helix(r=15.0, c=2.0, w=0.5)
    t0 = rng.uniform(0, 10)
    samples = [helix.sample(t0 + 0.01 * i) for i in range(n_p)]
    R = np.stack([smp.R for smp in samples])
    # a feed-forward demanding large tilts so that the force polytope binds
    a_ff = np.stack([smp.a for smp in samples]) + rng.normal(scale=6.0, size=3)
    A0, B0 = nominal_model(samples[0], 0.01)
    if time_varying:
        A = A0 + 1e-3 * rng.normal(size=(n_p, 6, 6))
        B = B0 + 1e-4 * rng.normal(size=(n_p, 6, 3))
        d = 1e-3 * rng.normal(size=(n_p, 6))
    else:
        A, B, d = A0, B0, 1e-3 * rng.normal(size=6)
    e0 = rng.normal(size=6) * np.array([1.0, 1.0, 1.0, 2.0, 2.0, 2.0])
    return e0, StageModels(A, B, d), R, a_ff


@pytest.mark.parametrize(
    "settings",
    [
        dict(horizon=12, control_horizon=12),
        dict(horizon=15, control_horizon=5),
        dict(horizon=10, control_horizon=10, soft_position_bound=(0.5, 0.3, np.inf)),
    ],
    ids=["full", "held", "soft"],
)
def test_daqp_and_ipopt_give_the_same_first_move(settings):
    s = MPCSettings(**settings)
    mpc = CondensedMPC(s)
    rng = np.random.default_rng(6)
    n_active_cases = 0
    for trial in range(8):
        e0, models, R, a_ff = _random_problem(rng, s.horizon, time_varying=trial % 2 == 1)
        qd = mpc.solve(e0, models, R, a_ff, solver="daqp")
        qi = mpc.solve(e0, models, R, a_ff, solver="ipopt")
        assert qd.ok and qi.ok, (qd.status, qi.status)
        np.testing.assert_allclose(qd.u[0], qi.u[0], atol=1e-4)
        data = mpc.qp(e0, models, R, a_ff)
        z = (
            np.concatenate((qd.u.reshape(-1), [qd.slack]))
            if s.soft_position_bound is not None
            else qd.u.reshape(-1)
        )
        slack = data.b - data.A @ z
        assert slack.min() > -1e-6  # DAQP's answer is feasible
        n_active_cases += bool(np.any(np.abs(slack[: s.horizon * mpc.F.shape[0]]) < 1e-7))
        # and the unconstrained move would have violated the force polytope when active
    assert n_active_cases >= 3  # the comparison covered active force constraints


def test_soft_bound_slack_is_used_only_when_needed():
    s = MPCSettings(horizon=10, control_horizon=10, soft_position_bound=(0.2, 0.2, 0.2))
    mpc = CondensedMPC(s)
    A, B = double_integrator(s.dt)
    R = np.broadcast_to(np.eye(3), (10, 3, 3))
    small = mpc.solve(np.array([0.05, 0, 0, 0, 0, 0.0]), StageModels(A, B), R, np.zeros((10, 3)))
    assert small.ok and small.slack == pytest.approx(0.0, abs=1e-9)
    big = mpc.solve(np.array([1.0, 0, 0, 0, 0, 0.0]), StageModels(A, B), R, np.zeros((10, 3)))
    # the error cannot drop from 1 m to 0.2 m in 0.1 s under the force limits
    assert big.ok and big.slack > 0.1


# ---------------------------------------------------------------------------------------------
# The controller in closed loop (inertial double integrator with the master's delay FIFO)


@pytest.mark.parametrize("options", [dict(), dict(model="lti")], ids=["ltv", "lti"])
def test_closed_loop_converges_on_a_helix_and_respects_the_limits(options):
    ctrl = IGCMPCController(**options)
    ref = Helix()
    errs, cmds = simulate(ctrl, ref, 6.0, p_off=(0.5, -0.3, 0.2))
    assert errs[0] > 0.3
    assert errs[-100:].max() < 2e-3
    s = ctrl.settings
    for a in cmds:
        assert in_admissible_set(
            a + G * EZ, s.tilt_max, s.specific_force_min, s.specific_force_max, tol=1e-6
        )
    assert ctrl.stats["fallbacks"] == 0
    assert ctrl.stats["solves"] == len(cmds)
    assert ctrl.stats["path_distance"] < 2e-3


def test_lti_and_ltv_agree_where_the_frame_turns_uniformly():
    # the helix's Frenet frame turns at a constant rate: every stage has the same model, so
    # the LTI path (first stage for all) and the LTV path (condensed stage by stage) coincide
    ref = Helix()
    rng = np.random.default_rng(9)
    lti, ltv = IGCMPCController(model="lti"), IGCMPCController(model="ltv")
    for _ in range(5):
        t = 0.01 * rng.integers(0, 1000)
        smp = ref.sample(t)
        obs = Observation(
            t=t,
            p=smp.p + rng.normal(scale=0.3, size=3),
            v=smp.v + rng.normal(scale=0.3, size=3),
            pending=tuple(smp.a + rng.normal(scale=0.5, size=(5, 3))),
        )
        np.testing.assert_allclose(lti.make_step(obs, ref), ltv.make_step(obs, ref), atol=1e-9)


def test_c2d_discretisation_flies_like_the_transport_model():
    # the two discretisations differ by O(|omega| dt^2) in B: nearly the same loop
    e1, c1 = simulate(IGCMPCController(discretisation="c2d"), Helix(), 1.5, p_off=(0.5, -0.3, 0.2))
    e2, c2 = simulate(IGCMPCController(), Helix(), 1.5, p_off=(0.5, -0.3, 0.2))
    assert np.abs(c1 - c2).max() < 0.02 * np.abs(c2).max()
    assert np.abs(e1 - e2).max() < 1e-3


def test_delay_compensation_predicts_the_state_at_the_first_stage():
    seen = []

    def spy(ctx: CorrectionContext):
        seen.append((ctx.t0, ctx.e0.copy(), np.concatenate((ctx.p, ctx.v))))
        return None

    ctrl = IGCMPCController(model_correction=spy)
    ref = Helix()
    dt, delay = 0.01, 5
    simulate(ctrl, ref, 1.0, p_off=(0.3, 0.2, -0.1))
    # re-run the same loop and record the true error state at each time
    ctrl2 = IGCMPCController()
    s0 = ref.sample(0.0)
    p, v = s0.p + np.array([0.3, 0.2, -0.1]), s0.v.copy()
    fifo = [s0.a.copy() for _ in range(delay)]
    true_e, true_x = {}, {}
    for k in range(100):
        smp = ref.sample(k * dt)
        true_e[k] = np.concatenate((smp.R.T @ (p - smp.p), smp.R.T @ (v - smp.v)))
        true_x[k] = np.concatenate((p, v))
        a = ctrl2.make_step(Observation(t=k * dt, p=p, v=v, pending=tuple(fifo), dt=dt), ref)
        fifo.append(a)
        acc = fifo.pop(0)
        p, v = p + dt * v + 0.5 * dt * dt * acc, v + dt * acc
    for k, (t0, e0, x0) in enumerate(seen[: 100 - delay]):
        assert t0 == pytest.approx((k + delay) * dt)
        np.testing.assert_allclose(e0, true_e[k + delay], atol=1e-9)
        np.testing.assert_allclose(x0, true_x[k + delay], atol=1e-9)


def test_controller_follows_the_documented_linear_structure():
    # straight line, constant velocity: frame constant, a_ff = 0; small errors -> no constraint
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    line = SimpleNamespace(
        sample=lambda t: SimpleNamespace(
            t=t,
            s=2.0 * t,
            p=np.array([0.0, 2.0 * t, 5.0]),
            v=np.array([0.0, 2.0, 0.0]),
            a=np.zeros(3),
            j=np.zeros(3),
            R=R,
            T=R[:, 0],
            N=R[:, 1],
            B=R[:, 2],
            kappa=0.0,
            tau=0.0,
            speed=2.0,
            omega=np.zeros(3),
        ),
        project=lambda p, t_hint=None: SimpleNamespace(t=p[1] / 2.0, distance=0.0),
    )
    ctrl = IGCMPCController()
    K = ctrl.first_move_gain()
    Phi, Gam = ctrl.delay_predictor(5)
    rng = np.random.default_rng(7)
    for k in range(5):
        ctrl.reset()
        t = 0.37 + k
        e = rng.normal(scale=0.02, size=6)
        smp = line.sample(t)
        pend = rng.normal(scale=0.1, size=(5, 3))
        obs = Observation(t=t, p=smp.p + R @ e[:3], v=smp.v + R @ e[3:], pending=tuple(pend))
        a = ctrl.make_step(obs, line)
        e0 = Phi @ e + Gam @ (pend @ R).reshape(-1)
        np.testing.assert_allclose(a, -R @ (K @ e0), atol=1e-9)


def test_disturbance_estimate_is_rejected_in_both_modes():
    d = np.array([1.5, -1.0, 0.5])
    ref = Helix()
    errs_blind, _ = simulate(IGCMPCController(disturbance_observer=0.0), ref, 4.0, d_true=d)
    for ff in (True, False):
        ctrl = IGCMPCController(
            use_disturbance_estimate=True, disturbance_observer=0.0, disturbance_feedforward=ff
        )
        errs, _ = simulate(ctrl, ref, 4.0, d_true=d, d_obs=True)
        assert errs[-100:].max() < 2e-3
        assert errs[-100:].max() < 0.1 * errs_blind[-100:].mean()


def test_disturbance_observer_removes_the_offset_without_an_estimate():
    d = np.array([1.5, -1.0, 0.5])
    ref = Helix()
    errs_blind, _ = simulate(IGCMPCController(disturbance_observer=0.0), ref, 5.0, d_true=d)
    ctrl = IGCMPCController(disturbance_observer=5.0)
    errs, _ = simulate(ctrl, ref, 5.0, d_true=d)
    assert errs_blind[-100:].mean() > 0.05  # without it: an offset of about |d| / K_p
    assert errs[-100:].max() < 0.02 * errs_blind[-100:].mean()
    # an estimate in obs.extra takes precedence; use_disturbance_estimate=False ignores it
    ignore = IGCMPCController(use_disturbance_estimate=False, disturbance_observer=0.0)
    errs_ign, _ = simulate(ignore, ref, 5.0, d_true=d, d_obs=True)
    np.testing.assert_allclose(errs_ign, errs_blind, rtol=1e-9)


def _constant_correction(d0, per_stage):
    """A correction that predicts the inertial residual d0 exactly: d_i = B_i R_i^T d0."""

    def correction(ctx):
        B = np.asarray(ctx.nominal.B)
        R = np.asarray(ctx.R)
        if not per_stage:
            B0 = B if B.ndim == 2 else B[0]
            return None, None, B0 @ (R[0].T @ d0)
        n = R.shape[0]
        d = np.einsum("nij,nkj,k->ni", B, R, d0)
        return np.zeros((n, 6, 6)), np.zeros((n, 6, 3)), d

    return correction


@pytest.mark.parametrize(
    ("model", "per_stage"), [("lti", False), ("ltv", True)], ids=["shared", "per-stage"]
)
def test_disturbance_observer_measures_against_the_corrected_model(model, per_stage):
    d0 = np.array([1.5, -1.0, 0.5])
    d1 = np.array([-0.5, 0.3, 0.8])
    ref = Helix()  # the frame turns: R_1 Δe_v / dt must give back the inertial d0
    corr = _constant_correction(d0, per_stage)
    ctrl = IGCMPCController(model=model, model_correction=corr, disturbance_observer=5.0)
    simulate(ctrl, ref, 3.0, d_true=d0)
    np.testing.assert_allclose(ctrl.disturbance_estimate, 0.0, atol=1e-9)
    # the remainder the correction does not explain, and only that
    ctrl = IGCMPCController(model=model, model_correction=corr, disturbance_observer=5.0)
    simulate(ctrl, ref, 3.0, d_true=d0 + d1)
    np.testing.assert_allclose(ctrl.disturbance_estimate, d1, atol=1e-4)
    # against the nominal model: the whole residual (the correction's part counted again)
    nom = IGCMPCController(
        model=model,
        model_correction=corr,
        disturbance_observer=5.0,
        disturbance_observer_model="nominal",
    )
    simulate(nom, ref, 3.0, d_true=d0 + d1)
    np.testing.assert_allclose(nom.disturbance_estimate, d0 + d1, atol=1e-4)
    # without a correction the two observer models are the same
    a = simulate(IGCMPCController(disturbance_observer=5.0), ref, 1.0, d_true=d0)[1]
    b = IGCMPCController(disturbance_observer=5.0, disturbance_observer_model="nominal")
    np.testing.assert_array_equal(a, simulate(b, ref, 1.0, d_true=d0)[1])


def test_disturbance_filter_smooths_a_noisy_estimate():
    d = np.array([1.0, 0.5, -0.5])
    ref = Helix()
    kw = dict(d_true=d, d_obs=True, d_obs_noise=2.0, seed=8)
    opts = dict(use_disturbance_estimate=True, disturbance_observer=0.0)
    _, raw = simulate(IGCMPCController(**opts), ref, 4.0, **kw)
    errs, filt = simulate(IGCMPCController(disturbance_filter=2.0, **opts), ref, 4.0, **kw)
    jitter = lambda a: np.std(np.diff(a[100:], axis=0))  # noqa: E731
    assert jitter(filt) < 0.1 * jitter(raw)
    assert errs[-100:].mean() < 0.05  # still compensates the mean disturbance


def test_feedforward_lead_compensates_an_inner_loop_lag():
    ref = Helix(r=10.0, w=0.8)  # 6.4 m/s^2 centripetal, jerk 5.1 m/s^3
    tail = slice(-300, None)
    off = dict(disturbance_observer=0.0)  # the lead alone, no disturbance estimation
    e0, _ = simulate(IGCMPCController(**off), ref, 6.0, lag=0.06)
    e1, _ = simulate(IGCMPCController(feedforward_lead=0.06, **off), ref, 6.0, lag=0.06)
    assert e1[tail].mean() < 0.3 * e0[tail].mean()
    # on a plant without the lag the lead is a small mismatch of its own
    e2, _ = simulate(IGCMPCController(feedforward_lead=0.06, **off), ref, 6.0)
    assert e2[tail].mean() > 10 * simulate(IGCMPCController(**off), ref, 6.0)[0][tail].mean()


def test_ipopt_controller_matches_the_daqp_controller():
    ref = Helix()
    a = IGCMPCController(horizon=10, control_horizon=5)
    b = IGCMPCController(horizon=10, control_horizon=5, solver="ipopt")
    s0 = ref.sample(0.0)
    for k in range(3):
        t = 0.5 * k
        smp = ref.sample(t)
        obs = Observation(t=t, p=smp.p + np.array([2.0, -1.0, 0.5]), v=smp.v, pending=(s0.a,) * 5)
        np.testing.assert_allclose(a.make_step(obs, ref), b.make_step(obs, ref), atol=1e-4)
    assert b.stats["fallbacks"] == 0 and b.stats["last_status"] == "Solve_Succeeded"


def test_infeasible_problem_falls_back_counted_and_admissible():
    # Held input (N_c = 1) over a horizon where the reference swings +-40 m/s^2 sideways:
    # no single admissible correction exists. The first steps (before the swing) are feasible.
    ref = Wiggle(t1=0.3)
    ctrl = IGCMPCController(horizon=20, control_horizon=1)
    s = ctrl.settings
    statuses = []
    dt = 0.01
    fifo = [np.zeros(3)] * 5
    p, v = ref.sample(0.0).p, ref.sample(0.0).v
    for k in range(60):
        a = ctrl.make_step(Observation(t=k * dt, p=p, v=v, pending=tuple(fifo), dt=dt), ref)
        statuses.append(ctrl.stats["last_status"])
        assert np.all(np.isfinite(a))
        assert in_admissible_set(
            a + G * EZ, s.tilt_max, s.specific_force_min, s.specific_force_max, tol=1e-6
        )
        fifo = [*fifo[1:], a]
        acc = fifo[0]
        p, v = p + dt * v + 0.5 * dt * dt * acc, v + dt * acc
    assert statuses[0] == "optimal"
    fb = [st for st in statuses if st.startswith("fallback")]
    assert ctrl.stats["fallbacks"] == len(fb) > 0
    assert "infeasible" in fb[0]
    assert fb[0].startswith("fallback: shifted plan")
    assert any(st.startswith("fallback: saturated LQR") for st in fb)
    # with a free input per stage the same reference stays feasible (saturated, no fallback)
    ctrl_full = IGCMPCController(horizon=20, control_horizon=20)
    simulate(ctrl_full, ref, 0.6)
    assert ctrl_full.stats["fallbacks"] == 0


def test_bad_observations_raise_naming_the_field():
    ref = Helix()
    ctrl = IGCMPCController()
    smp = ref.sample(0.0)
    good = dict(t=0.0, p=smp.p, v=smp.v, pending=(np.zeros(3),) * 5, dt=0.01)
    with pytest.raises(ValueError, match=r"obs\.p"):
        ctrl.make_step(Observation(**{**good, "p": np.array([np.nan, 0, 0])}), ref)
    with pytest.raises(ValueError, match=r"obs\.v"):
        ctrl.make_step(Observation(**{**good, "v": np.zeros(2)}), ref)
    with pytest.raises(ValueError, match=r"obs\.t"):
        ctrl.make_step(Observation(**{**good, "t": float("inf")}), ref)
    with pytest.raises(ValueError, match=r"obs\.dt"):
        ctrl.make_step(Observation(**{**good, "dt": 0.02}), ref)
    with pytest.raises(ValueError, match=r"obs\.pending"):
        ctrl.make_step(Observation(**{**good, "pending": (np.array([0, np.nan, 0]),)}), ref)
    with pytest.raises(ValueError, match=r'obs\.extra\["d"\]'):
        ctrl.make_step(Observation(**good, extra={"d": [0.0, np.inf, 0.0]}), ref)
    bad_ref = SimpleNamespace(
        sample=lambda t: SimpleNamespace(**{**vars(ref.sample(t)), "p": np.full(3, np.nan)}),
        project=ref.project,
    )
    with pytest.raises(ValueError, match="reference sample is not finite"):
        ctrl.make_step(Observation(**good), bad_ref)
    assert ctrl.stats["solves"] == 0


def test_stage_window_kept_across_steps_is_a_fresh_fill():
    # the ring buffer (prefetched batches, wrap-around of its 64 slots, mirrored rows) against
    # a controller reset before every step, which samples its window afresh; without the
    # observer the command depends on the observation and the reference alone
    from fsigc.paths import get_reference

    ref = get_reference("sinusoid")
    kept = IGCMPCController(disturbance_observer=0.0)
    fresh = IGCMPCController(disturbance_observer=0.0)
    rng = np.random.default_rng(4)
    for k in range(300):
        t = k * 0.01
        smp = ref.sample(t)
        pend = tuple(smp.a + rng.normal(0, 0.3, 3) for _ in range(5))
        obs = Observation(t=t, p=smp.p + rng.normal(0, 0.2, 3), v=smp.v, pending=pend, dt=0.01)
        fresh.reset()
        np.testing.assert_allclose(kept.make_step(obs, ref), fresh.make_step(obs, ref), atol=1e-12)


def test_prefetch_beyond_a_bad_stretch_of_the_reference_is_not_an_error():
    # stages the controller never uses may be prefetched: a reference that is not finite after
    # 0.95 s flies 0.8 s (with the 5-step delay its window reaches 0.94 s) as before, and fails
    # once it needs them
    from fsigc.paths import get_reference

    good = get_reference("sinusoid")

    def sample_many(ts):
        out = dict(good.sample_many(ts))
        out["p"] = np.where((np.asarray(ts) > 0.95)[:, None], np.nan, out["p"])
        return out

    def sample(t):
        smp = good.sample(t)
        return smp if t <= 0.95 else SimpleNamespace(**{**vars_of(smp), "p": np.full(3, np.nan)})

    def vars_of(smp):
        return {f: getattr(smp, f) for f in smp.__slots__}

    ref = SimpleNamespace(sample=sample, sample_many=sample_many, project=good.project)
    ctrl = IGCMPCController()
    for k in range(80):
        smp = good.sample(k * 0.01)
        obs = Observation(t=k * 0.01, p=smp.p, v=smp.v, pending=(smp.a,) * 5, dt=0.01)
        assert np.all(np.isfinite(ctrl.make_step(obs, ref)))
    with pytest.raises(ValueError, match="reference sample is not finite"):
        for k in range(80, 100):
            smp = good.sample(k * 0.01)
            obs = Observation(t=k * 0.01, p=smp.p, v=smp.v, pending=(smp.a,) * 5, dt=0.01)
            ctrl.make_step(obs, ref)


def test_a_non_finite_disturbance_array_is_rejected():
    ref = Helix()
    smp = ref.sample(0.0)
    obs = Observation(
        t=0.0, p=smp.p, v=smp.v, pending=(np.zeros(3),) * 5, dt=0.01,
        extra={"d": np.array([0.0, np.nan, 0.0])},
    )  # fmt: skip
    with pytest.raises(ValueError, match=r'obs\.extra\["d"\]'):
        IGCMPCController().make_step(obs, ref)


def test_projection_diagnostics_equal_the_projection_chain_whenever_read():
    # the step logs the position and projects when stats["path_distance"] or last_projection
    # is read: the values must be those of projecting every step in order, each from the
    # previous foot point advanced by dt (t at the start), read every step or only at the end
    ref = Helix()
    dt = 0.01
    rng = np.random.default_rng(4)
    ctrl_end, ctrl_each = IGCMPCController(), IGCMPCController()
    hint, foot_t = None, None
    s0 = ref.sample(0.0)
    for k in range(60):
        t = k * dt
        smp = ref.sample(t)
        p = smp.p + 0.05 * rng.normal(size=3)
        obs = Observation(t=t, p=p, v=smp.v.copy(), pending=(smp.a,) * 5, dt=dt)
        ctrl_end.make_step(obs, ref)
        ctrl_each.make_step(obs, ref)
        hint = t if foot_t is None else foot_t + dt
        proj = ref.project(p, t_hint=hint)
        foot_t = float(proj.t)
        assert ctrl_each.stats["path_distance"] == float(proj.distance)
        assert ctrl_each.last_projection.t == proj.t
    assert ctrl_end.stats["path_distance"] == float(proj.distance)
    assert dict(ctrl_end.stats)["path_distance"] == float(proj.distance)
    assert ctrl_end.last_projection.t == proj.t
    # a new reference restarts the chain at the step's own time
    line = Helix(r=50.0)
    p = s0.p + 0.1
    ctrl_end.make_step(Observation(t=0.0, p=p, v=s0.v.copy(), pending=(), dt=dt), line)
    assert ctrl_end.stats["path_distance"] == float(line.project(p, t_hint=0.0).distance)
    ctrl_end.reset()
    assert np.isnan(ctrl_end.stats["path_distance"]) and ctrl_end.last_projection is None


def test_a_failing_projection_is_recorded_and_stats_stay_readable():
    # the projection is a diagnostic: a reference whose project() fails must not make the
    # stats unreadable later (print, dict, pickle); the failure is recorded with its time
    import pickle

    class Fragile(Helix):
        def project(self, p, t_hint=None):
            if t_hint is not None and t_hint > 0.3:
                raise RuntimeError("user projection failed")
            return super().project(p, t_hint=t_hint)

    ref, dt = Fragile(), 0.01
    ctrl = IGCMPCController()
    for k in range(60):
        smp = ref.sample(k * dt)
        ctrl.make_step(
            Observation(t=k * dt, p=smp.p + 0.01, v=smp.v.copy(), pending=(smp.a,) * 5, dt=dt), ref
        )
    stats = dict(ctrl.stats)
    assert np.isnan(stats["path_distance"])
    assert "user projection failed" in stats["projection_error"]
    assert repr(ctrl.stats) and ctrl.last_projection is None
    # pickled as the plain dict it shows, without the controller
    back = pickle.loads(pickle.dumps(ctrl.stats))
    assert type(back) is dict and back.keys() == stats.keys()
    assert len(pickle.dumps(ctrl.stats)) < 2000


@pytest.mark.parametrize("n_c", [10, 4])
def test_shared_affine_qp_matches_the_cost_written_out_by_simulation(n_c):
    # a model shared by the horizon with a shared affine term (the NN-MPC's case): the QP's
    # H, f, free response and Gamma against the dynamics simulated input by input and the
    # cost of eq. (6) written out, u_ss from numpy's least squares
    s = MPCSettings(horizon=10, control_horizon=n_c)
    mpc = CondensedMPC(s)
    rng = np.random.default_rng(12)
    e0, models, R, a_ff = _random_problem(rng, s.horizon, time_varying=False)
    A, B, d = models.A, models.B, models.d
    n_p, n_u = s.horizon, 3 * n_c

    def simulate_errors(U):
        e, out = e0.copy(), []
        for i in range(n_p):
            e = A @ e + B @ U[min(i, n_c - 1)] + d
            out.append(e)
        return np.array(out)

    free = simulate_errors(np.zeros((n_c, 3)))
    Gamma = np.stack(
        [(simulate_errors(np.eye(n_u)[j].reshape(n_c, 3)) - free) for j in range(n_u)], axis=-1
    )
    W = [np.asarray(s.Q)] * (n_p - 1) + [mpc.P]
    G = [Gamma[i] for i in range(n_p)]
    u_ss = np.linalg.lstsq(B, -d, rcond=None)[0]
    Rw = np.asarray(s.R)
    H = 2 * sum(G[i].T @ W[i] @ G[i] for i in range(n_p)) + 2 * np.kron(np.eye(n_c), Rw)
    f = 2 * sum(G[i].T @ W[i] @ free[i] for i in range(n_p)) - 2 * np.tile(Rw @ u_ss, n_c)
    data = mpc.qp(e0, models, R, a_ff)
    np.testing.assert_allclose(data.free_response, free, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(data.Gamma, Gamma, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(data.H, H, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(data.f, f, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("n_c", [10, 4], ids=["full", "held"])
def test_daqp_solve_equals_a_direct_daqp_call_with_and_without_active_constraints(n_c):
    # the solve checks the unconstrained optimum stage by stage before calling DAQP (the
    # force rows are built only for DAQP): the solution, exit flag and iteration count must
    # be DAQP's own on the whole QP, active constraints or not, by solve and by solve_cost
    import daqp

    s = MPCSettings(horizon=10, control_horizon=n_c)
    mpc = CondensedMPC(s)
    rng = np.random.default_rng(21)
    seen = set()
    for trial in range(12):
        e0, models, R, a_ff = _random_problem(rng, s.horizon, time_varying=trial % 2 == 1)
        if trial % 3 == 0:
            # mild feed-forward and error: the unconstrained optimum is admissible
            a_ff, e0 = a_ff * 0.05, e0 * 0.1
        data = mpc.qp(e0, models, R, a_ff)
        m = data.A.shape[0]
        x, _, flag, info = daqp.solve(
            data.H, data.f, data.A, data.b, np.full(m, -1e30), np.zeros(m, dtype=np.int32)
        )
        H, f = data.H.copy(), data.f.copy()
        for sol in (mpc.solve(e0, models, R, a_ff), mpc.solve_cost(H, f, R, a_ff)):
            assert sol.exitflag == flag == 1
            assert sol.iterations == info["iterations"]
            np.testing.assert_allclose(sol.u.reshape(-1), x, rtol=1e-9, atol=1e-9)
        seen.add(info["iterations"] == 1)
    assert seen == {True, False}  # both the shortcut and the DAQP call were exercised


def test_correction_acceleration_from_velocity_rows_is_the_full_formula():
    # a correction carrying the velocity rows of [dA_v | dB | d] (the NN's shared one) gives
    # the observer the same acceleration as the (dA, dB, d) formula of the docstring
    class WithRows(tuple):
        pass

    rng = np.random.default_rng(3)
    ctrl = IGCMPCController()
    dA = np.zeros((6, 6))
    dA[:, 3:] = rng.normal(size=(6, 3))
    dB, d = rng.normal(size=(6, 3)), rng.normal(size=6)
    corr = WithRows((dA, dB, d))
    corr.velocity_rows = np.hstack((dA[3:, 3:], dB[3:], d[3:, None]))
    p, v, applied, aff0 = (rng.normal(size=3) for _ in range(4))
    D = rng.normal(size=(11, 24))
    R_all = np.stack(
        [
            np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0, 0, 1.0]])
            for a in rng.normal(size=11)
        ]
    )
    R0 = R_all[0]
    e = np.concatenate((R0.T @ (p - D[0, 0:3]), R0.T @ (v - D[0, 3:6])))
    dv = dA[3:] @ e + dB[3:] @ (R0.T @ (applied - aff0)) + d[3:]
    expected = R_all[1] @ dv / ctrl.settings.dt
    got = ctrl._correction_acceleration(corr, p, v, applied, D, R_all, aff0)
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)


def test_a_reference_with_a_bounded_domain_fails_only_when_a_needed_stage_leaves_it():
    # the stages prefetched ahead may lie beyond a user reference's domain (any exception):
    # the step falls back to the stages it needs and fails only when one of those is outside
    from fsigc.paths import get_reference

    good, t_end = get_reference("sinusoid"), 1.0

    class Table:
        def sample(self, t):
            if t > t_end:
                raise IndexError(f"t={t} beyond the table")
            return good.sample(t)

        def sample_many(self, ts):
            if np.max(ts) > t_end:
                raise IndexError("beyond the table")
            return good.sample_many(ts)

        def project(self, p, t_hint=None):
            return good.project(p, t_hint=t_hint)

    ctrl, ref, dt = IGCMPCController(), Table(), 0.01
    horizon_end = (ctrl.settings.horizon + 5) * dt  # the stages span the delay and N_p
    failed_at = None
    for k in range(100):
        s = good.sample(k * dt)
        try:
            ctrl.make_step(Observation(t=k * dt, p=s.p, v=s.v, pending=(s.a,) * 5, dt=dt), ref)
        except IndexError:
            failed_at = k * dt
            break
    assert failed_at is not None
    assert failed_at + horizon_end > t_end - 1e-9  # a needed stage was beyond the table
    assert failed_at + horizon_end < t_end + 0.1


def test_misshaped_stage_arrays_are_named_before_any_solver_sees_them():
    # DAQP indexes b by the rows of A: a feed-forward of one stage instead of N_p used to
    # reach it with 25 bounds for 250 rows (a crash); now a named error on every path
    s = MPCSettings(horizon=10, control_horizon=10)
    mpc = CondensedMPC(s)
    e0, models, R, a_ff = _random_problem(np.random.default_rng(3), s.horizon, False)
    data = mpc.qp(e0, models, R, a_ff)
    with pytest.raises(ValueError, match=r"a_ff must have shape \(10, 3\), got \(3,\)"):
        mpc.solve(e0, models, R, a_ff[0])
    with pytest.raises(ValueError, match=r"a_ff must have shape \(10, 3\), got \(3,\)"):
        mpc.solve_cost(data.H, data.f, R, a_ff[0])
    with pytest.raises(ValueError, match=r"R_stack must have shape \(10, 3, 3\), got \(3, 3\)"):
        mpc.solve_cost(data.H, data.f, R[0], a_ff)
    with pytest.raises(ValueError, match=r"H_u and f_u must have shapes \(30, 30\) and \(30,\)"):
        mpc.solve_cost(data.H[:3, :3], data.f, R, a_ff)
