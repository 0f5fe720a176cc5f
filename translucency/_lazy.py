"""Subpackages that load their modules on first use.

A subpackage's ``__init__`` lists its public modules (``lazy_package``); the first attribute asked
of it (``translucency.stimuli.Material``, ``from translucency.metrics import *``) imports them all,
in the listed order, and binds their public names, exactly as the eager ``from .x import *`` chain
did. Until then importing the package (which ``translucency --help`` and ``translucency.cli.<area>``
need) costs nothing: no NumPy, pandas, FastAPI, torch or Mitsuba.

Hand-written rather than ``lazy_loader.attach``: that needs every public name listed in the
``__init__`` by hand (a second copy of each module's ``__all__`` that can go stale); this reads them
from the modules when they load.
"""

from __future__ import annotations

import importlib
import sys
from typing import Any, Callable, Mapping, Sequence

__all__ = ["lazy_package"]


def lazy_package(
    package: str, modules: Sequence[str] | Mapping[str, Sequence[str] | None]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for package ``package`` whose public API is, in order, each of
    ``modules``' names: a module's ``__all__`` where ``modules`` is a list of module names or maps
    the module to None, else the names it maps the module to."""
    if not isinstance(modules, Mapping):
        modules = dict.fromkeys(modules)
    loaded: list[str] = []
    loading: list[bool] = []

    def find(name: str) -> Any:
        # Asked again while the modules load (one of them imports a name from its own package):
        # look only in the modules, importing them in order, without binding the whole API yet.
        for sub, public in modules.items():
            module = importlib.import_module(f"{package}.{sub}")
            if name in (getattr(module, "__all__", ()) if public is None else public) and hasattr(module, name):
                return getattr(module, name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def load() -> list[str]:
        if not loaded:
            pkg = sys.modules[package]
            names: list[str] = []
            loading.append(True)
            try:
                for sub, public in modules.items():
                    module = importlib.import_module(f"{package}.{sub}")
                    for name in module.__all__ if public is None else public:
                        setattr(pkg, name, getattr(module, name))
                        names.append(name)
            finally:
                loading.clear()
            pkg.__all__ = names
            loaded.extend(names)
        return loaded

    def __getattr__(name: str) -> Any:
        if name.startswith("__") and name != "__all__":  # __path__, __file__, ...: not ours to make up
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        if loading:
            return find(name)
        load()
        pkg = sys.modules[package]
        if name in pkg.__dict__:
            return pkg.__dict__[name]
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        return sorted(set(sys.modules[package].__dict__) | set(load()))

    return __getattr__, __dir__
