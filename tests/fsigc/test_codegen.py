"""CasADi functions compiled to C: results against CasADi's own evaluation, the cache, errors."""

from __future__ import annotations

import casadi
import numpy as np
import pytest

import fsigc.codegen as codegen
from fsigc.codegen import CompiledFunction, KernelError, build_kernel


def small_function(name="fsigc_test_small", scale=2.0):
    x = casadi.SX.sym("x", 3)
    p = casadi.SX.sym("p", 2, 2)
    out = casadi.vertcat(scale * x[0] * p[0, 1] + casadi.sin(x[1]), casadi.tanh(x[2]))
    return casadi.Function(name, [x, p], [out, p @ x[:2] @ x[:2].T])


def test_outputs_equal_casadis_evaluation(tmp_path):
    fn = small_function()
    k = CompiledFunction(fn, tmp_path)
    rng = np.random.default_rng(0)
    for _ in range(5):
        x = rng.normal(size=3)
        p = rng.normal(size=(2, 2))
        k.inputs[0][:] = x
        k.inputs[1][:] = p.ravel(order="F")  # column-major, as CasADi stores it
        k()
        ref = fn(x, p)
        np.testing.assert_allclose(k.outputs[0], np.asarray(ref[0]).ravel(), rtol=1e-14)
        np.testing.assert_allclose(
            k.outputs[1].reshape(2, 2, order="F"), np.asarray(ref[1]), rtol=1e-14
        )


def test_an_unchanged_function_reuses_its_build_and_a_new_one_replaces_it(tmp_path):
    first = build_kernel(small_function(), tmp_path)
    stamp = first.stat().st_mtime_ns
    again = build_kernel(small_function(), tmp_path)  # another object, the same code
    assert again == first and first.stat().st_mtime_ns == stamp
    changed = build_kernel(small_function(scale=3.0), tmp_path)
    assert changed != first and changed.is_file()
    assert not first.exists()  # the earlier version's build is removed


def test_sparse_outputs_are_refused(tmp_path):
    x = casadi.SX.sym("x", 2)
    fn = casadi.Function("fsigc_test_sparse", [x], [casadi.diag(x)])
    with pytest.raises(KernelError, match="output 0 is sparse"):
        CompiledFunction(fn, tmp_path)


def test_missing_compiler_is_a_named_error(tmp_path, monkeypatch):
    monkeypatch.setattr(codegen, "_BUILT", {})
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    with pytest.raises(KernelError, match="cannot run the C compiler"):
        build_kernel(small_function(), tmp_path)


def test_compiler_failure_carries_the_command(tmp_path, monkeypatch):
    monkeypatch.setattr(codegen, "_BUILT", {})
    monkeypatch.setenv("CC", "false")  # runs, prints nothing, fails
    with pytest.raises(KernelError, match="compiling the kernel 'fsigc_test_small' failed"):
        build_kernel(small_function(), tmp_path)
    assert not list(tmp_path.glob("*.so"))  # nothing half-built is left to be loaded
