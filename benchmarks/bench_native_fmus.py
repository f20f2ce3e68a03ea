"""Native (C) FMUs against their pythonfmu exports: one co-simulation step through FmuSlave.

    python benchmarks/bench_native_fmus.py [--fmu-dir build/fmus] [-n 2000]

A step is what the master does per communication step: the inputs pushed (setReal of every
input element), doStep, the outputs pulled (getReal of every output element). Targets
(issue 15): Perturbation on 15 links <= 10 us (pythonfmu: about 250 us), Simple Orbit
<= 5 us. The FMUs are those of ``python fmus/build.py`` (native ``SimpleOrbit`` /
``Perturbation``, pythonfmu ``SimpleOrbitPy`` / ``PerturbationPy``); each pythonfmu FMU is
timed in its own process (a pythonfmu FMU imports its slave module into the host Python).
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

def _time_step(kind: str, path: str, n: int) -> float:
    import numpy as np
    from scipy.spatial.transform import Rotation

    from onorbit_cosim.cosim.fmu import FmuSlave

    if kind == "pert":
        from onorbit_cosim.fmu_build.perturbation import MAX_LINKS, scenario_parameters

        params = scenario_parameters(
            {"model": str(ROOT / "models" / "humanoid" / "humanoid.urdf")}, MAX_LINKS, "b")
        s = FmuSlave("bench", path=path, **params)
        s.setup_experiment(0.0)
        s.enter_initialization_mode()
        q = np.tile([0.0, 0.0, 0.0, 1.0], MAX_LINKS)
        q[: 4 * L] = Rotation.random(L, random_state=1).as_quat().ravel()
        rho = np.zeros(3 * MAX_LINKS)
        rho[: 3 * L] = np.random.default_rng(1).normal(size=3 * L)
        s.set_start_values({"position": [4.1e6, -5.2e6, 2.7e6], "link_com_position": rho,
                            "link_quaternion": q})
        s.exit_initialization_mode()

        def step(t):
            s.u["link_com_position"][0] += 1e-6  # a changed input, as in a run
            s.do_step(t, 1e-3)
    else:
        s = FmuSlave("bench", path=path, a_km=6878.0, e=0.001)
        s.setup_experiment(0.0)
        s.enter_initialization_mode()
        s.exit_initialization_mode()

        def step(t):
            s.do_step(t, 1e-3)

    k = 0  # communication points k * 1 ms, continuous (the FMUs check the step's start)
    for _ in range(50):
        step(k * 1e-3)
        k += 1
    best = float("inf")
    for _ in range(5):
        t0 = time.process_time()  # CPU time: waiting for a busy machine's cores not counted
        for _ in range(n):
            step(k * 1e-3)
            k += 1
        best = min(best, (time.process_time() - t0) / n)
    s.terminate()
    return best * 1e6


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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--fmu-dir", default=str(ROOT / "build" / "fmus"))
    ap.add_argument("-n", type=int, default=2000, help="steps per repetition (best of 5)")
    ap.add_argument("--one", nargs=2, metavar=("KIND", "PATH"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.one:
        print(json.dumps(_time_step(args.one[0], args.one[1], args.n)))
        return 0
    d = Path(args.fmu_dir)
    print(f"a bare ctypes call (libc labs), the floor of any FMI call from Python: "
          f"{_ctypes_call_us():.2f} us (0.1-0.2 us on an idle machine; scale the rest by it)")
    print("set + doStep + get through FmuSlave, one communication step (us of process CPU "
          "time, best of 5)")
    print(f"  {'FMU':34s} {'native C':>10s} {'pythonfmu':>10s} {'target':>8s}")
    for kind, native, py, target in (("pert", "Perturbation", "PerturbationPy", 10.0),
                                     ("orbit", "SimpleOrbit", "SimpleOrbitPy", 5.0)):
        for sub in ("fmi2", "fmi3"):
            row = []
            for name in (native, py):
                f = d / sub / f"{name}.fmu"
                if not f.is_file():
                    row.append("not built")
                    continue
                n = args.n if name == native else max(args.n // 20, 50)
                out = subprocess.run([sys.executable, __file__, "--one", kind, str(f), "-n",
                                      str(n)], capture_output=True, text=True, cwd=ROOT)
                row.append(f"{json.loads(out.stdout):.1f}" if out.returncode == 0
                           else f"failed ({out.stderr.strip().splitlines()[-1][:40]})")
            what = f"{sub}/{native}" + (f" ({L} links of 32)" if kind == "pert" else "")
            print(f"  {what:34s} {row[0]:>10s} {row[1]:>10s} {target:8.1f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
