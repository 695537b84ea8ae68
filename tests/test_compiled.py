"""Generated C code compiled into the cache (mpcvs.compiled): one source, or one object per
Function compiled in parallel and linked; the values against CasADi's own evaluation."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from mpcvs.compiled import CompiledFunction, NativeCode, c_compiler, compile_library, generated_source
from mpcvs.errors import CompilationError

pytestmark = pytest.mark.skipif(c_compiler() is None, reason="no C compiler")


def _functions() -> list[ca.Function]:
    x, y = ca.SX.sym("x", 3), ca.SX.sym("y", 2)
    f = ca.Function("part_f", [x, y], [ca.sin(x) * ca.sumsqr(y), ca.fmax(x[0], y[1])], ["x", "y"], ["a", "b"])
    g = ca.Function("part_g", [x], [ca.densify(ca.jacobian(ca.exp(x) * x[1], x))], ["x"], ["j"])
    return [f, g]


def test_parts_compiled_in_parallel_and_linked_evaluate_as_casadi(tmp_path, monkeypatch):
    monkeypatch.setenv("MPCVS_CACHE_DIR", str(tmp_path))
    functions = _functions()
    sources = [generated_source([f], {"casadi_int": "long long int"}, name=f"mpcvs_test_{i}")
               for i, f in enumerate(functions)]
    library = compile_library(sources, "parts", "-O1")
    assert library.parent == tmp_path and compile_library(sources, "parts", "-O1") == library  # cached
    rng = np.random.default_rng(0)
    for function in functions:
        native = CompiledFunction(function, "c", NativeCode.load(function, library))
        reference = CompiledFunction(function, "casadi")
        for _ in range(5):
            values = [rng.normal(size=buffer.size) for buffer in native.inputs]
            for got, want in zip(native(*values), reference(*values)):
                np.testing.assert_allclose(got, want, rtol=1e-14, atol=1e-15)


def test_parts_with_the_same_helper_prefix_do_not_link(tmp_path, monkeypatch):
    """The parts must be generated with different names: the helpers CasADi defines (``sq``,
    ``fmax``) carry the generator's name, and two parts of one name define them twice."""
    monkeypatch.setenv("MPCVS_CACHE_DIR", str(tmp_path))
    sources = [generated_source([f]) for f in _functions()]
    with pytest.raises(CompilationError, match="compiling clash failed"):
        compile_library(sources, "clash", "-O1")
