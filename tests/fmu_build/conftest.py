"""The FMUs these tests use, built by the project's own builder (``fmus/build.py``)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def build_fmus():
    """``build_fmus(*names)`` builds those FMUs into build/fmus (stamped: no rebuild when
    current) and returns ``(name, version) -> path``."""
    name = "onorbit_fmus_build"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, ROOT / "fmus" / "build.py")
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
    build = sys.modules[name]
    out = ROOT / "build" / "fmus"

    def make(*names):
        for n in names:
            build.build_all(out, only=n, verbose=False)
        return lambda n, v: build.fmu_path(n, v, out)

    return make
