"""The DART slave's compiled per-step outputs (multibody/compiled_outputs.py) against DART's
own kinematics (``output_kinematics='dart'``: getWorldJacobian, getCOM, getMassMatrix), at
random states of every bundled model and of a test model with fixed and prismatic joints,
and of that model with other masses, CoMs and inertias from the same library."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from onorbit_cosim.multibody.slave import DartSlave
from onorbit_cosim.symbolic.codegen import find_compiler

from .conftest import DATA, MODELS

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="needs a C compiler "
                                "(without one the slave uses DART's own path)")

CASES = {
    "ets7": dict(model=str(MODELS["ets7"])),
    "humanoid+iss": dict(model=str(MODELS["humanoid"]),
                         target_model=str(MODELS["iss_handrail"])),
    "welded_payload": dict(model=str(DATA / "welded_payload.urdf")),
}


def _pair(params):
    made = []
    for mode in ("compiled", "dart"):
        s = DartSlave("robot", output_kinematics=mode, **params)
        s.setup_experiment(0.0, None)
        s.enter_initialization_mode()
        s.exit_initialization_mode()
        made.append(s)
    return made


def _random_state(s, rng):
    for b in s.skeletons:
        n = b.getNumDofs()
        x = np.concatenate([Rotation.random(random_state=rng).as_rotvec(),
                            rng.normal(size=3), rng.uniform(-2.0, 2.0, n - 6)])
        b.setPositions(x)
        b.setVelocities(rng.normal(size=n))


@pytest.mark.parametrize("case", list(CASES))
def test_compiled_outputs_equal_darts_own(case):
    _assert_equal_at_random_states(*_pair(CASES[case]), case)


def _assert_equal_at_random_states(fast, ref, case):
    assert all(b.fast is not None for b in fast._bodies)
    assert all(b.fast is None for b in ref._bodies)
    rng = np.random.default_rng(7)
    for _ in range(5):
        _random_state(fast, rng)
        for b_f, b_r in zip(fast.skeletons, ref.skeletons, strict=True):
            b_r.setPositions(b_f.getPositions())
            b_r.setVelocities(b_f.getVelocities())
        for b in ref._bodies:  # the state was set from outside: the held J is stale
            b.J_valid = False
        fast._write_outputs()
        ref._write_outputs()
        for key, want in ref.y.items():
            got = fast.y[key]
            # round-off of two different evaluation orders, relative to the quantity's size
            scale = max(1.0, float(np.max(np.abs(want)))) if want.size else 1.0
            assert np.allclose(got, want, rtol=0, atol=1e-13 * scale), (case, key)
        for b_f, b_r in zip(fast._bodies, ref._bodies, strict=True):
            b_r.update_jacobians()
            assert b_f.J_valid
            assert np.allclose(b_f.J, b_r.J, rtol=0, atol=1e-13 * max(1.0, np.abs(b_r.J).max()))


def test_mass_dispersed_plants_add_no_library(tmp_path, monkeypatch):
    """Masses, CoM offsets and inertias are an input of the generated function (issue
    "Campaigns"): two plants of the nominal model's structure with other inertials (a
    heavier, shifted payload; a lighter arm) load the nominal plant's library (no new .so
    in the cache), and their outputs still equal DART's own for those inertials."""
    cache = tmp_path / "cache"
    monkeypatch.setenv("ONORBIT_COSIM_CACHE", str(cache))
    nominal = DATA / "welded_payload.urdf"
    first, _ = _pair(dict(model=str(nominal)))
    libs = sorted(p.name for p in cache.rglob("*.so"))
    assert len(libs) == 1 and not first._bodies[0].fast.info["cache_hit"]
    # the Jacobian's constant entries and the places of the others, kept beside the library
    # (a library without that file: derived from the expression again, the same)
    f0 = first._bodies[0].fast
    (side,) = cache.rglob("*.jt.json")
    side.unlink()
    again, _ = _pair(dict(model=str(nominal)))
    f1 = again._bodies[0].fast
    assert f1.info["cache_hit"] and side.is_file()
    assert np.array_equal(f0.jt_index, f1.jt_index)
    assert np.array_equal(f0.jt_constant, f1.jt_constant)
    text = nominal.read_text()
    edits = [  # (nominal text, dispersed text): payload and arm inertials of the test model
        [('<origin xyz="0 0.05 0" rpy="0.2 0.1 0"/><mass value="5"/>',
          '<origin xyz="0.03 0.08 -0.02" rpy="0.2 0.1 0"/><mass value="7.5"/>'),
         ('ixx="0.3" ixy="0" ixz="0.01" iyy="0.2"', 'ixx="0.45" ixy="0.02" ixz="0.01" iyy="0.3"')],
        [('<origin xyz="0.2 0 0"/><mass value="3"/>',
          '<origin xyz="0.25 0.01 0"/><mass value="2.2"/>'),
         ('<mass value="20"/>', '<mass value="26"/>')],
    ]
    for i, pairs in enumerate(edits):
        dispersed = text
        for a, b in pairs:
            assert a in dispersed
            dispersed = dispersed.replace(a, b)
        path = tmp_path / f"dispersed{i}.urdf"
        path.write_text(dispersed)
        fast, ref = _pair(dict(model=str(path)))
        assert fast._bodies[0].fast.info["cache_hit"], i
        assert sorted(p.name for p in cache.rglob("*.so")) == libs, i
        _assert_equal_at_random_states(fast, ref, f"dispersed{i}")


def test_compiled_outputs_track_darts_own_over_a_run():
    """Same inputs, 100 steps of 1 ms: the two paths stay together (the generalised force
    of the link wrenches uses the compiled J in one and DART's J in the other).

    They differ by round-off (1e-16 relative after one step), which the motion amplifies:
    a free-floating humanoid under random joint torques separates nearby trajectories,
    measured 1e-16 after 10 steps, 9e-13 after 100 and 4e-11 after 300; hence 1e-10
    relative at 100 steps (a wrong Jacobian column or sign shows up at 1e-3 after one)."""
    fast, ref = _pair(CASES["humanoid+iss"])
    for s in (fast, ref):
        rng = np.random.default_rng(3)  # the same inputs for both
        for k in sorted(s.u):
            s.u[k][:] = 0.05 * rng.normal(size=s.u[k].size)
    for i in range(100):
        fast.do_step(i * 1e-3, 1e-3)
        ref.do_step(i * 1e-3, 1e-3)
    for key, want in ref.y.items():
        scale = max(1.0, float(np.max(np.abs(want)))) if want.size else 1.0
        assert np.allclose(fast.y[key], want, rtol=0, atol=1e-10 * scale), key
