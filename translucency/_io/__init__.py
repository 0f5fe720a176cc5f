"""Shared I/O at the edges: atomic writes and ``provenance.json``.

Every file the toolkit writes goes through :func:`atomic_write_bytes` (write a temporary file in the
same folder, fsync, rename), so a process killed at any moment leaves either the old file or the
new one, never half of one. Temporary files are named ``.<name>.<pid>.<random>.tmp`` and get the
mode a plain ``open`` would (``0666`` less the umask), not ``mkstemp``'s ``0600``;
:func:`remove_stale_temporary` (called by :func:`ensure_writable_dir`) deletes those a killed
writer left. :func:`check_outputs_apart` refuses an output that would replace one of the inputs.

The parts: ``atomic`` (atomic writes, temporary files), ``provenance`` (``provenance.json``, the
running subcommand it records, the run marker), ``outputs`` (the checks and locks of a command's
outputs), ``values`` (safe ids, relative paths, finite numbers, CSV tables). Import the names from
this package.
"""

from .atomic import (
    atomic_write_bytes,
    atomic_write_csv,
    atomic_write_json,
    atomic_write_text,
    ensure_writable_dir,
    json_default,
    remove_stale_temporary,
    temporary_name_prefix,
)
from .outputs import (
    check_output_folder_owner,
    check_outputs_apart,
    is_inside,
    lock_folder,
    output_lock,
    remove_stale_locks,
)
from .provenance import (
    RUN_MARKER,
    file_sha256,
    hash_files,
    mark_run_started,
    package_versions,
    provenance_command,
    read_provenance,
    recording_command,
    write_provenance,
)
from .values import check_inside, check_safe_id, finite_number, read_csv_table

__all__ = [
    "atomic_write_bytes",
    "is_inside",
    "atomic_write_text",
    "atomic_write_csv",
    "atomic_write_json",
    "RUN_MARKER",
    "mark_run_started",
    "ensure_writable_dir",
    "check_outputs_apart",
    "check_output_folder_owner",
    "recording_command",
    "provenance_command",
    "output_lock",
    "lock_folder",
    "remove_stale_locks",
    "remove_stale_temporary",
    "temporary_name_prefix",
    "check_safe_id",
    "check_inside",
    "finite_number",
    "file_sha256",
    "hash_files",
    "package_versions",
    "write_provenance",
    "read_provenance",
    "read_csv_table",
    "json_default",
]
