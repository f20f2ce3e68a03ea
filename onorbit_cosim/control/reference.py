"""Reference trajectories through several poses, and the tracking error of a task frame.

Two small slaves for Scenario 2 (paper Section 5.2, Fig. 10: a reaching trajectory through
an initial, an intermediate and a final pose):

WaypointTrajectorySlave (``type: onorbit_cosim.control.reference:WaypointTrajectorySlave``)
-------------------------------------------------------------------------------------------
A pose trajectory through ``N >= 2`` waypoints ``(t_i, P_i)``: segment ``i`` is the
rest-to-rest minimum-jerk pose trajectory of :class:`onorbit_cosim.control.planner.
PoseTrajectory` from ``P_i`` at ``t_i`` to ``P_{i+1}`` at ``t_{i+1}``: position
``x_i + (x_{i+1} - x_i) s(tau)``, ``s = 10 tau^3 - 15 tau^4 + 6 tau^5`` (Flash & Hogan
1985), attitude ``exp(s(tau) [phi_i]x) R_i`` with ``phi_i = log(R_{i+1} R_i^T)`` (one fixed
axis per segment, F_g). Velocity and acceleration are continuous (zero at every waypoint:
the hand comes to rest at the intermediate pose, as a point-to-point reaching motion
does). Before ``t_0`` and after ``t_{N-1}`` the pose is held.

==================  =========  ====  ==========  ============================================
port                direction  size  unit        meaning
==================  =========  ====  ==========  ============================================
pose_desired        output     7     m, 1        desired position (F_g) and quaternion
                                                 [x, y, z, w] (frame -> F_g)
twist_desired       output     6     m/s, rad/s  desired [v; omega], F_g
accel_desired       output     6     m/s^2,      desired [a; omegadot], F_g
                                     rad/s^2
==================  =========  ====  ==========  ============================================

The outputs are the same ports as the ``cartesian_planner``'s, so the two are
interchangeable in a scenario.

TrackingErrorSlave (``type: onorbit_cosim.control.reference:TrackingErrorSlave``)
----------------------------------------------------------------------------------
The tracking error of the paper's Fig. 12, ``p_d(t) - p(t)``, computed from the desired
and the measured pose only (not from the controller's own model), as scalars that a
scenario's ``metrics:`` can reduce (rms / mean / max).

=======================  =========  ====  ====  ==============================================
port                     direction  size  unit  meaning
=======================  =========  ====  ====  ==============================================
pose_desired             input      7     m, 1  desired pose [x, y, z, qx, qy, qz, qw] (F_g)
pose_measured            input      7     m, 1  measured pose of the task frame (F_g)
position_error           output     3     m     x_d - x (F_g)
position_error_norm      output     1     m     |x_d - x|
orientation_error        output     3     rad   log(R_d R^T), rotation vector (F_g)
orientation_error_norm   output     1     rad   angle of R_d R^T
=======================  =========  ====  ====  ==============================================

Direct feedthrough, no state: ``output(t)`` and ``step`` evaluate the current inputs.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from onorbit_cosim.cosim.slave import (
    POSE_UNIT,
    FeedthroughSlave,
    Param,
    Port,
    Slave,
    SlaveError,
)

_UNIT_POSE = [0, 0, 0, 0, 0, 0, 1]


def _quat_from_rotvec(v) -> np.ndarray:
    """Unit quaternion [x, y, z, w] of the rotation vector ``v``."""
    th = float(np.sqrt(v @ v))
    k = 0.5 - th * th / 48.0 if th < 1e-6 else np.sin(0.5 * th) / th
    return np.array([k * v[0], k * v[1], k * v[2], np.cos(0.5 * th)])


def _quat_mul(a, b) -> np.ndarray:
    """Hamilton product ``a b`` of quaternions [x, y, z, w] (rotation b, then a)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz])


class WaypointTrajectorySlave(Slave):
    """Rest-to-rest minimum-jerk pose segments through waypoints (see the module docstring).
    """

    type_name = "waypoint_trajectory"
    can_get_set_state = True
    parameters = (
        Param("times", [0.0, 1.0], "s", "waypoint times t_0 < t_1 < ... (N >= 2)",
              kind="array"),
        Param("poses", [_UNIT_POSE, _UNIT_POSE], POSE_UNIT,
              "N x 7 waypoint poses, one row per time: x, y, z (F_g, m), qx, qy, qz, qw "
              "(frame -> F_g)", kind="array"),
    )

    def _table(self) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(self.p["times"], dtype=float).ravel()
        P = np.asarray(self.p["poses"], dtype=float)
        if t.size < 2:
            raise SlaveError(f"slave {self.name!r}: parameter 'times' needs at least 2 "
                             f"waypoint times, got {t.size}")
        if not np.all(np.diff(t) > 0.0):
            raise SlaveError(f"slave {self.name!r}: parameter 'times' must be strictly "
                             f"increasing, got {t.tolist()}")
        if P.ndim == 1 and P.size == 7 * t.size:
            P = P.reshape(t.size, 7)
        if P.shape != (t.size, 7):
            raise SlaveError(f"slave {self.name!r}: parameter 'poses' must be {t.size} rows "
                             f"(one per time) of 7 numbers [x, y, z, qx, qy, qz, qw], got "
                             f"shape {P.shape}")
        norms = np.linalg.norm(P[:, 3:7], axis=1)
        if not np.all(norms > 0.0):
            i = int(np.argmin(norms))
            raise SlaveError(f"slave {self.name!r}: parameter 'poses', row {i}: zero "
                             f"quaternion")
        P = P.copy()
        P[:, 3:7] /= norms[:, None]
        return t, P

    def ports(self) -> list[Port]:
        return [
            Port("pose_desired", "output", 7, POSE_UNIT, "desired position and quaternion "
                 "[x,y,z,w] frame -> F_g", start=_UNIT_POSE, frame="F_g"),
            Port("twist_desired", "output", 6, "m/s, rad/s", "desired [v; omega]",
                 frame="F_g"),
            Port("accel_desired", "output", 6, "m/s^2, rad/s^2", "desired [a; omegadot]",
                 frame="F_g"),
        ]

    def initialize(self, t0: float) -> None:
        self._t, P = self._table()
        self._x = P[:, 0:3]
        self._quat = P[:, 3:7]
        # rotation vector of each segment, phi_i = log(R_{i+1} R_i^T) (F_g)
        self._phi = np.array([
            (Rotation.from_quat(P[i + 1, 3:7]) * Rotation.from_quat(P[i, 3:7]).inv())
            .as_rotvec() for i in range(self._t.size - 1)])
        self._write(t0)

    def evaluate(self, t: float):
        """``(pose (7), twist (6), accel (6))`` at time ``t`` (F_g).

        Closed form of :class:`~onorbit_cosim.control.planner.PoseTrajectory` for a
        rest-to-rest segment (the rotation keeps its axis, so ``omega = sdot phi_i`` and
        ``omegadot = sddot phi_i`` exactly), without its per-call scipy rotations."""
        tk = self._t
        if t <= tk[0]:
            return np.r_[self._x[0], self._quat[0]], np.zeros(6), np.zeros(6)
        if t >= tk[-1]:
            return np.r_[self._x[-1], self._quat[-1]], np.zeros(6), np.zeros(6)
        i = int(np.searchsorted(tk, t, side="right")) - 1
        T = tk[i + 1] - tk[i]
        tau = (t - tk[i]) / T
        s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
        sd = 30.0 * tau**2 * (1.0 - tau) ** 2 / T
        sdd = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / T**2
        dx = self._x[i + 1] - self._x[i]
        phi = self._phi[i]
        pose = np.empty(7)
        pose[0:3] = self._x[i] + s * dx
        pose[3:7] = _quat_mul(_quat_from_rotvec(s * phi), self._quat[i])
        return pose, np.r_[sd * dx, sd * phi], np.r_[sdd * dx, sdd * phi]

    def _write(self, t: float) -> None:
        pose, twist, acc = self.evaluate(t)
        self.y["pose_desired"][:] = pose
        self.y["twist_desired"][:] = twist
        self.y["accel_desired"][:] = acc

    def step(self, t: float, h: float) -> bool:
        self._write(t + h)
        return True


class TrackingErrorSlave(FeedthroughSlave):
    """Position and orientation error between a desired and a measured pose (see the module
    docstring)."""

    type_name = "tracking_error"
    can_get_set_state = True
    parameters = ()

    def ports(self) -> list[Port]:
        deps = ("pose_desired", "pose_measured")
        return [
            Port("pose_desired", "input", 7, POSE_UNIT, "desired pose [x,y,z,qx,qy,qz,qw]",
                 start=_UNIT_POSE, frame="F_g"),
            Port("pose_measured", "input", 7, POSE_UNIT, "measured pose [x,y,z,qx,qy,qz,qw]",
                 start=_UNIT_POSE, frame="F_g"),
            Port("position_error", "output", 3, "m", "x_d - x", depends_on=deps,
                 frame="F_g"),
            Port("position_error_norm", "output", 1, "m", "|x_d - x|", depends_on=deps),
            Port("orientation_error", "output", 3, "rad", "log(R_d R^T) (rotation vector)",
                 depends_on=deps, frame="F_g"),
            Port("orientation_error_norm", "output", 1, "rad", "angle of R_d R^T",
                 depends_on=deps),
        ]

    def compute(self) -> None:
        d, m = self.u["pose_desired"], self.u["pose_measured"]
        for key, q in (("pose_desired", d[3:7]), ("pose_measured", m[3:7])):
            if not np.linalg.norm(q) > 0.0:
                raise SlaveError(f"slave {self.name!r}: input {key!r} has a zero quaternion")
        y = self.y
        y["position_error"][:] = d[:3] - m[:3]
        y["position_error_norm"][0] = np.linalg.norm(y["position_error"])
        rv = (Rotation.from_quat(d[3:7]) * Rotation.from_quat(m[3:7]).inv()).as_rotvec()
        y["orientation_error"][:] = rv
        y["orientation_error_norm"][0] = np.linalg.norm(rv)


