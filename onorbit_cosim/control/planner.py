"""Minimum-jerk (quintic) Cartesian trajectories between poses (paper Section 4.4, Fig. 6).

Position: each coordinate is the quintic with the given start position, velocity and
acceleration and zero velocity and acceleration at the goal after ``T`` seconds; from rest
it is the minimum-jerk profile ``x0 + (xT - x0) (10 s^3 - 15 s^4 + 6 s^5)``, ``s = t/T``
(Flash & Hogan 1985).

Orientation: ``R(t) = exp([phi(t)]x) R_0`` with the rotation vector ``phi`` (F_g axes) a
quintic from ``phi(0) = 0`` to ``phi(T) = log(R_goal R_0^T)``, start rate ``omega_0`` and
start acceleration ``omegadot_0`` (exact at phi = 0) and zero rate and acceleration at the
goal. From rest this is the minimum-jerk slerp (one fixed axis). The angular velocity and
acceleration follow exactly from the left Jacobian of SO(3):
``omega = J_l(phi) phidot``, ``omegadot = J_l(phi) phiddot + Jdot_l(phi, phidot) phidot``.

All vectors in F_g; positions m, angles rad, quaternions [x, y, z, w] (frame -> F_g).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation


def quintic_coefficients(x0, v0, a0, x1, T):
    """Coefficients c0..c5 (rows) of x(t) = sum c_k t^k with x(0)=x0, x'(0)=v0, x''(0)=a0,
    x(T)=x1, x'(T)=x''(T)=0; vector-valued (each column a coordinate)."""
    x0, v0, a0, x1 = (np.asarray(v, float) for v in (x0, v0, a0, x1))
    d = x1 - x0 - v0 * T - 0.5 * a0 * T * T
    dv = -v0 - a0 * T
    da = -a0
    # solve [T^3 T^4 T^5; 3T^2 4T^3 5T^4; 6T 12T^2 20T^3] [c3 c4 c5] = [d dv da]
    c3 = (10 * d - 4 * dv * T + 0.5 * da * T * T) / T**3
    c4 = (-15 * d + 7 * dv * T - da * T * T) / T**4
    c5 = (6 * d - 3 * dv * T + 0.5 * da * T * T) / T**5
    return np.array([x0, v0, 0.5 * a0, c3, c4, c5])


def _poly(c, t):
    t = min(max(t, 0.0), np.inf)
    p = c[0] + t * (c[1] + t * (c[2] + t * (c[3] + t * (c[4] + t * c[5]))))
    v = c[1] + t * (2 * c[2] + t * (3 * c[3] + t * (4 * c[4] + 5 * t * c[5])))
    a = 2 * c[2] + t * (6 * c[3] + t * (12 * c[4] + 20 * t * c[5]))
    return p, v, a


def _skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def left_jacobian(phi):
    """J_l(phi) = I + a [phi]x + b [phi]x^2, a = (1-cos)/th^2, b = (th-sin)/th^3."""
    th = np.linalg.norm(phi)
    if th < 1e-4:
        a, b = 0.5 - th * th / 24, 1 / 6 - th * th / 120
    else:
        a, b = (1 - np.cos(th)) / th**2, (th - np.sin(th)) / th**3
    P = _skew(phi)
    return np.eye(3) + a * P + b * P @ P


def left_jacobian_dot(phi, phidot):
    """d/dt J_l(phi(t)) for the rate phidot."""
    th = np.linalg.norm(phi)
    if th < 1e-4:
        a, b = 0.5 - th * th / 24, 1 / 6 - th * th / 120
        da, db = -1 / 12, -1 / 60  # (da/dth)/th and (db/dth)/th, series
        da_dt = da * (phi @ phidot)
        db_dt = db * (phi @ phidot)
    else:
        a, b = (1 - np.cos(th)) / th**2, (th - np.sin(th)) / th**3
        dth = phi @ phidot / th
        da_dt = (th * np.sin(th) - 2 * (1 - np.cos(th))) / th**3 * dth
        db_dt = ((1 - np.cos(th)) * th - 3 * (th - np.sin(th))) / th**4 * dth
    P, Pd = _skew(phi), _skew(phidot)
    return da_dt * P + a * Pd + db_dt * P @ P + b * (Pd @ P + P @ Pd)


@dataclass
class PoseTrajectory:
    """A quintic pose trajectory starting at ``t0`` (see the module docstring)."""

    t0: float
    T: float
    c_pos: np.ndarray  # (6, 3)
    c_rot: np.ndarray  # (6, 3) rotation vector relative to R0
    R0: np.ndarray
    goal: np.ndarray  # (7,) pose

    @classmethod
    def plan(cls, t0, T, pose0, pose_goal, twist0=None, accel0=None) -> PoseTrajectory:
        if not T > 0:
            raise ValueError(f"trajectory duration must be > 0 s, got {T}")
        pose0, pose_goal = np.asarray(pose0, float), np.asarray(pose_goal, float)
        twist0 = np.zeros(6) if twist0 is None else np.asarray(twist0, float)
        accel0 = np.zeros(6) if accel0 is None else np.asarray(accel0, float)
        R0 = Rotation.from_quat(pose0[3:7]).as_matrix()
        R1 = Rotation.from_quat(pose_goal[3:7]).as_matrix()
        phi1 = Rotation.from_matrix(R1 @ R0.T).as_rotvec()
        c_pos = quintic_coefficients(pose0[:3], twist0[:3], accel0[:3], pose_goal[:3], T)
        c_rot = quintic_coefficients(np.zeros(3), twist0[3:], accel0[3:], phi1, T)
        return cls(float(t0), float(T), c_pos, c_rot, R0, pose_goal.copy())

    def evaluate(self, t):
        """(pose (7), twist (6), accel (6)) at time t (held at the goal after t0 + T)."""
        tau = min(max(t - self.t0, 0.0), self.T)
        x, v, a = _poly(self.c_pos, tau)
        phi, phid, phidd = _poly(self.c_rot, tau)
        if t - self.t0 >= self.T:
            v, a, phid, phidd = (np.zeros(3) for _ in range(4))
        Jl = left_jacobian(phi)
        omega = Jl @ phid
        omegadot = Jl @ phidd + left_jacobian_dot(phi, phid) @ phid
        R = Rotation.from_rotvec(phi).as_matrix() @ self.R0
        pose = np.r_[x, Rotation.from_matrix(R).as_quat()]
        return pose, np.r_[v, omega], np.r_[a, omegadot]
