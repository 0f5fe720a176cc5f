"""The 2AFC runner's sessions: participants, their secrets, answers and exports, in one SQLite file.

Everything the runner (:mod:`translucency.studies.triplets.runner`) stores goes through
:class:`RunnerSessions`, built on :class:`~translucency.studies.session_store.SessionStore`; the
HTTP side only checks requests and words refusals. The schema (tables ``participants`` and
``answers``) is the runner's since its first version, with the columns added since
(:data:`ADDED_PARTICIPANT_COLUMNS`) added to an older database on opening.

An answer is one ``INSERT`` committed before the call returns; ``UNIQUE(participant_id,
trial_id)`` stores a repeated one once (the first counts). Only the SHA-256 of a participant's
secret is stored.
"""

from __future__ import annotations

import re
import secrets
import sqlite3
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from ...errors import StudyError
from ..io import RESPONSE_COLUMNS
from ..session_store import SessionStore, hash_secret, secret_matches

__all__ = [
    "RunnerSessions",
    "Participant",
    "PARTICIPANT_ID_PATTERN",
    "COMPLETION_CODE_PATTERN",
    "PROLIFIC_COMPLETION_URL",
    "completion_link",
    "CLIENT_FIELDS",
    "PARTICIPANT_COLUMNS",
    "ADDED_PARTICIPANT_COLUMNS",
    "hash_secret",
    "export_responses",
    "export_participants",
]

PARTICIPANT_ID_PATTERN = re.compile(r"^[A-Za-z0-9_.\-]{1,64}$")
#: A study's completion code (Prolific's are upper-case letters and digits).
COMPLETION_CODE_PATTERN = re.compile(r"^[A-Za-z0-9_\-]{1,64}$")
#: Where Prolific expects a finished participant; ``{code}`` becomes the study's completion code.
PROLIFIC_COMPLETION_URL = "https://app.prolific.com/submissions/complete?cc={code}"


def completion_link(completion_url: str | None, completion_code: str | None) -> str | None:
    """Where a finished participant is sent (``{code}`` still in it), checked: ``completion_url``,
    or :data:`PROLIFIC_COMPLETION_URL` when the study has one ``completion_code`` (Prolific's).
    Shared by the runner and the jsPsych export, so both finish a participant alike.

    Raises
    ------
    StudyError
        A URL that is not http(s), or a code that is not 1 to 64 letters, digits, _ or -.
    """
    if completion_url is not None and not re.match(r"^https?://", completion_url):
        raise StudyError(f"completion URL {completion_url!r} must start with http:// or https://")
    if completion_code is not None:
        if not COMPLETION_CODE_PATTERN.match(completion_code):
            raise StudyError(
                f"completion code {completion_code[:80]!r} must be 1 to 64 letters, digits, _ or - "
                "(the code your Prolific study shows)"
            )
        completion_url = completion_url or PROLIFIC_COMPLETION_URL
    return completion_url


#: What the consent form reports about the participant's display: (column, type, low, high).
CLIENT_FIELDS = (
    ("viewport_w", int, 1, 100_000),
    ("viewport_h", int, 1, 100_000),
    ("device_pixel_ratio", float, 0.05, 20.0),
    ("screen_w", int, 1, 100_000),
    ("screen_h", int, 1, 100_000),
    ("fullscreen", bool, None, None),
)
#: Columns of :func:`export_participants`.
PARTICIPANT_COLUMNS = (
    "participant_id",
    "study_id",
    "session_id",
    "hit_id",
    "consented_at",
    "completed_at",
    "completion_code",
    *(f[0] for f in CLIENT_FIELDS),
    "user_agent",
)
#: Participant columns added after the first runner: in the schema, and added to an older database.
ADDED_PARTICIPANT_COLUMNS = {
    "secret_sha256": "TEXT",
    "study_id": "TEXT",
    "session_id": "TEXT",
    "viewport_w": "INTEGER",
    "viewport_h": "INTEGER",
    "device_pixel_ratio": "REAL",
    "screen_w": "INTEGER",
    "screen_h": "INTEGER",
    "fullscreen": "INTEGER",
    "user_agent": "TEXT",
}
_ANSWER_COLUMNS = {"participant_id", "trial_id", "choice", "rt_ms", "answered_at"}
_SCHEMA = (
    """
CREATE TABLE IF NOT EXISTS participants (
    participant_id TEXT PRIMARY KEY,
    hit_id TEXT NOT NULL,
    consented_at TEXT NOT NULL,
    completed_at TEXT,
    completion_code TEXT,
    """
    + ",\n    ".join(f"{name} {kind}" for name, kind in ADDED_PARTICIPANT_COLUMNS.items())
    + """
);
CREATE TABLE IF NOT EXISTS answers (
    participant_id TEXT NOT NULL REFERENCES participants(participant_id),
    trial_id TEXT NOT NULL,
    choice TEXT NOT NULL CHECK (choice IN ('a', 'b')),
    rt_ms REAL,
    answered_at TEXT NOT NULL,
    UNIQUE (participant_id, trial_id)
);
"""
)
# Participants who count towards a HIT's quota: finished, or active within the abandonment window.
_ACTIVE_PER_HIT = """
SELECT p.hit_id, COUNT(*) FROM participants p
LEFT JOIN (SELECT participant_id, MAX(answered_at) AS last FROM answers GROUP BY participant_id) a USING (participant_id)
WHERE p.completion_code IS NOT NULL OR COALESCE(a.last, p.consented_at) >= ?
GROUP BY p.hit_id
"""
_PARTICIPANT = (
    "SELECT participant_id, hit_id, completion_code, secret_sha256 FROM participants WHERE participant_id = ?"
)


def _now(offset_s: float = 0.0) -> str:
    # UTC with a fixed format, so that timestamps compare correctly as strings in SQL.
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(time.time() + offset_s))


@dataclass(frozen=True)
class Participant:
    """A participant who consented: their HIT, completion code (None until done) and secret's hash."""

    participant_id: str
    hit_id: str
    completion_code: str | None
    secret_sha256: str | None

    def holds(self, secret: str) -> bool:
        """Whether ``secret`` is the one issued to this participant at consent."""
        return secret_matches(secret, self.secret_sha256)


class RunnerSessions:
    """The runner's database: who consented to which HIT, their answers, exports and counts.

    Parameters
    ----------
    db_path : Path
        The SQLite file (created with the schema; an older runner's is brought up to it).
    hit_ids : sequence of str
        The study's HITs, in the order new participants are given them among equals.
    abandon_after_s : float, default=1800
        A participant who has not finished and has not answered for this long stops counting
        towards their HIT's quota.

    Raises
    ------
    StudyError
        ``db_path`` cannot be created, or is not (and cannot become) the runner's database.
    """

    def __init__(self, db_path: Path, hit_ids: Sequence[str], *, abandon_after_s: float = 1800.0) -> None:
        self.db_path = Path(db_path)
        self.hit_ids = tuple(hit_ids)
        self.abandon_after_s = float(abandon_after_s)
        try:
            self.store = SessionStore(self.db_path, _SCHEMA)
            self.store.add_columns("participants", ADDED_PARTICIPANT_COLUMNS)  # a database of an older runner
            if not _ANSWER_COLUMNS <= set(self.store.columns("answers")):
                self.store.close()
                raise StudyError(
                    f"--db {db_path} is another program's SQLite database (no runner answers table); give another --db"
                )
        except sqlite3.Error as exc:
            raise StudyError(
                f"--db {db_path} cannot be the runner's database ({exc}); give a new or a runner's .sqlite file"
            ) from None
        except OSError as exc:
            raise StudyError(
                f"--db {db_path} cannot be created ({exc.strerror or exc}); give a writable path"
            ) from None

    def close(self) -> None:
        self.store.close()

    # -- participants -----------------------------------------------------------------------
    def participant(self, participant_id: str) -> Participant | None:
        """The participant, or None for an id that is malformed or has not consented."""
        if not PARTICIPANT_ID_PATTERN.match(participant_id):
            return None
        row = self.store.row(_PARTICIPANT, (participant_id,))
        return None if row is None else Participant(**row)

    def join(self, participant_id: str, details: Mapping[str, Any]) -> tuple[Participant, str | None]:
        """Give a new participant the HIT with the fewest active participants (the first of equals).

        ``details`` are further participant columns (Prolific ids, the recorded display). Returns
        the participant and their new secret, or the participant who already consented with that
        id and None (nothing is changed).
        """
        secret = secrets.token_urlsafe(32)

        def do(db: sqlite3.Connection) -> tuple[Participant, str | None]:
            old = db.execute(_PARTICIPANT, (participant_id,)).fetchone()
            if old is not None:
                return Participant(*old), None
            counts = dict(db.execute(_ACTIVE_PER_HIT, (_now(-self.abandon_after_s),)).fetchall())
            hit = min(self.hit_ids, key=lambda h: counts.get(h, 0))  # min keeps the first of equals
            digest = hash_secret(secret)
            row = {
                "participant_id": participant_id,
                "hit_id": hit,
                "consented_at": _now(),
                "secret_sha256": digest,
                **details,
            }
            db.execute(
                f"INSERT INTO participants ({', '.join(row)}) VALUES ({', '.join('?' * len(row))})", tuple(row.values())
            )
            return Participant(participant_id, hit, None, digest), secret

        return self.store.write(do)

    def complete(self, participant_id: str, code: str) -> str:
        """Give the participant ``code`` and the time unless they have a code; returns theirs."""

        def do(db: sqlite3.Connection) -> str:
            db.execute(
                "UPDATE participants SET completion_code = ?, completed_at = ? "
                "WHERE participant_id = ? AND completion_code IS NULL",
                (code, _now(), participant_id),
            )
            return db.execute(
                "SELECT completion_code FROM participants WHERE participant_id = ?", (participant_id,)
            ).fetchone()[0]

        return self.store.write(do)

    def add_finished(
        self,
        participant_id: str,
        hit_id: str,
        details: Mapping[str, Any],
        answers: Sequence[tuple[str, str, float | None]],
        completion_code: str,
    ) -> bool:
        """Store a participant who answered elsewhere (the jsPsych export's ``--save url``): their
        HIT, ``details`` (further participant columns), ``answers`` (trial id, choice, rt_ms) and
        completion code, in one transaction. They hold no secret, so no runner page is theirs.
        False, storing nothing, when the id has consented or been stored before."""

        def do(db: sqlite3.Connection) -> bool:
            if db.execute(_PARTICIPANT, (participant_id,)).fetchone() is not None:
                return False
            now = _now()
            row = {
                "participant_id": participant_id,
                "hit_id": hit_id,
                "consented_at": now,
                "completed_at": now,
                "completion_code": completion_code,
                **details,
            }
            db.execute(
                f"INSERT INTO participants ({', '.join(row)}) VALUES ({', '.join('?' * len(row))})", tuple(row.values())
            )
            db.executemany(
                "INSERT INTO answers (participant_id, trial_id, choice, rt_ms, answered_at) VALUES (?, ?, ?, ?, ?)",
                [(participant_id, trial_id, choice, rt, now) for trial_id, choice, rt in answers],
            )
            return True

        return self.store.write(do)

    # -- answers ----------------------------------------------------------------------------
    def answered(self, participant_id: str) -> set[str]:
        """The trial ids the participant has answered."""
        return {
            r["trial_id"]
            for r in self.store.rows("SELECT trial_id FROM answers WHERE participant_id = ?", (participant_id,))
        }

    def record_answer(self, participant_id: str, trial_id: str, choice: str, rt_ms: float | None) -> bool:
        """Store an answer (committed on return); False when that trial was already answered."""
        return self.store.write(
            lambda db: (
                db.execute(
                    "INSERT OR IGNORE INTO answers (participant_id, trial_id, choice, rt_ms, answered_at) VALUES (?, ?, ?, ?, ?)",
                    (participant_id, trial_id, choice, rt_ms, _now()),
                ).rowcount
                == 1
            )
        )

    # -- read-outs --------------------------------------------------------------------------
    def status(self, answers_per_triplet: int) -> dict[str, Any]:
        """Counts for ``/admin/status``: participants, completed, answers and participants per HIT."""
        per_hit = {
            r["hit_id"]: r["n"]
            for r in self.store.rows("SELECT hit_id, COUNT(*) AS n FROM participants GROUP BY hit_id")
        }
        completed = self.store.value("SELECT COUNT(*) FROM participants WHERE completion_code IS NOT NULL")
        return {
            "participants": int(sum(per_hit.values())),
            "completed": int(completed),
            "answers": int(self.store.value("SELECT COUNT(*) FROM answers")),
            "hits": len(self.hit_ids),
            "hits_with_enough_participants": sum(1 for h in self.hit_ids if per_hit.get(h, 0) >= answers_per_triplet),
            "participants_per_hit": {h: int(per_hit.get(h, 0)) for h in self.hit_ids},
        }

    def responses(self, design: pd.DataFrame) -> pd.DataFrame:
        """:func:`export_responses` of this database."""
        return _responses(self.store, design)

    def participants(self) -> pd.DataFrame:
        """:func:`export_participants` of this database."""
        return _participants(self.store)


def _responses(store: SessionStore, design: pd.DataFrame) -> pd.DataFrame:
    answers = store.frame(
        "SELECT a.participant_id, a.trial_id, a.choice, a.rt_ms, a.answered_at, p.hit_id, "
        "COALESCE(p.study_id, '') AS study_id, COALESCE(p.session_id, '') AS session_id "
        "FROM answers a JOIN participants p USING (participant_id) ORDER BY a.participant_id, a.rowid"
    )
    merged = answers.merge(design.drop(columns=["hit_id"]), on="trial_id", how="left")
    merged["is_control"] = merged["is_control"].astype(bool)
    return merged[list(RESPONSE_COLUMNS) + ["hit_id", "answered_at", "study_id", "session_id"]]


def _participants(store: SessionStore) -> pd.DataFrame:
    frame = store.frame(f"SELECT {', '.join(PARTICIPANT_COLUMNS)} FROM participants ORDER BY rowid")
    frame[["study_id", "session_id"]] = frame[["study_id", "session_id"]].fillna("")
    frame["fullscreen"] = frame["fullscreen"].map({1: True, 0: False})
    return frame


def export_responses(db_path: Path, design: pd.DataFrame) -> pd.DataFrame:
    """All stored answers joined with the design.

    Returns
    -------
    DataFrame
        :data:`~translucency.studies.io.RESPONSE_COLUMNS` plus ``hit_id, answered_at, study_id,
        session_id`` (Prolific's ``STUDY_ID`` and ``SESSION_ID``; empty when the link had none),
        ordered by participant and answer time.
    """
    with SessionStore(db_path) as store:
        return _responses(store, design)


def export_participants(db_path: Path) -> pd.DataFrame:
    """One row per participant who consented.

    Returns
    -------
    DataFrame
        :data:`PARTICIPANT_COLUMNS`: ``participant_id`` (``PROLIFIC_PID`` when the link had one),
        ``study_id``, ``session_id`` (empty without), ``hit_id``, ``consented_at``,
        ``completed_at``, ``completion_code``, the display the consent form recorded
        (``viewport_w, viewport_h`` CSS px, ``device_pixel_ratio``, ``screen_w, screen_h`` CSS px,
        ``fullscreen`` bool; missing without JavaScript) and ``user_agent``.
    """
    with SessionStore(db_path) as store:
        return _participants(store)
