"""The Python slaves of ``humanoid-visual-servoing`` that run at 1 kHz (issue 16 target 1),
this checkout against an older revision, side by side in one process, called as the master
calls them in that scenario:

- ``ctrl`` (``task_space_controller``, law 3): new q, qd, base position every step,
  ``do_step(t, h)`` (evaluates) then ``update_outputs(t + h)`` (the same inputs: a cache hit);
- ``planner`` (``cartesian_planner``): a new goal every 33 steps (the 30 Hz camera),
  re-planned from the desired state, ``do_step``;
- ``goal`` (``pbvs_goal``): a new base pose every step, a new camera frame every 33 steps,
  ``do_step`` then ``update_outputs`` (the feedthrough ``base_pose``);
- ``monitor`` (``servo_monitor``): new poses, ``do_step`` every 10 steps (100 Hz).

CPU time (``time.process_time``) per call of each slave, rounds of the two versions
alternating (both see the same load), best and median round, and whether the two versions'
outputs are the same bit for bit over all the steps. ``--pollute BYTES`` copies that many
bytes between two calls, as the other slaves of the run (DART, OpenCV, the master) evict a
slave's code and data from the caches between its calls: in the run these slaves cost 2-3x
what they cost alone (the issue's "planner alone 9 us, in the run 22 us"), and that is the
cost to compare.

    python benchmarks/bench_python_slaves.py [--baseline REV] [--pollute BYTES] [--steps N]

No asserts (timings are not tests).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
import types
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
HUMANOID = str(REPO / "models/humanoid/humanoid.urdf")


def load_revision(rev: str, path: str, name: str, package: str):
    """Module ``path`` of commit ``rev`` loaded into this process (None if git cannot)."""
    try:
        src = subprocess.run(["git", "-C", str(REPO), "show", f"{rev}:{path}"],
                             capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    mod = types.ModuleType(name)
    mod.__file__ = str(REPO / path)
    mod.__package__ = package
    sys.modules[name] = mod
    exec(compile(src, f"{rev}:{path}", "exec"), mod.__dict__)
    return mod


def _started(slave, start: dict):
    slave.setup_experiment(0.0, None)
    slave.enter_initialization_mode()
    slave.set_start_values(start)
    slave.exit_initialization_mode()
    return slave


def controller_case(mod, steps: int):
    s = _started(mod.ControllerSlave("ctrl", model=HUMANOID, frame="left_grasp", law=3),
                 {"pose_desired": [0.3, 0.2, 0.1, 0, 0, 0, 1]})
    rng = np.random.default_rng(0)
    n = s.u["q"].size
    rows = [(s.u["q"] + 1e-3 * rng.normal(size=n), 1e-2 * rng.normal(size=n),
             1e-3 * rng.normal(size=3)) for _ in range(steps)]
    u_q, u_qd, u_p = s.u["q"], s.u["qd"], s.u["base_position"]

    def feed(k):
        q, qd, p = rows[k]
        u_q[...] = q
        u_qd[...] = qd
        u_p[...] = p

    def call(k, t, h):
        s.do_step(t, h)
        s.update_outputs(t + h)

    return s, feed, call, 1


def planner_case(mod, steps: int):
    s = _started(mod.PlannerSlave("planner", duration=8.0),
                 {"pose_current": [0.3, 0.3, 0.0, 0.0, 0.0, 0.0, 1.0],
                  "pose_goal": [0.4, 0.3, -0.1, 0.1, 0.0, 0.0, 0.995]})
    rng = np.random.default_rng(1)
    goals = [np.r_[0.4, 0.3, -0.1, 0.1, 0.0, 0.0, 0.995] + 1e-3 * rng.normal(size=7)
             for _ in range(steps // 33 + 1)]
    goal = s.u["pose_goal"]

    def feed(k):
        if k % 33 == 0:
            goal[...] = goals[k // 33]

    return s, feed, lambda k, t, h: s.do_step(t, h), 1


def goal_case(mod, steps: int):
    s = _started(mod.GraspGoal("goal"), {"hand_pose": [0.3, 0.3, 0, 0, 0, 0, 1]})
    rng = np.random.default_rng(2)
    q0 = np.array([0.01, -0.02, 0.03, 1.0])
    rows = [(1e-3 * rng.normal(size=3), q0 + 1e-3 * rng.normal(size=4)) for _ in range(steps)]
    frames = [np.r_[0.4, 0.3, -0.1, 0.1, 0.2, 0.0, 0.97] + 1e-3 * rng.normal(size=7)
              for _ in range(steps // 33 + 1)]
    u = s.u

    def feed(k):
        p, q = rows[k]
        u["base_position"][...] = p
        u["base_quaternion"][...] = q
        if k % 33 == 0:
            u["grasp_pose_detected"][...] = frames[k // 33]
            u["detected"][0] = 1.0 if (k // 33) % 5 else 0.0  # the marker lost now and then
            u["frame_time"][0] = k * 1e-3

    def call(k, t, h):
        s.do_step(t, h)
        s.update_outputs(t + h)

    return s, feed, call, 1


def monitor_case(mod, steps: int):
    s = _started(mod.ServoMonitor("monitor"), {
        "pose_desired": [0.3, 0.3, 0, 0, 0.1, 0, 0.99], "hand_pose": [0.31, 0.3, 0, 0, 0, 0, 1],
        "grasp_true": [0.4, 0.3, -0.1, 0.1, 0, 0, 0.99]})
    rng = np.random.default_rng(3)
    base = {k: s.u[k].copy() for k in ("pose_desired", "hand_pose", "grasp_true")}
    rows = [{k: v + 1e-3 * rng.normal(size=7) for k, v in base.items()}
            for _ in range(steps // 10 + 1)]

    def feed(k):
        for name, v in rows[k // 10].items():
            s.u[name][...] = v

    return s, feed, lambda k, t, h: s.do_step(t, 0.01), 10


def run_case(make, mod, steps: int, pollute: np.ndarray | None):
    """A function running the case's steps once: (CPU s per call, the outputs per call)."""
    s, feed, call, every = make(mod, steps)
    # every round from the same state (slaves with a get_state of their own: the default
    # one of an old ServoMonitor restored detached copies of its port views)
    own = "get_state" in type(s).__dict__
    state = s.get_state() if own else None
    sink = None if pollute is None else np.empty_like(pollute)
    clock = time.process_time

    def run(capture: bool = False):
        if state is not None:
            s.set_state(state)
        spent, calls, out = 0.0, 0, []
        for k in range(0, steps, every):
            feed(k)
            if sink is not None:
                np.copyto(sink, pollute)  # the rest of the run between two calls
            c0 = clock()
            call(k, k * 1e-3, 1e-3)
            spent += clock() - c0
            calls += 1
            if capture:
                out.append(np.concatenate([v.ravel() for v in s.y.values()]).tobytes())
        return spent / calls, out

    return run


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--baseline", default="265697a", help="git revision to compare with")
    ap.add_argument("--pollute", type=int, default=1_000_000,
                    help="bytes copied between two calls (0: none)")
    ap.add_argument("--steps", type=int, default=990)
    ap.add_argument("--rounds", type=int, default=7)
    args = ap.parse_args()
    os.chdir(REPO)
    from onorbit_cosim.control import slave as control_new
    from onorbit_cosim.vision import slave as vision_new

    control_old = load_revision(args.baseline, "onorbit_cosim/control/slave.py",
                                "_old_control_slave", "onorbit_cosim.control")
    vision_old = load_revision(args.baseline, "onorbit_cosim/vision/slave.py",
                               "_old_vision_slave", "onorbit_cosim.vision")
    pollute = np.ones(args.pollute // 8) if args.pollute > 0 else None
    print("load average (1, 5, 15 min): " + ", ".join(f"{x:.2f}" for x in os.getloadavg()))
    print(f"CPU us per call (one clock read included, ~0.8 us here), {args.rounds} rounds of "
          f"{args.steps} steps alternating, {args.pollute} bytes copied between two calls; "
          f"baseline {args.baseline}")
    print(f"{'slave':>8} {'old best':>9} {'old med':>8} {'new best':>9} {'new med':>8}  outputs")
    for name, make, new, old in (("ctrl", controller_case, control_new, control_old),
                                 ("planner", planner_case, control_new, control_old),
                                 ("goal", goal_case, vision_new, vision_old),
                                 ("monitor", monitor_case, vision_new, vision_old)):
        runs = {"new": run_case(make, new, args.steps, pollute)}
        if old is not None:
            runs["old"] = run_case(make, old, args.steps, pollute)
        times = {k: [] for k in runs}
        for _ in range(args.rounds):
            for k, run in runs.items():
                times[k].append(1e6 * run()[0])
        outs = {k: run(capture=True)[1] for k, run in runs.items()}
        same = ("bit-identical" if outs.get("old") == outs["new"] else "DIFFERENT") \
            if "old" in outs else "-"
        cells = []
        for k in ("old", "new"):
            if k in times:
                cells += [f"{min(times[k]):9.1f}", f"{statistics.median(times[k]):8.1f}"]
            else:
                cells += [f"{'-':>9}", f"{'-':>8}"]
        print(f"{name:>8} {' '.join(cells)}  {same}", flush=True)


if __name__ == "__main__":
    main()
