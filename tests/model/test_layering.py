"""The layer rules of architecture.md for the physics packages, read from the source (AST,
lazy imports inside functions included):

- only the ``slave.py`` file of a physics package imports the engine (``onorbit_cosim.cosim``),
  but for the builder of the C helpers (``onorbit_cosim.cosim.cbuild``, which imports
  nothing of the package: the engine's C helpers and the physics' share it);
- the robot model (``onorbit_cosim.model``) is the ground floor: it imports nothing of the
  package but itself, ``rotations`` and ``resources`` (where the bundled models are found,
  in a checkout or an installed wheel; it imports nothing of the package but ``toolchain``);
- the DART slave's compiled outputs do not import the slave back (the former cycle).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "onorbit_cosim"
PHYSICS = ("orbit", "perturbations", "multibody", "symbolic", "control", "vision", "model")
#: the engine's module that any module may import (a leaf: it imports nothing of the package)
SHARED = "onorbit_cosim.cosim.cbuild"


def _imports(path: Path) -> set[str]:
    """Absolute names of the onorbit_cosim modules (or packages) ``path`` imports."""
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    pkg = parts[:-1]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = list(pkg[:len(pkg) - node.level + 1]) if node.level else []
            mod = ".".join(base + ([node.module] if node.module else []))
            out.add(mod)
            out.update(f"{mod}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return {m for m in out if m == "onorbit_cosim" or m.startswith("onorbit_cosim.")}


def _engine_imports(path: Path) -> set[str]:
    """The engine modules ``path`` imports, but :data:`SHARED` (and the package
    ``onorbit_cosim.cosim`` that ``from onorbit_cosim.cosim import cbuild`` names)."""
    found = {m for m in _imports(path)
             if m == "onorbit_cosim.cosim" or m.startswith("onorbit_cosim.cosim.")}
    if SHARED in found:
        found -= {SHARED, "onorbit_cosim.cosim"}
    return found


@pytest.mark.parametrize("package", PHYSICS)
def test_only_slave_modules_import_the_engine(package):
    bad = sorted(
        str(p.relative_to(PACKAGE)) for p in (PACKAGE / package).rglob("*.py")
        if p.name != "slave.py" and _engine_imports(p))
    assert not bad, f"modules of {package}/ other than slave.py import the engine: {bad}"


def test_model_package_is_the_ground_floor():
    allowed = ("onorbit_cosim.model", "onorbit_cosim.rotations", "onorbit_cosim.resources")
    for p in (PACKAGE / "model").rglob("*.py"):
        # "onorbit_cosim" itself is the ``from .. import resources`` form: its names are
        # checked one by one
        extra = {m for m in _imports(p) if m != "onorbit_cosim"
                 and not any(m == a or m.startswith(a + ".") for a in allowed)}
        assert not extra, f"{p.relative_to(PACKAGE)} imports {sorted(extra)}"


def test_compiled_outputs_do_not_import_the_slave():
    assert "onorbit_cosim.multibody.slave" not in _imports(
        PACKAGE / "multibody" / "compiled_outputs.py")
