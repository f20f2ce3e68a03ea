"""Native (C) FMUs against their pythonfmu exports: one co-simulation step through FmuSlave.

    python benchmarks/bench_native_fmus.py [--fmu-dir build/fmus] [-n 2000] [-r 7] [--cpu 1]
        [--no-callgrind] [--previous-dir DIR] [--old-rev REV] [--no-controller]
        [--callgrind-python]

A step is what the master does per communication step: the inputs pushed (setReal of every
input element), doStep, the outputs pulled (getReal of every output element). Targets
(issue 15): Perturbation on 15 links <= 10 us (pythonfmu: about 250 us), Simple Orbit
<= 5 us. The FMUs are those of ``python fmus/build.py`` (native ``SimpleOrbit`` /
``Perturbation``, pythonfmu ``SimpleOrbitPy`` / ``PerturbationPy``); each pythonfmu FMU is
timed in its own process (a pythonfmu FMU imports its slave module into the host Python).

Two paths through FmuSlave, timed alternately in one process (same load): "one call"
(``do_step`` crosses into C once, ``onorbit_cosim/cosim/fmu_step.c`` makes every set, the
doStep and every get) and "Python" (``one_call_step = False``: a ctypes call per FMI
call, the path before the helper and the one without a C compiler).

Where the time goes: the same FMI calls from Python without FmuSlave's logic (columns
"raw 3": the Python path's three ctypes calls, any Python host pays them; "raw 1": the
one ``oc_fmu_step`` call), and (FMI 2.0) made from C
(``fmu_step_harness.c``, compiled here: the FMU's own code, no Python), and the
instructions per step of that loop counted by callgrind (``valgrind``, if installed): a
count does not depend on the machine's load, unlike every time here. All times are
process CPU time of ``-r`` repetitions of ``-n`` steps, printed as minimum / median; on a
shared machine even CPU time grows with the load (caches, hyper-threads), so the bare ctypes
call printed first is the scale. Every timed or counted process runs with BLAS and OpenMP
on one thread (``OPENBLAS_NUM_THREADS=1``...: OpenBLAS's spinning worker threads would be
counted too). ``--cpu N``: every timed process pinned to core N (as ``taskset -c N``).

``--old-rev REV``: FmuSlave's code (``onorbit_cosim``) of revision REV (``git archive``),
timed on the same FMU files in the same run (column "old path"), e.g. ``--old-rev ae64ca2``
(fmpy's function objects, whose ``argtypes`` convert every argument at every call, before
the call path of fmu_buffers.c_function). With ``--callgrind-python`` it is counted too.

``--previous-dir``: FMUs of an earlier revision, timed in the same run (column
"previous"), e.g. those of b241046 (outputs evaluated twice per step)::

    git archive b241046 fmus onorbit_cosim models | tar -x -C /tmp/prev
    (cd /tmp/prev && PYTHONPATH=. python fmus/build.py --out build/fmus --only Perturbation)
    python benchmarks/bench_native_fmus.py --previous-dir /tmp/prev/build/fmus

Without it, the column shows the figures noted last session (another run, another load).
Last, the controller FMU (built here for ETS-VII, law 3) against the Python
``task_space_controller`` slave, one step each with a changed input; and ``update_outputs``
(what a Gauss-Seidel master calls after each step of an FMU with direct feedthrough: every
set, then every get, no doStep) of Perturbation on 15 links, and the test FMU Gain (an
Integer / Int32 output: a buffer with a converter) through ``do_step`` and
``update_outputs``, one call into C (``oc_fmu_update`` / ``oc_fmu_step``) against the Python
path, timed alternately in one process (``--update-only``: that table alone), with a third
column "no reuse" (``reuse_held_outputs = False``: every ``update_outputs`` makes its sets
and gets, the one-call path before held outputs) and the rows of held outputs: an
``update_outputs`` with the inputs of the last one, and a step followed by
``update_outputs(t + h)`` with the step's inputs (the Gauss-Seidel master's calls for a
feedthrough slave: no FMI call for the update on the one-call path).
FMUs built before b241046's successor link no libm; the C loop preloads it for them.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
L = 15  # the humanoid's links
HARNESS = Path(__file__).resolve().parent / "fmu_step_harness.c"
# last session's figures (notes/i15.md; one run, load about 9 on 2 cores; before the
# once-per-step evaluation): native FMI 2 / FMI 3, us
PREVIOUS = {"Perturbation": (19.3, 22.8), "SimpleOrbit": (9.8, 12.9)}


def _setup(kind: str):
    """(parameters, input start values) of the benchmark's FMU set-up."""
    import numpy as np
    from scipy.spatial.transform import Rotation

    if kind != "pert":
        return {"a_km": 6878.0, "e": 0.001}, {}
    from onorbit_cosim.fmu_build.perturbation import MAX_LINKS, scenario_parameters

    params = scenario_parameters(
        {"model": str(ROOT / "models" / "humanoid" / "humanoid.urdf")}, MAX_LINKS, "b")
    q = np.tile([0.0, 0.0, 0.0, 1.0], MAX_LINKS)
    q[: 4 * L] = Rotation.random(L, random_state=1).as_quat().ravel()
    rho = np.zeros(3 * MAX_LINKS)
    rho[: 3 * L] = np.random.default_rng(1).normal(size=3 * L)
    return params, {"link_com_position": rho, "position": [4.1e6, -5.2e6, 2.7e6],
                    "link_quaternion": q}

ETS7 = ROOT / "models" / "ets7" / "ets7.urdf"
CTRL_LAW = 3  # the bundled scenarios' law


def _controller_inputs():
    import numpy as np
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(3)
    return {"base_quaternion": Rotation.random(random_state=3).as_quat(),
            "base_omega": 0.01 * rng.normal(size=3), "q": rng.uniform(-1.0, 1.0, 6),
            "qd": 0.1 * rng.normal(size=6),
            "pose_desired": np.r_[rng.normal(size=3), Rotation.random(random_state=4).as_quat()],
            "link_force": rng.normal(size=21) * 1e-3}


def _make_step(kind: str, path: str, one_call: bool = True, reuse: bool = True,
               builtin: bool = True):
    """(slave, step(t)) of one benchmark FMU set up as in a run. ``kind`` ``X:raw``: the
    FMI calls FmuSlave makes, from its bound objects without FmuSlave's logic (what any
    Python host pays): the three ctypes calls of the Python path, or (``one_call``) the one
    ``oc_fmu_step`` call. ``X-upd``: a changed input, then ``update_outputs``; ``X-held``:
    a step with a changed input, then ``update_outputs(t + h)`` with the step's inputs (the
    Gauss-Seidel master's calls for a feedthrough slave); ``X-same``: ``update_outputs``
    with the inputs of the last one. ``reuse``: FmuSlave.reuse_held_outputs. ``builtin``:
    the one-call plans called through the extension's built-in functions, else through
    ctypes (``fmu_step.builtin``; where the extension is not built, ctypes either way)."""
    try:
        from onorbit_cosim.cosim import fmu_step
    except ImportError:  # an old revision (--old-rev)
        fmu_step = None
    if fmu_step is not None:
        fmu_step.builtin = builtin
    from onorbit_cosim.cosim.fmu import FmuSlave

    kind, _, raw = kind.partition(":")
    kind, _, call = kind.partition("-")  # upd, held, same: update_outputs, not a step alone
    upd = call == "upd"

    if kind == "ctrl-py":  # the Python task_space_controller slave
        from onorbit_cosim.control.slave import ControllerSlave

        s = ControllerSlave("bench", model=path, frame="end_effector", law=CTRL_LAW)
        params, start = {}, _controller_inputs()
    elif kind == "ctrl":
        s = FmuSlave("bench", path=path)
        params, start = {}, _controller_inputs()
    elif kind == "gain":  # the test FMU Gain: y = k u, n_steps an Integer / Int32 output
        s = FmuSlave("bench", path=path, k=2.0)
        params, start = {}, {"u": [0.1, 0.2, 0.3]}
    else:
        params, start = _setup(kind)
        s = FmuSlave("bench", path=path, **params)
    if hasattr(s, "one_call_step"):
        s.one_call_step = one_call
        s.reuse_held_outputs = reuse
    s.setup_experiment(0.0)
    s.enter_initialization_mode()
    if start:
        s.set_start_values(start)
    s.exit_initialization_mode()

    if upd:  # a changed input, then update_outputs
        u = s.u["link_com_position" if kind == "pert" else "u"]

        def step(t):
            u[0] += 1e-6
            s.update_outputs(t)
    elif call in ("held", "same"):
        u = s.u["link_com_position" if kind == "pert" else "u"]

        def step(t):
            if call == "held":
                u[0] += 1e-6
                s.do_step(t, 1e-3)
            s.update_outputs(t + 1e-3)
    elif kind == "gain":
        def step(t):
            s.u["u"][0] += 1e-6
            s.do_step(t, 1e-3)
    elif kind in ("ctrl", "ctrl-py"):
        def step(t):
            s.u["q"][0] += 1e-6  # a changed input: the law is evaluated every step
            s.do_step(t, 1e-3)
    elif kind == "pert":
        def step(t):
            s.u["link_com_position"][0] += 1e-6  # a changed input, as in a run
            s.do_step(t, 1e-3)
    else:
        def step(t):
            s.do_step(t, 1e-3)

    if raw:
        u = s.u.get("link_com_position")
        one = getattr(s, "_one_call", None)
        if one_call:
            if one is None:
                return s, None
            fn, times, plans = one
            plan = plans[1]

            def step(t):
                if u is not None:
                    u[0] += 1e-6
                times[0] = t
                times[1] = 1e-3
                fn(plan)
            return s, step
        try:
            push, pull = s._push_calls, s._pull_calls
            do, dargs = s._do_step_fn, s._step_args[True]
            c_t, c_h = s._c_t, s._c_h
        except AttributeError:  # FmuSlave's internals changed: no raw figure
            return s, None

        def step(t):
            if u is not None:
                u[0] += 1e-6
            for fn, args, _conv in push:
                fn(*args)
            c_t.value = t
            c_h.value = 1e-3
            do(*dargs)
            for fn, args, _conv in pull:
                fn(*args)
    return s, step


def _time_step(kind: str, path: str, n: int, count: int | None = None,
               reps: int = 5, paths: str = "one") -> dict[str, list[float]]:
    """Process CPU us per step, one figure per repetition, by path: ``paths`` "one" (the
    one-call step, or the only path an old revision has), "py" (FmuSlave's Python path),
    "both" (the two slaves timed alternately in this process, repetition by repetition,
    each continuing its own time). ``count``: run exactly that many steps of the first path
    between a callgrind zero (``os.getppid``) and dump (``os.getpgrp``), untimed (see
    ``_python_instructions``)."""
    names = {"one": ["one"], "py": ["py"], "both": ["one", "ctypes", "py"],
             "three": ["one", "ctypes", "noreuse", "py"]}[paths]
    runs = {}
    for name in names:
        s, step = _make_step(kind, path, one_call=name != "py", reuse=name != "noreuse",
                             builtin=name != "ctypes")
        if step is None:
            return {name: [float("nan")] for name in names}
        runs[name] = [s, step, 0]  # continuous communication points k * 1 ms
        for _ in range(50):
            step(runs[name][2] * 1e-3)
            runs[name][2] += 1
    if count is not None:  # exactly `count` steps between a callgrind zero and dump, untimed
        import os

        s, step, k = runs[names[0]]
        # libc getppid / getpgrp called from CPython's C (callgrind does not see the
        # function a ctypes call enters through libffi as a function of its own)
        os.getppid()  # --zero-before=getppid
        for _ in range(count):
            step(k * 1e-3)
            k += 1
        os.getpgrp()  # --dump-before=getpgrp
        return {names[0]: [0.0]}
    times = {name: [] for name in names}
    for _ in range(reps):
        for name in names:  # alternating: both paths see the same load
            run = runs[name]
            step, k = run[1], run[2]
            t0 = time.process_time()  # CPU time: waiting for a busy machine's cores not counted
            for _ in range(n):
                step(k * 1e-3)
                k += 1
            times[name].append((time.process_time() - t0) / n * 1e6)
            run[2] = k
    for run in runs.values():
        run[0].terminate()
    return times


def _ctypes_call_us(n: int = 200_000) -> float:
    import ctypes

    f = ctypes.CDLL(None).labs
    f.argtypes = [ctypes.c_long]
    best = float("inf")
    for _ in range(5):
        t0 = time.process_time()
        for i in range(n):
            f(i)
        best = min(best, (time.process_time() - t0) / n)
    return best * 1e6


def _harness_config(kind: str, fmu: Path, folder: Path) -> tuple[Path, str, Path]:
    """Unzip an FMI 2.0 FMU and write the harness configuration: (library, guid, config)
    with every Real input set and every Real output got, as FmuSlave does."""
    import numpy as np
    from fmpy import extract, read_model_description

    folder.mkdir(parents=True, exist_ok=True)
    md = read_model_description(str(fmu))
    unzip = Path(extract(str(fmu), unzipdir=str(folder / fmu.stem)))
    lib = unzip / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    params, start = _setup(kind)
    by_name = {v.name: v for v in md.modelVariables}

    def scalars(name, value):
        vals = np.ravel(value)
        if name in by_name:
            return [(by_name[name], vals[0])]
        return [(by_name[f"{name}[{i + 1}]"], x) for i, x in enumerate(vals)]

    reals, ints = [], []
    for k, val in params.items():
        for var, x in scalars(k, val):
            (ints if var.type == "Integer" else reals).append((var.valueReference, x))
    inputs = {}
    for v in md.modelVariables:
        if v.causality == "input" and v.type == "Real":
            inputs[v.name] = (v.valueReference, float(v.start or 0.0))
    for k, val in start.items():
        for var, x in scalars(k, val):
            inputs[var.name] = (var.valueReference, float(x))
    first = "link_com_position[1]"
    order = sorted(inputs, key=lambda nm: (nm != first, inputs[nm][0]))
    outs = [v.valueReference for v in md.modelVariables
            if v.causality == "output" and v.type == "Real"]
    lines = [str(len(reals))] + [f"{vr} {float(x)!r}" for vr, x in reals]
    lines += [str(len(ints))] + [f"{vr} {int(x)}" for vr, x in ints]
    lines += [str(len(order))] + [f"{inputs[nm][0]} {inputs[nm][1]!r}" for nm in order]
    lines += [str(len(outs))] + [str(vr) for vr in outs] + ["0.001"]
    cfg = folder / f"{fmu.stem}.cfg"
    cfg.write_text("\n".join(lines) + "\n")
    return lib, md.guid, cfg


def _compile_harness(folder: Path) -> Path | None:
    import shutil

    import fmpy

    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        return None
    exe = folder / "fmu_step_harness"
    subprocess.run([cc, "-O2", "-I", str(Path(fmpy.__file__).parent / "c-code"),
                    str(HARNESS), "-o", str(exe), "-ldl"], check=True)
    return exe


def _c_figures(exe: Path, kind: str, fmu: Path, folder: Path, n: int,
               callgrind: bool) -> tuple[str, str]:
    """(us per step from C, instructions per step) of an FMI 2.0 FMU."""
    import shutil

    lib, guid, cfg = _harness_config(kind, fmu, folder)
    import os

    # FMUs built before libm was linked (the previous revision's) load in a C host only
    # with libm preloaded
    env = dict(os.environ, LD_PRELOAD="libm.so.6")
    out = subprocess.run([str(exe), str(lib), guid, str(cfg), str(n)], capture_output=True,
                         text=True, env=env)
    us = f"{float(out.stdout):.2f}" if out.returncode == 0 else "failed"
    ir = "-"
    if callgrind and shutil.which("valgrind"):
        steps = 200
        cg = folder / f"{fmu.stem}.callgrind"
        run = subprocess.run(["valgrind", "--tool=callgrind", "--toggle-collect=run_steps",
                              f"--callgrind-out-file={cg}", str(exe), str(lib), guid,
                              str(cfg), str(steps), "1"], capture_output=True, text=True,
                             env=env)
        total = None
        if run.returncode == 0 and cg.is_file():
            for ln in cg.read_text().splitlines():
                if ln.startswith(("summary:", "totals:")):
                    total = int(ln.split()[1])
        if total:
            ir = f"{total / (steps + 50):,.0f}"  # the 50 warm-up steps are collected too
    return us, ir


def _one_thread(env: dict | None) -> dict:
    """``env`` (default: this process's) with BLAS / OpenMP on one thread: OpenBLAS's
    worker threads spin for a while after each numpy call of the set-up, and process CPU
    time and callgrind count them (callgrind's count per step of Simple Orbit: 17.4 k
    instructions with them, 9.6 k without)."""
    import os

    return dict(env if env is not None else os.environ, OPENBLAS_NUM_THREADS="1",
                OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")


def _python_instructions(kind: str, fmu: Path, folder: Path, steps: int = 2000,
                         env: dict | None = None, paths: str = "one") -> str:
    """Instructions per step of FmuSlave's whole step (Python, ctypes, the FMU): one
    callgrind run of this script, the costs zeroed before and dumped after ``steps`` steps
    (``os.getppid`` / ``os.getpgrp`` called around the loop; the two calls are in the count,
    a few hundred instructions over all the steps)."""
    tag = f"py-{abs(hash((str(fmu), str(env), paths))):x}"
    out = folder / f"{tag}.callgrind"
    run = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}",
                          "--zero-before=getppid", "--dump-before=getpgrp", sys.executable,
                          __file__, "--one", kind, str(fmu), "--count", str(steps),
                          "--paths", paths],
                         capture_output=True, text=True, cwd=ROOT, env=_one_thread(env))
    dump = folder / f"{tag}.callgrind.1"  # the first dump: at getpgrp, after the loop
    if run.returncode != 0 or not dump.is_file():
        return "failed"
    total = [int(ln.split()[1]) for ln in dump.read_text().splitlines()
             if ln.startswith(("summary:", "totals:"))][:1]
    return f"{total[0] / steps:,.0f}" if total else "failed"


def _stats(times: list[float]) -> str:
    """``min / median`` of the repetitions, us."""
    import statistics

    return f"{min(times):.1f}/{statistics.median(times):.1f}"


def _old_source(rev: str, folder: Path) -> Path:
    """``onorbit_cosim`` of revision ``rev`` unpacked into ``folder`` (git archive)."""
    folder.mkdir(parents=True, exist_ok=True)
    tar = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "onorbit_cosim"],
                         capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(folder)], input=tar, check=True)
    return folder


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--fmu-dir", default=str(ROOT / "build" / "fmus"))
    ap.add_argument("-n", type=int, default=2000, help="steps per repetition")
    ap.add_argument("-r", "--reps", type=int, default=7, help="repetitions (min / median)")
    ap.add_argument("--cpu", type=int, help="pin the timed processes to this core")
    ap.add_argument("--old-rev", help="FmuSlave of this git revision timed on the same "
                    "FMUs (column 'old path'), e.g. ae64ca2")
    ap.add_argument("--no-callgrind", action="store_true", help="skip the callgrind counts")
    ap.add_argument("--no-controller", action="store_true", help="skip the controller FMU "
                    "(built here for ETS-VII, law 3: about 10 s)")
    ap.add_argument("--previous-dir", help="FMUs of an earlier revision (fmi2/, fmi3/) for "
                    "the column 'previous'")
    ap.add_argument("--callgrind-python", action="store_true", help="also count the "
                    "instructions of FmuSlave's whole step (Python included; 2 callgrind "
                    "runs of a Python per FMU, minutes)")
    ap.add_argument("--update-only", action="store_true", help="only the table of "
                    "update_outputs and of the Gain FMU (seconds)")
    ap.add_argument("--one", nargs=2, metavar=("KIND", "PATH"), help=argparse.SUPPRESS)
    ap.add_argument("--count", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--paths", default="one", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.cpu is not None:  # this process and the timed ones it starts
        import os

        os.sched_setaffinity(0, {args.cpu})
    if args.one:
        print(json.dumps(_time_step(args.one[0], args.one[1], args.n, args.count,
                                    args.reps, args.paths)))
        return 0
    import shutil
    import tempfile

    d = Path(args.fmu_dir)
    print(f"a bare ctypes call (libc labs), the floor of any FMI call from Python: "
          f"{_ctypes_call_us():.2f} us (0.1-0.2 us on an idle machine; scale the rest by it)")
    print(f"set + doStep + get, one communication step (us of process CPU time, min/median "
          f"of {args.reps} x {args.n} steps): through FmuSlave, its one-call step and its "
          f"Python path timed alternately in one process, and (FMI 2) from a C loop with "
          f"its instructions per step" + (f"; pinned to core {args.cpu}"
                                          if args.cpu is not None else ""))
    print(f"  {'FMU':34s} {'one call':>10s} {'ctypes':>10s} {'Python':>10s} {'old path':>10s} "
          f"{'previous':>10s} {'pythonfmu':>12s} {'target':>6s} {'raw 3':>10s} {'raw 1':>10s} "
          f"{'C loop':>7s} {'prev':>6s} {'instr/step':>11s} {'prev':>9s}")
    prev_dir = Path(args.previous_dir) if args.previous_dir else None

    def timed(kind, f, n, env=None, reps=args.reps, paths="one"):
        """{path: 'min/median'} of one --one process."""
        names = {"both": ["one", "ctypes", "py"],
                 "three": ["one", "ctypes", "noreuse", "py"]}.get(paths, [paths])
        if not f.is_file():
            return dict.fromkeys(names, "not built")
        out = subprocess.run([sys.executable, __file__, "--one", kind, str(f), "-n", str(n),
                              "-r", str(reps), "--paths", paths], capture_output=True,
                             text=True, cwd=ROOT, env=_one_thread(env))
        if out.returncode != 0:
            return dict.fromkeys(names,
                                 f"failed ({out.stderr.strip().splitlines()[-1][:40]})")
        return {k: _stats(v) for k, v in json.loads(out.stdout).items()}

    verdicts = []
    with tempfile.TemporaryDirectory(prefix="bench-native-") as tmp:
        folder = Path(tmp)
        old_env = None
        if args.old_rev:
            import os

            old_env = dict(os.environ, PYTHONPATH=str(_old_source(args.old_rev,
                                                                  folder / "old")))
        exe = _compile_harness(folder) if not args.update_only else None
        main_table = () if args.update_only else (
            ("pert", "Perturbation", "PerturbationPy", 10.0),
            ("orbit", "SimpleOrbit", "SimpleOrbitPy", 5.0))
        for kind, native, py, target in main_table:
            for i, sub in enumerate(("fmi2", "fmi3")):
                f = d / sub / f"{native}.fmu"
                both = timed(kind, f, args.n, paths="both")
                now, pypath = both["one"], both["py"]
                old = timed(kind, f, args.n, env=old_env)["one"] if old_env else "-"
                raws = timed(kind + ":raw", f, args.n, paths="both")
                if prev_dir is not None:
                    prev = timed(kind, prev_dir / sub / f"{native}.fmu", args.n)["one"]
                else:
                    prev = f"({PREVIOUS[native][i]:.1f})"
                pyf = timed(kind, d / sub / f"{py}.fmu", max(args.n // 20, 50), reps=5)["one"]
                c = ["-"] * 4
                if sub == "fmi2" and exe is not None:
                    cg = not args.no_callgrind
                    if f.is_file():
                        c[0], c[2] = _c_figures(exe, kind, f, folder / "now", args.n * 10, cg)
                    pf = prev_dir / sub / f"{native}.fmu" if prev_dir is not None else None
                    if pf is not None and pf.is_file():
                        c[1], c[3] = _c_figures(exe, kind, pf, folder / "prev", args.n * 10,
                                                cg)
                what = f"{sub}/{native}" + (f" ({L} links of 32)" if kind == "pert" else "")
                if "/" in now:
                    best = float(now.split("/")[0])
                    verdicts.append(f"{sub}/{native} through FmuSlave <= {target:g} us: "
                                    f"{'holds' if best <= target else 'does not hold'} "
                                    f"(one call {now}, Python path {pypath}"
                                    + (f", old path {old}" if old_env else "") + ")")
                print(f"  {what:34s} {now:>10s} {both['ctypes']:>10s} {pypath:>10s} {old:>10s} "
                      f"{prev:>10s} "
                      f"{pyf:>12s} {target:6.1f} {raws['py']:>10s} {raws['one']:>10s} "
                      f"{c[0]:>7s} {c[1]:>6s} {c[2]:>11s} {c[3]:>9s}", flush=True)
        print(f"update_outputs (every set, every get; {L} links of 32) and a buffer with a "
              f"converter (Gain: n_steps Integer / Int32): one call into C, the same with "
              f"reuse_held_outputs = False (every update makes its calls: the path before "
              f"held outputs) and the Python path, timed alternately in one process, us of "
              f"process CPU time, min/median of {args.reps} x {args.n} calls")
        print(f"  {'FMU':22s} {'call':>27s} {'one call':>10s} {'ctypes':>10s} "
              f"{'no reuse':>10s} {'Python':>10s}")
        for kind, native, call in (
                ("pert-upd", "Perturbation", "update (input changed)"),
                ("pert-same", "Perturbation", "update (inputs held)"),
                ("pert-held", "Perturbation", "do_step + update(t + h)"),
                ("gain", "Gain", "do_step"),
                ("gain-upd", "Gain", "update (input changed)"),
                ("gain-held", "Gain", "do_step + update(t + h)")):
            for sub in ("fmi2", "fmi3"):
                r = timed(kind, d / sub / f"{native}.fmu", args.n, paths="three")
                print(f"  {sub + '/' + native:22s} {call:>27s} {r['one']:>10s} "
                      f"{r['ctypes']:>10s} {r['noreuse']:>10s} {r['py']:>10s}", flush=True)
        if not args.no_controller and not args.update_only:
            from onorbit_cosim.fmu_build import controller

            f = folder / "Ets7Law3.fmu"
            controller.build(f, ETS7, "end_effector", CTRL_LAW, model_name="Ets7Law3")
            fmu_us = timed("ctrl", f, args.n)["one"]
            py_us = timed("ctrl-py", ETS7, args.n)["one"]
            print(f"  {'fmi2/Controller (ETS-VII, law 3)':34s} {fmu_us:>10s} {'':10s} "
                  f"{'Python slave':>12s} {py_us}")
        if args.callgrind_python and shutil.which("valgrind") and not args.update_only:
            print("instructions per FmuSlave step (Python, ctypes and the FMU; callgrind):")
            print(f"  {'FMU':22s} {'one call':>10s} {'Python':>10s} {'old path':>10s} "
                  f"{'previous':>10s}")
            for kind, native in (("pert", "Perturbation"), ("orbit", "SimpleOrbit")):
                for sub in ("fmi2", "fmi3"):
                    f = d / sub / f"{native}.fmu"
                    row = [_python_instructions(kind, f, folder, paths=p) if f.is_file()
                           else "-" for p in ("one", "py")]
                    row.append(_python_instructions(kind, f, folder, env=old_env)
                               if old_env and f.is_file() else "-")
                    pf = prev_dir / sub / f"{native}.fmu" if prev_dir is not None else None
                    row.append(_python_instructions(kind, pf, folder)
                               if pf is not None and pf.is_file() else "-")
                    print(f"  {sub + '/' + native:22s} {row[0]:>10s} {row[1]:>10s} "
                          f"{row[2]:>10s} {row[3]:>10s}", flush=True)
    for line in verdicts:
        print(f"target (issue 15): {line}")
    print("one call: FmuSlave.do_step crossing into C once (fmu_step.c: every set, doStep, "
          "every get) through the built-in function of the extension _oc_fmu_step; ctypes: "
          "the same plans through ctypes (the fallback); Python: FmuSlave's Python path "
          "(one_call_step = False: one ctypes call each), timed alternately with it in one process")
    print("raw 3 / raw 1: the same FMI calls without FmuSlave's logic, as the Python path "
          "makes them (3 ctypes calls) / as one oc_fmu_step call; C loop: the same calls "
          "from C (the FMU's own code); instr/step: callgrind, C loop")
    if args.old_rev:
        print(f"old path: FmuSlave of {args.old_rev} on the same FMUs, timed in this run")
    if prev_dir is None:
        print("(previous): last session's native figures (another run, load about 9, outputs "
              "evaluated twice per step)")
    else:
        print(f"previous: the FMUs in {prev_dir}, timed in this run")
    return 0


if __name__ == "__main__":
    sys.exit(main())
