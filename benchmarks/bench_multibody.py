"""Wall time per simulated second of the DART multibody slave (issue 5).

dt = 1 ms communication step = internal step, a wrench on every link at every step (7 for
ETS-VII, 15 for the humanoid), both integrators; also the cost split into the integrator,
the held generalised force (sum_k J_k^T w_k) and the output ports. Prints a table; no
asserts (timings are not tests).

    .venv/bin/python benchmarks/bench_multibody.py [--seconds 2]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from onorbit_cosim.multibody.slave import DartSlave


def make(model, integrator):
    s = DartSlave("robot", model=model, integrator=integrator, internal_step=1e-3)
    s.setup_experiment(0.0, None)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    rng = np.random.default_rng(0)
    L = s.trees[0].n_links
    # perturbation-sized wrenches (differential gravity ~1e-3 N, gravity gradient ~1e-5 N m)
    # and small joint torques: the motion stays gentle for both integrators
    s.u["link_force"][:] = rng.normal(size=3 * L) * 1e-3
    s.u["link_torque"][:] = rng.normal(size=3 * L) * 1e-5
    s.u["joint_torque"][:] = rng.normal(size=s.trees[0].n_dof) * 1e-4
    return s


def bench(model, integrator, seconds):
    s = make(model, integrator)
    dt = 1e-3
    n = int(round(seconds / dt))
    t0 = time.perf_counter()
    for k in range(n):
        s.do_step(k * dt, dt)
    wall = (time.perf_counter() - t0) / seconds
    state = s.get_state()
    # split: the pieces of one step, timed separately
    b = s._bodies[0]
    reps = 2000
    t0 = time.perf_counter()
    for _ in range(reps):
        s._generalised_force(b, s.u)
    t_force = (time.perf_counter() - t0) / reps
    t0 = time.perf_counter()
    for _ in range(reps):
        s._write_outputs()
    t_out = (time.perf_counter() - t0) / reps
    tau = s._generalised_force(b, s.u).copy()
    t0 = time.perf_counter()
    if integrator == "rk4":
        for _ in range(reps):
            s._integrator.step(b.skel, dt, tau)
    else:
        for _ in range(reps):
            s._integrator.step_world(s._dw.world, [b.skel], dt, [tau])
    t_int = (time.perf_counter() - t0) / reps
    s.set_state(state)
    return wall, t_int, t_force, t_out, s.trees[0].n_links


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="simulated seconds per case")
    args = ap.parse_args()
    print(f"{'model':10s} {'integrator':10s} {'links':>5s} {'wall/sim s':>11s} {'RTF':>7s} "
          f"{'integrator':>11s} {'J^T w':>8s} {'outputs':>8s}   (per 1 ms step)")
    for model in ("ets7", "humanoid"):
        for integrator in ("rk4", "dart"):
            wall, t_int, t_f, t_o, L = bench(model, integrator, args.seconds)
            print(f"{model:10s} {integrator:10s} {L:5d} {wall:10.3f}s {1.0 / wall:7.2f} "
                  f"{t_int * 1e6:9.1f}us {t_f * 1e6:6.1f}us {t_o * 1e6:6.1f}us")


if __name__ == "__main__":
    main()
