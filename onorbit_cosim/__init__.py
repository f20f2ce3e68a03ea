"""onorbit-cosim: co-simulation of on-orbit servicing robots.

One obvious way in::

    import onorbit_cosim
    result = onorbit_cosim.run("ets7-gravity-gradient", until=100.0)
    t, rpy = result.signal("att.rpy")  # base roll, pitch, yaw about LVLH [rad]
"""


def _version() -> str:
    """The installed distribution's version (pyproject.toml is its one source)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("onorbit-cosim")
    except PackageNotFoundError:  # a source tree on sys.path that was never installed
        return "0+unknown"


__version__ = _version()


def _native_build_settings():
    """(C compiler or None, cache folder) for the engine's C helpers (cosim/cbuild.py:
    fmu_step, master_loop, ...): the same as for the generated CasADi code."""
    from .symbolic.codegen import cache_dir, find_compiler

    return find_compiler(), cache_dir()


def _configure_engine() -> None:
    # the engine (cosim/) imports nothing above it; the package tells it how to compile
    try:
        from .cosim import cbuild
    except ImportError:  # the partial copy of the package inside a Python FMU (fmu_export)
        pass
    else:
        cbuild.build_settings = _native_build_settings


_configure_engine()


def run(scenario, **kwargs):
    """Run a scenario (bundled name, path, dict or Scenario); see :func:`onorbit_cosim.api.run`."""
    from .api import run as _run

    return _run(scenario, **kwargs)


def open_result(path):
    """Reopen a results folder written by a run."""
    from .cosim.results import Result

    return Result.open(path)


def __getattr__(name):
    # ``onorbit_cosim.campaign(...)``: the campaign package is callable (runs a campaign)
    if name == "campaign":
        import importlib

        return importlib.import_module(".campaign", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
