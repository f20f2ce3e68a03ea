"""Cost of one perturbation step for 15 links (the humanoid), in microseconds.

    .venv/bin/python benchmarks/bench_perturbations.py [--fmu]

Prints the Python slave's ``do_step`` for several term selections, the bare functions,
and (with ``--fmu``) one step of the Perturbation FMU through
:class:`~onorbit_cosim.cosim.fmu.FmuSlave` with the same inputs. No asserts: figures only.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import timeit

import numpy as np
from scipy.spatial.transform import Rotation

from onorbit_cosim.perturbations.gravity import (
    differential_gravity,
    gravity_gradient_torque,
)
from onorbit_cosim.perturbations.slave import PerturbationSlave
from onorbit_cosim.rotations import quats_to_matrices

L = 15


def inputs(seed=0):
    rng = np.random.default_rng(seed)
    r = np.array([4.1e6, -5.2e6, 2.7e6])
    v = np.array([5.0e3, 3.0e3, 2.0e3])
    rho = rng.normal(size=(L, 3))
    quat = Rotation.random(L, random_state=seed).as_quat()
    return r, v, rho, quat, rng.normal(size=(L, 3)) * 0.1


def slave(**params):
    r, v, rho, quat, vel = inputs()
    a = np.diag([1.0, 2.0, 2.5])
    s = PerturbationSlave("bench", n_links=L, masses=np.linspace(1, 15, L),
                          inertias=np.tile(a.ravel(), L), **params)
    s.setup_experiment(0.0)
    s.enter_initialization_mode()
    s.set_start_values({"position": r, "velocity": v, "link_com_position": rho.ravel(),
                        "link_quaternion": quat.ravel(), "link_com_velocity": vel.ravel()})
    s.exit_initialization_mode()
    return s


def per_call_us(fn, number=2000, repeat=5):
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmu", action="store_true", help="also time the Perturbation FMU")
    args = ap.parse_args(argv)
    print(f"perturbation step, {L} links (µs per call, best of 5)")
    cases = {
        "slave: exact + gravity gradient (default)": {},
        "slave: linear + gravity gradient": {"differential_gravity": "linear"},
        "slave: exact only (no gravity gradient)": {"gravity_gradient": False},
        "slave: exact + GG + J2 + drag + SRP": {
            "j2": True, "drag": True, "drag_area": [1.0] * L, "srp": True,
            "srp_area": [1.0] * L, "shadow": True},
    }
    for label, params in cases.items():
        s = slave(**params)
        print(f"  {label:46s} {per_call_us(lambda s=s: s.do_step(0.0, 1e-3)):8.1f}")
    r, v, rho, quat, _ = inputs()
    inertia = np.tile(np.diag([1.0, 2.0, 2.5]), (L, 1, 1))
    rot = quats_to_matrices(quat)
    print(f"  {'function: differential_gravity':46s} "
          f"{per_call_us(lambda: differential_gravity(r, rho)):8.1f}")
    print(f"  {'function: quats_to_matrices':46s} "
          f"{per_call_us(lambda: quats_to_matrices(quat, out=rot)):8.1f}")
    print(f"  {'function: gravity_gradient_torque':46s} "
          f"{per_call_us(lambda: gravity_gradient_torque(r, rho, rot, inertia)):8.1f}")
    if args.fmu:
        bench_fmu(r, v, rho, quat)


def bench_fmu(r, v, rho, quat):
    """One FmuSlave step (inputs pushed, doStep, outputs pulled) of the Perturbation FMU.
    Only one FMU instance per process (pythonfmu FMUs crash on a second one)."""
    try:
        from onorbit_cosim.cosim.fmu import FmuSlave
        from onorbit_cosim.cosim.fmu_export import build_fmu
    except ImportError:
        print("  FMU: onorbit_cosim.cosim.fmu_export not available, skipped")
        return
    from onorbit_cosim.perturbations.fmu import CATALOG_ENTRY, MAX_LINKS, fmu_parameters

    with tempfile.TemporaryDirectory() as tmp:
        path = build_fmu(CATALOG_ENTRY["slave"], tmp, CATALOG_ENTRY["name"], "2.0",
                         CATALOG_ENTRY["build_params"])
        s = FmuSlave("bench", path=path, **fmu_parameters(
            n_links=L, masses=np.linspace(1, 15, L),
            inertias=np.tile(np.diag([1.0, 2.0, 2.5]).ravel(), L)))
        s.setup_experiment(0.0)
        s.enter_initialization_mode()
        q = np.tile([0.0, 0.0, 0.0, 1.0], MAX_LINKS)
        q[: 4 * L] = quat.ravel()
        p = np.zeros(3 * MAX_LINKS)
        p[: 3 * L] = rho.ravel()
        s.set_start_values({"position": r, "velocity": v, "link_com_position": p,
                            "link_quaternion": q})
        s.exit_initialization_mode()
        t = [0.0]

        def step():
            s.u["link_com_position"][: 3 * L] = rho.ravel()
            s.do_step(t[0], 1e-3)
            t[0] += 1e-3

        print(f"  {'FMU 2.0 (pythonfmu, 32-link ports) via FmuSlave':46s} "
              f"{per_call_us(step, 500):8.1f}")
        s.terminate()


if __name__ == "__main__":
    sys.exit(main())
