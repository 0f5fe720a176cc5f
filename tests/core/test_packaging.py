"""pyproject.toml declares what the package imports, and its Python floor is true."""

from __future__ import annotations

import ast
import re
import sys
import tomllib
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]

# import name -> distribution name, where they differ
_DISTRIBUTION = {
    "markdown_it": "markdown-it-py",
    "PIL": "pillow",
    "skimage": "scikit-image",
    "sklearn": "scikit-learn",
    "pytorch_msssim": "pytorch-msssim",
    "distributed": "dask",
}


def _project():
    return tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())["project"]


def _names(requirements):
    return {re.split(r"[\[<>=!~ ;]", r, maxsplit=1)[0].lower() for r in requirements}


def _imports(top_level_only):
    found = {}
    for path in (REPO_ROOT / "translucency").rglob("*.py"):
        tree = ast.parse(path.read_text())
        nodes = tree.body if top_level_only else ast.walk(tree)
        for node in nodes:
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                if top not in sys.stdlib_module_names and top != "translucency":
                    found.setdefault(top, path.relative_to(REPO_ROOT))
    return found


def test_every_import_is_declared():
    project = _project()
    core = _names(project["dependencies"])
    extras = set().union(*(_names(v) for v in project["optional-dependencies"].values()))
    missing = {m: str(p) for m, p in _imports(False).items() if _DISTRIBUTION.get(m, m).lower() not in core | extras}
    assert not missing, f"imported but not declared in pyproject.toml: {missing}"


def test_module_level_imports_are_core_dependencies():
    # an extra may only be imported inside the function that needs it
    core = _names(_project()["dependencies"])
    eager = {m: str(p) for m, p in _imports(True).items() if _DISTRIBUTION.get(m, m).lower() not in core}
    assert not eager, f"imported at module level but only an optional extra: {eager}"


def test_dropped_dependencies_stay_out_of_the_core():
    project = _project()
    core = _names(project["dependencies"])
    assert not core & {"scikit-bio", "pingouin", "dask"}
    assert "dask" in _names(project["optional-dependencies"]["distributed"])


def test_requires_python_covers_what_the_code_uses():
    floor = re.fullmatch(r">=\s*3\.(\d+)", _project()["requires-python"])
    assert floor, "requires-python should be a plain '>=3.N'"
    uses_tomllib = any("tomllib" in p.read_text() for p in (REPO_ROOT / "translucency").rglob("*.py"))
    assert int(floor.group(1)) >= (11 if uses_tomllib else 10)


def test_render_scheduler_without_distributed_names_the_extra(monkeypatch, tmp_path):
    from translucency.errors import StimulusError
    from translucency.stimuli.batch import _Runner
    from translucency.stimuli.cache import RenderCache

    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    with pytest.raises(StimulusError, match=r"pip install 'translucency\[distributed\]'"):
        _Runner(RenderCache(tmp_path), "scalar_rgb", "tcp://127.0.0.1:9", False)


def test_the_architecture_map_names_modules_that_exist():
    """docs/architecture.md is the newcomer's map: every module path it names must be there."""
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    text = (root / "docs" / "architecture.md").read_text()
    named = set(re.findall(r"`((?:[a-z0-9_]+/)+[a-z0-9_]+\.py)", text)) | set(re.findall(r"`([a-z0-9_]+\.py)`", text))
    assert len(named) > 20
    missing = [
        p
        for p in sorted(named)
        if not any((base / p).is_file() for base in (root / "translucency", root / "translucency" / "cli", root))
    ]
    assert not missing, missing


def _system_packages(tmp_path, *, installed: bool, uid: int, apt: bool = True):
    """Run .ci/system-packages with stand-ins for dpkg-query, apt-get and id (nothing is installed)."""
    import os
    import subprocess

    bin_dir = tmp_path / "bin"
    bin_dir.mkdir(exist_ok=True)
    stubs = {
        "dpkg-query": f"printf '{'install ok installed' if installed else 'unknown ok not-installed'}'",
        "id": f"echo {uid}",
        "apt-get": f'echo "$@" >> {tmp_path}/apt.log',
    }
    for name, body in stubs.items():
        if name == "apt-get" and not apt:
            continue
        (bin_dir / name).write_text(f"#!/bin/sh\n{body}\n")
        (bin_dir / name).chmod(0o755)
    # PATH: the stand-ins, then only the tools the script needs (sh, grep)
    tools = tmp_path / "tools"
    tools.mkdir(exist_ok=True)
    for tool in ("sh", "grep"):
        if not (tools / tool).exists():
            (tools / tool).symlink_to(
                subprocess.run(
                    ["sh", "-c", f"command -v {tool}"], capture_output=True, text=True, check=True
                ).stdout.strip()
            )
    env = {**os.environ, "PATH": f"{bin_dir}:{tools}"}
    run = subprocess.run(
        [str(tools / "sh"), str(REPO_ROOT / ".ci" / "system-packages")],
        capture_output=True,
        text=True,
        env=env,
        check=False,
    )
    log = tmp_path / "apt.log"
    return run.returncode, run.stderr, log.read_text() if log.exists() else ""


def test_setup_installs_the_system_packages_as_root_and_otherwise_names_the_command(tmp_path):
    for case in "abcd":
        (tmp_path / case).mkdir()
    assert _system_packages(tmp_path / "a", installed=True, uid=1000) == (0, "", "")  # silent: nothing to do
    code, err, apt = _system_packages(tmp_path / "b", installed=False, uid=1000)
    assert code == 1 and apt == ""
    assert "sudo apt-get install -y --no-install-recommends libllvm19 chromium chromium-driver" in err
    code, err, apt = _system_packages(tmp_path / "c", installed=False, uid=0)
    assert code == 0 and apt.splitlines() == [
        "update -qq",
        "install -y --no-install-recommends libllvm19 chromium chromium-driver -qq",
    ]
    code, err, apt = _system_packages(tmp_path / "d", installed=False, uid=0, apt=False)
    assert code == 1 and "no apt-get here" in err and "SYSTEM_PACKAGES=skip" in err


def test_make_setup_runs_the_system_package_check_first():
    makefile = (REPO_ROOT / "Makefile").read_text()
    assert re.search(r"^\$\(STAMP\): pyproject\.toml Makefile \| system-packages$", makefile, re.MULTILINE)
    assert "make test" in (REPO_ROOT / ".ci" / "run").read_text()


def test_a_hanging_test_fails_with_its_stack(pytestconfig):
    # issue 31: a hang (`render --envmap` waited forever) ran into CI's time-out without a stack.
    # The `test` extra brings pytest-timeout and pyproject gives every test a generous limit.
    extra = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]["test"]
    assert any(re.match(r"pytest-timeout\b", req) for req in extra)
    assert pytestconfig.pluginmanager.hasplugin("timeout")
    assert 300 <= float(pytestconfig.getini("timeout")) <= 1800
