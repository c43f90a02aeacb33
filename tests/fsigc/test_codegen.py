"""CasADi functions compiled to C: results against CasADi's own evaluation, the cache, errors."""

from __future__ import annotations

import os
import shutil
import time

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
    assert first.exists()  # young: another process may still be about to load it
    os.utime(first, (time.time() - 7200.0,) * 2)
    build_kernel(small_function(scale=4.0), tmp_path)
    assert not first.exists() and changed.exists()  # an old one is removed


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


def test_a_truncated_cached_build_is_rebuilt_not_loaded(tmp_path, monkeypatch):
    path = build_kernel(small_function(), tmp_path)
    size = path.stat().st_size
    path.write_bytes(path.read_bytes()[: size // 2])  # what a power loss could leave
    monkeypatch.setattr(codegen, "_BUILT", {})  # a new process
    k = CompiledFunction(small_function(), tmp_path)
    assert k.path == path and path.stat().st_size == size
    k.inputs[0][:] = [1.0, 0.0, 0.0]
    k.inputs[1][:] = [0.0, 0.0, 1.0, 0.0]  # p[0, 1] = 1 (column-major)
    k()
    assert k.outputs[0][0] == pytest.approx(2.0)


def test_cc_and_its_real_file_share_one_build(tmp_path, monkeypatch):
    real = shutil.which("cc") or shutil.which("gcc")
    if real is None:
        pytest.fail("the tests need a C compiler (cc or gcc) on the PATH")
    monkeypatch.setenv("CC", real)
    first = build_kernel(small_function(), tmp_path)
    monkeypatch.setattr(codegen, "_BUILT", {})
    monkeypatch.setenv("CC", os.path.realpath(real))
    assert build_kernel(small_function(), tmp_path) == first


def test_buffers_cannot_be_rebound(tmp_path):
    k = CompiledFunction(small_function(), tmp_path)
    with pytest.raises(TypeError):
        k.inputs[0] = np.ones(3)


def test_an_unusable_cache_directory_is_a_named_build_error(tmp_path):
    # a cache path under a regular file cannot be created: a KernelError (so "auto" falls
    # back), not a raw OSError, naming the directory
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    with pytest.raises(KernelError, match=r"cannot build the kernel .* in .*a-file/kernels"):
        build_kernel(small_function("fsigc_test_nodir"), blocker / "kernels")


def test_a_missing_shipped_source_is_a_named_build_error(tmp_path):
    from fsigc.ccompiler import CompilerError, build_shipped

    with pytest.raises(CompilerError, match="the C source of the test step is missing"):
        build_shipped(tmp_path / "gone.c", "fsigc_gone", ("-O1",), tmp_path, "the test step")
