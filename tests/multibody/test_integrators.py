"""Conservation and order of the integrators (issue 5, "Show" item 2).

Truths: momentum measured by Pinocchio's centroidal momentum of the simulated state
(independent of DART), the straight-line motion of the CoM (c0 + P t / m), the closed-form
torque-free motion of an axisymmetric rigid body, and the convergence order."""

import numpy as np
import pytest
from scipy.linalg import expm

from onorbit_cosim.cosim.slave import SlaveError
from onorbit_cosim.multibody.slave import DartSlave

from .conftest import DATA, MODELS, PinBridge


def _slave(model, **p):
    s = DartSlave("robot", model=str(model), **p)
    s.setup_experiment(0.0, None)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    return s


def _pin_momentum(pb, skel):
    x, v = skel.getPositions(), skel.getVelocities()
    qP, vP = pb.config(x), pb.T(x) @ v
    h = pb.pin.computeCentroidalMomentum(pb.model, pb.data, qP, vP)
    return h.linear.copy(), h.angular.copy(), pb.data.com[0].copy()


def _run(s, T, dt):
    for k in range(int(round(T / dt))):
        s.do_step(k * dt, dt)


def test_rk4_conserves_momentum_ets7_10s():
    """10 s at dt = 1 ms, joints and base moving, no external wrench: P and L (about the
    CoM) constant to < 1e-8 relative, the CoM on its straight line to < 1e-9 m."""
    pb = PinBridge(MODELS["ets7"])
    s = _slave(MODELS["ets7"], qd0=[0.2, -0.3, 0.4, 0.5, -0.5, 0.6],
               base_velocity0=[0.01, -0.02, 0.005], base_omega0=[0.01, 0.02, -0.01])
    skel = s.skeletons[0]
    P0, L0, c0 = _pin_momentum(pb, skel)
    m = pb.pin.computeTotalMass(pb.model)
    _run(s, 10.0, 1e-3)
    P, L, c = _pin_momentum(pb, skel)
    assert np.linalg.norm(P - P0) / np.linalg.norm(P0) < 1e-8
    assert np.linalg.norm(L - L0) / np.linalg.norm(L0) < 1e-8
    assert np.linalg.norm(c - (c0 + P0 / m * 10.0)) < 1e-9
    # the slave's own momentum outputs agree with Pinocchio's
    np.testing.assert_allclose(s.y["linear_momentum"], P, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(s.y["angular_momentum"], L, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(s.y["com_position"], c, rtol=0, atol=1e-10)


def _drift(integrator, dt, T=2.0):
    path = DATA / "two_link_arm.urdf"
    pb = PinBridge(path)
    s = _slave(path, integrator=integrator, internal_step=dt, qd0=[1.5, -2.0],
               base_omega0=[0.1, -0.2, 0.3], base_velocity0=[0.05, 0.0, 0.0])
    P0, L0, _ = _pin_momentum(pb, s.skeletons[0])
    _run(s, T, dt)
    P, L, _ = _pin_momentum(pb, s.skeletons[0])
    return np.linalg.norm(P - P0), np.linalg.norm(L - L0)


def test_builtin_step_drifts_first_order_rk4_does_not():
    dP1, dL1 = _drift("dart", 1e-3)
    dP2, dL2 = _drift("dart", 5e-4)
    # first order: halving dt halves the drift (ratio 2 within 20 %)
    assert 1.6 < dP1 / dP2 < 2.4 and 1.6 < dL1 / dL2 < 2.4
    assert dP1 > 1e-4  # a visible drift (issue 5 measured ~4e-3 kg m/s on its arm)
    rP, rL = _drift("rk4", 1e-3)
    assert rP < 1e-5 * dP1 and rL < 1e-5 * dL1


def test_rk4_is_fourth_order():
    path = DATA / "two_link_arm.urdf"

    def final(dt):
        s = _slave(path, internal_step=dt, qd0=[1.5, -2.0], base_omega0=[0.5, -0.8, 1.0])
        s.do_step(0.0, 0.4)  # sub-stepped internally at dt
        return np.concatenate([s.y["frame_pose_tip"][:3], s.y["link_quaternion"],
                               s.y["qd"]])

    ref = final(0.4 / 512)
    e1 = np.abs(final(0.4 / 16) - ref).max()
    e2 = np.abs(final(0.4 / 32) - ref).max()
    assert 12.0 < e1 / e2 < 20.0, (e1, e2)


def test_rk2_is_second_order():
    """RKMK2 (integrators.RK2Lie): halving the step divides the error by 4 (the 2-stage
    tableau c2 = 3/4, b = (1/3, 2/3)); against RKMK4 at a far smaller step."""
    path = DATA / "two_link_arm.urdf"

    def final(dt, integrator):
        s = _slave(path, integrator=integrator, internal_step=dt, qd0=[1.5, -2.0],
                   base_omega0=[0.5, -0.8, 1.0])
        s.do_step(0.0, 0.4)  # sub-stepped internally at dt
        return np.concatenate([s.y["frame_pose_tip"][:3], s.y["link_quaternion"],
                               s.y["qd"]])

    ref = final(0.4 / 512, "rk4")
    e1 = np.abs(final(0.4 / 32, "rk2") - ref).max()
    e2 = np.abs(final(0.4 / 64, "rk2") - ref).max()
    e3 = np.abs(final(0.4 / 128, "rk2") - ref).max()
    assert 3.0 < e1 / e2 < 5.0 and 3.0 < e2 / e3 < 5.0, (e1, e2, e3)


def _top_error(tmp_path, integrator, dt, T=5.0):
    """Largest entry of R - R_exact after ``T`` of the torque-free axisymmetric top (below),
    and the base position's error."""
    I1, I3, m = 2.0, 3.5, 3.0
    urdf = tmp_path / "top.urdf"
    urdf.write_text(f"""<robot name="top"><link name="body"><inertial><mass value="{m}"/>
        <inertia ixx="{I1}" ixy="0" ixz="0" iyy="{I1}" iyz="0" izz="{I3}"/></inertial></link>
        </robot>""")
    w0 = np.array([0.7, -0.4, 1.3])  # world = body axes at t = 0 (R0 = I)
    s = _slave(urdf, integrator=integrator, internal_step=dt, base_omega0=list(w0),
               base_velocity0=[0.1, 0.2, 0.3])
    _run(s, T, dt)
    Ivec = np.array([I1, I1, I3])
    L = Ivec * w0
    hat = lambda a: np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    R_exact = expm(hat(L) * T / I1) @ expm(hat([0, 0, 1.0]) * (1 / I3 - 1 / I1) * L[2] * T)
    from scipy.spatial.transform import Rotation

    R = Rotation.from_quat(s.y["base_quaternion"]).as_matrix()
    return (np.abs(R - R_exact).max(),
            np.abs(s.y["base_position"] - np.array([0.1, 0.2, 0.3]) * T).max())


def test_rk4_torque_free_symmetric_body_closed_form(tmp_path):
    """Axisymmetric body (I1 = I2): R(t) = exp([L]x t / I1) R0 exp([e3]x (1/I3 - 1/I1) L3 t),
    with L the (constant) world angular momentum and L3 its body-z component. An oblate top
    (I3 > I1) that a real mass distribution can have: I3 <= 2 I1 (the triangle inequality the
    multibody slave enforces)."""
    err_R, err_p = _top_error(tmp_path, "rk4", 1e-3)
    assert err_R < 1e-10
    assert err_p < 1e-12


def test_rk2_torque_free_symmetric_body_closed_form(tmp_path):
    """The same top with RKMK2: against the closed form, the error at 1 ms is of the size
    of a second-order method's (C h^2 with C of the order of |w|^3 T = 1.6^3 * 5 ~ 20:
    below 2e-5) and falls by 4 when the step halves; the base translation is exact."""
    e1, p1 = _top_error(tmp_path, "rk2", 1e-3)
    e2, p2 = _top_error(tmp_path, "rk2", 5e-4)
    assert e1 < 2e-5
    assert 3.5 < e1 / e2 < 4.5, (e1, e2)
    assert p1 < 1e-12 and p2 < 1e-12


@pytest.mark.parametrize("integrator", ["rk4", "rk2", "dart"])
def test_constant_base_force_closed_form(integrator):
    """A constant force at the base CoM of the (joint-less) ISS: c(t) = F t^2 / (2 m)."""
    s = _slave(MODELS["iss_handrail"], integrator=integrator)
    m = 193234.0
    F = np.array([100.0, -50.0, 20.0])
    s.u["base_force"][:] = F
    T = 2.0
    _run(s, T, 1e-2)
    # semi-implicit Euler gives c = F/m dt^2 (N (N + 1) / 2) for N steps: exact up to O(dt)
    # (RKMK2, second order, integrates a constant acceleration exactly as RKMK4 does)
    tol = 0.02 * np.linalg.norm(F) / m * T**2 if integrator == "dart" else 1e-12
    np.testing.assert_allclose(s.y["com_position"], F / m * T**2 / 2, atol=tol)
    np.testing.assert_allclose(s.y["linear_momentum"], F * T, rtol=1e-10)


def test_generated_stages_equal_the_scalar_helpers():
    """The generated RKMK4 stage and final functions (two skeletons of 7 and 6 dofs) give
    bit for bit the numbers of the scalar helpers they transcribe (rotations.py, tested
    against scipy; ``_dexp_inv_so3_t``, tested against finite differences), on rotation
    increments at every branch: zero, the series ranges (|theta| < 1e-6, < 1e-4), large
    angles whose product quaternion has w < 0, and near pi."""
    from onorbit_cosim.multibody.integrators import _compiled, _dexp_inv_so3_t
    from onorbit_cosim.rotations import quat_from_rotvec, quat_mul, rotvec_from_unit_quat

    dofs, offsets, n = (7, 6), (0, 7), 13
    stage, final = _compiled("stage", dofs), _compiled("final", dofs)
    rng = np.random.default_rng(11)

    def retract(x0, delta):
        x = x0 + delta
        for o in offsets:
            q = quat_mul(quat_from_rotvec(delta[o:o + 3]), quat_from_rotvec(x0[o:o + 3]))
            x[o:o + 3] = rotvec_from_unit_quat(q)
        return x

    def unit(k):
        u = rng.normal(size=3)
        return u / np.linalg.norm(u) * k

    for mag0, mag in [(0.3, 0.0), (2.0, 3e-7), (1.0, 5e-5), (3.1, 2.5), (3.14159, 0.9),
                      (0.0, 1.2), (1.5, 1e-3)]:
        x0, v0, a, d = (rng.normal(size=n) for _ in range(4))
        for o in offsets:
            x0[o:o + 3] = unit(mag0)
            d[o:o + 3] = unit(mag) / 0.5
        c = 0.5
        got = stage.evaluate(x0=x0, v0=v0, a=a, d=d, c=c)
        v, e = v0 + c * a, c * d
        dn = v.copy()
        for o in offsets:
            dn[o:o + 3] = _dexp_inv_so3_t(*e[o:o + 3].tolist(), *v[o:o + 3].tolist())
        assert np.array_equal(got["x"].ravel(), retract(x0, e)), (mag0, mag)
        assert np.array_equal(got["v"].ravel(), v)
        assert np.array_equal(got["dn"].ravel(), dn), (mag0, mag)

        A = [rng.normal(size=n) for _ in range(4)]
        D = [rng.normal(size=n) * mag for _ in range(3)]
        h = 0.01
        got = final.evaluate(x0=x0, v0=v0, a1=A[0], a2=A[1], a3=A[2], a4=A[3], d2=D[0],
                             d3=D[1], d4=D[2], h6=h / 6.0)
        delta = h / 6.0 * (v0 + 2.0 * D[0] + 2.0 * D[1] + D[2])
        x = retract(x0, delta)
        assert np.array_equal(got["x"].ravel(), x)
        assert np.array_equal(got["v"].ravel(),
                              v0 + h / 6.0 * (A[0] + 2.0 * A[1] + 2.0 * A[2] + A[3]))
        qb = [c for o in offsets for c in quat_from_rotvec(x[o:o + 3])]
        assert np.array_equal(got["qb"].ravel(), qb)


@pytest.mark.parametrize("integrator", ["rk4", "rk2"])
def test_direct_step_equals_dartpy_calls(integrator):
    """The C driver of the RK4 (and RK2) step (dart_direct.py: DART's functions called without
    dartpy) gives bit for bit the states and outputs of the same step through dartpy's
    calls (``setPositions``, ``computeForwardDynamics``, ``getAccelerations``...), for two
    skeletons under link wrenches and joint torques; and ``RK4Lie.step`` with a new force
    vector per call, and with none (the skeleton's own forces), agrees with dartpy's too."""
    from onorbit_cosim.multibody.integrators import RK2Lie, RK4Lie
    from onorbit_cosim.symbolic.codegen import find_compiler

    if find_compiler() is None:
        pytest.skip("no C compiler: the driver is not built and dartpy's calls are used")
    # held inputs, one sub-step per step; then prescribed joint accelerations with input
    # derivatives (inputs at the sub-step midpoints) and 3 sub-steps per step
    for extra, interp, dt in (({}, False, 1e-3),
                              ({"joint_actuation": "acceleration", "internal_step": 4e-4},
                               True, 1e-3)):
        slaves = []
        for direct in (True, False):
            s = _slave(MODELS["ets7"], target_model=str(MODELS["iss_handrail"]),
                       target_base_position0=[3.0, 0.2, -1.0],
                       target_base_omega0=[0.0, 0.01, 0.02], integrator=integrator,
                       q0=[0.1, -0.2, 0.3, 0.1, 0.2, -0.1], qd0=[0.05] * 6, **extra)
            s._integrator.direct = direct
            rng = np.random.default_rng(5)
            for k, v in s.u.items():
                v[:] = rng.normal(size=v.size) * (1e-2 if "joint" in k else 1e-3)
                if interp:
                    s.du[k][:] = rng.normal(size=v.size) * 1e-2
            _run(s, 0.02, dt)
            slaves.append(s)
        a, b = slaves
        assert a._integrator._plan.direct is not None and b._integrator._plan.direct is None
        assert (a._fast is not None) is not interp  # the held-input path: forces in C too
        for sa, sb in zip(a.skeletons, b.skeletons, strict=True):
            assert np.array_equal(sa.getPositions(), sb.getPositions())
            assert np.array_equal(sa.getVelocities(), sb.getVelocities())
        for k in a.y:
            assert np.array_equal(a.y[k], b.y[k]), k
        if interp:  # the midpoint inputs on the flat buffers: u + tau du, port by port
            assert a._ui is not None
            got = a._inputs_at(3e-4)
            for k, v in a.u.items():
                assert np.array_equal(got[k], v + 3e-4 * a.du[k]), k
    sa, sb = a.skeletons[0], b.skeletons[0]
    for direct, sk in ((True, sa), (False, sb)):
        rk4 = {"rk4": RK4Lie, "rk2": RK2Lie}[integrator](direct=direct)
        for k in range(5):
            rk4.step(sk, 1e-3, np.full(sk.getNumDofs(), 1e-3 * k) if k < 3 else None)
        assert (rk4.plan((sk,)).direct is None) is not direct
    assert np.array_equal(sa.getPositions(), sb.getPositions())
    assert np.array_equal(sa.getVelocities(), sb.getVelocities())


def test_direct_step_refuses_what_it_cannot_check():
    """The driver is not used on an object that is not a dartpy Skeleton, and a skeleton
    whose dofs changed after the plan was made gives an error, not a read of stale
    pointers."""
    import dartpy as dart

    from onorbit_cosim.multibody.dart_direct import skeleton_handles
    from onorbit_cosim.multibody.integrators import RK4Lie
    from onorbit_cosim.symbolic.codegen import find_compiler

    assert skeleton_handles(object()) is None
    if find_compiler() is None:
        pytest.skip("no C compiler: the driver is not built")
    sk = dart.dynamics.Skeleton("probe")
    _, body = sk.createFreeJointAndBodyNodePair(None, dart.dynamics.FreeJointProperties())
    body.setMass(2.0)
    rk4 = RK4Lie()
    rk4.step(sk, 1e-3, np.ones(6))
    assert rk4.plan((sk,)).direct is not None
    sk.createRevoluteJointAndBodyNodePair(body, dart.dynamics.RevoluteJointProperties())
    with pytest.raises(RuntimeError, match="number of dofs"):
        rk4.step(sk, 1e-3, np.ones(6))


@pytest.mark.parametrize("integrator", ["rk4", "rk2"])
def test_do_step_gate_and_its_fallbacks_equal_dartpy_calls(integrator):
    """The slave's common step in one C call (``DirectStep.set_gate``: it checks the
    Jacobians' validity, the input derivatives and the sub-step count itself, and sets the
    step coefficients when h changes in its last bits, as the master's t_(k+1) - t_k does)
    gives bit for bit the outputs of the same steps through dartpy's calls, over a run that
    also leaves the gate: a restored state (DART's Jacobians for one step, then the
    compiled function's with its constant entries put back), input derivatives, a step of
    two sub-steps; the gate called as a built-in function, then through ctypes; and a
    state that overflows is refused on both paths."""
    from onorbit_cosim.symbolic.codegen import find_compiler

    if find_compiler() is None:
        pytest.skip("no C compiler: the driver is not built and dartpy's calls are used")
    slaves, slow = [], []
    for direct in (True, False):
        s = _slave(MODELS["ets7"], target_model=str(MODELS["iss_handrail"]),
                   target_base_position0=[3.0, 0.2, -1.0], target_base_omega0=[0.0, 0.01, 0.02],
                   q0=[0.1, -0.2, 0.3, 0.1, 0.2, -0.1], qd0=[0.05] * 6, integrator=integrator)
        s._integrator.direct = direct
        calls = [0]
        step = s.step

        def counted(t, h, _step=step, _calls=calls):
            _calls[0] += 1
            return _step(t, h)

        s.step = counted
        slaves.append(s)
        slow.append(calls)
    rng = np.random.default_rng(11)
    # the master's times i / 1000 (h varies in its last bits); 40 ms -> 42 ms: two sub-steps
    times = [i / 1000.0 for i in (*range(41), *range(42, 62))]
    for k, (t, t1) in enumerate(zip(times[:-1], times[1:], strict=True)):
        inputs = {key: rng.normal(size=v.size) * (1e-2 if "joint" in key else 1e-3)
                  for key, v in slaves[0].u.items()}
        if k == 50:  # from here the driver's gate through ctypes, not the built-in function
            assert type(slaves[0]._gate).__name__ in ("builtin_function_or_method",
                                                      "NoneType")
            slaves[0]._gate = None
        for s in slaves:
            if k == 20:
                s.set_state(s.get_state())  # the held Jacobians are no longer valid
            for key, v in inputs.items():
                s.u[key][:] = v
                s.du[key][:] = 1e-2 if 30 <= k < 33 else 0.0
            assert s.do_step(t, t1 - t) is True
        for key in slaves[0].y:
            assert np.array_equal(slaves[0].y[key], slaves[1].y[key]), (k, key)
    a, b = slaves
    assert a._integrator._plan.direct is not None and b._integrator._plan.direct is None
    assert a._do_call is not None and b._do_call is None
    # the first step (the plan is made in it), the restored state, 3 with du, 2 sub-steps
    assert slow[0][0] == 6 and slow[1][0] == 60
    for s in slaves:
        s.u["base_torque"][:] = 1e300
        with pytest.raises(SlaveError, match="overflow|non-finite"):
            s.do_step(times[-1], 1e-3)


@pytest.mark.parametrize("integrator", ["rk4", "rk2"])
def test_native_step_is_do_step(integrator):
    """The DART slave's step as the master's compiled ticks make it (``native_calls``:
    master_loop.c's ``gate_step`` around the driver's gate, the continuation for its other
    codes) gives bit for bit the outputs of ``do_step``, over steps that leave the gate
    (the first one, which makes the plan; a restored state; input derivatives; two
    sub-steps), and refuses an overflowing state the same way."""
    from native_calls import native as native_calls

    slaves = [_slave(MODELS["ets7"], target_model=str(MODELS["iss_handrail"]),
                     target_base_position0=[3.0, 0.2, -1.0], q0=[0.1, -0.2, 0.3, 0.1, 0.2, -0.1],
                     qd0=[0.05] * 6, integrator=integrator) for _ in range(2)]
    native, update = native_calls(slaves[1])
    assert update is None

    rng = np.random.default_rng(12)
    times = [i / 1000.0 for i in (*range(41), *range(42, 52))]
    for k, (t, t1) in enumerate(zip(times[:-1], times[1:], strict=True)):
        inputs = {key: rng.normal(size=v.size) * (1e-2 if "joint" in key else 1e-3)
                  for key, v in slaves[0].u.items()}
        for s in slaves:
            if k == 20:
                s.set_state(s.get_state())
            for key, v in inputs.items():
                s.u[key][:] = v
                s.du[key][:] = 1e-2 if 30 <= k < 33 else 0.0
        assert slaves[0].do_step(t, t1 - t) is True and native(t, t1 - t) is True
        for key in slaves[0].y:
            assert np.array_equal(slaves[0].y[key], slaves[1].y[key]), (k, key)
    assert slaves[1]._gate_ctx.fn is not None  # (the gate was taken)
    errors = []
    for s, call in ((slaves[0], slaves[0].do_step), (slaves[1], native)):
        s.u["base_torque"][:] = 1e300
        with pytest.raises(SlaveError, match="overflow|non-finite") as e:
            call(times[-1], 1e-3)
        errors.append(str(e.value))
    assert errors[0] == errors[1]
