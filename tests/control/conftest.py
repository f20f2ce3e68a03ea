"""Make tests/symbolic's reference helpers (Pinocchio plant, hand-built trees) importable
under ``--import-mode=importlib``."""

import sys
from pathlib import Path

_sym = str(Path(__file__).resolve().parents[1] / "symbolic")
if _sym not in sys.path:
    sys.path.insert(0, _sym)
