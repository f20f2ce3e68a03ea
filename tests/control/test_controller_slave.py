"""Controller torques vs the Table 1 formulas evaluated with Pinocchio's matrices, and the
controller slave's life-cycle and error messages."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from symbolic_reference import load_model_with_plant, pin_reference

from onorbit_cosim.control import TABLE4_GAINS, Gains, TaskSpaceController
from onorbit_cosim.control.slave import ControllerSlave
from onorbit_cosim.cosim.slave import SlaveError

REPO = Path(__file__).resolve().parents[2]
FAST = ("-O0", "-fPIC", "-shared")
ETS7 = REPO / "models/ets7/ets7.urdf"
HUMANOID = REPO / "models/humanoid/humanoid.urdf"


def pin_law(plant, tree, frame, law, act, cfg, u, fl, tl, pose_d, twist_d, accel_d, g, q_s):
    """Laws 2-4 of Table 1 (errata) from Pinocchio's M, c, J, Jdot u with numpy."""
    pin = plant.pin
    n = tree.n_dof
    ref = pin_reference(plant, tree, frame, cfg, u, fl, tl)
    M, c, J, Q = ref["M"], ref["c"], ref["J"], ref["Q"]
    m = [6 + i for i in act]
    b = [i for i in range(6 + n) if i not in m]
    Mbb_inv = np.linalg.inv(M[np.ix_(b, b)])
    Mbm = M[np.ix_(b, m)]
    Ms = M[np.ix_(m, m)] - Mbm.T @ Mbb_inv @ Mbm
    Cs = c[m] - Mbm.T @ Mbb_inv @ c[b]
    tau_ext = Q[m] - Mbm.T @ Mbb_inv @ Q[b]
    Jg = J[:, m] - J[:, b] @ Mbb_inv @ Mbm
    # Jdot u: classical acceleration of the frame at udot = 0
    qp, vp = plant.to_pin(cfg, u)
    R = Rotation.from_quat(qp[3:7]).as_matrix()
    a = np.zeros(6 + n)
    a[:3] = -R.T @ np.cross(u[3:6], u[:3])
    pin.forwardKinematics(plant.model, plant.data, qp, vp, a)
    pin.updateFramePlacements(plant.model, plant.data)
    acc = pin.getFrameClassicalAcceleration(plant.model, plant.data,
                                            plant.model.getFrameId(frame),
                                            pin.LOCAL_WORLD_ALIGNED)
    drift = np.r_[acc.linear, acc.angular] + J[:, b] @ Mbb_inv @ (Q[b] - c[b])
    x, Rf = plant.frame_pose(cfg, frame)
    Rd = Rotation.from_quat(pose_d[3:]).as_matrix()
    e = np.r_[pose_d[:3] - x, Rotation.from_matrix(Rd @ Rf.T).as_rotvec()]
    edot = twist_d - J @ u
    kp, kd, kps, kds = g["kp"], g["kd"], g["kps"], g["kds"]
    pdd_r = accel_d + kd * edot + kp * e
    qm, qdm = cfg[7:][act], u[6:][act]
    v_a = kps * (q_s - qm) - kds * qdm
    Jp = np.linalg.pinv(Jg)
    N = np.eye(len(act)) - Jp @ Jg
    if law == 2:
        return Ms @ (Jp @ (pdd_r - drift) + N @ v_a) + Cs - tau_ext
    if law == 3:
        return Ms @ Jp @ (pdd_r - drift) + N @ v_a + Cs - tau_ext
    Mi = np.linalg.inv(Ms)
    Lam = np.linalg.inv(Jg @ Mi @ Jg.T)
    F = Lam @ pdd_r + Lam @ (Jg @ Mi @ Cs - drift)
    Jt = Mi @ Jg.T @ Lam
    return Jg.T @ F + (np.eye(len(act)) - Jg.T @ Jt.T) @ v_a - tau_ext


@pytest.mark.parametrize("model,frame,law,actuated", [
    (ETS7, "end_effector", 2, "all"), (ETS7, "end_effector", 4, "all"),
    (HUMANOID, "right_grasp", 3, "arm"), (HUMANOID, "left_grasp", 4, "all"),
])
def test_torques_match_pinocchio_formulas(model, frame, law, actuated):
    tree, _, plant = load_model_with_plant(model, frame)
    n = tree.n_dof
    rng = np.random.default_rng(law)
    gains = Gains(kp=rng.uniform(1, 5, 6), kd=rng.uniform(1, 5, 6), w0=0.0)
    ctrl = TaskSpaceController(tree, frame, law=law, actuated=actuated, gains=gains,
                               cflags=FAST, verbose=False)
    nm = ctrl.n_actuated
    q_s = rng.normal(size=nm)
    gains.kps, gains.kds = rng.uniform(0.1, 1, nm), rng.uniform(0.1, 1, nm)
    ctrl.set_gains(gains)
    ctrl.set_q_s(q_s)
    for _ in range(2):
        cfg = np.r_[rng.normal(size=3), Rotation.random(random_state=rng).as_quat(),
                    rng.uniform(-1, 1, n)]
        u = 0.3 * rng.normal(size=6 + n)
        fl, tl = rng.normal(size=(2, 3 * tree.n_links))
        x, R = plant.frame_pose(cfg, frame)
        pose_d = np.r_[x + rng.normal(0, 0.05, 3),
                       (Rotation.from_rotvec(rng.normal(0, 0.1, 3)) *
                        Rotation.from_matrix(R)).as_quat()]
        twist_d, accel_d = rng.normal(size=(2, 6))
        tau = ctrl.torque(cfg, u, pose_d, twist_d, accel_d, fl, tl)
        g = {"kp": gains.kp, "kd": gains.kd, "kps": gains.kps, "kds": gains.kds}
        ref = pin_law(plant, tree, frame, law, ctrl.actuated, cfg, u, fl, tl, pose_d,
                      twist_d, accel_d, g, q_s)
        assert np.abs(tau[ctrl.actuated] - ref).max() < 1e-9 * max(1, np.abs(ref).max())
        passive = [i for i in range(n) if i not in ctrl.actuated]
        assert not tau[passive].any()


def test_table4_defaults():
    assert TABLE4_GAINS[1] == (0.1, 0.5) and TABLE4_GAINS[2] == (0.5, 10.0)
    assert TABLE4_GAINS[4] == (pytest.approx(np.sqrt(0.5)), pytest.approx(np.sqrt(10)))
    v = Gains().vector(4, 7)
    assert np.allclose(v[:6], np.sqrt(0.5)) and np.allclose(v[6:12], np.sqrt(10))
    v1 = Gains().vector(1, 7)
    assert np.allclose(v1[:6], 0.1) and np.allclose(v1[6:13], 0.5)  # law 1: joint K_d


def make_slave(**params):
    s = ControllerSlave("ctrl", **params)
    s.setup_experiment(0.0, 1.0)
    s.enter_initialization_mode()
    return s


def test_controller_slave_life_cycle():
    tree, frame, plant = load_model_with_plant(ETS7, "end_effector")
    n = tree.n_dof
    s = make_slave(model=str(ETS7), frame=frame, law="force", kp=[2.0], kd=[3.0])
    assert s.port("joint_torque").size == n and s.port("link_force").size == 3 * tree.n_links
    rng = np.random.default_rng(3)
    q0 = rng.uniform(-0.5, 0.5, n)
    cfg = np.r_[0.1, 0.2, 0.3, Rotation.random(random_state=rng).as_quat(), q0]
    x, R = plant.frame_pose(cfg, frame)
    pose_d = np.r_[x + 0.01, Rotation.from_matrix(R).as_quat()]
    s.set_start_values({"base_position": cfg[:3], "base_quaternion": cfg[3:7], "q": q0,
                        "pose_desired": pose_d})
    s.exit_initialization_mode()
    ref = TaskSpaceController(tree, frame, law=4, gains=Gains(kp=2.0, kd=3.0), q_s=q0,
                              verbose=False)
    tau_ref = ref.torque(cfg, np.zeros(6 + n), pose_d)
    assert np.allclose(s.y["joint_torque"], tau_ref, rtol=1e-12, atol=1e-12)
    assert np.allclose(s.y["task_error"][:3], 0.01)
    s.u["qd"][:] = 0.1
    assert s.do_step(0.0, 0.001)
    tau2 = ref.torque(cfg, np.r_[np.zeros(6), np.full(n, 0.1)], pose_d)
    assert np.allclose(s.y["joint_torque"], tau2, rtol=1e-12, atol=1e-12)
    # unchanged inputs keep the outputs; new gains of the slave's controller (not an input
    # port) are seen too
    s.update_outputs(0.001)
    assert np.allclose(s.y["joint_torque"], tau2, rtol=1e-12, atol=1e-12)
    s.ctrl.set_gains(Gains(kp=5.0, kd=1.0))
    s.update_outputs(0.001)
    ref.set_gains(Gains(kp=5.0, kd=1.0))
    tau3 = ref.torque(cfg, np.r_[np.zeros(6), np.full(n, 0.1)], pose_d)
    assert np.abs(tau3 - tau2).max() > 1e-6
    assert np.allclose(s.y["joint_torque"], tau3, rtol=1e-12, atol=1e-12)
    s.u["pose_desired"][3:] = 0.0
    with pytest.raises(SlaveError, match="'pose_desired' has a zero quaternion"):
        s.do_step(0.001, 0.001)


@pytest.mark.parametrize("params,match", [
    ({}, "parameter 'model'"),
    ({"model": "/nonexistent.urdf"}, "nonexistent.urdf. does not exist"),
    ({"model": str(ETS7), "frame": "hand"}, "no frame or link 'hand'"),
    ({"model": str(ETS7), "frame": "end_effector", "law": "fast"}, "unknown control law"),
    ({"model": str(ETS7), "frame": "end_effector", "kd": [1.0, 2.0]}, "'kd'"),
    ({"model": str(ETS7), "frame": "end_effector", "q_s": [1.0, 2.0]}, "q_s"),
])
def test_controller_slave_errors(params, match):
    with pytest.raises(SlaveError, match=match):
        s = make_slave(**params)
        s.exit_initialization_mode()


@pytest.mark.parametrize("law", [3, 4])
def test_mismatched_model_is_an_input_not_a_new_build(tmp_path, monkeypatch, law):
    """Masses and inertias are a run-time input of the compiled law (issue "Campaigns"):
    a second mismatch draw loads the same library (no new .so in the cache), and its
    torques equal the Table 1 formulas on Pinocchio's matrices of the *mismatched* model
    (written to URDF and loaded by Pinocchio)."""
    from symbolic_reference import PinocchioPlant, tree_to_urdf

    from onorbit_cosim.control.controller import Mismatch, perturbed_tree
    from onorbit_cosim.model.urdf import load_urdf

    monkeypatch.setenv("ONORBIT_COSIM_CACHE", str(tmp_path))
    tree = load_urdf(ETS7)
    frame = "end_effector"
    first = TaskSpaceController(tree, frame, law=law, cflags=FAST, verbose=False,
                                mismatch=Mismatch(1.2, 0.9, 0.1, 1))
    libs = sorted(p.name for p in tmp_path.glob("*.so"))
    mm = Mismatch(0.8, 1.15, 0.3, 2)
    ctrl = TaskSpaceController(tree, frame, law=law, cflags=FAST, verbose=False, mismatch=mm)
    assert ctrl.function.info["cache_hit"] and sorted(p.name for p in tmp_path.glob("*.so")) == libs
    assert len(libs) == 1 and not first.function.info["cache_hit"]

    wrong = perturbed_tree(tree, mm)
    frames = {k: (wrong.links[f.link].name, f.transform) for k, f in wrong.frames.items()}
    plant = PinocchioPlant(tree_to_urdf(wrong), wrong.joint_names, frames)
    rng = np.random.default_rng(10 + law)
    n = tree.n_dof
    gains = Gains(kp=rng.uniform(1, 5, 6), kd=rng.uniform(1, 5, 6), w0=0.0,
                  kps=rng.uniform(0.1, 1, n), kds=rng.uniform(0.1, 1, n))
    ctrl.set_gains(gains)
    q_s = rng.normal(size=n)
    ctrl.set_q_s(q_s)
    cfg = np.r_[rng.normal(size=3), Rotation.random(random_state=rng).as_quat(),
                rng.uniform(-1, 1, n)]
    u = 0.3 * rng.normal(size=6 + n)
    fl, tl = rng.normal(size=(2, 3 * tree.n_links))
    x, R = plant.frame_pose(cfg, frame)
    pose_d = np.r_[x + rng.normal(0, 0.05, 3), Rotation.from_matrix(R).as_quat()]
    twist_d, accel_d = rng.normal(size=(2, 6))
    tau = ctrl.torque(cfg, u, pose_d, twist_d, accel_d, fl, tl)
    g = {"kp": gains.kp, "kd": gains.kd, "kps": gains.kps, "kds": gains.kds}
    ref = pin_law(plant, wrong, frame, law, ctrl.actuated, cfg, u, fl, tl, pose_d, twist_d,
                  accel_d, g, q_s)
    assert np.abs(tau - ref).max() < 1e-9 * max(1, np.abs(ref).max())
    # and the mismatch matters: the exact model's torques are not these
    ctrl.set_model(tree)
    assert np.abs(ctrl.torque(cfg, u, pose_d, twist_d, accel_d, fl, tl) - ref).max() > 1e-3


def test_fast_caller_equals_casadi():
    """The per-step call of the controller and planner slaves (control.slave._raw_call: the
    C-level caller of control.fastcall where it can be compiled, else ctypes) evaluates the
    generated code as CasADi's own virtual machine does (inputs of several sizes, a matrix
    output), and keeps doing so after the buffers are rebound."""
    import casadi as ca

    from onorbit_cosim.control import fastcall
    from onorbit_cosim.control.slave import _raw_call
    from onorbit_cosim.symbolic.codegen import compiled_function

    x, y = ca.SX.sym("x", 3), ca.SX.sym("y", 2)

    def build():
        return ca.Function("oc_fast_probe", [x, y],
                           [ca.sin(x) * y[0] + ca.dot(x, x), ca.mtimes(x, y.T)],
                           ["x", "y"], ["a", "B"])

    f = compiled_function("oc_fast_probe", build, {"what": "fastcall test"}, verbose=False)
    call = _raw_call(f)
    if f.info.get("compiled") and fastcall.module() is not None:
        assert type(call).__name__ == "Caller"  # the fast path where it exists
    rng = np.random.default_rng(7)
    for rebind in (False, True):
        if rebind:  # new buffers: the caller reads the pointer arrays at each call
            f.bind({"x": np.zeros(3), "y": np.zeros(2)}, {"a": np.zeros(3), "B": np.zeros(6)})
        xv, yv = rng.normal(size=3), rng.normal(size=2)
        f.inputs["x"][:], f.inputs["y"][:] = xv, yv
        assert call() == 0
        a, B = build()(xv, yv)
        # the same operations in C and in CasADi's VM (libm's sin): equal to rounding
        np.testing.assert_allclose(f.outputs["a"], a.full().ravel(), rtol=1e-15, atol=0)
        np.testing.assert_allclose(f.out("B"), B.full(), rtol=1e-15, atol=0)


def test_memo_evaluates_only_when_the_input_bytes_change():
    """fastcall's memo (C, and its Python twin): same input bytes -> no evaluation (an
    output overwritten by hand stays), other bytes (-0.0 for 0.0 included) or invalidate()
    -> one evaluation, with CasADi's VM as the truth of the values."""
    import casadi as ca

    from onorbit_cosim.control import fastcall
    from onorbit_cosim.control.slave import _raw_call
    from onorbit_cosim.symbolic.codegen import compiled_function

    x = ca.SX.sym("x", 2)

    def build():
        return ca.Function("oc_memo_probe", [x], [ca.cos(x) + 1.0], ["x"], ["y"])

    f = compiled_function("oc_memo_probe", build, {"what": "memo test"}, verbose=False)
    watch = np.zeros(2)
    f.bind({"x": watch})
    memos = [fastcall.Memo(_raw_call(f), watch)]
    fast = fastcall.caller(f, watch)
    if fast is not None:
        memos.append(fast)
    for memo in memos:
        watch[:] = (0.0, 0.5)
        assert memo() == 1
        np.testing.assert_allclose(f.outputs["y"], build()(watch).full().ravel(), rtol=1e-15)
        f.outputs["y"][:] = 7.0
        assert memo() == 0 and np.all(f.outputs["y"] == 7.0)  # not evaluated
        watch[0] = -0.0  # == 0.0, other bytes
        assert memo() == 1 and np.all(f.outputs["y"] != 7.0)
        f.outputs["y"][:] = 7.0
        memo.invalidate()
        assert memo() == 1 and np.all(f.outputs["y"] != 7.0)
        assert memo() == 0


def test_guard_refuses_until_the_watched_bytes_are_accepted():
    """fastcall's guarded caller (C, and its Python twin, the planner's 1 kHz call): a call
    writes t and evaluates (CasADi's VM as the truth) only while the watched bytes are the
    accepted ones; other bytes (-0.0 for 0.0 included) or invalidate() -> 2, nothing
    written."""
    import casadi as ca

    from onorbit_cosim.control import fastcall
    from onorbit_cosim.control.slave import _raw_call
    from onorbit_cosim.symbolic.codegen import compiled_function

    t_sym, g_sym = ca.SX.sym("t"), ca.SX.sym("g", 2)

    def build():
        return ca.Function("oc_guard_probe", [t_sym, g_sym], [ca.sin(t_sym) * g_sym],
                           ["t", "g"], ["y"])

    f = compiled_function("oc_guard_probe", build, {"what": "guard test"}, verbose=False)
    goal, tslot = f.inputs["g"], f.inputs["t"]
    guards = [fastcall.Guard(_raw_call(f), goal, tslot)]
    fast = fastcall.guarded_caller(f, goal, tslot)
    if fast is not None:
        guards.append(fast)
    for guard in guards:
        goal[:] = (0.0, 2.0)
        f.outputs["y"][:] = 7.0
        assert guard(0.3) == 2 and tslot[0] != 0.3 and np.all(f.outputs["y"] == 7.0)
        guard.accept()
        assert guard(0.3) == 0 and tslot[0] == 0.3
        np.testing.assert_allclose(f.outputs["y"], build()(0.3, goal).full().ravel(),
                                   rtol=1e-15)
        goal[0] = -0.0
        f.outputs["y"][:] = 7.0
        assert guard(0.4) == 2 and np.all(f.outputs["y"] == 7.0)
        guard.accept()
        assert guard(0.4) == 0
        guard.invalidate()
        assert guard(0.5) == 2


def test_native_law_calls_are_the_slave_methods():
    """The controller's step and update as the master's compiled ticks make them
    (``native_calls``: the fast-call extension's ``law_step`` / ``law_update``, then the
    continuation when they return -2) against ``do_step`` / ``update_outputs``: the same
    torques, bit for bit, over steps with new inputs, held inputs, new gains (the
    controller's version: a new evaluation) and a zero desired quaternion (the same
    error)."""
    from native_calls import native

    tree, frame, plant = load_model_with_plant(ETS7, "end_effector")
    n = tree.n_dof

    def run(natively: bool):
        s = make_slave(model=str(ETS7), frame=frame, law="force", kp=[2.0], kd=[3.0])
        rng = np.random.default_rng(5)
        q0 = rng.uniform(-0.5, 0.5, n)
        cfg = np.r_[0.1, 0.2, 0.3, Rotation.random(random_state=rng).as_quat(), q0]
        x, R = plant.frame_pose(cfg, frame)
        s.set_start_values({"base_position": cfg[:3], "base_quaternion": cfg[3:7], "q": q0,
                            "pose_desired": np.r_[x + 0.01, Rotation.from_matrix(R).as_quat()]})
        s.exit_initialization_mode()
        step, update = native(s) if natively else (s.do_step, s.update_outputs)
        out = []
        for i in range(8):
            s.u["qd"][:] = 0.01 * i
            if i == 4:
                s.ctrl.set_gains(Gains(kp=5.0, kd=1.0))
            assert step(1e-3 * i, 1e-3)
            update(1e-3 * (i + 1))  # held inputs
            out.append(s.y["joint_torque"].tobytes())
        s.u["pose_desired"][3:] = 0.0
        try:
            step(0.008, 1e-3)
        except SlaveError as e:
            out.append(str(e))
        return out

    py, c = run(False), run(True)
    assert c == py and "zero quaternion" in py[-1] and len(set(py[:-1])) == 8
