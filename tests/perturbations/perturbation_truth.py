"""Independent truths for the perturbation tests: small closed forms written here, from
textbooks, without the package's own orbit code (tests must not depend on it)."""

from __future__ import annotations

import numpy as np

MU = 3.986004418e14  # m^3/s^2; repeated on purpose (truths do not import the code's values)


def rot1(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot3(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def elements_to_rv(a, e, i, raan, argp, nu, mu=MU):
    """ECI position and velocity from classical elements (Vallado Alg. 10, angles in rad)."""
    p = a * (1 - e**2)
    r = p / (1 + e * np.cos(nu))
    r_pqw = r * np.array([np.cos(nu), np.sin(nu), 0.0])
    v_pqw = np.sqrt(mu / p) * np.array([-np.sin(nu), e + np.cos(nu), 0.0])
    q = rot3(raan) @ rot1(i) @ rot3(argp)
    return q @ r_pqw, q @ v_pqw


def mrp_to_dcm(sigma):
    """[BN] (world components -> body components) of an MRP set sigma_BN (Schaub & Junkins,
    Analytical Mechanics of Space Systems, eq. 3.154)."""
    s = np.asarray(sigma, dtype=float)
    s2 = s @ s
    sk = np.array([[0, -s[2], s[1]], [s[2], 0, -s[0]], [-s[1], s[0], 0]])
    return np.eye(3) + (8 * sk @ sk - 4 * (1 - s2) * sk) / (1 + s2) ** 2


def lvlh_axes(r, v):
    """Columns x (radial), y (z x x), z (along h) of the LVLH frame in ECI."""
    x = r / np.linalg.norm(r)
    h = np.cross(r, v)
    z = h / np.linalg.norm(h)
    return np.column_stack([x, np.cross(z, x), z])


def to_lvlh(r, v, rho, rhodot):
    """Relative position/velocity in F_g (ECI axes) -> LVLH components (rotating frame)."""
    R = lvlh_axes(r, v)
    omega = np.cross(r, v) / (r @ r)  # Keplerian LVLH rate h / r^2 about h
    return R.T @ rho, R.T @ (rhodot - np.cross(omega, rho))


def from_lvlh(r, v, rho_l, rhodot_l):
    R = lvlh_axes(r, v)
    omega = np.cross(r, v) / (r @ r)
    rho = R @ rho_l
    return rho, R @ rhodot_l + np.cross(omega, rho)


def clohessy_wiltshire(n, t, x0, v0):
    """Closed-form CW solution, x radial, y along-track, z orbit normal (Vallado eq. 6-66)."""
    c, s = np.cos(n * t), np.sin(n * t)
    x, y, z = x0
    xd, yd, zd = v0
    pos = np.array([
        (4 - 3 * c) * x + s / n * xd + 2 / n * (1 - c) * yd,
        6 * (s - n * t) * x + y - 2 / n * (1 - c) * xd + (4 * s - 3 * n * t) / n * yd,
        c * z + s / n * zd,
    ])
    vel = np.array([
        3 * n * s * x + c * xd + 2 * s * yd,
        6 * n * (c - 1) * x - 2 * s * xd + (4 * c - 3) * yd,
        -n * s * z + c * zd,
    ])
    return pos, vel


def tschauner_hempel_rhs(t, y, mu=MU):
    """Target two-body state + linearised relative motion in LVLH about it: the paper's
    eqs. (4)-(6) with the errata's corrected dots (time domain, any eccentricity)."""
    r, v, p, pd = y[0:3], y[3:6], y[6:9], y[9:12]
    R = np.linalg.norm(r)
    h = np.linalg.norm(np.cross(r, v))
    rv = r @ v
    x, yy, z = p
    xd, yd, _ = pd
    acc = np.array([
        (2 * mu / R**3 + h**2 / R**4) * x - 2 * rv * h / R**4 * yy + 2 * h / R**2 * yd,
        -(mu / R**3 - h**2 / R**4) * yy + 2 * rv * h / R**4 * x - 2 * h / R**2 * xd,
        -mu / R**3 * z,
    ])
    return np.concatenate([v, -mu * r / R**3, pd, acc])


def two_body_rhs(t, y, mu=MU):
    r = y[:3]
    return np.concatenate([y[3:], -mu * r / np.linalg.norm(r) ** 3])


def yamanaka_ankersen(a, e, f0, f1, dt, x0, v0, mu=MU):
    """Linearised relative motion about a Keplerian orbit in closed form (the
    Yamanaka-Ankersen solution of the Tschauner-Hempel equations, JGCD 25(1), 2002),
    written here in this package's LVLH axes (x radial, y along-track, z normal).

    True anomaly f as the independent variable, rho = 1 + e cos f, transformed
    coordinates x~ = rho x (likewise y, z), ' = d/df, k^2 = h / p^2, so df/dt = k^2 rho^2
    and J = int_f0^f df / rho^2 = k^2 (t - t0). The equations x~'' = 3 x~ / rho + 2 y~',
    y~'' = -2 x~', z~'' = -z~ have the general solution (derived for these axes)

        x~ = K1 s + K2 c + K3 (2 - 3 e s J),        s = rho sin f,  c = rho cos f
        y~ = K4 + K1 c (1 + 1/rho) - K2 s (1 + 1/rho) - 3 K3 rho^2 J
        y~' = -2 x~ + e K2 + K3,                    z~ = K5 sin f + K6 cos f.

    ``f0``, ``f1``: true anomalies at the start and the end (f1 may exceed 2 pi), ``dt``
    the elapsed time; returns LVLH position and velocity at f1.
    """
    p = a * (1 - e**2)
    k2 = np.sqrt(mu * p) / p**2

    def basis(f, J):
        rho = 1 + e * np.cos(f)
        s, c = rho * np.sin(f), rho * np.cos(f)
        ds, dc = np.cos(f) + e * np.cos(2 * f), -(np.sin(f) + e * np.sin(2 * f))
        x_row = [s, c, 2 - 3 * e * s * J, 0.0]
        dx_row = [ds, dc, -3 * e * (ds * J + s / rho**2), 0.0]
        y_row = [c * (1 + 1 / rho), -s * (1 + 1 / rho), -3 * rho**2 * J, 1.0]
        dy_row = [-2 * s, -2 * c + e, -2 * (2 - 3 * e * s * J) + 1, 0.0]
        return rho, np.array([x_row, dx_row, y_row, dy_row])

    def to_tilde(f, x, v):
        rho = 1 + e * np.cos(f)
        xt = rho * np.asarray(x, float)
        dxt = -e * np.sin(f) * np.asarray(x, float) + np.asarray(v, float) / (k2 * rho)
        return xt, dxt

    xt0, dxt0 = to_tilde(f0, x0, v0)
    _, m0 = basis(f0, 0.0)
    K = np.linalg.solve(m0, [xt0[0], dxt0[0], xt0[1], dxt0[1]])
    oop = np.linalg.solve([[np.sin(f0), np.cos(f0)], [np.cos(f0), -np.sin(f0)]],
                          [xt0[2], dxt0[2]])
    rho1, m1 = basis(f1, k2 * dt)
    xt, dxt, yt, dyt = m1 @ K
    zt = oop[0] * np.sin(f1) + oop[1] * np.cos(f1)
    dzt = oop[0] * np.cos(f1) - oop[1] * np.sin(f1)
    tilde = np.array([xt, yt, zt])
    dtilde = np.array([dxt, dyt, dzt])
    pos = tilde / rho1
    vel = k2 * rho1 * (dtilde + e * np.sin(f1) * pos)
    return pos, vel
