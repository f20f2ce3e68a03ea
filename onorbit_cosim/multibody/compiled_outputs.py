"""The DART slave's per-step outputs of one skeleton in one generated C function.

After every step the slave needs, at the new state, the CoM position, attitude and twist of
every link, the stacked CoM Jacobians (for ``sum_k J_k^T w_k`` of the link wrenches in the
next step), the system momentum, centre of mass and kinetic energy, and the named frame
poses. From dartpy that is one ``getWorldJacobian`` and one ``getCOM`` per link plus
``getMassMatrix``, about 10 us each once the state has changed (DART recomputes its
kinematics lazily), and a Python loop over the links. This module builds the same
quantities as one CasADi expression of the state, from the same kinematic tree DART was
built from (:class:`~onorbit_cosim.symbolic.dynamics.SymbolicModel`, with the link attitudes
of :class:`~onorbit_cosim.model.kinematics.QuaternionChain`), and compiles it with
:func:`~onorbit_cosim.symbolic.codegen.compiled_function` (cached by model); a call costs a
few microseconds.

Conventions are those of ``dart_model.py`` (DART coordinates): inputs ``x = [theta; p; q]``
(``theta`` is not read: the base attitude comes as the quaternion ``quat_b``, the one the
slave already computes for its ``base_quaternion`` output), ``v = [omega_b; pdot; qdot]``,
world axes, and ``inertial`` (10L: each link's mass in kg, CoM in the link frame in m,
inertia about the CoM in link axes in kg m^2, the layout of
:func:`~onorbit_cosim.symbolic.dynamics.inertial_vector`; :func:`compiled_outputs` fills it
from the tree). The masses and inertias are an input, not constants of the generated C, so
the cache holds one library per kinematic structure (joints, frames, which links are
massless): a plant with a dispersed payload or link masses loads the library of the nominal
one (issue "Campaigns"). Outputs:

=================  ===========  ==========================================================
name               shape        meaning (F_g)
=================  ===========  ==========================================================
link_com_position  3L           CoM of each link
link_quaternion    4L           link -> F_g, [x, y, z, w], w >= 0 (the same quaternion chain
                                as the slave's Python path)
link_omega         3L           angular velocity of each link
link_com_velocity  3L           CoM velocity of each link
JT_nz              m            the entries of the transposed stacked CoM Jacobians that are
                                not constants of the structure, in column-major order: of
                                ``J`` (6L x (6+n), rows ``[omega_k; v_ck]``, the slave's ``J``
                                array) in row-major order, at ``J.flat[f.jt_index]``; the
                                other entries of ``J`` (about 3/4 of them: zeros, the
                                identity blocks of the base) are ``f.jt_constant`` (the whole
                                ``J`` with zeros at ``jt_index``), set once by the caller
linear_momentum    3            sum m_k v_ck
angular_momentum   3            about the system CoM: sum I_k omega_k + m_k (c_k - c) x v_ck
com_position       3            system centre of mass
kinetic_energy     1            1/2 sum (m_k |v_ck|^2 + omega_k . I_k omega_k)
frame_<name>       7            named frame: origin, then quaternion frame -> F_g (w >= 0)
=================  ===========  ==========================================================

``tests/multibody/test_compiled_outputs.py`` checks every output against DART's own
(``output_kinematics='dart'`` in the slave) at random states.

Tests against independent truths:

- DART's own Jacobians, CoMs and momenta:
  ``tests/multibody/test_compiled_outputs.py::test_compiled_outputs_equal_darts_own``
- the same of a plant with other masses, CoMs and inertias, from the nominal plant's library:
  ``tests/multibody/test_compiled_outputs.py::test_mass_dispersed_plants_add_no_library``
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import casadi as ca
import numpy as np

from onorbit_cosim import rotations
from onorbit_cosim.model import kinematics
from onorbit_cosim.model.kinematics import QuaternionChain
from onorbit_cosim.model.tree import KinematicTree
from onorbit_cosim.rotations import quat_mul, quat_rotate
from onorbit_cosim.symbolic.codegen import (
    DEFAULT_FLAGS,
    CompiledFunction,
    compiled_function,
    default_flags,
)
from onorbit_cosim.symbolic.dynamics import SymbolicModel, inertial_vector
from onorbit_cosim.symbolic.functions import model_fingerprint

FUNCTION_NAME = "dart_outputs"


def _positive_w(qk):
    """The quaternion with w >= 0 (the sign convention of every quaternion port)."""
    sign = ca.if_else(qk[3] >= 0.0, 1.0, -1.0)
    return [c * sign for c in qk]


def jt_pattern(JT) -> tuple[list[int], list[float]]:
    """``(index, constant)`` of a dense SX matrix: the column-major positions of its
    entries that are not constants, and the matrix's column-major values with the
    constants in place and zeros at ``index``."""
    index, constant = [], []
    for i in range(JT.numel()):
        e = JT.nz[i]
        if e.is_constant():
            constant.append(float(e))
        else:
            index.append(i)
            constant.append(0.0)
    return index, constant


def outputs_function(tree: KinematicTree, chain: QuaternionChain,
                     pattern: dict | None = None) -> ca.Function:
    """The casadi.Function of one body: its tree and the quaternion chain data
    (``QuaternionChain.of(tree)``) the slave's Python path uses. Only the kinematic
    structure of ``tree`` enters the expressions; its masses, CoMs and inertias are the
    input ``inertial``. ``pattern`` (a dict, if given) receives ``index`` and ``constant``
    of the Jacobian output (:func:`jt_pattern`)."""
    model = SymbolicModel(tree, inertial_input=True)
    s = model.sym
    L, n = tree.n_links, tree.n_dof
    theta = ca.SX.sym("theta", 3)
    x = ca.vertcat(theta, s.r_b, s.q)
    rdot_b, omega_b = s.v_b[0:3], s.v_b[3:6]
    v = ca.vertcat(omega_b, rdot_b, s.qd)
    xl = [None] * 6 + [s.q[i] for i in range(n)]

    # link attitudes: the quaternion chain of the slave's Python path, on symbols
    quats = chain.quaternions(tuple(s.quat_b[i] for i in range(4)), xl, ca.sin, ca.cos)

    com = [s.r_b + model.rho_com[k] for k in range(L)]
    # stacked CoM Jacobians in DART order: rows [omega; v_c], columns [omega_b, pdot, qd]
    blocks = []
    for k in range(L):
        Jk = model.link_com_jacobian(k)  # rows [v_c; omega], columns [rdot_b, omega_b, qd]
        Jk = ca.vertcat(Jk[3:6, :], Jk[0:3, :])
        blocks.append(ca.horzcat(Jk[:, 3:6], Jk[:, 0:3], Jk[:, 6:]))
    J = ca.vertcat(*blocks)
    twist = ca.mtimes(J, v)
    omegas = [twist[6 * k:6 * k + 3] for k in range(L)]
    vcoms = [twist[6 * k + 3:6 * k + 6] for k in range(L)]

    # symbols of sym.inertial (constant zero for the massless links: part of the structure)
    masses, local_com, _ = model._inertials()
    m_tot = sum(masses[1:], masses[0])
    P = sum((masses[k] * vcoms[k] for k in range(L)), ca.SX.zeros(3))
    c_sys = sum((masses[k] * com[k] for k in range(L)), ca.SX.zeros(3)) / m_tot
    Lc = ca.SX.zeros(3)
    ke = ca.SX(0.0)
    for k in range(L):
        Iw_w = ca.mtimes(model.inertia_world[k], omegas[k])
        Lc = Lc + Iw_w + masses[k] * ca.cross(com[k] - c_sys, vcoms[k])
        ke = ke + 0.5 * (masses[k] * ca.dot(vcoms[k], vcoms[k]) + ca.dot(omegas[k], Iw_w))

    # the Jacobian's entries that are not constants of the structure (about a quarter):
    # the constants are written once, not at every call
    JT = ca.densify(J.T)
    index, constant = jt_pattern(JT)
    if pattern is not None:
        pattern.update(index=index, constant=constant)
    outs = {
        "link_com_position": ca.vertcat(*com),
        "link_quaternion": ca.vertcat(*[c for qk in quats for c in _positive_w(qk)]),
        "link_omega": ca.vertcat(*omegas),
        "link_com_velocity": ca.vertcat(*vcoms),
        "JT_nz": ca.vertcat(*[JT.nz[i] for i in index]),
        "linear_momentum": P,
        "angular_momentum": Lc,
        "com_position": c_sys,
        "kinetic_energy": ke,
    }
    for name, k, qf, _ in chain.frame_data:
        # the frame's origin relative to the link CoM (link axes), as the chain's numbers
        # are made (QuaternionChain.of) but with the CoM an input
        r = ca.DM(tree.frames[name].transform[:3, 3]) - local_com[k]
        pos = [com[k][i] + r_rot for i, r_rot in
               enumerate(quat_rotate(quats[k], [r[i] for i in range(3)]))]
        outs["frame_" + name] = ca.vertcat(*pos, *_positive_w(quat_mul(quats[k], qf)))
    outs = {key: ca.densify(val) for key, val in outs.items()}
    return ca.Function(FUNCTION_NAME, [x, s.quat_b, v, s.inertial], list(outs.values()),
                       ["x", "quat_b", "v", "inertial"], list(outs), {"cse": True})


def compiled_outputs(tree: KinematicTree, chain: QuaternionChain,
                     verbose: bool = True) -> CompiledFunction:
    """The compiled :func:`outputs_function` of one body, its ``inertial`` input set from
    ``tree`` (from the cache when a tree of the same kinematic structure was seen before,
    whatever its masses). Without a C compiler the caller keeps DART's own outputs."""
    key = {"model": model_fingerprint(tree, inertials=False), "what": FUNCTION_NAME,
           "inertial": "input"}
    # the expression is built by this file, the quaternion chain and the rotation helpers:
    # all of them enter the cache key, so an edit there can never load a stale library.
    # -O2 (strict aliasing: the generated stores no longer reload their output pointer)
    # makes a smaller and faster function than the default -O1, with the same numbers
    # (the same statements, no fused multiply-add)
    pattern: dict = {}
    flags = default_flags()
    flags = (*flags, *(("-O2",) if flags == DEFAULT_FLAGS else ()), "-ffp-contract=off")
    f = compiled_function(FUNCTION_NAME, lambda: outputs_function(tree, chain, pattern), key,
                          flags=flags, verbose=verbose,
                          sources=(__file__, kinematics.__file__, rotations.__file__))
    f.inputs["inertial"][:] = inertial_vector(tree)
    _attach_pattern(f, pattern, tree, chain)
    return f


def _attach_pattern(f: CompiledFunction, pattern: dict, tree, chain) -> None:
    """``f.jt_index`` (np.intp) and ``f.jt_constant`` (float64, the whole ``J``): from the
    build that has just made ``f``, else from the file kept beside its library (written by
    that build), else from the expression built again (a library from elsewhere)."""
    lib = f.info.get("library")
    side = Path(lib).with_suffix(".jt.json") if lib else None
    if not pattern and side is not None and side.is_file():
        try:
            pattern = json.loads(side.read_text())
        except (OSError, ValueError):
            pattern = {}
    if not pattern or "index" not in pattern:
        pattern = {}
        outputs_function(tree, chain, pattern)
    n_jt = 6 * tree.n_links * (6 + tree.n_dof)
    index = np.asarray(pattern["index"], dtype=np.intp)
    constant = np.asarray(pattern["constant"], dtype=float)
    if constant.size != n_jt or index.size != f.outputs["JT_nz"].size:
        raise RuntimeError(f"{FUNCTION_NAME}: the Jacobian pattern beside {lib} does not fit "
                           f"its library; delete both to rebuild them")
    if side is not None and not side.is_file():
        tmp = side.with_name(f"{side.name}.{os.getpid()}.tmp")
        try:
            tmp.write_text(json.dumps({"index": index.tolist(), "constant": constant.tolist()}))
            os.replace(tmp, side)
        except OSError:
            pass  # (a read-only cache: built again next time)
    f.jt_index, f.jt_constant = index, constant
