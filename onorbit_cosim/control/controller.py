"""A compiled task-space controller for one arm of one model (paper Table 1, errata-corrected).

>>> ctrl = TaskSpaceController(tree, "left_grasp", law="acceleration")   # doctest: +SKIP
>>> tau = ctrl.torque(config, velocity, pose_d, twist_d, accel_d)       # doctest: +SKIP

The laws, the task error and the damped pseudo-inverse are defined in
:mod:`onorbit_cosim.control.laws`. One generated C function evaluates everything a step
needs (dynamics, reductions, Jacobian derivatives, the law) and is called through ctypes
with preallocated buffers (:mod:`onorbit_cosim.symbolic.codegen`).

**Which joints.** ``actuated="all"`` (default, the paper's eq. 7 with ``q`` = every joint):
the task frame's arm and every other joint are driven, the joints outside the task chain
move only through the null-space term (they are held near ``q_s``). ``actuated="arm"``:
only the joints of the chain root -> task frame are driven; the others are passive (zero
torque) and eliminated with the base. A list of q indices selects any other set.

**Model mismatch.** ``mismatch`` (see :func:`perturbed_tree`) builds the controller on a
model whose masses and inertias differ from the plant's (the paper attributes Table 5's
ranking to such errors, errata "Results").

Tests against independent truths:

- the Table 1 formulas evaluated with Pinocchio's matrices:
  ``tests/control/test_controller_slave.py::test_torques_match_pinocchio_formulas``
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass, field, replace

import numpy as np

from onorbit_cosim.control import laws as laws_module
from onorbit_cosim.control.laws import LAW_NAMES, controller_function, gain_layout, law_number
from onorbit_cosim.model.tree import Inertial, KinematicTree
from onorbit_cosim.symbolic.codegen import compiled_function
from onorbit_cosim.symbolic.dynamics import SymbolicModel, inertial_vector
from onorbit_cosim.symbolic.functions import model_fingerprint

# Table 4 (models.md): diag gains over the task coordinates (law 1: K_d over the joints)
TABLE4_GAINS = {
    1: (0.1, 0.5),
    2: (0.5, 10.0),
    3: (0.5, 10.0),
    4: (float(np.sqrt(0.5)), float(np.sqrt(10.0))),
}

NULL_SPACE_GAINS = {1: (1.0, 2.0), 2: (1.0, 2.0), 3: (1e-3, 1e-3), 4: (1e-3, 1e-3)}


@dataclass
class Gains:
    """Controller gains (diagonal). ``None`` means the default.

    - ``kp`` (6): task stiffness, 1/s^2 (laws 2-4) or 1/s (law 1); Table 4
    - ``kd`` (6, laws 2-4: 1/s; n_m, law 1: N m s/rad, joint space); Table 4
    - ``kps``, ``kds`` (n_m): null-space gains of eqs. (18), (27); not in the paper.
      Defaults :data:`NULL_SPACE_GAINS`: laws 1-2 shape a joint velocity/acceleration
      (K_ps = 1 1/s or 1/s^2, K_ds = 2 1/s), laws 3-4 add a joint *torque* (K_ps = 1e-3
      N m/rad, K_ds = 1e-3 N m s/rad: the humanoid's wrist has a reduced inertia of ~1e-4
      kg m^2, and law 3's torque disturbs the task through J_g M*^-1 (eq. 32): with 1e-2
      the Fig. 10-like reach of the humanoid tracks with a 3 cm mean error, with 1e-3 3 mm)
    - ``alpha``: law 1 null-space weight (errata: ``+alpha``), default 1
    - ``lambda_max`` (default 0.05) and ``w0`` (default 0.01; 0 disables): damping of the
      pseudo-inverse, :mod:`onorbit_cosim.control.laws`. The humanoid arm's manipulability
      ``sqrt(det(J_g J_g^T))`` is about 0.1 at a bent elbow and 7e-4 fully stretched, so
      damping starts when it has lost about 90 %
    """

    kp: np.ndarray | float | None = None
    kd: np.ndarray | float | None = None
    kps: np.ndarray | float | None = None
    kds: np.ndarray | float | None = None
    alpha: float = 1.0
    lambda_max: float = 0.05
    w0: float = 0.01

    def vector(self, law: int, n_m: int) -> np.ndarray:
        lay = gain_layout(law, n_m)
        g = np.zeros(lay["_size"].stop)
        kp0, kd0 = TABLE4_GAINS[law]
        kps0, kds0 = NULL_SPACE_GAINS[law]
        for key, default in (("kp", kp0), ("kd", kd0), ("kps", kps0), ("kds", kds0)):
            val = getattr(self, key)
            val = default if val is None else val
            sl = lay[key]
            a = np.asarray(val, dtype=float).ravel()
            if a.size == 1:
                a = np.full(sl.stop - sl.start, a[0])
            if a.size != sl.stop - sl.start:
                raise ValueError(f"gain {key!r}: expected 1 or {sl.stop - sl.start} numbers "
                                 f"for law {law}, got {a.size}")
            g[sl] = a
        g[lay["alpha"]] = self.alpha
        g[lay["lambda_max"]] = self.lambda_max
        g[lay["w0"]] = self.w0
        return g


@dataclass(frozen=True)
class Mismatch:
    """Controller-model error: every link mass times ``mass_scale``, every inertia tensor
    times ``inertia_scale``, then each link's mass and inertia times an independent factor
    ``exp(N(0, relative_std))`` drawn with ``seed`` (the same factor for mass and inertia of
    a link, so the link stays physical)."""

    mass_scale: float = 1.0
    inertia_scale: float = 1.0
    relative_std: float = 0.0
    seed: int = 0
    links: tuple[str, ...] = field(default=())  # restrict to these links (default all)

    def __post_init__(self):
        for key in ("mass_scale", "inertia_scale"):
            v = getattr(self, key)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"parameter {key!r}: must be a finite number > 0, got {v!r}")
        if not (math.isfinite(self.relative_std) and self.relative_std >= 0):
            raise ValueError(f"mismatch relative_std must be >= 0, got {self.relative_std!r}")

    @property
    def is_exact(self) -> bool:
        return self.mass_scale == 1 and self.inertia_scale == 1 and self.relative_std == 0


def perturbed_tree(tree: KinematicTree, mismatch: Mismatch) -> KinematicTree:
    """A copy of ``tree`` with masses and inertias perturbed per ``mismatch``."""
    if mismatch.is_exact:
        return tree
    rng = np.random.default_rng(mismatch.seed)
    links = []
    for lk in tree.links:
        f = float(np.exp(rng.normal(0.0, mismatch.relative_std))) if mismatch.relative_std else 1
        if mismatch.links and lk.name not in mismatch.links:
            links.append(lk)
            continue
        ine = Inertial(lk.inertial.mass * mismatch.mass_scale * f, lk.inertial.com,
                       lk.inertial.inertia * mismatch.inertia_scale * f)
        links.append(replace(lk, inertial=ine))
    return replace(tree, links=tuple(links), name=tree.name + "_mismatched")


def resolve_actuated(tree: KinematicTree, frame: str, actuated) -> list[int]:
    """q indices driven by the controller ('all', 'arm' or a list)."""
    if isinstance(actuated, str):
        if actuated == "all":
            return list(range(tree.n_dof))
        if actuated == "arm":
            link = tree.frames[frame].link if frame in tree.frames else tree.link_index(frame)
            return sorted(tree.chain_q_indices(link))
        raise ValueError(f"actuated must be 'all', 'arm' or a list of joint indices, "
                         f"got {actuated!r}")
    act = sorted(int(i) for i in actuated)
    if not act or act[0] < 0 or act[-1] >= tree.n_dof or len(set(act)) != len(act):
        raise ValueError(f"actuated joints {actuated} are not a subset of 0..{tree.n_dof - 1}")
    return act


def law_function_args(tree: KinematicTree, frame: str, law: int, actuated: list[int]):
    """``(name, build, key, sources)`` of the generated code of one law: the arguments of
    :func:`~onorbit_cosim.symbolic.codegen.compiled_function` (the Python controller) and of
    :func:`~onorbit_cosim.symbolic.codegen.generated_source` (the controller FMU,
    :mod:`onorbit_cosim.fmu_build.controller`), so that both share one cache entry and the
    same C statements.

    Masses and inertias are an input of the generated code: one function per kinematic
    structure, law and joint selection serves every mismatch and payload."""
    law = law_number(law)
    key = {"model": model_fingerprint(tree, inertials=False), "frame": frame,
           "law": law, "actuated": list(actuated), "what": "controller",
           "inertial": "input"}
    name = f"tsc_law{law}"

    def build():
        return controller_function(SymbolicModel(tree, inertial_input=True), frame, law,
                                   list(actuated), name=name)

    return name, build, key, (laws_module.__file__,)


class TaskSpaceController:
    """One law of Table 1 for the 6-D pose of ``frame`` (a named frame or link of ``tree``).

    Buffers ``inputs[name]`` (write in place for the fast path, then call :meth:`evaluate`),
    named as the controller slave's ports: ``base_position`` (3), ``base_quaternion`` (4,
    [x,y,z,w]), ``base_velocity`` (3), ``base_omega`` (3, F_g), ``q``, ``qd`` (n),
    ``link_force``/``link_torque`` (3L, F_g), ``pose_desired`` (7), ``twist_desired`` (6),
    ``accel_desired`` (6). Results ``outputs``: ``joint_torque`` (n, N m; also ``tau``),
    ``task_error``, ``task_error_rate`` (6; ``e``, ``edot``) as in
    :mod:`onorbit_cosim.control.laws`.
    """

    def __init__(self, tree: KinematicTree, frame: str, law=3, actuated="all",
                 gains: Gains | None = None, q_s=None, mismatch: Mismatch | None = None,
                 compile: bool = True, verbose: bool = True, cflags=None):
        self.plant_tree = tree
        self.law = law_number(law)
        self.law_name = LAW_NAMES[self.law]
        self.frame = frame
        if frame not in tree.frames and frame not in tree.link_names:
            raise ValueError(f"model {tree.name!r} has no frame or link {frame!r}; frames: "
                             f"{sorted(tree.frames)}")
        self.actuated = resolve_actuated(tree, frame, actuated)
        self.mismatch = mismatch or Mismatch()
        self.tree = perturbed_tree(tree, self.mismatch)
        name, build, key, sources = law_function_args(tree, frame, self.law, self.actuated)
        self.function = compiled_function(name, build, key, compile=compile, verbose=verbose,
                                          flags=cflags, sources=sources)
        f = self.function
        self.inputs = f.inputs
        self.outputs = f.outputs
        # incremented by set_model, set_gains and set_q_s (a caller caching the outputs
        # for unchanged inputs, as the controller slave does, compares it): in C memory,
        # which the master's compiled ticks read (ControllerSlave.native_calls)
        self._version = ctypes.c_longlong(0)
        self.set_model(self.tree)
        self.inputs["base_quaternion"][3] = 1.0
        self.inputs["pose_desired"][6] = 1.0
        self.set_gains(gains or Gains())
        self.set_q_s(np.zeros(len(self.actuated)) if q_s is None else q_s)

    @property
    def version(self) -> int:
        """Incremented by :meth:`set_model`, :meth:`set_gains` and :meth:`set_q_s`: a
        caller caching the outputs for unchanged inputs (the controller slave) compares
        it."""
        return self._version.value

    @version.setter
    def version(self, value: int) -> None:
        self._version.value = value

    @property
    def tau(self) -> np.ndarray:
        return self.outputs["joint_torque"]

    @property
    def e(self) -> np.ndarray:
        return self.outputs["task_error"]

    @property
    def edot(self) -> np.ndarray:
        return self.outputs["task_error_rate"]

    @property
    def n_actuated(self) -> int:
        return len(self.actuated)

    def set_model(self, tree: KinematicTree) -> None:
        """The masses, CoM offsets and inertias the controller assumes, from ``tree`` (same
        kinematic structure as the plant's; no new build)."""
        if model_fingerprint(tree, inertials=False)["links"] != \
                model_fingerprint(self.plant_tree, inertials=False)["links"]:
            raise ValueError(f"model {tree.name!r}: not the kinematic structure of "
                             f"{self.plant_tree.name!r} (joints, frames or massless links differ)")
        self.tree = tree
        self.function.inputs["inertial"][:] = inertial_vector(tree)
        self.version += 1

    def set_gains(self, gains: Gains) -> None:
        self.gains = gains
        self.function.inputs["gains"][:] = gains.vector(self.law, self.n_actuated)
        self.version += 1

    def set_q_s(self, q_s) -> None:
        """Null-space target: n_m values (actuated joints) or n values (all joints)."""
        a = np.asarray(q_s, dtype=float).ravel()
        if a.size == self.tree.n_dof and a.size != self.n_actuated:
            a = a[self.actuated]
        if a.size != self.n_actuated:
            raise ValueError(f"q_s: expected {self.n_actuated} (actuated) or {self.tree.n_dof} "
                             f"values, got {a.size}")
        self.function.inputs["q_s"][:] = a
        self.version += 1

    def bind(self, inputs: dict, outputs: dict) -> None:
        """Evaluate straight from/into these arrays (e.g. a slave's port buffers)."""
        self.function.bind(inputs, outputs)
        self.inputs, self.outputs = self.function.inputs, self.function.outputs

    def evaluate(self) -> np.ndarray:
        """Evaluate with the current buffers; returns the ``joint_torque`` buffer."""
        self.function()
        return self.outputs["joint_torque"]

    def torque(self, config, velocity, pose_d, twist_d=None, accel_d=None,
               link_force=None, link_torque=None) -> np.ndarray:
        """Convenience: copy the arguments into the buffers, evaluate, return a copy of tau.

        ``config`` = [r_b, quat_b, q] (7+n), ``velocity`` = [rdot_b, omega_b, qdot] (6+n)."""
        b = self.inputs
        config = np.asarray(config, float)
        velocity = np.asarray(velocity, float)
        b["base_position"][:] = config[0:3]
        b["base_quaternion"][:] = config[3:7]
        b["q"][:] = config[7:]
        b["base_velocity"][:] = velocity[0:3]
        b["base_omega"][:] = velocity[3:6]
        b["qd"][:] = velocity[6:]
        b["pose_desired"][:] = pose_d
        b["twist_desired"][:] = 0.0 if twist_d is None else twist_d
        b["accel_desired"][:] = 0.0 if accel_d is None else accel_d
        b["link_force"][:] = 0.0 if link_force is None else np.ravel(link_force)
        b["link_torque"][:] = 0.0 if link_torque is None else np.ravel(link_torque)
        return self.evaluate().copy()
