"""Compile a small C helper on first use, cache it, load it: one routine for all of them.

Several hot paths call a few lines of C compiled on the user's machine (the fast caller of
generated CasADi functions, the DART RK4 driver and its built-in ``do_step``, ...). This
module is the one way they are built:

- :func:`shared_object` compiles a C source (text, or the path of a ``.c`` file) into a
  shared object ``<name>_<hash><suffix>`` in the cache folder, or finds it there. The hash
  (16 hex digits of SHA-256) covers the source, the compiler (its real path), the flags and
  libraries and the platform; with ``python=True`` (compiled against this interpreter's
  ``Python.h``: its include folder added) the include folder, ``EXT_SUFFIX`` and
  ``sys.version`` instead of the platform, and on macOS ``-undefined dynamic_lookup`` (the
  interpreter's symbols resolved at load). So a change of any of them builds a new file and
  a stale one is never loaded.
- :func:`extension` loads such an object as a CPython extension module (the source defines
  ``PyInit_<name>``; the file is named with ``EXT_SUFFIX``), :func:`library` as a ctypes
  library (``pydll=True``: a :class:`ctypes.PyDLL`, the GIL held during calls, for code
  that calls the C API). Both return None where the helper cannot be had and keep the
  reason (:func:`reason`): with ``fallback`` given, a failure (the compiler's error, a file
  that does not load) is reported on stderr as ``onorbit_cosim: <fallback>: <reason>``; the
  ordinary absences (no compiler, ``ONORBIT_COSIM_NO_COMPILE``, no ``Python.h``) are quiet.

Concurrent builds (pytest ``-n 2``, a campaign's worker processes) are safe without a lock:
each process compiles in its own temporary folder inside the cache folder and moves the
result into place with ``os.replace`` (atomic on one file system), so a process finds either
no file or a whole one; two processes that build the same file at once both compile, and the
second rename replaces a file identical in content (a process that loaded the first keeps its
mapping of it).

The compiler and the cache folder: the engine imports nothing of the package above it
(``tests/test_layers.py``), so the package sets :data:`build_settings` when it is imported
(``onorbit_cosim/__init__.py``: those of the generated CasADi code,
:func:`onorbit_cosim.symbolic.codegen.find_compiler` and ``cache_dir``, i.e. ``$CC`` or the
first of gcc, cc, clang, and ``$ONORBIT_COSIM_CACHE`` or ``~/.cache/onorbit_cosim/casadi``).
The calls in Python of the loaded code give the numbers the C gives: this module changes no
arithmetic (the flags are the caller's).

Tests (the builder's behaviour, not a number): ``tests/cosim/test_cbuild.py``.
"""

from __future__ import annotations

import ctypes
import hashlib
import importlib.machinery
import importlib.util
import os
import subprocess
import sys
import sysconfig
import tempfile
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType

#: the flags of a position-independent shared object, optimised
FLAGS = ("-O2", "-fPIC", "-shared")

#: Where helpers are built: a function of no argument returning (the C compiler, or None
#: where there is none; the cache folder). Set by the package when it is imported
#: (``onorbit_cosim/__init__.py``); None: nothing is compiled.
build_settings = None


class Unavailable(RuntimeError):
    """A helper cannot be had; ``reason`` says why, ``failed`` whether something went wrong
    (a compile error, a file that does not load) rather than a tool being absent."""

    def __init__(self, reason: str, failed: bool = False):
        super().__init__(reason)
        self.reason, self.failed = reason, failed


_reasons: dict[str, str] = {}  # name -> why the last extension() / library() gave None
_loaded: dict[tuple[str, Path], object] = {}  # loaded objects, once per process


def compile_disabled() -> bool:
    """``ONORBIT_COSIM_NO_COMPILE`` set to anything but ``""`` or ``0`` (the rule of
    :func:`onorbit_cosim.toolchain.compile_disabled`, which the engine cannot import)."""
    return os.environ.get("ONORBIT_COSIM_NO_COMPILE", "") not in ("", "0")


def python_include() -> str | None:
    """The folder of this interpreter's ``Python.h``, None where it is not installed."""
    inc = sysconfig.get_paths().get("include")
    return inc if inc and Path(inc, "Python.h").is_file() else None


def _settings() -> tuple[str, Path]:
    if compile_disabled():
        raise Unavailable("ONORBIT_COSIM_NO_COMPILE is set")
    if build_settings is None:
        raise Unavailable("no build settings (onorbit_cosim.cosim.cbuild.build_settings is "
                          "set when the package onorbit_cosim is imported)")
    cc, folder = build_settings()
    if cc is None:
        raise Unavailable("no C compiler ($CC, gcc, cc or clang)")
    return cc, Path(folder)


def shared_object(name: str, source: str | Path, *, flags: Sequence[str] = FLAGS,
                  libraries: Sequence[str] = (), python: bool = False,
                  extension: bool = False) -> Path:
    """The shared object compiled from ``source`` (C text, or a :class:`~pathlib.Path` to a
    ``.c`` file, compiled where it is) with ``flags`` and ``-l`` of each of ``libraries``,
    in the cache folder as ``<name>_<hash>.so`` (``<name>_<hash><EXT_SUFFIX>`` with
    ``extension``); compiled if it is not there yet. ``python``: against this
    interpreter's ``Python.h`` (implied by ``extension``). Raises :class:`Unavailable`."""
    cc, folder = _settings()
    python = python or extension
    flags = list(flags)
    try:
        text = source.read_bytes() if isinstance(source, Path) else source.encode()
    except OSError as e:
        raise Unavailable(f"the source of {name}: {e}", failed=True) from e
    h = hashlib.sha256(text)
    if python:
        include = python_include()
        if include is None:
            raise Unavailable(f"no Python.h in {sysconfig.get_paths().get('include')} "
                              f"(the Python development headers are not installed)")
        if sys.platform == "darwin":
            flags += ["-undefined", "dynamic_lookup"]
        h.update(f"|{os.path.realpath(cc)}|{' '.join(flags)}|{include}|"
                 f"{sysconfig.get_config_var('EXT_SUFFIX')}|{sys.version}".encode())
        flags.append(f"-I{include}")
    else:
        h.update(f"|{os.path.realpath(cc)}|{' '.join(flags)}|{sys.platform}".encode())
    libs = [f"-l{lib}" for lib in libraries]
    if libs:
        h.update(f"|{' '.join(libs)}".encode())
    suffix = (sysconfig.get_config_var("EXT_SUFFIX") or ".so") if extension else ".so"
    lib = folder / f"{name}_{h.hexdigest()[:16]}{suffix}"
    if lib.is_file():
        return lib
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=folder, prefix=f".{name}-") as tmp:
            src = source
            if not isinstance(source, Path):
                src = Path(tmp) / f"{name}.c"
                src.write_text(source)
            out = Path(tmp) / lib.name
            proc = subprocess.run([cc, *flags, str(src), "-o", str(out), *libs],
                                  capture_output=True, text=True)
            if proc.returncode != 0:
                raise Unavailable(f"compiling {name} with {cc} failed:\n{proc.stderr[-2000:]}",
                                  failed=True)
            os.replace(out, lib)  # atomically: no process ever loads half a file
    except OSError as e:
        raise Unavailable(f"building {name} in {folder}: {e}", failed=True) from e
    return lib


def _load_extension(name: str, path: Path) -> ModuleType:
    loader = importlib.machinery.ExtensionFileLoader(name, str(path))
    spec = importlib.util.spec_from_file_location(name, str(path), loader=loader)
    module = importlib.util.module_from_spec(spec)
    loader.exec_module(module)
    return module


def _get(name: str, kind: str, fallback: str | None, build_kw: dict, load):
    try:
        path = shared_object(name, **build_kw)
        key = (kind, path)
        if key not in _loaded:
            try:
                _loaded[key] = load(path)
            except (OSError, ImportError, AttributeError) as e:
                raise Unavailable(f"loading {path}: {e}", failed=True) from e
        _reasons.pop(name, None)
        return _loaded[key]
    except Unavailable as e:
        _reasons[name] = e.reason
        if fallback and e.failed:
            print(f"onorbit_cosim: {fallback}: {e.reason}", file=sys.stderr)
        return None


def extension(name: str, source: str | Path, *, flags: Sequence[str] = FLAGS,
              libraries: Sequence[str] = (), module: str | None = None,
              fallback: str | None = None) -> ModuleType | None:
    """The CPython extension module ``module`` (default ``name``; ``source`` defines
    ``PyInit_<module>``) built by :func:`shared_object` as ``name`` and loaded once per
    process; None where it cannot be had (:func:`reason` says why; a failure is printed on
    stderr after ``fallback``, what the caller does instead)."""
    return _get(name, "extension", fallback,
                {"source": source, "flags": flags, "libraries": libraries, "extension": True},
                lambda path: _load_extension(module or name, path))


def library(name: str, source: str | Path, *, flags: Sequence[str] = FLAGS,
            libraries: Sequence[str] = (), python: bool = False, pydll: bool = False,
            fallback: str | None = None) -> ctypes.CDLL | None:
    """The ctypes library built from ``source`` by :func:`shared_object` (``python``:
    against ``Python.h``), loaded once per process (``pydll``: as a :class:`ctypes.PyDLL`,
    whose functions run with the GIL held); None as for :func:`extension`."""
    return _get(name, "pydll" if pydll else "cdll", fallback,
                {"source": source, "flags": flags, "libraries": libraries, "python": python},
                ctypes.PyDLL if pydll else ctypes.CDLL)


def reason(name: str) -> str | None:
    """Why the last :func:`extension` / :func:`library` of ``name`` returned None (None
    after a success or before any call)."""
    return _reasons.get(name)
