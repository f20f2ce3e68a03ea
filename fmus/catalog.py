"""The FMUs that ``python fmus/build.py`` builds into ``build/fmus/fmi2/`` and ``build/fmus/fmi3/``.

``PYTHON_FMUS``: Python slaves exported with :func:`onorbit_cosim.cosim.fmu_export.build_fmu`
(pythonfmu for FMI 2.0, pythonfmu3 for FMI 3.0). Keys: ``name`` (model identifier and file
name), ``slave`` ("module:Class"), ``fmi_versions``, ``build_params`` (parameters fixed at
build time, e.g. anything that sizes a port), optional ``description`` and
``project_files`` (paths relative to the repository root, bundled into the FMU for slave
modules outside the installed package).

``C_FMUS``: C source FMUs under ``fmus/testfmus/`` (see ``fmus/testfmus/specs.py``), compiled
with fmpy's CMake build helper. Keys: ``name``, ``fmi_versions``.
"""

PYTHON_FMUS = [
    dict(
        name="SimpleOrbit", slave="onorbit_cosim.orbit.slave:SimpleOrbitSlave",
        fmi_versions=("2.0", "3.0"),
        description="Simple Orbit: Kepler orbit + J2 secular drift (paper App. A, errata "
        "fixed), ECI",
    ),
    dict(
        name="Sgp4Orbit", slave="onorbit_cosim.orbit.slave:Sgp4OrbitSlave",
        fmi_versions=("2.0", "3.0"),
        description="SGP4 adaptor (sgp4 package, WGS-72, opsmode i), TEME",
    ),
    dict(
        name="CustomPath", slave="onorbit_cosim.orbit.slave:CustomPathSlave",
        fmi_versions=("2.0", "3.0"),
        description="Custom Path: C2 quintic Hermite splines through waypoints (inline JSON "
        "or file)",
    ),
    dict(
        name="Perturbation", slave="onorbit_cosim.perturbations.slave:PerturbationSlave",
        fmi_versions=("2.0", "3.0"), build_params={"max_links": 32},
        description="per-link differential gravity and gravity-gradient torque (up to 32 links), "
        "optional J2, drag and SRP, in the world frame F_g",
    ),
    dict(
        name="ExactDecay",
        slave="_slaves:ExactDecay",
        fmi_versions=("2.0", "3.0"),
        build_params={"n_extra": 2},
        description="test slave: x' = -a x + u, exact per step (tests/cosim/_slaves.py)",
        project_files=("tests/cosim/_slaves.py",),
    ),
    dict(
        name="PyGain",
        slave="_slaves:PyGain",
        fmi_versions=("2.0", "3.0"),
        build_params={},
        description="test slave: y = k u in pure Python (tests/cosim/_slaves.py)",
        project_files=("tests/cosim/_slaves.py",),
    ),
]

C_FMUS = [
    dict(name="Dahlquist", fmi_versions=("2.0", "3.0")),
    dict(name="MassSpring", fmi_versions=("2.0", "3.0")),
    dict(name="Gain", fmi_versions=("2.0", "3.0")),
    dict(name="FailAt", fmi_versions=("2.0", "3.0")),
    dict(name="Rejecting", fmi_versions=("2.0", "3.0")),
    dict(name="Feedthrough", fmi_versions=("2.0", "3.0")),
    dict(name="Terminator", fmi_versions=("2.0", "3.0")),
    dict(name="Structural", fmi_versions=("3.0",)),
    dict(name="EarlyReturn", fmi_versions=("3.0",)),
]
