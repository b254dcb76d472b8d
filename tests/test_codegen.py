"""Compile-and-cache of CasADi generated code (spaceval.control.codegen): results equal the CasADi VM's, the cache
key separates host-tuned builds by CPU, and flags the compiler rejects fall back to the portable build."""

from __future__ import annotations

import shutil

import casadi as ca
import numpy as np
import pytest

from spaceval.control import codegen

pytestmark = pytest.mark.skipif(codegen._compiler() is None, reason="no C compiler")


def _fn() -> ca.Function:
    x = ca.SX.sym("x", 3)
    return ca.Function("cg_probe", [x], [ca.vertcat(ca.sin(x[0]) * x[1], x[2] ** 3 + ca.exp(x[0] * x[2]))])


def test_compiled_matches_vm_and_is_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("SPACEVAL_CACHE", str(tmp_path))
    fn = _fn()
    f = codegen.compile_function(fn)
    assert f.class_name() == "External" and codegen.is_cached(fn)
    x = np.array([0.3, -1.2, 0.7])
    assert np.allclose(np.asarray(f(x)).ravel(), np.asarray(fn(x)).ravel(), rtol=1e-14, atol=0)


def test_host_tuned_key_covers_the_cpu(monkeypatch):
    fn = _fn()
    native = codegen.library_path(fn, codegen.DEFAULT_FLAGS)
    assert codegen.library_path(fn, codegen.PORTABLE_FLAGS) != native
    monkeypatch.setattr(codegen, "_host_id", lambda: "another cpu")
    assert codegen.library_path(fn, codegen.DEFAULT_FLAGS) != native  # another CPU: another library
    assert codegen.library_path(fn, codegen.PORTABLE_FLAGS) == codegen.library_path(fn, codegen.PORTABLE_FLAGS)


def test_rejected_default_flags_fall_back_to_the_portable_build(tmp_path, monkeypatch):
    monkeypatch.setenv("SPACEVAL_CACHE", str(tmp_path))
    bad = ("-O2", "-fPIC", "-shared", "-fno-such-option-spaceval")
    monkeypatch.setattr(codegen, "DEFAULT_FLAGS", bad)
    fn = _fn()
    f = codegen.compile_function(fn, flags=bad)
    assert f.class_name() == "External"
    assert codegen.is_cached(fn, codegen.PORTABLE_FLAGS) and not codegen.library_path(fn, bad).is_file()
    x = np.array([0.1, 0.2, 0.3])
    assert np.allclose(np.asarray(f(x)).ravel(), np.asarray(fn(x)).ravel(), rtol=1e-14, atol=0)


def test_without_compiler_the_vm_is_used(tmp_path, monkeypatch):
    monkeypatch.setenv("SPACEVAL_CACHE", str(tmp_path))
    monkeypatch.setenv("CC", "spaceval-no-such-compiler")
    assert shutil.which("spaceval-no-such-compiler") is None
    fn = _fn()
    assert codegen.compile_function(fn) is fn
