"""The two code-generation backends: the compiled C functions against the plain-Python ones.

Both are printed from the same sympy expressions by different printers (``sympy.ccode`` compiled by
gcc; ``lambdify`` run by CPython), so agreement to round-off on random inputs checks the C printing,
the argument packing and the output order. Tolerance: 1e-12 relative to the largest output of the
call (the outputs are O(1) to O(100) sums of a few thousand products; both evaluate in IEEE double).
"""

from __future__ import annotations

import numpy as np
import pytest

from aeromanip.modelling import UAMModel, codegen
from aeromanip.modelling.derivation import ARGUMENTS
from aeromanip.params import ConfigError
from aeromanip.types import State

# The argument groups of each generated function; arm_mcg is the leading part of arm_terms.
GROUPS = dict(ARGUMENTS, arm_mcg=ARGUMENTS["arm_terms"])


def test_c_and_python_backends_agree_to_round_off(paper_cfg, monkeypatch):
    compiled = UAMModel(paper_cfg.uam, "paper")
    if compiled._fn.backend != "c":
        pytest.skip("no working C compiler: only the Python backend exists here")
    monkeypatch.setenv("AEROMANIP_CODEGEN", "python")
    python = UAMModel(paper_cfg.uam, "paper")
    assert python._fn.backend == "python"
    assert set(compiled._fn) == set(python._fn) == set(GROUPS)
    n = paper_cfg.uam.n_joints
    rng = np.random.default_rng(11)
    for _ in range(50):
        args = {"q": rng.uniform(-2, 2, n), "dq": 3 * rng.normal(size=n), "ddq": 5 * rng.normal(size=n)}
        args |= {"w": rng.normal(size=3), "dw": 5 * rng.normal(size=3), "f_z": (rng.uniform(0, 90),)}
        for name, groups in GROUPS.items():
            a = np.asarray(compiled._fn[name](*[args[g] for g in groups]))
            b = np.asarray(python._fn[name](*[args[g] for g in groups]))
            assert a.shape == b.shape, name
            err = np.abs(a - b).max() / max(1.0, np.abs(b).max())
            assert err <= 1e-12, f"{name}: C and Python differ by {err:.2e} (relative)"


def test_compiled_function_checks_its_argument_count(paper_cfg):
    model = UAMModel(paper_cfg.uam, "paper")
    if model._fn.backend != "c":
        pytest.skip("no working C compiler")
    with pytest.raises(TypeError, match="expected 1 argument groups, got 2"):
        model._fn["uav_terms"]([0.0], [0.0])


def test_unknown_backend_names_the_variable(monkeypatch):
    monkeypatch.setenv("AEROMANIP_CODEGEN", "fortran")
    with pytest.raises(ConfigError, match="AEROMANIP_CODEGEN: expected c, python or auto, got 'fortran'"):
        codegen.default_backend()


def test_missing_compiler_falls_back_to_python_or_names_the_fix(monkeypatch):
    monkeypatch.setenv("CC", "/nonexistent/cc")
    monkeypatch.setenv("AEROMANIP_CODEGEN", "auto")
    with pytest.warns(RuntimeWarning, match="fall back to plain Python"):
        assert codegen.default_backend() == "python"
    monkeypatch.setenv("AEROMANIP_CODEGEN", "c")
    with pytest.raises(ConfigError, match="install gcc"):
        codegen.default_backend()


def test_function_that_does_not_compile_falls_back_to_python(tmp_path, monkeypatch):
    """A compiler that passes the probe but fails on one generated file: a RuntimeWarning naming the
    function, and the plain-Python function in its place, equal to the closed form x·y + sin(x) (1e-15)."""
    import sympy as sp

    from aeromanip import native

    if not native.compiler_works():
        pytest.skip("no working C compiler: the C backend is never tried")

    def broken(c_path, lib_path):
        raise RuntimeError(f"compiling {c_path} failed")

    monkeypatch.setenv("AEROMANIP_CACHE", str(tmp_path))
    monkeypatch.setattr(codegen, "compile_c", broken)
    x, y = sp.symbols("x y")
    spec = codegen.FunctionSpec(args=[[x, y]], outputs=[x * y + sp.sin(x)], doc="f(x, y)")
    fns = codegen.GeneratedFunctions("broken_cc_test", ["f"], lambda name: spec, backend="c")
    with pytest.warns(RuntimeWarning, match="f falls back to plain Python"):
        f = fns["f"]
    value = f(np.array([0.7, 2.0]))
    assert abs(float(np.asarray(value).ravel()[0]) - (0.7 * 2.0 + np.sin(0.7))) <= 1e-15


@pytest.mark.parametrize("backend", ["c", "python"])
def test_reaction_rows_equal_one_call_per_row(paper_cfg, monkeypatch, backend):
    """A block evaluation runs the very same function on each row: equal to the single calls exactly
    (C: one compiled call per row at an offset; Python: the generated function per row)."""
    monkeypatch.setenv("AEROMANIP_CODEGEN", backend)
    model = UAMModel(paper_cfg.uam, "paper")
    if model._fn.backend != backend:
        pytest.skip("no working C compiler: only the Python backend exists here")
    n, rows = paper_cfg.uam.n_joints, 7
    rng = np.random.default_rng(5)
    q, dq, ddq = rng.uniform(-2, 2, (rows, n)), rng.normal(size=(rows, n)), rng.normal(size=(rows, n))
    omega, domega, f_z = rng.normal(size=(rows, 3)), rng.normal(size=(rows, 3)), rng.uniform(0, 90, rows)
    force, torque = model.reaction_wrench_rows(q, dq, ddq, omega, domega, f_z)
    assert force.shape == torque.shape == (rows, 3)
    for i in range(rows):
        s = State(pos=np.zeros(3), vel=np.zeros(3), euler=np.zeros(3), omega=omega[i], q=q[i], dq=dq[i])
        f, tau = model.reaction_wrench(s, ddq[i], domega[i], f_z[i])
        np.testing.assert_array_equal(force[i], f)
        np.testing.assert_array_equal(torque[i], tau)
