"""Compiled CasADi functions with an on-disk cache, called through ctypes.

Calling a ``casadi.Function`` from Python costs about 27 us whatever its size (argument
conversion); the same generated C function called through ctypes with preallocated numpy
buffers costs about 1 us (docs/architecture.md, performance notes). :func:`compiled_function`
therefore

1. hashes the model description and the code-generation options (``key``);
2. on a cache hit loads ``<cache>/<name>_<hash>.so`` without building any expression;
3. on a miss builds the SX function, generates C (``casadi.CodeGenerator``), cuts a long
   function body into parts (:func:`split_body`: GCC's compile time grows faster than
   linearly with the length of one function), compiles it with the machine's C compiler
   (``$CC``, else gcc, cc or clang: :mod:`onorbit_cosim.toolchain`; ``-O1`` by default),
   printing a message while it does, and stores
   the library and a JSON description atomically;
4. without a compiler (or with ``ONORBIT_COSIM_NO_COMPILE=1``) falls back to evaluating
   the SX function in CasADi's virtual machine (same interface, slower).

Cache directory: ``$ONORBIT_COSIM_CACHE`` or ``casadi/`` in the user cache
(``$XDG_CACHE_HOME/onorbit_cosim``, default ``~/.cache/onorbit_cosim``); compiler
flags ``$ONORBIT_COSIM_CFLAGS`` (part of the cache key). :func:`generated_source` returns the
C file of a cache entry (generating it when missing) for code compiled elsewhere: the
native controller FMU carries it (:mod:`onorbit_cosim.fmu_build.controller`).

The returned object owns one float64 buffer per input and output (``f.inputs[name]``,
``f.outputs[name]``); ``f()`` evaluates in place. Matrix outputs are stored column-major
by CasADi; :meth:`CompiledFunction.out` returns them as ``(rows, cols)`` arrays.

Tests against independent truths:

- CasADi's own virtual machine:
  ``tests/symbolic/test_codegen.py::test_compiled_equals_casadi_virtual_machine``
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

CODEGEN_VERSION = "2"  # bump when the generated code changes (2: split_body)
# -O1: on the split bodies -O2 adds ~50 % compile time and no speed (law 3 of the humanoid:
# 8.3 s / 17.5 us per call at -O1, 12.7 s / 17.8 us at -O2; law 1: 21 s / 35 us, 33 s / 35 us)
DEFAULT_FLAGS = ("-O1", "-fPIC", "-shared")


# A function body longer than this many statements is split by split_body.
SPLIT_STATEMENTS = 400

_F0_HEAD = "static int casadi_f0(const casadi_real** arg, casadi_real** res, casadi_int* iw, " \
    "casadi_real* w, int mem) {"
_DECL = re.compile(r"^  casadi_real (a\d+(?:, a\d+)*);$")
_STMT = re.compile(r"^  (?:a\d+=[^;]*|if \(res\[\d+\]!=0\) res\[\d+\]\[\d+\]=a\d+);$")
_VAR = re.compile(r"\ba(\d+)\b")


def split_body(c_source: str, max_statements: int = SPLIT_STATEMENTS) -> str | None:
    """CasADi's C for an SX function with the body of ``casadi_f0`` cut into functions of at
    most ``max_statements`` statements, or None when there is nothing to split (or the body
    is not the plain statement list this expects; then the source is compiled as it is).

    Why: an SX function becomes one straight-line C function whose thousands of scalar
    locals ``a0001...`` make GCC's register allocator superlinear: the 47k statements of
    the humanoid's law 1 take 120 s to compile at -O2 (75 % in "LRA hard reg assignment")
    and 113 s at -O1; -O0 compiles in 6 s but runs 5x slower. Here the locals become one
    array ``a[]`` in the caller, and consecutive statements move into ``noinline``
    functions taking it: law 1 then compiles in 33 s at -O2 (21 s at -O1, the default) and
    runs as fast as before (the same time per call, within the 5 % noise of this machine).
    The statements, and so the arithmetic and its order, are unchanged; only where the
    intermediate values live is."""
    lines = c_source.split("\n")
    try:
        i0 = lines.index(_F0_HEAD)
    except ValueError:
        return None
    i1 = lines.index("}", i0)
    body = lines[i0 + 1:i1]
    if not body or body[-1] != "  return 0;":
        return None
    stmts, n_vars = [], 1  # the array holds every intermediate the statements name
    for ln in body[:-1]:
        if _STMT.match(ln):
            n_vars = max(n_vars, 1 + max(int(i) for i in _VAR.findall(ln)))
            stmts.append(_VAR.sub(lambda v: f"a[{int(v.group(1))}]", ln))
        elif not _DECL.match(ln):
            return None  # not the plain statement list: leave the source alone
    if len(stmts) <= max_statements:
        return None
    parts, calls = [], []
    for k in range(0, len(stmts), max_statements):
        fn = f"casadi_f0_part{k // max_statements}"
        parts.append(f"static CASADI_NOINLINE void {fn}(const casadi_real** arg, "
                     f"casadi_real** res, casadi_int* iw, casadi_real* w, casadi_real* a) {{")
        parts += stmts[k:k + max_statements]
        parts.append("}")
        calls.append(f"  {fn}(arg, res, iw, w, a);")
    head = ["#if defined(__GNUC__)", "#define CASADI_NOINLINE __attribute__((noinline))",
            "#else", "#define CASADI_NOINLINE", "#endif"]
    f0 = [_F0_HEAD, f"  casadi_real a[{n_vars}];", *calls, "  return 0;"]
    return "\n".join(lines[:i0] + head + parts + f0 + lines[i1:])


def default_flags() -> tuple[str, ...]:
    """``$ONORBIT_COSIM_CFLAGS`` (e.g. "-O1 -fPIC -shared") or :data:`DEFAULT_FLAGS`."""
    env = os.environ.get("ONORBIT_COSIM_CFLAGS")
    return tuple(env.split()) if env else DEFAULT_FLAGS


def cache_dir() -> Path:
    """``$ONORBIT_COSIM_CACHE``, else ``casadi/`` in the user cache
    (:func:`onorbit_cosim.resources.cache_root`: ``$XDG_CACHE_HOME/onorbit_cosim`` or
    ``~/.cache/onorbit_cosim``)."""
    from onorbit_cosim.resources import cache_root

    d = os.environ.get("ONORBIT_COSIM_CACHE")
    return Path(d) if d else cache_root() / "casadi"


def find_compiler() -> str | None:
    """The C compiler (:func:`onorbit_cosim.toolchain.find_c_compiler`), None without one or
    with ``ONORBIT_COSIM_NO_COMPILE``."""
    from onorbit_cosim.toolchain import compile_disabled, find_c_compiler

    return None if compile_disabled() else find_c_compiler()


def source_digest(extra: tuple[str, ...] = ()) -> str:
    """Hash of the code that builds the expressions (this package and ``extra`` files), so a
    change of the symbolic code can never load a stale library."""
    h = hashlib.sha256()
    for path in sorted(Path(__file__).parent.glob("*.py")) + sorted(Path(p) for p in extra):
        h.update(path.read_bytes())
    return h.hexdigest()


def hash_key(key: object, sources: tuple[str, ...] = ()) -> str:
    import casadi

    text = json.dumps(key, sort_keys=True, default=str)
    text += f"|casadi={casadi.__version__}|codegen={CODEGEN_VERSION}|src={source_digest(sources)}"
    return hashlib.sha256(text.encode()).hexdigest()[:20]


class CompiledFunction:
    """One CasADi function with preallocated numpy buffers (compiled or SX fallback).

    ``info`` holds ``compiled`` (bool), ``library`` (path), ``c_bytes`` (size of the
    generated C), ``n_instructions`` (SX operations), ``compile_s``, ``cache_hit``.
    """

    def __init__(self, name: str, meta: dict, library: Path | None = None, sx_function=None):
        self.name = name
        self.meta = meta
        self.in_names = [d["name"] for d in meta["inputs"]]
        self.out_names = [d["name"] for d in meta["outputs"]]
        self.in_shapes = {d["name"]: tuple(d["shape"]) for d in meta["inputs"]}
        self.out_shapes = {d["name"]: tuple(d["shape"]) for d in meta["outputs"]}
        self.inputs = {k: np.zeros(int(np.prod(s))) for k, s in self.in_shapes.items()}
        self.outputs = {k: np.zeros(int(np.prod(s))) for k, s in self.out_shapes.items()}
        self.info = dict(meta.get("info", {}))
        self._sx = sx_function
        if library is not None:
            self._load(library)
            self.info["compiled"] = True
            self.info["library"] = str(library)
        else:
            if sx_function is None:
                raise ValueError("CompiledFunction needs a library or an SX function")
            self.info["compiled"] = False
            self._fn = self._call_sx
            self._args = ()

    def _load(self, library: Path) -> None:
        lib = ctypes.CDLL(str(library))
        self._lib = lib
        work = getattr(lib, f"{self.name}_work")
        i64 = ctypes.c_longlong
        sz = [i64(), i64(), i64(), i64()]
        work.argtypes = [ctypes.POINTER(i64)] * 4
        if work(*[ctypes.byref(s) for s in sz]) != 0:
            raise RuntimeError(f"{library}: {self.name}_work failed")
        sz_arg, sz_res, sz_iw, sz_w = (max(int(s.value), 1) for s in sz)
        self._iw = np.zeros(sz_iw, dtype=np.int64)
        self._w = np.zeros(sz_w)
        self._arg = (ctypes.c_void_p * max(sz_arg, len(self.in_names)))()
        self._res = (ctypes.c_void_p * max(sz_res, len(self.out_names)))()
        for i, k in enumerate(self.in_names):
            self._arg[i] = self.inputs[k].ctypes.data
        for i, k in enumerate(self.out_names):
            self._res[i] = self.outputs[k].ctypes.data
        fn = getattr(lib, self.name)
        fn.restype = ctypes.c_int
        self._fn = fn
        # the arguments as ready ctypes objects and no argtypes: no conversion per call
        # (1.4 instead of 2.1 us per call measured); the pointer arrays behind the first
        # two stay where they are (bind() changes their entries)
        vp = ctypes.c_void_p
        self._args = (vp(ctypes.addressof(self._arg)), vp(ctypes.addressof(self._res)),
                      vp(self._iw.ctypes.data), vp(self._w.ctypes.data), ctypes.c_int(0))

    def __call__(self) -> None:
        """Evaluate with the current contents of ``inputs`` into ``outputs``."""
        if self._fn(*self._args) != 0:
            raise RuntimeError(f"generated function {self.name} returned an error")

    def bind(self, inputs: dict | None = None, outputs: dict | None = None) -> None:
        """Use the given float64 arrays as input/output buffers from now on (no copies per
        call; e.g. a slave's own port buffers, which the master fills in place)."""
        for table, given, ptrs, names in ((self.inputs, inputs, "_arg", self.in_names),
                                          (self.outputs, outputs, "_res", self.out_names)):
            for k, a in (given or {}).items():
                if k not in table:
                    raise KeyError(f"{self.name} has no buffer {k!r}; it has {names}")
                if (not isinstance(a, np.ndarray) or a.dtype != np.float64 or a.ndim != 1
                        or not a.flags.c_contiguous or a.size != table[k].size):
                    raise ValueError(f"{self.name}: buffer {k!r} must be a contiguous float64 "
                                     f"vector of {table[k].size} values")
                table[k] = a
                if self.info.get("compiled"):
                    getattr(self, ptrs)[names.index(k)] = a.ctypes.data

    def _call_sx(self) -> int:
        res = self._sx.call([self.inputs[k] for k in self.in_names])
        for k, r in zip(self.out_names, res, strict=True):
            self.outputs[k][:] = np.asarray(r).ravel(order="F")
        return 0

    def evaluate(self, **inputs) -> dict[str, np.ndarray]:
        """Convenience (slow path): set the given inputs, evaluate, return shaped copies."""
        for k, v in inputs.items():
            if k not in self.inputs:
                raise KeyError(f"{self.name} has no input {k!r}; inputs are {self.in_names}")
            a = np.asarray(v, dtype=float)
            self.inputs[k][:] = a.ravel(order="F")
        self()
        return {k: self.out(k).copy() for k in self.out_names}

    def out(self, name: str) -> np.ndarray:
        r, c = self.out_shapes[name]
        buf = self.outputs[name]
        return buf if c == 1 else buf.reshape(c, r).T


def _cache_paths(name: str, key: object, flags: tuple[str, ...],
                 sources: tuple[str, ...]) -> tuple[str, Path, Path, Path]:
    """(digest, library, description, C source) of one cache entry."""
    digest = hash_key({"key": key, "flags": list(flags), "name": name}, sources)
    d = cache_dir()
    return digest, d / f"{name}_{digest}.so", d / f"{name}_{digest}.json", \
        d / f"{name}_{digest}.c"


def _write_c(fun, cfile: str, folder: str | Path) -> tuple[Path, bool]:
    """Generate the C of ``fun`` into ``folder/cfile``, the body split by :func:`split_body`
    when long; returns (path, split)."""
    import casadi as ca

    cg = ca.CodeGenerator(cfile, {"with_header": False})
    cg.add(fun)
    cg.generate(str(folder) + os.sep)
    csrc = Path(folder) / cfile
    split = split_body(csrc.read_text())
    if split is not None:
        csrc.write_text(split)
    return csrc, split is not None


def generated_source(
    name: str,
    build: Callable[[], object],
    key: object,
    flags: tuple[str, ...] | None = None,
    sources: tuple[str, ...] = (),
) -> Path:
    """The C file that :func:`compiled_function` compiles for the same arguments: the
    cache's copy (kept next to the library), generated into the cache when missing.

    For code that compiles the function elsewhere (a native FMU carries it in its sources):
    the same statements as the library the Python side calls, so both give the same
    numbers, and a function compiled once for Python needs no second generation."""
    flags = default_flags() if flags is None else tuple(flags)
    _, _, _, cpath = _cache_paths(name, key, flags, sources)
    if cpath.is_file():
        return cpath
    fun = build()
    if fun.name() != name:
        raise ValueError(f"build() returned function {fun.name()!r}, expected {name!r}")
    cpath.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=cpath.parent) as tmp:
        csrc, _ = _write_c(fun, cpath.name, tmp)
        os.replace(csrc, cpath)
    return cpath


def compiled_function(
    name: str,
    build: Callable[[], object],
    key: object,
    flags: tuple[str, ...] | None = None,
    verbose: bool = True,
    compile: bool = True,
    sources: tuple[str, ...] = (),
) -> CompiledFunction:
    """A :class:`CompiledFunction` for ``build()`` (a ``casadi.Function`` with dense outputs),
    from the cache when ``key`` (any JSON-able description of the model and options) and
    ``flags`` were seen before. ``sources``: further files whose text enters the key (the
    modules that build the expression, beyond this package)."""
    cc = find_compiler() if compile else None
    flags = default_flags() if flags is None else tuple(flags)
    digest, lib, meta_path, _ = _cache_paths(name, key, flags, sources)
    d = lib.parent
    if cc is not None and lib.exists() and meta_path.exists():
        t0 = time.perf_counter()
        meta = json.loads(meta_path.read_text())
        meta.setdefault("info", {})
        f = CompiledFunction(name, meta, library=lib)
        f.info["cache_hit"] = True
        f.info["load_s"] = time.perf_counter() - t0
        return f
    t0 = time.perf_counter()
    fun = build()
    if fun.name() != name:
        raise ValueError(f"build() returned function {fun.name()!r}, expected {name!r}")
    build_s = time.perf_counter() - t0
    meta = {
        "inputs": [{"name": fun.name_in(i), "shape": list(fun.size_in(i))}
                   for i in range(fun.n_in())],
        "outputs": [{"name": fun.name_out(i), "shape": list(fun.size_out(i))}
                    for i in range(fun.n_out())],
        "info": {"n_instructions": int(fun.n_instructions()), "build_s": build_s,
                 "flags": list(flags)},
    }
    for i in range(fun.n_out()):
        if fun.sparsity_out(i).nnz() != fun.sparsity_out(i).numel():
            raise ValueError(f"{name}: output {fun.name_out(i)!r} is sparse; densify it")
    if cc is None:
        if verbose:
            print(f"onorbit_cosim: no C compiler found (or ONORBIT_COSIM_NO_COMPILE set); "
                  f"{name} runs in CasADi's SX virtual machine (slower)", file=sys.stderr)
        f = CompiledFunction(name, meta, sx_function=fun)
        f.info["cache_hit"] = False
        return f
    d.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=d) as tmp:
        cfile = f"{name}_{digest}.c"
        csrc, split = _write_c(fun, cfile, tmp)
        meta["info"]["split"] = split
        c_bytes = csrc.stat().st_size
        if verbose:
            print(f"onorbit_cosim: compiling {name} ({c_bytes / 1e3:.0f} kB of C, "
                  f"{fun.n_instructions()} operations) with {Path(cc).name} "
                  f"{' '.join(flags)} into {d} ...", file=sys.stderr, flush=True)
        t1 = time.perf_counter()
        tmp_lib = Path(tmp) / f"{name}.so"
        proc = subprocess.run([cc, *flags, str(csrc), "-o", str(tmp_lib), "-lm"],
                              capture_output=True, text=True)
        compile_s = time.perf_counter() - t1
        if proc.returncode != 0:
            raise RuntimeError(f"compiling {csrc} failed:\n{proc.stderr[-2000:]}")
        meta["info"].update(c_bytes=c_bytes, compile_s=compile_s)
        os.replace(tmp_lib, lib)
        os.replace(csrc, d / cfile)  # kept for inspection (size, the book)
        tmp_meta = Path(tmp) / "meta.json"
        tmp_meta.write_text(json.dumps(meta, indent=1))
        os.replace(tmp_meta, meta_path)
    if verbose:
        print(f"onorbit_cosim: compiled {name} in {compile_s:.1f} s", file=sys.stderr)
    f = CompiledFunction(name, meta, library=lib)
    f.info["cache_hit"] = False
    return f


def compiled_exact(name: str, build: Callable[[], object], key: object,
                   sources: tuple[str, ...] = ()) -> CompiledFunction | None:
    """:func:`compiled_function` (quiet, cached) with the default flags and no fused
    multiply-adds (``-ffp-contract=off``: a target with FMA would contract ``a * b + c``),
    so that the generated C makes the roundings of the same arithmetic on Python floats:
    for the slaves whose compiled path must give their Python path's numbers bit for bit.
    None without a C compiler (the caller keeps its Python arithmetic)."""
    if find_compiler() is None:
        return None
    f = compiled_function(name, build, key, flags=(*default_flags(), "-ffp-contract=off"),
                          verbose=False, sources=sources)
    return f if f.info.get("compiled") else None
