"""The LVLH frame of a reference trajectory and its angular velocity and acceleration.

LVLH ``F_l`` (paper Sect. 3.1, architecture.md): x radial outward (Earth centre ->
reference point), z along the angular momentum ``h = r x v``, y = z x x. ``R_l`` maps
LVLH components to ECI components: its columns are the LVLH axes in ECI.

Angular velocity of F_l with respect to F_i. From ``xhat_dot = omega x xhat`` and
``zhat_dot = omega x zhat``, with ``h_dot = r x a``, the LVLH components are (valid for
any trajectory, not only Keplerian ones)::

    omega_x = |r| (a . zhat) / |h|,   omega_y = 0,   omega_z = |h| / |r|^2

For a Keplerian orbit ``a`` is parallel to ``r``, so omega = (|h| / r^2) zhat and
``omega_dot = -2 |h| (r . v) / r^4 zhat`` (the derivative of the brief's h / r^2).
In general (``j`` = jerk, d a / dt)::

    d|h|/dt = zhat . (r x a),   d|r|/dt = (r . v) / |r|
    omega_z_dot = d|h|/dt / r^2 - 2 |h| (r . v) / r^4
    omega_x_dot = (rdot a_z + r (j . zhat - omega_x a . yhat)) / |h| - r a_z d|h|/dt / |h|^2
    omega_dot (ECI) = omega_x_dot xhat + omega_z_dot zhat      (omega x omega = 0)

The functions work on one state at a time with the ``math`` module (a co-simulation step
evaluates one state; numpy's per-call overhead would dominate).
"""

from __future__ import annotations

import math

import numpy as np

from onorbit_cosim.rotations import quat_from_matrix


class DegenerateFrameError(ValueError):
    """LVLH is undefined: position zero, or position parallel to velocity."""


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _axes(r, v):
    h = _cross(r, v)
    rn = math.sqrt(_dot(r, r))
    hn = math.sqrt(_dot(h, h))
    vn = math.sqrt(_dot(v, v))
    if rn == 0.0 or hn <= 1e-12 * rn * max(vn, 1e-300):
        raise DegenerateFrameError(
            "LVLH frame undefined: position is zero or parallel to the velocity "
            f"(|r| = {rn:.6g} m, |r x v| = {hn:.6g} m^2/s)"
        )
    x = (r[0] / rn, r[1] / rn, r[2] / rn)
    z = (h[0] / hn, h[1] / hn, h[2] / hn)
    y = _cross(z, x)
    return x, y, z, rn, hn


def lvlh_axes(r, v) -> np.ndarray:
    """``R_l`` (3x3, LVLH -> ECI): columns x = r/|r|, y = z x x, z = h/|h|."""
    x, y, z, _, _ = _axes(tuple(map(float, r)), tuple(map(float, v)))
    return np.array([x, y, z]).T


def matrix_to_quaternion(R) -> np.ndarray:
    """Quaternion [x, y, z, w] of a rotation matrix (Shepperd, :mod:`onorbit_cosim.rotations`),
    with the sign the method gives."""
    return np.array(quat_from_matrix(R, canonical=False))


def lvlh_quaternion(R_l) -> np.ndarray:
    """Quaternion [x, y, z, w] of ``R_l`` (LVLH -> ECI)."""
    return matrix_to_quaternion(R_l)


def lvlh_kinematics(r, v, a, jerk):
    """``(R_l, omega, omega_dot)``: LVLH attitude (LVLH -> ECI), its angular velocity
    [rad/s] and angular acceleration [rad/s^2] w.r.t. F_i, both in ECI axes.

    ``r``, ``v``, ``a``, ``jerk``: position [m], velocity [m/s], acceleration [m/s^2] and
    jerk [m/s^3] of the reference point in ECI (see the module docstring).
    """
    r = tuple(map(float, r))
    v = tuple(map(float, v))
    a = tuple(map(float, a))
    jerk = tuple(map(float, jerk))
    xh, yh, zh, rn, hn = _axes(r, v)
    rdot = _dot(r, v) / rn
    a_z = _dot(a, zh)
    omega_x = rn * a_z / hn
    omega_z = hn / (rn * rn)
    hn_dot = _dot(zh, _cross(r, a))
    omega_z_dot = hn_dot / (rn * rn) - 2.0 * hn * rdot / rn**3
    a_z_dot = _dot(jerk, zh) - omega_x * _dot(a, yh)
    omega_x_dot = (rdot * a_z + rn * a_z_dot) / hn - rn * a_z * hn_dot / (hn * hn)
    R_l = np.array([xh, yh, zh]).T
    omega = np.array([omega_x * xh[k] + omega_z * zh[k] for k in range(3)])
    omega_dot = np.array([omega_x_dot * xh[k] + omega_z_dot * zh[k] for k in range(3)])
    return R_l, omega, omega_dot


def kepler_acceleration_jerk(r, v, mu: float):
    """Two-body acceleration ``-mu r/r^3`` and its time derivative (jerk), ECI, SI."""
    r = np.asarray(r, dtype=float)
    v = np.asarray(v, dtype=float)
    rn = np.linalg.norm(r)
    a = -mu * r / rn**3
    j = -mu * (v / rn**3 - 3.0 * (r @ v) * r / rn**5)
    return a, j
