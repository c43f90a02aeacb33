"""The attitude layer shared by every high-level controller.

A high-level controller asks for a desired inertial acceleration ``a_des`` (gravity excluded);
this layer turns it into a collective thrust and body torques for the plant, so that every
controller (PID, PID+FS, IGC-MPC, IGC-NNMPC) flies through exactly the same inner loop and the
comparison between them is fair.

Two stages:

1. **Thrust vector with limits.** The force asked of the rotors is
   :math:`F = m (a_{des} + g e_z)` with the *nominal* mass. The vertical component has priority:
   the tilt of :math:`F` from :math:`e_z` is capped at ``max_tilt`` (60° by default: the
   paper's sinusoid needs about 52°) by shrinking the horizontal part, then the magnitude is
   capped at ``thrust_max`` (again shrinking the horizontal part first) and raised to
   ``thrust_min``. The limited vector gives the desired body z axis :math:`b_{3d}`; with the
   yaw reference :math:`\\psi_d` (default 0) it gives the desired attitude :math:`R_d`.
2. **Geometric attitude control on SO(3)** (T. Lee, M. Leok, N. H. McClamroch, "Geometric
   tracking control of a quadrotor UAV on SE(3)", IEEE CDC 2010):

   .. math::

      e_R = \\tfrac12 (R_d^\\top R - R^\\top R_d)^\\vee,\\qquad e_\\Omega = \\Omega,\\qquad
      \\tau = -k_R e_R - k_\\Omega e_\\Omega + \\Omega \\times J \\Omega,

   with the desired angular velocity taken as zero (``a_des`` is piecewise constant over a
   control period, so its derivative is not available) and the thrust of Lee et al.,
   :math:`f = F \\cdot R e_3`, clipped to the thrust limits; torques are clipped per axis to
   ``torque_max``.

The gains are designed per body axis as :math:`k_R = J \\omega_n^2`, :math:`k_\\Omega =
2 \\zeta \\omega_n J`, so the linearised attitude error of each axis obeys
:math:`\\ddot e + 2\\zeta\\omega_n \\dot e + \\omega_n^2 e = 0` (plus the plant's first-order
actuator lag, which the controller does not know). The controller uses the nominal mass and
inertia only: it knows neither the plant's drag nor its actuator lag.

In the co-simulation the attitude loop is evaluated at every FMU sub-step (default 5 sub-steps
of 2 ms per 10 ms control period) on the *true* attitude and body rates: it stands for an
onboard attitude loop with its own IMU. Only the guidance/control layer sees the input delay and
the GNSS-based estimate.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fsigc.control.base import as_vector3

__all__ = [
    "AttitudeCommand",
    "AttitudeController",
    "VehicleParams",
    "quat_to_rotmat",
    "so3_error",
]

_EZ = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class VehicleParams:
    """Nominal vehicle data known to the controllers (the plant may differ).

    Attributes
    ----------
    mass : float
        Mass [kg].
    inertia : tuple of float
        Principal moments of inertia ``(Jxx, Jyy, Jzz)`` [kg m²].
    g : float
        Gravitational acceleration [m/s²].
    thrust_min, thrust_max : float
        Collective thrust limits [N].
    torque_max : float
        Per-axis body torque limit [N m].
    """

    mass: float = 2.5
    inertia: tuple[float, float, float] = (0.1, 0.1, 0.2)
    g: float = 9.81
    thrust_min: float = 0.0
    thrust_max: float = 60.0
    torque_max: float = 2.0

    def __post_init__(self) -> None:
        for name in ("mass", "g", "thrust_max", "torque_max"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and positive, got {value}")
        if len(self.inertia) != 3 or not all(np.isfinite(j) and j > 0 for j in self.inertia):
            raise ValueError(f"inertia must be three positive numbers, got {self.inertia}")
        if not (np.isfinite(self.thrust_min) and 0 <= self.thrust_min < self.thrust_max):
            raise ValueError(
                f"thrust_min must be in [0, thrust_max={self.thrust_max}), got {self.thrust_min}"
            )
        if self.thrust_max <= self.mass * self.g:
            raise ValueError(
                f"thrust_max={self.thrust_max} N cannot hold the vehicle up (m g = "
                f"{self.mass * self.g:.3g} N)"
            )

    @property
    def hover_thrust(self) -> float:
        """Thrust that balances gravity, ``m g`` [N]."""
        return self.mass * self.g


@dataclass(frozen=True)
class AttitudeCommand:
    """Output of one evaluation of the attitude layer.

    Attributes
    ----------
    thrust : float
        Collective thrust command [N].
    torque : numpy.ndarray
        Body torque command (FLU) [N m], shape (3,).
    force : numpy.ndarray
        Limited desired rotor force, inertial frame [N], shape (3,).
    a_cmd : numpy.ndarray
        The acceleration the limited force asks for, ``force / m - g e_z`` [m/s²] (equals
        ``a_des`` when no limit is active).
    R_des : numpy.ndarray
        Desired attitude (body-to-inertial), shape (3, 3).
    e_R : numpy.ndarray
        Attitude error vector of Lee et al., shape (3,).
    """

    thrust: float
    torque: np.ndarray
    force: np.ndarray
    a_cmd: np.ndarray
    R_des: np.ndarray
    e_R: np.ndarray


def quat_to_rotmat(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (body-to-inertial) of a scalar-first quaternion ``(w, x, y, z)``.

    The quaternion is normalised first; a zero or non-finite quaternion raises ``ValueError``.
    """
    q = np.asarray(q, dtype=float)
    if q.shape != (4,):
        raise ValueError(f"q must have shape (4,), got {q.shape}")
    n = float(np.sqrt(q @ q))
    if not np.isfinite(n) or n == 0.0:
        raise ValueError(f"q must be a finite non-zero quaternion, got {q}")
    w, x, y, z = q / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def so3_error(R: np.ndarray, R_des: np.ndarray) -> np.ndarray:
    """Attitude error of Lee et al., :math:`e_R = \\frac12 (R_d^\\top R - R^\\top R_d)^\\vee`."""
    M = R_des.T @ R
    return 0.5 * np.array([M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]])


class AttitudeController:
    """Thrust-vector limits plus the geometric SO(3) attitude controller (Lee et al. 2010).

    Parameters
    ----------
    vehicle : VehicleParams, optional
        Nominal mass, inertia and actuator limits.
    omega_n : tuple of float, optional
        Designed natural frequency of the linearised attitude error per body axis
        ``(roll, pitch, yaw)`` [rad/s].
    zeta : tuple of float, optional
        Designed damping ratio per body axis.
    max_tilt_deg : float, optional
        Largest allowed angle between the thrust direction and the vertical [deg], in (0, 90).

    Notes
    -----
    The default design (``omega_n`` = 25 rad/s on roll and pitch, 0.8 damping) leaves the
    third-order loop with the plant's 15 ms actuator lag stable with margin: the Routh
    condition for :math:`\\tau_a s^3 + s^2 + 2\\zeta\\omega_n s + \\omega_n^2` is
    :math:`\\omega_n < 2\\zeta/\\tau_a` ≈ 107 rad/s.
    """

    def __init__(
        self,
        vehicle: VehicleParams | None = None,
        omega_n: tuple[float, float, float] = (25.0, 25.0, 10.0),
        zeta: tuple[float, float, float] = (0.8, 0.8, 0.9),
        max_tilt_deg: float = 60.0,
    ) -> None:
        self._vehicle = vehicle if vehicle is not None else VehicleParams()
        wn = np.asarray(omega_n, dtype=float)
        zt = np.asarray(zeta, dtype=float)
        if wn.shape != (3,) or not np.all(np.isfinite(wn)) or np.any(wn <= 0):
            raise ValueError(f"omega_n must be three positive numbers, got {omega_n}")
        if zt.shape != (3,) or not np.all(np.isfinite(zt)) or np.any(zt <= 0):
            raise ValueError(f"zeta must be three positive numbers, got {zeta}")
        if not (np.isfinite(max_tilt_deg) and 0 < max_tilt_deg < 90):
            raise ValueError(f"max_tilt_deg must be in (0, 90), got {max_tilt_deg}")
        self.omega_n = wn
        self.zeta = zt
        self.max_tilt = float(np.deg2rad(max_tilt_deg))
        self._tan_tilt = float(np.tan(self.max_tilt))
        self.J = np.asarray(self.vehicle.inertia, dtype=float)
        self.k_R = self.J * wn**2
        self.k_Omega = 2.0 * zt * wn * self.J
        self._Jt = tuple(float(j) for j in self.J)
        self._kRt = tuple(float(k) for k in self.k_R)
        self._kWt = tuple(float(k) for k in self.k_Omega)
        veh = self.vehicle
        self._gains = (
            *self._kRt, *self._kWt, *self._Jt,
            float(veh.torque_max), float(veh.thrust_max), float(veh.thrust_min),
        )  # fmt: skip

    @property
    def vehicle(self) -> VehicleParams:
        """The vehicle the gains and limits were built for (read only: make a new layer to
        change it, since ``J``, the gains and the sub-step's limits derive from it)."""
        return self._vehicle

    # -- stage 1 -----------------------------------------------------------------------------
    def limited_force(self, a_des: np.ndarray) -> np.ndarray:
        """Desired rotor force ``m (a_des + g e_z)`` after the tilt and thrust limits [N].

        Parameters
        ----------
        a_des : numpy.ndarray
            Desired inertial acceleration, gravity excluded [m/s²], shape (3,).

        Returns
        -------
        numpy.ndarray
            The limited force, inertial frame, shape (3,).
        """
        veh = self.vehicle
        F = veh.mass * (np.asarray(a_des, dtype=float) + veh.g * _EZ)
        fz = max(float(F[2]), 1e-3 * veh.hover_thrust)  # the rotors cannot pull down
        fh = F[:2].copy()
        h = float(np.hypot(fh[0], fh[1]))
        h_max = fz * self._tan_tilt
        if fz >= veh.thrust_max:
            fz, h_max = veh.thrust_max, 0.0
        else:
            h_max = min(h_max, float(np.sqrt(veh.thrust_max**2 - fz**2)))
        if h > h_max:
            fh *= h_max / h
        out = np.array([fh[0], fh[1], fz])
        n = float(np.linalg.norm(out))
        if n < veh.thrust_min:
            out *= veh.thrust_min / n
        return out

    def limited_force_many(self, a_des: np.ndarray) -> np.ndarray:
        """:meth:`limited_force` of every row of ``a_des`` (shape (n, 3)), bit for bit.

        The same operations elementwise (NumPy's ``hypot`` and ``sqrt``, Python's ``** 2``, as
        in the scalar method); rows that may meet the ``thrust_min`` floor are redone by the
        scalar method, whose norm NumPy may round differently from a row-wise one.
        """
        veh = self.vehicle
        a = np.asarray(a_des, dtype=float).reshape(-1, 3)
        F = veh.mass * (a + veh.g * _EZ)
        fz = np.maximum(F[:, 2], 1e-3 * veh.hover_thrust)
        fh = F[:, :2].copy()
        h = np.hypot(fh[:, 0], fh[:, 1])
        top = fz >= veh.thrust_max
        fz = np.where(top, veh.thrust_max, fz)
        # Python's float ** 2 (C pow) can differ from x * x by an ulp: square as the scalar does
        fz2 = np.array([x**2 for x in fz.tolist()]).reshape(fz.shape)
        h_max = np.minimum(fz * self._tan_tilt, np.sqrt(veh.thrust_max**2 - fz2))
        h_max[top] = 0.0
        cut = h > h_max
        fh[cut] *= (h_max[cut] / h[cut])[:, None]
        out = np.column_stack((fh, fz))
        if veh.thrust_min > 0.0:
            near = np.flatnonzero(np.linalg.norm(out, axis=1) <= veh.thrust_min * (1 + 1e-9))
            for k in near:
                out[k] = self.limited_force(a[k])
        return out

    @staticmethod
    def desired_rotation(force: np.ndarray, yaw: float) -> np.ndarray:
        """Desired attitude whose body z axis is along ``force`` with heading ``yaw`` [rad].

        Lee et al.'s construction: :math:`b_{2d} = b_{3d} \\times b_{1c} /
        \\|b_{3d} \\times b_{1c}\\|`, :math:`b_{1d} = b_{2d} \\times b_{3d}` with
        :math:`b_{1c} = (\\cos\\psi, \\sin\\psi, 0)`.
        """
        b3 = force / np.linalg.norm(force)
        b1c = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        b2 = np.cross(b3, b1c)
        b2 /= np.linalg.norm(b2)
        b1 = np.cross(b2, b3)
        return np.column_stack((b1, b2, b3))

    # -- stage 2 -----------------------------------------------------------------------------
    def torque(self, R: np.ndarray, omega: np.ndarray, R_des: np.ndarray) -> np.ndarray:
        """Body torque of the geometric controller, clipped per axis to ``torque_max``."""
        return self._torque(so3_error(R, R_des), omega)

    def _torque(self, e_R: np.ndarray, omega: np.ndarray) -> np.ndarray:
        tau = -self.k_R * e_R - self.k_Omega * omega + np.cross(omega, self.J * omega)
        return np.clip(tau, -self.vehicle.torque_max, self.vehicle.torque_max)

    def compute(
        self,
        a_des: np.ndarray,
        q: np.ndarray,
        omega: np.ndarray,
        yaw_des: float = 0.0,
    ) -> AttitudeCommand:
        """Thrust and body torques for a desired acceleration, at the current attitude.

        Parameters
        ----------
        a_des : numpy.ndarray
            Desired inertial acceleration, gravity excluded [m/s²], shape (3,).
        q : numpy.ndarray
            Current attitude, scalar-first quaternion body-to-inertial, shape (4,).
        omega : numpy.ndarray
            Current body angular velocity (FLU) [rad/s], shape (3,).
        yaw_des : float, optional
            Heading reference [rad] (default 0: body x along inertial x, east).

        Returns
        -------
        AttitudeCommand
        """
        a_des = as_vector3(a_des, "a_des")
        omega = as_vector3(omega, "omega")
        if not np.isfinite(yaw_des):
            raise ValueError(f"yaw_des must be finite, got {yaw_des}")
        R = quat_to_rotmat(q)
        force = self.limited_force(a_des)
        R_des = self.desired_rotation(force, float(yaw_des))
        e_R = so3_error(R, R_des)
        tau = self._torque(e_R, omega)
        veh = self.vehicle
        thrust = float(np.clip(force @ R[:, 2], veh.thrust_min, veh.thrust_max))
        a_cmd = force / veh.mass - veh.g * _EZ
        return AttitudeCommand(thrust, tau, force, a_cmd, R_des, e_R)

    def thrust_torque(
        self, a_des: np.ndarray, q: np.ndarray, omega: np.ndarray, yaw_des: float = 0.0
    ) -> tuple[float, float, float, float]:
        """``(thrust, tau_x, tau_y, tau_z)`` of :meth:`compute`, in scalar arithmetic.

        The same as :meth:`substep` on :meth:`setpoint`: it computes exactly what
        :meth:`compute` does (the tests check they agree) without building arrays, and checks
        only that the result is finite (``ValueError`` naming the inputs otherwise). ``q`` is
        assumed of unit norm (the plant's output is).
        """
        sp = self.setpoint(float(a_des[0]), float(a_des[1]), float(a_des[2]), yaw_des)
        q4 = (float(q[0]), float(q[1]), float(q[2]), float(q[3]))
        return self.substep(sp, q4, (float(omega[0]), float(omega[1]), float(omega[2])))

    def setpoint(self, ax: float, ay: float, az: float, yaw_des: float = 0.0) -> tuple[float, ...]:
        """The part of :meth:`thrust_torque` that depends on ``a_des`` and the heading only.

        The co-simulation holds ``a_des`` over a control period and evaluates the attitude loop
        at every FMU sub-step: this stage (the limited force and the desired body axes) is
        computed once per period, :meth:`substep` at every sub-step.

        Parameters
        ----------
        ax, ay, az : float
            Desired inertial acceleration, gravity excluded [m/s²].
        yaw_des : float, optional
            Heading reference [rad].

        Returns
        -------
        tuple of float
            Opaque to callers (pass it to :meth:`substep`): the limited force [N], the desired
            body axes (columns of :math:`R_d`), the input (for error messages) and this
            controller's gains and limits, so that a sub-step unpacks one tuple.
        """
        veh = self.vehicle
        m, g, tmax, tmin = veh.mass, veh.g, veh.thrust_max, veh.thrust_min
        fx, fy, fz = m * ax, m * ay, m * (az + g)
        fz = max(fz, 1e-3 * m * g)
        h = math.hypot(fx, fy)
        if fz >= tmax:
            fz, h_max = tmax, 0.0
        else:
            h_max = min(fz * self._tan_tilt, math.sqrt(tmax * tmax - fz * fz))
        if h > h_max:
            sc = h_max / h
            fx, fy = fx * sc, fy * sc
        n = math.sqrt(fx * fx + fy * fy + fz * fz)
        if n < tmin:
            sc = tmin / n
            fx, fy, fz, n = fx * sc, fy * sc, fz * sc, tmin
        b3x, b3y, b3z = fx / n, fy / n, fz / n
        cy, sy = math.cos(yaw_des), math.sin(yaw_des)
        b2x, b2y, b2z = -b3z * sy, b3z * cy, b3x * sy - b3y * cy
        n2 = math.sqrt(b2x * b2x + b2y * b2y + b2z * b2z)
        b2x, b2y, b2z = b2x / n2, b2y / n2, b2z / n2
        b1x, b1y, b1z = b2y * b3z - b2z * b3y, b2z * b3x - b2x * b3z, b2x * b3y - b2y * b3x
        return (fx, fy, fz, b1x, b1y, b1z, b2x, b2y, b2z, b3x, b3y, b3z, ax, ay, az, *self._gains)

    def substep(
        self, sp: tuple[float, ...], q: Sequence[float], omega: Sequence[float]
    ) -> tuple[float, float, float, float]:
        """``(thrust, tau_x, tau_y, tau_z)`` for a :meth:`setpoint` at the current attitude.

        Parameters
        ----------
        sp : tuple of float
            The output of :meth:`setpoint`.
        q : sequence of float
            Current attitude, unit scalar-first quaternion body-to-inertial, length 4 (Python
            floats: the co-simulation passes slices of the plant's output list).
        omega : sequence of float
            Current body angular velocity (FLU) [rad/s], length 3.

        Returns
        -------
        tuple of float

        Raises
        ------
        ValueError
            If the command is not finite.
        """
        (fx, fy, fz, b1x, b1y, b1z, b2x, b2y, b2z, b3x, b3y, b3z, ax, ay, az,
         kr0, kr1, kr2, kw0, kw1, kw2, jx, jy, jz, tmx, tmax, tmin) = sp  # fmt: skip
        w, x, y, z = q
        # columns of R(q)
        r00, r01, r02 = 1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)
        r10, r11, r12 = 2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)
        r20, r21, r22 = 2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)
        # M = R_d^T R, M_ij = b_i . r_j
        m21 = b3x * r10 + b3y * r11 + b3z * r12
        m12 = b2x * r20 + b2y * r21 + b2z * r22
        m02 = b1x * r20 + b1y * r21 + b1z * r22
        m20 = b3x * r00 + b3y * r01 + b3z * r02
        m10 = b2x * r00 + b2y * r01 + b2z * r02
        m01 = b1x * r10 + b1y * r11 + b1z * r12
        ex, ey, ez = 0.5 * (m21 - m12), 0.5 * (m02 - m20), 0.5 * (m10 - m01)
        wx, wy, wz = omega
        tx = -kr0 * ex - kw0 * wx + (wy * jz * wz - wz * jy * wy)
        ty = -kr1 * ey - kw1 * wy + (wz * jx * wx - wx * jz * wz)
        tz = -kr2 * ez - kw2 * wz + (wx * jy * wy - wy * jx * wx)
        tx = tmx if tx > tmx else (-tmx if tx < -tmx else tx)
        ty = tmx if ty > tmx else (-tmx if ty < -tmx else ty)
        tz = tmx if tz > tmx else (-tmx if tz < -tmx else tz)
        thrust = fx * r20 + fy * r21 + fz * r22
        thrust = tmax if thrust > tmax else (tmin if thrust < tmin else thrust)
        if not math.isfinite(thrust + tx + ty + tz):
            a_des = np.array([ax, ay, az])
            raise ValueError(
                f"non-finite attitude command from a_des={a_des}, q={q}, omega={omega}"
            )
        return thrust, tx, ty, tz
