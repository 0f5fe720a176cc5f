"""The one place that sets up Mitsuba: ``DRJIT_LIBLLVM_PATH`` and the variant.

Dr.Jit's LLVM backend loads ``$DRJIT_LIBLLVM_PATH`` when it is set, otherwise the first
``libLLVM.so`` it finds, which on these machines may be LLVM 14, 15 or 16: those abort with
``LLVM ERROR: Cannot select ... fminimum`` (DESIGN.md, "Rendering facts"). So before the first
``import mitsuba`` we point the variable at the newest libLLVM on the machine, preferring major
version 17 or newer. Without a usable LLVM the default variant falls back to ``scalar_rgb``
(forward rendering only, about as fast on two cores) with one warning naming the Debian package.

Everybody else calls :func:`set_variant` / :func:`mitsuba_module`; nothing else imports
``mitsuba`` at module level.
"""

from __future__ import annotations

import glob
import os
import re
import threading
import warnings
from pathlib import Path
from typing import Any

from ..errors import RenderError
from .defaults import FALLBACK_VARIANT, VARIANT

__all__ = [
    "DEFAULT_VARIANT",
    "FALLBACK_VARIANT",
    "MIN_LLVM_MAJOR",
    "find_libllvm",
    "set_variant",
    "current_variant",
    "mitsuba_module",
]

DEFAULT_VARIANT = VARIANT
#: LLVM 14-16 crash in Dr.Jit's code generation on these CPUs.
MIN_LLVM_MAJOR = 17
LLVM_PACKAGE = "libllvm19"

_LLVM_GLOBS = (
    "/usr/lib/x86_64-linux-gnu/libLLVM*.so*",
    "/usr/lib/aarch64-linux-gnu/libLLVM*.so*",
    "/usr/lib/llvm-*/lib/libLLVM*.so*",
    "/usr/lib64/libLLVM*.so*",
    "/usr/local/lib/libLLVM*.so*",
    "/opt/homebrew/opt/llvm/lib/libLLVM*.dylib",
    "/usr/local/opt/llvm/lib/libLLVM*.dylib",
)

_lock = threading.Lock()
_variant: str | None = None


def _llvm_version(path: str) -> tuple[int, ...] | None:
    """Version tuple parsed from a libLLVM file name (``libLLVM-19.so``, ``libLLVM.so.19.1``,
    ``/usr/lib/llvm-17/lib/libLLVM.so``); None when it names no version."""
    name = os.path.basename(path)
    m = re.match(r"libLLVM[-.]?(\d+(?:\.\d+)*)", name)
    if m is None:
        m = re.match(r"libLLVM\.(?:so|dylib)\.(\d+(?:\.\d+)*)", name)
    if m is None:
        m = re.search(r"llvm-(\d+(?:\.\d+)*)", path)
    if m is None:
        return None
    return tuple(int(x) for x in m.group(1).split(".") if x)


def find_libllvm(patterns: tuple[str, ...] = _LLVM_GLOBS) -> tuple[Path | None, tuple[int, ...] | None]:
    """The newest shared libLLVM on the machine and its version.

    Static archives (``libLLVMCore.a``, ...) and component libraries are skipped. Returns
    ``(None, None)`` when none is found.
    """
    best: tuple[tuple[int, ...], str] | None = None
    for pattern in patterns:
        for path in glob.glob(pattern):
            name = os.path.basename(path)
            if not re.match(r"libLLVM([-.]\d|\.so|\.dylib)", name) or not os.path.isfile(path):
                continue
            version = _llvm_version(path)
            if version is None:
                continue
            if best is None or version > best[0] or (version == best[0] and len(path) < len(best[1])):
                best = (version, path)
    if best is None:
        return None, None
    return Path(best[1]), best[0]


def _configure_llvm(*, patterns: tuple[str, ...] = _LLVM_GLOBS) -> Path | None:
    """Set ``DRJIT_LIBLLVM_PATH`` (unless the user set it) to a usable libLLVM found by
    :func:`find_libllvm` in ``patterns``; return it or None."""
    user = os.environ.get("DRJIT_LIBLLVM_PATH")
    if user:
        return Path(user) if Path(user).is_file() else None
    path, version = find_libllvm(patterns)
    if path is None or version is None or version[0] < MIN_LLVM_MAJOR:
        return None
    os.environ["DRJIT_LIBLLVM_PATH"] = str(path)
    return path


def set_variant(name: str | None = None) -> str:
    """Set the Mitsuba variant (once per process; later calls may switch it) and return its name.

    Parameters
    ----------
    name : str, optional
        A Mitsuba variant (``llvm_ad_rgb``, ``scalar_rgb``, ...). None picks ``llvm_ad_rgb`` and falls
        back to ``scalar_rgb`` with one warning when no usable libLLVM (>= 17) is installed.

    Raises
    ------
    RenderError
        The variant is unknown, or an ``llvm_*`` variant was asked for explicitly without LLVM.
    """
    global _variant
    with _lock:
        if name is None and _variant is not None:
            return _variant
        llvm = _configure_llvm()
        import mitsuba as mi

        wanted = name or DEFAULT_VARIANT
        if wanted not in mi.variants():
            raise RenderError(f"unknown Mitsuba variant {wanted!r}: choose one of {', '.join(mi.variants())}")
        if wanted.startswith("llvm") and llvm is None:
            if name is not None:
                raise RenderError(
                    f"variant {wanted} needs libLLVM >= {MIN_LLVM_MAJOR}: run 'apt-get install {LLVM_PACKAGE}' "
                    "or choose --variant scalar_rgb"
                )
            warnings.warn(
                f"no libLLVM >= {MIN_LLVM_MAJOR} found; rendering with {FALLBACK_VARIANT} "
                f"(forward only): run 'apt-get install {LLVM_PACKAGE}' for {DEFAULT_VARIANT}",
                stacklevel=2,
            )
            wanted = FALLBACK_VARIANT
        try:
            mi.set_variant(wanted)
        except Exception as exc:  # Mitsuba raises ImportError/RuntimeError with long text
            if name is None and wanted != FALLBACK_VARIANT:
                warnings.warn(
                    f"{wanted} failed to start ({str(exc).splitlines()[0] if str(exc) else exc}); rendering with "
                    f"{FALLBACK_VARIANT}: run 'apt-get install {LLVM_PACKAGE}'",
                    stacklevel=2,
                )
                wanted = FALLBACK_VARIANT
                mi.set_variant(wanted)
            else:
                raise RenderError(f"cannot set Mitsuba variant {wanted}: {exc}") from None
        _variant = wanted
        return wanted


def current_variant() -> str | None:
    """The variant set so far in this process (None before :func:`set_variant`)."""
    return _variant


def mitsuba_module(variant: str | None = None) -> Any:
    """The imported ``mitsuba`` module with a variant set (``variant``, or the current/default one)."""
    if variant is not None and variant != _variant:
        set_variant(variant)
    elif _variant is None:
        set_variant(None)
    import mitsuba as mi

    return mi
