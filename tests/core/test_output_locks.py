"""The output locks (issue 31): a private lock folder whose owner and mode are checked, one line for
a name that is not such a folder, and no lock file left once its command has ended, normally, by
an error or by a signal; a lock of a killed process is cleaned by the next one."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from translucency._io import lock_folder, output_lock, remove_stale_locks
from translucency.errors import InputFileError

REPO = Path(__file__).resolve().parents[2]
UID = os.getuid()


def _name(root: Path) -> Path:
    return root / f"translucency-locks-{UID}"


def test_the_folder_is_made_private_and_reused(tmp_path):
    folder = lock_folder(tmp_path)
    assert folder == _name(tmp_path) and folder.is_dir() and (folder.stat().st_mode & 0o777) == 0o700
    assert lock_folder(tmp_path) == folder


@pytest.mark.parametrize(
    "make, pattern",
    [
        (lambda p: p.write_text("x"), r"is a file, not a folder: remove it"),
        (lambda p: p.symlink_to(p.parent / "gone"), r"is a symbolic link to nothing \(.*gone\), not a folder"),
        (lambda p: (p.parent / "real").mkdir() or p.symlink_to(p.parent / "real"), r"is a symbolic link \("),
        (lambda p: p.mkdir(mode=0o700) or p.chmod(0o777), r"has mode 0777: others may read or write it"),
        (lambda p: p.mkdir(mode=0o700) or p.chmod(0o750), r"has mode 0750"),
        (lambda p: p.mkdir(mode=0o700) or p.chmod(0o500), r"is read-only \(mode 0500\): run 'chmod 700 "),
    ],
    ids=["file", "dangling-link", "link-to-a-folder", "mode-0777", "group-readable", "read-only"],
)
def test_a_name_that_is_not_a_private_folder_is_one_line(tmp_path, make, pattern):
    make(_name(tmp_path))
    with pytest.raises(InputFileError, match=pattern) as info:
        lock_folder(tmp_path)
    assert "\n" not in str(info.value) and "TMPDIR" in str(info.value)


def test_a_folder_of_another_user_is_refused(tmp_path):
    # The folder is this user's; told to expect another uid, the check must see it as foreign
    # (as root the folder is really given away, below).
    _name(tmp_path).mkdir(mode=0o700)
    other = UID + 1
    (tmp_path / "o").mkdir()
    os.rename(_name(tmp_path), tmp_path / "o" / f"translucency-locks-{other}")
    with pytest.raises(
        InputFileError, match=rf"belongs to uid {UID}, not to you \(uid {other}\): another user made it"
    ):
        lock_folder(tmp_path / "o", uid=other)
    if UID == 0:
        folder = _name(tmp_path)
        folder.mkdir(mode=0o700)
        os.chown(folder, 65534, 65534)
        with pytest.raises(InputFileError, match=r"belongs to uid 65534, not to you \(uid 0\)"):
            lock_folder(tmp_path)


def test_a_lock_file_is_gone_when_its_body_ends_normally_or_by_an_error(tmp_path):
    folder = lock_folder(tmp_path)
    with output_lock("--out", tmp_path / "a", folder=folder):
        held = list(folder.iterdir())
        assert len(held) == 1 and held[0].read_text() == f"{os.getpid()}\n"
        with pytest.raises(InputFileError, match=r"--out .*a is being written by another translucency process"):
            with output_lock("--out", tmp_path / "a", folder=folder):
                pass
        assert list(folder.iterdir()) == held  # the refused second taker removes nothing
    assert list(folder.iterdir()) == []
    with pytest.raises(RuntimeError):
        with output_lock("--out", tmp_path / "a", folder=folder):
            raise RuntimeError("the command failed")
    assert list(folder.iterdir()) == []


def test_a_lock_file_is_never_followed_as_a_link(tmp_path):
    # A lock name planted as a link to one of the user's files must not truncate that file.
    folder = lock_folder(tmp_path)
    precious = tmp_path / "precious.txt"
    precious.write_text("keep me")
    with output_lock("--out", tmp_path / "a", folder=folder):
        (lock,) = folder.iterdir()
    lock.symlink_to(precious)
    with pytest.raises(InputFileError, match=r"cannot make its lock file"):
        with output_lock("--out", tmp_path / "a", folder=folder):
            pass
    assert precious.read_text() == "keep me"


def _holder(out: Path, tmp: Path) -> subprocess.Popen:
    code = (
        "import time; from translucency._io import output_lock\n"
        f"with output_lock('--out', {str(out)!r}):\n    print('held', flush=True); time.sleep(60)"
    )
    env = {**os.environ, "PYTHONPATH": str(REPO), "TMPDIR": str(tmp)}
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, env=env)
    assert proc.stdout.readline().strip() == "held"
    return proc


def test_the_lock_of_a_killed_process_is_cleaned_and_a_living_one_kept(tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    folder = lock_folder(tmp)
    dead, alive = _holder(tmp_path / "dead", tmp), _holder(tmp_path / "alive", tmp)
    try:
        dead.send_signal(signal.SIGKILL)  # no finally runs: its lock file stays
        dead.wait()
        assert len(list(folder.iterdir())) == 2
        assert remove_stale_locks(folder) == 1
        (kept,) = folder.iterdir()
        assert kept.read_text() == f"{alive.pid}\n"
        # the dead one's output can be locked again, the living one's cannot
        with output_lock("--out", tmp_path / "dead", folder=folder):
            pass
        with pytest.raises(InputFileError, match=rf"pid {alive.pid}"):
            with output_lock("--out", tmp_path / "alive", folder=folder):
                pass
    finally:
        alive.kill()
        alive.wait()
    # the next lock taken cleans what the killed holder left
    with output_lock("--out", tmp_path / "other", folder=folder):
        assert len(list(folder.iterdir())) == 1
    assert list(folder.iterdir()) == []


@pytest.mark.slow
def test_a_sigterm_ends_a_render_cleanly_and_the_next_run_resumes(tmp_path):
    # SIGTERM to the command's process group (its render workers die with it) while renders are
    # pending: before, a thread printed a concurrent.futures.InvalidStateError traceback (pending
    # futures cancelled by the command while the executor failed them), and the lock file stayed.
    import time

    tmp = tmp_path / "tmp"
    tmp.mkdir()
    folder = lock_folder(tmp)
    cache, out = tmp_path / "cache", tmp_path / "set"
    argv = [sys.executable, "-m", "translucency", "render", "--count", "12", "--workers", "2", "--geometry"]
    argv += ["sphere", "--lightings", "front", "--resolution", "48", "--spp", "256", "--out", str(out)]
    argv += ["--cache", str(cache), "--json"]
    env = {**os.environ, "PYTHONPATH": str(REPO), "TMPDIR": str(tmp)}
    proc = subprocess.Popen(
        argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, start_new_session=True
    )
    try:
        deadline = time.monotonic() + 240
        while not any(cache.rglob("*.npz")) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert proc.poll() is None, proc.communicate()
        assert len(list(folder.iterdir())) == 1  # --out's (a cache folder is shared, not locked)
        os.killpg(proc.pid, signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 143, err
    assert err == "translucency: terminated (SIGTERM); run the command again to resume\n"
    assert list(folder.iterdir()) == []
    done = subprocess.run(argv, capture_output=True, text=True, env=env, timeout=400)
    assert done.returncode == 0, done.stderr
    import json

    summary = json.loads(done.stdout)
    # what the stopped run rendered (at least one part) is kept and not rendered again
    assert summary["stimuli"] == 12 and summary["parts_rendered"] < 12 * 4
    assert list(folder.iterdir()) == []
