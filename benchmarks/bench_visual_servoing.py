"""Real-time factor and cost against the libraries' floor of the full visual-servoing
scenario (`make demo`'s; issue 16 target 1: at most 1.5x the floor, at least 5x real time,
goal 10x).

Scenario ``humanoid-visual-servoing`` as bundled: DART humanoid + ISS at 1 kHz (RK4), the
law-3 controller and the planner at 1 kHz, camera at 30 Hz (slave stepped at 1 kHz),
native (C) Perturbation FMUs (humanoid, ISS) and Simple Orbit FMU at 1 kHz.
Run with ``python benchmarks/bench_visual_servoing.py [stop_time]``: the process pins itself
to one core (the lowest it may use; target 1 is for one core). Prints the real-time factor
and CPU cost of a run without instrumentation (the figures of the targets), then where the
time goes, from a second run in which every slave's ``do_step`` and feedthrough
``update_outputs`` are timed: the rest is the master (gather, histories, recording), less
the timing wrappers' own cost (measured in the same process on a wrapped no-op). The
``us/step`` column is the slave's time per 1 ms master step (all its calls), the figure to
compare between versions; the load average printed first says how busy the machine was
(other processes slow every figure down).

Then the floor: what the libraries themselves cost per simulated second, before any of our
code: OpenCV's rendering and ArUco detection of the camera frames (timed inside the run) and
DART's forward dynamics (4 per step for rk4, 1 for DART's own Euler step), measured as the
robot slave's C driver calls DART (no dartpy conversions; :func:`bench_physics_floor`).
Their sum bounds the real-time factor any co-simulation of this scenario can reach on this
machine. The last
lines compare the run's CPU time per simulated second with that floor (the ratio, target
<= 1.5) and give the real-time factor (wall, target >= 5; the wall time counts the other
processes of a shared machine too, so the CPU real-time factor is printed beside it).

``python benchmarks/bench_visual_servoing.py --integrators [stop_time]`` (default 10 s) prints
instead what the integrator choice costs in accuracy (:func:`integrator_accuracy`).

The times here move with the machine (2x between sittings on a shared one); for a change of
a few percent, ``benchmarks/bench_instructions.py`` counts the same run's instructions and
simulated cache misses per step, by library, which do not.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from onorbit_cosim.api import execute
from onorbit_cosim.multibody import dart_direct
from onorbit_cosim.scenario import prepare

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "onorbit_cosim/scenarios/humanoid-visual-servoing.yaml"


def clean_run(stop_time: float, law: int) -> tuple[float, dict]:
    """CPU seconds of Master.run and the summary of the scenario run without any timing
    wrapper (the figures of target 1)."""
    built, master = prepare(SCENARIO, [f"master.stop_time={stop_time}", f"ctrl.law={law}"])
    run_cpu = [0.0]
    master_run = master.run

    def run(*a, **k):
        c0 = time.process_time()
        try:
            return master_run(*a, **k)
        finally:
            run_cpu[0] += time.process_time() - c0

    master.run = run
    with tempfile.TemporaryDirectory() as out:
        res = execute(built, master, Path(out))
    return run_cpu[0], res.summary


def wrapper_cost(timed, n: int = 20000) -> float:
    """CPU seconds one timing wrapper adds to a call (a wrapped no-op against the bare one),
    removed from the table's "master (rest)" line."""
    def noop(*a):
        return None

    wrapped = timed(noop, "noop", defaultdict(float))
    best = float("inf")
    for _ in range(5):
        c0 = time.process_time()
        for _ in range(n):
            noop(0.0, 1e-3)
        c1 = time.process_time()
        for _ in range(n):
            wrapped(0.0, 1e-3)
        best = min(best, (time.process_time() - c1) - (c1 - c0))
    return max(best, 0.0) / n


def main(stop_time: float = 2.0, law: int = 3) -> None:
    os.chdir(ROOT)  # the scenario's model paths are relative to the repository root
    print("load average (1, 5, 15 min): " + ", ".join(f"{x:.2f}" for x in os.getloadavg()))
    clean_cpu, clean = clean_run(stop_time, law)
    built, master = prepare(SCENARIO, [f"master.stop_time={stop_time}", f"ctrl.law={law}"])
    spent: dict[str, float] = defaultdict(float)
    calls: dict[str, int] = defaultdict(int)

    # CPU time of this process (not wall time): on a shared machine the wall time also
    # counts the time other processes had the core, the CPU time far less so
    clock = time.process_time

    def timed(fn, key, into=spent):
        """``fn`` adding its CPU time to ``into[key]`` (and counting its calls)."""
        def wrapper(*a, **k):
            t0 = clock()
            try:
                return fn(*a, **k)
            finally:
                into[key] += clock() - t0
                calls[key] += 1
        return wrapper

    for name, s in built.slaves.items():
        s.do_step = timed(s.do_step, (name, "do_step"))
        s.update_outputs = timed(s.update_outputs, (name, "update_outputs"))
    cam = built.slaves["cam"]
    # OpenCV work of the camera, CPU s: inside cam's do_step, so kept out of `spent`
    lib: dict[str, float] = defaultdict(float)

    cam_init = cam.initialize

    def initialize(*a, **k):  # the camera and detector exist once the slave is initialised
        out = cam_init(*a, **k)
        cam._camera.render_relative = timed(cam._camera.render_relative, "render", lib)
        cam._detector.detect = timed(cam._detector.detect, "detect", lib)
        return out

    cam.initialize = initialize
    run_cpu = [0.0]
    master_run = master.run

    def run(*a, **k):  # CPU time of the stepping loop (Master.run) alone
        c0 = clock()
        try:
            return master_run(*a, **k)
        finally:
            run_cpu[0] += clock() - c0

    master.run = run
    dart_direct.stage_timing(True)  # DART's share of this run (see dart_in_run)
    try:
        with tempfile.TemporaryDirectory() as out:
            res = execute(built, master, Path(out))
    finally:
        timed_dart = dart_direct.stage_timing(False)
    cpu = run_cpu[0]
    sm = res.summary
    wall = clean["run_wall_time"]
    print(f"humanoid-visual-servoing, law {law}: {clean['simulated_time']:.2f} s simulated in "
          f"{wall:.2f} s wall: real-time factor {clean['real_time_factor']:.3f} "
          f"(target >= 5, goal 10; the run without timing wrappers)")
    print(f"CPU time of the run: {clean_cpu:.2f} s: CPU real-time factor "
          f"{clean['simulated_time'] / clean_cpu:.3f} (what one free core would give)")
    steps = sm["simulated_time"] / 1e-3
    print(f"per 1 ms step: {wall / clean['simulated_time']:.3f} ms wall")
    w = wrapper_cost(timed)
    n_wrapped = sum(n for k, n in calls.items() if isinstance(k, tuple))
    print(f"per-call table: a second run with every slave call timed ({cpu:.2f} s CPU); the "
          f"timing wrappers' own cost ({1e6 * w:.2f} us per call, "
          f"{1e6 * w * n_wrapped / steps:.1f} us per step) is taken out of the master's line")
    base = cpu - w * n_wrapped  # shares and "master (rest)": of the run's CPU time
    total = sum(spent.values())
    print(f"{'slave':10s} {'call':15s} {'calls':>7s} {'total s':>8s} {'us/call':>8s} "
          f"{'us/step':>8s} {'share':>6s}")
    for (name, what), s in sorted(spent.items(), key=lambda kv: -kv[1]):
        n = calls[(name, what)]
        print(f"{name:10s} {what:15s} {n:7d} {s:8.3f} {1e6 * s / n:8.1f} {1e6 * s / steps:8.1f} "
              f"{s / base:6.1%}")
    print(f"{'master':10s} {'(rest)':15s} {'':7s} {base - total:8.3f} {'':8s} "
          f"{1e6 * (base - total) / steps:8.1f} {(base - total) / base:6.1%}")
    per_s = {k: v / sm["simulated_time"] for k, v in lib.items()}
    print(f"camera: {cam.frames_taken} frames; per simulated s, rendering "
          f"{1e3 * per_s.get('render', 0.0):.1f} ms and ArUco detection + pose "
          f"{1e3 * per_s.get('detect', 0.0):.1f} ms of CPU")
    dart_per_s = None
    if timed_dart is not None and timed_dart[1]:
        dart_s, n_timed = timed_dart
        dart_per_s = dart_s / n_timed * steps / sm["simulated_time"]
        print(f"DART in this run: {1e3 * dart_per_s:.1f} ms per simulated s (its RK4 stages "
              f"timed inside the C driver, {n_timed} of {steps:.0f} steps)")
    return {"camera_per_s": sum(per_s.values()), "dart_per_s": dart_per_s,
            "cpu_per_s": clean_cpu / clean["simulated_time"],
            "rtf_wall": clean["real_time_factor"],
            "rtf_cpu": clean["simulated_time"] / clean_cpu}



def bench_planner(steps: int = 3000) -> None:
    """The planner slave alone, as in the scenario: 1 kHz, a new goal every 33 steps (30 Hz
    camera), re-planned from the desired state; CPU time per step (bench_control.py's
    case, where it is also compared with an older revision)."""
    from bench_control import planner_steps  # this folder: the script's sys.path[0]

    from onorbit_cosim.control import slave

    dt, _ = planner_steps(slave, steps)()
    print(f"planner slave alone: {1e6 * dt:.1f} us per 1 ms step (CPU), {steps} steps")


def bench_physics_floor(n: int = 3000) -> float:
    """What DART itself costs per simulated millisecond in this scenario, returned as the
    cost of one forward dynamics of every skeleton (a quarter of an RK4 step).

    The floor is the RK4 step of the robot slave's C driver alone
    (:mod:`onorbit_cosim.multibody.dart_direct`, ``bench_multibody.driver_step``): DART's
    own functions for the four stages of every skeleton (set the state, forward dynamics,
    read the accelerations) plus the generated stage arithmetic, each step from a changed
    state (DART recomputes its kinematics lazily, so an unchanged state would look cheaper).
    That is the least the physics can cost; through dartpy the same calls cost more (numpy
    <-> Eigen conversions), printed beside it for reference. The inverse of the floor is the
    real-time factor no co-simulation of this scenario can beat with the rk4 integrator,
    before any other slave or the master."""
    from bench_multibody import _visual_servoing_slave, driver_step  # this folder

    s = _visual_servoing_slave()  # the scenario's robot, moving, after 50 steps
    dartpy_total = 0.0
    for sk in s.skeletons:
        x0 = sk.getPositions()
        xs = [x0, x0 + 1e-4]
        c0 = time.process_time()
        for i in range(n):
            sk.setPositions(xs[i & 1])
            sk.computeForwardDynamics()
            sk.getAccelerations()
        per = (time.process_time() - c0) / n
        dartpy_total += 4 * per
        print(f"DART forward dynamics of {sk.getName()!r} ({sk.getNumDofs()} dofs) after a "
              f"state change, through dartpy: {1e6 * per:.1f} us")
    step = driver_step(s)
    if step is None:  # no C driver on this machine: dartpy's calls are the floor
        total = dartpy_total
        print("(no C driver: the floor is DART through dartpy)")
    else:
        step()
        c0 = time.process_time()
        for _ in range(n):
            step()
        total = (time.process_time() - c0) / n
        print(f"DART's functions for one RK4 step of both skeletons (C driver, 4 stages): "
              f"{1e6 * total:.0f} us; through dartpy {1e6 * dartpy_total:.0f} us")
    print(f"DART alone, 4 RK4 stages per 1 ms step: {1e6 * total:.0f} us per simulated ms, "
          f"a ceiling of {1e-3 / total:.1f}x real time for the rk4 integrator")
    return total / 4  # one forward dynamics of every skeleton


def floor(camera_per_s: float, fd_per_step: float, steps_per_s: int = 1000) -> float:
    """The real-time factor the library work alone allows (see the module docstring);
    returns the floor of the scenario's integrator (rk4), CPU s per simulated s."""
    out = {}
    for name, n_fd in (("rk4", 4), ("dart", 1)):
        lib = out[name] = camera_per_s + steps_per_s * n_fd * fd_per_step
        print(f"floor with integrator {name}: OpenCV {1e3 * camera_per_s:.0f} ms + DART "
              f"{1e3 * steps_per_s * n_fd * fd_per_step:.0f} ms per simulated s: at most "
              f"{1.0 / lib:.1f}x real time, with a master and every other slave of zero cost")
    return out["rk4"]


def timing_cost(n: int = 3000) -> float:
    """CPU seconds per step that the driver's stage timing adds (two thread-CPU clock reads):
    the same driver step with the timing on and off, alternating, best of 5."""
    from bench_multibody import _visual_servoing_slave, driver_step  # this folder

    step = driver_step(_visual_servoing_slave())
    if step is None:
        return 0.0
    best = float("inf")
    for _ in range(5):
        per = []
        for on in (False, True):
            dart_direct.stage_timing(on)
            c0 = time.process_time()
            for _ in range(n):
                step()
            per.append((time.process_time() - c0) / n)
        best = min(best, per[1] - per[0])
    dart_direct.stage_timing(False)
    return max(best, 0.0)


def dart_in_run(run: dict, tight: float) -> float:
    """The floor of target 1 "measured in the same run" (the issue's words): OpenCV as timed
    inside the run and DART's RK4 stages as timed inside the run by the C driver, less the
    timing's own cost per step (all of it, though only part of it falls inside the timed
    interval: the floor is not overstated). In the run DART finds its data colder in the
    caches than in :func:`bench_physics_floor`'s loop, so it costs more there; both floors
    are printed, the verdict is on this one. Falls back to the loop's floor ``tight``."""
    if run.get("dart_per_s") is None:
        print("(DART was not timed in the run: the floor is the loop's)")
        return tight
    over = timing_cost()
    dart = run["dart_per_s"] - 1000 * over
    lib = run["camera_per_s"] + dart
    print(f"floor in this run (rk4): OpenCV {1e3 * run['camera_per_s']:.0f} ms + DART "
          f"{1e3 * dart:.0f} ms per simulated s (the timing's own {1e6 * over:.2f} us per step "
          f"taken out) = {1e3 * lib:.0f} ms, against {1e3 * tight:.0f} ms from DART's loop")
    return lib


def verdict(run: dict, lib: float) -> None:
    """Issue 16, target 1: the figures, the targets and whether they hold."""
    ratio = run["cpu_per_s"] / lib
    print(f"target 1: the run costs {1e3 * run['cpu_per_s']:.0f} ms CPU per simulated s, the "
          f"floor (rk4, measured in the run) {1e3 * lib:.0f} ms: ratio {ratio:.2f} "
          f"(target <= 1.5): {'holds' if ratio <= 1.5 else 'does not hold'}")
    print(f"target 1: real-time factor {run['rtf_wall']:.2f} wall, {run['rtf_cpu']:.2f} CPU "
          f"(target >= 5 on one free core, goal 10): "
          f"{'holds' if run['rtf_wall'] >= 5 else 'does not hold'} on wall time"
          + ("" if run["rtf_wall"] >= 5 else
             f", {'would hold' if run['rtf_cpu'] >= 5 else 'would not hold'} on CPU time"))


def integrator_accuracy(stop_time: float = 10.0, law: int = 3) -> None:
    """What the integrator choice does to the scenario's numbers (``--integrators``): the
    rk4 and dart integrators at the scenario's 1 ms against rk4 at 0.25 ms (the reference:
    RKMK4 is converged there, see the printed rk4 1 ms row), each run's CPU per simulated
    second, the largest difference of the recorded hand pose, base attitude and joint
    angles, and the metrics. The floor of the dart integrator allows a higher real-time
    factor (printed by the default mode); this says what it costs in accuracy."""
    import numpy as np

    rows = {}
    cases = (("rk4", 0.00025), ("rk4", 0.001), ("dart", 0.001))
    with tempfile.TemporaryDirectory() as out:
        for integ, dt in cases:
            built, master = prepare(SCENARIO, [f"master.stop_time={stop_time}",
                                               f"ctrl.law={law}", f"robot.integrator={integ}",
                                               f"robot.internal_step={dt}"])
            c0 = time.process_time()
            res = execute(built, master, Path(out) / f"{integ}-{dt}")
            rows[(integ, dt)] = (res, (time.process_time() - c0) / stop_time)
    ref, _ = rows[cases[0]]
    signals = ("robot.frame_pose_left_grasp", "robot.base_quaternion", "robot.q")
    print(f"integrators, {stop_time:g} s of humanoid-visual-servoing law {law}, against rk4 "
          f"at 0.25 ms (max |difference| over the run):")
    print(f"{'integrator':18s} {'CPU ms/sim s':>12s} " + " ".join(f"{s:>28s}" for s in signals))
    for (integ, dt), (res, cpu) in rows.items():
        diffs = [float(np.max(np.abs(res[s] - ref[s]))) for s in signals]
        print(f"{integ + f' {1e3 * dt:g} ms':18s} {1e3 * cpu:12.0f} "
              + " ".join(f"{d:28.2e}" for d in diffs))
    for key in ref.summary["metrics"]:
        vals = [rows[c][0].summary["metrics"][key] for c in cases]
        print(f"  {key:24s} " + "  ".join(f"{integ} {1e3 * dt:g} ms: {v:.6g}"
                                         for (integ, dt), v in zip(cases, vals, strict=True)))


if __name__ == "__main__":
    os.chdir(ROOT)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_scenarios import pin_one_core  # this folder

    print(f"pinned to {pin_one_core()} (target 1 is for one core)")
    if "--integrators" in sys.argv:
        integrator_accuracy(*(float(a) for a in sys.argv[2:3]))
        sys.exit(0)
    run = main(*(float(a) for a in sys.argv[1:2]))
    bench_planner()
    tight = floor(run["camera_per_s"], bench_physics_floor())
    verdict(run, dart_in_run(run, tight))
