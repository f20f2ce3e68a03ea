"""Quintic minimum-jerk planner: boundary conditions, the closed-form minimum-jerk
profile, exact angular rates (finite differences of the attitude), re-planning."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from onorbit_cosim.control.planner import PoseTrajectory, quintic_coefficients
from onorbit_cosim.control.slave import PlannerSlave
from onorbit_cosim.cosim.slave import SlaveError


def pose(x, rotvec):
    return np.r_[x, Rotation.from_rotvec(rotvec).as_quat()]


def test_minimum_jerk_profile_from_rest():
    """From rest: x0 + (x1 - x0)(10 s^3 - 15 s^4 + 6 s^5) (Flash & Hogan 1985); the
    attitude rotates about one fixed axis with the same profile (slerp)."""
    p0, p1 = pose([0.1, 0.2, 0.3], [0.1, 0, 0]), pose([0.5, -0.2, 0.4], [0.2, 0.5, -0.3])
    T = 2.0
    tr = PoseTrajectory.plan(1.0, T, p0, p1)
    R0 = Rotation.from_quat(p0[3:])
    phi1 = (Rotation.from_quat(p1[3:]) * R0.inv()).as_rotvec()
    for t in np.linspace(1.0, 3.0, 7):
        s = (t - 1.0) / T
        shape = 10 * s**3 - 15 * s**4 + 6 * s**5
        ps, tw, ac = tr.evaluate(t)
        assert np.allclose(ps[:3], p0[:3] + (p1[:3] - p0[:3]) * shape, atol=1e-14)
        R = Rotation.from_rotvec(phi1 * shape) * R0
        assert (Rotation.from_quat(ps[3:]) * R.inv()).magnitude() < 1e-13
        sd = (30 * s**2 - 60 * s**3 + 30 * s**4) / T
        assert np.allclose(tw, np.r_[(p1[:3] - p0[:3]) * sd, phi1 * sd], atol=1e-13)
    ps, tw, ac = tr.evaluate(5.0)  # held at the goal
    assert np.allclose(ps[:3], p1[:3]) and not tw.any() and not ac.any()


def test_quintic_boundary_conditions():
    rng = np.random.default_rng(0)
    x0, v0, a0, x1 = rng.normal(size=(4, 3))
    T = 1.7
    c = quintic_coefficients(x0, v0, a0, x1, T)
    P = np.polynomial.polynomial
    for k in range(3):
        poly = c[:, k]
        assert np.isclose(P.polyval(0, poly), x0[k]) and np.isclose(P.polyval(T, poly), x1[k])
        d1, d2 = P.polyder(poly), P.polyder(poly, 2)
        assert np.isclose(P.polyval(0, d1), v0[k]) and abs(P.polyval(T, d1)) < 1e-12
        assert np.isclose(P.polyval(0, d2), a0[k]) and abs(P.polyval(T, d2)) < 1e-12


def test_angular_rates_are_exact_with_a_moving_start():
    """A re-plan from a moving start: omega, omegadot vs central differences of R(t)."""
    rng = np.random.default_rng(1)
    tw0, ac0 = rng.normal(size=6), rng.normal(size=6)
    tr = PoseTrajectory.plan(0.0, 1.5, pose([0, 0, 0], [0.3, -0.2, 0.1]),
                             pose([1, 2, 3], [-1.0, 0.8, 0.5]), tw0, ac0)
    ps, tw, ac = tr.evaluate(0.0)
    assert np.allclose(tw, tw0, atol=1e-14) and np.allclose(ac, ac0, atol=1e-14)
    h = 1e-5
    for t in (0.3, 0.8, 1.2):
        Rp = Rotation.from_quat(tr.evaluate(t + h)[0][3:])
        Rm = Rotation.from_quat(tr.evaluate(t - h)[0][3:])
        omega_fd = (Rp * Rm.inv()).as_rotvec() / (2 * h)  # world-axes rate
        _, tw, ac = tr.evaluate(t)
        assert np.allclose(tw[3:], omega_fd, atol=1e-8)
        w_fd = (tr.evaluate(t + h)[1] - tr.evaluate(t - h)[1]) / (2 * h)
        assert np.allclose(ac, w_fd, atol=1e-6)


def make_planner(**params):
    s = PlannerSlave("planner", **params)
    s.setup_experiment(0.0, 10.0)
    s.enter_initialization_mode()
    return s


def test_planner_slave_replans_when_the_goal_moves():
    start, goal = pose([0, 0, 0], [0, 0, 0]), pose([0.3, 0, 0], [0, 0, 0.4])
    s = make_planner(duration=1.0)
    s.set_start_values({"pose_current": start, "pose_goal": goal})
    s.exit_initialization_mode()
    assert np.allclose(s.y["pose_desired"], start)
    h = 0.01
    t = 0.0
    for _ in range(50):
        s.do_step(t, h)
        t += h
    before = s.y["pose_desired"].copy(), s.y["twist_desired"].copy()
    assert s.n_plans == 1
    new_goal = pose([0.3, 0.2, 0.1], [0, 0.2, 0.4])
    s.u["pose_goal"][:] = new_goal
    s.do_step(t, h)
    assert s.n_plans == 2
    # continuous re-plan: the desired motion goes on smoothly from where it was
    assert np.linalg.norm(s.y["pose_desired"][:3] - before[0][:3]) < 2 * h * (
        np.linalg.norm(before[1][:3]) + 1e-3)
    for _ in range(200):
        t += h
        s.do_step(t, h)
    assert np.allclose(s.y["pose_desired"][:3], new_goal[:3], atol=1e-12)
    assert np.allclose(s.y["twist_desired"], 0.0)


def test_planner_slave_bad_parameters():
    s = make_planner(duration=0.0)
    s.set_start_values({"pose_goal": pose([0, 0, 0], [0, 0, 0])})
    with pytest.raises(SlaveError, match="duration"):
        s.exit_initialization_mode()
    s = make_planner(pose_start=[1.0, 2.0])
    with pytest.raises(SlaveError, match="pose_start"):
        s.exit_initialization_mode()


@pytest.mark.parametrize("compiled", [True, False])
def test_planner_slave_outputs_are_the_closed_form(compiled, monkeypatch):
    """The slave's outputs (compiled closed form, or the Python one without a compiler) are
    the numbers of PoseTrajectory.evaluate (checked above against the minimum-jerk profile
    and finite differences) of the plan in force, bit for bit, through re-plans from a
    moving desired state."""
    if not compiled:
        monkeypatch.setenv("ONORBIT_COSIM_NO_COMPILE", "1")
    s = make_planner(duration=0.5)
    s.set_start_values({"pose_current": pose([0, 0, 0], [0.1, 0, 0]),
                        "pose_goal": pose([0.3, 0, 0.1], [0, 0.2, 0.4])})
    s.exit_initialization_mode()
    assert (s._fn is not None) == compiled
    rng = np.random.default_rng(5)
    h = 0.01
    for k in range(80):
        if k % 7 == 3:
            s.u["pose_goal"][:] = pose(rng.normal(0, 0.3, 3), rng.normal(0, 0.5, 3))
        s.do_step(k * h, h)
        ref = np.concatenate(s.traj.evaluate(k * h + h))  # the time do_step reached
        got = np.concatenate([s.y["pose_desired"], s.y["twist_desired"], s.y["accel_desired"]])
        assert np.array_equal(got, ref), k
    assert s.n_plans == 1 + 80 // 7 + (80 % 7 > 3)


def test_compiled_plan_is_plan_bit_for_bit():
    """The compiled re-plan (planner.plan_function, the planner slave's re-plan from the
    desired state) gives PoseTrajectory.plan's parameters bit for bit, signs of zeros
    included (rotations about one axis, zero and -0.0 rates, equal positions); a rotation
    below 1e-300 is flagged for plan() itself."""
    from onorbit_cosim.control.planner import PoseTrajectory, plan_function

    f = plan_function()
    if f is None:
        pytest.skip("no C compiler: the planner re-plans in Python only")
    f.inputs["consts"][:] = (8.0, 3.0, 4.0, 5.0, -1.0)
    rng = np.random.default_rng(9)
    flagged = 0
    for i in range(400):
        p0 = rng.normal(size=7)
        pg = rng.normal(size=7)
        if i % 5 == 0:
            pg[3:] = -2.0 * p0[3:]  # the same attitude
        if i % 3 == 0:
            p0[3:5], pg[3:5] = 0.0, rng.choice([0.0, -0.0], 2)  # about z
        if i % 4 == 0:
            p0[:3] = pg[:3]
        tw, ac = rng.normal(size=6) * (i % 2), rng.normal(size=6) * (i % 3 > 0)
        if i % 7 == 0:
            tw[:], ac[3:] = -0.0, -0.0
        want = np.array(PoseTrajectory.plan(0.25, 8.0, p0, pg, tw, ac).parameters())
        f.inputs["t0"][0] = 0.25
        f.inputs["start"][:] = np.r_[p0, tw, ac]
        f.inputs["goal"][:] = pg
        f()
        if f.outputs["check"][2] < 1e-300:
            flagged += 1
            continue
        assert f.outputs["plan"].tobytes() == want.tobytes(), i
    assert 0 < flagged < 400


def test_planner_native_step_is_do_step():
    """The planner's step as the master's compiled ticks make it (``native_calls``: the
    fast-call extension's ``planner_step``, then ``do_step`` where it returns -2) gives the
    outputs, re-plans and outputs' time of ``do_step``, bit for bit, over a run whose goal
    moves every 33 steps (a camera's frames) and once by less than the tolerances."""
    from native_calls import native

    rng = np.random.default_rng(8)
    goals = [pose(rng.normal(size=3) * 0.3, rng.normal(size=3) * 0.3) for _ in range(6)]
    goals[3] = goals[2].copy()
    goals[3][0] += 1e-9  # below replan_tol_m: no re-plan

    def run(natively: bool):
        s = make_planner(duration=1.0)
        s.set_start_values({"pose_current": pose([0, 0, 0], [0, 0, 0]),
                            "pose_goal": goals[0]})
        s.exit_initialization_mode()
        step, update = native(s) if natively else (s.do_step, None)
        assert update is None
        out = []
        for k in range(180):
            s.u["pose_goal"][:] = goals[k // 33]
            assert step(k * 1e-3, 1e-3)
            out.append((s._y_all.tobytes(), s.n_plans, s._t_out))
        return out

    py, c = run(False), run(True)
    assert c == py and py[-1][1] == 5  # the first plan and four re-plans
