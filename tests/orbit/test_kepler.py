"""Kepler solver against a 40-digit Newton solution computed with ``decimal``."""

from __future__ import annotations

from decimal import Decimal, getcontext

import numpy as np
import pytest

from onorbit_cosim.orbit.kepler import (
    MAX_ITERATIONS,
    eccentric_from_true,
    solve_kepler,
    true_from_eccentric,
)

getcontext().prec = 45
PI = Decimal("3.14159265358979323846264338327950288419716939937510")


def _dsin(x: Decimal) -> Decimal:
    """sin by its Taylor series (|x| <= pi here), 45 significant digits."""
    term, total, k = x, x, 1
    x2 = x * x
    while abs(term) > Decimal(10) ** -50:
        term = -term * x2 / ((2 * k) * (2 * k + 1))
        total += term
        k += 1
    return total


def _dcos(x: Decimal) -> Decimal:
    term, total, k = Decimal(1), Decimal(1), 1
    x2 = x * x
    while abs(term) > Decimal(10) ** -50:
        term = -term * x2 / ((2 * k - 1) * (2 * k))
        total += term
        k += 1
    return total


def _truth(M: float, e: float) -> float:
    """E for the *double* values M in [0, pi] and e, to ~40 digits (bisection start,
    Newton finish), rounded to the nearest double."""
    m, ee = Decimal(M), Decimal(e)
    lo, hi = m, min(m + ee, PI)
    for _ in range(12):  # coarse bisection, then Newton converges from inside
        mid = (lo + hi) / 2
        if mid - ee * _dsin(mid) - m < 0:
            lo = mid
        else:
            hi = mid
    E = (lo + hi) / 2
    for _ in range(30):
        f = E - ee * _dsin(E) - m
        step = f / (1 - ee * _dcos(E))
        E -= step
        if abs(step) < Decimal(10) ** -42:
            break
    return float(E)


ECC = [0.0, 1e-8, 1e-4, 0.05, 0.3, 0.6, 0.9, 0.99, 0.9999, 0.999999]
M_GRID = [0.0, 1e-300, 1e-15, 1e-9, 1e-6, 1e-4, 1e-3, 0.01, 0.1, 0.3, 0.7, 1.0, 1.5, 2.0,
          2.5, 3.0, np.pi - 1e-3, np.pi - 1e-9, np.pi - 1e-15, np.pi]


@pytest.mark.parametrize("e", ECC)
def test_grid_against_high_precision_truth(e):
    M = np.array(M_GRID)
    E, iterations = solve_kepler(M, e, return_iterations=True)
    truth = np.array([_truth(float(m), e) for m in M])
    assert np.max(np.abs(E - truth)) <= 1e-14
    assert iterations <= 8  # the starters keep Newton close: far below MAX_ITERATIONS
    # the scalar fast path (math module) gives the same answers
    E_scalar = np.array([solve_kepler(float(m), float(e)) for m in M])
    assert np.max(np.abs(E_scalar - truth)) <= 1e-14
    # symmetry M -> -M and whole revolutions
    E_neg = solve_kepler(-M, e)
    assert np.max(np.abs(E_neg + truth)) <= 1e-14
    for k in (1, -3, 100):
        Ek = solve_kepler(M + 2 * np.pi * k, e)
        # M + 2 pi k itself is rounded: allow that rounding, scaled by dE/dM
        tol = 1e-14 + 4e-16 * abs(2 * np.pi * k) / max(1 - e, 1e-6)
        assert np.max(np.abs(Ek - 2 * np.pi * k - truth)) <= tol


def test_dense_random_grid_residual_and_bounded_iterations():
    rng = np.random.default_rng(3)
    M = rng.uniform(-4 * np.pi, 4 * np.pi, 20000)
    e = np.concatenate([rng.uniform(0, 1, 15000), 1 - 10 ** rng.uniform(-6, -1, 5000)])
    E, iterations = solve_kepler(M, e, return_iterations=True)
    # residual of Kepler's equation in plain floating point; |M| <= 4 pi
    assert np.max(np.abs(E - e * np.sin(E) - M)) < 1e-14 * 4 * np.pi
    assert iterations < MAX_ITERATIONS


@pytest.mark.parametrize("e", [0.0, 0.1, 0.7, 0.999999])
def test_true_anomaly_round_trip_and_quadrants(e):
    E = np.linspace(-3 * np.pi, 3 * np.pi, 1001)
    nu = true_from_eccentric(E, e)
    # closed form tan(nu/2) = sqrt((1+e)/(1-e)) tan(E/2), away from E = pi (mod 2 pi)
    ok = np.abs(np.cos(E / 2)) > 1e-3
    lhs = np.tan(nu[ok] / 2)
    rhs = np.sqrt((1 + e) / (1 - e)) * np.tan(E[ok] / 2)
    assert np.allclose(lhs, rhs, rtol=1e-9, atol=1e-9)
    # same revolution as E, and the inverse
    assert np.all(np.abs(nu - E) <= np.pi + 1e-12)
    assert np.allclose(eccentric_from_true(nu, e), E, atol=1e-9)


def test_rejects_bad_eccentricity():
    with pytest.raises(ValueError, match="0 <= e < 1"):
        solve_kepler(1.0, 1.0)
    with pytest.raises(ValueError, match="0 <= e < 1"):
        solve_kepler(1.0, -0.1)
