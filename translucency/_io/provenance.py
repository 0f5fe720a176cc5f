"""``provenance.json`` and the running subcommand it records (and the run marker of a report folder)."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import platform
import sys
import time
from importlib import metadata
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping

from ..errors import InputFileError
from .atomic import atomic_write_json

_VERSIONED_PACKAGES = (
    "translucency",
    "mitsuba",
    "drjit",
    "numpy",
    "scipy",
    "pandas",
    "scikit-learn",
    "scikit-image",
    "statsmodels",
    "pingouin",
    "OpenEXR",
    "torch",
    "lpips",
    "pytorch-msssim",
    "pyfvvdp",
    "scikit-bio",
    "pyoidn",
)


#: set by the CLI around its handler and recorded in every ``provenance.json`` as ``translucency_command``,
#: so that a later command can tell whose folder it is asked to write into.
_RUNNING_COMMAND: list[str] = []
#: Groups whose subcommands are two words (``study design``), to read old records' command lines.
_COMMAND_GROUPS = ("study", "manifold", "analyze")


#: The marker of a run in progress in a report folder (report, demo, reproduce), removed when the
#: run has written its ``provenance.json``: a folder a killed or failed run left (index.md, work/
#: and no provenance.json) is then told apart from files translucency did not write, and resumes.
RUN_MARKER = ".translucency-run.json"


def mark_run_started(folder: str | os.PathLike, *, default: str) -> Path:
    """Write :data:`RUN_MARKER` in ``folder`` with the running subcommand (``default`` when called
    from Python rather than the command line)."""
    command = _RUNNING_COMMAND[-1] if _RUNNING_COMMAND else default
    return atomic_write_json(Path(folder) / RUN_MARKER, {"translucency_command": command})


@contextlib.contextmanager
def recording_command(name: str) -> Iterator[None]:
    """Record ``name`` as the running subcommand in the ``provenance.json`` files written meanwhile."""
    _RUNNING_COMMAND.append(name)
    try:
        yield
    finally:
        _RUNNING_COMMAND.pop()


def provenance_command(record: Mapping[str, Any]) -> str | None:
    """The subcommand that wrote a ``provenance.json`` record: its ``translucency_command``, else read
    from its command line (``[".../translucency", "render", ...]``); None when neither says."""
    name = record.get("translucency_command")
    if isinstance(name, str) and name:
        return name
    argv = record.get("command")
    if not isinstance(argv, list) or len(argv) < 2 or not all(isinstance(a, str) for a in argv):
        return None
    if Path(argv[0]).name not in ("translucency", "__main__.py"):
        return None
    words = argv[1:3] if argv[1] in _COMMAND_GROUPS and len(argv) > 2 else argv[1:2]
    return " ".join(words)


def _update_with_file(h: Any, path: str | os.PathLike) -> None:
    """Feed a file's bytes to the hash ``h``, a megabyte at a time (large files are not held in memory)."""
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)


def file_sha256(path: str | os.PathLike) -> str:
    """The SHA-256 of one file's bytes (a file's identity: backbone weights, an environment map)."""
    h = hashlib.sha256()
    _update_with_file(h, path)
    return h.hexdigest()


def hash_files(paths: Iterable[str | os.PathLike]) -> str:
    """SHA-256 over the names and bytes of ``paths`` (sorted), for provenance."""
    h = hashlib.sha256()
    for p in sorted(Path(x) for x in paths):
        h.update(p.name.encode())
        _update_with_file(h, p)
    return h.hexdigest()


def package_versions() -> dict[str, str]:
    """Installed versions of the packages whose behaviour the results depend on."""
    out = {"python": platform.python_version()}
    for name in _VERSIONED_PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return out


def write_provenance(
    out_dir: str | os.PathLike,
    *,
    config: Mapping[str, Any] | None = None,
    seeds: Mapping[str, Any] | None = None,
    inputs_hash: str | None = None,
    variant: str | None = None,
    extra: Mapping[str, Any] | None = None,
    filename: str = "provenance.json",
) -> Path:
    """Write ``out_dir/<filename>`` (default ``provenance.json``): command line, config, seeds,
    versions, variant, inputs hash, and ``extra`` keys.

    ``filename`` lets one folder hold the records of several single-file outputs
    (``distances.csv.provenance.json`` next to ``distances.csv``).
    """
    record = {
        "command": sys.argv,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "config": dict(config or {}),
        "seeds": dict(seeds or {}),
        "versions": package_versions(),
        "mitsuba_variant": variant,
        "inputs_hash": inputs_hash,
    }
    if _RUNNING_COMMAND:
        record["translucency_command"] = _RUNNING_COMMAND[-1]
    if extra:
        record.update(extra)
    return atomic_write_json(Path(out_dir) / filename, record)


def read_provenance(folder: str | os.PathLike) -> dict[str, Any]:
    """Read ``folder/provenance.json``; a missing or broken file is an :class:`InputFileError`."""
    p = Path(folder) / "provenance.json"
    try:
        return json.loads(p.read_text())
    except FileNotFoundError:
        raise InputFileError(f"{p} not found: is {folder} a folder written by translucency?") from None
    except (OSError, ValueError) as exc:
        raise InputFileError(f"{p}: cannot read provenance ({exc})") from None
