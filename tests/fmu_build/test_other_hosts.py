"""Our native FMUs in other FMI hosts: libcosim (libcosimpy) and fmpy's ``simulate_fmu``,
against this project's master on the same FMUs and wiring.

The orbit is a function of time: all three hosts must give the same numbers bit for bit.
The Perturbation FMU's outputs are direct feedthrough from the orbit's position. Our master
refreshes such outputs at each communication point (no delay, book chapter "The
co-simulation master"); libcosim's fixed-step algorithm and fmpy hand the inputs over once
per step, so there the force at t_k is the one of the position at t_(k-1): the same numbers,
bit for bit, one step later.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import onorbit_cosim
from onorbit_cosim.fmu_build.hosts import run_fmpy, run_libcosim

pytest.importorskip("libcosimpy")

ROOT = Path(__file__).resolve().parents[2]
ORBIT = {"a_km": 6878.0, "e": 0.001, "i_deg": 35.0, "raan_deg": 10.0}
PERT = {"n_links": 2, "masses": [100.0, 20.0],
        "inertias": [50, 1, 0, 1, 60, 0, 0, 0, 70, 2, 0, 0, 0, 3, 0, 0, 0, 4]}
LINKS = {"link_com_position": [1.0, 0.5, -0.3, -2.0, 0.1, 0.4],
         "link_quaternion": [0.0, 0.0, 0.0, 1.0, 0.1, 0.2, 0.3, 0.9]}
H, T = 1.0, 30.0


@pytest.fixture(scope="module")
def fmus(build_fmus):
    path = build_fmus("SimpleOrbit", "Perturbation")
    return {n: path(n, "2.0") for n in ("SimpleOrbit", "Perturbation")}


@pytest.fixture(scope="module")
def ours(fmus, tmp_path_factory):
    pad = {"link_com_position": LINKS["link_com_position"] + [0.0] * 90,
           "link_quaternion": LINKS["link_quaternion"] + [0.0, 0.0, 0.0, 1.0] * 30}
    scen = {"name": "orbit-and-perturbation",
            "slaves": {"orbit": {"fmu": str(fmus["SimpleOrbit"]), "parameters": ORBIT},
                       "pert": {"fmu": str(fmus["Perturbation"]), "parameters": PERT,
                                "start": pad}},
            "connections": ["orbit.position -> pert.position"],
            "master": {"algorithm": "jacobi", "step": H, "stop_time": T, "extrapolation": 0},
            "record": {"signals": ["orbit.position", "pert.link_force", "pert.link_torque"]}}
    res = onorbit_cosim.run(scen, out=tmp_path_factory.mktemp("ours"))
    return {k: res.signal(k) for k in ("orbit.position", "pert.link_force", "pert.link_torque")}


def test_libcosim_gives_our_numbers(fmus, ours):
    conns = [f"orbit.position[{k}] -> pert.position[{k}]" for k in (1, 2, 3)]
    rec = [f"orbit.position[{k}]" for k in (1, 2, 3)] + [f"pert.link_force[{k}]" for k in
                                                        range(1, 7)]
    lc = run_libcosim({"orbit": fmus["SimpleOrbit"], "pert": fmus["Perturbation"]},
                      {"orbit": ORBIT, "pert": {**PERT, **LINKS}}, conns, rec, H, T)
    t, pos = ours["orbit.position"]
    _, force = ours["pert.link_force"]
    np.testing.assert_array_equal(lc["time"], t[1:])
    for k in range(3):
        np.testing.assert_array_equal(lc[f"orbit.position[{k + 1}]"], pos[1:, k])
    for k in range(6):  # one step later, bit for bit
        np.testing.assert_array_equal(lc[f"pert.link_force[{k + 1}]"], force[:-1, k])


def test_fmpy_simulate_fmu_gives_our_numbers(fmus, ours):
    t, pos = ours["orbit.position"]
    orbit = run_fmpy(fmus["SimpleOrbit"], ORBIT, [f"position[{k}]" for k in (1, 2, 3)], H, T)
    np.testing.assert_array_equal(orbit["time"], t)
    for k in range(3):
        np.testing.assert_array_equal(orbit[f"position[{k + 1}]"], pos[:, k])
    names = [f"link_torque[{k}]" for k in range(1, 7)]
    pert = run_fmpy(fmus["Perturbation"], {**PERT, **LINKS}, names, H, T,
                    inputs={f"position[{k + 1}]": pos[:, k] for k in range(3)})
    _, torque = ours["pert.link_torque"]
    for k in range(6):  # one step later, bit for bit
        np.testing.assert_array_equal(pert[names[k]][1:], torque[:-1, k])
