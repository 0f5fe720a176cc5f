"""Checks of a command's outputs before it writes: apart from its inputs, in its own kind of folder,
locked against a second writer."""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import tempfile
import time
from pathlib import Path
from typing import Iterable, Iterator, Mapping

from ..errors import InputFileError
from .provenance import RUN_MARKER, provenance_command


def _resolved(path: str | os.PathLike, option: str | None = None) -> Path:
    """``path`` absolute with every symbolic link resolved; a loop of links is an
    :class:`InputFileError` naming ``option`` (``os.path.realpath`` stops at a loop without
    saying so, ``Path.resolve`` raises a RuntimeError)."""
    text = os.path.abspath(os.path.expanduser(os.fspath(path)))
    try:
        os.path.realpath(text, strict=True)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise InputFileError(f"{option + ' ' if option else ''}{path} is a loop of symbolic links") from None
        # a path that does not exist yet: the links of the part that exists are still resolved
    return Path(os.path.realpath(text))


def is_inside(path: str | os.PathLike, folder: str | os.PathLike) -> bool:
    """Whether ``path`` is ``folder`` or lies below it, symbolic links resolved on both sides."""
    return _below(_resolved(path), _resolved(folder)) is not None


def _below(path: Path, folder: Path) -> tuple[str, ...] | None:
    """The parts of ``path`` below ``folder`` (``()`` for the folder itself), or None outside it."""
    try:
        return path.relative_to(folder).parts
    except ValueError:
        return None


def check_outputs_apart(
    inputs: Iterable[tuple[str, str | os.PathLike | None, Iterable[str] | None]],
    outputs: Iterable[tuple[str, str | os.PathLike | None, Iterable[str] | None]],
) -> None:
    """Refuse outputs that would replace one of the inputs, before anything is read or written.

    Parameters
    ----------
    inputs, outputs : iterables of ``(option, path, names)``
        ``option`` is the name shown in the message (``--stimuli``); ``path`` may be None (not
        given). ``names`` is None for a file; for a folder, the file and subfolder names
        (``fnmatch`` patterns, relative to the folder) it is read through or that are written into it.

    Raises
    ------
    InputFileError
        A path is a loop of symbolic links; an output is an input (same file or folder after
        resolving links); an output file would replace one of the existing files an input folder
        is read through; an output lies inside a subfolder an input folder is read through
        (``SET/masks/mask.png``, ``STUDY/images/x.png``); an output folder would write over an
        input file or folder at any depth; an output file is an existing folder or an output
        folder an existing file.
    """
    from fnmatch import fnmatch

    def matches(name: str, patterns: tuple[str, ...]) -> bool:
        return any(fnmatch(name, pat) for pat in patterns)

    ins = [(opt, _resolved(p, opt), None if n is None else tuple(n)) for opt, p, n in inputs if p is not None]
    for out_opt, out_path, out_names in outputs:
        if out_path is None:
            continue
        out = _resolved(out_path, out_opt)
        out_names = None if out_names is None else tuple(out_names)
        for in_opt, src, in_names in ins:
            if out == src:
                raise InputFileError(
                    f"{out_opt} {out_path} is also the input {in_opt}: writing it would replace what is read; "
                    f"choose another {out_opt}"
                )
            inside = _below(out, src) if in_names is not None else None
            if inside and matches(inside[0], in_names):
                if len(inside) == 1 and out.is_file():
                    raise InputFileError(
                        f"{out_opt} {out_path} would replace {out.name} of the input {in_opt} {src}; "
                        f"choose another {out_opt}"
                    )
                if len(inside) > 1 or out_names is not None:  # a new file beside the read ones is allowed
                    raise InputFileError(
                        f"{out_opt} {out_path} is inside {inside[0]} of the input {in_opt} {src}, which it reads; "
                        f"choose another {out_opt} outside it"
                    )
            held = _below(src, out) if out_names is not None else None
            if held and matches(held[0], out_names):
                raise InputFileError(
                    f"{out_opt} {out_path} would write over the input {in_opt} {src}; choose another {out_opt}"
                )
        if out_names is None and out.is_dir():
            raise InputFileError(f"{out_opt} {out_path} is a folder; give a file name to write")
        if out_names is not None and out.exists() and not out.is_dir():
            raise InputFileError(f"{out_opt} {out_path} is a file; give a folder name to write")


#: The ``translucency`` subcommand running in this process (``render``, ``study export-sessions``),


def check_output_folder_owner(
    option: str, path: str | os.PathLike, names: Iterable[str], *, command: str, kinds: Iterable[str]
) -> None:
    """Refuse to write the folder ``path`` when it holds another command's files.

    A folder whose ``provenance.json`` was written by a subcommand outside ``kinds`` (the commands
    that write this kind of folder) belongs to that command: ``render --out MANIFOLD`` would replace
    the manifold's record. A folder without ``provenance.json`` that already holds one of the files
    ``names`` (the literal ones) was not written by translucency (or its writer was killed, which
    :data:`translucency.stimuli.io.RENDERING_MARKER` shows for a render): ``export-sessions --out DIR``
    would replace an unrelated ``DIR/trials.csv``. Only folders whose ``names`` list
    ``provenance.json`` are checked.

    Raises
    ------
    InputFileError
        Another command's folder, or files of unknown origin; the message names the file.
    """
    from fnmatch import fnmatch

    names = tuple(names)
    folder = _resolved(path, option)
    if "provenance.json" not in names or not folder.is_dir():
        return
    record_path = folder / "provenance.json"
    if record_path.exists():
        try:
            record = json.loads(record_path.read_text())
        except (OSError, ValueError) as exc:
            raise InputFileError(
                f"{option} {path}: cannot read its provenance.json ({exc}); choose another {option}"
            ) from None
        writer = provenance_command(record) if isinstance(record, Mapping) else None
        if writer is not None and writer not in set(kinds) | {command}:
            raise InputFileError(
                f"{option} {path} holds the provenance.json of 'translucency {writer}'; "
                f"'translucency {command}' would replace that folder's files: choose another {option}"
            )
        if writer is None:  # an older or hand-made record: judge the folder by what it holds
            foreign = sorted(
                p.name
                for p in folder.iterdir()
                if not p.name.startswith(".") and not any(fnmatch(p.name, n) for n in names)
            )
            if foreign:
                raise InputFileError(
                    f"{option} {path} holds {foreign[0]}, which 'translucency {command}' does not write: it is "
                    f"another kind of folder; choose another {option}"
                )
        return
    if (folder / ".rendering.json").exists():  # a killed render of this kind resumes
        return
    marker = folder / RUN_MARKER
    if marker.is_file():  # a report, demo or reproduce run that was killed or failed: its own kind resumes
        try:
            writer = json.loads(marker.read_text()).get("translucency_command")
        except (OSError, ValueError, AttributeError):
            writer = None
        if writer in set(kinds) | {command}:
            return
        raise InputFileError(
            f"{option} {path} holds an unfinished run of 'translucency {writer or 'unknown'}' ({RUN_MARKER}); "
            f"'translucency {command}' would replace its files: choose another {option}"
        )
    literal = [n for n in names if n != "provenance.json" and not any(c in n for c in "*?[")]
    found = sorted(n for n in literal if (folder / n).exists())
    if found:
        raise InputFileError(
            f"{option} {path} already holds {found[0]} but no provenance.json: translucency did not write it; "
            f"choose another {option} (or move {found[0]} away)"
        )


#: The lock folder's name under the temporary folder, per user.
LOCK_FOLDER_NAME = "translucency-locks-{uid}"


def lock_folder(root: str | os.PathLike | None = None, *, uid: int | None = None) -> Path:
    """The private folder of the output locks, made if missing: ``ROOT/translucency-locks-UID``.

    One folder per user under the temporary folder (``root``; default :func:`tempfile.gettempdir`,
    i.e. ``$TMPDIR`` or ``/tmp``), so that a lock leaves no file beside the outputs (readers list
    those folders). In a shared ``/tmp`` anybody may make that name first, so it must be a real
    folder (not a link), owned by ``uid`` (default: this process's user), with mode ``0700``:
    another user who can write there could otherwise plant a lock file that is a link to one of
    your files, or hold a lock to block your commands.

    Raises
    ------
    InputFileError
        The name is a file, a symbolic link (dangling or not), a folder of another user, a folder
        others may write or read, a folder its owner cannot write, or it cannot be made; the
        message says how to fix it (or to set ``TMPDIR``).
    """
    import stat

    uid = (os.getuid() if hasattr(os, "getuid") else 0) if uid is None else int(uid)
    folder = Path(root if root is not None else tempfile.gettempdir()) / LOCK_FOLDER_NAME.format(uid=uid)
    fix = "or set TMPDIR to a folder of your own"
    try:
        os.mkdir(folder, 0o700)  # not exist_ok: a name that exists in any form is checked below
    except FileExistsError:
        pass
    except OSError as exc:
        raise InputFileError(
            f"cannot make the lock folder {folder} ({exc.strerror or exc}): make its parent writable {fix}"
        ) from None
    try:
        st = os.lstat(folder)
    except OSError as exc:
        raise InputFileError(f"cannot read the lock folder {folder} ({exc.strerror or exc}): {fix}") from None
    if stat.S_ISLNK(st.st_mode):
        target = os.readlink(folder)
        state = "a symbolic link" + ("" if os.path.exists(folder) else " to nothing")
        raise InputFileError(f"the lock folder {folder} is {state} ({target}), not a folder: remove the link ({fix})")
    if not stat.S_ISDIR(st.st_mode):
        raise InputFileError(f"the lock folder {folder} is a file, not a folder: remove it ({fix})")
    if st.st_uid != uid:
        raise InputFileError(
            f"the lock folder {folder} belongs to uid {st.st_uid}, not to you (uid {uid}): another user "
            f"made it; do not use it: ask them or root to remove it, {fix}"
        )
    mode = stat.S_IMODE(st.st_mode)
    if mode & 0o077:
        raise InputFileError(
            f"the lock folder {folder} has mode {mode:04o}: others may read or write it; "
            f"run 'chmod 700 {folder}' ({fix})"
        )
    if mode & 0o700 != 0o700:
        raise InputFileError(
            f"the lock folder {folder} is read-only (mode {mode:04o}): run 'chmod 700 {folder}' ({fix})"
        )
    return folder


def _same_file(fd: int, path: Path) -> bool:
    """Whether the open ``fd`` is still the file at ``path`` (its holder may have removed it)."""
    try:
        named = os.stat(path, follow_symlinks=False)
    except FileNotFoundError:
        return False
    held = os.fstat(fd)
    return (named.st_dev, named.st_ino) == (held.st_dev, held.st_ino)


def _open_lock(path: Path, *, create: bool) -> int:
    # O_NOFOLLOW: a lock file is never a link (one to the user's own file would be truncated below)
    flags = os.O_RDWR | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0) | (os.O_CREAT if create else 0)
    return os.open(path, flags, 0o600)


def _alive(pid: str) -> bool:
    """Whether process ``pid`` (as a lock file holds it) runs; True when that cannot be told."""
    try:
        os.kill(int(pid), 0)
    except (ValueError, OverflowError):
        return True
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def remove_stale_locks(folder: str | os.PathLike) -> int:
    """Remove the lock files in ``folder`` that no process holds (their command was killed with
    ``kill -9`` or lost its machine); the number removed. A held lock is left alone."""
    import fcntl

    removed = 0
    for path in Path(folder).glob("*.lock"):
        try:
            fd = _open_lock(path, create=False)
        except OSError:  # gone meanwhile, or not a plain file of ours: not a lock to clean
            continue
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                continue  # held: its command still runs
            if _same_file(fd, path):
                path.unlink()
                removed += 1
        finally:
            os.close(fd)
    return removed


@contextlib.contextmanager
def output_lock(option: str, path: str | os.PathLike, *, folder: str | os.PathLike | None = None) -> Iterator[None]:
    """Hold an exclusive lock on the output ``path`` (its resolved name) while the body runs.

    Two ``translucency render --out SET`` at once would write one folder's files in turns (and the
    second removes the first's marker); the second one is refused instead. The lock is an advisory
    ``flock`` on a file named by the path's hash in ``folder`` (default: :func:`lock_folder`),
    released when the process ends, also when it is killed. The file is removed when the body ends
    (normally, by an error or by a signal the command turns into an exception); those of killed
    processes are removed by the next lock taken (:func:`remove_stale_locks`). Whoever removes a
    lock file holds its lock, and a lock taken on a file that was removed meanwhile is taken again
    on a new one, so two processes never both hold one path.

    Raises
    ------
    InputFileError
        Another process holds the lock (the message names its process id), or the lock folder is
        unsafe or unusable (:func:`lock_folder`).
    """
    import fcntl

    resolved = str(_resolved(path, option))
    where = lock_folder() if folder is None else Path(folder)
    remove_stale_locks(where)
    lock_path = where / (hashlib.sha256(resolved.encode()).hexdigest()[:32] + ".lock")
    tries = 20
    while True:
        try:
            fd = _open_lock(lock_path, create=True)
        except OSError as exc:
            raise InputFileError(
                f"{option} {path}: cannot make its lock file in {where} ({exc.strerror or exc}); "
                "set TMPDIR to a folder of your own"
            ) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            if tries and not _alive(holder):  # a dead command's lock that remove_stale_locks holds for an instant
                tries -= 1
                time.sleep(0.05)
                continue
            raise InputFileError(
                f"{option} {path} is being written by another translucency process (pid {holder}); "
                f"wait for it to end or choose another {option}"
            ) from None
        if _same_file(fd, lock_path):
            break
        os.close(fd)  # its holder removed it between our open and our lock: take a fresh one
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        with contextlib.suppress(FileNotFoundError):
            lock_path.unlink()  # while still held: see the docstring
        os.close(fd)  # releases the lock
