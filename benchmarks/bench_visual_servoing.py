"""Real-time factor and cost against the libraries' floor of the full visual-servoing
scenario (`make demo`'s; issue 16 target 1: at most 1.5x the floor, at least 5x real time,
goal 10x).

Scenario ``humanoid-visual-servoing`` as bundled: DART humanoid + ISS at 1 kHz (RK4), the
law-3 controller and the planner at 1 kHz, camera at 30 Hz (slave stepped at 1 kHz),
native (C) Perturbation FMUs (humanoid, ISS) and Simple Orbit FMU at 1 kHz.
Run with ``python benchmarks/bench_visual_servoing.py [stop_time] [--set key=value ...]``
(``--set`` as the CLI's, e.g. ``--set robot.integrator=rk4``): the process pins itself
to one core (the lowest it may use; target 1 is for one core). Prints the real-time factor
and CPU cost of 5 runs without timing wrappers on the slaves, each with the floor timed
inside it (:func:`clean_run`: the run and its floor share the same seconds of the machine,
so the ratio does not move with the machine's speed, which the run's own figures do); the
verdict is on their medians. Then where the
time goes, from a further run in which every slave's ``do_step`` and feedthrough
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
machine. In the run DART costs more than in that tight loop (its data are colder in the
caches); the ratio of target 1 is on the floor timed in the run (DART's RK4 stages timed by
the C driver, OpenCV per frame), the loop's is printed beside it. The last lines compare
the runs' CPU time per simulated second with that floor (the ratio, target <= 1.5) and give
the real-time factor (wall, target >= 5; the wall time counts the other processes of a
shared machine too, so the CPU real-time factor is printed beside it). Without ``--set``,
and the scenario's integrator being another than rk4, the five runs and the verdict follow
with ``robot.integrator=rk4`` for comparison (each integrator is a different trade between
the two figures of target 1).

``python benchmarks/bench_visual_servoing.py --integrators [stop_time]`` (default 10 s) prints
instead what the integrator choice costs in accuracy (:func:`integrator_accuracy`).

The times here move with the machine (2x between sittings on a shared one); for a change of
a few percent, ``benchmarks/bench_instructions.py`` counts the same run's instructions and
simulated cache misses per step, by library, which do not.
"""

from __future__ import annotations

import os
import statistics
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


def cpu_timed(fn, key, into: dict, calls: dict | None = None):
    """``fn`` adding the CPU time of this process (not wall time: on a shared machine the
    wall time also counts the time other processes had the core) of each call to
    ``into[key]``, and counting its calls in ``calls`` if given."""
    clock = time.process_time

    def wrapper(*a, **k):
        t0 = clock()
        try:
            return fn(*a, **k)
        finally:
            into[key] += clock() - t0
            if calls is not None:
                calls[key] += 1
    return wrapper


def time_master_run(master) -> dict:
    """Time the stepping loop (``Master.run``) alone: its CPU seconds accumulate in the
    returned dict's ``"run"``."""
    spent = defaultdict(float)
    master.run = cpu_timed(master.run, "run", spent)
    return spent


def time_opencv(cam, into: dict) -> None:
    """Add the CPU seconds of the camera's OpenCV work (rendering, ArUco detection + pose)
    to ``into["render"]`` and ``into["detect"]``: the camera and its detector exist once the
    slave is initialised, so the wrappers go on then. Per frame (30 Hz), so their own cost
    (two clock reads) is negligible against a frame's milliseconds."""
    cam_init = cam.initialize

    def initialize(*a, **k):
        out = cam_init(*a, **k)
        cam._camera.render_relative = cpu_timed(cam._camera.render_relative, "render", into)
        cam._detector.detect = cpu_timed(cam._detector.detect, "detect", into)
        return out

    cam.initialize = initialize


def clean_run(stop_time: float, law: int, timing_over: float = 0.0, sets=()) -> dict:
    """One run of the scenario without any timing wrapper on the slaves (the figures of
    target 1), with the floor measured inside the same run: DART's RK4 stages timed by the
    C driver (two thread-clock reads per step, ``timing_over`` CPU seconds per step, taken
    out) and OpenCV's calls timed per frame. Run and floor thus share the same seconds of a
    shared machine, whose speed moves by tens of percent within a minute: a floor measured
    in another run (the per-call table's) would put that drift into the ratio. ``sets``:
    further ``--set`` overrides of the scenario (e.g. ``robot.integrator=rk2``).

    Returns CPU seconds per simulated second of the stepping loop (``Master.run``) and of
    the floor's parts, the ratio, and the real-time factors (wall and CPU)."""
    built, master = prepare(SCENARIO, [f"master.stop_time={stop_time}", f"ctrl.law={law}",
                                       *sets])
    lib: dict[str, float] = defaultdict(float)
    time_opencv(built.slaves["cam"], lib)
    run_cpu = time_master_run(master)
    before = dart_direct.stage_timing(True)
    try:
        with tempfile.TemporaryDirectory() as out:
            res = execute(built, master, Path(out))
    finally:
        after = dart_direct.stage_timing(False)
    sim = res.summary["simulated_time"]
    steps = round(sim / 1e-3)
    row = {"cpu_per_s": run_cpu["run"] / sim, "rtf_wall": res.summary["real_time_factor"],
           "rtf_cpu": sim / run_cpu["run"], "camera_per_s": sum(lib.values()) / sim,
           "wall_per_step": res.summary["run_wall_time"] / steps, "dart_per_s": None,
           "integrator": built.slaves["robot"].p["integrator"]}
    if after is not None and after[1] > before[1]:
        n_timed = after[1] - before[1]
        per_step = (after[0] - before[0]) / n_timed - timing_over
        row["dart_per_s"] = per_step * steps / sim
        row["dart_steps"] = (n_timed, steps)
    return row


def wrapper_cost(timed, n: int = 20000) -> float:
    """CPU seconds one timing wrapper adds to a call (a wrapped no-op against the bare one),
    removed from the table's "master (rest)" line."""
    def noop(*a):
        return None

    wrapped = timed(noop, "noop", defaultdict(float), defaultdict(int))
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


def target_runs(stop_time: float = 2.0, law: int = 3, repeats: int = 5, sets=()) -> list[dict]:
    """``repeats`` clean runs (:func:`clean_run`), one line each; the verdict is on their
    medians. The first run in a process pays one-time costs (loading the compiled
    functions, OpenCV's first detection); it is kept, it is what ``make demo`` pays too."""
    print("load average (1, 5, 15 min): " + ", ".join(f"{x:.2f}" for x in os.getloadavg()))
    over = timing_cost()
    print(f"target 1: {repeats} runs of {stop_time:g} s without timing wrappers"
          + (f" ({', '.join(sets)})" if sets else "") + ", the floor "
          f"timed inside each (DART's RK stages in the C driver, its timing's own "
          f"{1e6 * over:.2f} us per step taken out; OpenCV per frame), CPU ms per simulated s:")
    print(f"{'run':>4s} {'run CPU':>8s} {'DART':>6s} {'OpenCV':>7s} {'floor':>6s} "
          f"{'ratio':>6s} {'RTF wall':>9s} {'RTF CPU':>8s} {'wall/step':>10s}")
    rows = []
    for i in range(repeats):
        r = clean_run(stop_time, law, over, sets)
        if r["dart_per_s"] is None:
            print("(no C driver: DART is not timed in the run; the floor is the loop's)")
            return rows
        r["floor_per_s"] = r["dart_per_s"] + r["camera_per_s"]
        r["ratio"] = r["cpu_per_s"] / r["floor_per_s"]
        rows.append(r)
        print(f"{i + 1:4d} {1e3 * r['cpu_per_s']:8.0f} {1e3 * r['dart_per_s']:6.0f} "
              f"{1e3 * r['camera_per_s']:7.0f} {1e3 * r['floor_per_s']:6.0f} "
              f"{r['ratio']:6.2f} {r['rtf_wall']:9.2f} {r['rtf_cpu']:8.2f} "
              f"{1e3 * r['wall_per_step']:8.3f} ms")
    return rows


def per_call_table(stop_time: float = 2.0, law: int = 3, sets=()) -> None:
    """Where the time goes: a run in which every slave's ``do_step`` and feedthrough
    ``update_outputs`` are timed (see the module docstring)."""
    built, master = prepare(SCENARIO, [f"master.stop_time={stop_time}", f"ctrl.law={law}",
                                       *sets])
    spent: dict[str, float] = defaultdict(float)
    calls: dict[str, int] = defaultdict(int)
    for name, s in built.slaves.items():
        s.do_step = cpu_timed(s.do_step, (name, "do_step"), spent, calls)
        s.update_outputs = cpu_timed(s.update_outputs, (name, "update_outputs"), spent, calls)
    cam = built.slaves["cam"]
    # OpenCV work of the camera, CPU s: inside cam's do_step, so kept out of `spent`
    lib: dict[str, float] = defaultdict(float)
    time_opencv(cam, lib)
    run_cpu = time_master_run(master)
    with tempfile.TemporaryDirectory() as out:
        res = execute(built, master, Path(out))
    cpu = run_cpu["run"]
    sm = res.summary
    steps = sm["simulated_time"] / 1e-3
    w = wrapper_cost(cpu_timed)
    n_wrapped = sum(n for k, n in calls.items() if isinstance(k, tuple))
    print(f"per-call table: a run of {sm['simulated_time']:g} s with every slave call timed "
          f"({cpu:.2f} s CPU); the timing wrappers' own cost ({1e6 * w:.2f} us per call, "
          f"{1e6 * w * n_wrapped / steps:.1f} us per step) is taken out of the master's line. "
          "A wrapped call is a Python call: the slaves' native calls (Slave.native_calls, "
          "made in C by the clean runs above) are not taken here, so each line holds its "
          "slave's Python path, which the clean runs skip")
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


def floor(camera_per_s: float, fd_per_step: float, integrator: str = "rk4",
          steps_per_s: int = 1000) -> float:
    """The real-time factor the library work alone allows (see the module docstring) for
    each integrator (forward dynamics per step: rk4 4, rk2 2, dart 1); returns the floor of
    ``integrator`` (the scenario's), CPU s per simulated s."""
    out = {}
    for name, n_fd in (("rk4", 4), ("rk2", 2), ("dart", 1)):
        lib = out[name] = camera_per_s + steps_per_s * n_fd * fd_per_step
        print(f"floor with integrator {name}: OpenCV {1e3 * camera_per_s:.0f} ms + DART "
              f"{1e3 * steps_per_s * n_fd * fd_per_step:.0f} ms per simulated s: at most "
              f"{1.0 / lib:.1f}x real time, with a master and every other slave of zero cost")
    return out[integrator]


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


def verdict(rows: list[dict], tight: float, label: str = "target 1") -> None:
    """Issue 16, target 1: the figures (medians of the runs), the targets and whether they
    hold; ``tight`` is the floor from DART's tight loop, printed for comparison (in the run
    DART finds its data colder in the caches, so it costs more there: the verdict is on the
    floor of the run)."""
    if not rows:
        print(f"target 1: no run timed its floor; the loop's floor is {1e3 * tight:.0f} ms "
              f"per simulated s")
        return
    med = {k: statistics.median(r[k] for r in rows)
           for k in ("cpu_per_s", "floor_per_s", "ratio", "rtf_wall", "rtf_cpu")}
    lo, hi = min(r["ratio"] for r in rows), max(r["ratio"] for r in rows)
    print(f"floor (medians of the runs): {1e3 * med['floor_per_s']:.0f} ms per simulated s "
          f"in the run, against {1e3 * tight:.0f} ms from DART's tight loop and OpenCV")
    print(f"{label}: the run costs {1e3 * med['cpu_per_s']:.0f} ms CPU per simulated s, the "
          f"floor ({rows[0]['integrator']}, measured in the same run) "
          f"{1e3 * med['floor_per_s']:.0f} ms: ratio "
          f"{med['ratio']:.2f} (median of {len(rows)}, range {lo:.2f}-{hi:.2f}; target <= 1.5): "
          f"{'holds' if med['ratio'] <= 1.5 else 'does not hold'}")
    print(f"{label}: real-time factor {med['rtf_wall']:.2f} wall, {med['rtf_cpu']:.2f} CPU "
          f"(medians; target >= 5 on one free core, goal 10): "
          f"{'holds' if med['rtf_wall'] >= 5 else 'does not hold'} on wall time"
          + ("" if med["rtf_wall"] >= 5 else
             f", {'would hold' if med['rtf_cpu'] >= 5 else 'would not hold'} on CPU time")
          + f"; the floor alone allows {1.0 / med['floor_per_s']:.1f}x")


def integrator_accuracy(stop_time: float = 10.0, law: int = 3) -> None:
    """What the integrator choice does to the scenario's numbers (``--integrators``): the
    rk4, rk2 and dart integrators at the scenario's 1 ms against rk4 at 0.25 ms (the reference:
    RKMK4 is converged there, see the printed rk4 1 ms row), each run's CPU per simulated
    second, the largest difference of the recorded hand pose, base attitude and joint
    angles, and the metrics. The floor of the dart integrator allows a higher real-time
    factor (printed by the default mode); this says what it costs in accuracy."""
    import numpy as np

    rows = {}
    cases = (("rk4", 0.00025), ("rk4", 0.001), ("rk2", 0.001), ("dart", 0.001))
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
    args = sys.argv[1:]
    sets = tuple(args[i + 1] for i, a in enumerate(args) if a == "--set")
    plain = [a for i, a in enumerate(args) if a != "--set" and (i == 0 or args[i - 1] != "--set")]
    stop = float(plain[0]) if plain else 2.0
    rows = target_runs(stop, sets=sets)
    per_call_table(stop, sets=sets)
    bench_planner()
    camera = statistics.median(r["camera_per_s"] for r in rows) if rows else 0.0
    integ = rows[0]["integrator"] if rows else "rk4"
    fd = bench_physics_floor()
    verdict(rows, floor(camera, fd, integ))
    if not sets and integ != "rk4":
        # the same figures with the fourth-order integrator, side by side (the choice is a
        # trade: rk4 halves the ratio's excess over its floor, the scenario's integrator
        # runs faster; --integrators says what each costs in accuracy)
        print("\nfor comparison, the scenario with robot.integrator=rk4:")
        alt = target_runs(stop, sets=("robot.integrator=rk4",))
        verdict(alt, floor(statistics.median(r["camera_per_s"] for r in alt) if alt else 0.0,
                           fd, "rk4"), label="with rk4 (not the scenario's integrator)")
