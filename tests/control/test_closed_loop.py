"""Closed loops of the compiled controllers on a Pinocchio plant (pin.aba, scipy DOP853).

The plant is Pinocchio's articulated-body algorithm on the same URDF text, integrated by
scipy: independent of the controller's CasADi model. Truths: the closed-form solutions of
the predicted error dynamics (eqs. 28, 39 for laws 2 and 4; e' = -K_p e for law 1 once its
velocity error s = qdot_r - qdot is zero, the coupling of eq. 23).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation
from symbolic_reference import load_model_with_plant, pin_reference

from onorbit_cosim.control import Gains, Mismatch, PoseTrajectory, TaskSpaceController

REPO = Path(__file__).resolve().parents[2]
FAST = ("-O0", "-fPIC", "-shared")
HUMANOID = REPO / "models/humanoid/humanoid.urdf"
FRAME = "left_grasp"
Q0 = np.array([0.3, 0.2, 0.1, -0.8, 0.2, 0.1, 0.1, -0.2, -0.3, 0.1, -0.6, 0.1, 0.2, 0.0])


@pytest.fixture(scope="module")
def humanoid():
    return load_model_with_plant(HUMANOID, FRAME)


def initial_task(plant, cfg0, dx, rotvec, T=1.0, goal_dx=(0.04, 0.03, -0.05)):
    """Desired trajectory: a quintic from p0 + dx to p0 + dx + goal_dx in T s, desired
    attitude constant at exp(rotvec) R0 (so the attitude error keeps its axis)."""
    p0, R0 = plant.frame_pose(cfg0, FRAME)
    qd = Rotation.from_matrix(Rotation.from_rotvec(rotvec).as_matrix() @ R0).as_quat()
    start = np.r_[p0 + dx, qd]
    goal = np.r_[p0 + dx + np.asarray(goal_dx), qd]
    return PoseTrajectory.plan(0.0, T, start, goal), p0, R0


def run(plant, ctrl, traj, x0, t1, t_eval):
    n = plant.n

    def rhs(t, x):
        pose, twist, acc = traj.evaluate(t)
        tau = ctrl.torque(x[:7 + n], x[7 + n:], pose, twist, acc)
        return plant.state_derivative(x, tau)

    sol = solve_ivp(rhs, (0, t1), x0, method="DOP853", rtol=1e-10, atol=1e-12, t_eval=t_eval)
    assert sol.success
    return sol


def task_error(plant, x, traj, t):
    n = plant.n
    pose, _, _ = traj.evaluate(t)
    p, R = plant.frame_pose(x[:7 + n], FRAME)
    Rd = Rotation.from_quat(pose[3:]).as_matrix()
    return np.r_[pose[:3] - p, Rotation.from_matrix(Rd @ R.T).as_rotvec()]


@pytest.mark.parametrize("law", [2, 4])
def test_acceleration_and_force_laws_follow_second_order_error(humanoid, law):
    """e'' + K_d e' + K_p e = 0 (eqs. 28, 39) with an exact model, from a nonzero error."""
    tree, _, plant = humanoid
    kp, kd = 4.0, 3.0
    ctrl = TaskSpaceController(tree, FRAME, law=law, gains=Gains(kp=kp, kd=kd, w0=0.0),
                               q_s=Q0, cflags=FAST, verbose=False)
    cfg0 = np.r_[0, 0, 0, 0, 0, 0, 1, Q0]
    dx, rv = np.array([0.03, -0.02, 0.025]), np.array([0.08, -0.05, 0.06])
    traj, _, _ = initial_task(plant, cfg0, dx, rv)
    ts = np.linspace(0, 2.0, 9)
    sol = run(plant, ctrl, traj, np.r_[cfg0, np.zeros(6 + tree.n_dof)], 2.0, ts)
    e0 = task_error(plant, sol.y[:, 0], traj, 0.0)
    assert np.allclose(e0, np.r_[dx, rv], atol=1e-12)
    # e(0) = e0, e'(0) = pdot_d(0) - pdot(0) = 0 (planner and robot at rest)
    r1, r2 = np.roots([1, kd, kp])  # real roots -1, -2 ... here -1.5 +- 1.32i
    A = np.array([[0.0, 1.0], [-kp, -kd]])
    from scipy.linalg import expm

    for k, t in enumerate(ts):
        e = task_error(plant, sol.y[:, k], traj, t)
        pred = e0 * (expm(A * t) @ [1.0, 0.0])[0]
        # integration tolerance 1e-10 relative; the compiled law is exact
        assert np.abs(e - pred).max() < 1e-8, (t, e, pred)
    assert abs(r1.real) > 0 and abs(r2.real) > 0


def test_velocity_law_task_stiffness_acts_as_damping(humanoid):
    """Law 1 (eq. 21, errata): with s = qdot_r - qdot = 0 at t = 0 and an exact model,
    M* s' + K_d s = 0 keeps s = 0, so the error obeys the *first-order* e' = -K_p e: K_p is
    the task damping and there is no separate stiffness (the coupling of eq. 23)."""
    tree, _, plant = humanoid
    n = tree.n_dof
    kp = 3.0
    ctrl = TaskSpaceController(tree, FRAME, law=1, gains=Gains(kp=kp, kd=0.01, w0=0.0),
                               q_s=Q0, cflags=FAST, verbose=False)
    cfg0 = np.r_[0, 0, 0, 0, 0, 0, 1, Q0]
    dx, rv = np.array([0.02, 0.03, -0.01]), np.array([-0.05, 0.04, 0.07])
    traj, _, _ = initial_task(plant, cfg0, dx, rv)
    # qdot_r(0) = J_g^+ (pdot_d(0) + K_p e0 - v_gm), with zero momentum (v_gm = 0) and
    # q_s = q0 (no null-space term); matrices from Pinocchio
    ref = pin_reference(plant, tree, FRAME, cfg0, np.zeros(6 + n), np.zeros(3 * tree.n_links),
                        np.zeros(3 * tree.n_links))
    Jg = ref["J_g"]
    qd0 = Jg.T @ np.linalg.solve(Jg @ Jg.T, kp * np.r_[dx, rv])
    M = ref["M"]
    vb0 = -np.linalg.solve(M[:6, :6], M[:6, 6:] @ qd0)  # zero momentum
    ts = np.linspace(0, 1.5, 7)
    sol = run(plant, ctrl, traj, np.r_[cfg0, vb0, qd0], 1.5, ts)
    e0 = np.r_[dx, rv]
    for k, t in enumerate(ts):
        e = task_error(plant, sol.y[:, k], traj, t)
        assert np.abs(e - e0 * np.exp(-kp * t)).max() < 1e-7, (t, e)


@pytest.mark.parametrize("law,alpha_or_sign,pulls", [(1, 1.0, True), (1, -1.0, False),
                                                      (2, 1.0, True), (4, 1.0, True)])
def test_null_space_pulls_toward_q_s(humanoid, law, alpha_or_sign, pulls):
    """Errata of (17): +alpha (I - J_g^+ J_g) K_ps (q_s - q) pulls the joints toward q_s
    (alpha = -1 is the printed sign: it pushes them away). Task held at the start pose."""
    tree, _, plant = humanoid
    n = tree.n_dof
    q_s = Q0 + np.r_[0.3, -0.2, 0.25, 0.3, -0.2, 0.2, 0.1, 0.3, 0.2, -0.2, 0.25, 0.2, -0.1, 0.1]
    cfg0 = np.r_[0, 0, 0, 0, 0, 0, 1, Q0]
    zero = np.zeros(3 * tree.n_links)
    # joint-space torque gains scaled by the reduced inertia, so every joint responds at
    # about the same rate (M*'s diagonal spans 1e-4 ... 1 kg m^2)
    m_diag = np.diag(pin_reference(plant, tree, FRAME, cfg0, np.zeros(6 + n), zero,
                                   zero)["M_star"])
    if law == 1:
        gains = Gains(kp=2.0, kd=20 * m_diag, kps=1.0, alpha=alpha_or_sign, w0=0.0)
    elif law == 2:
        gains = Gains(kp=4.0, kd=4.0, kps=2.0, kds=3.0, w0=0.0)
    else:
        gains = Gains(kp=4.0, kd=4.0, kps=2 * m_diag, kds=3 * m_diag, w0=0.0)
    ctrl = TaskSpaceController(tree, FRAME, law=law, gains=gains, q_s=q_s, cflags=FAST,
                               verbose=False)
    p0, R0 = plant.frame_pose(cfg0, FRAME)
    hold = np.r_[p0, Rotation.from_matrix(R0).as_quat()]
    traj = PoseTrajectory.plan(0.0, 1.0, hold, hold)
    t1 = 2.0 if pulls else 0.7  # the printed sign diverges exponentially
    sol = run(plant, ctrl, traj, np.r_[cfg0, np.zeros(6 + n)], t1, [0.0, t1])

    def null_part(x):
        """|N (q_s - q)|, N = I - J_g^+ J_g from Pinocchio: zero at the closest reachable q."""
        ref = pin_reference(plant, tree, FRAME, x[:7 + n], x[7 + n:],
                            np.zeros(3 * tree.n_links), np.zeros(3 * tree.n_links))
        Jg = ref["J_g"]
        N = np.eye(n) - np.linalg.pinv(Jg) @ Jg
        return np.linalg.norm(N @ (q_s - x[7:7 + n]))

    d0 = np.linalg.norm(Q0 - q_s)
    d1 = np.linalg.norm(sol.y[7:7 + n, -1] - q_s)
    n0, n1 = null_part(sol.y[:, 0]), null_part(sol.y[:, -1])
    if pulls:
        assert d1 < d0 - 0.1 and n1 < 0.5 * n0, (d0, d1, n0, n1)
    else:
        assert d1 > d0 + 0.1 and n1 > n0, (d0, d1, n0, n1)
    if law in (2, 4):  # exact laws: the null-space motion leaves the task untouched
        assert np.abs(task_error(plant, sol.y[:, -1], traj, t1)).max() < 1e-7


def test_mismatched_model_breaks_exact_tracking(humanoid):
    """With the controller's masses and inertias off by 20 % the law-2 error departs from
    eq. (28) (the paper's explanation of Table 5); the plant model is untouched."""
    tree, _, plant = humanoid
    kp, kd = 4.0, 3.0
    ctrl = TaskSpaceController(tree, FRAME, law=2, gains=Gains(kp=kp, kd=kd, w0=0.0),
                               q_s=Q0, mismatch=Mismatch(mass_scale=1.2, inertia_scale=0.8),
                               cflags=FAST, verbose=False)
    assert ctrl.tree.links[3].inertial.mass == pytest.approx(1.2 * tree.links[3].inertial.mass)
    assert ctrl.plant_tree is tree
    cfg0 = np.r_[0, 0, 0, 0, 0, 0, 1, Q0]
    dx, rv = np.array([0.03, -0.02, 0.025]), np.array([0.08, -0.05, 0.06])
    traj, _, _ = initial_task(plant, cfg0, dx, rv)
    sol = run(plant, ctrl, traj, np.r_[cfg0, np.zeros(6 + tree.n_dof)], 1.0, [0.0, 0.5, 1.0])
    e0 = np.r_[dx, rv]
    A = np.array([[0.0, 1.0], [-kp, -kd]])
    from scipy.linalg import expm

    e = task_error(plant, sol.y[:, 1], traj, 0.5)
    pred = e0 * (expm(A * 0.5) @ [1.0, 0.0])[0]
    assert np.abs(e - pred).max() > 1e-4
