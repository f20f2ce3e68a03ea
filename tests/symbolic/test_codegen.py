"""Compiled CasADi functions (onorbit_cosim.symbolic.codegen): the C of a long SX function
split into parts (split_body) computes what CasADi's own SX virtual machine computes."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from onorbit_cosim.symbolic import codegen


def _long_function(name: str, n_terms: int) -> ca.Function:
    """A dense SX function of two inputs with ~``n_terms`` chained nonlinear operations,
    whose intermediate values are reused far apart (so the parts must share them)."""
    x = ca.SX.sym("x", 5)
    p = ca.SX.sym("p", 3)
    terms = [x[i] for i in range(5)]
    for k in range(n_terms):
        a, b = terms[k % len(terms)], terms[(7 * k + 3) % len(terms)]
        terms.append(ca.sin(a * p[k % 3]) + ca.cos(b) * (0.5 + 0.01 * k) + ca.sqrt(1 + a * a))
    y = ca.vertcat(*terms[-4:], terms[5] - terms[len(terms) // 2])
    M = ca.reshape(ca.vertcat(*terms[-6:]), 2, 3)
    return ca.Function(name, [x, p], [y, M], ["x", "p"], ["y", "M"])


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("ONORBIT_COSIM_CACHE", str(tmp_path))
    return tmp_path


@pytest.mark.skipif(codegen.find_compiler() is None, reason="needs a C compiler")
@pytest.mark.parametrize("n_terms", [20, 700])  # ~200 and ~6000 C statements
def test_compiled_equals_casadi_virtual_machine(cache, n_terms):
    name = f"long_{n_terms}"
    fun = _long_function(name, n_terms)
    f = codegen.compiled_function(name, lambda: fun, key={"n": n_terms}, verbose=False)
    assert f.info["compiled"]
    long_enough = n_terms == 700  # SPLIT_STATEMENTS = 400 lies between
    # the short one is compiled as CasADi wrote it, the long one in parts
    assert f.info["split"] is long_enough
    c_text = next(cache.glob(f"{name}_*.c")).read_text()
    assert ("casadi_f0_part1(" in c_text) is long_enough
    rng = np.random.default_rng(3)
    for _ in range(5):
        x, p = rng.normal(size=5), rng.normal(size=3)
        f.inputs["x"][:] = x
        f.inputs["p"][:] = p
        f()
        y, M = fun(x, p)
        # the same operations in the same order; sin/cos/sqrt from the same libm, so equal
        # but for the last bit at most (CasADi's VM and the C code are compiled apart)
        np.testing.assert_allclose(f.out("y"), np.asarray(y).ravel(), rtol=1e-15, atol=1e-15)
        np.testing.assert_allclose(f.out("M"), np.asarray(M), rtol=1e-15, atol=1e-15)


def _source_and_split(name: str) -> tuple[ca.Function, str, str]:
    """A long function, CasADi's C for it and that C split into (at least 3) parts."""
    fun = _long_function(name, 700)
    cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
    cg.add(fun)
    src = cg.dump()
    split = codegen.split_body(src)
    assert split is not None and split.count("CASADI_NOINLINE void casadi_f0_part") >= 3
    return fun, src, split


def test_split_body_leaves_unexpected_code_alone():
    _, src, _ = _source_and_split("plain")
    # a statement that is not of the plain "aN=...;" / "if (res..." form: no split
    i = src.index("  return 0;\n}")
    odd = src[:i] + "  for (int k=0; k<1; ++k) w[0]=0;\n" + src[i:]
    assert codegen.split_body(odd) is None
    assert codegen.split_body(src, max_statements=10**9) is None  # short enough already


def test_generated_source_is_the_file_the_library_is_compiled_from(cache):
    """generated_source (the C a native FMU carries) without a library: generated, not
    compiled; then compiled_function with the same arguments compiles that very text."""
    fun = _long_function("shared_c", 700)
    calls = []

    def build():
        calls.append(1)
        return fun

    path = codegen.generated_source("shared_c", build, key={"n": 700})
    text = path.read_text()
    assert "casadi_f0_part1(" in text  # split as compiled_function splits it
    assert not list(cache.glob("shared_c_*.so"))
    if codegen.find_compiler() is None:  # pragma: no cover
        return
    f = codegen.compiled_function("shared_c", build, key={"n": 700}, verbose=False)
    assert Path(f.info["library"]).with_suffix(".c") == path
    assert path.read_text() == text
    assert codegen.generated_source("shared_c", build, key={"n": 700}) == path
    assert len(calls) == 2  # the last call found the cached file


@pytest.mark.skipif(codegen.find_compiler() is None, reason="needs a C compiler")
def test_split_parts_equal_the_unsplit_function_bit_for_bit(tmp_path):
    """The parts keep CasADi's statements and their order, so the split library gives the
    numbers of CasADi's own unsplit C to the last bit (the same compiler and flags): only
    where the intermediate values live changes (an array ``a[]`` instead of locals)."""
    import subprocess

    fun, src, split = _source_and_split("whole")
    meta = {"inputs": [{"name": fun.name_in(i), "shape": list(fun.size_in(i))}
                       for i in range(fun.n_in())],
            "outputs": [{"name": fun.name_out(i), "shape": list(fun.size_out(i))}
                        for i in range(fun.n_out())], "info": {}}
    libs = {}
    for tag, text in (("whole", src), ("split", split)):
        c = tmp_path / f"{tag}.c"
        c.write_text(text)
        so = tmp_path / f"{tag}.so"
        subprocess.run([codegen.find_compiler(), *codegen.DEFAULT_FLAGS, str(c), "-o", str(so),
                        "-lm"], check=True, capture_output=True)
        libs[tag] = codegen.CompiledFunction("whole", meta, library=so)
    rng = np.random.default_rng(5)
    for _ in range(20):
        x, p = rng.normal(size=5), rng.normal(size=3)
        out = {}
        for tag, f in libs.items():
            f.inputs["x"][:] = x
            f.inputs["p"][:] = p
            f()
            out[tag] = (f.out("y").copy(), f.out("M").copy())
        for a, b in zip(out["whole"], out["split"], strict=True):
            assert a.tobytes() == b.tobytes()
