"""The editing study's session log: one SQLite file per study, safe against a killed server.

One SQLite file (WAL, ``synchronous=FULL``): ``meta`` (the config snapshot), ``participants``,
``trials`` (the plan, filled in as the participant goes) and ``events`` (every navigation move,
zoom, lighting toggle, slider move, mode switch, undo, submit and rating, with its time). Every
write is committed before the call returns, so an answer that was acknowledged survives a server
killed at any moment. A reload resumes the current trial from its last stored state.
"""

from __future__ import annotations

import json
import os
import secrets
import sqlite3
import time
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import pandas as pd

from ...errors import StudyError
from ..session_store import SessionStore, hash_secret, secret_matches
from ...stimuli.lighting import LIGHTINGS
from .config import EditingStudyConfig
from .protocol import check_event, check_lighting, check_satisfaction, finite_number, plan_session, validate_params

__all__ = ["SessionConflict", "SessionAuthError", "SessionLog"]


class SessionConflict(StudyError):
    """A request that does not fit the participant's current stage (a stale or repeated answer)."""


class SessionAuthError(StudyError):
    """An unknown or wrong session secret."""


_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS participants (
    participant_id TEXT PRIMARY KEY, idx INTEGER UNIQUE NOT NULL, secret_sha256 TEXT NOT NULL,
    created REAL NOT NULL, demographics TEXT, break_started REAL, break_done REAL
);
CREATE TABLE IF NOT EXISTS trials (
    participant_id TEXT NOT NULL, seq INTEGER NOT NULL, phase TEXT NOT NULL, block INTEGER NOT NULL,
    trial INTEGER NOT NULL, condition TEXT NOT NULL, target_id TEXT NOT NULL, lighting TEXT NOT NULL,
    started_at REAL, submitted_at REAL, satisfaction INTEGER,
    roughness REAL, sigma_t REAL, albedo REAL, g REAL, x REAL, y REAL,
    lighting_toggles INTEGER NOT NULL DEFAULT 0, state TEXT,
    PRIMARY KEY (participant_id, seq)
);
CREATE TABLE IF NOT EXISTS events (
    event_id INTEGER PRIMARY KEY AUTOINCREMENT, participant_id TEXT NOT NULL, seq INTEGER NOT NULL,
    t REAL NOT NULL, type TEXT NOT NULL, payload TEXT NOT NULL, client_event_id TEXT,
    UNIQUE (participant_id, client_event_id)
);
"""


class SessionLog:
    """The editing study's SQLite log (WAL; every write committed before the call returns).

    Parameters
    ----------
    path : path-like
        SQLite file (created with its schema if new).
    config : EditingStudyConfig, optional
        Stored as the ``config`` snapshot the first time (exports read it back); a log reopened with
        a different task or target list is refused.
    lightings : sequence of str, optional
        The lightings the editor offers (the server passes its manifold's): events and submissions
        under any other are refused. Default: the rigs of ``translucency.stimuli.lighting`` and the config's lightings.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        config: EditingStudyConfig | None = None,
        *,
        synchronous: str | None = None,
        lightings: Sequence[str] | None = None,
    ) -> None:
        self.path = Path(path)
        self.config = config
        if lightings is not None:
            offered = tuple(dict.fromkeys(str(l) for l in lightings))
            if not offered:
                raise StudyError("the editing study needs at least one lighting to offer")
        elif config is None:
            offered = tuple(LIGHTINGS)
        else:
            offered = tuple(dict.fromkeys((*LIGHTINGS, *config.lightings)))
        self.lightings = offered
        sync = (synchronous or (config.synchronous if config is not None else "full")).upper()
        if sync not in ("FULL", "NORMAL"):
            raise StudyError(f"synchronous={synchronous!r}: use full (fsync each commit) or normal")
        try:
            # A commit is in the WAL before the call returns either way (SessionStore); FULL also
            # fsyncs each commit (survives power loss, ~5 ms a commit here), NORMAL leaves that to
            # the next checkpoint (~0.3 ms a commit).
            self._store = SessionStore(self.path, _SCHEMA, synchronous=sync)
        except (sqlite3.Error, OSError) as exc:
            raise StudyError(f"session log {self.path} cannot be opened: {exc}") from None
        if config is not None:
            snap = config.snapshot()
            old = self.meta("config")
            if old is not None:
                if old["task"] != snap["task"] or [t["id"] for t in old["targets"]] != [
                    t["id"] for t in snap["targets"]
                ]:
                    raise StudyError(
                        f"session log {self.path} belongs to another study ({old['name']}, task {old['task']}); "
                        "use a new --db file"
                    )
            self.set_meta("config", snap)

    # -- plumbing ---------------------------------------------------------------------------
    def close(self) -> None:
        self._store.close()

    def _write(self, fn: Callable[[sqlite3.Connection], Any]) -> Any:
        return self._store.write(fn)

    def _stamp(
        self, participant_id: str, seq: int, t: float, event: str, payload: Mapping[str, Any], **columns: Any
    ) -> None:
        """Set a trial's ``columns`` once (the first of them still NULL) and log ``event`` with
        ``payload`` at time ``t``, in one transaction."""
        assignments = ", ".join(f"{name} = ?" for name in columns)  # the callers' column names, not input
        first = next(iter(columns))

        def do(db: sqlite3.Connection) -> None:
            db.execute(
                f"UPDATE trials SET {assignments} WHERE participant_id = ? AND seq = ? AND {first} IS NULL",
                (*columns.values(), participant_id, seq),
            )
            db.execute(
                "INSERT INTO events (participant_id, seq, t, type, payload) VALUES (?, ?, ?, ?, ?)",
                (participant_id, seq, t, event, json.dumps(payload)),
            )

        self._write(do)

    def _rows(self, sql: str, args: Sequence[Any] = ()) -> list[dict[str, Any]]:
        return self._store.rows(sql, args)

    def meta(self, key: str) -> Any:
        rows = self._rows("SELECT value FROM meta WHERE key = ?", (key,))
        return json.loads(rows[0]["value"]) if rows else None

    def set_meta(self, key: str, value: Any) -> None:
        self._write(lambda db: db.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, json.dumps(value))))

    # -- participants -----------------------------------------------------------------------
    def join(self) -> tuple[str, str]:
        """Create a participant with their plan; returns ``(participant_id, secret)``."""
        if self.config is None:
            raise StudyError(f"session log {self.path} was opened without a study config")
        secret = secrets.token_urlsafe(24)

        def do(db: sqlite3.Connection) -> str:
            idx = db.execute("SELECT COALESCE(MAX(idx) + 1, 0) FROM participants").fetchone()[0]
            pid = f"p{idx + 1:03d}"
            db.execute(
                "INSERT INTO participants (participant_id, idx, secret_sha256, created) VALUES (?, ?, ?, ?)",
                (pid, idx, hash_secret(secret), time.time()),
            )
            for t in plan_session(self.config, idx):
                db.execute(
                    "INSERT INTO trials (participant_id, seq, phase, block, trial, condition, target_id, lighting) "
                    "VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                    (pid, t.seq, t.phase, t.block, t.trial, t.condition, t.target_id, t.lighting),
                )
            return pid

        return self._write(do), secret

    def authenticate(self, participant_id: str, secret: str) -> str:
        """The participant id when ``secret`` is theirs; else :class:`StudyError`."""
        rows = self._rows("SELECT secret_sha256 FROM participants WHERE participant_id = ?", (participant_id,))
        if not rows or not secret_matches(secret, rows[0]["secret_sha256"]):
            raise SessionAuthError("unknown session: start the study again from its first page")
        return participant_id

    def participant(self, participant_id: str) -> dict[str, Any]:
        rows = self._rows("SELECT * FROM participants WHERE participant_id = ?", (participant_id,))
        if not rows:
            raise StudyError(f"unknown participant {participant_id!r}")
        return rows[0]

    def trials(self, participant_id: str) -> list[dict[str, Any]]:
        return self._rows("SELECT * FROM trials WHERE participant_id = ? ORDER BY seq", (participant_id,))

    def state(self, participant_id: str, *, now: float | None = None) -> dict[str, Any]:
        """Where the participant is: ``stage`` (``demographics|trial|rating|break|done``), the
        current ``trial`` row (with its stored editor ``state``), progress counts and the break."""
        now = time.time() if now is None else now
        person = self.participant(participant_id)
        trials = self.trials(participant_id)
        out: dict[str, Any] = {
            "participant_id": participant_id,
            "total": len(trials),
            "completed": sum(t["satisfaction"] is not None for t in trials),
        }
        if person["demographics"] is None:
            return {**out, "stage": "demographics"}
        current = next((t for t in trials if t["satisfaction"] is None), None)
        if current is None:
            return {**out, "stage": "done"}
        if (
            current["block"] == 2
            and current["trial"] == 1
            and current["started_at"] is None
            and person["break_done"] is None
        ):
            started = person["break_started"]
            if started is None:
                self._write(
                    lambda db: db.execute(
                        "UPDATE participants SET break_started = ? WHERE participant_id = ? AND break_started IS NULL",
                        (now, participant_id),
                    )
                )
                started = now
            left = max(0.0, (self.config.break_seconds if self.config else 0.0) - (now - started))
            return {**out, "stage": "break", "break_left_s": left}
        current = dict(current)
        current["state"] = json.loads(current["state"]) if current["state"] else None
        stage = "rating" if current["submitted_at"] is not None else "trial"
        return {**out, "stage": stage, "trial": current}

    def save_demographics(self, participant_id: str, answers: Mapping[str, Any]) -> None:
        """Store the questionnaire once (a repeat with the same answers is a no-op)."""
        text = json.dumps(dict(answers), sort_keys=True)

        def do(db: sqlite3.Connection) -> None:
            old = db.execute(
                "SELECT demographics FROM participants WHERE participant_id = ?", (participant_id,)
            ).fetchone()
            if old is None:
                raise StudyError(f"unknown participant {participant_id!r}")
            if old[0] is not None:
                if old[0] != text:
                    raise SessionConflict("demographics were already answered")
                return
            db.execute("UPDATE participants SET demographics = ? WHERE participant_id = ?", (text, participant_id))

        self._write(do)

    def end_break(self, participant_id: str, *, now: float | None = None) -> None:
        """Leave the break (refused while its minimum time is not over)."""
        state = self.state(participant_id, now=now)
        if state["stage"] != "break":
            return
        if state["break_left_s"] > 0:
            raise SessionConflict(f"the break lasts {state['break_left_s']:.0f} s more")
        t = time.time() if now is None else now
        self._write(
            lambda db: db.execute(
                "UPDATE participants SET break_done = ? WHERE participant_id = ?", (t, participant_id)
            )
        )

    # -- trials -----------------------------------------------------------------------------
    def _current(self, participant_id: str, seq: Any, stage: str) -> dict[str, Any]:
        if isinstance(seq, bool) or not isinstance(seq, int):
            raise StudyError(f"trial {seq!r} must be an integer")
        state = self.state(participant_id)
        trial = state.get("trial")
        if trial is None or trial["seq"] != seq:
            raise SessionConflict(f"trial {seq} is not the current trial of {participant_id} (stage {state['stage']})")
        if state["stage"] != stage:
            raise SessionConflict(f"trial {seq} is in stage {state['stage']}, not {stage}")
        return trial

    def start_trial(self, participant_id: str, seq: int, *, now: float | None = None) -> dict[str, Any]:
        """Mark the current trial as shown (its clock starts the first time only)."""
        trial = self._current(participant_id, seq, "trial")
        if trial["started_at"] is None:
            t = time.time() if now is None else now
            self._stamp(participant_id, seq, t, "start", {}, started_at=t)
            trial["started_at"] = t
        return trial

    def initial_lighting(self, trial: Mapping[str, Any]) -> str:
        """The lighting a trial's editor starts under: the trial's own when offered, else the first
        offered (a natural-task target's label, e.g. ``envmap``, is no editor lighting)."""
        return trial["lighting"] if trial["lighting"] in self.lightings else self.lightings[0]

    def log_event(
        self,
        participant_id: str,
        seq: int,
        etype: str,
        payload: Mapping[str, Any],
        *,
        client_event_id: str | None = None,
        check: Callable[[dict[str, Any]], None] | None = None,
        now: float | None = None,
    ) -> dict[str, Any]:
        """Validate and store one editor event of the current trial (committed on return).

        ``check(clean_payload)`` may raise a :class:`StudyError` for what only the caller knows
        (e.g. that a point lies inside the manifold's hull). A repeated ``client_event_id`` is
        stored once. A lighting event counts as a toggle only when it changes the lighting (a
        repeat of the current one is logged, not counted). Returns
        ``{"stored": bool, "event_id": int | None}``.
        """
        trial = self._current(participant_id, seq, "trial")
        clean = check_event(trial["condition"], etype, payload, self.lightings)
        if check is not None:
            check(clean)
        if client_event_id is not None and (not isinstance(client_event_id, str) or not 0 < len(client_event_id) <= 64):
            raise StudyError("client_event_id must be a string of 1..64 characters")
        if trial["started_at"] is None:  # only once the event is known to be good: a refused one writes nothing
            self.start_trial(participant_id, seq, now=now)
        t = time.time() if now is None else now

        def do(db: sqlite3.Connection) -> dict[str, Any]:
            cur = db.execute(
                "INSERT OR IGNORE INTO events (participant_id, seq, t, type, payload, client_event_id) VALUES (?, ?, ?, ?, ?, ?)",
                (participant_id, seq, t, etype, json.dumps(clean), client_event_id),
            )
            if cur.rowcount == 0:
                return {"stored": False, "event_id": None}
            old = db.execute(
                "SELECT state FROM trials WHERE participant_id = ? AND seq = ?", (participant_id, seq)
            ).fetchone()[0]
            old = json.loads(old) if old else {}
            merged = {**old, **{k: v for k, v in clean.items() if k != "param"}}
            before = old.get("lighting") or self.initial_lighting(trial)
            toggle = 1 if etype == "lighting" and clean["lighting"] != before else 0
            db.execute(
                "UPDATE trials SET state = ?, lighting_toggles = lighting_toggles + ? WHERE participant_id = ? AND seq = ?",
                (json.dumps(merged), toggle, participant_id, seq),
            )
            return {"stored": True, "event_id": cur.lastrowid}

        return self._write(do)

    def submit(
        self,
        participant_id: str,
        seq: int,
        params: Mapping[str, Any],
        *,
        x: float | None = None,
        y: float | None = None,
        lighting: str | None = None,
        now: float | None = None,
    ) -> dict[str, Any]:
        """Store the final material of the current trial and stop its clock.

        A repeat of the same submission (a retried request) is acknowledged without a change.
        """
        material = validate_params(params)
        if lighting is not None:
            check_lighting(lighting, self.lightings, "submitted lighting")
        state = self.state(participant_id)
        trial = state.get("trial")
        if trial is not None and trial["seq"] == seq and state["stage"] == "rating":
            same = all(abs(trial[k] - v) <= 1e-12 * max(1.0, abs(v)) for k, v in material.to_dict().items())
            if same:
                return {"stored": False, "time_s": trial["submitted_at"] - trial["started_at"]}
            raise SessionConflict(f"trial {seq} was already submitted with other parameters")
        trial = self._current(participant_id, seq, "trial")
        if trial["started_at"] is None:
            trial = self.start_trial(participant_id, seq, now=now)
        xs = None if x is None else finite_number("x", x)
        ys = None if y is None else finite_number("y", y)
        t = time.time() if now is None else now
        payload = {"params": material.to_dict(), "x": xs, "y": ys, "lighting": lighting}

        self._stamp(
            participant_id,
            seq,
            t,
            "submit",
            payload,
            submitted_at=t,
            roughness=material.roughness,
            sigma_t=material.sigma_t,
            albedo=material.albedo,
            g=material.g,
            x=xs,
            y=ys,
        )
        return {"stored": True, "time_s": t - trial["started_at"]}

    def rate(self, participant_id: str, seq: int, satisfaction: Any, *, now: float | None = None) -> dict[str, Any]:
        """Store the 1..7 satisfaction rating of the submitted current trial (a repeat is a no-op)."""
        check_satisfaction(satisfaction)
        rows = self._rows("SELECT satisfaction FROM trials WHERE participant_id = ? AND seq = ?", (participant_id, seq))
        if rows and rows[0]["satisfaction"] is not None:
            if rows[0]["satisfaction"] == satisfaction:
                return {"stored": False}
            raise SessionConflict(f"trial {seq} was already rated {rows[0]['satisfaction']}")
        self._current(participant_id, seq, "rating")
        t = time.time() if now is None else now
        self._stamp(participant_id, seq, t, "rate", {"satisfaction": satisfaction}, satisfaction=satisfaction)
        return {"stored": True}

    # -- read-outs --------------------------------------------------------------------------
    def all_trials(self) -> pd.DataFrame:
        return pd.DataFrame(self._rows("SELECT * FROM trials ORDER BY participant_id, seq"))

    def all_events(self) -> pd.DataFrame:
        return pd.DataFrame(self._rows("SELECT * FROM events ORDER BY event_id"))

    def all_participants(self) -> pd.DataFrame:
        return pd.DataFrame(
            self._rows(
                "SELECT participant_id, idx, created, demographics, break_started, break_done FROM participants ORDER BY idx"
            )
        )
