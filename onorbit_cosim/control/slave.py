"""Controller and planner slaves (paper Fig. 6: path planning -> Cartesian controller).

ControllerSlave (``task_space_controller``)
-------------------------------------------
One law of Table 1 (:mod:`onorbit_cosim.control.laws`) for the 6-D pose of one frame of a
URDF model, compiled once (cached) and evaluated in one C call per step.
Frames: F_g (multibody world, axes parallel to ECI). Per-link ports in the model's link order.

==================  =========  ======  ========  ===============================================
name                direction  size    unit      meaning
==================  =========  ======  ========  ===============================================
base_position       input      3       m         base link frame origin, F_g
base_quaternion     input      4       1         base -> F_g, [x, y, z, w]
base_velocity       input      3       m/s       velocity of the base origin, F_g
base_omega          input      3       rad/s     base angular velocity, F_g axes
q                   input      n       rad       joint positions (m for a prismatic joint)
qd                  input      n       rad/s     joint velocities
pose_desired        input      7       m, 1      desired frame position (F_g) and quaternion
                                                 [x, y, z, w] (frame -> F_g)
twist_desired       input      6       m/s,      desired [v; omega] of the frame, F_g
                                       rad/s
accel_desired       input      6       m/s^2,    desired [a; omegadot], F_g
                                       rad/s^2
link_force          input      3L      N         environment force at each link CoM, F_g
link_torque         input      3L      N m       environment torque on each link, F_g
joint_torque        output     n       N m       joint torques (zero on passive joints)
task_error          output     6       m, rad    [x_d - x; log(R_d R^T)], F_g
task_error_rate     output     6       m/s,      [v_d - v; omega_d - omega], F_g
                                       rad/s
==================  =========  ======  ========  ===============================================

The outputs depend directly on every input (``output(t)`` recomputes them); ``step``
evaluates the law at the start of the step and holds the torque over it (zero-order hold).
For other FMI hosts, ``onorbit-cosim fmu build controller`` compiles the same law into a
native FMU with these ports (:mod:`onorbit_cosim.fmu_build.controller`; same torques, bit
for bit).

PlannerSlave (``cartesian_planner``)
------------------------------------
Quintic minimum-jerk pose trajectories (:mod:`onorbit_cosim.control.planner`), re-planned
whenever ``pose_goal`` moves by more than ``replan_tol_m`` / ``replan_tol_rad``.

==================  =========  ======  ========  ===============================================
pose_goal           input      7       m, 1      goal pose (F_g), [x, y, z, qx, qy, qz, qw]
pose_current        input      7       m, 1      measured frame pose: start of the first plan
                                                 (if ``pose_start`` is empty) and of re-plans
                                                 when ``replan_from = "measured"``
pose_desired        output     7       m, 1      desired pose
twist_desired       output     6       m/s,      desired [v; omega], F_g
                                       rad/s
accel_desired       output     6       m/s^2,    desired [a; omegadot], F_g
                                       rad/s^2
==================  =========  ======  ========  ===============================================

Each step evaluates the closed form in one compiled call (the Python closed form without a C
compiler: the same numbers). A re-plan starts at the current desired pose, twist and acceleration
(``replan_from = "desired"``, continuous reference; one compiled call too, the numbers of
``PoseTrajectory.plan``) or, as in the paper's Fig. 6, at the measured pose ``pose_current``
from rest (``"measured"``).

Tests against independent truths:

- Pinocchio:
  ``tests/control/test_controller_slave.py::test_torques_match_pinocchio_formulas``
- the quintic's closed form:
  ``tests/control/test_planner.py::test_planner_slave_replans_when_the_goal_moves``
"""

from __future__ import annotations

import bisect
import ctypes
import functools
import math

import numpy as np
from scipy.spatial.transform import Rotation

from onorbit_cosim.control import fastcall
from onorbit_cosim.control.controller import (
    Gains,
    Mismatch,
    TaskSpaceController,
    resolve_actuated,
)
from onorbit_cosim.control.laws import law_number
from onorbit_cosim.control.planner import PoseTrajectory, evaluate_function, plan_function
from onorbit_cosim.cosim.slave import (
    IDENTITY_POSE,
    POSE_UNIT,
    FeedthroughSlave,
    Param,
    Port,
    Slave,
    SlaveError,
)
from onorbit_cosim.model.urdf import load_model_parameter
from onorbit_cosim.rotations import (
    quat_angle,
    quat_from_matrix,
    quat_from_rotvec,
    quat_mul,
    quat_normalized,
    quat_to_matrix,
    rotvec_from_unit_quat,
)


def _opt_array(slave: Slave, key: str, sizes: tuple[int, ...]):
    """An optional array parameter: empty -> None; else 1 value or one of ``sizes``."""
    a = np.asarray(slave.p[key], dtype=float).ravel()
    if a.size == 0:
        return None
    if a.size != 1 and a.size not in sizes:
        raise SlaveError(f"slave {slave.name!r}: parameter {key!r} needs 1 or "
                         f"{' or '.join(str(s) for s in sizes)} numbers, got {a.size}")
    return a if a.size > 1 else float(a[0])


def _raw_call(f):
    """The compiled function ``f`` (:class:`~onorbit_cosim.symbolic.codegen.
    CompiledFunction`) as a callable without arguments that returns the generated code's
    status (0: success), for the per-step path of the controller and the planner: the
    C-level caller of :mod:`onorbit_cosim.control.fastcall` (ctypes' own call costs several
    microseconds more once the other slaves of a run have evicted it from the caches), else
    the ctypes function bound to its ready arguments (without the Python frame of
    ``CompiledFunction.__call__``); without a compiler (CasADi's virtual machine) ``f``'s
    own evaluation. The same machine code on the same buffers in every case. Valid across
    ``f.bind`` (the argument arrays stay, their entries change)."""
    if f.info.get("compiled"):
        fast = fastcall.caller(f)
        return fast if fast is not None else functools.partial(f._fn, *f._args)
    return f._call_sx


def _contiguous_inputs(slave: Slave) -> np.ndarray:
    """Make every (float64) input port of ``slave`` a view of one new contiguous buffer, in
    port order, keeping the values; returns the buffer. For ``enter_initialization_mode``
    (before the master binds to the input arrays)."""
    ins = slave.inputs()
    buf = np.zeros(sum(p.size for p in ins))
    k = 0
    for p in ins:
        view = buf[k:k + p.size]
        view[:] = slave.u[p.name]
        slave.u[p.name] = view
        k += p.size
    return buf


class ControllerSlave(Slave):
    """Task-space controller (paper Table 1, laws 1-4): pose task of one arm frame.

    See the module docstring for the port table.
    """

    type_name = "task_space_controller"
    can_get_set_state = False
    parameters = (
        Param("model", "", "", "URDF file of the robot (the controller's model)"),
        Param("frame", "", "", "task frame (named frame or link) at the end of the arm"),
        Param("law", "acceleration", "",
              "1 velocity | 2 acceleration_premultiplied | 3 acceleration | 4 force"),
        Param("actuated", "all", "", "'all' joints or only the 'arm' chain to the frame",
              choices=("all", "arm")),
        Param("kp", [], "", "task stiffness, 1 or 6 values (default Table 4)", kind="array"),
        Param("kd", [], "", "damping: 6 values (laws 2-4) or n_m joint values (law 1); "
              "default Table 4", kind="array"),
        Param("kps", [], "", "null-space stiffness K_ps (1 or n_m values; default "
              "control.controller.NULL_SPACE_GAINS)", kind="array"),
        Param("kds", [], "", "null-space damping K_ds (1 or n_m values; default as kps)",
              kind="array"),
        Param("alpha", 1.0, "", "law 1 null-space weight (errata: +alpha)"),
        Param("q_s", [], "rad", "null-space joint target (n or n_m values; default: the "
              "initial q)", kind="array"),
        Param("lambda_max", 0.05, "", "maximum damping of the pseudo-inverse"),
        Param("w0", 0.01, "", "manipulability below which damping starts (0: off)"),
        Param("mass_scale", 1.0, "", "model mismatch: controller masses x this"),
        Param("inertia_scale", 1.0, "", "model mismatch: controller inertias x this"),
        Param("mismatch_std", 0.0, "", "model mismatch: per-link lognormal std of mass and "
              "inertia"),
        Param("mismatch_seed", 0, "", "model mismatch: random seed"),
    )

    #: parameter -> (smallest allowed value, whether it is allowed itself, why)
    _LOWER_BOUNDS = {
        "kp": (0.0, True, "a negative stiffness drives the task error away (unstable)"),
        "kd": (0.0, True, "a negative damping feeds energy in (unstable)"),
        "kps": (0.0, True, "a negative null-space stiffness is unstable"),
        "kds": (0.0, True, "a negative null-space damping is unstable"),
        "lambda_max": (0.0, True, "a damping factor is >= 0"),
        "w0": (0.0, True, "a manipulability threshold is >= 0"),
        "mass_scale": (0.0, False, "masses must stay positive"),
        "inertia_scale": (0.0, False, "inertias must stay positive definite"),
        "mismatch_std": (0.0, True, "a standard deviation is >= 0"),
    }

    def __init__(self, name: str = "slave", **params):
        super().__init__(name, **params)
        self._tree = None  # the model's KinematicTree, loaded on first use

    def set_parameters(self, values) -> None:
        """As :meth:`Slave.set_parameters`, and refuses gains and model-mismatch factors
        the laws cannot use (negative gains, ``mass_scale <= 0``, ...)."""
        super().set_parameters(values)
        if "model" in values:
            self._tree = None
        for key in values:
            if key not in self._LOWER_BOUNDS:
                continue
            lo, inclusive, why = self._LOWER_BOUNDS[key]
            a = np.asarray(self.p[key], dtype=float).ravel()
            bad = a[(a < lo) if inclusive else (a <= lo)]
            if bad.size:
                raise SlaveError(
                    f"parameter '{self.name}.{key}': {bad[0]!r} is not allowed; it must be "
                    f"{'>=' if inclusive else '>'} {lo:g} ({why})"
                )

    def _setup(self):
        if self._tree is None:
            self._tree = load_model_parameter(self, "model", SlaveError)
        return self._tree

    def ports(self) -> list[Port]:
        tree = self._setup()
        n, L = tree.n_dof, tree.n_links
        state = ("base_position", "base_quaternion", "base_velocity", "base_omega", "q", "qd",
                 "pose_desired", "twist_desired", "accel_desired", "link_force", "link_torque")
        return [
            Port("base_position", "input", 3, "m", "base link frame origin", frame="F_g"),
            Port("base_quaternion", "input", 4, "1", "base -> F_g, [x,y,z,w]",
                 start=[0, 0, 0, 1], frame="F_g"),
            Port("base_velocity", "input", 3, "m/s", "base origin velocity", frame="F_g"),
            Port("base_omega", "input", 3, "rad/s", "base angular velocity", frame="F_g"),
            Port("q", "input", n, "rad", "joint positions"),
            Port("qd", "input", n, "rad/s", "joint velocities"),
            Port("pose_desired", "input", 7, POSE_UNIT, "desired position and quaternion [x,y,z,w]",
                 start=IDENTITY_POSE, frame="F_g"),
            Port("twist_desired", "input", 6, "m/s, rad/s", "desired [v; omega]", frame="F_g"),
            Port("accel_desired", "input", 6, "m/s^2, rad/s^2", "desired [a; omegadot]",
                 frame="F_g"),
            Port("link_force", "input", 3 * L, "N", "force at each link CoM", frame="F_g"),
            Port("link_torque", "input", 3 * L, "N m", "torque on each link", frame="F_g"),
            Port("joint_torque", "output", n, "N m", "joint torques", depends_on=state),
            Port("task_error", "output", 6, "m, rad", "[x_d - x; log(R_d R^T)]",
                 depends_on=state, frame="F_g"),
            Port("task_error_rate", "output", 6, "m/s, rad/s", "[v_d - v; omega_d - omega]",
                 depends_on=state, frame="F_g"),
        ]

    def initialize(self, t0: float) -> None:
        tree = self._setup()
        name = self.name
        frame = self.p["frame"]
        if frame not in tree.frames and frame not in tree.link_names:
            raise SlaveError(f"slave {name!r}: parameter 'frame': model {self.p['model']!r} has "
                             f"no frame or link {frame!r}; frames are {sorted(tree.frames)}")
        try:
            law = law_number(self.p["law"])
        except ValueError as exc:
            raise SlaveError(f"slave {name!r}: parameter 'law': {exc}") from None
        act = resolve_actuated(tree, frame, self.p["actuated"])
        nm = len(act)
        try:
            gains = Gains(
                kp=_opt_array(self, "kp", (6,)),
                kd=_opt_array(self, "kd", (nm,) if law == 1 else (6,)),
                kps=_opt_array(self, "kps", (nm,)), kds=_opt_array(self, "kds", (nm,)),
                alpha=self.p["alpha"], lambda_max=self.p["lambda_max"], w0=self.p["w0"])
            mismatch = Mismatch(self.p["mass_scale"], self.p["inertia_scale"],
                                self.p["mismatch_std"], self.p["mismatch_seed"])
            self.ctrl = TaskSpaceController(tree, frame, law=law, actuated=act, gains=gains,
                                            mismatch=mismatch)
        except ValueError as exc:
            raise SlaveError(f"slave {name!r}: {exc}") from None
        qs = np.asarray(self.p["q_s"], float).ravel()
        try:
            self.ctrl.set_q_s(self.u["q"] if qs.size == 0 else qs)
        except ValueError as exc:
            raise SlaveError(f"slave {name!r}: parameter 'q_s': {exc}") from None

        # the generated code reads the input ports and writes the output ports in place
        self.ctrl.bind({k: self.u[k] for k in self.ctrl.inputs if k in self.u},
                       {k: self.y[k] for k in self.ctrl.outputs})
        self._quat_d = self.u["pose_desired"][3:7]
        # the law is a function of its input buffers alone (no time, no state): outputs for
        # the very inputs of the last evaluation are still in y. A Gauss-Seidel master asks
        # again after a step and at the end of the interval, often with unchanged inputs;
        # the bytes of the input ports (one contiguous buffer, see
        # enter_initialization_mode; not ==, which equates 0.0 and -0.0) and the version of
        # the controller's constant buffers (gains, q_s, inertial) decide: the comparison
        # and the call in one C call (control.fastcall; fastcall.Memo without it)
        law = self.ctrl.function
        memo = fastcall.caller(law, self._u_all)
        self._law = memo if memo is not None else fastcall.Memo(_raw_call(law), self._u_all)
        # the version the memo's outputs belong to, in C memory with what the master's
        # compiled ticks need to call the memo themselves (native_calls)
        self._native = fastcall.OcLaw(
            caller=id(memo) if memo is not None else None,
            version=ctypes.addressof(self.ctrl._version), seen=self.ctrl.version,
            quat=self._quat_d.ctypes.data, status=0)
        self.output(t0)

    def _refuse(self, status: int):
        """The error of an evaluation that failed (status -1) or had a zero desired
        quaternion; the next call evaluates again."""
        self._law.invalidate()
        if status < 0:
            return SlaveError(f"slave {self.name!r}: the generated control law returned an "
                              f"error")
        return SlaveError(f"slave {self.name!r}: input 'pose_desired' has a zero quaternion")

    def enter_initialization_mode(self) -> None:
        """As :meth:`Slave.enter_initialization_mode`, with every input port a view of one
        contiguous buffer, so that :meth:`output` compares all its inputs with those of
        the last evaluation in one call (the master copies into the views in place)."""
        super().enter_initialization_mode()
        self._u_all = _contiguous_inputs(self)

    def output(self, t: float) -> None:
        if self.ctrl.version != self._law_version:  # gains, q_s or the model changed
            self._law.invalidate()
            self._law_version = self.ctrl.version
        status = self._law()  # 1: evaluated, 0: the same inputs as the last time, -1: failed
        # (a zero desired quaternion gives NaN torques: refused once evaluated, by name)
        if status and (status < 0 or not any(self._quat_d.tolist())):
            raise self._refuse(status)

    # the master's calls go straight to output() (one Python call less per step)
    update_outputs = output

    @property
    def _law_version(self) -> int:
        return self._native.seen

    @_law_version.setter
    def _law_version(self, value: int) -> None:
        self._native.seen = value

    def native_calls(self):
        """:meth:`do_step` and :meth:`update_outputs` as the fast-call extension's
        ``law_step`` / ``law_update`` (control/fastcall.py: the memo's call, the version
        and desired-quaternion tests of :meth:`output`, in C), their continuations
        :meth:`_native_rest` / :meth:`_native_update_rest` for the rest (see
        :meth:`Slave.native_calls <onorbit_cosim.cosim.slave.Slave.native_calls>`);
        None without the extension or where a method is replaced on the instance."""
        fns = fastcall.native_law()
        if (fns is None or not self._native.caller or "do_step" in vars(self)
                or "update_outputs" in vars(self) or "output" in vars(self)):
            return None
        ctx = ctypes.addressof(self._native)
        return (fns[0], ctx, self._native_rest), (fns[1], ctx, self._native_update_rest)

    def _native_rest(self, t: float, h: float) -> bool:
        """After ``law_step`` returned -2: the controller's version changed (the Python
        step evaluates anew), or the law failed, or the desired quaternion is zero."""
        if self.ctrl.version != self._law_version:
            return self.do_step(t, h)
        raise self._refuse(self._native.status)

    def _native_update_rest(self, t: float) -> None:
        """:meth:`_native_rest` of ``law_update``."""
        if self.ctrl.version != self._law_version:
            return self.output(t)
        raise self._refuse(self._native.status)

    def do_step(self, t: float, h: float) -> bool:
        # output(t) written out (the 1 kHz path: one Python call less)
        if self.ctrl.version != self._law_version:
            self._law.invalidate()
            self._law_version = self.ctrl.version
        status = self._law()
        if status and (status < 0 or not any(self._quat_d.tolist())):
            raise self._refuse(status)
        return True

    def step(self, t: float, h: float) -> bool:
        self.output(t)
        return True


class PlannerSlave(Slave):
    """Quintic minimum-jerk Cartesian planner, re-planned when the goal moves (Fig. 6).

    See the module docstring for the port table.
    """

    type_name = "cartesian_planner"
    can_get_set_state = True
    parameters = (
        Param("duration", 10.2, "s", "duration of each (re)plan (Fig. 10: 10.2 s)"),
        Param("pose_start", [], POSE_UNIT, "start pose (7); empty: pose_current at t0",
              kind="array"),
        Param("replan_tol_m", 1e-6, "m", "goal position change that triggers a re-plan"),
        Param("replan_tol_rad", 1e-6, "rad", "goal rotation change that triggers a re-plan"),
        Param("replan_from", "desired", "", "start of a re-plan", choices=("desired", "measured")),
    )

    def ports(self) -> list[Port]:
        return [
            Port("pose_goal", "input", 7, POSE_UNIT, "goal pose [x,y,z,qx,qy,qz,qw]",
                 start=IDENTITY_POSE, frame="F_g"),
            Port("pose_current", "input", 7, POSE_UNIT, "measured pose of the task frame",
                 start=IDENTITY_POSE, frame="F_g"),
            Port("pose_desired", "output", 7, POSE_UNIT, "desired pose", start=IDENTITY_POSE,
                 frame="F_g"),
            Port("twist_desired", "output", 6, "m/s, rad/s", "desired [v; omega]", frame="F_g"),
            Port("accel_desired", "output", 6, "m/s^2, rad/s^2", "desired [a; omegadot]",
                 frame="F_g"),
        ]

    def initialize(self, t0: float) -> None:
        self._tout = np.full(1, math.nan)  # _t_out
        if not self.p["duration"] > 0:
            raise SlaveError(f"slave {self.name!r}: parameter 'duration' must be > 0 s, got "
                             f"{self.p['duration']}")
        start = np.asarray(self.p["pose_start"], float).ravel()
        if start.size not in (0, 7):
            raise SlaveError(f"slave {self.name!r}: parameter 'pose_start' needs 7 numbers "
                             f"(x, y, z, qx, qy, qz, qw), got {start.size}")
        if start.size == 0:
            start = self.u["pose_current"].copy()
        for key, val in (("pose_start/pose_current", start), ("pose_goal", self.u["pose_goal"])):
            if not np.linalg.norm(val[3:7]) > 0:
                raise SlaveError(f"slave {self.name!r}: {key} has a zero quaternion")
        # the closed form compiled (one C call per step, the same numbers), if a compiler is
        # there; it reads the plan's parameters and t and writes the three output ports
        self._fn = evaluate_function()
        self._call = None
        if self._fn is not None:
            self._fn.bind(outputs={"out": self._y_all})
            self._t_in, self._plan_in = self._fn.inputs["t"], self._fn.inputs["plan"]
            self._call = _raw_call(self._fn)
        self._goal_in = self.u["pose_goal"]
        # a re-plan compiled too (from the desired state, the case of every camera frame):
        # it reads the goal port and the start state and writes the plan straight into the
        # closed form's input; the PoseTrajectory is then made only when asked for (traj)
        self._plan_fn = plan_function() if self._fn is not None else None
        if self._plan_fn is not None:
            pf = self._plan_fn
            pf.bind({"goal": self._goal_in}, {"plan": self._plan_in})
            pf.inputs["consts"][:] = (float(self.p["duration"]), 3.0, 4.0, 5.0, -1.0)
            self._plan_t0, self._plan_start = pf.inputs["t0"], pf.inputs["start"]
            self._plan_check = pf.outputs["check"]
            self._plan_call = _raw_call(pf)
        # the 1 kHz call: the goal's bytes against those of the last re-plan check, t and
        # the closed form in one C call (control.fastcall; fastcall.Guard without it)
        self._step = None
        if self._fn is not None:
            self._step = (fastcall.guarded_caller(self._fn, self._goal_in, self._t_in)
                          or fastcall.Guard(self._call, self._goal_in, self._t_in))
        self.traj = PoseTrajectory.plan(t0, self.p["duration"], start, self.u["pose_goal"])
        self.n_plans = 1
        self._load_plan()
        self._write(t0)

    def _load_plan(self) -> None:
        if self._fn is not None:
            self._plan_in[:] = self.traj.parameters()

    def _goal_moved(self) -> bool:
        """Whether ``pose_goal`` moved from the plan's goal by more than ``replan_tol_m`` or
        ``replan_tol_rad`` (rotation angle of ``R_goal R_old^T``). An unchanged goal (the
        usual case between camera frames) is recognised by exact equality first."""
        g = self.u["pose_goal"].tolist()
        old = self._goal_list
        if g == old:
            return False
        dx, dy, dz = g[0] - old[0], g[1] - old[1], g[2] - old[2]
        if math.sqrt(dx * dx + dy * dy + dz * dz) > self.p["replan_tol_m"]:
            return True
        try:
            return quat_angle(g[3:7], old[3:7]) > self.p["replan_tol_rad"]
        except ValueError:
            raise SlaveError(f"slave {self.name!r}: input 'pose_goal' has a zero quaternion "
                             f"{g[3:7]} (expected [qx, qy, qz, qw] of a rotation)") from None

    def _maybe_replan(self, t: float) -> None:
        if not self._goal_moved():
            return
        if self.p["replan_from"] == "measured":
            self.traj = PoseTrajectory.plan(t, self.p["duration"], self.u["pose_current"],
                                            self.u["pose_goal"])
        else:
            if self._t_out == t and self._plan_fn is not None:
                # the outputs hold the desired state at t: the compiled plan from them
                self._plan_start[:] = self._y_all
                self._plan_t0[0] = t
                if self._plan_call():
                    raise SlaveError(f"slave {self.name!r}: the generated re-plan code "
                                     f"returned an error")
                n0, n1, sn = self._plan_check.tolist()
                # (a zero or non-finite quaternion, or a rotation below 1e-300, whose
                # branch the compiled plan leaves out: plan() below, which refuses or
                # takes it)
                if n0 > 0.0 and n1 > 0.0 and sn >= 1e-300 and math.isfinite(n0 + n1):
                    self._traj = None
                    self._goal_list = self._goal_in.tolist()
                    self.n_plans += 1
                    return
            if self._t_out == t:
                # the outputs hold the plan at t already (the compiled closed form and
                # evaluate_flat give the same numbers)
                f = self._y_all.tolist()
                pose, twist, acc = f[:7], f[7:13], f[13:]
            else:
                pose, twist, acc = self.traj.evaluate_lists(t)
            # (the goal as floats: plan() reads a list faster than numpy scalars)
            self.traj = PoseTrajectory.plan(t, self.p["duration"], pose,
                                            self._goal_in.tolist(), twist, acc)
        self.n_plans += 1
        self._load_plan()

    def _write(self, t: float) -> None:
        # pose_desired, twist_desired, accel_desired: one contiguous buffer, in port order
        self._t_out = t  # the time of the outputs
        if self._call is None:
            self._y_all[:] = self.traj.evaluate_flat(t)
        else:
            self._t_in[0] = t
            if self._call():
                raise SlaveError(f"slave {self.name!r}: the generated trajectory code "
                                 f"returned an error")

    def do_step(self, t: float, h: float) -> bool:
        # the 1 kHz path with _maybe_replan and _write written out (Python calls cost
        # more than their work here)
        t1 = t + h
        step = self._step
        if step is None:  # the Python closed form
            if self._goal_in.tolist() != self._goal_list:
                self._maybe_replan(t)
            self._t_out = t1
            self._y_all[:] = self.traj.evaluate_flat(t1)
            return True
        status = step(t1)  # 0: evaluated at t1; 2: the goal's bytes changed, not evaluated
        if status:
            if status == 2:
                # a new goal (between camera frames: the same bytes, nothing to check):
                # re-planned if it moved more than the tolerances (_goal_moved)
                self._maybe_replan(t)
                step.accept()
                status = step(t1)
            if status:
                raise SlaveError(f"slave {self.name!r}: the generated trajectory code "
                                 f"returned an error")
        self._t_out = t1
        return True

    def step(self, t: float, h: float) -> bool:
        return self.do_step(t, h)

    # the time of the outputs (None: not known) in a double that the master's compiled
    # ticks write (native_calls; NaN for None)
    @property
    def _t_out(self) -> float | None:
        v = self._tout[0]
        return None if v != v else float(v)

    @_t_out.setter
    def _t_out(self, value: float | None) -> None:
        self._tout[0] = math.nan if value is None else value

    def native_calls(self):
        """:meth:`do_step` as the fast-call extension's ``planner_step`` (the guarded
        closed form at ``t + h`` and the outputs' time, in C), :meth:`do_step` itself
        the continuation where it returns -2 (a new goal, a failure): see
        :meth:`Slave.native_calls <onorbit_cosim.cosim.slave.Slave.native_calls>`. None
        without the compiled closed form and the extension, or where a method is replaced
        on the instance."""
        fns = fastcall.native_law()
        if (fns is None or not isinstance(self._step, fastcall.module().Caller)
                or "do_step" in vars(self) or "step" in vars(self)):
            return None
        self._native = fastcall.OcPlanner(caller=id(self._step),
                                          t_out=self._tout.ctypes.data)
        return (fns[2], ctypes.addressof(self._native), self.do_step), None

    @property
    def traj(self) -> PoseTrajectory:
        """The current plan (made from the closed form's input after a compiled re-plan)."""
        if self._traj is None:
            self._traj = PoseTrajectory.from_parameters(self._plan_in, self._goal_list)
        return self._traj

    @traj.setter
    def traj(self, value: PoseTrajectory) -> None:
        self._traj = value
        self._goal_list = value.goal_list

    def get_state(self):
        # the plan (never changed once made), the plan count and the outputs
        return (self.traj, self.n_plans, {k: v.copy() for k, v in self.y.items()})

    def set_state(self, state) -> None:
        self.traj, self.n_plans, y = state
        for k, v in y.items():
            self.y[k][:] = v
        self._t_out = None  # (the time of the restored outputs is not known here)
        self._load_plan()
        if self._step is not None:
            self._step.invalidate()  # the goal is checked against the restored plan


# ------------------------------------------------------------------- joint trajectory
class JointTrajectorySlave(Slave):
    """Desired joint trajectory from a table (e.g. the ETS-VII manoeuvre of models.md).

    Parameters: ``times`` (N strictly increasing, s), ``positions`` (N x n table, one row
    per time, rad; a flat list of N*n numbers is read row by row), ``interpolation``:

    - ``linear``: piecewise-linear q(t); qd is the slope of the current segment (right
      derivative at every knot, the first included), qdd = 0 (the velocity jumps at the
      knots are not represented);
    - ``quintic`` (default): each segment is a rest-to-rest quintic blend,
      ``q = q_i + (q_{i+1} - q_i) s(tau)``, ``s = 10 tau^3 - 15 tau^4 + 6 tau^5``,
      ``tau = (t - t_i) / (t_{i+1} - t_i)``: the same knots, continuous q, qd and qdd, zero
      velocity and acceleration at every knot.

    Before the first and after the last time the trajectory holds its end value.

    ======  =========  ====  ========  ==============================
    port    direction  size  unit      meaning
    ======  =========  ====  ========  ==============================
    q_d     output     n     rad       desired joint coordinates
    qd_d    output     n     rad/s     desired joint velocities
    qdd_d   output     n     rad/s^2   desired joint accelerations
    ======  =========  ====  ========  ==============================

    Checked by ``tests/control/test_joint_trajectory.py`` (the interpolations against their
    closed forms and finite differences, the ETS-VII table against ``numpy.interp``).
    """

    type_name = "joint_trajectory"
    can_get_set_state = True
    parameters = (
        Param("times", [0.0], "s", "knot times, strictly increasing", kind="array"),
        Param("positions", [[0.0]], "rad", "N x n table of joint positions, one row per time",
              kind="array"),
        Param("interpolation", "quintic", "", "linear | quintic", kind="string",
              choices=("linear", "quintic")),
    )

    def _table(self):
        t = np.asarray(self.p["times"], dtype=float).reshape(-1)
        Q = np.asarray(self.p["positions"], dtype=float)
        N = t.size
        if N < 1:
            raise SlaveError(f"slave {self.name!r}: parameter 'times' is empty")
        if Q.ndim == 1:
            if Q.size % N:
                raise SlaveError(f"slave {self.name!r}: parameter 'positions' has {Q.size} "
                                 f"numbers, not a multiple of the {N} times")
            Q = Q.reshape(N, -1)
        if Q.ndim != 2 or Q.shape[0] != N:
            raise SlaveError(f"slave {self.name!r}: parameter 'positions' must have one row "
                             f"per time ({N} rows), got shape {Q.shape}")
        if N > 1 and not np.all(np.diff(t) > 0.0):
            raise SlaveError(f"slave {self.name!r}: parameter 'times' must be strictly "
                             "increasing")
        return t, Q

    def ports(self) -> list[Port]:
        n = self._table()[1].shape[1]
        return [
            Port("q_d", "output", n, "rad", "desired joint coordinates", frame="joint"),
            Port("qd_d", "output", n, "rad/s", "desired joint velocities", frame="joint"),
            Port("qdd_d", "output", n, "rad/s^2", "desired joint accelerations",
                 frame="joint"),
        ]

    def initialize(self, t0: float) -> None:
        self._t, self._Q = self._table()
        self._write(t0)

    def evaluate(self, t: float):
        """``(q, qd, qdd)`` at time ``t``."""
        tk, Q = self._t, self._Q
        n = Q.shape[1]
        # before the first knot the trajectory holds; at the first knot itself it is on
        # segment 0 (linear: that segment's slope, the right derivative as at every knot)
        if tk.size == 1 or t < tk[0]:
            return Q[0].copy(), np.zeros(n), np.zeros(n)
        if t >= tk[-1]:
            return Q[-1].copy(), np.zeros(n), np.zeros(n)
        i = int(np.searchsorted(tk, t, side="right")) - 1
        T = tk[i + 1] - tk[i]
        dq = Q[i + 1] - Q[i]
        tau = (t - tk[i]) / T
        if self.p["interpolation"] == "linear":
            return Q[i] + dq * tau, dq / T, np.zeros(n)
        s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
        sd = 30.0 * tau**2 * (1.0 - tau) ** 2 / T
        sdd = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / T**2
        return Q[i] + dq * s, dq * sd, dq * sdd

    def _write(self, t):
        q, qd, qdd = self.evaluate(t)
        self.y["q_d"][:] = q
        self.y["qd_d"][:] = qd
        self.y["qdd_d"][:] = qdd

    def step(self, t: float, h: float):
        self._write(t + h)
        return True


# ------------------------------------------------------- waypoints and tracking error
class WaypointTrajectorySlave(Slave):
    """Rest-to-rest minimum-jerk pose segments through waypoints (Scenario 2, paper Section
    5.2, Fig. 10: a reaching trajectory through an initial, an intermediate and a final pose).

    A pose trajectory through ``N >= 2`` waypoints ``(t_i, P_i)``: segment ``i`` is the
    rest-to-rest minimum-jerk pose trajectory of :class:`onorbit_cosim.control.planner.
    PoseTrajectory` from ``P_i`` at ``t_i`` to ``P_{i+1}`` at ``t_{i+1}``: position
    ``x_i + (x_{i+1} - x_i) s(tau)``, ``s = 10 tau^3 - 15 tau^4 + 6 tau^5`` (Flash & Hogan
    1985), attitude ``exp(s(tau) [phi_i]x) R_i`` with ``phi_i = log(R_{i+1} R_i^T)`` (one fixed
    axis per segment, F_g). Velocity and acceleration are continuous (zero at every waypoint:
    the hand comes to rest at the intermediate pose, as a point-to-point reaching motion
    does). Before ``t_0`` and after ``t_{N-1}`` the pose is held.

    ==================  =========  ====  ==========  ============================================
    port                direction  size  unit        meaning
    ==================  =========  ====  ==========  ============================================
    pose_desired        output     7     m, 1        desired position (F_g) and quaternion
                                                     [x, y, z, w] (frame -> F_g)
    twist_desired       output     6     m/s, rad/s  desired [v; omega], F_g
    accel_desired       output     6     m/s^2,      desired [a; omegadot], F_g
                                         rad/s^2
    ==================  =========  ====  ==========  ============================================

    The outputs are the same ports as the ``cartesian_planner``'s, so the two are
    interchangeable in a scenario.

    Checked by ``tests/scenarios/test_humanoid_controllers.py`` (against the planner's
    independent quintic segments and finite differences).
    """

    type_name = "waypoint_trajectory"
    can_get_set_state = True
    parameters = (
        Param("times", [0.0, 1.0], "s", "waypoint times t_0 < t_1 < ... (N >= 2)",
              kind="array"),
        Param("poses", [IDENTITY_POSE, IDENTITY_POSE], POSE_UNIT,
              "N x 7 waypoint poses, one row per time: x, y, z (F_g, m), qx, qy, qz, qw "
              "(frame -> F_g)", kind="array"),
    )

    def _table(self) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(self.p["times"], dtype=float).ravel()
        P = np.asarray(self.p["poses"], dtype=float)
        if t.size < 2:
            raise SlaveError(f"slave {self.name!r}: parameter 'times' needs at least 2 "
                             f"waypoint times, got {t.size}")
        if not np.all(np.diff(t) > 0.0):
            raise SlaveError(f"slave {self.name!r}: parameter 'times' must be strictly "
                             f"increasing, got {t.tolist()}")
        if P.ndim == 1 and P.size == 7 * t.size:
            P = P.reshape(t.size, 7)
        if P.shape != (t.size, 7):
            raise SlaveError(f"slave {self.name!r}: parameter 'poses' must be {t.size} rows "
                             f"(one per time) of 7 numbers [x, y, z, qx, qy, qz, qw], got "
                             f"shape {P.shape}")
        norms = np.linalg.norm(P[:, 3:7], axis=1)
        if not np.all(norms > 0.0):
            i = int(np.argmin(norms))
            raise SlaveError(f"slave {self.name!r}: parameter 'poses', row {i}: zero "
                             f"quaternion")
        P = P.copy()
        P[:, 3:7] /= norms[:, None]
        return t, P

    def ports(self) -> list[Port]:
        return [
            Port("pose_desired", "output", 7, POSE_UNIT, "desired position and quaternion "
                 "[x,y,z,w] frame -> F_g", start=IDENTITY_POSE, frame="F_g"),
            Port("twist_desired", "output", 6, "m/s, rad/s", "desired [v; omega]",
                 frame="F_g"),
            Port("accel_desired", "output", 6, "m/s^2, rad/s^2", "desired [a; omegadot]",
                 frame="F_g"),
        ]

    def initialize(self, t0: float) -> None:
        self._t, P = self._table()
        self._x = P[:, 0:3]
        self._quat = P[:, 3:7]
        # rotation vector of each segment, phi_i = log(R_{i+1} R_i^T) (F_g)
        self._phi = np.array([
            (Rotation.from_quat(P[i + 1, 3:7]) * Rotation.from_quat(P[i, 3:7]).inv())
            .as_rotvec() for i in range(self._t.size - 1)])
        # the same tables as Python lists for evaluate()
        self._tl = self._t.tolist()
        self._xl = self._x.tolist()
        self._ql = self._quat.tolist()
        self._dxl = np.diff(self._x, axis=0).tolist()
        self._phil = self._phi.tolist()
        self._write(t0)

    def evaluate(self, t: float):
        """``(pose (7), twist (6), accel (6))`` at time ``t`` (F_g), as arrays."""
        return tuple(np.array(v) for v in self.evaluate_lists(t))

    def evaluate_lists(self, t: float) -> tuple[list, list, list]:
        """:meth:`evaluate` as lists of floats.

        Closed form of :class:`~onorbit_cosim.control.planner.PoseTrajectory` for a
        rest-to-rest segment (the rotation keeps its axis, so ``omega = sdot phi_i`` and
        ``omegadot = sddot phi_i`` exactly), on Python floats (this runs every step)."""
        tk = self._tl
        if t <= tk[0] or t >= tk[-1]:
            k = 0 if t <= tk[0] else len(tk) - 1
            return self._xl[k] + self._ql[k], [0.0] * 6, [0.0] * 6
        i = bisect.bisect_right(tk, t) - 1
        T = tk[i + 1] - tk[i]
        tau = (t - tk[i]) / T
        s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
        sd = 30.0 * tau**2 * (1.0 - tau) ** 2 / T
        sdd = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / T**2
        x0, dx, phi = self._xl[i], self._dxl[i], self._phil[i]
        pose = [x0[j] + s * dx[j] for j in range(3)]
        pose += quat_mul(quat_from_rotvec([s * c for c in phi]), self._ql[i])
        return (pose, [sd * c for c in dx] + [sd * c for c in phi],
                [sdd * c for c in dx] + [sdd * c for c in phi])

    def _write(self, t: float) -> None:
        pose, twist, acc = self.evaluate_lists(t)
        # pose_desired, twist_desired, accel_desired: one contiguous buffer, in port order
        self._y_all[:] = pose + twist + acc

    def step(self, t: float, h: float) -> bool:
        self._write(t + h)
        return True


class TrackingErrorSlave(FeedthroughSlave):
    """Position and orientation error between a desired and a measured pose.

    The tracking error of the paper's Fig. 12, ``p_d(t) - p(t)``, computed from the desired
    and the measured pose only (not from the controller's own model), as scalars that a
    scenario's ``metrics:`` can reduce (rms / mean / max).

    =======================  =========  ====  ====  ==============================================
    port                     direction  size  unit  meaning
    =======================  =========  ====  ====  ==============================================
    pose_desired             input      7     m, 1  desired pose [x, y, z, qx, qy, qz, qw] (F_g)
    pose_measured            input      7     m, 1  measured pose of the task frame (F_g)
    position_error           output     3     m     x_d - x (F_g)
    position_error_norm      output     1     m     |x_d - x|
    orientation_error        output     3     rad   log(R_d R^T), rotation vector (F_g)
    orientation_error_norm   output     1     rad   angle of R_d R^T
    =======================  =========  ====  ====  ==============================================

    Direct feedthrough, no state: ``output(t)`` and ``step`` evaluate the current inputs.

    Checked by ``tests/scenarios/test_humanoid_controllers.py`` (against scipy
    ``Rotation``).
    """

    type_name = "tracking_error"
    can_get_set_state = True
    parameters = ()

    def ports(self) -> list[Port]:
        deps = ("pose_desired", "pose_measured")
        return [
            Port("pose_desired", "input", 7, POSE_UNIT, "desired pose [x,y,z,qx,qy,qz,qw]",
                 start=IDENTITY_POSE, frame="F_g"),
            Port("pose_measured", "input", 7, POSE_UNIT, "measured pose [x,y,z,qx,qy,qz,qw]",
                 start=IDENTITY_POSE, frame="F_g"),
            Port("position_error", "output", 3, "m", "x_d - x", depends_on=deps,
                 frame="F_g"),
            Port("position_error_norm", "output", 1, "m", "|x_d - x|", depends_on=deps),
            Port("orientation_error", "output", 3, "rad", "log(R_d R^T) (rotation vector)",
                 depends_on=deps, frame="F_g"),
            Port("orientation_error_norm", "output", 1, "rad", "angle of R_d R^T",
                 depends_on=deps),
        ]

    def compute(self) -> None:
        d, m = self.u["pose_desired"].tolist(), self.u["pose_measured"].tolist()
        try:
            qd, qm = quat_normalized(d[3:7]), quat_normalized(m[3:7])
        except ValueError:
            key = "pose_desired" if not any(d[3:7]) else "pose_measured"
            raise SlaveError(f"slave {self.name!r}: input {key!r} has a zero or non-finite "
                             f"quaternion") from None
        e0, e1, e2 = d[0] - m[0], d[1] - m[1], d[2] - m[2]
        # R_d R_m^T = R(q_d conj(q_m)); its log has the angle in [0, pi]
        r0, r1, r2 = rotvec_from_unit_quat(quat_mul(qd, (-qm[0], -qm[1], -qm[2], qm[3])))
        # the four output ports are one contiguous buffer, in port order
        self._y_all[:] = (e0, e1, e2, math.sqrt(e0 * e0 + e1 * e1 + e2 * e2),
                          r0, r1, r2, math.sqrt(r0 * r0 + r1 * r1 + r2 * r2))


# ------------------------------------------------------------------------- IndirectServo
def _kinematics_function(tree, frame: str, arm: list[int]):
    """Compiled (cached) function config -> (J_m (6 x n_arm, [v; omega] rows, F_g, base
    fixed), position (3), R (3x3, frame -> F_g), diag of the joint inertia matrix (n))."""
    import casadi as ca

    from onorbit_cosim.symbolic.codegen import compiled_function
    from onorbit_cosim.symbolic.dynamics import SymbolicModel
    from onorbit_cosim.symbolic.functions import model_fingerprint

    def build():
        m = SymbolicModel(tree)
        J = m.frame_jacobian(frame)
        _, R, rho = m.frame_pose(frame)
        M = m.composite_rigid_body_inertia()
        n = tree.n_dof
        diag = ca.vertcat(*[M[6 + i, 6 + i] for i in range(n)])
        return ca.Function("pbvs_kinematics", [m.sym.config],
                           [ca.densify(J[:, [6 + i for i in arm]]), m.sym.r_b + rho,
                            ca.densify(R), ca.densify(diag)],
                           ["config"], ["J_m", "pos", "R", "M_diag"], {"cse": True})

    key = {"model": model_fingerprint(tree), "frame": frame, "arm": arm,
           "what": "pbvs_kinematics"}
    return compiled_function("pbvs_kinematics", build, key, verbose=False,
                             sources=(__file__,))


_INDIRECT_INPUTS = ("base_position", "base_quaternion", "q", "qd", "pose_desired",
                    "twist_desired")


class IndirectServo(Slave):
    """Indirect PBVS (the paper's baseline [39]): velocity command -> joint PD torques.

    A kinematic velocity-command law that ignores the dynamics, realised through a
    joint-velocity tracking loop (Section 5.3, scenario ``humanoid-visual-servoing-indirect``).

    A classical position-based visual servo commands a velocity and leaves its execution to
    the robot's joint servos ([39]; Chaumette & Hutchinson's "kinematic" PBVS)::

        v_r     = [pdot_d + lambda (x_d - x);  omega_d + lambda log(R_d R^T)]   (F_g)
        qdot_r  = J_m^+ v_r        (damped least squares, J_m the fixed-base Jacobian of the
                                    hand frame: the base is assumed not to move)
        q_r     = integral of qdot_r
        tau_i   = k_v,i (qdot_r,i - qdot_i) + k_p,i (q_r,i - q_i)     (decoupled joint PD)

    with the same planned trajectory ``(x_d, R_d, pdot_d, omega_d)`` as the direct laws. No
    model enters the law except the kinematics: the joint PD gains are set per joint from a
    bandwidth ``omega_v`` and the joint's own inertia at the start, ``k_v,i = 2 zeta
    omega_v I_i``, ``k_p,i = omega_v^2 I_i`` (``I_i`` the diagonal of the fixed-base joint
    inertia matrix at t0), as a drive is tuned; coupling, Coriolis terms, the base reaction
    and the environment wrenches are ignored. The joints outside the hand's arm are held at
    their initial angles by the same PD.

    Port table:

    ==================  =========  ====  ========  ==========================================
    name                direction  size  unit      meaning
    ==================  =========  ====  ========  ==========================================
    base_position       input      3     m         robot base origin, F_g
    base_quaternion     input      4     1         robot base -> F_g, [x, y, z, w]
    q                   input      n     rad       joint positions
    qd                  input      n     rad/s     joint velocities
    pose_desired        input      7     m, 1      desired hand pose (planner), F_g
    twist_desired       input      6     m/s,      desired [v; omega] of the hand, F_g
                                         rad/s
    joint_torque        output     n     N m       joint PD torques
    qd_ref              output     n     rad/s     joint velocity command qdot_r
    task_error          output     6     m, rad    [x_d - x; log(R_d R^T)], F_g
    ==================  =========  ====  ========  ==========================================

    Like the direct controller slave, the outputs depend directly on the inputs
    (``output(t)`` recomputes them, so the torque of the state at ``t`` is applied over
    ``[t, t + h]``, zero-order hold); ``step`` integrates ``q_r`` with the command of ``t``.

    Checked by ``tests/scenarios/test_visual_servoing.py`` (the task error against scipy
    ``Rotation``, the velocity command against the finite-difference Jacobian of the numpy
    forward kinematics, and the closed loop reaching the handrail).
    """

    type_name = "indirect_pbvs"
    can_get_set_state = True
    parameters = (
        Param("model", "", "", "URDF of the robot (kinematics only)"),
        Param("frame", "left_grasp", "", "hand task frame"),
        Param("gain", 1.0, "1/s", "task-space proportional gain lambda of the velocity "
              "command"),
        Param("bandwidth", 30.0, "rad/s", "joint velocity-loop bandwidth omega_v"),
        Param("damping_ratio", 1.0, "1", "joint loop damping ratio zeta"),
        Param("dls_lambda", 0.01, "m", "damping of the least-squares inverse of J_m"),
    )

    def __init__(self, name: str = "slave", **params):
        super().__init__(name, **params)
        self._tree_cache = None  # the model's KinematicTree, loaded on first use

    def _tree(self):
        if self._tree_cache is None:
            from onorbit_cosim.model.urdf import load_model_parameter

            self._tree_cache = load_model_parameter(self, "model", SlaveError)
        return self._tree_cache

    def ports(self) -> list[Port]:
        n = self._tree().n_dof
        return [
            Port("base_position", "input", 3, "m", "robot base origin", frame="F_g"),
            Port("base_quaternion", "input", 4, "1", "robot base -> F_g, [x,y,z,w]",
                 start=(0.0, 0.0, 0.0, 1.0), frame="F_g"),
            Port("q", "input", n, "rad", "joint positions", frame="joint"),
            Port("qd", "input", n, "rad/s", "joint velocities", frame="joint"),
            Port("pose_desired", "input", 7, POSE_UNIT, "desired hand pose (planner)",
                 start=IDENTITY_POSE, frame="F_g"),
            Port("twist_desired", "input", 6, "m/s, rad/s", "desired [v; omega]",
                 frame="F_g"),
            Port("joint_torque", "output", n, "N m", "joint PD torques", frame="joint",
                 depends_on=_INDIRECT_INPUTS),
            Port("qd_ref", "output", n, "rad/s", "joint velocity command", frame="joint",
                 depends_on=_INDIRECT_INPUTS),
            Port("task_error", "output", 6, "m, rad", "[x_d - x; log(R_d R^T)]",
                 frame="F_g", depends_on=_INDIRECT_INPUTS),
        ]

    def initialize(self, t0: float) -> None:
        tree = self._tree()
        p = self.p
        frame = p["frame"]
        if frame not in tree.frames and frame not in tree.link_names:
            raise SlaveError(f"slave {self.name!r}: parameter 'frame': model has no frame "
                             f"{frame!r}; frames are {sorted(tree.frames)}")
        for key in ("gain", "bandwidth", "damping_ratio"):
            if not p[key] > 0:
                raise SlaveError(f"slave {self.name!r}: parameter {key!r} must be > 0, got "
                                 f"{p[key]!r}")
        if not p["dls_lambda"] >= 0:
            raise SlaveError(f"slave {self.name!r}: parameter 'dls_lambda' must be >= 0")
        link = tree.frames[frame].link if frame in tree.frames else tree.link_index(frame)
        self._arm = sorted(tree.chain_q_indices(link))
        self._kin = _kinematics_function(tree, frame, self._arm)
        # config = [base_position, base_quaternion, q]: the first input ports, in this
        # order, of the contiguous input buffer (enter_initialization_mode)
        n = tree.n_dof
        self._kin.bind({"config": self._u_all[:7 + n]})
        self._config = self._kin.inputs["config"]
        self._inputs_key = None
        self._kin_call = _raw_call(self._kin)
        self._kin()
        inertia = self._kin.outputs["M_diag"].copy()
        w, z = p["bandwidth"], p["damping_ratio"]
        self._kv = 2.0 * z * w * inertia
        self._kp = w * w * inertia
        self._q_ref = np.array(self.u["q"], dtype=float)
        self._d2_eye = p["dls_lambda"] ** 2 * np.eye(6)  # d2 I of the damped inverse
        self._evaluate()

    def enter_initialization_mode(self) -> None:
        """As :meth:`Slave.enter_initialization_mode`, with every input port a view of one
        contiguous buffer: its first 7 + n values are the kinematics' configuration, and
        unchanged inputs are told by one comparison (see :meth:`_evaluate`)."""
        super().enter_initialization_mode()
        self._u_all = _contiguous_inputs(self)

    def _evaluate(self) -> None:
        """Velocity command and PD torque from the current inputs and q_ref. The velocity
        command and the task error depend on the inputs alone: with the inputs of the last
        evaluation (the master's refresh after the step, which changed q_ref only) only the
        torque is computed again."""
        key = self._u_all.tobytes()
        if key == self._inputs_key:
            self._torque()
            return
        if self._kin_call():
            raise SlaveError(f"slave {self.name!r}: the generated kinematics returned an "
                             f"error")
        out = self._kin.outputs
        J = out["J_m"].reshape(len(self._arm), 6).T  # column-major buffer
        x = out["pos"]
        R = out["R"].reshape(3, 3).T
        pd = self.u["pose_desired"]
        qd = pd[3:7]
        q = qd.tolist()
        n = math.sqrt(qd.dot(qd))  # quat_to_matrix's norm (np.linalg.norm's arithmetic)
        if not (math.isfinite(q[0] + q[1] + q[2] + q[3]) and n >= 1e-9):
            quat_to_matrix(qd)  # raises, naming the problem
        # quat_to_matrix(q) on Python floats (the same operations: the same numbers)
        qx, qy, qz, qw = q[0] / n, q[1] / n, q[2] / n, q[3] / n
        Rd = np.array([
            [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
            [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
            [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)]])
        # [x_d - x; rotation_log(R_d R^T)] (rotation_log's arithmetic, one array made)
        p0, p1, p2 = (pd[:3] - x).tolist()
        e = np.array((p0, p1, p2, *rotvec_from_unit_quat(quat_from_matrix(Rd @ R.T))))
        lam = self.p["gain"]
        v_r = self.u["twist_desired"] + lam * e
        qd_arm = J.T @ np.linalg.solve(J @ J.T + self._d2_eye, v_r)
        qd_ref = self.y["qd_ref"]
        qd_ref[:] = 0.0
        qd_ref[self._arm] = qd_arm
        self.y["task_error"][:] = e
        self._torque()
        self._inputs_key = key

    def _torque(self) -> None:
        self.y["joint_torque"][:] = (self._kv * (self.y["qd_ref"] - self.u["qd"])
                                     + self._kp * (self._q_ref - self.u["q"]))

    def output(self, t: float) -> None:
        self._evaluate()

    def step(self, t: float, h: float) -> bool:
        # the command of t (zero-order hold) drives the joint reference over the step
        self._evaluate()
        self._q_ref += h * self.y["qd_ref"]
        return True

    def get_state(self):
        return (self._q_ref.copy(), {k: v.copy() for k, v in self.y.items()})

    def set_state(self, state) -> None:
        q_ref, y = state
        self._q_ref[:] = q_ref
        for k, v in y.items():
            self.y[k][:] = v
        self._inputs_key = None  # the outputs are the saved ones now
