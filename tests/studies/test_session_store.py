"""The study servers' SQLite store: opening (WAL, fsync policy), schema and migration, writes that
commit before returning, roll back whole and are serialised across threads and connections, reads
and the table export; and the runner's sessions built on it."""

from __future__ import annotations

import sqlite3
import threading
import time

import pandas as pd
import pytest

from translucency.errors import StudyError
from translucency.studies.triplets.runner_sessions import RunnerSessions, hash_secret
from translucency.studies.session_store import SessionStore

SCHEMA = """
CREATE TABLE IF NOT EXISTS notes (k TEXT PRIMARY KEY, v INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS counter (n INTEGER NOT NULL);
"""


@pytest.fixture()
def store(tmp_path):
    with SessionStore(tmp_path / "deep" / "s.sqlite", SCHEMA) as s:
        yield s


def test_opening_creates_folder_schema_and_wal(tmp_path):
    path = tmp_path / "new" / "folder" / "s.sqlite"
    with SessionStore(path, SCHEMA, synchronous="normal") as s:
        assert path.is_file()
        assert s.columns("notes") == ["k", "v"] and s.columns("missing") == []
        assert s.value("PRAGMA synchronous") == 1  # NORMAL
        assert s.value("PRAGMA busy_timeout") == 30000
    with sqlite3.connect(path) as con:  # WAL is the file's mode, seen by any connection
        assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    with SessionStore(path, SCHEMA) as again:  # reopening keeps the data and the default is FULL
        assert again.value("PRAGMA synchronous") == 2


def test_without_schema_nothing_is_created(tmp_path):
    path = tmp_path / "plain.sqlite"
    sqlite3.connect(path).close()
    with SessionStore(path) as s:
        assert s.rows("SELECT name FROM sqlite_master") == []
    with sqlite3.connect(path) as con:
        assert con.execute("PRAGMA journal_mode").fetchone()[0] == "delete"
    with pytest.raises(sqlite3.OperationalError):  # no folder is made for a store that only reads
        SessionStore(tmp_path / "absent" / "x.sqlite")


def test_bad_options_and_files(tmp_path):
    with pytest.raises(ValueError, match="synchronous='off'"):
        SessionStore(tmp_path / "s.sqlite", SCHEMA, synchronous="off")
    text = tmp_path / "notes.txt"
    text.write_text("not a database, just some text that is long enough to have a header " * 4)
    with pytest.raises(sqlite3.DatabaseError):
        SessionStore(text, SCHEMA)
    with pytest.raises(sqlite3.Error):
        SessionStore(tmp_path, SCHEMA)  # a folder


def test_write_commits_before_returning(store):
    assert store.write(lambda db: db.execute("INSERT INTO notes VALUES ('a', 1)").rowcount) == 1
    with sqlite3.connect(store.path) as other:  # another connection (another process) sees it at once
        assert other.execute("SELECT k, v FROM notes").fetchall() == [("a", 1)]


def test_write_rolls_back_whole_on_error(store):
    def half(db):
        db.execute("INSERT INTO notes VALUES ('b', 2)")
        db.execute("INSERT INTO notes VALUES ('b', 3)")  # primary key: fails after the first insert

    with pytest.raises(sqlite3.IntegrityError):
        store.write(half)

    def refused(db):
        db.execute("INSERT INTO notes VALUES ('c', 4)")
        raise RuntimeError("the caller changed its mind")

    with pytest.raises(RuntimeError):
        store.write(refused)
    assert store.rows("SELECT * FROM notes") == []
    store.write(lambda db: db.execute("INSERT INTO notes VALUES ('d', 5)"))  # the store is usable after both
    assert store.rows("SELECT * FROM notes") == [{"k": "d", "v": 5}]


def test_writes_from_threads_are_serialised(store):
    """Read-modify-write from many threads on the one connection loses no update."""
    store.write(lambda db: db.execute("INSERT INTO counter VALUES (0)"))

    def bump(db):
        n = db.execute("SELECT n FROM counter").fetchone()[0]
        time.sleep(0.0005)  # widen the window a lost update would need
        db.execute("UPDATE counter SET n = ?", (n + 1,))

    errors = []

    def worker():
        try:
            for _ in range(25):
                store.write(bump)
        except Exception as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=worker) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert store.value("SELECT n FROM counter") == 200


def test_a_write_waits_for_another_connections_write_lock(tmp_path):
    path = tmp_path / "s.sqlite"
    SessionStore(path, SCHEMA).close()
    holder = sqlite3.connect(path, isolation_level=None, check_same_thread=False)
    holder.execute("BEGIN IMMEDIATE")
    holder.execute("INSERT INTO notes VALUES ('held', 1)")
    with SessionStore(path, SCHEMA, timeout_s=0.2) as impatient:
        with pytest.raises(sqlite3.OperationalError, match="locked"):
            impatient.write(lambda db: db.execute("INSERT INTO notes VALUES ('late', 2)"))
    with SessionStore(path, SCHEMA, timeout_s=10) as patient:
        release = threading.Timer(0.3, lambda: holder.execute("COMMIT"))
        release.start()
        t0 = time.perf_counter()
        patient.write(lambda db: db.execute("INSERT INTO notes VALUES ('waited', 2)"))
        assert time.perf_counter() - t0 >= 0.2  # it waited for the holder instead of failing
        release.join()
        assert [r["k"] for r in patient.rows("SELECT k FROM notes ORDER BY v")] == ["held", "waited"]
    holder.close()


def test_add_columns_migrates_once(store):
    assert store.add_columns("notes", {"v": "INTEGER", "note": "TEXT", "score": "REAL"}) == ["note", "score"]
    assert store.columns("notes") == ["k", "v", "note", "score"]
    assert store.add_columns("notes", {"note": "TEXT"}) == []


def test_reads_and_frame(store):
    store.write(lambda db: db.executemany("INSERT INTO notes VALUES (?, ?)", [("a", 1), ("b", 2), ("c", 3)]))
    assert store.rows("SELECT k FROM notes WHERE v >= ? ORDER BY v", (2,)) == [{"k": "b"}, {"k": "c"}]
    assert store.row("SELECT k, v FROM notes WHERE k = ?", ("b",)) == {"k": "b", "v": 2}
    assert store.row("SELECT k FROM notes WHERE k = 'zz'") is None
    assert store.value("SELECT MAX(v) FROM notes") == 3 and store.value("SELECT v FROM notes WHERE k = 'zz'") is None
    frame = store.frame("SELECT k, v FROM notes WHERE v < ? ORDER BY k", (3,))
    pd.testing.assert_frame_equal(frame, pd.DataFrame({"k": ["a", "b"], "v": [1, 2]}))


def test_closed_store_refuses_use(tmp_path):
    s = SessionStore(tmp_path / "s.sqlite", SCHEMA)
    s.close()
    with pytest.raises(sqlite3.ProgrammingError):
        s.rows("SELECT 1")


# ------------------------------------------------------------------------------------------------
# The runner's sessions on the store
# ------------------------------------------------------------------------------------------------
def test_runner_sessions_join_balance_answers_and_complete(tmp_path):
    sessions = RunnerSessions(tmp_path / "r.sqlite", ["h1", "h2"])
    alice, secret = sessions.join("alice", {"study_id": "S1"})
    assert alice.hit_id == "h1" and secret and alice.holds(secret) and not alice.holds("guess") and not alice.holds("")
    assert alice.secret_sha256 == hash_secret(secret)
    bob, _ = sessions.join("bob", {})
    assert bob.hit_id == "h2"  # the HIT with the fewest participants
    again, none = sessions.join("alice", {"study_id": "other"})
    assert none is None and again == alice  # a second consent changes nothing
    assert sessions.participant("alice") == alice
    assert sessions.participant("nobody") is None and sessions.participant("../x") is None
    assert sessions.record_answer("alice", "t1", "a", 512.0) is True
    assert sessions.record_answer("alice", "t1", "b", None) is False  # the first answer counts
    assert sessions.answered("alice") == {"t1"} and sessions.answered("bob") == set()
    assert sessions.complete("alice", "CODE1") == "CODE1"
    assert sessions.complete("alice", "CODE2") == "CODE1"  # a code, once given, stays
    status = sessions.status(answers_per_triplet=1)
    assert status == {
        "participants": 2,
        "completed": 1,
        "answers": 1,
        "hits": 2,
        "hits_with_enough_participants": 2,
        "participants_per_hit": {"h1": 1, "h2": 1},
    }
    people = sessions.participants().set_index("participant_id")
    assert people.loc["alice", "study_id"] == "S1" and people.loc["bob", "study_id"] == ""
    assert people.loc["alice", "completion_code"] == "CODE1"


def test_runner_sessions_refuse_another_programs_database(tmp_path):
    other = tmp_path / "other.sqlite"
    with sqlite3.connect(other) as con:
        con.execute("CREATE TABLE answers (question TEXT)")
    with pytest.raises(StudyError, match="another program's SQLite database"):
        RunnerSessions(other, ["h1"])
    (tmp_path / "notes.txt").write_text("plain text " * 20)
    with pytest.raises(StudyError, match="notes.txt cannot be the runner's database"):
        RunnerSessions(tmp_path / "notes.txt", ["h1"])
