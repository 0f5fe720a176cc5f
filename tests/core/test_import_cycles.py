"""No two modules of the package import each other (issue 32): every import statement counts,
at the top, inside a function or under ``TYPE_CHECKING``, since a reader follows all of them."""

from __future__ import annotations

import ast
from pathlib import Path

import translucency

PACKAGE = Path(translucency.__file__).parent


def _modules(root: Path) -> dict[str, Path]:
    modules = {}
    for path in root.rglob("*.py"):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        modules[".".join(parts)] = path
    return modules


def _imported(module: str, path: Path, known: dict[str, Path]) -> set[str]:
    """The package's modules that ``module`` names in an import (``from .x import y`` names x, and
    x.y where that is a module)."""
    is_package = path.name == "__init__.py"
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".") if is_package else module.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            found.add(target)
            found.update(f"{target}.{alias.name}" for alias in node.names)
    return {name for name in found if name in known and name != module}


def import_pairs(root: Path) -> list[tuple[str, str]]:
    """Pairs of modules below ``root`` (a package folder) that import each other."""
    known = _modules(root)
    graph = {module: _imported(module, path, known) for module, path in known.items()}
    return sorted({tuple(sorted((a, b))) for a, deps in graph.items() for b in deps if a in graph.get(b, ())})


def test_no_two_modules_import_each_other():
    assert import_pairs(PACKAGE) == []


def test_the_check_sees_a_pair_through_a_function_level_import(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from .b import thing\n")
    (pkg / "b.py").write_text("def f():\n    from . import a\n    return a\n")
    (pkg / "c.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .a import thing\n")
    assert import_pairs(pkg) == [("pkg.a", "pkg.b")]
