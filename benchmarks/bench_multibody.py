"""CPU time per simulated second of the DART multibody slave (issue 5; process_time: the
machine is shared).

dt = 1 ms communication step = internal step, a wrench on every link at every step (7 for
ETS-VII, 15 for the humanoid), both integrators; also the cost split into the integrator,
the held generalised force (sum_k J_k^T w_k) and the output ports. Prints a table; no
asserts (timings are not tests).

Then issue 16's target for the slave of the visual-servoing scenario (humanoid + ISS
handrail, rk4, 1 ms): its ``do_step`` at most 1.3x DART's own calls of the step, measured
in the same run as CPU time (``time.process_time``, least of interleaved rounds: the
machine is shared): per skeleton ``setForces`` and 4 x (``setPositions``,
``setVelocities``, ``computeForwardDynamics``, ``getAccelerations``) on a changed state
(DART skips the update when ``setPositions`` gets the values it holds), called through
dartpy. Since the slave calls DART's functions from C (multibody/dart_direct.py) it no
longer pays dartpy's numpy <-> Eigen conversions, so it is also printed against the
driver's step alone (the same DART functions and the generated stage arithmetic in one C
call, no outputs): that ratio is the slave's own cost beyond DART's work (the generalised
force, the compiled output functions, printed alone too, and the call from Python: the
slave's common step is one call of a Python built-in function into the driver).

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
    t0 = time.process_time()
    for k in range(n):
        s.do_step(k * dt, dt)
    wall = (time.process_time() - t0) / seconds
    state = s.get_state()
    # split: the pieces of one step, timed separately
    b = s._bodies[0]
    reps = 2000
    t0 = time.process_time()
    for _ in range(reps):
        s._generalised_force(b, s.u)
    t_force = (time.process_time() - t0) / reps
    t0 = time.process_time()
    for _ in range(reps):
        s._write_outputs()
    t_out = (time.process_time() - t0) / reps
    tau = s._generalised_force(b, s.u).copy()
    t0 = time.process_time()
    if integrator == "rk4":
        for _ in range(reps):
            s._integrator.step(b.skel, dt, tau)
    else:
        for _ in range(reps):
            s._integrator.step_world(s._dw.world, [b.skel], dt, [tau])
    t_int = (time.process_time() - t0) / reps
    s.set_state(state)
    return wall, t_int, t_force, t_out, s.trees[0].n_links


def _cpu(f, calls: int) -> float:
    t0 = time.process_time()
    for _ in range(calls):
        f()
    return (time.process_time() - t0) / calls


def dart_rk4_calls(skeletons):
    """DART's own calls of one RK4 step of ``skeletons`` (setForces, then four stages of
    set + forward dynamics + get), as a function of no argument. Each stage is given a
    changed state: DART skips its update when setPositions gets the values it holds, so a
    floor timed on unchanged states would be too low."""
    data = []
    for sk in skeletons:
        x, v = sk.getPositions(), sk.getVelocities()
        data.append((sk, [x + 1e-9 * k for k in range(4)], [v + 1e-9 * k for k in range(4)],
                     sk.getForces()))

    def calls():
        for sk, xs, vs, f in data:
            sk.setForces(f)
            for k in range(4):
                sk.setPositions(xs[k])
                sk.setVelocities(vs[k])
                sk.computeForwardDynamics()
                sk.getAccelerations()

    return calls


def _visual_servoing_slave(direct: bool = True) -> DartSlave:
    s = DartSlave("robot", model="humanoid", integrator="rk4", internal_step=1e-3,
                  target_model="iss_handrail", target_base_position0=[2.669105, 0.0, -0.956],
                  target_base_velocity0=[0.0, 0.002, 0.001], target_base_omega0=[0.0, 0.0, 0.001])
    s.setup_experiment(0.0, None)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    if hasattr(s._integrator, "direct"):
        s._integrator.direct = direct
    rng = np.random.default_rng(0)
    for k, v in s.u.items():  # perturbation-sized wrenches, small joint torques
        scale = 1e-3 if "link_force" in k else 1e-5 if "link_torque" in k else 1e-4
        v[:] = rng.normal(size=v.size) * scale
    for k in range(50):
        s.do_step(k * 1e-3, 1e-3)
    return s


def visual_servoing_target(rounds: int = 30, calls: int = 200) -> None:
    import os

    s = _visual_servoing_slave()
    # the same slave with the RK4 step through dartpy's calls (the path before the driver)
    s_py = _visual_servoing_slave(direct=False)
    dart_calls = dart_rk4_calls(s.skeletons)
    driver = driver_step(s)

    # the driver's call with more and more of the step's work, each the same ctypes call
    # of one pointer: the stages alone, + the outputs, + the generalised forces; do_step
    # adds the gate's tests and is called from Python as a built-in function (no ctypes)
    d = s._integrator.plan(s._skels).direct
    parts = {}
    if d is not None and d._arg_fp is not None:
        parts = {"stages": lambda: d._fn(d._arg), "+ outputs": lambda: d._fn(d._arg_post),
                 "+ forces": lambda: d._fn(d._arg_fp)}

    step = step_py = dart = drv = float("inf")
    best = dict.fromkeys(parts, float("inf"))
    for _ in range(rounds):
        step = min(step, _cpu(lambda: s.do_step(0.0, 1e-3), calls))
        step_py = min(step_py, _cpu(lambda: s_py.do_step(0.0, 1e-3), calls))
        dart = min(dart, _cpu(dart_calls, calls))
        if driver is not None:
            drv = min(drv, _cpu(driver, calls))
        for k, f in parts.items():
            best[k] = min(best[k], _cpu(f, calls))
    ratio = step / dart
    print(f"\nvisual-servoing slave (humanoid + ISS handrail, rk4, 1 ms), CPU time, load "
          f"average {os.getloadavg()[0]:.2f}: do_step {1e6 * step:.1f} us, DART's own calls "
          f"through dartpy {1e6 * dart:.1f} us, the C driver's step alone "
          + (f"{1e6 * drv:.1f} us" if driver is not None else "(not available)"))
    print(f"target (issue 16): do_step / DART's calls = {ratio:.2f} (<= 1.3: "
          f"{'holds' if ratio <= 1.3 else 'does not hold'})")
    print(f"do_step with the RK4 step through dartpy's calls instead of the driver: "
          f"{1e6 * step_py:.1f} us ({step_py / step:.2f}x)")
    if driver is not None:
        print(f"do_step / the driver's step (DART's functions + stage arithmetic) = "
              f"{step / drv:.2f}; the rest (generalised force, outputs, Python) "
              f"{1e6 * (step - drv):.1f} us")
    if parts:
        st, o, f = best["stages"], best["+ outputs"], best["+ forces"]
        print(f"  the rest split (differences of best times, a few tenths of round-off): "
              f"outputs {1e6 * (o - st):.1f} us, generalised forces {1e6 * (f - o):.1f} us, "
              f"do_step against the same work through ctypes {1e6 * (step - f):+.1f} us")


def driver_step(s):
    """The C driver's RK4 step of slave ``s`` alone (DART's functions and the generated
    stage arithmetic, no outputs) as a function of no argument, or None without the driver.
    Each step changes the state, as in a run."""
    plan = s._integrator.plan(s._skels)
    d = plan.direct
    if d is None:
        return None
    taus = s._taus
    return lambda: d.step(taus)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="simulated seconds per case")
    args = ap.parse_args()
    print(f"{'model':10s} {'integrator':10s} {'links':>5s} {'CPU/sim s':>11s} {'RTF':>7s} "
          f"{'integrator':>11s} {'J^T w':>8s} {'outputs':>8s}   (per 1 ms step)")
    for model in ("ets7", "humanoid"):
        for integrator in ("rk4", "dart"):
            wall, t_int, t_f, t_o, L = bench(model, integrator, args.seconds)
            print(f"{model:10s} {integrator:10s} {L:5d} {wall:10.3f}s {1.0 / wall:7.2f} "
                  f"{t_int * 1e6:9.1f}us {t_f * 1e6:6.1f}us {t_o * 1e6:6.1f}us")
    visual_servoing_target()


if __name__ == "__main__":
    main()
