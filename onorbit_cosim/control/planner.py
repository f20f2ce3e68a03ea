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

Cost: the planner slave evaluates at every step (1 kHz) and re-plans at every new camera
goal (30 Hz), so both work on Python floats (numpy on 3-vectors and scipy ``Rotation`` cost
microseconds to a millisecond per call): :meth:`PoseTrajectory.plan` and
:meth:`PoseTrajectory.evaluate_flat`, and the same closed form compiled
(:func:`evaluate_function`: one C call, the same numbers bit for bit) where a C compiler is
there, as is the plan (:func:`plan_function`, the planner slave's re-plan from its desired
state). ``benchmarks/bench_control.py`` prints the planner slave's cost per step,
``benchmarks/bench_python_slaves.py`` it and the other 1 kHz Python slaves against an older
revision.

Tests against independent truths:

- the minimum-jerk closed form (Flash & Hogan):
  ``tests/control/test_planner.py::test_minimum_jerk_profile_from_rest``
- central differences of R(t):
  ``tests/control/test_planner.py::test_angular_rates_are_exact_with_a_moving_start``
"""

from __future__ import annotations

import math

import numpy as np

from onorbit_cosim.rotations import (
    quat_mul,
    quat_normalized,
    quat_to_matrix,
    rotvec_from_unit_quat,
)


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


def _quintic(x0, v0, a0, x1, T) -> tuple[float, ...]:
    """:func:`quintic_coefficients` of one coordinate on Python floats: the same operations
    in the same order (so the same numbers), without numpy's per-call cost."""
    d = x1 - x0 - v0 * T - 0.5 * a0 * T * T
    dv = -v0 - a0 * T
    da = -a0
    c3 = (10 * d - 4 * dv * T + 0.5 * da * T * T) / T**3
    c4 = (-15 * d + 7 * dv * T - da * T * T) / T**4
    c5 = (6 * d - 3 * dv * T + 0.5 * da * T * T) / T**5
    return (x0, v0, 0.5 * a0, c3, c4, c5)


def _quintic_terms(x0, v0, a0, x1, T, T3, T4, T5) -> tuple[float, ...]:
    """:func:`_horner_terms` of :func:`_quintic` in one call, with ``T**3``, ``T**4``,
    ``T**5`` computed once per plan by the caller (the same numbers: the same operations)."""
    d = x1 - x0 - v0 * T - 0.5 * a0 * T * T
    dv = -v0 - a0 * T
    da = -a0
    c2 = 0.5 * a0
    c3 = (10 * d - 4 * dv * T + 0.5 * da * T * T) / T3
    c4 = (-15 * d + 7 * dv * T - da * T * T) / T4
    c5 = (6 * d - 3 * dv * T + 0.5 * da * T * T) / T5
    return (x0, v0, c2, c3, c4, c5, 2 * c2, 3 * c3, 4 * c4, 6 * c3, 12 * c4)


def _horner_terms(c) -> tuple[float, ...]:
    """The per-plan constants of Horner's scheme for ``sum_k c[k] t^k`` and its first two
    derivatives: ``c0..c5, 2 c2, 3 c3, 4 c4, 6 c3, 12 c4`` (each product as the per-step
    expressions formed it, so the evaluation gives the same numbers)."""
    c0, c1, c2, c3, c4, c5 = (float(v) for v in c)
    return (c0, c1, c2, c3, c4, c5, 2 * c2, 3 * c3, 4 * c4, 6 * c3, 12 * c4)


class PoseTrajectory:
    """A quintic pose trajectory starting at ``t0`` (see the module docstring).

    ``cp``, ``cr``: for each of the 3 coordinates, the 6 coefficients ``c0..c5`` of
    ``sum c_k (t - t0)^k`` of the position (m, F_g) and of the rotation vector ``phi``
    relative to the start attitude ``q0`` (rad, F_g axes); ``q0``: the start attitude as a
    unit quaternion [x, y, z, w] (frame -> F_g); ``goal``: the goal pose (7).
    """

    def __init__(self, t0: float, T: float, cp, cr, q0, goal):
        self.t0 = float(t0)
        self.T = float(T)
        # per-plan constants of evaluate() as plain floats (numpy on 3-vectors and scipy
        # Rotation cost microseconds per call; evaluate runs at every 1 ms step)
        self._cp = [_horner_terms(c) for c in cp]
        self._cr = [_horner_terms(c) for c in cr]
        self._q0 = tuple(float(v) for v in q0)
        self.goal_list = [float(v) for v in goal]

    @property
    def c_pos(self) -> np.ndarray:
        """(6, 3): row k the coefficients of t^k of x, y, z."""
        return np.array([c[:6] for c in self._cp]).T

    @property
    def c_rot(self) -> np.ndarray:
        """(6, 3): row k the coefficients of t^k of the rotation vector relative to R0."""
        return np.array([c[:6] for c in self._cr]).T

    @property
    def R0(self) -> np.ndarray:
        """The start attitude (frame -> F_g) as a rotation matrix."""
        return quat_to_matrix(self._q0)

    @property
    def goal(self) -> np.ndarray:
        return np.array(self.goal_list)

    @classmethod
    def plan(cls, t0, T, pose0, pose_goal, twist0=None, accel0=None) -> PoseTrajectory:
        """From ``pose0`` with ``twist0`` and ``accel0`` (default rest) to ``pose_goal`` at
        rest after ``T`` s. On Python floats (a re-plan follows every new camera goal):
        ``phi(T) = log(q_goal (x) conj(q_0))`` of the normalised quaternions, the rotation
        of ``R_goal R_0^T`` with its angle in [0, pi]."""
        if not T > 0:
            raise ValueError(f"trajectory duration must be > 0 s, got {T}")
        p0 = [float(v) for v in pose0]
        pg = [float(v) for v in pose_goal]
        if len(p0) != 7 or len(pg) != 7:
            raise ValueError(f"poses need 7 numbers [x, y, z, qx, qy, qz, qw], got "
                             f"{len(p0)} and {len(pg)}")
        w0 = [0.0] * 6 if twist0 is None else [float(v) for v in twist0]
        a0 = [0.0] * 6 if accel0 is None else [float(v) for v in accel0]
        T = float(T)
        q0 = quat_normalized(p0[3:7])
        q1 = quat_normalized(pg[3:7])
        phi1 = rotvec_from_unit_quat(quat_mul(q1, (-q0[0], -q0[1], -q0[2], q0[3])))
        # (the re-plan of every camera frame: the coefficients straight into Horner's
        # constants, T's powers once, no __init__ conversions; the same numbers as
        # cls(t0, T, [_quintic(...)], ...))
        T3, T4, T5 = T**3, T**4, T**5
        self = cls.__new__(cls)
        self.t0 = float(t0)
        self.T = T
        self._cp = [_quintic_terms(p0[k], w0[k], a0[k], pg[k], T, T3, T4, T5)
                    for k in range(3)]
        self._cr = [_quintic_terms(0.0, w0[3 + k], a0[3 + k], phi1[k], T, T3, T4, T5)
                    for k in range(3)]
        self._q0 = q0
        self.goal_list = pg
        return self

    def evaluate_lists(self, t) -> tuple[list, list, list]:
        """:meth:`evaluate` as plain lists of floats (pose 7, twist 6, accel 6)."""
        f = self.evaluate_flat(t)
        return f[:7], f[7:13], f[13:]

    def evaluate_flat(self, t) -> list:
        """:meth:`evaluate` as one list of 19 floats: pose, twist, accel.

        Closed forms on scalars: ``J_l w = w + a phi x w + b phi x (phi x w)`` and
        ``Jdot_l phidot = da/dt phi x phidot + db/dt phi x (phi x phidot)
        + b phidot x (phi x phidot)`` (the ``phidot x phidot`` terms vanish); the attitude
        is ``q = exp(phi) (x) q0``, signed like scipy's ``Rotation.as_quat`` of a matrix
        (largest-magnitude component positive)."""
        dt = t - self.t0
        tau = min(max(dt, 0.0), self.T)
        t5 = 5 * tau
        t20 = 20 * tau
        # Horner's scheme: position, rate, acceleration of each coordinate
        out = []
        for c0, c1, c2, c3, c4, c5, c2x2, c3x3, c4x4, c3x6, c4x12 in self._cp + self._cr:
            out.append(c0 + tau * (c1 + tau * (c2 + tau * (c3 + tau * (c4 + tau * c5)))))
            out.append(c1 + tau * (c2x2 + tau * (c3x3 + tau * (c4x4 + t5 * c5))))
            out.append(c2x2 + tau * (c3x6 + tau * (c4x12 + t20 * c5)))
        (x0, v0, a0, x1, v1, a1, x2, v2, a2,
         p0, d0, f0, p1, d1, f1, p2, d2, f2) = out
        th2 = p0 * p0 + p1 * p1 + p2 * p2
        th = math.sqrt(th2)
        # attitude: exp(phi) as a quaternion, times q0
        k = 0.5 - th2 / 48.0 if th < 1e-6 else math.sin(0.5 * th) / th
        ex, ey, ez, ew = k * p0, k * p1, k * p2, math.cos(0.5 * th)
        bx, by, bz, bw = self._q0
        qx = ew * bx + ex * bw + ey * bz - ez * by
        qy = ew * by - ex * bz + ey * bw + ez * bx
        qz = ew * bz + ex * by - ey * bx + ez * bw
        qw = ew * bw - ex * bx - ey * by - ez * bz
        # the sign of the first largest-magnitude component
        big, m = qx, abs(qx)
        if abs(qy) > m:
            big, m = qy, abs(qy)
        if abs(qz) > m:
            big, m = qz, abs(qz)
        if abs(qw) > m:
            big = qw
        if big < 0.0:
            qx, qy, qz, qw = -qx, -qy, -qz, -qw
        if dt >= self.T:
            return [x0, x1, x2, qx, qy, qz, qw] + [0.0] * 12
        if th < 1e-4:
            a, b = 0.5 - th2 / 24, 1 / 6 - th2 / 120
        else:
            cth, sth = math.cos(th), math.sin(th)
            a, b = (1 - cth) / th2, (th - sth) / (th2 * th)
        # phi x phid, phi x (phi x phid)
        c0, c1, c2 = p1 * d2 - p2 * d1, p2 * d0 - p0 * d2, p0 * d1 - p1 * d0
        e0, e1, e2 = p1 * c2 - p2 * c1, p2 * c0 - p0 * c2, p0 * c1 - p1 * c0
        g0, g1, g2 = p1 * f2 - p2 * f1, p2 * f0 - p0 * f2, p0 * f1 - p1 * f0
        h0, h1, h2 = p1 * g2 - p2 * g1, p2 * g0 - p0 * g2, p0 * g1 - p1 * g0
        if th < 1e-4:
            pd = p0 * d0 + p1 * d1 + p2 * d2
            da_dt, db_dt = -1 / 12 * pd, -1 / 60 * pd
        else:
            dth = (p0 * d0 + p1 * d1 + p2 * d2) / th
            da_dt = (th * sth - 2 * (1 - cth)) / th**3 * dth
            db_dt = ((1 - cth) * th - 3 * (th - sth)) / th**4 * dth
        # phid x (phi x phid)
        k0, k1, k2 = d1 * c2 - d2 * c1, d2 * c0 - d0 * c2, d0 * c1 - d1 * c0
        return [x0, x1, x2, qx, qy, qz, qw,
                v0, v1, v2,
                d0 + a * c0 + b * e0, d1 + a * c1 + b * e1, d2 + a * c2 + b * e2,
                a0, a1, a2,
                f0 + a * g0 + b * h0 + da_dt * c0 + db_dt * e0 + b * k0,
                f1 + a * g1 + b * h1 + da_dt * c1 + db_dt * e1 + b * k1,
                f2 + a * g2 + b * h2 + da_dt * c2 + db_dt * e2 + b * k2]

    def evaluate(self, t):
        """(pose (7), twist (6), accel (6)) at time t (held at the goal after t0 + T)."""
        f = np.array(self.evaluate_flat(t))
        return f[:7], f[7:13], f[13:]

    @classmethod
    def from_parameters(cls, plan, goal) -> PoseTrajectory:
        """The trajectory of :meth:`parameters` ``plan`` (44 numbers) to ``goal`` (7)."""
        v = [float(c) for c in plan]
        return cls(v[0], v[1], [v[2 + 6 * j:8 + 6 * j] for j in range(3)],
                   [v[20 + 6 * j:26 + 6 * j] for j in range(3)], v[38:42], goal)

    def parameters(self) -> list:
        """The plan as the input ``plan`` of :func:`evaluate_function`: ``t0, T``, the 36
        coefficients (x, y, z, then the rotation vector's 3, each ``c0..c5``), ``q0`` and
        the numbers 3 and 4 (exponents, see :func:`_evaluate_sx`)."""
        return ([self.t0, self.T] + [v for c in self._cp + self._cr for v in c[:6]]
                + list(self._q0) + [3.0, 4.0])


def _evaluate_sx():
    """:meth:`PoseTrajectory.evaluate_flat` as a CasADi function ``(t, plan) -> out (19)``:
    the same operations in the same order; each branch an ``if_else`` (both sides are
    evaluated, the other one's value, even a 0/0, is multiplied by nothing: CasADi's
    ``c ? x : 0`` terms)."""
    import casadi as ca

    t = ca.SX.sym("t")
    plan = ca.SX.sym("plan", 44)
    t0, T = plan[0], plan[1]
    # the exponents 3 and 4 come in as numbers: with constants CasADi would expand th**4
    # into (th^2)^2, another rounding than the C pow() of Python's th**4
    three, four = plan[42], plan[43]

    def pick(c, x, y):
        return ca.if_else(c, x, y)

    dt = t - t0
    tau = pick(0.0 > dt, 0.0, dt)  # Python's max(dt, 0.0): dt unless 0.0 > dt
    tau = pick(T < tau, T, tau)  # min(tau, T): tau unless T < tau
    t5 = 5 * tau
    t20 = 20 * tau
    out = []
    for j in range(6):
        c0, c1, c2, c3, c4, c5 = (plan[2 + 6 * j + i] for i in range(6))
        c2x2, c3x3, c4x4, c3x6, c4x12 = 2 * c2, 3 * c3, 4 * c4, 6 * c3, 12 * c4
        out.append(c0 + tau * (c1 + tau * (c2 + tau * (c3 + tau * (c4 + tau * c5)))))
        out.append(c1 + tau * (c2x2 + tau * (c3x3 + tau * (c4x4 + t5 * c5))))
        out.append(c2x2 + tau * (c3x6 + tau * (c4x12 + t20 * c5)))
    (x0, v0, a0, x1, v1, a1, x2, v2, a2,
     p0, d0, f0, p1, d1, f1, p2, d2, f2) = out
    th2 = p0 * p0 + p1 * p1 + p2 * p2
    th = ca.sqrt(th2)
    k = pick(th < 1e-6, 0.5 - th2 / 48.0, ca.sin(0.5 * th) / th)
    ex, ey, ez, ew = k * p0, k * p1, k * p2, ca.cos(0.5 * th)
    bx, by, bz, bw = plan[38], plan[39], plan[40], plan[41]
    qx = ew * bx + ex * bw + ey * bz - ez * by
    qy = ew * by - ex * bz + ey * bw + ez * bx
    qz = ew * bz + ex * by - ey * bx + ez * bw
    qw = ew * bw - ex * bx - ey * by - ez * bz
    big, m = qx, ca.fabs(qx)
    for c in (qy, qz, qw):
        more = ca.fabs(c) > m
        big, m = pick(more, c, big), pick(more, ca.fabs(c), m)
    neg = big < 0.0
    qx, qy, qz, qw = (pick(neg, -c, c) for c in (qx, qy, qz, qw))
    small = th < 1e-4
    cth, sth = ca.cos(th), ca.sin(th)
    a = pick(small, 0.5 - th2 / 24, (1 - cth) / th2)
    b = pick(small, 1 / 6 - th2 / 120, (th - sth) / (th2 * th))
    c0, c1, c2 = p1 * d2 - p2 * d1, p2 * d0 - p0 * d2, p0 * d1 - p1 * d0
    e0, e1, e2 = p1 * c2 - p2 * c1, p2 * c0 - p0 * c2, p0 * c1 - p1 * c0
    g0, g1, g2 = p1 * f2 - p2 * f1, p2 * f0 - p0 * f2, p0 * f1 - p1 * f0
    h0, h1, h2 = p1 * g2 - p2 * g1, p2 * g0 - p0 * g2, p0 * g1 - p1 * g0
    pd = p0 * d0 + p1 * d1 + p2 * d2
    dth = (p0 * d0 + p1 * d1 + p2 * d2) / th
    da_dt = pick(small, -1 / 12 * pd, (th * sth - 2 * (1 - cth)) / th**three * dth)
    db_dt = pick(small, -1 / 60 * pd, ((1 - cth) * th - 3 * (th - sth)) / th**four * dth)
    k0, k1, k2 = d1 * c2 - d2 * c1, d2 * c0 - d0 * c2, d0 * c1 - d1 * c0
    rates = [v0, v1, v2,
             d0 + a * c0 + b * e0, d1 + a * c1 + b * e1, d2 + a * c2 + b * e2,
             a0, a1, a2,
             f0 + a * g0 + b * h0 + da_dt * c0 + db_dt * e0 + b * k0,
             f1 + a * g1 + b * h1 + da_dt * c1 + db_dt * e1 + b * k1,
             f2 + a * g2 + b * h2 + da_dt * c2 + db_dt * e2 + b * k2]
    held = dt >= T
    rates = [pick(held, 0.0, r) for r in rates]
    res = ca.vertcat(x0, x1, x2, qx, qy, qz, qw, *rates)
    return ca.Function("pose_quintic", [t, plan], [res], ["t", "plan"], ["out"])


def _plan_sx():
    """:meth:`PoseTrajectory.plan` as a CasADi function ``(t0, start (19: pose, twist,
    accel), goal (7), consts (T, 3, 4, 5, -1)) -> (plan (44), check (3))``: ``plan`` is
    :meth:`PoseTrajectory.parameters` of the plan, ``check`` the two quaternion norms and
    the norm of the relative rotation's vector part (the caller takes plan() itself for a
    zero quaternion or a rotation below 1e-300, the branches left out here). The same
    operations in the same order as plan() and _quintic_terms, with the signs of zeros:
    the exponents of ``T**3``, ``T**4``, ``T**5`` come in as numbers (C's pow, as Python's)
    and so does -1 (every negation is a product with it, which CasADi does not rewrite;
    the w < 0 branch multiplies by +-1: an ``if_else`` is a sum with 0, which turns -0.0
    into 0.0)."""
    import casadi as ca

    t0 = ca.SX.sym("t0")
    start = ca.SX.sym("start", 19)
    goal = ca.SX.sym("goal", 7)
    consts = ca.SX.sym("consts", 5)
    T, three, four, five, m1 = (consts[i] for i in range(5))
    p0 = [start[i] for i in range(7)]
    w0 = [start[7 + i] for i in range(6)]
    a0 = [start[13 + i] for i in range(6)]
    pg = [goal[i] for i in range(7)]

    def normalized(q):  # quat_normalized
        x, y, z, w = q
        n = ca.sqrt(x * x + y * y + z * z + w * w)
        return (x / n, y / n, z / n, w / n), n

    q0, n0 = normalized(p0[3:7])
    q1, n1 = normalized(pg[3:7])
    ax, ay, az, aw = q1  # quat_mul(q1, conj(q0))
    bx, by, bz, bw = m1 * q0[0], m1 * q0[1], m1 * q0[2], q0[3]
    x = aw * bx + ax * bw + ay * bz - az * by
    y = aw * by - ax * bz + ay * bw + az * bx
    z = aw * bz + ax * by - ay * bx + az * bw
    w = aw * bw - ax * bx - ay * by - az * bz
    sign = ca.if_else(w < 0.0, m1, 1.0)  # rotvec_from_unit_quat: -q if w < 0
    x, y, z, w = sign * x, sign * y, sign * z, sign * w
    sn = ca.sqrt(x * x + y * y + z * z)
    k = 2.0 * ca.atan2(sn, w) / sn
    phi1 = [k * x, k * y, k * z]
    T3, T4, T5 = T**three, T**four, T**five

    def quintic(x0, v0, a0, x1):  # _quintic_terms' c0..c5
        d = x1 - x0 - v0 * T - 0.5 * a0 * T * T
        dv = m1 * v0 - a0 * T
        da = m1 * a0
        c3 = (10 * d - 4 * dv * T + 0.5 * da * T * T) / T3
        c4 = (-15 * d + 7 * dv * T - da * T * T) / T4
        c5 = (6 * d - 3 * dv * T + 0.5 * da * T * T) / T5
        return [x0, v0, 0.5 * a0, c3, c4, c5]

    coef = []
    for j in range(3):
        coef += quintic(p0[j], w0[j], a0[j], pg[j])
    for j in range(3):
        coef += quintic(0.0, w0[3 + j], a0[3 + j], phi1[j])
    plan = ca.vertcat(t0, T, *coef, *q0, three, four)
    return ca.Function("pose_plan", [t0, start, goal, consts], [plan, ca.vertcat(n0, n1, sn)],
                       ["t0", "start", "goal", "consts"], ["plan", "check"])


def plan_function():
    """:meth:`PoseTrajectory.plan` compiled (:func:`_plan_sx`; cached, no fused
    multiply-adds), or None without a C compiler."""
    from onorbit_cosim.symbolic.codegen import compiled_exact

    return compiled_exact("pose_plan", _plan_sx, {"what": "pose_plan"}, sources=(__file__,))


def evaluate_function():
    """:meth:`PoseTrajectory.evaluate_flat` compiled (one C call through ctypes, see
    :func:`onorbit_cosim.symbolic.codegen.compiled_function`; cached), or None without a C
    compiler (then the Python closed form is the faster one). Inputs ``t`` (1) and ``plan``
    (44, :meth:`PoseTrajectory.parameters`), output ``out`` (19: pose, twist, accel)."""
    from onorbit_cosim.symbolic.codegen import compiled_exact

    # (no fused multiply-adds: the same roundings as the Python floats of evaluate_flat)
    return compiled_exact("pose_quintic", _evaluate_sx, {"what": "pose_quintic"},
                          sources=(__file__,))
