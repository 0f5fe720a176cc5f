"""Mitsuba set-up: the newest usable libLLVM is chosen, and the scalar fallback warns once."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from translucency.errors import RenderError
from translucency.stimuli import _mitsuba


def _touch(path):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"")


def test_find_libllvm_prefers_newest_shared_library(tmp_path):
    for name in ("libLLVM-14.so.1", "libLLVM-15.so", "libLLVM.so.19.1", "libLLVM-19.so", "libLLVMCore.a"):
        _touch(tmp_path / "lib" / name)
    _touch(tmp_path / "llvm-17" / "lib" / "libLLVM.so")
    path, version = _mitsuba.find_libllvm((str(tmp_path / "lib" / "libLLVM*"), str(tmp_path / "llvm-*/lib/libLLVM*")))
    assert path.name == "libLLVM.so.19.1"
    assert version == (19, 1)


def test_find_libllvm_reads_version_from_folder(tmp_path):
    _touch(tmp_path / "llvm-17" / "lib" / "libLLVM.so")
    path, version = _mitsuba.find_libllvm((str(tmp_path / "llvm-*/lib/libLLVM*"),))
    assert version == (17,)


def test_old_llvm_is_not_used(tmp_path, monkeypatch):
    monkeypatch.delenv("DRJIT_LIBLLVM_PATH", raising=False)
    _touch(tmp_path / "libLLVM-16.so")
    patterns = (str(tmp_path / "libLLVM*"),)
    assert _mitsuba.find_libllvm(patterns)[1] == (16,)  # found, and too old
    assert _mitsuba._configure_llvm(patterns=patterns) is None
    assert "DRJIT_LIBLLVM_PATH" not in os.environ


def test_default_variant_and_unknown_variant():
    name = _mitsuba.set_variant()
    assert name in ("llvm_ad_rgb", "scalar_rgb")
    assert _mitsuba.mitsuba_module().variant() == name
    with pytest.raises(RenderError, match="unknown Mitsuba variant 'no_such_variant'"):
        _mitsuba.set_variant("no_such_variant")


def test_fallback_to_scalar_warns_once_naming_the_package():
    code = (
        "import warnings\n"
        "warnings.simplefilter('always')\n"
        "from translucency.stimuli._mitsuba import set_variant\n"
        "with warnings.catch_warnings(record=True) as w:\n"
        "    warnings.simplefilter('always')\n"
        "    a = set_variant(); b = set_variant()\n"
        "print(a, b, len(w)); print(w[0].message)\n"
    )
    env = dict(os.environ, DRJIT_LIBLLVM_PATH="/nonexistent/libLLVM.so")
    res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    first, message = res.stdout.strip().splitlines()
    assert first == "scalar_rgb scalar_rgb 1"
    assert "apt-get install libllvm19" in message and "\n" not in message
