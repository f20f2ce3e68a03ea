"""Cost of one task-space controller evaluation for one 7-DOF arm of the humanoid (issue 6).

The humanoid is a 20-DOF free-floating system (6 base + 2 x 7 joints). For each law of
Table 1 and both joint selections ('all' joints driven, or only the 'arm' chain with the
other arm passive) it prints:

- the size of the generated code (SX operations, kB of C), the gcc time of its first
  build (recorded in the cache) and the time to load it from the cache (cache hit);
- microseconds per evaluation: the generated function through ctypes with preallocated
  buffers (``ctrl.evaluate()``), and one full controller-slave ``output()`` after an input
  changed (port copies + evaluation), i.e. the Python call included. Target: <= 50 us.
  ``repeat us``: ``output()`` again with the same inputs (the slave skips the evaluation).

Then the slaves' cost per 1 ms step as the visual-servoing scenario calls them (issue 16:
controller ``do_step`` + ``update_outputs`` <= 30 us, planner ``do_step`` <= 15 us), for this
checkout and for the slaves of an older commit (``--baseline``, default ``ae64ca2``, loaded
from git into the same process), side by side: rounds of each alternate, so that both see the
same load of a shared machine; the median and the best round are printed, and the largest
difference between the two versions' outputs over the same steps.

- controller (law 3, humanoid, all joints): per step new robot inputs (q, qd, base position),
  ``do_step(t, h)`` evaluates, ``update_outputs(t + h)`` with the same inputs (Gauss-Seidel
  refresh after the step) finds them unchanged;
- planner: a new camera goal every 33 steps (30 Hz), re-planned from the desired state, as
  ``bench_visual_servoing.bench_planner``;
- indirect: the ``indirect_pbvs`` servo of ``humanoid-visual-servoing-indirect``, called as
  the controller (no target of its own).

No asserts (timings are not tests).

    .venv/bin/python benchmarks/bench_control.py [--cold] [--laws 1 2 3 4] [--baseline REV]

``--cold`` compiles into a fresh temporary cache (measures code generation + gcc).
``--laws`` with no law skips the law table; ``--baseline ''`` skips the old version.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
HUMANOID = REPO / "models/humanoid/humanoid.urdf"


def per_call_us(fn, number=2000, repeat=5):
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def baseline_slaves(rev: str):
    """The control slave module of commit ``rev`` (with that commit's planner and
    controller modules), loaded from git into this process; None if git cannot show it."""
    import types

    def load(path: str, name: str, **patch):
        try:
            src = subprocess.run(["git", "-C", str(REPO), "show", f"{rev}:{path}"],
                                 capture_output=True, text=True, check=True).stdout
        except (OSError, subprocess.CalledProcessError):
            return None
        mod = types.ModuleType(name)
        mod.__file__ = str(REPO / path)
        sys.modules[name] = mod  # dataclasses look their module up
        try:
            exec(compile(src, f"{rev}:{path}", "exec"), mod.__dict__)
        except Exception as e:  # an old module that no longer fits the package around it
            print(f"(baseline {rev}:{path} does not load here: {e})")
            return None
        for k, v in patch.items():
            setattr(mod, k, getattr(v, k))
        return mod

    planner = load("onorbit_cosim/control/planner.py", "_baseline_planner")
    controller = load("onorbit_cosim/control/controller.py", "_baseline_controller")
    if planner is None or controller is None:
        return None
    # the old slave module, with the old planner and controller in place of the new ones
    slave = load("onorbit_cosim/control/slave.py", "_baseline_control_slave",
                 PoseTrajectory=planner)
    for k in ("Gains", "Mismatch", "TaskSpaceController", "resolve_actuated"):
        setattr(slave, k, getattr(controller, k))
    return slave


def controller_steps(mod, steps: int, kind: str = "ControllerSlave"):
    """A controller slave of module ``mod`` and a function running ``steps`` 1 ms steps
    (returns CPU s per step and the joint torques of every step)."""
    params = {"law": 3} if kind == "ControllerSlave" else {}
    s = getattr(mod, kind)("ctrl", model=str(HUMANOID), frame="left_grasp", **params)
    s.setup_experiment(0.0, None)
    s.enter_initialization_mode()
    s.set_start_values({"pose_desired": [0.3, 0.2, 0.1, 0, 0, 0, 1]})
    s.exit_initialization_mode()
    rng = np.random.default_rng(0)
    n = s.u["q"].size
    qs = [s.u["q"] + 1e-3 * rng.normal(size=n) for _ in range(steps)]
    qds = [1e-2 * rng.normal(size=n) for _ in range(steps)]
    ws = [1e-3 * rng.normal(size=3) for _ in range(steps)]
    u_q, u_qd, u_w = s.u["q"], s.u["qd"], s.u["base_position"]
    tau = s.y["joint_torque"]

    def run(capture=False):
        out = []
        c0 = time.process_time()
        for k in range(steps):
            t = k * 1e-3
            u_q[...] = qs[k]  # the master copies each input in place
            u_qd[...] = qds[k]
            u_w[...] = ws[k]
            s.do_step(t, 1e-3)
            s.update_outputs(t + 1e-3)
            if capture:
                out.append(tau.copy())
        c1 = time.process_time()
        for k in range(steps):  # the master's copies alone: not the slave's time
            u_q[...] = qs[k]
            u_qd[...] = qds[k]
            u_w[...] = ws[k]
        return (2 * c1 - c0 - time.process_time()) / steps, out

    return run


def planner_steps(mod, steps: int):
    s = mod.PlannerSlave("planner", duration=8.0)
    s.setup_experiment(0.0, None)
    s.enter_initialization_mode()
    s.set_start_values({"pose_current": [0.3, 0.3, 0.0, 0.0, 0.0, 0.0, 1.0],
                        "pose_goal": [0.4, 0.3, -0.1, 0.1, 0.0, 0.0, 0.995]})
    s.exit_initialization_mode()
    rng = np.random.default_rng(0)
    goals = [np.r_[0.4, 0.3, -0.1, 0.1, 0.0, 0.0, 0.995] + 1e-3 * rng.normal(size=7)
             for _ in range(steps // 33 + 1)]
    goal = s.u["pose_goal"]
    y = [s.y["pose_desired"], s.y["twist_desired"], s.y["accel_desired"]]
    state = s.get_state()

    def run(capture=False):
        s.set_state(state)  # every round the same steps
        out = []
        c0 = time.process_time()
        for k in range(steps):
            if k % 33 == 0:
                goal[...] = goals[k // 33]
            s.do_step(k * 1e-3, 1e-3)
            if capture:
                out.append(np.concatenate(y))
        return (time.process_time() - c0) / steps, out

    return run


def side_by_side(rev: str, steps: int = 1000, rounds: int = 7) -> None:
    from onorbit_cosim.control import slave as current

    base = baseline_slaves(rev) if rev else None
    if rev and base is None:
        print(f"(baseline {rev!r} not available from git: current version only)")
    print(f"slave steps as in humanoid-visual-servoing, CPU us per 1 ms step ({rounds} rounds "
          f"of {steps} steps, alternating; median / best)")
    print(f"{'slave':>10} {'version':>10} {'median':>8} {'best':>8} {'target':>7}  "
          f"max |new - old| of the outputs")
    def indirect_steps(mod, steps):
        return controller_steps(mod, steps, "IndirectServo")

    for what, make, target in (("controller", controller_steps, 30.0),
                               ("planner", planner_steps, 15.0),
                               ("indirect", indirect_steps, None)):
        runs = {"current": make(current, steps)}
        if base is not None:
            try:
                runs[rev] = make(base, steps)
            except Exception as e:  # its slave no longer runs with today's modules
                print(f"({what} of {rev} does not run here: {e})")
        times = {k: [] for k in runs}
        for _ in range(rounds):
            for k, run in runs.items():
                times[k].append(1e6 * run()[0])
        outs = {k: run(capture=True)[1] for k, run in runs.items()}
        diff = ""
        if rev in runs:
            d = max(float(np.max(np.abs(a - b))) for a, b in zip(outs["current"], outs[rev],
                                                                  strict=True))
            diff = "identical" if d == 0 else f"{d:.3g}"
        for k in ([rev] if rev in runs else []) + ["current"]:
            med, best = statistics.median(times[k]), min(times[k])
            verdict = ("holds" if med <= target else "does not hold") if (
                k == "current" and target is not None) else ""
            goal = "-" if target is None else f"{target:.0f}"
            print(f"{what:>10} {k:>10} {med:8.1f} {best:8.1f} {goal:>7}  "
                  f"{verdict}{'  ' + diff if k == 'current' else ''}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cold", action="store_true", help="compile into a fresh cache")
    ap.add_argument("--laws", type=int, nargs="*", default=[1, 2, 3, 4])
    ap.add_argument("--baseline", default="ae64ca2",
                    help="git revision of the slaves to compare with ('' for none)")
    args = ap.parse_args()
    if args.cold:
        os.environ["ONORBIT_COSIM_CACHE"] = tempfile.mkdtemp(prefix="onorbit_bench_")
    side_by_side(args.baseline)
    if not args.laws:
        return
    from onorbit_cosim.control import LAW_NAMES, TaskSpaceController
    from onorbit_cosim.control.slave import ControllerSlave
    from onorbit_cosim.model.urdf import load_urdf

    tree = load_urdf(HUMANOID)
    rng = np.random.default_rng(0)
    print(f"humanoid: {tree.n_dof} joints + 6 base DOF, task frame left_grasp")
    print(f"{'law':>28} {'joints':>6} {'SX ops':>8} {'C kB':>7} {'gcc s':>7} "
          f"{'hit ms':>7} {'eval us':>8} {'slave us':>9} {'repeat us':>9}")
    for law in args.laws:
        for act in ("all", "arm"):
            t0 = time.perf_counter()
            ctrl = TaskSpaceController(tree, "left_grasp", law=law, actuated=act)
            first = time.perf_counter() - t0
            info = ctrl.function.info
            t0 = time.perf_counter()
            ctrl2 = TaskSpaceController(tree, "left_grasp", law=law, actuated=act)
            hit = time.perf_counter() - t0
            assert ctrl2.function.info["cache_hit"]
            ctrl.inputs["q"][:] = rng.uniform(-0.5, 0.5, tree.n_dof)
            ctrl.inputs["qd"][:] = rng.normal(0, 0.1, tree.n_dof)
            ctrl.inputs["base_omega"][:] = rng.normal(0, 0.1, 3)
            ctrl.inputs["pose_desired"][:] = [0.3, 0.2, 0.1, 0, 0, 0, 1]
            t_eval = per_call_us(ctrl.evaluate)
            s = ControllerSlave("c", model=str(HUMANOID), frame="left_grasp", law=law,
                                actuated=act)
            s.setup_experiment(0, 1)
            s.enter_initialization_mode()
            s.set_start_values({"pose_desired": [0.3, 0.2, 0.1, 0, 0, 0, 1]})
            s.exit_initialization_mode()
            # a new input every call (the slave re-evaluates only when an input changed)
            q0 = [float(s.u["q"][0]), float(s.u["q"][0]) + 1e-3]
            flip = [0]

            def changed(s=s, q0=q0, flip=flip):
                flip[0] ^= 1
                s.u["q"][0] = q0[flip[0]]
                s.output(0.0)

            t_slave = per_call_us(changed)
            t_same = per_call_us(lambda s=s: s.output(0.0))
            gcc = info.get("compile_s", float("nan"))
            cold = "" if info.get("cache_hit") else f" (first build {first:.1f} s)"
            print(f"{LAW_NAMES[law]:>28} {act:>6} {info.get('n_instructions', 0):>8} "
                  f"{info.get('c_bytes', 0) / 1e3:>7.0f} {gcc:>7.1f} {hit * 1e3:>7.1f} "
                  f"{t_eval:>8.1f} {t_slave:>9.1f} {t_same:>9.1f}{cold}", flush=True)
    print("target: <= 50 us per evaluation including the Python call (slave us)")


if __name__ == "__main__":
    main()
