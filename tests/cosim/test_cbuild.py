"""The compile-and-cache routine of the C helpers (onorbit_cosim/cosim/cbuild.py): what it
builds, when it builds, and why it gives None. Each test compiles at most two tiny sources
(about 0.1 s each) in its own cache folder."""

from __future__ import annotations

import ctypes
import subprocess
import sys
import sysconfig
import threading

import pytest

from onorbit_cosim.cosim import cbuild
from onorbit_cosim.toolchain import find_c_compiler

# (the tests that compile need a compiler, as tests/symbolic/test_codegen.py does)
needs_cc = pytest.mark.skipif(find_c_compiler() is None, reason="needs a C compiler")

LIB = "int oc_twice(int x) { return 2 * x; }\n"
EXT = r"""
#define PY_SSIZE_T_CLEAN
#include <Python.h>
static PyObject *answer(PyObject *self, PyObject *unused) { return PyLong_FromLong(42); }
static PyMethodDef methods[] = {{"answer", answer, METH_NOARGS, NULL}, {NULL, NULL, 0, NULL}};
static struct PyModuleDef def = {PyModuleDef_HEAD_INIT, "_oc_cbuild_test", NULL, -1, methods};
PyMODINIT_FUNC PyInit__oc_cbuild_test(void) { return PyModule_Create(&def); }
"""


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A fresh cache folder (ONORBIT_COSIM_CACHE, read by the package's build settings)."""
    monkeypatch.setenv("ONORBIT_COSIM_CACHE", str(tmp_path))
    monkeypatch.delenv("ONORBIT_COSIM_NO_COMPILE", raising=False)
    return tmp_path


@needs_cc
def test_library_and_extension_load_and_run(cache):
    lib = cbuild.library("oc_lib", LIB)
    assert lib is not None and cbuild.reason("oc_lib") is None
    assert lib.oc_twice(21) == 42  # the C function's own arithmetic
    mod = cbuild.extension("_oc_cbuild_test", EXT)
    assert mod is not None and mod.answer() == 42
    names = sorted(p.name for p in cache.iterdir())
    assert len(names) == 2, names  # the two objects, no temporary folder left
    assert any(n.endswith(sysconfig.get_config_var("EXT_SUFFIX")) for n in names)


@needs_cc
def test_cache_hit_does_not_compile(cache, monkeypatch):
    path = cbuild.shared_object("oc_lib", LIB)
    stamp = path.stat().st_mtime_ns, path.stat().st_ino

    def no_compiler(*args, **kwargs):
        raise AssertionError("compiled although the object is in the cache")

    monkeypatch.setattr(cbuild.subprocess, "run", no_compiler)
    assert cbuild.shared_object("oc_lib", LIB) == path
    assert (path.stat().st_mtime_ns, path.stat().st_ino) == stamp
    # another flag, another source: another file (which would need the compiler)
    for kw in ({"flags": (*cbuild.FLAGS, "-ffp-contract=off")}, {"libraries": ("m",)}):
        with pytest.raises(AssertionError):
            cbuild.shared_object("oc_lib", LIB, **kw)
    with pytest.raises(AssertionError):
        cbuild.shared_object("oc_lib", LIB + "\n")


@needs_cc
def test_two_concurrent_builds(cache, monkeypatch):
    """Both builders find no file and compile at the same time (a barrier holds each
    compiler until the other has started); both get the same whole file, which loads."""
    run, barrier = subprocess.run, threading.Barrier(2, timeout=30)

    def together(*args, **kwargs):
        barrier.wait()
        return run(*args, **kwargs)

    monkeypatch.setattr(cbuild.subprocess, "run", together)
    out: list = [None, None]

    def build(i):
        out[i] = cbuild.shared_object("oc_lib", LIB)

    threads = [threading.Thread(target=build, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert out[0] is not None and out[0] == out[1]
    assert [p.name for p in cache.iterdir()] == [out[0].name]  # no temporary folder left
    assert ctypes.CDLL(str(out[0])).oc_twice(4) == 8


@needs_cc
def test_two_processes_build_at_once(cache):
    """Two interpreters build and load the same helper at once (as pytest -n 2 or a
    campaign's workers do): both succeed, one file remains."""
    code = ("from onorbit_cosim.cosim import cbuild; import sys; "
            f"lib = cbuild.library('oc_lib', {LIB!r}); "
            "sys.exit(0 if lib is not None and lib.oc_twice(5) == 10 else 1)")
    procs = [subprocess.Popen([sys.executable, "-c", code]) for _ in range(2)]
    assert [p.wait(timeout=60) for p in procs] == [0, 0]
    assert len(list(cache.iterdir())) == 1


@needs_cc
def test_compile_error_gives_reason_and_none(cache, capsys):
    assert cbuild.library("oc_bad", "int f(void) { return undefined_name; }",
                          fallback="the Python path is taken") is None
    why = cbuild.reason("oc_bad")
    assert "compiling oc_bad" in why and "undefined_name" in why  # the compiler's message
    err = capsys.readouterr().err
    assert err.startswith("onorbit_cosim: the Python path is taken: compiling oc_bad")
    with pytest.raises(cbuild.Unavailable) as e:
        cbuild.shared_object("oc_bad", "int f(void) { return undefined_name; }")
    assert e.value.failed
    assert list(cache.iterdir()) == []  # nothing half-built left behind
    assert cbuild.library("oc_gone", cache / "no-such.c", fallback="the Python path") is None
    assert "no-such.c" in cbuild.reason("oc_gone")


@pytest.mark.parametrize("absent", ["no_compile", "no_compiler", "no_python_h"])
def test_absent_tools_fall_back_quietly(cache, monkeypatch, capsys, absent):
    if absent == "no_compile":
        monkeypatch.setenv("ONORBIT_COSIM_NO_COMPILE", "1")
        expect = "ONORBIT_COSIM_NO_COMPILE"
    elif absent == "no_compiler":
        monkeypatch.setenv("CC", str(cache / "no-such-cc"))
        expect = "no C compiler"
    else:
        monkeypatch.setattr(cbuild.sysconfig, "get_paths", lambda: {"include": str(cache)})
        expect = "no Python.h"
    assert cbuild.extension("_oc_cbuild_test", EXT, fallback="the Python path") is None
    assert expect in cbuild.reason("_oc_cbuild_test")
    assert capsys.readouterr().err == ""  # an ordinary absence is not reported
    if absent != "no_python_h":
        assert cbuild.library("oc_lib", LIB) is None
    assert list(cache.iterdir()) == []
