"""The shared attitude layer: limits, geometry, and step responses against the linear design."""

from __future__ import annotations

import control
import numpy as np
import pytest

from fsigc.control.attitude import (
    AttitudeController,
    VehicleParams,
    quat_to_rotmat,
    so3_error,
)


def _rot_axis(axis: int, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


def _quat_axis(axis: int, angle: float) -> np.ndarray:
    q = np.zeros(4)
    q[0] = np.cos(angle / 2)
    q[1 + axis] = np.sin(angle / 2)
    return q


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_quaternion_matches_axis_rotation(axis):
    for ang in (-2.0, 0.3, 1.1):
        np.testing.assert_allclose(quat_to_rotmat(_quat_axis(axis, ang)), _rot_axis(axis, ang))


def test_so3_error_of_axis_rotation_is_sine():
    # e_R = 1/2 (R_d^T R - R^T R_d)^vee = sin(theta) * axis for R = rot(axis, theta), R_d = I
    for axis in range(3):
        e = so3_error(_rot_axis(axis, 0.4), np.eye(3))
        want = np.zeros(3)
        want[axis] = np.sin(0.4)
        np.testing.assert_allclose(e, want, atol=1e-15)


def test_hover_command_is_level_with_hover_thrust():
    att = AttitudeController()
    cmd = att.compute(np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3))
    assert cmd.thrust == pytest.approx(2.5 * 9.81)
    np.testing.assert_allclose(cmd.R_des, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(cmd.torque, 0.0, atol=1e-15)


def test_unlimited_request_passes_through():
    # 5 m/s^2 east at hover: tilt atan(5/9.81) = 27 deg, |F| = 2.5*hypot(5, 9.81) < 60 N
    att = AttitudeController()
    a = np.array([5.0, 0.0, 0.0])
    F = att.limited_force(a)
    np.testing.assert_allclose(F, 2.5 * np.array([5.0, 0.0, 9.81]))
    cmd = att.compute(a, np.array([1.0, 0, 0, 0]), np.zeros(3), yaw_des=0.0)
    np.testing.assert_allclose(cmd.a_cmd, a, atol=1e-12)
    # desired attitude: pitch about +y by atan2(5, 9.81), heading east
    np.testing.assert_allclose(cmd.R_des, _rot_axis(1, np.arctan2(5.0, 9.81)), atol=1e-12)


@pytest.mark.parametrize(
    "a_des",
    [
        [40.0, 0.0, 0.0],  # tilt limit
        [-30.0, 25.0, 5.0],  # tilt and thrust limits
        [3.0, -2.0, 30.0],  # vertical beyond thrust_max
        [10.0, 0.0, -30.0],  # asks the rotors to pull down
        [0.0, 17.0, 0.0],  # just above the 60 deg tilt at hover
    ],
)
def test_limits_respected(a_des):
    veh = VehicleParams()
    att = AttitudeController(veh, max_tilt_deg=60.0)
    F = att.limited_force(np.array(a_des))
    tilt = np.degrees(np.arccos(F[2] / np.linalg.norm(F)))
    assert tilt <= 60.0 + 1e-9
    assert np.linalg.norm(F) <= veh.thrust_max + 1e-9
    assert F[2] > 0
    # the horizontal direction is kept when anything horizontal survives
    h_in = np.array(a_des[:2])
    if np.linalg.norm(F[:2]) > 1e-9:
        cos = F[:2] @ h_in / (np.linalg.norm(F[:2]) * np.linalg.norm(h_in))
        assert cos == pytest.approx(1.0)
    # the vertical component is honoured whenever it fits under thrust_max
    want_fz = veh.mass * (a_des[2] + veh.g)
    if 0 < want_fz <= veh.thrust_max:
        assert F[2] == pytest.approx(want_fz)
    # a tilted vehicle with a big attitude error still gets commands within the limits
    q = _quat_axis(0, 1.2)
    cmd = att.compute(np.array(a_des), q, np.array([3.0, -4.0, 2.0]))
    assert veh.thrust_min <= cmd.thrust <= veh.thrust_max
    assert np.all(np.abs(cmd.torque) <= veh.torque_max)


def test_bad_inputs_name_the_field():
    att = AttitudeController()
    with pytest.raises(ValueError, match="a_des"):
        att.compute(np.array([np.nan, 0, 0]), np.array([1.0, 0, 0, 0]), np.zeros(3))
    with pytest.raises(ValueError, match="q "):
        att.compute(np.zeros(3), np.zeros(4), np.zeros(3))
    with pytest.raises(ValueError, match="max_tilt_deg"):
        AttitudeController(max_tilt_deg=95.0)
    with pytest.raises(ValueError, match="thrust_max"):
        VehicleParams(thrust_max=20.0)  # below m g
    with pytest.raises(ValueError, match="omega_n"):
        AttitudeController(omega_n=(25.0, -1.0, 10.0))


# ---- closed-loop step responses on an independent rigid-body integrator ----------------------


def _rigid_body_rates(q, w, tau, J):
    qw, qx, qy, qz = q
    dq = 0.5 * np.array(
        [
            -qx * w[0] - qy * w[1] - qz * w[2],
            qw * w[0] + qy * w[2] - qz * w[1],
            qw * w[1] + qz * w[0] - qx * w[2],
            qw * w[2] + qx * w[1] - qy * w[0],
        ]
    )
    dw = (tau - np.cross(w, J * w)) / J
    return dq, dw


def _attitude_step(axis, angle0, tau_act, t_end=0.6, h_ctrl=0.002, n_int=8):
    """Hold a_des = 0 from an initial rotation about ``axis``; returns times and angles."""
    att = AttitudeController()
    J = att.J
    q = _quat_axis(axis, angle0)
    w = np.zeros(3)
    tau_app = np.zeros(3)
    ts, angs, taus = [0.0], [angle0], []
    hi = h_ctrl / n_int

    def f(q_, w_, ta_, tau_cmd):
        dq, dw = _rigid_body_rates(q_, w_, ta_, J)
        dta = (tau_cmd - ta_) / tau_act if tau_act > 0 else np.zeros(3)
        return dq, dw, dta

    for k in range(round(t_end / h_ctrl)):
        tau_cmd = att.compute(np.zeros(3), q, w).torque
        taus.append(tau_cmd)
        for _ in range(n_int):  # RK4 on (q, w, tau_app) with the command held
            ta0 = tau_cmd if tau_act == 0 else tau_app
            k1 = f(q, w, ta0, tau_cmd)
            k2 = f(q + hi / 2 * k1[0], w + hi / 2 * k1[1], ta0 + hi / 2 * k1[2], tau_cmd)
            k3 = f(q + hi / 2 * k2[0], w + hi / 2 * k2[1], ta0 + hi / 2 * k2[2], tau_cmd)
            k4 = f(q + hi * k3[0], w + hi * k3[1], ta0 + hi * k3[2], tau_cmd)
            q = q + hi / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            w = w + hi / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
            tau_app = ta0 + hi / 6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
            q /= np.linalg.norm(q)
        ts.append((k + 1) * h_ctrl)
        angs.append(2 * np.arctan2(q[1 + axis], q[0]))
    return np.array(ts), np.array(angs), np.array(taus)


@pytest.mark.parametrize("axis", [0, 2])
def test_small_step_follows_designed_second_order(axis):
    att = AttitudeController()
    wn, zeta = att.omega_n[axis], att.zeta[axis]
    e0 = 0.02
    t, ang, taus = _attitude_step(axis, e0, tau_act=0.0)
    assert np.max(np.abs(taus)) < att.vehicle.torque_max  # the linear regime
    # designed response e'' + 2 zeta wn e' + wn^2 e = 0 from (e0, 0), via python-control
    sys = control.ss([[0, 1], [-(wn**2), -2 * zeta * wn]], [[0], [0]], [[1, 0]], [[0]])
    want = control.initial_response(sys, T=t, X0=[e0, 0.0]).outputs
    # the 2 ms zero-order hold costs a little phase: a few percent of the initial error
    assert np.max(np.abs(ang - want)) < 0.05 * e0
    assert abs(ang[-1]) < 0.01 * e0


def test_small_step_with_actuator_lag_follows_third_order():
    att = AttitudeController()
    wn, zeta, tau = att.omega_n[0], att.zeta[0], 0.015
    e0 = 0.02
    t, ang, _ = _attitude_step(0, e0, tau_act=tau)
    # states (e, e', u/J): u' = (-wn^2 e - 2 zeta wn e' - u) / tau
    A = [[0, 1, 0], [0, 0, 1], [-(wn**2) / tau, -2 * zeta * wn / tau, -1 / tau]]
    sys = control.ss(A, np.zeros((3, 1)), [[1, 0, 0]], [[0]])
    want = control.initial_response(sys, T=t, X0=[e0, 0.0, 0.0]).outputs
    assert np.max(np.abs(ang - want)) < 0.05 * e0
    # and it is genuinely slower than the lag-free design: the lag is visible
    sys2 = control.ss([[0, 1], [-(wn**2), -2 * zeta * wn]], [[0], [0]], [[1, 0]], [[0]])
    no_lag = control.initial_response(sys2, T=t, X0=[e0, 0.0]).outputs
    assert np.max(np.abs(ang - no_lag)) > 0.05 * e0


def test_large_step_saturates_but_converges():
    att = AttitudeController()
    _, ang, taus = _attitude_step(0, 0.8, tau_act=0.015, t_end=1.2, n_int=4)
    assert np.max(np.abs(taus)) == pytest.approx(att.vehicle.torque_max)
    assert np.all(np.abs(taus) <= att.vehicle.torque_max)
    assert abs(ang[-1]) < 1e-3
    assert np.max(np.abs(ang)) <= 0.8 + 1e-9


# ---- the same loop closed on the plant FMU (2 ms sub-steps, as in the co-simulation) ---------


@pytest.fixture(scope="module")
def plant():
    from fsigc.fmu.locate import fmu_path
    from fsigc.simulation.plant import PlantFMU

    pl = PlantFMU(fmu_path(fmi_version=2))
    yield pl
    pl.close()


def _fmu_loop(plant, a_des, start, n, h=0.002):
    from fsigc.simulation.plant import OUTPUTS

    att = AttitudeController()
    plant.start({"z0": 10.0, "thrust0": 2.5 * 9.81, **start})
    y = plant.outputs()
    rows = [y]
    for _ in range(n):
        thrust, tx, ty, tz = att.thrust_torque(np.asarray(a_des, float), y[6:10], y[13:16])
        plant.step([thrust, tx, ty, tz, 0.0, 0.0, 0.0], h)
        y = plant.outputs()
        rows.append(y)
    plant.stop()
    out = np.array(rows)
    return {name: out[:, i] for i, name in enumerate(OUTPUTS)}, h * np.arange(n + 1)


def test_fmu_roll_step_follows_the_third_order_design(plant):
    e0 = 0.02
    y, t = _fmu_loop(plant, [0.0, 0.0, 0.0], {"qw0": np.cos(e0 / 2), "qx0": np.sin(e0 / 2)}, 300)
    wn, zeta, tau = 25.0, 0.8, 0.015
    A = [[0, 1, 0], [0, 0, 1], [-(wn**2) / tau, -2 * zeta * wn / tau, -1 / tau]]
    sys = control.ss(A, np.zeros((3, 1)), [[1, 0, 0]], [[0]])
    want = control.initial_response(sys, T=t, X0=[e0, 0.0, 0.0]).outputs
    assert np.max(np.abs(y["roll"] - want)) < 0.05 * e0
    assert np.max(np.abs(y["torque_x"])) < 2.0  # linear regime


def test_fmu_small_acceleration_step_has_the_designed_lag(plant):
    # a small step in a_des: the achieved thrust acceleration follows with an equivalent
    # first-order lag (area above the unit step) of 2 zeta / wn horizontally (the actuator lag
    # sits inside the attitude loop) and tau_act vertically (thrust acts directly)
    from fsigc.control.registry import ControllerContext

    lag = ControllerContext().accel_lag  # what controllers are told to expect
    assert lag == pytest.approx((2 * 0.8 / 25.0, 2 * 0.8 / 25.0, 0.015))
    h = 0.002
    for a_des, axis in (([0.2, 0.0, 0.0], 0), ([0.0, 0.2, 0.0], 1), ([0.0, 0.0, 0.5], 2)):
        want = lag[axis]
        y, _ = _fmu_loop(plant, a_des, {}, 400, h)
        q = np.column_stack([y["qw"], y["qx"], y["qy"], y["qz"]])
        acc = np.array(
            [quat_to_rotmat(qk)[:, 2] * T / 2.5 for qk, T in zip(q, y["thrust"], strict=True)]
        )
        acc[:, 2] -= 9.81
        unit = acc[:, axis] / a_des[axis]
        area = np.sum(1.0 - unit[1:]) * h + h / 2  # trapezoid from the held step at t = 0
        assert area == pytest.approx(want, rel=0.1)
        assert unit[-1] == pytest.approx(1.0, abs=0.02)


# ---- the nominal vehicle is the FMU's: constants copied by hand, tied here ----------------------

# VehicleParams field (or registry constant) -> the FMU parameter it was copied from
_NOMINAL_FROM_FMU = {
    "mass": "mass",
    "g": "g",
    "thrust_min": "thrust_min",
    "thrust_max": "thrust_max",
    "torque_max": "torque_max",
}


def _nominal_values():
    from fsigc.control.registry import NOMINAL_ACTUATOR_LAG

    vp = VehicleParams()
    out = {fmu: getattr(vp, field) for field, fmu in _NOMINAL_FROM_FMU.items()}
    out.update(zip(("Jxx", "Jyy", "Jzz"), vp.inertia, strict=True))
    out["tau_act"] = NOMINAL_ACTUATOR_LAG
    return out


@pytest.mark.parametrize("fmi_version", [2, 3])
def test_nominal_vehicle_equals_the_fmu_model_description_start_values(fmi_version):
    import fmpy

    from fsigc.fmu.locate import fmu_path

    md = fmpy.read_model_description(str(fmu_path(fmi_version)))
    start = {v.name: v.start for v in md.modelVariables if v.causality == "parameter"}
    for name, value in _nominal_values().items():
        assert name in start, f"the FMU has no parameter {name!r}"
        assert float(start[name]) == value, f"{name}: FMU start {start[name]}, nominal {value}"


def test_nominal_vehicle_equals_the_fmu_binary_defaults(tmp_path):
    # the XML start values are written by hand next to model.c: read what the compiled model
    # itself holds when nobody sets a parameter (FMI 2: readable in initialisation mode)
    import fmpy
    from fmpy.fmi2 import FMU2Slave

    from fsigc.fmu.locate import fmu_path

    path = str(fmu_path(2))
    md = fmpy.read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    nominal = _nominal_values()
    unzip = fmpy.extract(path, unzipdir=str(tmp_path / "fmu"))
    slave = FMU2Slave(
        guid=md.guid,
        unzipDirectory=unzip,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="nominal",
    )
    slave.instantiate()
    try:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        got = dict(zip(nominal, slave.getReal([vr[n] for n in nominal]), strict=True))
        slave.exitInitializationMode()
        slave.terminate()
    finally:
        slave.freeInstance()
    assert got == nominal


# ---- the co-simulation's scalar fast path against the array implementation ------------------


def _random_commands(rng: np.random.Generator, n: int) -> np.ndarray:
    """Accelerations from gentle to far beyond the tilt, thrust and pull-down limits."""
    scale = rng.choice([0.5, 5.0, 40.0], size=(n, 1))
    return rng.normal(size=(n, 3)) * scale


@pytest.mark.parametrize("thrust_min", [0.0, 3.0])
def test_scalar_setpoint_and_substep_equal_compute(thrust_min):
    """thrust_torque (setpoint once, substep per FMU step) against the array-based compute."""
    att = AttitudeController(VehicleParams(thrust_min=thrust_min))
    rng = np.random.default_rng(4)
    for a in _random_commands(rng, 300):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        w = rng.normal(size=3) * 2.0
        yaw = float(rng.uniform(-np.pi, np.pi))
        cmd = att.compute(a, q, w, yaw_des=yaw)
        sp = att.setpoint(*a.tolist(), yaw)
        got = att.substep(sp, q.tolist(), w.tolist())
        assert got == att.thrust_torque(a, q, w, yaw)
        np.testing.assert_allclose(got[0], cmd.thrust, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(got[1:], cmd.torque, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(sp[:3], cmd.force, rtol=1e-12, atol=1e-12)
        # the desired axes are the columns of compute's R_des
        np.testing.assert_allclose(np.reshape(sp[3:12], (3, 3)).T, cmd.R_des, atol=1e-12)


@pytest.mark.parametrize("thrust_min", [0.0, 3.0, 20.0])
def test_limited_force_many_is_limited_force_row_by_row_bit_for_bit(thrust_min):
    att = AttitudeController(VehicleParams(thrust_min=thrust_min))
    rng = np.random.default_rng(9)
    a = np.vstack(
        [
            _random_commands(rng, 10000),
            [[0.0, 0.0, 0.0], [40.0, 0.0, 0.0], [0.0, 0.0, 30.0], [10.0, 0.0, -30.0]],
            [[0.0, 0.0, -9.81], [0.0, 0.0, -9.0], [1e-3, 0.0, -9.81]],  # near the floors
        ]
    )
    want = np.array([att.limited_force(row) for row in a])
    got = att.limited_force_many(a)
    assert got.shape == a.shape
    np.testing.assert_array_equal(got, want)


def test_a_non_finite_command_is_a_value_error_naming_the_inputs():
    att = AttitudeController()
    sp = att.setpoint(1e308, 1e308, 0.0)  # finite, but the force overflows
    with pytest.raises(ValueError, match="non-finite attitude command from a_des"):
        att.substep(sp, [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0])


def test_vehicle_is_read_only_so_gains_and_limits_cannot_go_stale():
    from dataclasses import replace

    from fsigc.control.attitude import AttitudeController, VehicleParams

    att = AttitudeController(VehicleParams())
    with pytest.raises(AttributeError):
        att.vehicle = replace(att.vehicle, torque_max=0.2)
