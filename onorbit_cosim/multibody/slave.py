"""Multibody slaves: the free-floating DART robot (``dart_multibody``) and the base attitude
relative to LVLH (``base_attitude_lvlh``, Scenario 1).

Frames (docs/architecture.md): the world frame F_g has its origin on the reference orbit point
and axes parallel to ECI; it does not rotate, so the only apparent force in it is the
differential gravity, which arrives as link wrenches from the perturbation slave. World
gravity is zero. Quaternions are Hamilton ``[x, y, z, w]``, body -> F_g.

Tests against independent truths:

- Pinocchio:
  ``tests/multibody/test_multibody_slave.py::test_outputs_match_pinocchio``
- the momentum equation:
  ``tests/multibody/test_ets7_manoeuvre.py::test_joint1_manoeuvre_base_motion_matches_momentum_equation``
"""

from __future__ import annotations

import ctypes
import math

import dartpy as dart
import numpy as np

from onorbit_cosim.cosim.slave import POSE_UNIT, FeedthroughSlave, Param, Port, Slave, SlaveError
from onorbit_cosim.model.inertia import check_inertia
from onorbit_cosim.model.kinematics import QuaternionChain
from onorbit_cosim.model.urdf import load_model_parameter
from onorbit_cosim.multibody.dart_model import DartWorld
from onorbit_cosim.multibody.integrators import DartEuler, RK2Lie, RK4Lie
from onorbit_cosim.rotations import (
    quat_conj_mul,
    quat_from_rotvec,
    quat_mul,
    quat_rotate,
    roll_pitch_yaw,
    rotvec_from_quat,
)

# --------------------------------------------------------------------------- DART slave

_INITIAL_PARAMS = (
    ("base_position0", 3, "m", "initial base link frame origin, F_g"),
    ("base_quaternion0", 4, "1", "initial base attitude [x, y, z, w], base -> F_g"),
    ("base_velocity0", 3, "m/s", "initial velocity of the base link frame origin, F_g"),
    ("base_omega0", 3, "rad/s", "initial base angular velocity, F_g axes"),
)


def _offset(a: np.ndarray, base: np.ndarray) -> int:
    """Index of view ``a``'s first element in the float64 buffer ``base``."""
    return (a.__array_interface__["data"][0] - base.__array_interface__["data"][0]) // 8


class _Body:
    """One skeleton of the world with its port-name prefix ('' or 'target_')."""

    def __init__(self, tree, skel, bodies, prefix, valid: bytearray, stale: bytearray,
                 index: int):
        self.tree, self.skel, self.bodies, self.prefix = tree, skel, bodies, prefix
        # J_valid, and whether J's constant entries are DART's (jt_stale): bytes of the
        # slave's that the C driver reads
        self._valid, self._stale, self._index = valid, stale, index
        self.n = tree.n_dof
        self.L = tree.n_links
        self.ndof = 6 + self.n
        self.frame_names = sorted(tree.frames)
        self.force = np.zeros(self.ndof)
        # [torque; force] per link (F_g), then [base torque; base force]: gathered from
        # the inputs in one np.take (bind), the base wrench then added to the root's
        self.gathered = np.zeros(6 * self.L + 6)
        self.wrench = self.gathered[:6 * self.L].reshape(self.L, 6)
        self.w_flat = self.gathered[:6 * self.L]
        self.gather_idx = None  # indices of `gathered` in the slave's flat input buffer
        self.ui_joint_torque = None  # joint_torque in the slave's interpolated inputs
        # stacked world Jacobians of the link CoMs, rows [omega_k; v_ck] (6L x (6+n)), and
        # whether they belong to the skeleton's current configuration (J_valid)
        self.J = np.zeros((6 * self.L, self.ndof))
        self.J_flat = self.J.reshape(-1)
        self.J_valid = False
        # with the compiled output function: its Jacobian entries that are not constants
        # of the structure (jt_nz), their places in J_flat (jt_index) and the whole J with
        # the constants (jt_constant: J holds them from the start, compiled_outputs.py)
        self.jt_nz = self.jt_index = self.jt_constant = None
        self.fast = None  # compiled output function (compiled_outputs.py), if any
        # link attitudes by a quaternion chain (cheaper from Python than one
        # getWorldTransform per link), named-frame offsets and link CoMs: immutable data
        # of the model (model/kinematics.py), shared with the compiled output function
        self.chain = QuaternionChain.of(tree)
        self.local_com = self.chain.local_com
        self.frame_data = self.chain.frame_data

    def bind(self, u: dict, y: dict, accel_mode: bool, u_all: np.ndarray | None) -> None:
        """Views of this body's port buffers (fixed after initialisation mode; the master
        writes into them in place), so a step does no name look-ups or reshapes. ``u_all``:
        the flat buffer the inputs are views of (None: they are not)."""
        pre, L = self.prefix, self.L
        if u_all is not None:
            a0 = u_all.__array_interface__["data"][0]

            def at(name):
                return (u[pre + name].__array_interface__["data"][0] - a0) // 8

            t, f, bt, bf = at("link_torque"), at("link_force"), at("base_torque"), \
                at("base_force")
            k3 = np.arange(3)
            self.gather_idx = np.concatenate(
                [np.r_[t + 3 * k + k3, f + 3 * k + k3] for k in range(L)]
                + [bt + k3, bf + k3]).astype(np.intp)
        self.g_root, self.g_base = self.gathered[0:6], self.gathered[6 * L:]
        self.u_link_torque = u[pre + "link_torque"].reshape(L, 3)
        self.u_link_force = u[pre + "link_force"].reshape(L, 3)
        self.u_base_torque = u[pre + "base_torque"]
        self.u_base_force = u[pre + "base_force"]
        self.u_joint_torque = (u[pre + "joint_torque"]
                               if self.n and not (accel_mode and pre == "") else None)
        self.w_torque, self.w_force = self.wrench[:, 0:3], self.wrench[:, 3:6]
        self.w_torque0, self.w_force0 = self.wrench[0, 0:3], self.wrench[0, 3:6]
        self.F_joint = self.force[6:]
        self.y_com_position = y[pre + "link_com_position"].reshape(L, 3)
        self.y_quaternion = y[pre + "link_quaternion"].reshape(L, 4)
        self.y_omega = y[pre + "link_omega"].reshape(L, 3)
        self.y_com_velocity = y[pre + "link_com_velocity"].reshape(L, 3)
        self.y_base = tuple(y[pre + k] for k in (
            "base_position", "base_quaternion", "base_velocity", "base_omega",
            "linear_momentum", "angular_momentum", "com_position", "kinetic_energy"))
        self.y_joint = (y[pre + "q"], y[pre + "qd"]) if self.n else None
        self.y_frames = [(y[pre + f"frame_pose_{name}"], k, qf, r)
                         for name, k, qf, r in self.frame_data]
        # row blocks of the stacked Jacobian, with their body node and CoM offset
        self.jac_items = [(self.J[6 * k:6 * k + 6], body, self.local_com[k])
                          for k, body in enumerate(self.bodies)]

    @property
    def J_valid(self) -> bool:
        """Whether ``J`` is of the skeleton's current configuration (a byte of the slave's
        ``_valid``, which the RK4 driver's gate of ``do_step`` reads)."""
        return bool(self._valid[self._index])

    @J_valid.setter
    def J_valid(self, value: bool) -> None:
        self._valid[self._index] = 1 if value else 0

    def link_quaternions(self, x) -> list:
        """Unit quaternions ``(x, y, z, w)`` link -> F_g of every link, in link order."""
        xl = x.tolist()
        return self.chain.quaternions(quat_from_rotvec(xl[0:3]), xl)

    def update_jacobians(self):
        get = self.skel.getWorldJacobian
        for Jk, body, com in self.jac_items:
            Jk[:] = get(body, com)
        self.J_valid = True
        if self.fast is not None:
            self._stale[self._index] = 1  # J's constant entries are DART's numbers now

    def scatter_jt(self) -> None:
        """After a call of the compiled output function: its Jacobian entries into ``J``
        (the constants put back first if DART's ``update_jacobians`` has overwritten them;
        the RK4 driver does the same after its call: dart_direct.py)."""
        if self._stale[self._index]:
            self.J_flat[:] = self.jt_constant
            self._stale[self._index] = 0
        self.J_flat[self.jt_index] = self.jt_nz


class DartSlave(Slave):
    """Free-floating multibody robot(s) on DART: URDF model, free base, no gravity.

    One robot (``model``) and optionally a second free body (``target_model``, e.g. the
    ISS with its handrail) in the same DART world; contacts are off unless ``contacts`` is
    true (then only the ``dart`` integrator is allowed). Per-link ports are in the model's
    link order (``KinematicTree.links``: parent before child, root first; L links, n joint
    coordinates). The target's ports carry the prefix ``target_`` (same meaning, its own
    L and n; ports of size 0 are omitted).

    Equations: ``M(x) vdot + c(x, v) = [F_b; tau] + sum_k J_k^T w_k`` (paper eq. 7 without
    gravity; F_g is non-rotating so there are no frame terms, errata (4)-(6)). The link
    wrenches ``w_k = [torque about the CoM; force at the CoM]`` (F_g) and the base wrench
    become one generalised-force vector per internal sub-step, with the CoM Jacobians
    ``J_k`` of the sub-step's start configuration, held over the sub-step (zero-order hold
    of ``J^T w``: the free-joint translation rows of ``J_k`` are the identity, so the
    linear momentum still gains exactly ``h sum_k f_k``).
    Integrator ``rk4`` (default): RKMK4 on SE(3) x R^n (integrators.py), 4th order;
    ``rk2``: RKMK2, the 2nd-order member of the same family (two forward dynamics per step
    instead of four); ``dart``: DART's ``World.step`` (semi-implicit Euler, first order).
    A communication step ``h`` is split into ``ceil(h / internal_step)`` equal sub-steps;
    the inputs are
    sampled at each sub-step's midpoint, ``u + tau du`` when the master supplies the input
    derivatives ``du`` (FMI canInterpolateInputs), else held at ``u``.

    Joint actuation ``torque`` (default): input ``joint_torque``. ``acceleration``: the
    joints follow the input ``joint_acceleration`` exactly (DART hybrid dynamics,
    actuator type ACCELERATION); ``joint_torque`` is then ignored and the base moves by
    the reaction, ``vdot_b = -M_bb^-1 (M_bm qddot + c_b - F_b)``.

    ==========================  =========  ====  ========  =========================================
    port                        direction  size  unit      meaning (frame)
    ==========================  =========  ====  ========  =========================================
    link_force                  input      3L    N         force at each link CoM (F_g)
    link_torque                 input      3L    N m       torque about each link CoM (F_g)
    joint_torque                input      n     N m       joint torques (N for prismatic joints)
    joint_acceleration          input      n     rad/s^2   prescribed qddot (``acceleration`` mode)
    base_force                  input      3     N         thruster force at the base CoM (F_g)
    base_torque                 input      3     N m       thruster torque on the base (F_g)
    link_com_position           output     3L    m         CoM of each link (F_g)
    link_quaternion             output     4L    1         attitude [x,y,z,w] link -> F_g
    link_com_velocity           output     3L    m/s       CoM velocity of each link (F_g)
    link_omega                  output     3L    rad/s     angular velocity of each link (F_g)
    base_position               output     3     m         base link frame origin (F_g)
    base_quaternion             output     4     1         base attitude [x,y,z,w] base -> F_g
    base_velocity               output     3     m/s       velocity of the base frame origin (F_g)
    base_omega                  output     3     rad/s     base angular velocity (F_g)
    q                           output     n     rad       joint coordinates (q_index order)
    qd                          output     n     rad/s     joint velocities
    linear_momentum             output     3     kg m/s    system linear momentum (F_g)
    angular_momentum            output     3     kg m^2/s  about the system CoM (F_g)
    com_position                output     3     m         system centre of mass (F_g)
    kinetic_energy              output     1     J         system kinetic energy
    frame_pose_<name>           output     7     m, 1      named frame: position (F_g) then
                                                           quaternion [x,y,z,w] frame -> F_g
    ==========================  =========  ====  ========  =========================================

    The per-link outputs, the momentum and the CoM Jacobians of ``J^T w`` come from one
    generated C function per body (``output_kinematics: compiled``, default;
    compiled_outputs.py, checked against DART's own calls in the tests; it writes only the
    Jacobian entries that are not constants of the structure), or from DART's
    ``getWorldJacobian``/``getCOM``/``getMassMatrix`` (``dart``, also used when no C
    compiler is found). The dynamics are DART's either way. With ``rk4`` (``rk2``) a step is
    one C call (multibody/dart_direct.py) that calls DART's functions of the four (two)
    stages without
    dartpy's numpy <-> Eigen conversions, the generated stage arithmetic and, after the
    last sub-step, the compiled output function (the same numbers as through dartpy, bit
    for bit); in the common case (held inputs, one sub-step) the generalised forces and
    the tests of that case are in the same call, which ``do_step`` makes as a Python
    built-in function. Without a C compiler the calls go through dartpy.

    Named frames are the model's massless fixed leaf links (model/urdf.py): e.g. ETS-VII
    ``end_effector``; humanoid ``left_grasp``, ``right_grasp``, ``head_camera`` (OpenCV
    optical frame: z forward, x right, y down); ISS ``marker``, ``grasp``.
    """

    type_name = "dart_multibody"
    can_get_set_state = True
    can_interpolate_inputs = True  # uses du (first-order input extrapolation) if given
    parameters = (
        Param("model", "", "", "URDF file; a relative path is also looked up in models/ "
              "('ets7' -> models/ets7/ets7.urdf)", kind="string"),
        Param("integrator", "rk4", "", "rk4 (RKMK4 on SE(3), default) | rk2 (RKMK2, half "
              "the forward dynamics) | dart (World.step)",
              kind="string", choices=("rk4", "rk2", "dart")),
        Param("internal_step", 1e-3, "s", "maximum internal step; communication steps are "
              "sub-stepped", kind="real"),
        Param("joint_actuation", "torque", "", "torque | acceleration (joints follow "
              "joint_acceleration)", kind="string", choices=("torque", "acceleration")),
        *(Param(nm, [0.0, 0.0, 0.0, 1.0] if size == 4 else [0.0, 0.0, 0.0], unit, desc,
                kind="array", size=size) for nm, size, unit, desc in _INITIAL_PARAMS),
        Param("q0", [], "rad", "initial joint coordinates (n numbers; empty = zeros)",
              kind="array"),
        Param("qd0", [], "rad/s", "initial joint velocities (n numbers; empty = zeros)",
              kind="array"),
        Param("zero_momentum", False, "", "choose the base twist so that the system's linear "
              "and angular momentum are zero (overrides base_velocity0, base_omega0)",
              kind="boolean"),
        Param("target_model", "", "", "optional second free body (URDF), ports prefixed "
              "target_", kind="string"),
        *(Param("target_" + nm, [0.0, 0.0, 0.0, 1.0] if size == 4 else [0.0, 0.0, 0.0],
                unit, "target: " + desc, kind="array", size=size)
          for nm, size, unit, desc in _INITIAL_PARAMS),
        Param("target_q0", [], "rad", "target joint coordinates (empty = zeros)",
              kind="array"),
        Param("contacts", False, "", "contacts between the bodies, collision shapes = the "
              "URDF visual primitives (dart integrator only)", kind="boolean"),
        Param("allow_triangle_violation", False, "", "accept link inertias whose principal "
              "moments break I1 + I2 >= I3 (a warning instead of an error; published models "
              "that do exist)", kind="boolean"),
        Param("output_kinematics", "compiled", "", "compiled (one generated C function per "
              "body for the per-link outputs and CoM Jacobians, compiled_outputs.py; DART's "
              "own path when no C compiler is found) | dart (getWorldJacobian, getCOM, "
              "getMassMatrix per step)", kind="string", choices=("compiled", "dart")),
    )

    def __init__(self, name: str = "slave", **params):
        super().__init__(name, **params)
        self._tree_cache: list | None = None  # [robot tree, target tree] of the models

    # ------------------------------------------------------------------ model loading
    def _trees(self):
        if self._tree_cache is not None:
            return self._tree_cache
        trees = []
        for key in ("model", "target_model"):
            if key == "target_model" and not self.p[key]:
                continue
            trees.append(load_model_parameter(self, key, SlaveError))
            # physical inertias (the same check as the perturbation slave's): DART would
            # integrate a body no mass distribution has
            for lk in trees[-1].links:
                check_inertia(lk.inertial.inertia, f"slave {self.name!r}, parameter {key!r}: "
                              f"model file {trees[-1].source!r}, link {lk.name!r}",
                              self.p["allow_triangle_violation"], SlaveError)
        self._tree_cache = trees
        return trees

    def set_parameters(self, values):
        super().set_parameters(values)
        self._tree_cache = None

    def ports(self) -> list[Port]:
        out: list[Port] = []
        xyz, quat = ("x", "y", "z"), ("qx", "qy", "qz", "qw")  # element labels
        for i, tree in enumerate(self._trees()):
            pre = "" if i == 0 else "target_"
            L, n = tree.n_links, tree.n_dof
            who = "" if i == 0 else "target "

            joints = tuple(tree.joint_names)
            links = tree.link_names
            per_link3 = tuple(f"{lk}.{c}" for lk in links for c in xyz)
            per_link4 = tuple(f"{lk}.{c}" for lk in links for c in quat)

            def P(name, causality, size, unit, desc, frame="F_g", elements=None, _pre=pre,
                  _who=who):
                if size > 0:
                    if elements is None and size == 3:
                        elements = xyz
                    out.append(Port(_pre + name, causality, size, unit, _who + desc,
                                    frame=frame, elements=elements))

            P("link_force", "input", 3 * L, "N", "force at each link CoM, link order, "
              "3 per link", elements=per_link3)
            P("link_torque", "input", 3 * L, "N m", "torque about each link CoM, link order",
              elements=per_link3)
            P("joint_torque", "input", n, "N m", "joint torques (q order)", frame="joint",
              elements=joints)
            if i == 0 and self.p["joint_actuation"] == "acceleration":
                P("joint_acceleration", "input", n, "rad/s^2",
                  "prescribed joint accelerations (q order)", frame="joint", elements=joints)
            P("base_force", "input", 3, "N", "force at the base CoM (thrusters)")
            P("base_torque", "input", 3, "N m", "torque on the base (thrusters)")
            P("link_com_position", "output", 3 * L, "m", "CoM of each link, link order",
              elements=per_link3)
            P("link_quaternion", "output", 4 * L, "1", "attitude [x,y,z,w] link -> F_g, "
              "link order", elements=per_link4)
            P("link_com_velocity", "output", 3 * L, "m/s", "CoM velocity of each link",
              elements=per_link3)
            P("link_omega", "output", 3 * L, "rad/s", "angular velocity of each link",
              elements=per_link3)
            P("base_position", "output", 3, "m", "base link frame origin")
            P("base_quaternion", "output", 4, "1", "base attitude [x,y,z,w] base -> F_g",
              elements=quat)
            P("base_velocity", "output", 3, "m/s", "velocity of the base link frame origin")
            P("base_omega", "output", 3, "rad/s", "base angular velocity")
            P("q", "output", n, "rad", "joint coordinates (q order)", frame="joint",
              elements=joints)
            P("qd", "output", n, "rad/s", "joint velocities (q order)", frame="joint",
              elements=joints)
            P("linear_momentum", "output", 3, "kg m/s", "system linear momentum")
            P("angular_momentum", "output", 3, "kg m^2/s", "system angular momentum about "
              "the system CoM")
            P("com_position", "output", 3, "m", "system centre of mass")
            P("kinetic_energy", "output", 1, "J", "system kinetic energy", frame="")
            for fname in sorted(tree.frames):
                P(f"frame_pose_{fname}", "output", 7, POSE_UNIT,
                  f"pose of frame {fname!r}: position, then quaternion [x,y,z,w] frame -> F_g")
        return out

    # ------------------------------------------------------------------- life-cycle
    def enter_initialization_mode(self) -> None:
        super().enter_initialization_mode()
        # the input derivatives as views of one buffer (before the master takes its views
        # of them): one count_nonzero per step tells whether the master supplies any
        # (the inputs likewise: a body's link and base wrenches are gathered in one call)
        for table, key in ((self.du, "_du_all"), (self.u, "_u_all")):
            flat = np.zeros(sum(d.size for d in table.values()))
            setattr(self, key, flat)
            k = 0
            for name, d in table.items():
                view = flat[k:k + d.size]
                view[:] = d
                table[name] = view
                k += d.size

    def initialize(self, t0: float) -> None:
        p = self.p
        if not p["internal_step"] > 0.0:
            raise SlaveError(f"slave {self.name!r}: parameter 'internal_step' must be > 0 s, "
                             f"got {p['internal_step']}")
        if p["contacts"] and p["integrator"] != "dart":
            raise SlaveError(f"slave {self.name!r}: contacts=true needs integrator 'dart' "
                             f"(the {p['integrator']} integrator has no contact solver)")
        trees = self._trees()
        self._dw = DartWorld(trees, contacts=p["contacts"], time_step=p["internal_step"])
        # the bodies' J_valid flags (one byte each, read by the RK4 driver's do_step gate)
        self._valid, self._stale = bytearray(len(trees)), bytearray(len(trees))
        self._bodies = [
            _Body(tree, self._dw.skeletons[i], self._dw.bodies[i], "" if i == 0 else "target_",
                  self._valid, self._stale, i)
            for i, tree in enumerate(trees)]
        self._skels = tuple(b.skel for b in self._bodies)
        self._taus = tuple(b.force for b in self._bodies)  # what _generalised_force fills
        self._plan_seen, self._plan_views, self._plan_fast = None, None, None
        self._post = self._posted = False  # outputs written by the RK4 driver (_bind_plan)
        self._fast = None  # the common case's bound objects (_bind_plan)
        self._fast_c = False  # ... with the generalised forces in the driver
        self._do_call = None  # ... and the whole do_step in C behind its gate (do_step)
        self._gate = None  # ... as a built-in function
        # ... and for the master's compiled ticks (native_calls): the gate's C function and
        # argument, kept current by _bind_plan (NULL: no gate, the Python step)
        from onorbit_cosim.cosim.master_loop import OcGate

        self._gate_ctx = OcGate(None, None, 0)
        self._split = (None, 1, 0.0)  # (h, number of sub-steps, sub-step) of the last step
        for i, b in enumerate(self._bodies):
            pre = "" if i == 0 else "target_"
            qkey = "q0" if i == 0 else "target_q0"
            q0 = self._vector(qkey, b.n)
            qd0 = self._vector("qd0", b.n) if i == 0 else np.zeros(b.n)
            quat = np.asarray(p[pre + "base_quaternion0"], dtype=float)
            if not np.linalg.norm(quat) > 0.0:
                raise SlaveError(f"slave {self.name!r}: parameter {pre + 'base_quaternion0'!r}"
                                 " must be a non-zero quaternion [x, y, z, w]")
            x = np.concatenate([rotvec_from_quat(quat), p[pre + "base_position0"], q0])
            v = np.concatenate([p[pre + "base_omega0"], p[pre + "base_velocity0"], qd0])
            b.skel.setPositions(x)
            b.skel.setVelocities(v)
            if i == 0 and p["zero_momentum"]:
                M = b.skel.getMassMatrix()
                v[:6] = -np.linalg.solve(M[:6, :6], M[:6, 6:] @ qd0) if b.n else 0.0
                b.skel.setVelocities(v)
        self._accel_mode = p["joint_actuation"] == "acceleration"
        if self._accel_mode:
            b = self._bodies[0]
            for j in b.skel.getJoints()[1:]:
                if j.getNumDofs() > 0:
                    j.setActuatorType(dart.dynamics.ActuatorType.ACCELERATION)
        self._integrator = {"rk4": RK4Lie, "rk2": RK2Lie,
                            "dart": DartEuler}[p["integrator"]]()
        # the inputs still views of the flat buffer (then gathered with one np.take per body)
        u_all = self._u_all if all(a.base is self._u_all for a in self.u.values()
                                   if a.size) else None
        for b in self._bodies:
            b.bind(self.u, self.y, self._accel_mode, u_all)
            b.fast = self._compiled_outputs(b) if p["output_kinematics"] == "compiled" else None
        # the inputs at a sub-step's midpoint (u + tau du) as views of one flat buffer laid
        # out as the inputs', when the input derivatives are laid out the same way too
        self._ui = self._ui_all = None
        if u_all is not None and all(
                d.size == self.u[k].size and (d.size == 0 or _offset(d, self._du_all)
                                              == _offset(self.u[k], self._u_all))
                for k, d in self.du.items()) and self.du.keys() == self.u.keys() \
                and self._du_all.size == self._u_all.size:
            self._ui_all = np.zeros_like(self._u_all)
            self._ui = {k: self._ui_all[_offset(v, self._u_all):][:v.size] if v.size
                        else np.zeros(0) for k, v in self.u.items()}
            for b in self._bodies:
                jt = b.u_joint_torque
                b.ui_joint_torque = None if jt is None else self._ui[b.prefix + "joint_torque"]
        if not all(d.base is self._du_all for d in self.du.values() if d.size):
            raise SlaveError(f"slave {self.name!r}: the input derivative buffers were "
                             "replaced after enter_initialization_mode; write into them")
        self._write_outputs()

    def _compiled_outputs(self, b: _Body):
        """The body's compiled output function bound to its port buffers, or None without
        a C compiler (DART's own calls are then used)."""
        from onorbit_cosim.symbolic.codegen import find_compiler

        if find_compiler() is None:
            return None
        from onorbit_cosim.multibody.compiled_outputs import compiled_outputs

        f = compiled_outputs(b.tree, b.chain)
        pre, y = b.prefix, self.y
        b.jt_nz = np.zeros(f.outputs["JT_nz"].size)
        b.jt_index, b.jt_constant = f.jt_index, f.jt_constant
        b.J_flat[:] = f.jt_constant  # (once: the function writes the other entries)
        outs = {"JT_nz": b.jt_nz}
        for key in ("link_com_position", "link_quaternion", "link_omega", "link_com_velocity",
                    "linear_momentum", "angular_momentum", "com_position", "kinetic_energy"):
            outs[key] = y[pre + key]
        for name, *_ in b.frame_data:
            outs["frame_" + name] = y[pre + "frame_pose_" + name]
        f.bind(outputs=outs)
        return f

    def _vector(self, key: str, n: int) -> np.ndarray:
        a = np.asarray(self.p[key], dtype=float).reshape(-1)
        if a.size == 0:
            return np.zeros(n)
        if a.size != n:
            raise SlaveError(f"slave {self.name!r}: parameter {key!r} needs {n} numbers (one "
                             f"per joint of the model), got {a.size}")
        return a

    # ----------------------------------------------------------------------- stepping
    def _inputs_at(self, tau: float) -> dict:
        """Inputs at ``tau`` seconds after the communication point: ``u + tau du`` when the
        master supplies input derivatives (FMI canInterpolateInputs), else ``u``."""
        if not self._interp:
            return self.u
        if self._ui is not None:  # u + tau du on the flat buffers, into views of one
            np.multiply(self._du_all, tau, out=self._ui_all)
            np.add(self._u_all, self._ui_all, out=self._ui_all)
            return self._ui
        return {k: v + tau * self.du[k] for k, v in self.u.items()}

    def _generalised_force(self, b: _Body, u: dict) -> np.ndarray:
        """``[F_b; tau] + sum_k J_k^T [n_k; f_k]`` in DART coordinates (6 + n), with the
        stacked CoM Jacobians of the current configuration (one matrix product)."""
        F = b.force
        w = b.wrench
        if b.gather_idx is not None and (u is self.u or u is self._ui):  # a flat buffer
            g = b.g_root
            (self._u_all if u is self.u else self._ui_all).take(b.gather_idx, out=b.gathered,
                                                                 mode="clip")
            np.add(g, b.g_base, out=g)  # the base wrench on the root link's
            jt = b.u_joint_torque if u is self.u else b.ui_joint_torque
        elif u is self.u:  # the bound input views (no interpolated copies)
            b.w_torque[:] = b.u_link_torque
            b.w_force[:] = b.u_link_force
            b.w_torque0 += b.u_base_torque
            b.w_force0 += b.u_base_force
            jt = b.u_joint_torque
        else:
            pre = b.prefix
            b.w_torque[:] = u[pre + "link_torque"].reshape(b.L, 3)
            b.w_force[:] = u[pre + "link_force"].reshape(b.L, 3)
            b.w_torque0 += u[pre + "base_torque"]
            b.w_force0 += u[pre + "base_force"]
            jt = None if b.u_joint_torque is None else u[pre + "joint_torque"]
        if b.J_valid:  # (J^T 0 = 0: no test for a zero wrench needed)
            np.dot(b.w_flat, b.J, out=F)
        elif np.count_nonzero(w):  # (cheaper than w.any() on small arrays)
            b.update_jacobians()
            np.dot(b.w_flat, b.J, out=F)
        else:
            F[:] = 0.0
        if jt is not None:
            b.F_joint += jt
        return F

    def do_step(self, t: float, h: float) -> bool:
        """``Slave.do_step``; the common case (one sub-step, held inputs, the Jacobians
        valid, the generalised forces and outputs in the RK4 driver: see step) is one C call
        (``DirectStep.set_gate``) that checks these conditions itself, sets the step
        coefficients when ``h`` changed (the master's ``h = t_(k+1) - t_k`` varies in its
        last bits from step to step) and tests the new state for finite values; where a
        condition does not hold it does nothing and :meth:`step` takes the step. The call
        is a built-in function where one can be compiled (``DirectStep.gate_function``:
        without ctypes' argument conversion, about 1 us per call), else through ctypes."""
        g = self._gate
        if g is not None:
            return g(t, h)  # (True, or what _do_step_rest returns)
        c = self._do_call
        if c is not None:
            err = c[0](c[1], h)
            if not err:
                return True  # (the Jacobians stay valid: the driver has recomputed them)
            return self._do_step_rest(t, h, err)
        return self.step(t, h) is not False

    def native_calls(self):
        """:meth:`do_step` as master_loop.c's ``gate_step`` around the driver's gate
        (``onorbit_do_step``, the C function of ``_do_call``; while there is none, -2 and
        the Python step), the rest in :meth:`_native_rest` (see :meth:`Slave.native_calls
        <onorbit_cosim.cosim.slave.Slave.native_calls>`)."""
        if "do_step" in vars(self) or "step" in vars(self):
            return None
        from onorbit_cosim.cosim import master_loop

        fn = master_loop.helper("gate_step")
        if fn is None:
            return None
        return (fn, ctypes.addressof(self._gate_ctx), self._native_rest), None

    def _native_rest(self, t: float, h: float) -> bool:
        """``gate_step`` returned -2: :meth:`do_step`'s remainder for the gate's code."""
        return self._do_step_rest(t, h, self._gate_ctx.err)

    def _do_step_rest(self, t: float, h: float, err: int) -> bool:
        """do_step after the driver's gate returned ``err`` (not 0)."""
        if err == 4:
            self._check_finite(t + h)  # (raises unless the sum alone overflowed)
            return True
        if err != 5:
            raise self._do_call[2](err)
        return self.step(t, h) is not False

    def step(self, t: float, h: float):
        if h != self._split[0]:
            if h <= 0.0:
                return True
            nsub = max(1, math.ceil(h / self.p["internal_step"] - 1e-9))
            self._split = (h, nsub, h / nsub)
        _, nsub, dt = self._split
        self._interp = bool(np.count_nonzero(self._du_all))
        fast = self._fast
        if fast is not None and nsub == 1 and not self._interp:
            # the common case: one sub-step, held inputs, the RK4 driver bound to the
            # outputs (_bind_plan): _substeps' work with the look-ups done once
            plan, bodies, gf = fast
            try:
                if plan.h != dt:
                    plan.set_step(dt)
                if self._fast_c and all([b.J_valid for b in self._bodies]):
                    # the generalised forces too in the driver (numpy's BLAS call)
                    plan.direct.step_forces(self._taus)
                    return self._finish(plan, t + h)
                for take, idx, gathered, add, g, gb, dot, w, J, F, Fj, jt, b in bodies:
                    if b.J_valid:  # (the same operations as _generalised_force)
                        take(idx, None, gathered, "clip")  # (positional: no keyword parsing)
                        add(g, gb, g)
                        dot(w, J, F)
                        if jt is not None:
                            Fj += jt
                    else:
                        gf(b, self.u)
                plan.direct.step(self._taus, True)
            except (ValueError, OverflowError, FloatingPointError, ZeroDivisionError) as e:
                raise self._overflow_error(t, e) from None
            return self._finish(plan, t + h)
        try:
            plan = self._substeps(nsub, dt)
        except (ValueError, OverflowError, FloatingPointError, ZeroDivisionError) as e:
            raise self._overflow_error(t, e) from None
        # (a sum is non-finite if any term is, or if it overflows: then the per-body test)
        if plan is None or not math.isfinite(plan.total[0]):
            self._check_finite(t + h)
        if self._posted and plan is self._plan_seen:
            # the RK4 driver has written the outputs after the step (set in _bind_plan)
            for b in self._bodies:
                b.J_valid = True
        else:
            self._write_outputs(plan)
        return True

    def _finish(self, plan, t: float) -> bool:
        """After a step of the fast path (the driver has written the outputs and the
        Jacobians): the finite-state check, the Jacobians valid."""
        if not math.isfinite(plan.total[0]):
            self._check_finite(t)  # (raises unless the sum alone overflowed)
        for b in self._bodies:
            b.J_valid = True
        return True

    def _overflow_error(self, t: float, e: Exception) -> SlaveError:
        return SlaveError(f"slave {self.name!r}: the dynamics overflowed in the step from "
                          f"t = {t} s ({type(e).__name__}: {e}): the state is no longer "
                          "finite; the inputs are too large for the model" + self._sizes()
                          + f" (internal_step = {self.p['internal_step']} s)")

    def _check_finite(self, t: float) -> None:
        """SlaveError if the state of a skeleton is not finite at ``t``."""
        for b in self._bodies:
            if not (np.isfinite(b.skel.getVelocities()).all()
                    and np.isfinite(b.skel.getPositions()).all()):
                raise SlaveError(f"slave {self.name!r}: the state of {b.tree.name!r} became "
                                 f"non-finite at t = {t} s (inputs too large for "
                                 f"internal_step = {self.p['internal_step']} s?)"
                                 + self._sizes())

    def _sizes(self) -> str:
        big = sorted(((float(np.max(np.abs(v))), k) for k, v in self.u.items() if v.size),
                     reverse=True)[:3]
        units = {p.name: p.unit for p in self.inputs()}
        return "; largest inputs: " + ", ".join(f"|{k}| = {m:.3g} {units.get(k, '')}".rstrip()
                                                for m, k in big) if big else ""

    def _substeps(self, nsub: int, dt: float):
        """``nsub`` sub-steps of ``dt``; returns the RK integrator's plan holding the final
        state (None for the dart integrator)."""
        rk4 = isinstance(self._integrator, RK4Lie)  # (RK2Lie too: the same plan and driver)
        plan = None
        self._posted = False
        if rk4 and not self._interp and not self._accel_mode:
            # the common case, held inputs: the forces into the bodies' own buffers; after
            # the last sub-step the driver also writes the outputs if they are bound to it
            gf, u, bodies, taus = self._generalised_force, self.u, self._bodies, self._taus
            step_many, skels, post = self._integrator.step_many, self._skels, self._post
            for _ in range(nsub - 1):
                for b in bodies:
                    gf(b, u)
                step_many(skels, dt, taus)
                for b in bodies:
                    b.J_valid = False
            for b in bodies:
                gf(b, u)
            plan = step_many(skels, dt, taus, post)
            if not post:
                for b in bodies:
                    b.J_valid = False
            self._posted = post
            return plan
        for i in range(nsub):
            # inputs sampled at the sub-step midpoint (u itself unless du is given)
            u = self._inputs_at((i + 0.5) * dt)
            if self._accel_mode:
                qdd = u["joint_acceleration"]
                d = self._integrator.plan(self._skels).direct if rk4 else None
                if d is None:
                    self._set_joint_accelerations(self._bodies[0].skel, qdd)
                elif d.commands[0] is not qdd:  # set by the driver before the step
                    d.set_commands(0, 6, qdd)
            if rk4:
                # the skeletons are independent: all generalised forces (each from its own
                # configuration), then one RKMK4 step of all of them (and after the last,
                # the outputs by the driver if they are bound to it)
                taus = [self._generalised_force(b, u) for b in self._bodies]  # own buffers
                plan = self._integrator.step_many(self._skels, dt, taus,
                                                  self._post and i == nsub - 1)
                for b in self._bodies:
                    b.J_valid = False
                self._posted = self._post
            else:
                taus = [self._generalised_force(b, u).copy() for b in self._bodies]
                self._integrator.step_world(self._dw.world, [b.skel for b in self._bodies],
                                            dt, taus)
                for b in self._bodies:
                    b.J_valid = False
        return plan

    @staticmethod
    def _set_joint_accelerations(skel, qdd):
        # per dof: setCommands on the whole skeleton would also overwrite the free joint's
        # force (its actuator type is FORCE, a command is a force there)
        for i, a in enumerate(qdd):
            skel.setCommand(6 + i, float(a))

    # ------------------------------------------------------------------------ outputs
    def _write_outputs(self, plan=None) -> None:
        """All outputs from the skeletons' state, or from ``plan`` (the RK4 integrator's
        buffers holding the state it has just set, and its base quaternions)."""
        if plan is not None:
            if plan is not self._plan_seen:
                self._bind_plan(plan)
            if self._plan_fast:
                for f, res, idx, y_block, y_bq, b in self._plan_fast:
                    f()
                    b.scatter_jt()
                    res.take(idx, out=y_block, mode="clip")  # base pose and twist, q, qd
                    if y_bq[3] < 0.0:
                        np.negative(y_bq, out=y_bq)  # w >= 0
                for b in self._bodies:
                    b.J_valid = True
                return
        for i, b in enumerate(self._bodies):
            skel = b.skel
            if plan is None:
                x, v, bq = skel.getPositions(), skel.getVelocities(), None
            else:
                x, v, bq = self._plan_views[i]
            if b.fast is not None:
                self._write_compiled(b, x, v, bq)
                continue
            # link velocities from the stacked CoM Jacobians, which the next step reuses
            # for the generalised force of the link wrenches (same configuration)
            if not b.J_valid:
                b.update_jacobians()
            tw = (b.J @ v).reshape(b.L, 6)
            b.y_omega[:] = tw[:, 0:3]
            b.y_com_velocity[:] = tw[:, 3:6]
            cp = b.y_com_position
            for k, body in enumerate(b.bodies):
                cp[k] = body.getCOM()
            quats = b.link_quaternions(x)
            b.y_quaternion[:] = [qk if qk[3] >= 0.0 else (-qk[0], -qk[1], -qk[2], -qk[3])
                                 for qk in quats]  # w >= 0
            self._write_base(b, x, v, quat_from_rotvec(x[0:3]))
            y_P, y_L, y_com, y_ke = b.y_base[4:]
            # generalised momentum M v = [L about the base origin; P] (dart_model.py)
            mom = skel.getMassMatrix() @ v
            P = mom[3:6]
            com = skel.getCOM()
            r = com - x[3:6]
            y_P[:] = P
            y_L[:] = mom[0:3] - np.array(
                [r[1] * P[2] - r[2] * P[1], r[2] * P[0] - r[0] * P[2], r[0] * P[1] - r[1] * P[0]])
            y_com[:] = com
            y_ke[0] = 0.5 * float(v @ mom)
            for out, k, qf, r in b.y_frames:
                qk = quats[k]
                out[:3] = cp[k] + quat_rotate(qk, r)
                qq = quat_mul(qk, qf)
                out[3:] = qq if qq[3] >= 0.0 else [-c for c in qq]

    def _bind_plan(self, plan) -> None:
        """Output path from the RK4 plan's result buffers: each body's compiled output
        function reads the plan's views of ``x``, ``v`` and the base quaternion directly,
        and the base and joint outputs (contiguous in the output buffer, port order
        base_position, base_quaternion, base_velocity, base_omega, q, qd) are gathered
        from ``plan.res`` with one ``np.take``. Without compiled outputs (or another
        layout) the per-port copies of :meth:`_write_compiled` / the DART path are used."""
        self._plan_seen = plan
        self._plan_views = [(it[6], it[7], plan.qb[4 * i:4 * i + 4])
                            for i, it in enumerate(plan.items)]
        def addr(a):
            return a.__array_interface__["data"][0]

        fast = []
        n_all = plan.x.size
        for i, (b, (x, v, bq)) in enumerate(zip(self._bodies, self._plan_views, strict=True)):
            blocks = [*b.y_base[0:4], *(b.y_joint or ())]
            ends = [addr(a) + 8 * a.size for a in blocks]
            if b.fast is None or any(addr(a) != e for a, e in zip(blocks[1:], ends,
                                                                  strict=False)):
                fast = None
                break
            k0 = (addr(blocks[0]) - addr(self._y_all)) // 8
            y_block = self._y_all[k0:k0 + sum(a.size for a in blocks)]
            o = (addr(x) - addr(plan.res)) // 8  # this skeleton's offset in x (and v)
            n, ov, oq = b.ndof, n_all + o, 2 * n_all + 4 * i
            idx = np.r_[o + 3:o + 6, oq:oq + 4, ov + 3:ov + 6, ov:ov + 3, o + 6:o + n,
                        ov + 6:ov + n].astype(np.intp)
            try:
                b.fast.bind(inputs={"x": x, "v": v, "quat_b": bq})
            except (KeyError, ValueError):
                fast = None
                break
            fast.append((b.fast, plan.res, idx, y_block, b.y_base[1], b))
        self._plan_fast = fast
        # the same work done by the RK4 driver right after the step (dart_direct.py)
        self._post = bool(fast) and plan.direct is not None
        self._fast, self._fast_c, self._do_call, self._gate = None, False, None, None
        self._gate_ctx.fn = self._gate_ctx.arg = None
        if self._post:
            plan.direct.set_outputs([(*e, (b.jt_nz, b.jt_index, b.J_flat, b.jt_constant,
                                           self._stale, b._index)) for *e, b in fast])
            if not self._accel_mode and all(b.gather_idx is not None for b in self._bodies):
                self._fast = (plan, [(self._u_all.take, b.gather_idx, b.gathered, np.add,
                                      b.g_root, b.g_base, np.dot, b.w_flat, b.J, b.force,
                                      b.F_joint, b.u_joint_torque, b)
                                     for b in self._bodies], self._generalised_force)
                # and the generalised forces in the driver, if its J^T w is numpy's
                self._fast_c = plan.direct.set_forces(
                    [(self._u_all, b.gather_idx, b.gathered, b.J, b.force, b.u_joint_torque)
                     for b in self._bodies])
                if self._fast_c:
                    plan.direct.set_taus(self._taus)
                    # do_step's common case in one call: its conditions (the Jacobians
                    # valid, no input derivatives, one sub-step) checked by the driver
                    self._do_call = (*plan.direct.set_gate(
                        self._du_all, self._valid, float(self.p["internal_step"])),
                        plan.direct.error)
                    self._gate = plan.direct.gate_function(self._do_step_rest)
                    fn, arg = self._do_call[:2]
                    self._gate_ctx.fn = ctypes.cast(fn, ctypes.c_void_p).value
                    self._gate_ctx.arg = arg.value

    @staticmethod
    def _write_compiled(b: _Body, x: np.ndarray, v: np.ndarray, bq=None) -> None:
        """:meth:`_write_outputs` of one body through its compiled function: the link and
        system outputs and ``J`` straight into their buffers, the base and joint outputs
        copied here. ``bq``: the base quaternion of ``x`` if known (``quat_from_rotvec``)."""
        f = b.fast
        if bq is None:
            bq = quat_from_rotvec(x[0:3])
        fi = f.inputs
        fi["x"][:] = x
        fi["v"][:] = v
        fi["quat_b"][:] = bq
        f()
        b.scatter_jt()
        b.J_valid = True
        DartSlave._write_base(b, x, v, bq)

    @staticmethod
    def _write_base(b: _Body, x: np.ndarray, v: np.ndarray, bq) -> None:
        """Base pose and twist, joint coordinates and rates (both output paths)."""
        y_bp, y_bq, y_bv, y_bo = b.y_base[0:4]
        y_bp[:] = x[3:6]
        y_bq[:] = bq if bq[3] >= 0.0 else [-c for c in bq]
        y_bv[:] = v[3:6]
        y_bo[:] = v[0:3]
        if b.y_joint is not None:
            b.y_joint[0][:] = x[6:]
            b.y_joint[1][:] = v[6:]

    # -------------------------------------------------------------------------- state
    def get_state(self):
        return [(b.skel.getPositions(), b.skel.getVelocities()) for b in self._bodies], \
            {k: v.copy() for k, v in self.y.items()}

    def set_state(self, state):
        xs, y = state
        for b, (x, v) in zip(self._bodies, xs, strict=True):
            b.skel.setPositions(x)
            b.skel.setVelocities(v)
            b.J_valid = False
        for k, v in y.items():
            self.y[k][:] = v

    # -------------------------------------------------------------------- conveniences
    @property
    def trees(self):
        """The kinematic trees (robot first, then the target) of this slave."""
        return self._trees()

    @property
    def skeletons(self):
        """The dartpy skeletons (after initialisation), for tests and diagnostics."""
        return [b.skel for b in self._bodies]


# ---------------------------------------------------------------- attitude in LVLH

class BaseAttitudeLVLH(FeedthroughSlave):
    """Base attitude relative to LVLH: roll, pitch, yaw.

    ``R_rel = R_l^T R_b`` maps base axes to LVLH axes. The angles are those of the
    deviation from a nominal attitude ``R_nom`` (parameter ``q_nominal``, base -> LVLH,
    default identity: the base axes on the LVLH axes):
    ``R_dev = R_rel R_nom^T = Rz(yaw) Ry(pitch) Rx(roll)``, a rotation in LVLH axes: roll
    about LVLH x (radial, outward), pitch about LVLH y (along-track for a circular orbit),
    yaw about LVLH z (orbit normal). A base that keeps its nominal attitude in LVLH reads
    (0, 0, 0). No state: the outputs are direct-feedthrough functions of the inputs.

    ===============  =========  ====  ====  ===============================================
    port             direction  size  unit  meaning (frame)
    ===============  =========  ====  ====  ===============================================
    base_quaternion  input      4     1     base attitude [x, y, z, w], base -> F_g
    q_lvlh           input      4     1     LVLH attitude [x, y, z, w], LVLH -> F_i
    rpy              output     3     rad   roll, pitch, yaw of R_dev (LVLH axes)
    rpy_deg          output     3     deg   the same in degrees (for plots)
    q_rel            output     4     1     [x, y, z, w] of R_rel (base -> LVLH), w >= 0
    ===============  =========  ====  ====  ===============================================

    Checked against scipy's ``as_euler("xyz")`` by
    ``tests/scenarios/test_ets7.py::test_attitude_slave_against_scipy``.
    """

    type_name = "base_attitude_lvlh"
    can_get_set_state = True
    parameters = (
        Param("q_nominal", [0.0, 0.0, 0.0, 1.0], "1", "nominal base attitude in LVLH "
              "[x, y, z, w], base -> LVLH; the angles are measured from it", kind="array",
              size=4),
    )

    def ports(self) -> list[Port]:
        dep = ("base_quaternion", "q_lvlh")
        return [
            Port("base_quaternion", "input", 4, "1", "base attitude [x,y,z,w] base -> F_g",
                 start=[0.0, 0.0, 0.0, 1.0], frame="base -> F_g"),
            Port("q_lvlh", "input", 4, "1", "LVLH attitude [x,y,z,w] LVLH -> F_i",
                 start=[0.0, 0.0, 0.0, 1.0], frame="LVLH -> F_i"),
            Port("rpy", "output", 3, "rad", "roll, pitch, yaw of the base from its nominal "
                 "attitude, LVLH axes (R_l^T R_b R_nom^T = Rz(yaw) Ry(pitch) Rx(roll))",
                 depends_on=dep, frame="LVLH"),
            Port("rpy_deg", "output", 3, "deg", "roll, pitch, yaw in degrees (plots)",
                 depends_on=dep, frame="LVLH"),
            Port("q_rel", "output", 4, "1", "base -> LVLH [x,y,z,w]", depends_on=dep,
                 frame="base -> LVLH"),
        ]

    def compute(self) -> None:
        qb, ql = self.u["base_quaternion"], self.u["q_lvlh"]
        if not (np.linalg.norm(qb) > 0.0 and np.linalg.norm(ql) > 0.0):
            raise SlaveError(f"slave {self.name!r}: inputs 'base_quaternion' and 'q_lvlh' "
                             "must be non-zero quaternions [x, y, z, w]; connect them")
        q = quat_conj_mul(ql.tolist(), qb.tolist())
        if q[3] < 0.0:
            q = tuple(-c for c in q)
        # R_dev = R_rel R_nom^T  <->  q_dev = q_rel (x) conj(q_nom)
        qn = self._q_nom
        rpy = roll_pitch_yaw(quat_mul(q, (-qn[0], -qn[1], -qn[2], qn[3])))
        self.y["q_rel"][:] = q
        self.y["rpy"][:] = rpy
        self.y["rpy_deg"][:] = np.degrees(rpy)

    def initialize(self, t0: float) -> None:
        qn = np.asarray(self.p["q_nominal"], dtype=float)
        nrm = float(np.linalg.norm(qn))
        if not nrm > 0.0:
            raise SlaveError(f"slave {self.name!r}: parameter 'q_nominal' must be a non-zero "
                             f"quaternion [x, y, z, w], got {qn.tolist()}")
        self._q_nom = tuple((qn / nrm).tolist())
        self.compute()
