"""An FMI 2.0 and an FMI 3.0 FMU (C sources, built by `make fmus`) in one scenario.

Two masses: mass 1 (FMI 2.0) is held by a wall spring k1, damper c1; mass 2 (FMI 3.0) by
k2, c2 and joined to mass 1 by the coupling spring-damper (k_c, d_c) it carries. The joint
linear system has the closed-form solution expm(A t) x0.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sl

import onorbit_cosim

FMUS = Path(__file__).resolve().parents[2] / "build" / "fmus"
M1, K1, C1 = 1.0, 4.0, 0.1
M2, K2, C2 = 2.0, 6.0, 0.2
KC, DC = 10.0, 0.3


def scenario(h, algorithm="gauss-seidel", extrapolation=1):
    return {
        "name": "fmi2-fmi3-masses",
        "slaves": {
            "mass1": {"fmu": str(FMUS / "fmi2" / "MassSpring.fmu"),
                      "parameters": {"m": M1, "k": K1, "c": C1, "k_c": 0.0, "d_c": 0.0,
                                     "x0": 1.0, "v0": 0.0}},
            "mass2": {"fmu": str(FMUS / "fmi3" / "MassSpring.fmu"),
                      "parameters": {"m": M2, "k": K2, "c": C2, "k_c": KC, "d_c": DC,
                                     "x0": 0.0, "v0": 0.0}},
        },
        "connections": ["mass1.x -> mass2.x_c", "mass1.v -> mass2.v_c",
                        "mass2.F_c -> mass1.F"],
        "master": {"algorithm": algorithm, "step": h, "stop_time": 2.0,
                   "extrapolation": extrapolation},
        "record": {"signals": ["mass1.x", "mass2.x"]},
    }


def exact(t):
    A = np.array([
        [0, 1, 0, 0],
        [-(K1 + KC) / M1, -(C1 + DC) / M1, KC / M1, DC / M1],
        [0, 0, 0, 1],
        [KC / M2, DC / M2, -(K2 + KC) / M2, -(C2 + DC) / M2],
    ])
    return sl.expm(A * t) @ np.array([1.0, 0.0, 0.0, 0.0])


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_fmi2_and_fmi3_fmus_converge_to_the_exact_solution(tmp_path, algorithm):
    hs = [0.01, 0.005, 0.0025]
    errs = []
    for h in hs:
        res = onorbit_cosim.run(scenario(h, algorithm), out=tmp_path / f"{algorithm}{h}")
        x1, x2 = res["mass1.x"][-1], res["mass2.x"][-1]
        ex = exact(2.0)
        errs.append(np.hypot(x1 - ex[0], x2 - ex[2]))
    order = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    # first-order extrapolation of interpolating FMUs gives a second-order coupling
    assert order > 1.7, (errs, order)
    assert errs[-1] < 1e-4
