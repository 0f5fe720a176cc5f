"""Shared I/O at the edges: atomic writes and ``provenance.json``.

Every file the toolkit writes goes through :func:`atomic_write_bytes` (write a temporary file in the
same folder, fsync, rename), so a process killed at any moment leaves either the old file or the
new one, never half of one.
"""
from __future__ import annotations

import hashlib
import json
import os
import platform
import sys
import tempfile
import time
from importlib import metadata
from pathlib import Path
from typing import Any, Iterable, Mapping

from .errors import InputFileError

__all__ = [
    "atomic_write_bytes",
    "atomic_write_text",
    "atomic_write_csv",
    "atomic_write_json",
    "ensure_writable_dir",
    "hash_files",
    "package_versions",
    "write_provenance",
    "read_provenance",
    "read_csv_table",
    "json_default",
]

_VERSIONED_PACKAGES = (
    "translucency", "mitsuba", "drjit", "numpy", "scipy", "pandas", "scikit-learn",
    "scikit-image", "statsmodels", "pingouin", "OpenEXR", "torch", "lpips", "pytorch-msssim",
    "pyfvvdp", "scikit-bio", "pyoidn",
)


def ensure_writable_dir(path: str | os.PathLike) -> Path:
    """Create ``path`` (and parents) and check that files can be written in it."""
    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=p, prefix=".write-probe-", delete=True)
        probe.close()
    except OSError as exc:
        raise InputFileError(f"cannot write to output folder {p}: {exc.strerror or exc}") from None
    return p


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temporary file in the same folder, then rename)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, p)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return p


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | os.PathLike, obj: Any) -> Path:
    """Write ``obj`` as indented JSON to ``path`` atomically."""
    return atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False, default=json_default) + "\n")


def atomic_write_csv(path: str | os.PathLike, frame: "Any", **to_csv_kwargs: Any) -> Path:
    """Write a pandas DataFrame as CSV (no index unless asked) atomically."""
    to_csv_kwargs.setdefault("index", False)
    return atomic_write_text(path, frame.to_csv(**to_csv_kwargs))


def json_default(obj: Any) -> Any:
    """``json.dumps`` fallback: numpy scalars and arrays, paths; anything else is an error."""
    try:
        import numpy as np

        if isinstance(obj, np.generic):
            return obj.item()
        if isinstance(obj, np.ndarray):
            return obj.tolist()
    except ImportError:  # pragma: no cover
        pass
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def hash_files(paths: Iterable[str | os.PathLike]) -> str:
    """SHA-256 over the names and bytes of ``paths`` (sorted), for provenance."""
    h = hashlib.sha256()
    for p in sorted(Path(x) for x in paths):
        h.update(p.name.encode())
        with open(p, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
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


def read_csv_table(
    path: str | os.PathLike, columns: Iterable[str] = (), *, what: str, strings: bool = False
) -> "Any":
    """Read a CSV with a header row and check that it has ``columns`` and at least one row.

    ``strings=True`` reads every cell as text (empty cells stay ``""``) for callers that validate
    types themselves and name the row of a bad value.

    Raises
    ------
    InputFileError
        Missing, unreadable or empty file, or a missing column; the message names ``what`` and the file.
    """
    import pandas as pd

    p = Path(path)
    columns = tuple(columns)
    options = {"dtype": str, "keep_default_na": False} if strings else {}
    try:
        frame = pd.read_csv(p, **options)
    except FileNotFoundError:
        raise InputFileError(f"{what} file {p} not found") from None
    except IsADirectoryError:
        raise InputFileError(f"{what} file {p} is a folder, not a CSV file") from None
    except pd.errors.EmptyDataError:
        raise InputFileError(f"{what} file {p} is empty; it needs a header row and at least one row") from None
    except (OSError, ValueError, pd.errors.ParserError) as exc:
        raise InputFileError(f"{what} file {p} cannot be read as CSV: {exc}") from None
    frame.columns = [str(c).strip() for c in frame.columns]
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise InputFileError(f"{what} file {p} lacks column(s) {', '.join(missing)}; it needs {', '.join(columns)}")
    if frame.empty:
        raise InputFileError(f"{what} file {p} has a header but no rows")
    return frame
