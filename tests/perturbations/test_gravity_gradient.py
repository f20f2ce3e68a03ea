"""Gravity-gradient torque: the published case, and pitch libration / divergence of a
rigid body in a circular orbit integrated with scipy (paper eq. 3, errata corrections)."""

from __future__ import annotations

import numpy as np
import pytest
from perturbation_truth import MU, elements_to_rv, mrp_to_dcm
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from onorbit_cosim.perturbations.gravity import gravity_gradient_torque
from onorbit_cosim.rotations import quats_to_matrices as quaternion_to_matrix

DEG = np.pi / 180


def published_case():
    """a = 7000 km, e = 1e-4, i = 33.3, RAAN = 48.2, argp = 347.8, nu = 85.3 deg,
    I = diag(500, 800, 350) kg m^2, sigma_BN = (0.1, 0.2, -0.3) (Basilisk's
    gravity-gradient effector unit test)."""
    r, v = elements_to_rv(7000e3, 1e-4, 33.3 * DEG, 48.2 * DEG, 347.8 * DEG, 85.3 * DEG)
    return r, np.diag([500.0, 800.0, 350.0]), np.array([0.1, 0.2, -0.3])


def test_quaternion_to_matrix_matches_scipy():
    rng = np.random.default_rng(3)
    q = rng.normal(size=(20, 4))
    assert np.allclose(quaternion_to_matrix(q), Rotation.from_quat(q).as_matrix(), atol=1e-15)


@pytest.mark.parametrize("offset", [0.0, 3.0])
def test_gg_torque_equals_body_frame_formula_rotated(offset):
    r, inertia, sigma = published_case()
    bn = mrp_to_dcm(sigma)  # world -> body components
    # independent route: everything in body axes, rotate the torque to the world at the end
    rho = np.array([offset, -offset, 0.5 * offset])
    rk = r + rho
    rb = bn @ (rk / np.linalg.norm(rk))
    tau_body = 3 * MU / np.linalg.norm(rk) ** 3 * np.cross(rb, inertia @ rb)
    truth = bn.T @ tau_body
    # the code: quaternion link -> F_g (scipy's MRP is the same attitude: [BN]^T = R)
    quat = Rotation.from_mrp(sigma).as_quat()
    assert np.allclose(Rotation.from_quat(quat).as_matrix(), bn.T, atol=1e-15)
    tau = gravity_gradient_torque(r, rho[None], quaternion_to_matrix(quat[None]), inertia[None])
    err = np.linalg.norm(tau[0] - truth) / np.linalg.norm(truth)
    assert err < 1e-10, err
    # sanity on magnitude: 3 n^2 (I_max - I_min) bounds the torque
    assert np.linalg.norm(truth) < 3 * MU / np.linalg.norm(rk) ** 3 * 450


def test_gg_torque_vectorised_over_links_and_zero_for_symmetric_cases():
    r, inertia, _ = published_case()
    rng = np.random.default_rng(4)
    quats = Rotation.random(6, random_state=5).as_quat()
    rho = rng.normal(size=(6, 3))
    inertias = np.array([inertia * (k + 1) for k in range(6)])
    tau = gravity_gradient_torque(r, rho, quaternion_to_matrix(quats), inertias)
    for k in range(6):
        one = gravity_gradient_torque(r, rho[k:k + 1], quaternion_to_matrix(quats[k:k + 1]),
                                      inertias[k:k + 1])
        assert np.allclose(tau[k], one[0], rtol=1e-15, atol=0)
    # a sphere feels no gravity-gradient torque, nor a body with a principal axis radial
    sphere = gravity_gradient_torque(r, rho, quaternion_to_matrix(quats), np.array([np.eye(3)] * 6))
    assert np.max(np.abs(sphere)) < 1e-20
    x = r / np.linalg.norm(r)
    z = np.cross(x, [0.0, 0.0, 1.0])
    z /= np.linalg.norm(z)
    aligned = Rotation.from_matrix(np.column_stack([x, np.cross(z, x), z])).as_quat()
    t0 = gravity_gradient_torque(r, np.zeros((1, 3)), quaternion_to_matrix(aligned[None]),
                                 inertia[None])
    assert np.linalg.norm(t0) < 1e-12 * 3 * MU / np.linalg.norm(r) ** 3 * 450


# ----------------------------------------------------------------- rigid-body libration
R0 = 7000e3
N = np.sqrt(MU / R0**3)


def orbit_frame(t):
    """Circular inclined orbit: position and the LVLH axes (x radial, y along, z normal)."""
    i, raan = 33.3 * DEG, 48.2 * DEG
    q = np.array([[np.cos(raan), -np.sin(raan), 0], [np.sin(raan), np.cos(raan), 0], [0, 0, 1]])
    q = q @ np.array([[1, 0, 0], [0, np.cos(i), -np.sin(i)], [0, np.sin(i), np.cos(i)]])
    c, s = np.cos(N * t), np.sin(N * t)
    x = q @ [c, s, 0.0]
    y = q @ [-s, c, 0.0]
    z = q[:, 2]
    return R0 * x, np.column_stack([x, y, z])


# body axes (roll, pitch, yaw) = (along-track, orbit normal, radial) in LVLH components
BODY_IN_LVLH = np.column_stack([[0, 1.0, 0], [0, 0, 1.0], [1.0, 0, 0]])


def simulate_pitch(inertia_rpy, theta0, t_end, **kw):
    inertia = np.diag(inertia_rpy)
    inv = np.diag(1 / np.asarray(inertia_rpy))
    _, lvlh0 = orbit_frame(0.0)
    c, s = np.cos(theta0), np.sin(theta0)
    pitch = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])  # about LVLH z (the pitch axis)
    R = lvlh0 @ pitch @ BODY_IN_LVLH  # body -> ECI
    w_body = R.T @ (N * lvlh0[:, 2])  # co-rotating with LVLH

    def rhs(t, y):
        Rm = y[:9].reshape(3, 3)
        w = y[9:]
        pos, _ = orbit_frame(t)
        tau_w = gravity_gradient_torque(pos, np.zeros((1, 3)), Rm[None], inertia[None])[0]
        wx = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        return np.concatenate([(Rm @ wx).ravel(), inv @ (Rm.T @ tau_w - np.cross(w, inertia @ w))])

    sol = solve_ivp(rhs, (0, t_end), np.concatenate([R.ravel(), w_body]), method="DOP853",
                    rtol=1e-10, atol=1e-13, dense_output=True, **kw)
    assert sol.success

    def theta(t):
        _, lv = orbit_frame(t)
        m = lv.T @ sol.sol(t)[:9].reshape(3, 3) @ BODY_IN_LVLH.T  # rotation w.r.t. aligned
        return np.arctan2(m[1, 0], m[0, 0])

    return theta


def test_stable_pitch_libration_frequency():
    roll, pitch, yaw = 500.0, 800.0, 350.0
    omega_p = N * np.sqrt(3 * (roll - yaw) / pitch)
    orbits = 21
    theta = simulate_pitch((roll, pitch, yaw), 1e-3, orbits * 2 * np.pi / N)
    ts = np.linspace(0, orbits * 2 * np.pi / N, 4000)
    th = np.array([theta(t) for t in ts])
    # zero crossings, refined by linear interpolation on a fine grid then by bisection
    from scipy.optimize import brentq

    idx = np.flatnonzero(np.sign(th[:-1]) != np.sign(th[1:]))
    crossings = np.array([brentq(theta, ts[i], ts[i + 1], xtol=1e-9) for i in idx])
    half = np.polyfit(np.arange(crossings.size), crossings, 1)[0]
    measured = np.pi / half
    assert crossings.size > 25  # 20+ orbits, ~15 libration periods
    rel = abs(measured / omega_p - 1)
    # amplitude 1e-3 rad: the sin(2 theta) nonlinearity shifts the frequency by ~theta0^2/4
    assert rel < 1e-3, rel
    assert np.max(np.abs(th)) < 1.01e-3  # librates, does not drift


def test_unstable_inertia_diverges_at_predicted_rate():
    roll, pitch, yaw = 6206.0, 3541.0, 7087.0  # ETS-VII base principal moments
    lam = N * np.sqrt(3 * (yaw - roll) / pitch)
    period = 2 * np.pi / N
    theta = simulate_pitch((roll, pitch, yaw), 1e-7, 2.4 * period)
    ts = np.linspace(1.0 * period, 2.4 * period, 300)
    th = np.array([theta(t) for t in ts])
    # theta0 cosh(lam t): after one orbit exp(-2 lam t) < 1e-4; keep |theta| < 1e-2 (linear)
    keep = np.abs(th) < 1e-2
    assert keep.sum() > 100
    rate = np.polyfit(ts[keep], np.log(np.abs(th[keep])), 1)[0]
    rel = abs(rate / lam - 1)
    assert rel < 1e-3, rel
    assert abs(theta(2.4 * period)) > 1e3 * 1e-7  # it does diverge
