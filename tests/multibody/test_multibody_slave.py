"""DartSlave through the slave life-cycle: ports, outputs against Pinocchio, wrench inputs
against closed forms, state save/restore, parameter errors."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from onorbit_cosim.cosim.slave import SlaveError
from onorbit_cosim.multibody.slave import DartSlave

from .conftest import DATA, MODELS, PinBridge


def _make(cls=DartSlave, **p):
    s = cls("s", **p)
    s.setup_experiment(0.0, None)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    return s


def test_ports_follow_ports_md():
    s = DartSlave("robot", model="humanoid")
    ports = {p.name: p for p in s.port_list()}
    L, n = 15, 14
    sizes = {
        "link_force": 3 * L, "link_torque": 3 * L, "joint_torque": n, "base_force": 3,
        "base_torque": 3, "link_com_position": 3 * L, "link_quaternion": 4 * L,
        "link_com_velocity": 3 * L, "link_omega": 3 * L, "base_position": 3,
        "base_quaternion": 4, "base_velocity": 3, "base_omega": 3, "q": n, "qd": n,
        "linear_momentum": 3, "angular_momentum": 3, "com_position": 3, "kinetic_energy": 1,
        "frame_pose_left_grasp": 7, "frame_pose_right_grasp": 7, "frame_pose_head_camera": 7,
    }
    for name, size in sizes.items():
        assert ports[name].size == size, name
    for name in ("link_force", "link_torque", "joint_torque", "base_force", "base_torque"):
        assert ports[name].causality == "input"
    assert "joint_acceleration" not in ports
    s2 = DartSlave("robot", model="ets7", joint_actuation="acceleration",
                   target_model="iss_handrail")
    names = {p.name for p in s2.port_list()}
    assert "joint_acceleration" in names
    assert {"target_base_position", "target_frame_pose_grasp", "target_frame_pose_marker",
            "target_link_force"} <= names
    assert "target_q" not in names  # the ISS has no joints: zero-size ports are left out


@pytest.mark.parametrize("path", [MODELS["humanoid"], MODELS["ets7"],
                                  DATA / "welded_payload.urdf", DATA / "two_link_arm.urdf"])
def test_outputs_match_pinocchio(rng, path):
    pb = PinBridge(path)
    pin = pb.pin
    n = pb.model.nv - 6
    q0 = rng.uniform(-1, 1, n)
    qd0 = rng.normal(size=n)
    quat = Rotation.from_rotvec(rng.normal(size=3)).as_quat()
    s = _make(model=str(path), q0=list(q0), qd0=list(qd0), base_position0=[1.0, -2.0, 0.5],
              base_quaternion0=list(quat), base_velocity0=[0.1, 0.2, -0.3],
              base_omega0=[0.05, -0.02, 0.01])
    x, v = s.skeletons[0].getPositions(), s.skeletons[0].getVelocities()
    np.testing.assert_allclose(s.y["q"], q0)
    np.testing.assert_allclose(s.y["qd"], qd0)
    np.testing.assert_allclose(s.y["base_position"], [1.0, -2.0, 0.5])
    assert abs(abs(np.dot(s.y["base_quaternion"], quat)) - 1.0) < 1e-14
    np.testing.assert_allclose(s.y["base_velocity"], [0.1, 0.2, -0.3])
    np.testing.assert_allclose(s.y["base_omega"], [0.05, -0.02, 0.01])
    qP, vP = pb.config(x), pb.T(x) @ v
    pin.forwardKinematics(pb.model, pb.data, qP, vP)
    pin.updateFramePlacements(pb.model, pb.data)
    tree = s.trees[0]
    for k, lk in enumerate(tree.links):
        fid = pb.model.getFrameId(lk.name)
        oMf = pb.data.oMf[fid]
        np.testing.assert_allclose(s.y["link_com_position"][3 * k:3 * k + 3],
                                   oMf.act(lk.inertial.com), atol=1e-12)
        qk = s.y["link_quaternion"][4 * k:4 * k + 4]
        np.testing.assert_allclose(Rotation.from_quat(qk).as_matrix(), oMf.rotation,
                                   atol=1e-12)
        vel = pin.getFrameVelocity(pb.model, pb.data, fid, pin.LOCAL_WORLD_ALIGNED)
        r = oMf.rotation @ lk.inertial.com
        np.testing.assert_allclose(s.y["link_omega"][3 * k:3 * k + 3], vel.angular, atol=1e-12)
        np.testing.assert_allclose(s.y["link_com_velocity"][3 * k:3 * k + 3],
                                   vel.linear + np.cross(vel.angular, r), atol=1e-12)
    for name in tree.frames:
        oMf = pb.data.oMf[pb.model.getFrameId(name)]
        pose = s.y[f"frame_pose_{name}"]
        np.testing.assert_allclose(pose[:3], oMf.translation, atol=1e-12)
        np.testing.assert_allclose(Rotation.from_quat(pose[3:]).as_matrix(), oMf.rotation,
                                   atol=1e-12)
    h = pin.computeCentroidalMomentum(pb.model, pb.data, qP, vP)
    np.testing.assert_allclose(s.y["linear_momentum"], h.linear, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(s.y["angular_momentum"], h.angular, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(s.y["com_position"], pb.data.com[0], atol=1e-12)
    ke = pin.computeKineticEnergy(pb.model, pb.data, qP, vP)
    assert s.y["kinetic_energy"][0] == pytest.approx(ke, rel=1e-12)


def test_zero_momentum_start(rng):
    pb = PinBridge(MODELS["ets7"])
    s = _make(model="ets7", q0=list(rng.uniform(-1, 1, 6)), qd0=list(rng.normal(size=6)),
              zero_momentum=True)
    x, v = s.skeletons[0].getPositions(), s.skeletons[0].getVelocities()
    h = pb.pin.computeCentroidalMomentum(pb.model, pb.data, pb.config(x), pb.T(x) @ v)
    assert np.abs(h.linear).max() < 1e-12 and np.abs(h.angular).max() < 1e-12
    assert np.abs(s.y["base_omega"]).max() > 1e-6  # the base does counter-rotate


@pytest.mark.parametrize("integrator", ["rk4", "rk2", "dart"])
def test_link_forces_change_linear_momentum_exactly(rng, integrator):
    """dP/dt = sum of the external forces, whatever the motion (the free-joint translation
    rows of every J_k are the identity), so P(T) = P0 + T sum_k f_k."""
    s = _make(model="ets7", integrator=integrator, qd0=[0.3, -0.2, 0.4, 0.1, 0.2, -0.3])
    P0 = s.y["linear_momentum"].copy()
    f = rng.normal(size=21)
    s.u["link_force"][:] = f
    s.u["link_torque"][:] = rng.normal(size=21)
    s.u["base_force"][:] = [1.0, 2.0, 3.0]
    s.u["joint_torque"][:] = rng.normal(size=6)
    for k in range(50):
        s.do_step(k * 0.01, 0.01)  # 10 sub-steps each
    expected = P0 + 0.5 * (f.reshape(7, 3).sum(axis=0) + [1.0, 2.0, 3.0])
    # P = (M(x) v)[3:6] is not linear in the state, so no integrator keeps it exactly: rk4
    # its truncation error only (4th order, ~1e-11); rk2 (2nd order) ~ (h |qd|)^2 with
    # h = 1 ms and |qd| ~ 0.4 rad/s, 1.6e-7 (measured 1.8e-7); dart (semi-implicit Euler)
    # measures P with the new configuration's mass matrix, so it drifts at first order in
    # dt (~1e-3 here)
    rtol = {"rk4": 1e-11, "rk2": 1e-6, "dart": 3e-3}[integrator]
    np.testing.assert_allclose(s.y["linear_momentum"], expected, rtol=rtol, atol=1e-11)


def test_joint_torque_only_conserves_momentum():
    s = _make(model="ets7")
    s.u["joint_torque"][:] = [5.0, -3.0, 2.0, 1.0, -1.0, 0.5]
    for k in range(200):
        s.do_step(k * 1e-3, 1e-3)
    assert np.abs(s.y["linear_momentum"]).max() < 1e-12
    assert np.abs(s.y["angular_momentum"]).max() < 1e-11
    assert np.abs(s.y["qd"]).max() > 1e-3


def test_state_save_and_restore():
    s = _make(model="ets7", qd0=[0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    for k in range(5):
        s.do_step(k * 1e-3, 1e-3)
    st = s.get_state()
    y_saved = s.y["link_quaternion"].copy()
    for k in range(5, 10):
        s.do_step(k * 1e-3, 1e-3)
    y_after = s.y["q"].copy()
    s.set_state(st)
    np.testing.assert_array_equal(s.y["link_quaternion"], y_saved)
    for k in range(5, 10):
        s.do_step(k * 1e-3, 1e-3)
    np.testing.assert_array_equal(s.y["q"], y_after)


def test_target_body_moves_independently():
    s = _make(model="ets7", target_model="iss_handrail", target_base_position0=[10.0, 0, 0],
              target_base_velocity0=[0.0, 0.01, 0.0], target_base_omega0=[0, 0, 0.001])
    s.u["target_base_force"][:] = [0.0, 0.0, 193234.0 * 1e-3]
    for k in range(100):
        s.do_step(k * 0.01, 0.01)
    # closed forms: uniform velocity + constant acceleration F/m = 1e-3 m/s^2 along z
    np.testing.assert_allclose(s.y["target_com_position"], [10.0, 0.01, 0.5 * 1e-3],
                               atol=1e-12)
    # the chaser (at rest, no inputs) is untouched by the target: no contacts, no coupling
    assert np.abs(s.y["linear_momentum"]).max() == 0.0
    assert np.abs(s.y["base_omega"]).max() == 0.0
    g = s.y["target_frame_pose_grasp"]
    assert g.shape == (7,) and abs(np.linalg.norm(g[3:]) - 1.0) < 1e-12


@pytest.mark.parametrize("params, words", [
    ({}, "'model'"),
    ({"model": "no_such_model.urdf"}, "does not exist"),
    ({"model": str(DATA / "negative_mass.urdf")}, "forearm"),
    ({"model": "ets7", "q0": [0.0, 1.0]}, "'q0' needs 6 numbers"),
    ({"model": "ets7", "contacts": True}, "contacts"),
    ({"model": "ets7", "internal_step": 0.0}, "internal_step"),
    ({"model": "ets7", "base_quaternion0": [0, 0, 0, 0]}, "base_quaternion0"),
])
def test_parameter_errors(params, words):
    with pytest.raises(SlaveError, match=words):
        _make(**params)


def test_bad_parameter_values_rejected():
    with pytest.raises(SlaveError, match="integrator"):
        DartSlave("s", model="ets7", integrator="euler")
    with pytest.raises(SlaveError, match="base_position0"):
        DartSlave("s", model="ets7", base_position0=[1.0, 2.0])


def test_contacts_when_asked(tmp_path):
    """Two spheres, contacts on (dart integrator): a perfectly inelastic head-on collision
    (DART's default restitution 0) conserves momentum, the bodies end with the common
    velocity P / (m1 + m2); with contacts off they pass through each other."""
    urdf = tmp_path / "ball.urdf"
    urdf.write_text("""<robot name="ball"><link name="b"><inertial><mass value="2"/>
        <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial>
        <visual><geometry><sphere radius="0.1"/></geometry></visual></link></robot>""")
    common = dict(model=str(urdf), target_model=str(urdf), integrator="dart", internal_step=2e-3,
                  base_velocity0=[0.5, 0, 0], target_base_position0=[1.0, 0, 0])
    s = _make(contacts=True, **common)
    for k in range(1000):
        s.do_step(k * 2e-3, 2e-3)
    v1, v2 = s.y["base_velocity"][0], s.y["target_base_velocity"][0]
    assert v1 + v2 == pytest.approx(0.5, rel=1e-9)  # momentum (equal masses)
    assert v1 == pytest.approx(0.25, abs=2e-3) and v2 == pytest.approx(0.25, abs=2e-3)
    s = _make(contacts=False, **common)
    for k in range(1000):
        s.do_step(k * 2e-3, 2e-3)
    assert s.y["base_velocity"][0] == 0.5 and s.y["target_base_velocity"][0] == 0.0
