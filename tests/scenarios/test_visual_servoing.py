"""Scenario 3, visual servoing (paper Sections 4.4, 5.3): the PBVS slaves and the closed loop.

Truths the code did not compute: scipy ``Rotation`` for the goal transform, finite
differences of the numpy forward kinematics (``model.kinematics.link_transforms``) for the
indirect law's Jacobian, and the handrail grasp frame of the target model as DART moves it
(``robot.target_frame_pose_grasp``), which the vision pipeline never sees.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import onorbit_cosim
from onorbit_cosim.control.slave import IndirectServo
from onorbit_cosim.cosim.slave import SlaveError
from onorbit_cosim.model.kinematics import frame_transforms, link_transforms
from onorbit_cosim.model.urdf import load_urdf
from onorbit_cosim.vision.slave import GraspGoal

REPO = Path(__file__).resolve().parents[2]
SCENARIO = REPO / "onorbit_cosim/scenarios/humanoid-visual-servoing.yaml"
INDIRECT = REPO / "onorbit_cosim/scenarios/humanoid-visual-servoing-indirect.yaml"
HUMANOID = REPO / "models/humanoid/humanoid.urdf"
# a short reach (3 s quintic, 4 s run) keeps each closed-loop case near 10-20 s
SHORT = ["master.stop_time=4.0", "planner.duration=3.0"]
GRASP_TOL_M = 0.01    # 1 cm: the hand is within the handrail's 0.033 m rail diameter
GRASP_TOL_RAD = 0.05  # ~3 deg


def _start(slave, inputs):
    slave.setup_experiment(0.0, 10.0)
    slave.enter_initialization_mode()
    slave.set_start_values(inputs)
    slave.exit_initialization_mode()
    return slave


def _pose(T):
    return np.r_[T[:3, 3], Rotation.from_matrix(T[:3, :3]).as_quat()]


def _matrix(pose):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(pose[3:7]).as_matrix()
    T[:3, 3] = pose[:3]
    return T


def test_grasp_goal_transforms_holds_and_waits_for_a_detection():
    rng = np.random.default_rng(3)
    base_q = Rotation.random(random_state=4).as_quat()
    base_p = rng.normal(size=3)
    r_T_p = _matrix(np.r_[rng.normal(size=3), Rotation.random(random_state=5).as_quat()])
    hand = np.r_[0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 1.0]
    g = _start(GraspGoal("goal"), {"base_position": base_p, "base_quaternion": base_q,
                                   "hand_pose": hand, "grasp_pose_detected": _pose(r_T_p),
                                   "frame_time": [-1.0], "detected": [0.0]})
    # before any detection the goal is the hand itself (nothing to re-plan to)
    assert np.allclose(g.y["pose_goal"], hand) and g.y["goal_valid"][0] == 0.0
    g.do_step(0.0, 0.001)
    assert np.allclose(g.y["pose_goal"], hand)
    # a detection: g_T_p* = g_T_r r_T_p Rx(pi) (scipy as the truth)
    g.u["detected"][0], g.u["frame_time"][0] = 1.0, 0.0
    g.do_step(0.001, 0.001)
    g_T_r = _matrix(np.r_[base_p, base_q])
    want = g_T_r @ r_T_p @ _matrix(np.r_[0, 0, 0, Rotation.from_euler("x", np.pi).as_quat()])
    got = _matrix(g.y["pose_goal"])
    assert np.allclose(got, want, atol=1e-12)
    assert g.y["goal_valid"][0] == 1.0 and g.y["goal_updates"][0] == 1.0
    # the base moves but no new frame arrives: the goal is held in F_g
    g.u["base_position"][:] += 0.5
    g.do_step(0.002, 0.001)
    assert np.allclose(_matrix(g.y["pose_goal"]), want, atol=1e-12)
    # the marker is lost (detected = 0, a newer frame): held as well
    g.u["detected"][0], g.u["frame_time"][0] = 0.0, 0.033
    g.do_step(0.003, 0.001)
    assert np.allclose(_matrix(g.y["pose_goal"]), want, atol=1e-12)
    assert g.y["goal_updates"][0] == 1.0
    # feedthrough helper: the base pose as one 7-vector
    g.output(0.004)
    assert np.allclose(g.y["base_pose"], np.r_[g.u["base_position"], base_q])


def test_grasp_goal_compiled_arithmetic_is_the_python_one_and_scipys():
    """The goal's arithmetic at a new frame (``GraspGoal._new_goal``: the goal, its
    distance and angle from the held goal, which the deadbands compare) compiled (one C
    call) gives its Python arithmetic's numbers bit for bit; both are scipy's composition
    ``g_T_r r_T_p p_T_h`` (1e-14) and its distance and relative angle (1e-12, angles away
    from 0 and pi); a zero or non-finite quaternion is refused naming the input on both
    paths."""
    rng = np.random.default_rng(11)
    g = _start(GraspGoal("goal", hand_offset_xyz=(0.01, -0.02, 0.03),
                         hand_offset_rpy=(3.0, 0.1, -0.2)),
               {"hand_pose": [0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 1.0]})
    assert g._goal_fn is not None  # (a C compiler: make setup; CI has one)
    p_T_h = np.eye(4)
    p_T_h[:3, :3] = Rotation.from_euler("xyz", (3.0, 0.1, -0.2)).as_matrix()
    p_T_h[:3, 3] = (0.01, -0.02, 0.03)
    for _ in range(300):
        base = np.r_[rng.normal(size=3), rng.uniform(1e-3, 1e3) * rng.normal(size=4)]
        grasp = np.r_[rng.normal(size=3), rng.uniform(1e-3, 1e3) * rng.normal(size=4)]
        held = np.r_[rng.normal(size=3), Rotation.random(random_state=rng).as_quat()]
        g.u["base_position"][:], g.u["base_quaternion"][:] = base[:3], base[3:]
        g.u["grasp_pose_detected"][:] = grasp
        g.y["pose_goal"][:] = held
        got = g._new_goal()
        fn, g._goal_fn = g._goal_fn, None  # the Python path
        py = g._new_goal()
        g._goal_fn = fn
        assert got[0].tobytes() == py[0].tobytes() and got[1:] == py[1:]
        want = _matrix(base) @ _matrix(grasp) @ p_T_h
        assert np.abs(got[0] - want).max() <= 1e-14 * (1 + np.abs(want).max())
        rel = Rotation.from_matrix(want[:3, :3] @ _matrix(held)[:3, :3].T).magnitude()
        assert abs(got[1] - np.linalg.norm(want[:3, 3] - held[:3])) <= 1e-12
        if 1e-3 < rel < np.pi - 1e-3:
            assert abs(got[2] - rel) <= 1e-12
    for path in ("compiled", "python"):
        for name, bad in (("base_quaternion", [0.0] * 4),
                          ("grasp_pose_detected", [0.1, np.nan, 0, 0, 0, 0, 1])):
            if path == "python":
                g._goal_fn = None
            keep = g.u[name].copy()
            g.u[name][:] = bad
            with pytest.raises(SlaveError, match=name):
                g._new_goal()
            g.u[name][:] = keep


def _fk_hand(tree, q, base):
    return frame_transforms(tree, link_transforms(tree, q, base))["left_grasp"]


def test_indirect_servo_velocity_command_inverts_the_fixed_base_jacobian():
    """qdot_r solves J_m qdot_r = v_r (damped least squares, lambda -> 0) with J_m from
    finite differences of an independent numpy forward kinematics."""
    tree = load_urdf(HUMANOID)
    q0 = np.array([1.0249, -1.1706, -0.1399, -1.924, 1.5828, 0.5312, -0.1176,
                   0.3, -0.3, 0.0, -0.5, 0.0, 0.0, 0.0])
    bq = Rotation.from_rotvec([0.1, -0.2, 0.3]).as_quat()
    bp = np.array([0.3, -0.1, 0.2])
    base = _matrix(np.r_[bp, bq])
    T = _fk_hand(tree, q0, base)
    Td = T.copy()
    Td[:3, 3] += [0.01, -0.02, 0.015]
    Td[:3, :3] = Rotation.from_rotvec([0.02, 0.01, -0.03]).as_matrix() @ T[:3, :3]
    twist = np.array([0.01, 0.0, -0.02, 0.0, 0.05, 0.0])
    s = _start(IndirectServo("ind", model=str(HUMANOID), gain=2.0, dls_lambda=0.0),
               {"base_position": bp, "base_quaternion": bq, "q": q0, "qd": np.zeros(14),
                "pose_desired": _pose(Td), "twist_desired": twist})
    e = s.y["task_error"].copy()
    assert np.allclose(e[:3], Td[:3, 3] - T[:3, 3], atol=1e-12)
    assert np.allclose(e[3:], Rotation.from_matrix(Td[:3, :3] @ T[:3, :3].T).as_rotvec(),
                       atol=1e-10)
    # numerical fixed-base Jacobian of the left arm (q 0..6), rows [v; omega] in F_g
    J = np.zeros((6, 7))
    eps = 1e-6
    for i in range(7):
        dq = np.zeros(14)
        dq[i] = eps
        Tp, Tm = _fk_hand(tree, q0 + dq, base), _fk_hand(tree, q0 - dq, base)
        J[:3, i] = (Tp[:3, 3] - Tm[:3, 3]) / (2 * eps)
        J[3:, i] = Rotation.from_matrix(Tp[:3, :3] @ Tm[:3, :3].T).as_rotvec() / (2 * eps)
    qd_ref = s.y["qd_ref"]
    assert np.allclose(J @ qd_ref[:7], twist + 2.0 * e, atol=1e-7)
    assert np.all(qd_ref[7:] == 0.0)
    # at rest on the reference: the joint PD torque is the velocity loop k_v qdot_r only
    assert np.all(np.sign(s.y["joint_torque"][:7]) == np.sign(qd_ref[:7]))


@pytest.fixture(autouse=True)
def _in_repo_root(monkeypatch):
    # the scenario's model paths are relative to the repository root
    monkeypatch.chdir(REPO)


def _run(path, extra, tmp_path):
    res = onorbit_cosim.run(path, out=tmp_path / "run", set=list(extra))
    assert res.summary["status"] == "ok"
    return res


def _final_grasp_error(res):
    """Hand frame against the true handrail grasp frame x Rx(pi), from the records."""
    _, hand = res.signal("robot.frame_pose_left_grasp")
    _, grasp = res.signal("robot.target_frame_pose_grasp")
    want = _matrix(grasp[-1]) @ _matrix(np.r_[0, 0, 0, Rotation.from_euler("x", np.pi)
                                              .as_quat()])
    got = _matrix(hand[-1])
    pos = np.linalg.norm(got[:3, 3] - want[:3, 3])
    ang = Rotation.from_matrix(want[:3, :3] @ got[:3, :3].T).magnitude()
    return pos, ang


@pytest.mark.slow
@pytest.mark.parametrize("law", [1, 2, 3, 4])
def test_direct_pbvs_grasps_the_handrail(law, tmp_path):
    res = _run(SCENARIO, SHORT + [f"ctrl.law={law}"], tmp_path)
    pos, ang = _final_grasp_error(res)
    assert pos < GRASP_TOL_M, f"law {law}: hand {pos:.4f} m from the grasp frame"
    assert ang < GRASP_TOL_RAD, f"law {law}: hand {ang:.4f} rad from the grasp frame"
    # the hand started 0.29 m away: the reach really happened
    _, hand = res.signal("robot.frame_pose_left_grasp")
    assert np.linalg.norm(hand[-1, :3] - hand[0, :3]) > 0.2


@pytest.mark.slow
def test_indirect_pbvs_grasps_the_handrail(tmp_path):
    res = _run(INDIRECT, SHORT, tmp_path)
    pos, ang = _final_grasp_error(res)
    assert pos < GRASP_TOL_M and ang < GRASP_TOL_RAD, (pos, ang)


def test_marker_leaving_the_view_drops_detection_and_holds_the_goal(tmp_path):
    """The ISS drifts sideways at 0.8 m/s: the marker (0.85 m away, half-width of the view
    0.49 m there) leaves the 60 deg field of view after ~0.6 s. The run must go on, the
    flag drop, the goal and the planner's target stay at the last detection."""
    res = _run(SCENARIO, ["master.stop_time=1.2", "robot.target_base_velocity0=[0, 0.8, 0]",
                          "robot.target_base_omega0=[0, 0, 0]"], tmp_path)
    t, det = res.signal("cam.detected")
    det = np.ravel(det)
    assert det[5] == 1.0 and det[-1] == 0.0
    t_lost = t[np.flatnonzero(det == 1.0)[-1]]
    assert 0.3 < t_lost < 1.0
    tg, goal = res.signal("goal.pose_goal")
    after = tg > t_lost + 0.05
    assert after.sum() > 10
    assert np.ptp(goal[after], axis=0).max() == 0.0  # held exactly
    # the held goal is the last detection, moved into F_g with the base pose then
    _, frame_time = res.signal("goal.goal_frame_time")
    assert np.ravel(frame_time)[-1] <= t_lost + 1e-9
    # the planner keeps tracking toward the held goal: desired pose ends nearer to it
    _, pd = res.signal("planner.pose_desired")
    d0 = np.linalg.norm(pd[0, :3] - goal[-1, :3])
    d1 = np.linalg.norm(pd[-1, :3] - goal[-1, :3])
    assert d1 < d0
    # frames were still taken after the loss (the camera kept running)
    _, ft = res.signal("cam.frame_time")
    assert np.ravel(ft)[-1] > t_lost


def test_grasp_goal_native_step_is_do_step():
    """The goal's step as the master's compiled ticks make it (``native_calls``:
    master_loop.c's ``frame_wait``, then ``step`` where a new detected frame arrives) gives
    the outputs of ``do_step``, bit for bit: frames detected, lost, repeated, and before
    any (frame_time -1)."""
    from native_calls import native

    frames = [(-1.0, 0.0)] * 3 + [(0.0, 1.0)] * 4 + [(0.033, 0.0)] * 3 + [(0.066, 1.0)] * 5

    def run(natively: bool):
        rs = np.random.default_rng(2)
        g = _start(GraspGoal("goal"), {"hand_pose": [0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 1.0],
                                       "base_quaternion": [0.0, 0.0, 0.0, 1.0]})
        step, update = native(g) if natively else (g.do_step, None)
        assert update is None
        out = []
        for k, (ft, det) in enumerate(frames):
            g.u["frame_time"][0], g.u["detected"][0] = ft, det
            g.u["grasp_pose_detected"][:] = np.r_[rs.normal(size=3),
                                                  Rotation.random(random_state=rs).as_quat()]
            assert step(k * 1e-3, 1e-3)
            out.append(g._y_all.tobytes())
        return out

    py, c = run(False), run(True)
    assert c == py and len(set(py)) == 3  # the hand, then two goals
