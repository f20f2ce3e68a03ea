"""Cost of one co-simulation step of an FMU: set inputs + doStep + get outputs, in µs.

    python benchmarks/bench_fmu.py [--steps N]

Compares, on the C test FMU ``Dahlquist`` and on the pythonfmu FMU ``PyGain`` (y = k u)
(FMI 2.0 and 3.0, built by ``fmus/build.py``):

- ``FmuSlave``: ``u[...] = v; do_step(t, h)``; outputs land in ``y`` (our hot path);
- ``fmpy``: fmpy's own ``setReal``/``doStep``/``getReal`` (``setFloat64``... for FMI 3)
  calls, the way a script using fmpy directly would do it.

Prints a table; no assertion (timings depend on the machine).
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "cosim"))  # the ExactDecay slave module

from onorbit_cosim.cosim.fmu import FmuSlave  # noqa: E402


def _build():
    spec = importlib.util.spec_from_file_location("onorbit_fmus_build", ROOT / "fmus" / "build.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["onorbit_fmus_build"] = mod
    spec.loader.exec_module(mod)
    out = ROOT / "build" / "fmus"
    for name in ("Dahlquist", "PyGain"):
        mod.build_all(out, only=name, verbose=True)
    return lambda name, v: mod.fmu_path(name, v, out)


def bench_slave(path: Path, n: int, params: dict) -> float:
    s = FmuSlave("bench", path, **params)
    s.setup_experiment(0.0, None)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    u = s.u["u"]
    h = 1e-6
    do_step = s.do_step
    t0 = time.perf_counter()
    for i in range(n):
        u[0] = 0.0
        do_step(i * h, h)
    dt = time.perf_counter() - t0
    s.terminate()
    s.free()
    return dt / n * 1e6


def bench_fmpy(path: Path, n: int, v: str, output: str) -> float:
    from fmpy import extract, read_model_description

    md = read_model_description(str(path))
    vr = {x.name: x.valueReference for x in md.modelVariables}
    kw = dict(guid=md.guid, unzipDirectory=extract(str(path)),
              modelIdentifier=md.coSimulation.modelIdentifier, instanceName="raw")
    h = 1e-6
    if v == "2.0":
        from fmpy.fmi2 import FMU2Slave

        fmu = FMU2Slave(**kw)
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        set_, get_ = fmu.setReal, fmu.getReal
    else:
        from fmpy.fmi3 import FMU3Slave

        fmu = FMU3Slave(**kw)
        fmu.instantiate()
        fmu.enterInitializationMode(startTime=0.0)
        fmu.exitInitializationMode()  # eventModeUsed = false: now in Step Mode (FMI 3.0 4.2)
        set_, get_ = fmu.setFloat64, fmu.getFloat64
    vin, vout = [vr["u"]], [vr[output]]
    t0 = time.perf_counter()
    for i in range(n):
        set_(vin, [0.0])
        fmu.doStep(i * h, h)
        get_(vout)
    dt = time.perf_counter() - t0
    fmu.terminate()
    return dt / n * 1e6


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=50_000)
    args = ap.parse_args(argv)
    path = _build()
    rows = []
    for name, kind, params, out in (("Dahlquist", "C", {"k": -1.0}, "x"),
                                    ("PyGain", "pythonfmu", {}, "y")):
        n = args.steps if kind == "C" else max(args.steps // 10, 1000)
        for v in ("2.0", "3.0"):
            p = path(name, v)
            rows.append((f"{name} ({kind}, FMI {v})", bench_slave(p, n, params),
                         bench_fmpy(p, n, v, out), n))
    print(f"{'FMU':34s} {'FmuSlave µs/step':>17s} {'fmpy µs/step':>13s} {'steps':>8s}")
    for label, ours, raw, n in rows:
        print(f"{label:34s} {ours:17.2f} {raw:13.2f} {n:8d}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
