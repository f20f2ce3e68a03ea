"""Master algorithms against closed-form solutions (Python slaves; FMUs in test_fmu*.py)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sl
from cosim_test_slaves import Counter, FailAt, Rejecting

from onorbit_cosim.cosim.graph import Connection
from onorbit_cosim.cosim.library import Constant, Gain, Integrator, LinearSystem, Sum
from onorbit_cosim.cosim.master import Master, MasterError, MasterOptions, RunError

# Two masses joined by a spring-damper; the exact solution is expm(A t) x0 of the joint system.
M1, M2, K, C = 1.0, 2.0, 10.0, 0.2
A_FULL = np.array([
    [0, 1, 0, 0],
    [-K / M1, -C / M1, K / M1, C / M1],
    [0, 0, 0, 1],
    [K / M2, C / M2, -K / M2, -C / M2],
])
X0 = np.array([1.0, 0.0, 0.0, 0.0])


def two_masses():
    a = LinearSystem(
        "m1", A=A_FULL[:2, :2].tolist(), B=A_FULL[:2, 2:].tolist(), C=np.eye(2).tolist(),
        D=np.zeros((2, 2)).tolist(), x0=X0[:2].tolist(), substeps=16,
    )
    b = LinearSystem(
        "m2", A=A_FULL[2:, 2:].tolist(), B=A_FULL[2:, :2].tolist(), C=np.eye(2).tolist(),
        D=np.zeros((2, 2)).tolist(), x0=X0[2:].tolist(), substeps=16,
    )
    conns = [Connection("m1", "y", "m2", "u"), Connection("m2", "y", "m1", "u")]
    return {"m1": a, "m2": b}, conns


def run_two_masses(h, algorithm, extrapolation, stop=2.0, **kw):
    slaves, conns = two_masses()
    m = Master(slaves, conns, MasterOptions(algorithm=algorithm, step=h, stop_time=stop,
                                            extrapolation=extrapolation, **kw))
    m.run()
    return np.concatenate([slaves["m1"].y["x"], slaves["m2"].y["x"]]), m


def fitted_order(hs, errs):
    return np.polyfit(np.log(hs), np.log(errs), 1)[0]


@pytest.mark.parametrize(
    "algorithm,extrapolation,order",
    [("jacobi", 0, 1), ("gauss-seidel", 0, 1), ("jacobi", 1, 2), ("gauss-seidel", 1, 2)],
)
def test_convergence_order_two_masses(algorithm, extrapolation, order):
    exact = sl.expm(A_FULL * 2.0) @ X0
    hs = [0.02, 0.01, 0.005, 0.0025]
    errs = [np.linalg.norm(run_two_masses(h, algorithm, extrapolation)[0] - exact) for h in hs]
    # The slaves' own RK4 error (16 substeps) is ~1e-9 at the finest step, far below the
    # coupling error, so the fitted slope is the master's order.
    assert fitted_order(hs, errs) == pytest.approx(order, abs=0.15)


def test_dahlquist_split_with_feedthrough_gain():
    """x' = (k1 + k2) x split into an integrator (k1 x + u) and a gain u = k2 x."""
    k1, k2, T = -0.7, -0.5, 3.0
    exact = np.exp((k1 + k2) * T)
    errs = {}
    for alg in ("jacobi", "gauss-seidel"):
        errs[alg] = []
        hs = [0.04, 0.02, 0.01]
        for h in hs:
            integ = LinearSystem("x", A=[[k1]], B=[[1.0]], C=[[1.0]], D=[[0.0]], x0=[1.0],
                                 substeps=8)
            gain = Gain("g", k=k2)
            m = Master({"x": integ, "g": gain},
                       [Connection("x", "y", "g", "u"), Connection("g", "y", "x", "u")],
                       MasterOptions(algorithm=alg, step=h, stop_time=T))
            m.run()
            errs[alg].append(abs(integ.y["y"][0] - exact))
        assert fitted_order(hs, errs[alg]) == pytest.approx(1.0, abs=0.15)


def test_feedthrough_chain_is_exact_for_constant_input():
    """constant -> gain(2) -> gain(3) -> integrator: y(T) = 6 c T with either algorithm,
    because feedthrough outputs are refreshed in dependency order at each point."""
    for alg in ("jacobi", "gauss-seidel"):
        slaves = {
            "c": Constant("c", value=[1.5]), "g1": Gain("g1", k=2.0), "g2": Gain("g2", k=3.0),
            "i": Integrator("i"),
        }
        conns = [Connection("c", "y", "g1", "u"), Connection("g1", "y", "g2", "u"),
                 Connection("g2", "y", "i", "u")]
        m = Master(slaves, conns, MasterOptions(algorithm=alg, step=0.1, stop_time=2.0))
        m.run()
        assert slaves["i"].y["y"][0] == pytest.approx(6 * 1.5 * 2.0, rel=1e-13)


def test_multirate_exact_stop_time_and_step_counts():
    fast, slow = Counter("fast"), Counter("slow")
    m = Master({"fast": fast, "slow": slow}, [Connection("fast", "t", "slow", "u")],
               MasterOptions(step=0.001, slave_steps={"slow": 0.003}, stop_time=0.01))
    stats = m.run()
    assert fast.y["t"][0] == 0.01 and slow.y["t"][0] == 0.01  # exact, not 0.010000000000000002
    assert stats.steps == {"fast": 10, "slow": 4}  # 3 full slow steps + a final 1-tick step
    assert m.tick == pytest.approx(0.001)


def test_no_drift_over_many_steps():
    c = Counter("c")
    m = Master({"c": c}, [], MasterOptions(step=0.1, stop_time=10000.0))
    stats = m.run()
    # a float accumulator t += 0.1 ends at 10000.000000018848; integer ticks end exactly
    assert c.y["t"][0] == 10000.0 and stats.steps["c"] == 100000


def test_multirate_converges_to_exact():
    exact = sl.expm(A_FULL * 2.0) @ X0
    errs = []
    hs = [0.01, 0.005, 0.0025]
    for h in hs:
        x, _ = run_two_masses(h, "gauss-seidel", 1, slave_steps={"m2": 2 * h})
        errs.append(np.linalg.norm(x - exact))
    assert fitted_order(hs, errs) == pytest.approx(2.0, abs=0.2)


def test_rollback_without_rejection_is_bit_identical():
    a, _ = run_two_masses(0.01, "gauss-seidel", 1)
    b, m = run_two_masses(0.01, "gauss-seidel", 1, rollback=True)
    assert np.array_equal(a, b) and m.stats.rejected == 0


def test_rollback_retries_rejected_steps():
    T = 1.0
    r = Rejecting("r", h_max=0.01)
    m = Master({"r": r}, [], MasterOptions(step=0.04, base_step=0.005, stop_time=T,
                                           rollback=True))
    stats = m.run()
    assert r.y["x"][0] == pytest.approx(np.exp(-T), rel=1e-12)
    assert stats.rejected == 25 * 3  # each 0.04 step: rejected, then its two 0.02 halves
    with pytest.raises(RunError, match="rejected the step"):
        Master({"r": Rejecting("r", h_max=0.01)}, [],
               MasterOptions(step=0.04, stop_time=T)).run()


def test_rollback_needs_state_saving():
    with pytest.raises(MasterError, match="cannot: \\['c'\\]"):
        Master({"c": Constant("c")}, [], MasterOptions(rollback=True))


def test_adaptive_step_doubling_meets_tolerance():
    exact = sl.expm(A_FULL * 2.0) @ X0
    x, m = run_two_masses(0.05, "gauss-seidel", 1, adaptive=True, rtol=1e-6, atol=1e-8,
                          base_step=0.05 / 1024)
    fixed, _ = run_two_masses(0.05, "gauss-seidel", 1)
    assert np.linalg.norm(x - exact) < 0.05 * np.linalg.norm(fixed - exact)
    assert np.linalg.norm(x - exact) < 1e-4
    assert m.stats.rejected > 0


def test_algebraic_loop_is_reported_with_its_cycle():
    slaves = {"a": Gain("a", k=0.5), "b": Gain("b", k=0.5)}
    conns = [Connection("a", "y", "b", "u"), Connection("b", "y", "a", "u")]
    m = Master(slaves, conns, MasterOptions())
    cycle = r"(a\.y -> b\.y -> a\.y|b\.y -> a\.y -> b\.y)"
    with pytest.raises(MasterError, match="algebraic loop.*" + cycle):
        m.initialize()


def test_algebraic_loop_iterated_to_fixed_point():
    """y = c + 0.5 y  =>  y = 2 c, solved at every communication point."""
    slaves = {"c": Constant("c", value=[3.0]), "s": Sum("s"), "g": Gain("g", k=0.5),
              "i": Integrator("i")}
    conns = [Connection("c", "y", "s", "u1"), Connection("g", "y", "s", "u2"),
             Connection("s", "y", "g", "u"), Connection("s", "y", "i", "u")]
    m = Master(slaves, conns, MasterOptions(step=0.1, stop_time=1.0, algebraic_loops="iterate",
                                            loop_tolerance=1e-14))
    m.run()
    assert slaves["s"].y["y"][0] == pytest.approx(6.0, rel=1e-12)
    assert slaves["i"].y["y"][0] == pytest.approx(6.0, rel=1e-12)  # integral of 6 over 1 s


def test_failure_mid_run_names_slave_and_time():
    m = Master({"f": FailAt("f", t_fail=0.25)}, [], MasterOptions(step=0.1, stop_time=1.0))
    with pytest.raises(RunError, match=r"slave 'f' failed at t = 0.2 s.*simulated fault"):
        m.run()


def test_deterministic_bit_identical():
    a, _ = run_two_masses(0.01, "jacobi", 1)
    b, _ = run_two_masses(0.01, "jacobi", 1)
    assert np.array_equal(a, b)


def test_jacobi_sees_only_the_past():
    """In Jacobi the counter receives the source's value at the start of its interval."""
    src, dst = Counter("src"), Counter("dst")
    m = Master({"src": src, "dst": dst}, [Connection("src", "t", "dst", "u")],
               MasterOptions(algorithm="jacobi", step=0.1, stop_time=0.3))
    m.run()
    assert dst.y["u_seen"][0] == pytest.approx(0.2)
    src, dst = Counter("src"), Counter("dst")
    m = Master({"src": src, "dst": dst}, [Connection("src", "t", "dst", "u")],
               MasterOptions(algorithm="gauss-seidel", step=0.1, stop_time=0.3))
    m.run()
    assert dst.y["u_seen"][0] == pytest.approx(0.3)  # Gauss-Seidel: the source's new value


@pytest.mark.parametrize(
    "opts,match",
    [
        (dict(algorithm="newton"), "master.algorithm"),
        (dict(extrapolation=2), "extrapolation"),
        (dict(step=0.003, stop_time=0.01), "not a multiple"),
        (dict(stop_time=-1.0), "must be after"),
    ],
)
def test_bad_master_settings(opts, match):
    with pytest.raises(MasterError, match=match):
        Master({"c": Constant("c")}, [], MasterOptions(**opts))


def test_gauss_seidel_order_in_a_cycle_puts_feedthrough_after_its_source():
    """Listed gain-first, the cycle a -> g -> b -> a is broken at a slave without direct
    feedthrough, and the gain still steps after its source."""
    from onorbit_cosim.cosim.graph import ConnectionGraph

    slaves = {"g": Gain("g"), "b": Integrator("b"), "a": Integrator("a")}
    conns = [Connection("a", "y", "g", "u"), Connection("g", "y", "b", "u"),
             Connection("b", "y", "a", "u")]
    order = ConnectionGraph(slaves, conns).slave_order(list(slaves))
    assert order.index("a") < order.index("g") and order[0] != "g"


@pytest.mark.parametrize("extrapolation", [0, 1])
def test_multirate_feedthrough_reads_its_sources_at_its_own_time(extrapolation):
    """A slow gain (0.1 s) fed by a fast ramp (0.05 s): its output at each of its
    communication points is k t exactly, not a value from half a step earlier."""
    slaves = {"c": Constant("c", value=[1.0]), "ramp": Integrator("ramp"), "g": Gain("g", k=2.0)}
    m = Master(slaves, [Connection("c", "y", "ramp", "u"), Connection("ramp", "y", "g", "u")],
               MasterOptions(algorithm="jacobi", step=0.05, slave_steps={"g": 0.1},
                             stop_time=1.0, extrapolation=extrapolation))
    seen = []

    class Rec:
        def sample(self, name, tick, t):
            if name == "g":
                seen.append((t, slaves["g"].y["y"][0]))

    m.run(Rec())
    t, y = np.array(seen).T
    assert len(t) == 11 and t[-1] == 1.0
    np.testing.assert_allclose(y, 2 * t, rtol=1e-14, atol=1e-15)
