"""Time integration of free-floating skeletons on DART's forward dynamics.

State of one skeleton (dart_model.py conventions): the base rotation ``R_b`` (SO(3)), the
base origin ``p`` and the joints ``q``; velocities ``v = [omega; pdot; qdot]`` in world
axes. The equations of motion are

    Rdot_b = [omega]x R_b,   pdot = pdot,   qdot = qdot,
    M(x) vdot + c(x, v) = tau,                        (paper eq. 7, no gravity)

with ``tau`` the generalised force (joint torques plus ``sum_k J_k^T w_k`` of the link
wrenches, held over a step).

Three integrators:

- :class:`RK4Lie` (default): classical 4th-order Runge-Kutta in the Munthe-Kaas form
  (RKMK4). Over one step the base rotation is written ``R_b = exp([theta]x) R_b(t)``
  with local coordinates ``theta`` (``theta(t) = 0``), which obey
  ``thetadot = dexp_theta^-1 omega`` (left trivialisation,
  ``dexp^-1 w = w - 1/2 theta x w + (1 - (t/2) cot(t/2)) / t^2 theta x (theta x w)``,
  ``t = |theta|``). RK4 is applied to ``(theta, p, q, v)``, which lie in a vector space,
  and the result is mapped back through the exponential; so the rotation stays on SO(3)
  to machine precision and the method is 4th order. The exponential and logarithm are
  taken on quaternions (``x0 (+) delta``: ``R = exp([delta]x) R0`` through
  ``quat_from_rotvec``, ``quat_mul`` and the atan2-based ``rotvec_from_unit_quat`` rather
  than DART's ``integratePositions``, whose rotation-matrix logarithm, an arccos of the
  trace, loses about 8 digits near ``|theta| = pi``: that round-off, not truncation,
  dominated the momentum drift of long runs at small steps). DART evaluates each stage's
  accelerations (``computeForwardDynamics``, articulated-body algorithm); the arithmetic
  between the stages, for all skeletons at once, is one generated C function per stage
  (:func:`_build`), the statements of the scalar helpers in their order. The whole step
  (DART's calls and the stage functions) is one call of a C driver (dart_direct.py) where
  one can be built, else the same calls from Python through dartpy.
- :class:`RK2Lie`: the second-order member of the same family (two evaluations per step
  instead of four, the same generated functions and C driver).
- :class:`DartEuler`: DART's built-in ``World.step`` (semi-implicit Euler:
  ``v+ = v + h vdot(x, v)``, then ``x+ = x (+) h v+``), first order; it is what DART offers
  and what contacts need.

Tests against independent truths:

- the torque-free symmetric top's closed form:
  ``tests/multibody/test_integrators.py::test_rk4_torque_free_symmetric_body_closed_form``
- the convergence order:
  ``tests/multibody/test_integrators.py::test_rk4_is_fourth_order``
- the generated stages against the scalar helpers (rotations.py, bit for bit):
  ``tests/multibody/test_integrators.py::test_generated_stages_equal_the_scalar_helpers``
- the C driver against the same step through dartpy's calls (bit for bit):
  ``tests/multibody/test_integrators.py::test_direct_step_equals_dartpy_calls``
"""

from __future__ import annotations

import math

import numpy as np

from onorbit_cosim.rotations import quat_mul


def _dexp_inv_so3_t(a0, a1, a2, w0, w1, w2) -> tuple[float, float, float]:
    """:func:`dexp_inv_so3` on Python floats, as a tuple."""
    # scalar arithmetic: np.cross costs ~10 us per call on 3-vectors
    t2 = a0 * a0 + a1 * a1 + a2 * a2
    if t2 < 1e-8:
        # series of (1 - (t/2) cot(t/2)) / t^2 = 1/12 + t^2/720 + ...
        c = 1.0 / 12.0 + t2 / 720.0
    else:
        t = math.sqrt(t2)
        c = (1.0 - 0.5 * t / math.tan(0.5 * t)) / t2
    b0, b1, b2 = a1 * w2 - a2 * w1, a2 * w0 - a0 * w2, a0 * w1 - a1 * w0  # theta x w
    d0, d1, d2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0  # theta x (theta x w)
    return (w0 - 0.5 * b0 + c * d0, w1 - 0.5 * b1 + c * d1, w2 - 0.5 * b2 + c * d2)


def dexp_inv_so3(theta: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``dexp_theta^-1 w`` on so(3) (left trivialisation), for ``thetadot`` of
    ``R = exp([theta]x) R0`` given the world-axes angular velocity ``w``."""
    return np.array(_dexp_inv_so3_t(float(theta[0]), float(theta[1]), float(theta[2]),
                                    float(w[0]), float(w[1]), float(w[2])))


# ------------------------------------------------------------ generated stage arithmetic
# The RKMK4 arithmetic of all skeletons of a step (retraction through quaternions, the
# dexp^-1 rate and the stage combinations) is one generated C function per stage
# (CasADi, compiled once into the cache: symbolic/codegen.py) on flat preallocated
# buffers: tens of numpy calls on 3-vectors per stage become one ctypes call. The
# statements are those of the scalar helpers (rotations.py, _dexp_inv_so3_t) and of the
# numpy stage combinations, in the same order, and no fused multiply-add is allowed, so
# the numbers are the same to the last bit (checked against the helpers by
# tests/multibody/test_integrators.py::test_generated_stages_equal_the_scalar_helpers).


def _sx_quat_from_rotvec(ca, a0, a1, a2):
    """:func:`onorbit_cosim.rotations.quat_from_rotvec` on SX scalars (same statements)."""
    t = ca.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    k = ca.if_else(t < 1e-6, 0.5 - t * t / 48.0, ca.sin(0.5 * t) / t)
    return (k * a0, k * a1, k * a2, ca.cos(0.5 * t))


def _sx_rotvec_from_unit_quat(ca, q):
    """:func:`onorbit_cosim.rotations.rotvec_from_unit_quat` on SX scalars (the sign flip
    of ``w < 0`` as a multiplication by -1, which is exact)."""
    sg = ca.if_else(q[3] < 0.0, -1.0, 1.0)
    x, y, z, w = (c * sg for c in q)
    s = ca.sqrt(x * x + y * y + z * z)
    k = 2.0 * ca.atan2(s, w) / s
    return tuple(ca.if_else(s < 1e-300, 0.0, k * c) for c in (x, y, z))


def _sx_dexp_inv(ca, a0, a1, a2, w0, w1, w2):
    """:func:`_dexp_inv_so3_t` on SX scalars."""
    t2 = a0 * a0 + a1 * a1 + a2 * a2
    t = ca.sqrt(t2)
    c = ca.if_else(t2 < 1e-8, 1.0 / 12.0 + t2 / 720.0, (1.0 - 0.5 * t / ca.tan(0.5 * t)) / t2)
    b0, b1, b2 = a1 * w2 - a2 * w1, a2 * w0 - a0 * w2, a0 * w1 - a1 * w0
    d0, d1, d2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    return (w0 - 0.5 * b0 + c * d0, w1 - 0.5 * b1 + c * d1, w2 - 0.5 * b2 + c * d2)

_STAGE_IN = ("x0", "v0", "a", "d", "c")
_FINAL_IN = ("x0", "v0", "a1", "a2", "a3", "a4", "d2", "d3", "d4", "h6")


def _build(kind: str, dofs: tuple[int, ...]):
    """The CasADi function of one RKMK4 stage (``kind = "stage"``) or of the final
    combination (``"final"``) for skeletons of ``dofs`` coordinates each, on the
    concatenation of their vectors (each skeleton's first 3 coordinates are its base
    rotation vector).

    ``stage(x0, v0, a, d, c) -> (x, v, dn)``: ``v = v0 + c a``, ``e = c d``,
    ``x = x0 (+) e``, ``dn = [dexp_e^-1 v_rot; v_rest]`` (the rate of the next stage).
    ``final(x0, v0, a1..a4, d2..d4, h6) -> (x, v, qb)``:
    ``delta = h6 (v0 + 2 d2 + 2 d3 + d4)``, ``v = v0 + h6 (a1 + 2 a2 + 2 a3 + a4)``,
    ``x = x0 (+) delta``, ``qb`` the base quaternions of ``x`` (``quat_from_rotvec``),
    ``total`` the sum of ``x`` and ``v`` (not finite if an entry is not: a one-number
    check of the new state)."""
    import casadi as ca

    n = sum(dofs)
    offsets = np.cumsum((0,) + dofs[:-1]).tolist()
    # MX on whole vectors (the generated C loops over the coordinates) and one SX function
    # for the rotation coordinates of one skeleton, called per skeleton: compact code,
    # which matters more than the operation count here (the call runs between DART's
    # forward dynamics, with the instruction cache cold)
    sym = {k: ca.MX.sym(k, 1 if k in ("c", "h6") else n)
           for k in (_STAGE_IN if kind == "stage" else _FINAL_IN)}
    x0, v0 = sym["x0"], sym["v0"]
    r0, r1, w = (ca.SX.sym(k, 3) for k in ("r0", "r1", "w"))

    def retract_sx(th0, d):
        q0 = _sx_quat_from_rotvec(ca, th0[0], th0[1], th0[2])
        dq = _sx_quat_from_rotvec(ca, d[0], d[1], d[2])
        return _sx_rotvec_from_unit_quat(ca, quat_mul(dq, q0))  # the Hamilton product on SX

    def assemble(rot_parts, rest):
        """The vector whose rotation coordinates are ``rot_parts`` (one per skeleton),
        the others those of ``rest``."""
        parts = []
        for o, nd, r in zip(offsets, dofs, rot_parts, strict=True):
            parts += [r, rest[o + 3:o + nd]] if nd > 3 else [r]
        return ca.vertcat(*parts)

    if kind == "stage":
        # the rotation coordinates of one skeleton: retraction and dexp^-1 rate
        rot = ca.Function("rkmk4_rot", [r0, r1, w],
                          [ca.vertcat(*retract_sx(r0, r1)),
                           ca.vertcat(*_sx_dexp_inv(ca, r1[0], r1[1], r1[2],
                                                    w[0], w[1], w[2]))])
        c, a, d = sym["c"], sym["a"], sym["d"]
        v = v0 + c * a
        e = c * d
        xl = x0 + e
        res = [rot(x0[o:o + 3], e[o:o + 3], v[o:o + 3]) for o in offsets]
        outs = {"x": assemble([r[0] for r in res], xl), "v": v,
                "dn": assemble([r[1] for r in res], v)}
    else:
        rx = ca.vertcat(*retract_sx(r0, r1))
        q = _sx_quat_from_rotvec(ca, rx[0], rx[1], rx[2])
        rot = ca.Function("rkmk4_rot_final", [r0, r1], [rx, ca.vertcat(*q)])
        h6 = sym["h6"]
        a1, a2, a3, a4 = (sym[k] for k in ("a1", "a2", "a3", "a4"))
        d2, d3, d4 = (sym[k] for k in ("d2", "d3", "d4"))
        delta = h6 * (v0 + 2.0 * d2 + 2.0 * d3 + d4)
        v = v0 + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        xl = x0 + delta
        res = [rot(x0[o:o + 3], delta[o:o + 3]) for o in offsets]
        x = assemble([r[0] for r in res], xl)
        outs = {"x": x, "v": v, "qb": ca.vertcat(*[r[1] for r in res]),
                "total": ca.sum1(x) + ca.sum1(v)}
    return ca.Function(f"rkmk4_{kind}_{'_'.join(map(str, dofs))}", list(sym.values()),
                       list(outs.values()), list(sym), list(outs))


def _compiled(kind: str, dofs: tuple[int, ...]):
    from onorbit_cosim.symbolic.codegen import DEFAULT_FLAGS, compiled_function, default_flags

    name = f"rkmk4_{kind}_{'_'.join(map(str, dofs))}"
    # no fused multiply-add: the statements are to round as the scalar helpers' do; -O2
    # rather than the default -O1 (the same numbers: the same statements, no contraction;
    # 0.2-0.4 us less per call measured)
    flags = default_flags()
    flags = (*flags, *(("-O2",) if flags == DEFAULT_FLAGS else ()), "-ffp-contract=off")
    return compiled_function(name, lambda: _build(kind, dofs), {"kind": kind, "dofs": dofs},
                             flags=flags, sources=(__file__,))


class _Plan:
    """Flat buffers, their per-skeleton views and the bound stage functions of one set of
    skeletons (built once; a step then does no allocation and no look-ups); ``direct``: the
    C driver of the whole step (dart_direct.py), None where dartpy's calls are used."""

    def __init__(self, skels, direct: bool = True, nstage: int = 3):
        self.skels = tuple(skels)
        if nstage not in (1, 3):
            raise ValueError(f"nstage must be 3 (RKMK4) or 1 (RKMK2), got {nstage!r}")
        self.nstage = nstage  # the intermediate stages (after the first evaluation)
        dofs = tuple(int(sk.getNumDofs()) for sk in skels)
        n = sum(dofs)
        z = np.zeros
        self.x0, self.v0, self.xs, self.vs = z(n), z(n), z(n), z(n)
        # accelerations and rates of the 4 stages (d1 = v0); with one intermediate stage
        # (RKMK2) the last two of each stay zero, so the final combination's
        # h6 (v0 + 2 d2 + 2 d3 + d4) is h/3 (v0 + 2 d2) (see set_step)
        self.A = [z(n) for _ in range(4)]
        self.D = [self.v0, z(n), z(n), z(n)]
        # the result, one buffer [x; v; qb] (outputs are gathered from it in one call)
        self.res = z(2 * n + 4 * len(dofs))
        self.x, self.v, self.qb = self.res[:n], self.res[n:2 * n], self.res[2 * n:]
        # the step coefficients c of the 3 stages and h/6 of the final combination in one
        # buffer (set_step: one assignment); coef[2] is the step h they are for (NaN: none
        # yet), which the C driver's onorbit_do_step also sets (the property h reads it)
        self.coef = np.full(4, np.nan)
        self.stages = []
        for k in range(nstage):
            f = _compiled("stage", dofs)
            f.bind(inputs={"x0": self.x0, "v0": self.v0, "a": self.A[k], "d": self.D[k],
                           "c": self.coef[k:k + 1]},
                   outputs={"x": self.xs, "v": self.vs, "dn": self.D[k + 1]})
            self.stages.append(f)
        self.final = _compiled("final", dofs)
        self.final.bind(inputs={"x0": self.x0, "v0": self.v0, "a1": self.A[0],
                                "a2": self.A[1], "a3": self.A[2], "a4": self.A[3],
                                "d2": self.D[1], "d3": self.D[2], "d4": self.D[3],
                                "h6": self.coef[3:4]},
                        outputs={"x": self.x, "v": self.v, "qb": self.qb})
        self.total = self.final.outputs["total"]
        ends = np.cumsum(dofs).tolist()
        self.items = []  # per skeleton: (skeleton, views of x0, v0, xs, vs, A[0..3], x, v)
        for sk, a, b in zip(skels, [0, *ends[:-1]], ends, strict=True):
            self.items.append((sk, self.x0[a:b], self.v0[a:b], self.xs[a:b], self.vs[a:b],
                               [A[a:b] for A in self.A], self.x[a:b], self.v[a:b]))
        # the same views by phase of the step: start, stages 2-4 (with their function), end
        self.first = [(it[0], it[1], it[2], it[5][0]) for it in self.items]
        self.stage_items = [(f, [(it[0], it[3], it[4], it[5][k]) for it in self.items])
                            for k, f in enumerate(self.stages, start=1)]
        self.last = [(it[0], it[6], it[7]) for it in self.items]
        self.direct = None
        if direct:
            from onorbit_cosim.multibody.dart_direct import direct_step

            self.direct = direct_step(self)

    @property
    def h(self) -> float | None:
        """The step the coefficients are set for (None: not yet)."""
        h = float(self.coef[2])
        return None if h != h else h

    def set_step(self, h: float) -> None:
        """The stage coefficients for the step ``h`` (the C driver's onorbit_do_step sets
        the same): RKMK4 ``(h/2, h/2, h, h/6)``; RKMK2 ``(3h/4, 3h/4, h, h/3)``, the
        two-stage explicit Runge-Kutta method with ``c2 = a21 = 3/4`` and weights
        ``b = (1/3, 2/3)`` (second order: ``b1 + b2 = 1``, ``b2 c2 = 1/2``), the one whose
        weights the RKMK4 final combination gives when its last two stages are zero."""
        if self.nstage == 3:
            hh = 0.5 * h
            self.coef[:] = (hh, hh, h, h / 6.0)
        else:
            c2 = 0.75 * h
            self.coef[:] = (c2, c2, h, h / 3.0)


class RK4Lie:
    """RKMK4 on DART's forward dynamics (see the module docstring).

    ``step_many(skels, h, taus)`` advances the positions and velocities of independent
    skeletons by ``h``, each with its generalised force ``tau`` (DART coordinates, length
    6 + n, or None: the skeleton's own forces) held constant; ``step(skel, h, tau)`` does
    it for one. Per stage: one generated C call for the arithmetic of all skeletons, then
    per skeleton DART's ``setPositions``, ``setVelocities``, ``computeForwardDynamics``,
    ``getAccelerations``. The whole step is one call of a C driver that calls the same
    DART functions without dartpy's numpy <-> Eigen conversions (dart_direct.py; the same
    numbers to the last bit), unless ``direct`` is false or the driver is not available:
    then the calls go through dartpy. After a step, the plan that :meth:`step_many`
    returns holds the new state in flat buffers (the same numbers as the skeletons').
    """

    name = "rk4"
    order = 4
    nstage = 3  # intermediate stages (the first evaluation is at the step's start)

    def __init__(self, direct: bool = True):
        self._plan: _Plan | None = None
        self.direct = direct

    def plan(self, skels) -> _Plan:
        p = self._plan
        if p is None or (p.skels is not skels and (len(p.skels) != len(skels) or any(
                a is not b for a, b in zip(p.skels, skels, strict=True)))):
            p = self._plan = _Plan(skels, self.direct, self.nstage)
        return p

    def step(self, skel, h: float, tau: np.ndarray | None = None) -> None:
        self.step_many((skel,), h, (tau,))

    def step_many(self, skels, h: float, taus, outputs: bool = False) -> _Plan:
        """One RKMK4 step of every skeleton; returns the plan, whose ``x``, ``v``
        (concatenated, skeleton order) and ``qb`` (base quaternions ``[x, y, z, w]``
        of ``x``, 4 per skeleton) hold the new state, ``total[0]`` the sum of ``x`` and
        ``v`` (finite if and only if the new state is, unless the sum overflows).
        ``outputs``: then also the output work bound to ``plan.direct``
        (``DirectStep.set_outputs``; only with the driver)."""
        p = self.plan(skels)
        if p.h != h:
            p.set_step(h)
        if p.direct is not None:
            p.direct.step(taus, outputs)
            return p
        for (sk, x0, v0, a1), tau in zip(p.first, taus, strict=True):
            x0[:] = sk.getPositions()
            v0[:] = sk.getVelocities()
            if tau is not None:
                sk.setForces(tau)
            sk.computeForwardDynamics()  # positions and velocities are the skeleton's own
            a1[:] = sk.getAccelerations()
        for f, items in p.stage_items:
            f()
            for sk, xs, vs, a in items:
                sk.setPositions(xs)
                sk.setVelocities(vs)
                sk.computeForwardDynamics()
                a[:] = sk.getAccelerations()
        p.final()
        for sk, x, v in p.last:
            sk.setPositions(x)
            sk.setVelocities(v)
        return p


class RK2Lie(RK4Lie):
    """RKMK2: the second-order two-stage member of the same Munthe-Kaas family
    (``c2 = a21 = 3/4``, ``b = (1/3, 2/3)``, :meth:`_Plan.set_step`): two forward dynamics
    of DART per step instead of four, on the same generated stage and final functions and
    the same C driver (the second intermediate and the last stage are not evaluated and stay
    zero). The rotation stays on SO(3) to machine precision as with RKMK4; the error per
    step is third order in ``h`` instead of fifth. On the visual-servoing scenario at 1 ms
    it is within a few nanometres of RKMK4 (``benchmarks/bench_visual_servoing.py
    --integrators`` prints the figures); checked by
    ``tests/multibody/test_integrators.py::test_rk2_is_second_order`` and the torque-free
    symmetric top's closed form."""

    name = "rk2"
    order = 2
    nstage = 1


class DartEuler:
    """DART's built-in semi-implicit Euler (``World.step``), first order."""

    name = "dart"
    order = 1

    def step_world(self, world, skeletons, h: float, taus) -> None:
        if world.getTimeStep() != h:
            world.setTimeStep(h)
        for skel, tau in zip(skeletons, taus, strict=True):
            if tau is not None:
                skel.setForces(tau)
        world.step()
