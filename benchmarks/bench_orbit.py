"""Cost of one orbit step, in microseconds: the three Python orbit slaves and their FMUs.

    .venv/bin/python benchmarks/bench_orbit.py [--no-fmu] [--fmu-dir build/fmus]

Python slaves: ``do_step`` (all 25 outputs written). Bare models: ``SimpleOrbit.state``,
``Sgp4Propagator.state`` (5 SGP4 calls for the finite differences), ``CustomPath.state``,
``solve_kepler`` on a scalar, ``lvlh_kinematics``. FMUs (built into a temporary folder
with ``build_fmu`` unless ``--fmu-dir`` holds ``fmi2/<Name>.fmu``/``fmi3/<Name>.fmu``):
one fmpy ``doStep`` plus ``getReal``/``getFloat64`` of every output, each FMU timed in its
own subprocess (a pythonfmu FMU runs inside the importing process). Figures only.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import timeit
from pathlib import Path

import numpy as np

from onorbit_cosim.orbit.custom_path import CustomPath
from onorbit_cosim.orbit.elements import kepler_propagate
from onorbit_cosim.orbit.frames import lvlh_kinematics
from onorbit_cosim.orbit.kepler import solve_kepler
from onorbit_cosim.orbit.sgp4_adaptor import Sgp4Propagator
from onorbit_cosim.orbit.simple_orbit import SimpleOrbit
from onorbit_cosim.orbit.slave import (
    ISS_TLE_LINE1,
    ISS_TLE_LINE2,
    CustomPathSlave,
    Sgp4OrbitSlave,
    SimpleOrbitSlave,
)

H = 0.001  # s, a 1 kHz communication step


def waypoint_rows():
    r0, v0 = np.array([6778e3, 0.0, 0.0]), np.array([0.0, 4.8e3, 6.0e3])
    return np.array([np.r_[t, *kepler_propagate(r0, v0, t)] for t in np.arange(0, 5401, 60.0)])


def waypoint_json():
    return json.dumps([{"t": r[0], "position": list(r[1:4]), "velocity": list(r[4:7])}
                       for r in waypoint_rows()])


def per_call_us(fn, number=2000, repeat=5):
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def bench_slave(slave):
    slave.setup_experiment(0.0, 5000.0)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    t = [10.0]

    def step():
        slave.do_step(t[0], H)
        t[0] += H

    return per_call_us(step)


_FMU_TIMER = r"""
import json, sys, timeit, shutil
import numpy as np
from fmpy import read_model_description, extract
path, params = sys.argv[1], json.loads(sys.argv[2])
md = read_model_description(path)
fmi3 = md.fmiVersion.startswith("3")
unzip = extract(path)
vr = {v.name: v.valueReference for v in md.modelVariables}
outs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
if fmi3:
    from fmpy.fmi3 import FMU3Slave as Slave
else:
    from fmpy.fmi2 import FMU2Slave as Slave
fmu = Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName="bench")
fmu.instantiate()
def setp(name, value):
    if isinstance(value, str):
        (fmu.setString if not fmi3 else fmu.setString)([vr[name]], [value])
    else:
        (fmu.setFloat64 if fmi3 else fmu.setReal)([vr[name]], [float(value)])
if fmi3:
    fmu.enterInitializationMode(startTime=0.0)
    for k, v in params.items(): setp(k, v)
else:
    for k, v in params.items(): setp(k, v)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
fmu.exitInitializationMode()
get = fmu.getFloat64 if fmi3 else fmu.getReal
t = [10.0]
def step():
    fmu.doStep(t[0], 0.001)
    get(outs)
    t[0] += 0.001
n = 2000
print(min(timeit.repeat(step, number=n, repeat=5)) / n * 1e6)
fmu.terminate(); fmu.freeInstance()
shutil.rmtree(unzip, ignore_errors=True)
"""


def bench_fmu(path: Path, params: dict) -> float | str:
    proc = subprocess.run([sys.executable, "-c", _FMU_TIMER, str(path), json.dumps(params)],
                          capture_output=True, text=True, timeout=600)
    if proc.returncode != 0:
        return "failed: " + proc.stderr.strip().splitlines()[-1] if proc.stderr else "failed"
    return float(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-fmu", action="store_true", help="skip the FMUs")
    ap.add_argument("--fmu-dir", type=Path, default=None,
                    help="folder with fmi2/ and fmi3/ orbit FMUs (default: build them)")
    args = ap.parse_args()

    print("bare models (one evaluation at a time, us)")
    orbit = SimpleOrbit(6778e3, 5e-4, np.radians(51.6), 0.1, 0.2, 0.3)
    prop = Sgp4Propagator(ISS_TLE_LINE1, ISS_TLE_LINE2)
    path = CustomPath(waypoint_rows())
    s = orbit.state(100.0)
    rows = [
        ("solve_kepler (scalar, e = 5e-4)", lambda: solve_kepler(1.234, 5e-4)),
        ("SimpleOrbit.state", lambda: orbit.state(100.0)),
        ("Sgp4Propagator.state (5 SGP4 calls)", lambda: prop.state(100.0)),
        ("Sgp4Propagator.position_velocity", lambda: prop.position_velocity(100.0)),
        ("CustomPath.state (quintic, 91 waypoints)", lambda: path.state(100.0)),
        ("lvlh_kinematics", lambda: lvlh_kinematics(s.r, s.v, s.a, s.jerk)),
    ]
    for label, fn in rows:
        print(f"  {label:45s} {per_call_us(fn):8.1f}")

    print("Python slaves, do_step incl. all outputs (us)")
    slaves = {
        "simple_orbit": SimpleOrbitSlave("o"),
        "sgp4_orbit": Sgp4OrbitSlave("o"),
        "custom_path": CustomPathSlave("o", waypoints=waypoint_rows()),
    }
    for name, sl in slaves.items():
        print(f"  {name:45s} {bench_slave(sl):8.1f}")

    if args.no_fmu:
        return
    params = {"SimpleOrbit": {}, "Sgp4Orbit": {}, "CustomPath": {"waypoints": waypoint_json()}}
    classes = {"SimpleOrbit": "SimpleOrbitSlave", "Sgp4Orbit": "Sgp4OrbitSlave",
               "CustomPath": "CustomPathSlave"}
    with tempfile.TemporaryDirectory() as tmp:
        fmu_dir = args.fmu_dir
        if fmu_dir is None:
            from onorbit_cosim.cosim.fmu_export import build_fmu

            fmu_dir = Path(tmp)
            for name, cls in classes.items():
                for ver, sub in (("2.0", "fmi2"), ("3.0", "fmi3")):
                    build_fmu(f"onorbit_cosim.orbit.slave:{cls}", fmu_dir / sub, name,
                              fmi_version=ver)
        print("FMUs through fmpy: doStep + get all 25 outputs (us)")
        for name in classes:
            for sub in ("fmi2", "fmi3"):
                f = fmu_dir / sub / f"{name}.fmu"
                if not f.exists():
                    print(f"  {sub}/{name}: not built")
                    continue
                res = bench_fmu(f, params[name])
                text = f"{res:8.1f}" if isinstance(res, float) else res
                print(f"  {sub + '/' + name:45s} {text}")


if __name__ == "__main__":
    main()
