"""Differential gravity: the Encke form against a 40-digit truth, the tidal bound, J2."""

from __future__ import annotations

from decimal import Decimal, getcontext

import numpy as np
import pytest

from onorbit_cosim.perturbations.gravity import (
    battin_f,
    differential_gravity,
    differential_j2,
    j2_acceleration,
    tidal_acceleration,
)

MU = 3.986004418e14
RE = 6378137.0
J2 = 1.0826267e-3


def decimal_differential_gravity(t, rho):
    """g(t + rho) - g(t) by plain subtraction in 40-digit decimal arithmetic."""
    getcontext().prec = 40
    mu = Decimal(repr(MU))
    td = [Decimal(repr(float(c))) for c in t]
    rd = [Decimal(repr(float(c))) for c in rho]
    r = [a + b for a, b in zip(td, rd, strict=True)]

    def g(x):
        n = sum(c * c for c in x).sqrt()
        return [-mu * c / n**3 for c in x]

    return np.array([float(a - b) for a, b in zip(g(r), g(td), strict=True)])


@pytest.mark.parametrize("scale", [1e-3, 1.0, 50.0, 1e3, 1e5])
def test_exact_differential_gravity_against_40_digit_truth(scale):
    rng = np.random.default_rng(1)
    t = np.array([4.1e6, -5.2e6, 2.7e6])
    rho = rng.normal(size=(5, 3)) * scale
    got = differential_gravity(t, rho)
    for k in range(5):
        truth = decimal_differential_gravity(t, rho[k])
        err = np.linalg.norm(got[k] - truth) / np.linalg.norm(truth)
        assert err < 1e-14, (scale, k, err)
    if scale <= 1.0:
        # why the Encke form: the naive float subtraction loses log10(r / rho) digits
        r = t + rho
        naive = -MU * r / np.linalg.norm(r, axis=1)[:, None] ** 3 + MU * t / np.linalg.norm(t) ** 3
        truth0 = decimal_differential_gravity(t, rho[0])
        assert np.linalg.norm(naive[0] - truth0) / np.linalg.norm(truth0) > 1e-11


def test_battin_f_small_and_large_q():
    q = np.array([-0.5, -1e-9, 1e-15, 1e-6, 0.3, 3.0])
    exact = 1.0 - (1.0 + q) ** -1.5  # fine for |q| not tiny
    big = np.abs(q) > 1e-3
    assert np.allclose(battin_f(q[big]), exact[big], rtol=1e-14, atol=0)
    # series 1.5 q - 15/8 q^2 for tiny q
    small = ~big
    assert np.allclose(battin_f(q[small]), 1.5 * q[small] - 15 / 8 * q[small] ** 2, rtol=1e-12)


def test_linear_tidal_differs_from_exact_by_at_most_3_n2_rho2_over_r():
    t = np.array([7.0e6, 0.0, 0.0])
    r = np.linalg.norm(t)
    n2 = MU / r**3
    rng = np.random.default_rng(2)
    dirs = rng.normal(size=(400, 3))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    dirs = np.vstack([dirs, [[1, 0, 0], [-1, 0, 0]]])  # the radial directions: the maximum
    for rho_m in (1.0, 10.0, 1000.0):
        rho = dirs * rho_m
        diff = np.linalg.norm(tidal_acceleration(t, rho) - differential_gravity(t, rho), axis=1)
        bound = 3 * n2 * rho_m**2 / r
        ratio = diff / bound
        # second-order term |grad(rho^3 P3)| / (3 rho^2) <= 1, equality for radial rho;
        # the third-order remainder adds a relative O(rho / r) (< 1e-3 here)
        assert ratio.max() < 1 + 4 * rho_m / r
        assert ratio.max() > 1 - 4 * rho_m / r  # the bound is reached (radial)
    # and the linear term itself is the textbook one: 2 n^2 x radially, -n^2 z normal
    lin = tidal_acceleration(t, np.array([[1.0, 0, 0], [0, 0, 1.0]]))
    assert np.allclose(lin, [[2 * n2, 0, 0], [0, 0, -n2]], rtol=1e-15, atol=0)


def j2_potential(r):
    """Disturbing potential of J2 (per unit mass), U = -mu/r J2 (R/r)^2 P2(z/r)."""
    rn = np.linalg.norm(r)
    s = r[2] / rn
    return -MU / rn * J2 * (RE / rn) ** 2 * 0.5 * (3 * s * s - 1)


def numerical_gradient(f, r, h):
    return np.array([(f(r + h * e) - f(r - h * e)) / (2 * h) for e in np.eye(3)])


def test_j2_acceleration_is_the_gradient_of_the_j2_potential():
    for r in ([7.0e6, 0.0, 0.0], [4.1e6, -3.2e6, 4.4e6], [1.0e6, 2.0e6, -6.6e6]):
        r = np.array(r)
        truth = numerical_gradient(j2_potential, r, 10.0)  # O(h^2/r^2) = 1e-12 relative
        got = j2_acceleration(r)
        assert np.linalg.norm(got - truth) < 1e-8 * np.linalg.norm(truth)


def test_differential_j2_is_the_j2_gravity_gradient_times_rho():
    t = np.array([4.1e6, -3.2e6, 4.4e6])
    # Jacobian of the J2 acceleration (checked against the potential above) by central
    # differences with h = 1 m: truncation O(h^2 / r^2), rounding ~3e-18 / h (1e-9 relative)
    jac = np.column_stack([
        (j2_acceleration(t + e) - j2_acceleration(t - e)) / 2.0 for e in np.eye(3)
    ])
    rho = np.array([[3.0, -2.0, 1.5], [0.0, 0.0, 10.0]])
    got = differential_j2(t, rho)
    lin = rho @ jac.T
    # first-order Taylor: relative error O(rho / r) ~ 2e-6
    err = np.linalg.norm(got - lin, axis=1) / np.linalg.norm(lin, axis=1)
    assert np.all(err < 1e-5), err
    # the J2 differential is about 1e-3 of the point-mass one
    ratio = np.linalg.norm(got, axis=1) / np.linalg.norm(differential_gravity(t, rho), axis=1)
    assert np.all((ratio > 1e-4) & (ratio < 1e-2))
