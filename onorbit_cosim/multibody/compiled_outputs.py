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
JT                 (6+n) x 6L   transpose of the stacked CoM Jacobians: its column-major
                                buffer is ``J`` (6L x (6+n), rows ``[omega_k; v_ck]``) in
                                row-major order, the slave's ``J`` array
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

import casadi as ca

from onorbit_cosim import rotations
from onorbit_cosim.model import kinematics
from onorbit_cosim.model.kinematics import QuaternionChain
from onorbit_cosim.model.tree import KinematicTree
from onorbit_cosim.rotations import quat_mul, quat_rotate
from onorbit_cosim.symbolic.codegen import CompiledFunction, compiled_function
from onorbit_cosim.symbolic.dynamics import SymbolicModel, inertial_vector
from onorbit_cosim.symbolic.functions import model_fingerprint

FUNCTION_NAME = "dart_outputs"


def _positive_w(qk):
    """The quaternion with w >= 0 (the sign convention of every quaternion port)."""
    sign = ca.if_else(qk[3] >= 0.0, 1.0, -1.0)
    return [c * sign for c in qk]


def outputs_function(tree: KinematicTree, chain: QuaternionChain) -> ca.Function:
    """The casadi.Function of one body: its tree and the quaternion chain data
    (``QuaternionChain.of(tree)``) the slave's Python path uses. Only the kinematic
    structure of ``tree`` enters the expressions; its masses, CoMs and inertias are the
    input ``inertial``."""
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

    outs = {
        "link_com_position": ca.vertcat(*com),
        "link_quaternion": ca.vertcat(*[c for qk in quats for c in _positive_w(qk)]),
        "link_omega": ca.vertcat(*omegas),
        "link_com_velocity": ca.vertcat(*vcoms),
        "JT": ca.densify(J.T),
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
    # all of them enter the cache key, so an edit there can never load a stale library
    f = compiled_function(FUNCTION_NAME, lambda: outputs_function(tree, chain), key,
                          verbose=verbose,
                          sources=(__file__, kinematics.__file__, rotations.__file__))
    f.inputs["inertial"][:] = inertial_vector(tree)
    return f
