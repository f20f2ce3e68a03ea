"""The native (C) Simple Orbit and Perturbation FMUs, FMI 2.0 and 3.0.

Truth: the Python models, which stay the reference (:class:`SimpleOrbitSlave`,
:class:`SimpleOrbit` with other constants, :class:`PerturbationSlave` and the functions
of ``perturbations.gravity`` / ``environment``), at random inputs; fmpy's validator; the
dynamic linker (``ldd``: no libpython); a Python without this project on its path
(``-I -S``) running the FMU through fmpy's own ``simulate_fmu``.
"""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy.validation import validate_fmu
from isolated_fmpy import clean_fmpy_run
from scipy.spatial.transform import Rotation

from onorbit_cosim.cosim.fmu import FmuSlave
from onorbit_cosim.cosim.slave import SlaveError
from onorbit_cosim.fmu_build import perturbation as native_pert
from onorbit_cosim.orbit.constants import MU_EARTH
from onorbit_cosim.orbit.frames import lvlh_kinematics
from onorbit_cosim.orbit.simple_orbit import SimpleOrbit
from onorbit_cosim.orbit.slave import SimpleOrbitSlave
from onorbit_cosim.perturbations.gravity import differential_gravity, gravity_gradient_torque
from onorbit_cosim.perturbations.slave import PerturbationSlave
from onorbit_cosim.rotations import quats_to_matrices

ROOT = Path(__file__).resolve().parents[2]
VERSIONS = ("2.0", "3.0")
CAP = native_pert.MAX_LINKS
RTOL = 1e-12  # the issue's bound; the C repeats the Python arithmetic up to operation order


@pytest.fixture(scope="module")
def fmus(build_fmus):
    return build_fmus("SimpleOrbit", "Perturbation")


def _start(slave, inputs=None):
    slave.setup_experiment(0.0)
    slave.enter_initialization_mode()
    if inputs:  # the Python slave has 'acceleration' only with reference_acceleration
        names = {q.name for q in slave.port_list()}
        slave.set_start_values({k: a for k, a in inputs.items() if k in names})
    slave.exit_initialization_mode()
    return slave


# --------------------------------------------------------------------------- generic
@pytest.mark.parametrize("v", VERSIONS)
@pytest.mark.parametrize("name", ["SimpleOrbit", "Perturbation"])
def test_validates_and_links_no_python(fmus, name, v, tmp_path):
    path = fmus(name, v)
    assert validate_fmu(str(path)) == []
    with zipfile.ZipFile(path) as z:
        so = [n for n in z.namelist() if n.endswith(".so")]
        assert so == [f"binaries/{'x86_64-linux' if v == '3.0' else 'linux64'}/{name}.so"]
        z.extract(so[0], tmp_path)
    ldd = subprocess.run(["ldd", str(tmp_path / so[0])], capture_output=True, text=True,
                         check=True).stdout
    assert "python" not in ldd.lower(), ldd
    libs = {ln.split()[0] for ln in ldd.splitlines() if ln.strip()}
    assert all(lib.startswith(("linux-vdso", "libm.", "libc.", "/lib", "ld-linux"))
               for lib in libs), ldd
    # the model calls sqrt, acos ...: libm must be a dependency of its own, or the FMU
    # loads only into hosts that happen to have libm loaded (Python does; a C host not)
    assert any(lib.startswith("libm.") for lib in libs), ldd




@pytest.mark.parametrize("v", VERSIONS)
def test_runs_in_a_python_without_this_project(fmus, v):
    if shutil.which("ldd") is None:  # pragma: no cover
        pytest.fail("ldd missing")
    if v == "2.0":
        names = [f"position[{k}]" for k in (1, 2, 3)]
    else:
        names = ["position"]
    got = clean_fmpy_run(fmus("SimpleOrbit", v), {"a_km": 7000.0, "e": 0.01}, names, 2.0, 1.0)
    want = SimpleOrbit(7000e3, 0.01, np.radians(51.64), 0.0, 0.0, 0.0).state(2.0).r
    last = np.array([got[n][-1] for n in names]).ravel()
    np.testing.assert_allclose(last, want, rtol=RTOL)


# ------------------------------------------------------------------------ Simple Orbit
ORBITS = [
    dict(a_km=12000.0, e=0.3, i_deg=63.0, raan_deg=20.0, argp_deg=50.0, mean_anomaly_deg=30.0),
    dict(a_km=6878.0, e=0.0, i_deg=51.6, j2_drift=False),
    dict(a_km=9000.0, e=0.1, i_deg=98.0, j2_mean_motion=True, timing="perigee_passage",
         t_p=100.0, t_0=20.0),
    dict(a_km=40000.0, e=0.8, i_deg=5.0, raan_deg=300.0, argp_deg=10.0,
         mean_anomaly_deg=359.0),
]


@pytest.mark.parametrize("v", VERSIONS)
@pytest.mark.parametrize("params", ORBITS, ids=range(len(ORBITS)))
def test_simple_orbit_equals_python_slave(fmus, v, params):
    from onorbit_cosim.fmu_build import simple_orbit

    fmu = _start(FmuSlave("f", fmus("SimpleOrbit", v),
                          **simple_orbit.scenario_parameters(params, "f")))
    ref = _start(SimpleOrbitSlave("r", **params))
    rng = np.random.default_rng(5)
    t = 0.0
    for h in rng.uniform(1.0, 900.0, size=30):
        fmu.do_step(t, h)
        ref.do_step(t, h)
        t += h
        for port, want in ref.y.items():
            np.testing.assert_allclose(fmu.y[port], want, rtol=RTOL,
                                       atol=RTOL * np.max(np.abs(want)), err_msg=port)


@pytest.mark.parametrize("v", VERSIONS)
def test_simple_orbit_constants_are_parameters(fmus, v):
    """mu, J2, R_e of the FMU against the Python model built with the same constants."""
    mu, j2, re = 3.986e14, 2.0e-3, 6.4e6
    fmu = _start(FmuSlave("f", fmus("SimpleOrbit", v), a_km=7200.0, e=0.05, i_deg=40.0,
                          mu=mu, J2=j2, R_e=re, j2_mean_motion=True))
    orbit = SimpleOrbit(7200e3, 0.05, np.radians(40.0), 0.0, 0.0, 0.0, j2_mean_motion=True,
                        mu=mu, j2=j2, r_e=re)
    fmu.do_step(0.0, 5000.0)
    s = orbit.state(5000.0)
    np.testing.assert_allclose(fmu.y["position"], s.r, rtol=RTOL)
    np.testing.assert_allclose(fmu.y["acceleration"], s.a, rtol=RTOL)
    _, omega, _ = lvlh_kinematics(s.r, s.v, s.a, s.jerk)
    np.testing.assert_allclose(fmu.y["omega_lvlh"], omega, rtol=RTOL)
    # and it matters: the default mu puts the point elsewhere (mean motion differs)
    default = SimpleOrbit(7200e3, 0.05, np.radians(40.0), 0.0, 0.0, 0.0, j2_mean_motion=True)
    assert np.linalg.norm(default.state(5000.0).r - s.r) > 1e3


@pytest.mark.parametrize(("params", "match"), [
    ({"e": 1.5}, "'e'.*0 <= e < 1"),
    ({"a_km": 6000.0}, "perigee radius.*inside the Earth"),
    ({"timing": 1, "mean_anomaly_deg": 3.0}, "'mean_anomaly_deg'"),
    ({"timing": 7}, "'timing' = 7"),
])
def test_simple_orbit_bad_parameters_fail_naming_them(fmus, params, match):
    with pytest.raises(SlaveError, match=match):
        _start(FmuSlave("f", fmus("SimpleOrbit", "2.0"), **params))


# ------------------------------------------------------------------------ Perturbation
L = 4
MASSES = [100.0, 5.0, 20.0, 7.5]
INERTIAS = np.concatenate([
    np.diag([500.0, 800.0, 350.0]).ravel(), np.diag([2.0, 3.0, 4.0]).ravel(),
    [10.0, 1.0, -0.5, 1.0, 12.0, 0.3, -0.5, 0.3, 8.0], np.diag([0.2, 0.3, 0.4]).ravel()])
OFF = dict(differential_gravity="off", gravity_gradient=False)
TERMS = {  # each term alone, then all together
    "exact": dict(differential_gravity="exact", gravity_gradient=False),
    "linear": dict(differential_gravity="linear", gravity_gradient=False),
    "j2": dict(OFF, j2=True),
    "drag": dict(OFF, drag=True, drag_area=[1.0, 2.0, 0.5, 0.1], drag_cd=2.1),
    "drag_inertial_atmosphere": dict(OFF, drag=True, drag_area=[1.0, 2.0, 0.5, 0.1],
                                     atmosphere_corotates=False),
    "srp": dict(OFF, srp=True, srp_area=[1.0, 2.0, 3.0, 4.0], sun_direction=[0.3, -1.0, 0.2],
                srp_cr=1.8),
    "srp_shadow": dict(OFF, srp=True, srp_area=[1.0, 2.0, 3.0, 4.0], shadow=True,
                       sun_direction=[-1.0, 0.01, 0.02]),
    "gravity_gradient": dict(differential_gravity="off", gravity_gradient=True),
    "reference_acceleration": dict(OFF, reference_acceleration=True, j2=True),
    "all": dict(j2=True, drag=True, drag_area=[1.0, 2.0, 0.5, 0.1], srp=True,
                srp_area=[1.0, 2.0, 3.0, 4.0]),
}


def _inputs(seed, altitude=None):
    rng = np.random.default_rng(seed)
    pos = rng.normal(size=3)
    pos *= (6378e3 + (altitude or rng.uniform(200e3, 900e3))) / np.linalg.norm(pos)
    return {"position": pos, "velocity": rng.normal(size=3) * 4e3,
            "acceleration": -MU_EARTH * pos / np.linalg.norm(pos) ** 3 * 1.01,
            "link_com_position": rng.normal(size=3 * L) * 3.0,
            # not normalised on purpose: both sides normalise
            "link_quaternion": Rotation.random(L, random_state=seed).as_quat().ravel() * 1.3,
            "link_com_velocity": rng.normal(size=3 * L)}


def _padded(u):
    out = {}
    for k, a in u.items():
        per = {"link_com_position": 3, "link_quaternion": 4, "link_com_velocity": 3}.get(k)
        if per is None:
            out[k] = a
            continue
        full = np.zeros(per * CAP)
        if k == "link_quaternion":
            full[3::4] = 1.0
        full[: a.size] = a
        out[k] = full
    return out


def _pert_fmu(path, **params):
    fp = native_pert.scenario_parameters({"n_links": L, "masses": MASSES,
                                          "inertias": INERTIAS, **params}, CAP, "f")
    return FmuSlave("f", path, **fp)


@pytest.mark.parametrize("v", VERSIONS)
@pytest.mark.parametrize("term", list(TERMS))
def test_perturbation_equals_python_slave_per_term(fmus, v, term):
    params = TERMS[term]
    for seed in range(2):
        u = _inputs(seed)
        if term == "srp_shadow":  # behind the Earth: the links are in the shadow
            u["position"] = np.array([6.9e6, 1e3, -2e3])
        ref = PerturbationSlave("r", n_links=L, masses=MASSES, inertias=INERTIAS, **params)
        _start(ref, u)
        ref.do_step(0.0, 0.001)
        fmu = _start(_pert_fmu(fmus("Perturbation", v), **params), _padded(u))
        fmu.do_step(0.0, 0.001)
        for port in ("link_force", "link_torque"):
            got = fmu.y[port]
            want = ref.y[port].reshape(L, 3)
            assert not np.any(got[3 * L:]), "inactive links must be zero"
            scale = np.linalg.norm(want, axis=1, keepdims=True)
            if term == "j2":
                # a_J2(t + rho) - a_J2(t) is formed by subtraction in both (gravity.py):
                # the bound is relative to the terms subtracted, m |a_J2(t)| ~ 1e-2 m
                scale = np.array(MASSES)[:, None] * 2e-2
            err = np.abs(got[: 3 * L].reshape(L, 3) - want)
            assert np.all(err <= RTOL * scale + 1e-300), (term, port, err / scale)
        if term == "srp_shadow":
            assert not np.any(fmu.y["link_force"])


@pytest.mark.parametrize("v", VERSIONS)
def test_perturbation_constants_are_parameters(fmus, v):
    """mu of the FMU against the gravity functions called with that mu (independent of
    the slave, which uses the constants module)."""
    mu = 3.5e14
    u = _inputs(7)
    fmu = _start(_pert_fmu(fmus("Perturbation", v), mu=mu), _padded(u))
    fmu.do_step(0.0, 0.001)
    rho = u["link_com_position"].reshape(L, 3)
    force = np.array(MASSES)[:, None] * differential_gravity(u["position"], rho, mu)
    rot = quats_to_matrices(u["link_quaternion"].reshape(L, 4))
    torque = gravity_gradient_torque(u["position"], rho, rot, INERTIAS.reshape(L, 3, 3), mu)
    np.testing.assert_allclose(fmu.y["link_force"][: 3 * L].reshape(L, 3), force, rtol=RTOL)
    np.testing.assert_allclose(fmu.y["link_torque"][: 3 * L].reshape(L, 3), torque,
                               rtol=1e-11, atol=RTOL * np.max(np.abs(torque)))


def test_perturbation_model_parameter_is_filled_from_the_urdf(fmus):
    from onorbit_cosim.model.urdf import load_urdf

    model = ROOT / "models" / "humanoid" / "humanoid.urdf"
    tree = load_urdf(model)
    params = native_pert.scenario_parameters({"model": str(model)}, CAP, "pert")
    assert params["n_links"] == tree.n_links == 15
    np.testing.assert_array_equal(params["masses"][:15], [lk.inertial.mass for lk in tree.links])
    assert not np.any(params["masses"][15:])
    u = _inputs(3)
    u["link_com_position"] = np.random.default_rng(1).normal(size=45)
    u["link_quaternion"] = Rotation.random(15, random_state=1).as_quat().ravel()
    u["link_com_velocity"] = np.zeros(45)
    fmu = _start(FmuSlave("f", fmus("Perturbation", "2.0"), **params), _padded(u))
    ref = _start(PerturbationSlave("r", model=str(model)), u)
    fmu.do_step(0.0, 0.001)
    ref.do_step(0.0, 0.001)
    np.testing.assert_allclose(fmu.y["link_torque"][:45], ref.y["link_torque"], rtol=1e-11,
                               atol=RTOL * np.max(np.abs(ref.y["link_torque"])))


@pytest.mark.parametrize(("params", "match"), [
    (dict(masses=[100.0, -5.0, 20.0, 7.5]), r"masses\[2\] \(link 1\)"),
    (dict(n_links=40), "n_links = 40: expected 1 ... 32"),
    (dict(inertias=np.concatenate([np.diag([1.0, 1.0, 5.0]).ravel(), INERTIAS[9:]])),
     "link 0.*triangle inequality"),
    (dict(inertias=np.concatenate([np.diag([1.0, -1.0, 1.0]).ravel(), INERTIAS[9:]])),
     "link 0.*not positive definite"),
    (dict(differential_gravity=5), "differential_gravity = 5"),
])
def test_perturbation_bad_parameters_fail_naming_them(fmus, params, match):
    with pytest.raises(SlaveError, match=match):
        _start(_pert_fmu(fmus("Perturbation", "2.0"), **params), _padded(_inputs(0)))


def test_perturbation_for_a_urdf_carries_its_links(tmp_path):
    """`onorbit-cosim fmu build perturbation --model X.urdf` writes the URDF's links as the
    start values: the FMU runs in another host with no parameter set."""
    from onorbit_cosim.cli import main

    out = tmp_path / "Ets7Pert.fmu"
    model = ROOT / "models" / "ets7" / "ets7.urdf"
    assert main(["fmu", "build", "perturbation", "--model", str(model), "-o", str(out),
                 "--max-links", "7"]) == 0
    assert validate_fmu(str(out)) == []
    from onorbit_cosim.model.urdf import load_urdf

    tree = load_urdf(model)
    u = _inputs(2)
    rho = np.random.default_rng(2).normal(size=21)
    quat = Rotation.random(7, random_state=2).as_quat().ravel()
    fmu = _start(FmuSlave("f", out), {"position": u["position"], "link_com_position": rho,
                                      "link_quaternion": quat})
    fmu.do_step(0.0, 0.05)
    masses = np.array([lk.inertial.mass for lk in tree.links])
    want = masses[:, None] * differential_gravity(u["position"], rho.reshape(7, 3))
    np.testing.assert_allclose(fmu.y["link_force"].reshape(7, 3), want, rtol=RTOL)
    assert main(["fmu", "build", "perturbation", "--model", str(tmp_path / "no.urdf"),
                 "-o", str(out)]) == 2


@pytest.mark.parametrize("v", VERSIONS)
def test_perturbation_evaluates_once_per_step(fmus, v):
    """set + doStep + get, as every master does per step, evaluates the terms once (the
    strict wrappers used to refresh the outputs after the step as well: twice), and a get
    with unchanged inputs does not evaluate again; the outputs stay those of the Python
    slave. Run by fmpy's own FMU classes; the count is the FMU's local n_evaluations."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    path = fmus("Perturbation", v)
    md = read_model_description(str(path))
    vr = {var.name: var.valueReference for var in md.modelVariables}
    fmi3 = v == "3.0"
    if fmi3:
        names = ["position", "link_com_position", "link_quaternion"]
    else:
        names = [f"{k}[{i + 1}]" for k, n in (("position", 3), ("link_com_position", 3 * CAP),
                                              ("link_quaternion", 4 * CAP)) for i in range(n)]
    outs = (["link_force", "link_torque"] if fmi3 else
            [f"{k}[{i + 1}]" for k in ("link_force", "link_torque") for i in range(3 * CAP)])
    params = native_pert.scenario_parameters({"n_links": L, "masses": MASSES,
                                              "inertias": INERTIAS}, CAP, "f")
    unzip = extract(str(path))
    cls = FMU3Slave if fmi3 else FMU2Slave
    fmu = cls(guid=md.guid, unzipDirectory=unzip,
              modelIdentifier=md.coSimulation.modelIdentifier, instanceName="count")
    fmu.instantiate()
    set_real = fmu.setFloat64 if fmi3 else fmu.setReal
    get_real = ((lambda r: fmu.getFloat64(r, nValues=6 * CAP)) if fmi3 else fmu.getReal)
    get_int = fmu.getInt32 if fmi3 else fmu.getInteger

    def vrs(base, n):
        return [vr[base]] if fmi3 else [vr[f"{base}[{i + 1}]"] for i in range(n)]

    set_real(vrs("masses", CAP), list(params["masses"]))
    set_real(vrs("inertias", 9 * CAP), list(params["inertias"]))
    (fmu.setInt32 if fmi3 else fmu.setInteger)([vr["n_links"]], [L])
    if fmi3:
        fmu.enterInitializationMode(startTime=0.0)
    else:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
    in_vrs = [vr[n] for n in names]
    out_vrs = [vr[n] for n in outs]

    def inputs(seed):
        u = _padded(_inputs(seed))
        return np.concatenate([u["position"], u["link_com_position"], u["link_quaternion"]]), u

    set_real(in_vrs, list(inputs(0)[0]))
    fmu.exitInitializationMode()
    count = get_int([vr["n_evaluations"]])[0]
    t = 0.0
    for seed in range(1, 6):
        flat, u = inputs(seed)
        set_real(in_vrs, list(flat))
        fmu.doStep(currentCommunicationPoint=t, communicationStepSize=0.001)
        t += 0.001
        got = np.array(get_real(out_vrs))
        assert get_int([vr["n_evaluations"]])[0] == count + 1
        count += 1
        np.array(get_real(out_vrs))  # unchanged inputs: no evaluation
        assert get_int([vr["n_evaluations"]])[0] == count
        ref = PerturbationSlave("r", n_links=L, masses=MASSES, inertias=INERTIAS)
        _start(ref, {k: a[: {"position": 3, "link_com_position": 3 * L,
                              "link_quaternion": 4 * L}[k]] for k, a in u.items()
                     if k in ("position", "link_com_position", "link_quaternion")})
        want = np.concatenate([ref.y["link_force"], ref.y["link_torque"]])
        got = np.concatenate([got[: 3 * L], got[3 * CAP: 3 * CAP + 3 * L]])
        np.testing.assert_allclose(got, want, rtol=RTOL, atol=RTOL * np.max(np.abs(want)))
    # a get after a set, then the step: still one evaluation for that step
    set_real(in_vrs, list(inputs(9)[0]))
    get_real(out_vrs)
    fmu.doStep(currentCommunicationPoint=t, communicationStepSize=0.001)
    get_real(out_vrs)
    assert get_int([vr["n_evaluations"]])[0] == count + 1
    fmu.terminate()
    fmu.freeInstance()
    shutil.rmtree(unzip, ignore_errors=True)


def test_fmi2_real_runs_set_and_get_as_one_value_at_a_time(fmus, tmp_path):
    """fmi2_cs.c copies a run of consecutive value references of one type and causality
    (vars.h's VR_RUN) as one block: against a get of one reference at a time, with the
    Perturbation FMU's 329 consecutive Real inputs (position ... link_com_velocity), in
    order, in pieces and shuffled; a run that reaches into an output, or with a reference
    past the last, fails naming that reference, the values before it stored as a loop over
    the references stores them."""
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave

    path = fmus("Perturbation", "2.0")
    md = read_model_description(str(path))
    by_name = {v.name: v for v in md.modelVariables}
    first, last = by_name["position[1]"].valueReference, by_name[f"link_com_velocity[{3 * CAP}]"]
    inputs = list(range(first, last.valueReference + 1))
    assert len(inputs) == 9 + 10 * CAP
    assert all(md.modelVariables[vr].causality == "input" for vr in inputs)
    out0 = by_name["link_force[1]"].valueReference
    assert out0 == inputs[-1] + 1 and md.modelVariables[out0].causality == "output"
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), str(tmp_path / "x")),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="p")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    n_links = by_name["n_links"]
    (fmu.setInteger if n_links.type == "Integer" else fmu.setReal)([n_links.valueReference], [1])
    fmu.setReal([by_name["masses[1]"].valueReference], [2.0])
    fmu.setReal([by_name[f"inertias[{i}]"].valueReference for i in (1, 5, 9)], [1.0] * 3)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    rng = np.random.default_rng(7)

    def one_at_a_time(vrs):
        return [fmu.getReal([vr])[0] for vr in vrs]

    vals = rng.normal(size=len(inputs))
    vals[::7] = -0.0  # the bitwise test: -0.0 is a change from 0.0
    fmu.setReal(inputs, list(vals))
    assert one_at_a_time(inputs) == list(vals)
    assert fmu.getReal(inputs) == list(vals)
    perm = rng.permutation(len(inputs))
    new = rng.normal(size=len(inputs))
    fmu.setReal([inputs[i] for i in perm], list(new[perm]))  # shuffled: runs of length 1
    assert fmu.getReal(inputs) == list(new)
    cut = sorted(rng.choice(np.arange(1, len(inputs)), 5, replace=False))
    for a, b in zip([0, *cut], [*cut, len(inputs)], strict=True):  # consecutive pieces
        fmu.setReal(inputs[a:b], list(vals[a:b]))
    assert fmu.getReal(inputs[::-1]) == list(vals[::-1])
    # into an output: the inputs before it are stored, then the set fails
    with pytest.raises(FMICallException):
        fmu.setReal(inputs[-3:] + [out0], [1.0, 2.0, 3.0, 4.0])
    assert one_at_a_time(inputs[-3:]) == [1.0, 2.0, 3.0]
    with pytest.raises(FMICallException):  # past the last reference
        fmu.getReal(inputs[:2] + [len(md.modelVariables) + 5])
    fmu.terminate()
    fmu.freeInstance()
