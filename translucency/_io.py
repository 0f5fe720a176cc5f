"""Shared I/O at the edges: atomic writes and ``provenance.json``.

Every file the toolkit writes goes through :func:`atomic_write_bytes` (write a temporary file in the
same folder, fsync, rename), so a process killed at any moment leaves either the old file or the
new one, never half of one. Temporary files are named ``.<name>.<pid>.<random>.tmp`` and get the
mode a plain ``open`` would (``0666`` less the umask), not ``mkstemp``'s ``0600``;
:func:`remove_stale_temporary` (called by :func:`ensure_writable_dir`) deletes those a killed
writer left. :func:`check_outputs_apart` refuses an output that would replace one of the inputs.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import platform
import re
import sys
import tempfile
import time
from importlib import metadata
from pathlib import Path
from typing import Any, Iterable, Mapping

from .errors import InputFileError, TranslucencyError

__all__ = [
    "atomic_write_bytes",
    "atomic_write_text",
    "atomic_write_csv",
    "atomic_write_json",
    "ensure_writable_dir",
    "check_outputs_apart",
    "remove_stale_temporary",
    "temporary_name_prefix",
    "check_safe_id",
    "check_inside",
    "finite_number",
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
    """Create ``path`` (and parents), check that files can be written in it, and delete the
    temporary files a killed writer left there (:func:`remove_stale_temporary`)."""
    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=p, prefix=".write-probe-", delete=True)
        probe.close()
    except OSError as exc:
        raise InputFileError(f"cannot write to output folder {p}: {exc.strerror or exc}") from None
    remove_stale_temporary(p)
    return p


def temporary_name_prefix(path: Path) -> str:
    """Prefix of the temporary files written for ``path``: ``.<name>.<pid>.`` (the pid tells a
    later run whether the writer is still alive)."""
    return f".{path.name}.{os.getpid()}."


# .<name>.<pid>.<random>.tmp (atomic_write_bytes) and .<name>.<pid>.<random>.tmp.exr (write_exr);
# the old form without a pid is .<name>.<random>.tmp.
_TEMP_RE = re.compile(r"^\..+?\.(?:(\d+)\.)?[^.]+\.tmp(?:\.exr)?$")
#: Temporary files without a live writer's pid are removed once they are this old (seconds).
_TEMP_MAX_AGE = {"no_pid": 600.0, "live_pid": 86400.0}


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return True  # exists (another user's) or unknowable: keep its file
    return True


def remove_stale_temporary(folder: str | os.PathLike) -> int:
    """Delete temporary files of killed writers in ``folder`` (not below it); their count.

    A file named with the pid of a process that no longer runs is deleted at once; one whose
    writer still runs only after a day (the pid may have been reused); one in the old form without
    a pid after ten minutes. Errors (a file another process just renamed) are ignored.
    """
    removed = 0
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return 0
    now = time.time()
    for entry in entries:
        m = _TEMP_RE.match(entry.name)
        if m is None or not entry.is_file(follow_symlinks=False):
            continue
        try:
            age = now - entry.stat(follow_symlinks=False).st_mtime
            pid = m.group(1)
            if pid is None:
                stale = age >= _TEMP_MAX_AGE["no_pid"]
            elif int(pid) == os.getpid():
                stale = False
            else:
                stale = not _pid_alive(int(pid)) or age >= _TEMP_MAX_AGE["live_pid"]
            if stale:
                os.unlink(entry.path)
                removed += 1
        except OSError:
            continue
    return removed


def _file_mode() -> int:
    """``0666`` less the process umask: the mode ``open`` would give a new file."""
    mask = None
    try:  # Linux >= 4.7 reports the umask without changing it (read each time: it may change)
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    mask = int(line.split()[1], 8)
                    break
    except (OSError, ValueError):
        mask = None
    if mask is None:
        mask = os.umask(0o022)
        os.umask(mask)
    return 0o666 & ~mask


def _resolved(path: str | os.PathLike) -> Path:
    return Path(os.path.abspath(os.path.expanduser(os.fspath(path)))).resolve()


def check_outputs_apart(
    inputs: Iterable[tuple[str, str | os.PathLike | None, Iterable[str] | None]],
    outputs: Iterable[tuple[str, str | os.PathLike | None, Iterable[str] | None]],
) -> None:
    """Refuse outputs that would replace one of the inputs, before anything is read or written.

    Parameters
    ----------
    inputs, outputs : iterables of ``(option, path, names)``
        ``option`` is the name shown in the message (``--stimuli``); ``path`` may be None (not
        given). ``names`` is None for a file; for a folder, the file names (``fnmatch`` patterns,
        relative to the folder) it is read through or that are written into it.

    Raises
    ------
    InputFileError
        An output is an input (same file or folder), an output file would replace one of the
        existing files an input folder is read through, or an output folder would write over an
        input file.
    """
    from fnmatch import fnmatch

    ins = [(opt, _resolved(p), None if n is None else tuple(n)) for opt, p, n in inputs if p is not None]
    for out_opt, out_path, out_names in outputs:
        if out_path is None:
            continue
        out = _resolved(out_path)
        for in_opt, src, in_names in ins:
            if out == src:
                raise InputFileError(
                    f"{out_opt} {out_path} is also the input {in_opt}: writing it would replace what is read; "
                    f"choose another {out_opt}"
                )
            if out_names is None and in_names is not None and out.parent == src and out.exists():
                if any(fnmatch(out.name, pat) for pat in in_names):
                    raise InputFileError(
                        f"{out_opt} {out_path} would replace {out.name} of the input {in_opt} {src}; "
                        f"choose another {out_opt}"
                    )
            if out_names is not None and in_names is None and src.parent == out:
                if any(fnmatch(src.name, pat) for pat in out_names):
                    raise InputFileError(
                        f"{out_opt} {out_path} would write over the input {in_opt} {src}; choose another {out_opt}"
                    )


_SAFE_ID = re.compile(r"^[A-Za-z0-9_.-]+$")


def check_safe_id(value: Any, *, what: str) -> str:
    """``value`` as a string if it is a safe id (``[A-Za-z0-9_.-]``, no ``..``): ids become file
    names (``<material_id>_<lighting>.exr``), so one like ``../../x`` must never reach a path.

    Raises
    ------
    InputFileError
        The id is empty or has another character; ``what`` says where it came from (file, row, column).
    """
    text = str(value)
    if not _SAFE_ID.match(text) or ".." in text:
        raise InputFileError(
            f"{what} {text!r} is not a valid id: use only letters, digits, '_', '.' and '-' (no '..')"
        )
    return text


def check_inside(root: str | os.PathLike, relative: Any, *, what: str) -> Path:
    """``root / relative`` if ``relative`` is a relative path that stays inside ``root``.

    Raises
    ------
    InputFileError
        An absolute path, a ``..`` part, or an empty value; ``what`` names the file, row and column.
    """
    text = str(relative)
    rel = Path(text)
    if not text.strip() or rel.is_absolute() or any(part == ".." for part in rel.parts) or "\x00" in text:
        raise InputFileError(f"{what} {text!r} must be a relative path inside {root} (no '..', not absolute)")
    return Path(root) / rel


def finite_number(name: str, value: Any, *, error: type[TranslucencyError] = InputFileError,
                  parse_text: bool = False) -> float:
    """``value`` as a finite float: the one check of a number argument from a request or a file.

    Parameters
    ----------
    name : str
        What the value is, as the message names it (``x``, ``event field zoom``).
    value : any
        A JSON number (``True`` and ``False`` are not numbers), or, with ``parse_text``, anything
        ``float()`` takes (a query argument such as ``"0.5"``).
    error : TranslucencyError subclass, default=InputFileError
        What to raise: the caller's area (``EditorError`` gives a 422 in the editor).
    parse_text : bool, default=False
        Parse text; the message then says the text ``is not a number`` (``is not finite``), where
        a JSON value ``must be a number`` (``must be finite``), the wordings the clients know.

    Raises
    ------
    error
        Not a number, or not finite.

    Examples
    --------
    >>> finite_number("x", "0.5", parse_text=True)
    0.5
    >>> finite_number("x", "abc", parse_text=True)
    Traceback (most recent call last):
    ...
    translucency.errors.InputFileError: x='abc' is not a number
    >>> finite_number("x", "0.5")
    Traceback (most recent call last):
    ...
    translucency.errors.InputFileError: x='0.5' must be a number
    >>> finite_number("zoom", float("inf"))
    Traceback (most recent call last):
    ...
    translucency.errors.InputFileError: zoom=inf must be finite
    """
    if parse_text:
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise error(f"{name}={value!r} is not a number") from None
        if not math.isfinite(number):
            raise error(f"{name}={value!r} is not finite")
        return number
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise error(f"{name}={value!r} must be a number")
    try:
        number = float(value)
    except OverflowError:  # an integer beyond float's range (JSON allows any)
        number = math.inf
    if not math.isfinite(number):
        raise error(f"{name}={str(value)[:40]} must be finite")
    return number


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temporary file in the same folder, then rename)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=temporary_name_prefix(p), suffix=".tmp")
    try:
        os.fchmod(fd, _file_mode())  # mkstemp's 0600 would hide shared study files from other users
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
