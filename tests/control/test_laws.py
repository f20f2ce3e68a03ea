"""Pieces of the control laws against closed forms: the damping of the pseudo-inverse,
law names, gain layout."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from onorbit_cosim.control import Gains, law_number
from onorbit_cosim.control.laws import damping


def damped_pinv(J, lam_max, w0):
    lam2 = float(ca.evalf(damping(ca.DM(J @ J.T), lam_max, w0)))
    return J.T @ np.linalg.inv(J @ J.T + lam2 * np.eye(J.shape[0])), lam2


def test_damping_is_the_nakamura_hanafusa_formula():
    rng = np.random.default_rng(0)
    U, _, Vt = np.linalg.svd(rng.normal(size=(6, 7)), full_matrices=False)
    for smin in (1.0, 1e-2, 1e-4, 1e-6):
        sv = np.array([1.0, 0.9, 0.8, 0.7, 0.5, smin])
        J = U @ np.diag(sv) @ Vt
        w = np.prod(sv)  # manipulability = product of the singular values
        w0, lam_max = 1e-2, 0.05
        Jp, lam2 = damped_pinv(J, lam_max, w0)
        expected = lam_max**2 * (1 - w / w0) ** 2 if w < w0 else 0.0
        # det(J J^T) by unpivoted elimination carries a relative error ~ cond(J J^T) * eps
        # (1e-8 at smin = 1e-4); it enters lambda^2 only through (1 - w / w0)
        assert lam2 == pytest.approx(expected, rel=1e-8, abs=1e-18)
        if lam2 == 0.0:
            assert np.allclose(Jp, np.linalg.pinv(J), atol=1e-10)
        else:
            # damped least squares: every gain sigma / (sigma^2 + lambda^2) <= 1 / (2 lambda)
            assert np.linalg.norm(Jp, 2) <= 1 / (2 * np.sqrt(lam2)) * (1 + 1e-9)


def test_law_names():
    assert [law_number(x) for x in (1, "2", "acceleration", "force", "velocity")] == [1, 2, 3, 4, 1]
    assert law_number("acceleration_premultiplied") == 2
    for bad in (0, 5, "fast", True):
        with pytest.raises(ValueError, match="unknown control law"):
            law_number(bad)


def test_gain_vector_checks_sizes():
    with pytest.raises(ValueError, match="gain 'kd'"):
        Gains(kd=[1.0, 2.0]).vector(1, 7)
    g = Gains(kp=[1, 2, 3, 4, 5, 6], kps=0.3).vector(2, 7)
    assert np.array_equal(g[:6], [1, 2, 3, 4, 5, 6]) and np.allclose(g[12:19], 0.3)
