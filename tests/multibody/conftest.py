"""Shared helpers of the multibody tests: model paths and the DART <-> Pinocchio conversion.

Conventions (onorbit_cosim/multibody/dart_model.py): DART velocities are
``v_D = [omega (world); pdot (world, base origin); qdot]``; Pinocchio's free flyer uses
``v_P = [R^T pdot; R^T omega; qdot]`` (body axes, linear first). So ``v_P = T v_D`` with
``T = [[0, R^T], [R^T, 0]] (+) I``, and ``M_D = T^T M_P T``,
``c_D = T^T (c_P + M_P Tdot v_D)``, ``tau_P = T^-T tau_D``,
``vdot_D = T^-1 (vdot_P - Tdot v_D)`` where ``Tdot v_D = [-R^T (omega x pdot); 0; 0]``.
"""

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

REPO = Path(__file__).resolve().parents[2]
MODELS = {
    "ets7": REPO / "models" / "ets7" / "ets7.urdf",
    "humanoid": REPO / "models" / "humanoid" / "humanoid.urdf",
    "iss_handrail": REPO / "models" / "iss_handrail" / "iss_handrail.urdf",
}
DATA = Path(__file__).resolve().parent / "data"


class PinBridge:
    """Pinocchio model of a URDF (free-flyer root) and the velocity-convention maps."""

    def __init__(self, path):
        import pinocchio as pin

        self.pin = pin
        self.model = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
        self.model.gravity.linear[:] = 0.0
        self.data = self.model.createData()

    def config(self, x_dart):
        """DART positions [rotvec; p; q] -> Pinocchio q [p; quat xyzw; q]."""
        th, p, q = x_dart[:3], x_dart[3:6], x_dart[6:]
        return np.concatenate([p, Rotation.from_rotvec(th).as_quat(), q])

    def T(self, x_dart):
        R = Rotation.from_rotvec(x_dart[:3]).as_matrix()
        n = len(x_dart) - 6
        T = np.zeros((6 + n, 6 + n))
        T[0:3, 3:6] = R.T
        T[3:6, 0:3] = R.T
        T[6:, 6:] = np.eye(n)
        return T

    def Tdot_v(self, x_dart, v_dart):
        R = Rotation.from_rotvec(x_dart[:3]).as_matrix()
        out = np.zeros(len(v_dart))
        out[0:3] = -R.T @ np.cross(v_dart[0:3], v_dart[3:6])
        return out

    def mass_matrix(self, x):
        M = self.pin.crba(self.model, self.data, self.config(x))
        M = np.triu(M) + np.triu(M, 1).T
        T = self.T(x)
        return T.T @ M @ T, M

    def coriolis(self, x, v):
        T = self.T(x)
        qP, vP = self.config(x), T @ v
        cP = self.pin.nonLinearEffects(self.model, self.data, qP, vP)
        M = self.pin.crba(self.model, self.data, qP)
        M = np.triu(M) + np.triu(M, 1).T
        return T.T @ (cP + M @ self.Tdot_v(x, v))

    def forward_dynamics(self, x, v, tau_dart, fext=None):
        T = self.T(x)
        qP, vP = self.config(x), T @ v
        tauP = np.linalg.solve(T.T, tau_dart)
        if fext is None:
            aP = self.pin.aba(self.model, self.data, qP, vP, tauP)
        else:
            aP = self.pin.aba(self.model, self.data, qP, vP, tauP, fext)
        return np.linalg.solve(T, aP - self.Tdot_v(x, v))

    def joint_id(self, joint_name):
        return self.model.getJointId(joint_name)


@pytest.fixture(scope="module")
def rng():
    return np.random.default_rng(20261212)
