"""What the master's log holds, against independent recomputations (reference samples, the
seeded disturbance stream, the attitude layer), over runs longer than its internal blocks."""

from __future__ import annotations

import numpy as np
import pytest
from sim_helpers import Scripted

from fsigc.control.attitude import AttitudeController
from fsigc.control.pid import PIDController
from fsigc.paths import get_reference
from fsigc.simulation import SimulationError
from fsigc.simulation.master import _NOISE_BLOCK

# long enough to cross the master's blocks of disturbance draws and command rows
DURATION = 0.01 * (2 * _NOISE_BLOCK + 37)


def test_a_dist_is_one_draw_of_three_per_step_from_the_first_spawned_generator(run):
    """The documented seeding: SeedSequence(seed).spawn(2)[0] draws N(0, I_3) each period."""
    seed, noise, const = 21, 0.7, np.array([0.1, -0.2, 0.05])
    log = run(PIDController(), DURATION, seed=seed, noise_acc=noise, const_acc=tuple(const)).log
    rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(2)[0])
    want = np.array([const + noise * rng.standard_normal(3) for _ in range(len(log))])
    np.testing.assert_array_equal(log.a_dist, want)


@pytest.mark.parametrize("name", ["sinusoid", "helix", "climb"])
def test_reference_and_error_columns_are_the_reference_s_samples(run, name):
    ref = get_reference(name)
    log = run(PIDController(), DURATION, ref=ref, seed=2).log
    samples = [ref.sample(t) for t in log.t]
    for col in ("p", "v", "a"):
        want = np.array([getattr(s, col) for s in samples])
        np.testing.assert_allclose(log[f"{col}_ref"], want, rtol=1e-13, atol=1e-12)
    e = log.p - np.array([s.p for s in samples])
    np.testing.assert_allclose(log.e, e, rtol=1e-12, atol=1e-12)
    e_fs = np.array([np.asarray(s.R).T @ e_k for s, e_k in zip(samples, e, strict=True)])
    np.testing.assert_allclose(log.e_fs, e_fs, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(log.t, 0.01 * np.arange(len(log)))


def test_a_cmd_and_first_commands_are_the_attitude_layer_s(run):
    """Commands that hit the tilt and thrust limits; a_cmd = limited_force(a_applied)/m - g."""
    rng = np.random.default_rng(3)
    cmds = rng.normal(size=(600, 3)) * np.array([[15.0, 15.0, 8.0]])
    att = AttitudeController()
    log = run(Scripted(lambda k, obs: cmds[k]), 2.0, attitude=att, noise_acc=0.0).log
    veh = att.vehicle
    want = np.array([att.limited_force(a) / veh.mass - [0.0, 0.0, veh.g] for a in log.a_applied])
    np.testing.assert_array_equal(log.a_cmd, want)
    # the first sub-step's command is the attitude layer's on the logged attitude at t_k
    for k in range(0, len(log), 17):
        got = att.thrust_torque(log.a_applied[k], log.q[k], log.omega[k])
        assert got == (log.thrust_cmd[k], *log.torque_cmd[k])


def test_a_partial_log_is_the_head_of_the_uninterrupted_run(run):
    """A failure after several blocks keeps exactly the complete steps, bit for bit."""
    fail_at = 0.01 * (_NOISE_BLOCK + 40)

    def passing(t, u):
        return u

    def failing(t, u):
        if t >= fail_at:
            raise RuntimeError("actuator gone")
        return u

    full = run(PIDController(), DURATION, seed=5, fault_hook=passing).log
    plain = run(PIDController(), DURATION, seed=5).log
    assert plain.equals(full)  # the hook path and the buffered fast path fly the same
    with pytest.raises(SimulationError, match="actuator gone") as info:
        run(PIDController(), DURATION, seed=5, fault_hook=failing)
    part = info.value.log
    n = round(fail_at / 0.01)
    assert len(part) == n
    for name in full.keys():
        np.testing.assert_array_equal(part[name], full[name][:n], err_msg=name)


def test_the_pending_commands_are_read_only(run):
    """obs.pending is the master's delay FIFO itself: writing into it is refused."""

    def law(k, obs):
        obs.pending[0][0] = 1.0
        return np.zeros(3)

    with pytest.raises(SimulationError, match=r"controller\.make_step.*read-only"):
        run(Scripted(law), 0.1)
