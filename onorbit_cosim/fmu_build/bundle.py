"""The part of this package that the SGP4 and Custom Path pythonfmu FMUs carry inside them.

Those two models stay in Python: SGP4 is the ``sgp4`` package (Vallado's reference code,
compiled) and Custom Path is scipy's splines (``BPoly``, ``RotationSpline``); writing them
again in C would duplicate well-kept libraries. Their FMUs instead carry every module of
ours that they import (:data:`FILES`, copied into the FMU's ``resources/``, which pythonfmu
puts on ``sys.path``), so the host needs only the third-party packages they import:
numpy, scipy, sgp4 (and pythonfmu / pythonfmu3, which the builder copies into the FMU).
In a Python that has this project the installed package is used (it is imported first).
"""

from __future__ import annotations

import shutil
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1]

#: modules of onorbit_cosim imported by orbit.slave and the FMU adapter (fmu_export)
FILES = (
    "__init__.py", "rotations.py", "cosim/__init__.py", "cosim/slave.py",
    "cosim/fmu_export.py",
    *(f"orbit/{p.name}" for p in sorted((PACKAGE / "orbit").glob("*.py"))),
)


def sources() -> list[Path]:
    return [PACKAGE / f for f in FILES]


def stage(folder: str | Path) -> Path:
    """Copy :data:`FILES` into ``folder/onorbit_cosim`` and return that folder."""
    root = Path(folder) / "onorbit_cosim"
    for f in FILES:
        dest = root / f
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(PACKAGE / f, dest)
    return root
