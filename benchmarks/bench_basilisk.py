"""The same free-floating arm in Basilisk and in onorbit-cosim: cost and agreement.

A hub (100 kg) carries a serial chain of N revolute links (issue "1 kHz loop", target 2:
ours <= 1.0x Basilisk's cost per simulated second at N = 2 and 6; target 3: ours grows
linearly in N). One definition of the chain (:func:`chain`: masses, CoM offsets, inertias,
joint positions and axes, deterministic) is written both as a URDF for our
``dart_multibody`` slave and as a Basilisk ``Spacecraft`` hub with a
``spinningBodyNDOFStateEffector``. Both integrate with RK4 at 10 ms, no gravity, from rest,
under the same constant joint torques ``tau_i = 0.01 (-1)^i N m`` for ``--stop`` seconds
(default 10 s). Printed per N:

- cost per simulated second of each (least CPU time of ``--repeat`` interleaved runs, default
  3, of this process over the run loop only,
  ``time.process_time``: the machine is shared, and CPU time does not count the time the
  process waits for a core; Basilisk's ``ExecuteSimulation``, our ``Master.run`` with a
  ``constant`` torque slave and the multibody slave, recording off), and the ratio
  ours / Basilisk; the load average before and after;
- the same run of ours with the torques as the robot's fixed inputs (``start`` values, no
  torque slave: one slave for the master instead of two), which shows the master's share
  (not the target's figure, which is the two-slave run);
- where our time goes (``--split``, default on), per 10 ms step: the multibody slave's
  ``do_step`` alone, of which the C driver's RK4 step (multibody/dart_direct.py: DART's
  ``setForces``, 4 x ``setPositions``, ``setVelocities``, ``computeForwardDynamics`` and
  the accelerations, and the generated stage arithmetic, one C call), the generalised
  force ``J^T w`` and the compiled output function (per-link kinematics and the stacked CoM
  Jacobian, ``6(N+1) x (6+N)``, so O(N^2)), both in the same C call, and the rest of
  ``do_step`` (Python); for reference DART's
  calls of the step through dartpy (numpy <-> Eigen conversions included), what the slave
  paid before the driver; the master (and the torque slave) is ``ours - slave``;
- the final base (hub) attitude of each as a rotation vector, and the angle between them
  (they should agree to the order of the RK4 error at 10 ms, far below 1e-6 rad).

Frames: Basilisk's hub frame B and spinning-body frames S_i (``r_SP_P``: joint origin in the
parent frame, ``sHat_S``: axis, ``r_ScS_S``: CoM offset, ``ISPntSc_S``: inertia about the
CoM; ``dcm_S0P`` identity here) are the URDF's base link frame and the link frames of its
joints; our ``base_quaternion`` maps base -> F_g, Basilisk's ``sigma_BN`` maps N -> B (an
MRP), compared as rotations base -> inertial.

Needs the optional extra ``bench`` (``pip install -e '.[bench]'``: the ``bsk`` package).
Shared machines vary by up to 2x within an hour: compare only figures of one run.
No assertion: this script only prints figures.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from bench_multibody import dart_rk4_calls  # this folder: the scripts' sys.path[0]

try:
    from bench_multibody import driver_step
except ImportError:  # (an older tree, for before/after tables)
    driver_step = None

TAU = 0.01  # N m, joint torque magnitude
DT = 0.01  # s, integration and communication step of both


@dataclass(frozen=True)
class LinkSpec:
    mass: float  # kg
    com: tuple[float, float, float]  # m, CoM in the link (joint) frame
    inertia: tuple[float, float, float]  # kg m^2, principal moments about the CoM, link axes
    joint_xyz: tuple[float, float, float]  # m, joint origin in the parent frame
    axis: tuple[float, float, float]  # joint axis in the link frame


HUB_MASS = 100.0
HUB_COM = (0.02, -0.01, 0.03)
HUB_INERTIA = (10.0, 12.0, 14.0)


def chain(n: int) -> list[LinkSpec]:
    """N links of 0.5 m, alternating z and y axes, masses 5 kg down to 2.5 kg."""
    out = []
    for i in range(n):
        m = 5.0 - 2.5 * i / max(n - 1, 1)
        out.append(LinkSpec(
            mass=m, com=(0.25, 0.01 * (-1) ** i, 0.0),
            inertia=(0.02 * m, 0.11 * m, 0.12 * m),
            joint_xyz=(1.0, 0.0, 0.2) if i == 0 else (0.5, 0.0, 0.0),
            axis=(0.0, 0.0, 1.0) if i % 2 == 0 else (0.0, 1.0, 0.0)))
    return out


def torques(n: int) -> list[float]:
    return [TAU * (-1) ** i for i in range(n)]


def urdf(links: list[LinkSpec]) -> str:
    def v(a):
        return " ".join(repr(float(x)) for x in a)

    def inertial(m, com, I):
        return (f'<inertial><origin xyz="{v(com)}" rpy="0 0 0"/><mass value="{m!r}"/>'
                f'<inertia ixx="{I[0]!r}" iyy="{I[1]!r}" izz="{I[2]!r}" ixy="0" ixz="0" '
                'iyz="0"/></inertial>')

    out = ['<robot name="bench_chain">',
           f'<link name="hub">{inertial(HUB_MASS, HUB_COM, HUB_INERTIA)}</link>']
    parent = "hub"
    for i, lk in enumerate(links):
        out.append(f'<link name="link{i}">{inertial(lk.mass, lk.com, lk.inertia)}</link>')
        out.append(f'<joint name="j{i}" type="continuous"><parent link="{parent}"/>'
                   f'<child link="link{i}"/><origin xyz="{v(lk.joint_xyz)}" rpy="0 0 0"/>'
                   f'<axis xyz="{v(lk.axis)}"/></joint>')
        parent = f"link{i}"
    out.append("</robot>")
    return "\n".join(out)


def run_basilisk(links: list[LinkSpec], stop: float) -> tuple[float, np.ndarray]:
    """(CPU seconds of ExecuteSimulation, final hub rotation vector base -> inertial)."""
    from Basilisk.architecture import messaging
    from Basilisk.simulation import spacecraft
    from Basilisk.simulation import spinningBodyNDOFStateEffector as sb
    from Basilisk.utilities import RigidBodyKinematics as rbk
    from Basilisk.utilities import SimulationBaseClass, macros

    sim = SimulationBaseClass.SimBaseClass()
    proc = sim.CreateNewProcess("dyn")
    proc.addTask(sim.CreateNewTask("task", macros.sec2nano(DT)))
    sc = spacecraft.Spacecraft()
    sc.ModelTag = "hub"
    sc.hub.mHub = HUB_MASS
    sc.hub.r_BcB_B = [[c] for c in HUB_COM]
    sc.hub.IHubPntBc_B = np.diag(HUB_INERTIA).tolist()
    sc.hub.sigma_BNInit = [[0.0], [0.0], [0.0]]
    sc.hub.omega_BN_BInit = [[0.0], [0.0], [0.0]]
    arm = sb.SpinningBodyNDOFStateEffector()
    arm.ModelTag = "arm"
    for lk in links:
        b = sb.SpinningBody()
        b.setMass(lk.mass)
        b.setISPntSc_S(np.diag(lk.inertia).tolist())
        b.setDCM_S0P(np.eye(3).tolist())
        b.setR_ScS_S([[c] for c in lk.com])
        b.setR_SP_P([[c] for c in lk.joint_xyz])
        b.setSHat_S([[c] for c in lk.axis])
        b.setThetaInit(0.0)
        b.setThetaDotInit(0.0)
        b.setK(0.0)
        b.setC(0.0)
        arm.addSpinningBody(b)
    sc.addStateEffector(arm)
    payload = messaging.ArrayMotorTorqueMsgPayload()
    payload.motorTorque = torques(len(links))
    msg = messaging.ArrayMotorTorqueMsg().write(payload)
    arm.motorTorqueInMsg.subscribeTo(msg)
    sim.AddModelToTask("task", sc)
    sim.AddModelToTask("task", arm)
    sim.InitializeSimulation()
    sim.ConfigureStopTime(macros.sec2nano(stop))
    t0 = time.process_time()
    sim.ExecuteSimulation()
    wall = time.process_time() - t0
    sigma = np.asarray(sc.scStateOutMsg.read().sigma_BN, float)
    dcm_BN = np.asarray(rbk.MRP2C(sigma))  # N components -> B components
    from scipy.spatial.transform import Rotation

    return wall, Rotation.from_matrix(dcm_BN.T).as_rotvec()  # B -> N


def run_ours(links: list[LinkSpec], stop: float, folder: Path,
             torque_slave: bool = True) -> tuple[float, np.ndarray]:
    """(CPU seconds of Master.run, final base rotation vector base -> F_g). The torques
    come from a ``constant`` slave, or (``torque_slave`` false) are the robot's fixed
    ``joint_torque`` input."""
    from scipy.spatial.transform import Rotation

    from onorbit_cosim.scenario import prepare

    model = folder / f"chain{len(links)}.urdf"
    model.write_text(urdf(links))
    n = len(links)
    start = {"link_force": [0.0] * (3 * (n + 1)), "link_torque": [0.0] * (3 * (n + 1)),
             "base_force": [0.0] * 3, "base_torque": [0.0] * 3}
    slaves = {"robot": {"type": "dart_multibody", "step": DT,
                        "parameters": {"model": str(model), "integrator": "rk4",
                                       "internal_step": DT},
                        "start": start}}
    if torque_slave:
        slaves["tau"] = {"type": "constant", "step": DT,
                         "parameters": {"value": torques(n), "unit": "N m"}}
    else:
        start["joint_torque"] = torques(n)
    scenario = {
        "name": f"bench-chain-{n}",
        "slaves": slaves,
        "connections": ["tau.y -> robot.joint_torque"] if torque_slave else [],
        # inputs held over a step (extrapolation 0), as Basilisk reads its messages (a
        # zero-order hold); the scenario files' default, first-order extrapolation, would
        # give the same torques here (constant) through the master's general loop
        "master": {"algorithm": "gauss-seidel", "step": DT, "stop_time": stop,
                   "extrapolation": 0},
    }
    _, master = prepare(scenario)
    master.initialize()
    t0 = time.process_time()
    master.run(None)
    wall = time.process_time() - t0
    quat = np.array(master.slaves["robot"].y["base_quaternion"], float)
    master.terminate()
    return wall, Rotation.from_quat(quat).as_rotvec()


def _cpu_per_call(f, calls: int = 100, rounds: int = 15) -> float:
    """Least CPU seconds per call of ``f`` over ``rounds`` runs of ``calls`` calls."""
    best = float("inf")
    for _ in range(rounds):
        t0 = time.process_time()
        for _ in range(calls):
            f()
        best = min(best, (time.process_time() - t0) / calls)
    return best


def split_ours(links: list[LinkSpec], folder: Path, rounds: int = 25,
               calls: int = 100) -> dict[str, float]:
    """CPU seconds per 10 ms step of the multibody slave's parts (same model and torques as
    :func:`run_ours`; least of several interleaved rounds, so comparable across N)."""
    from onorbit_cosim.multibody.slave import DartSlave

    model = folder / f"chain{len(links)}.urdf"
    model.write_text(urdf(links))
    s = DartSlave("robot", model=str(model), integrator="rk4", internal_step=DT)
    s.setup_experiment(0.0, None)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    s.u["joint_torque"][:] = torques(len(links))
    s.do_step(0.0, DT)
    s.do_step(0.0, DT)
    parts = {"slave": lambda: s.do_step(0.0, DT),
             # DART's own calls of one RK4 step through dartpy, each stage on a changed state
             "dart": dart_rk4_calls(s.skeletons[:1])}
    driver = driver_step(s) if driver_step is not None else None
    if driver is not None:
        parts["driver"] = driver
    b = s._bodies[0]
    if getattr(s, "_fast_c", False):  # the generalised force and outputs in the driver too
        d, taus = s._integrator.plan(s._skels).direct, s._taus
        parts["driver_all"] = lambda: d.step_forces(taus)
    else:
        parts["force"] = lambda: s._generalised_force(b, s.u)
        if b.fast is not None:
            parts["outputs"] = b.fast
    # the parts interleaved round by round, the least per part (a burst of load on the
    # shared machine then spoils one round of every part, not every round of one)
    best = dict.fromkeys(parts, float("inf"))
    for _ in range(rounds):
        for k, f in parts.items():
            best[k] = min(best[k], _cpu_per_call(f, calls, 1))
    out = {"slave": best["slave"], "dart": best["dart"],
           "driver": best.get("driver", float("nan"))}
    if "driver_all" in best:
        out["force_out"] = best["driver_all"] - out["driver"]
    else:
        out["force_out"] = best["force"] + best.get("outputs", float("nan"))
    return out


def angle_between(a: np.ndarray, b: np.ndarray) -> float:
    from scipy.spatial.transform import Rotation

    return float((Rotation.from_rotvec(a).inv() * Rotation.from_rotvec(b)).magnitude())


def main() -> int:
    import os

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stop", type=float, default=10.0, help="simulated seconds")
    ap.add_argument("--sizes", type=int, nargs="*", default=[2, 6, 12, 24])
    ap.add_argument("--no-split", action="store_true", help="skip the per-part split")
    ap.add_argument("--repeat", type=int, default=3,
                    help="runs of each, interleaved; the least CPU time counts")
    args = ap.parse_args()
    try:
        import Basilisk  # noqa: F401
    except ImportError:
        print("Basilisk is not installed: pip install -e '.[bench]' (the bsk package)")
        return 0
    load0 = os.getloadavg()
    rows, splits = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.sizes:
            links = chain(n)
            run_ours(links, 0.1, Path(tmp))  # warm-up: compiled functions into the cache
            # least CPU time of --repeat interleaved runs of each (a shared machine's
            # other processes only ever add time)
            w_b = w_o = w_1 = float("inf")
            for _ in range(args.repeat):
                w, rv_b = run_basilisk(links, args.stop)
                w_b = min(w_b, w)
                w, rv_o = run_ours(links, args.stop, Path(tmp))
                w_o = min(w_o, w)
                w, rv_1 = run_ours(links, args.stop, Path(tmp), torque_slave=False)
                w_1 = min(w_1, w)
            if angle_between(rv_1, rv_o) != 0.0:
                print(f"N = {n}: the run without the torque slave ends elsewhere "
                      f"({angle_between(rv_1, rv_o):.1e} rad)")
            rows.append((n, w_o / args.stop, w_b / args.stop, angle_between(rv_o, rv_b),
                         np.linalg.norm(rv_b), w_1 / args.stop))
            if not args.no_split:
                splits[n] = split_ours(links, Path(tmp))
    load1 = os.getloadavg()
    print(f"hub + N-link arm, RK4 at {DT * 1e3:.0f} ms, {args.stop:g} s simulated, "
          "constant joint torques; CPU time of this process (process_time); load average "
          f"{load0[0]:.2f} before, {load1[0]:.2f} after (2-core machine: above 2 the cores "
          "are shared)")
    print(f"{'N':>3} {'ours ms/s':>10} {'Basilisk ms/s':>14} {'ratio':>7} "
          f"{'base rotation rad':>18} {'difference rad':>15} {'ours, 1 slave':>14} "
          f"{'ratio':>6}")
    for n, o, b, d, mag, o1 in rows:
        print(f"{n:>3} {1e3 * o:>10.2f} {1e3 * b:>14.2f} {o / b:>7.2f} {mag:>18.6e} "
              f"{d:>15.2e} {1e3 * o1:>14.2f} {o1 / b:>6.2f}")
    if splits:
        print("\nwhere our time goes, us per 10 ms step (parts timed alone, least of 25 "
              "interleaved rounds; master = ours - slave, with the torque slave)")
        print(f"{'N':>3} {'Basilisk':>9} {'ours':>8} {'master':>8} {'slave':>8} "
              f"{'driver':>8} {'J^Tw+out':>8} {'Python':>8} {'(dartpy)':>9}")
        for n, o, b, *_ in rows:
            sp = {k: 1e6 * v for k, v in splits[n].items()}
            ours, bsk = 1e6 * o * DT, 1e6 * b * DT
            rest = sp["slave"] - sp["driver"] - sp["force_out"]
            print(f"{n:>3} {bsk:>9.1f} {ours:>8.1f} {ours - sp['slave']:>8.1f} "
                  f"{sp['slave']:>8.1f} {sp['driver']:>8.1f} {sp['force_out']:>8.1f} "
                  f"{rest:>8.1f} {sp['dart']:>9.1f}")
        print("(driver: DART's functions of the RK4 step and the generated stage arithmetic "
              "in one C call; J^Tw+out: the generalised force and the compiled output "
              "function, in the same C call; Python: the rest of do_step; dartpy: DART's "
              "calls of the step through dartpy, for reference)")
    tol = 1e-6  # rad: far above the RK4 error at 10 ms over 10 s, far below any model error
    for n, o, b, d, *_ in rows:
        if n in (2, 6):
            print(f"target 2, N = {n}: ours / Basilisk = {o / b:.2f} (<= 1.0: "
                  f"{'holds' if o <= b else 'does not hold'}); final base attitudes differ "
                  f"by {d:.1e} rad (<= {tol:g}: {'holds' if d <= tol else 'does not hold'})")
    if len(rows) >= 2:
        ns = np.array([r[0] for r in rows], float)
        cost = np.array([r[1] for r in rows])
        slope = np.polyfit(np.log(ns), np.log(cost), 1)[0]
        # the cost added per link between consecutive sizes: constant if the growth is
        # linear (the log-log exponent alone is < 1 for any fixed overhead)
        per_link = np.diff(cost) / np.diff(ns)
        print(f"target 3: cost ~ N^{slope:.2f} over N = {[r[0] for r in rows]} "
              f"(linear: exponent <= 1.0 {'holds' if slope <= 1.05 else 'does not hold'}); "
              "added cost per link between sizes "
              + ", ".join(f"{1e3 * c:.2f}" for c in per_link) + " ms/s"
              + (f" (last / first {per_link[-1] / per_link[0]:.2f}: 1 for linear growth)"
                 if len(per_link) >= 2 and per_link[0] > 0 else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
