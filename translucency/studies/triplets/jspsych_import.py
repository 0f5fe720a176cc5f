"""Import the data of the jsPsych export (:mod:`translucency.studies.triplets.jspsych`) into the responses table.

``translucency study import --format jspsych FILE... --study STUDY --out responses.csv`` reads
jsPsych's data as the export saves it, of one or many participants: JSON (one array of trial
objects, as ``jsPsych.data.get().json()`` or ``--save local`` writes it; several arrays or objects one
after another, as a JATOS results export holds them) or CSV (``jsPsych.data.get().csv()``).

The rows whose ``task`` is :data:`~translucency.studies.triplets.jspsych.JSPSYCH_TASK` are the answers;
the trial's design columns (controls, expected answers, lighting) come from the study's design,
not from the file. The browser check's row gives each participant's display (window size,
device-pixel ratio, screen size, full-screen state, browser, OS, User-Agent), written to a
participants table beside the responses (the runner's ``/admin/participants`` columns, plus
``browser, browser_version, os, mobile``).

Participants are pseudonymous as in ``study export-data``
(:func:`translucency.studies.triplets.psychds.pseudonymise`: participant and session ids become salted-hash
pseudonyms, completion codes and User-Agents are left out) unless ``keep_identifiers``.

Refused, with one line naming the file, the row (1-based: the trial object's place in the JSON,
the CSV row after the header) and the trial, and nothing written: a file that is not complete
JSON or CSV (a truncated download), data of another export format, a trial the design does not
have or whose images differ from the design's (another study's data), a trial of another HIT than
the participant's, a trial answered twice by one participant (in one file or across files), a
trial without an answer, an impossible response time, and a participant who did not answer every
trial of their HIT.
"""

from __future__ import annotations

import csv
import io
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pandas as pd

from ..._io import atomic_write_csv
from ...errors import StudyError
from ..io import (
    OPTIONAL_RESPONSE_COLUMNS,
    RESPONSE_COLUMNS,
    Study,
    read_study,
    response_row,
    rt_ms_problem,
    write_responses,
)
from .jspsych import DATA_FORMAT, JSPSYCH_TASK
from .psychds import load_salt, pseudonymise
from .runner_sessions import PARTICIPANT_ID_PATTERN

__all__ = [
    "JSPSYCH_PARTICIPANT_COLUMNS",
    "JspsychData",
    "read_jspsych_rows",
    "jspsych_answers",
    "answers_of_rows",
    "import_jspsych",
]

#: Columns of the participants table (the runner's participant columns the export records, then
#: the browser check's own).
JSPSYCH_PARTICIPANT_COLUMNS = (
    "participant_id",
    "study_id",
    "session_id",
    "hit_id",
    "completion_code",
    "viewport_w",
    "viewport_h",
    "device_pixel_ratio",
    "screen_w",
    "screen_h",
    "fullscreen",
    "user_agent",
    "browser",
    "browser_version",
    "os",
    "mobile",
)
# participants column -> the browser check's data field
_BROWSER_FIELDS = {
    "viewport_w": "width",
    "viewport_h": "height",
    "device_pixel_ratio": "device_pixel_ratio",
    "screen_w": "screen_w",
    "screen_h": "screen_h",
    "fullscreen": "fullscreen",
    "user_agent": "user_agent",
    "browser": "browser",
    "browser_version": "browser_version",
    "os": "os",
    "mobile": "mobile",
}


@dataclass(frozen=True)
class JspsychData:
    """Answers read from jsPsych data files.

    Attributes
    ----------
    responses : DataFrame
        :data:`~translucency.studies.io.RESPONSE_COLUMNS` plus ``study_id, session_id``, one row per
        answer, per participant in the order answered.
    participants : DataFrame
        :data:`JSPSYCH_PARTICIPANT_COLUMNS`, one row per participant.
    """

    responses: pd.DataFrame
    participants: pd.DataFrame


def _truncated(path: Path, reason: str) -> StudyError:
    return StudyError(
        f"{path}: not complete jsPsych data ({reason}); the file looks truncated or is not jsPsych's "
        "JSON or CSV: download or export it again"
    )


def _json_rows(text: str, path: Path) -> list[dict[str, Any]]:
    """The trial objects of a JSON file: one array or object, or several one after another (a
    JATOS results export holds one participant's array after another)."""
    decoder = json.JSONDecoder()
    values, at = [], 0
    while True:
        while at < len(text) and text[at].isspace():
            at += 1
        if at == len(text):
            break
        try:
            value, at = decoder.raw_decode(text, at)
        except ValueError as exc:
            raise _truncated(path, f"line {exc.lineno}: {exc.msg} at column {exc.colno}") from None
        values.append(value)
    rows: list[dict[str, Any]] = []
    for value in values:
        items = value if isinstance(value, list) else [value]
        for item in items:
            if not isinstance(item, dict):
                raise StudyError(
                    f"{path}: holds a JSON {type(item).__name__} where jsPsych writes one object per trial"
                )
            rows.append(item)
    return rows


def _csv_rows(text: str, path: Path) -> list[dict[str, Any]]:
    reader = csv.reader(io.StringIO(text))
    try:
        table = list(reader)
    except csv.Error as exc:
        raise _truncated(path, str(exc)) from None
    if not table:
        raise StudyError(f"{path}: the file is empty; export the participant's data again")
    header = [h.strip() for h in table[0]]
    rows = []
    for number, cells in enumerate(table[1:], start=1):
        if not any(c.strip() for c in cells):
            continue
        if len(cells) != len(header):
            raise _truncated(path, f"row {number} has {len(cells)} of the header's {len(header)} fields")
        rows.append(dict(zip(header, cells)))
    return rows


def read_jspsych_rows(path: str | os.PathLike) -> list[dict[str, Any]]:
    """Every data row of one jsPsych JSON or CSV file, in file order (JSON values as parsed, CSV
    cells as text).

    Raises
    ------
    StudyError
        A missing, unreadable or empty file, or one that is not complete JSON or CSV.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise StudyError(f"{p}: no such file; pass the jsPsych data files (JSON or CSV) of the export") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise StudyError(f"{p}: cannot read the file ({exc})") from None
    if not text.strip():
        raise StudyError(f"{p}: the file is empty; export the participant's data again")
    if text.lstrip()[0] in "[{":
        return _json_rows(text, p)
    return _csv_rows(text, p)


def _text(value: Any) -> str:
    return "" if value is None or (isinstance(value, float) and np.isnan(value)) else str(value).strip()


def _number(value: Any) -> float:
    text = _text(value)
    try:
        return float(text) if text else np.nan
    except ValueError:
        return np.nan


def _flag(value: Any) -> Any:
    text = _text(value).lower()
    return {"true": True, "false": False}.get(text, pd.NA)


def jspsych_answers(paths: Sequence[str | os.PathLike], study: Study) -> JspsychData:
    """Read and check jsPsych data files of ``study`` (see the module docstring).

    Returns
    -------
    JspsychData

    Raises
    ------
    StudyError
        Any of the refusals of the module docstring (one line: the file, row and trial).
    """
    if not paths:
        raise StudyError("give the jsPsych data files to import (JSON or CSV, one or more)")
    return answers_of_rows([(str(p), read_jspsych_rows(p)) for p in paths], study)


def answers_of_rows(sources: Sequence[tuple[str, Sequence[Any]]], study: Study) -> JspsychData:
    """:func:`jspsych_answers` of data already read: (source name, its data rows) per source (the
    runner's ``POST /jspsych`` checks a posted array with it).

    Raises
    ------
    StudyError
        Any of the refusals of the module docstring; messages name the source for the file.
    """
    trials = {t["trial_id"]: t for t in study.design.to_dict("records")}
    hit_trials = {h: list(study.hit(h)["trial_id"]) for h in study.hit_ids}
    rows: list[dict[str, Any]] = []
    people: dict[str, dict[str, Any]] = {}
    where: dict[str, str] = {}  # participant -> the file they were first read from
    seen: dict[tuple[str, str], str] = {}
    for path, data_rows in sources:
        found = 0
        for number, row in enumerate(data_rows, start=1):
            at = f"{path} row {number}"
            if not isinstance(row, dict):
                raise StudyError(f"{at}: holds a JSON {type(row).__name__} where jsPsych writes one object per trial")
            if _text(row.get("task")) == "browser-check":
                pid = _text(row.get("participant_id"))
                if pid:
                    people.setdefault(pid, {}).update(
                        {column: row.get(field) for column, field in _BROWSER_FIELDS.items()}
                    )
                continue
            if _text(row.get("task")) != JSPSYCH_TASK:
                continue
            found += 1
            trial_id = _text(row.get("trial_id"))
            pid, trial, hit_id = _designed_trial(at, row, trial_id, trials, study)
            person = people.setdefault(pid, {})
            if person.setdefault("hit_id", hit_id) != hit_id:
                raise StudyError(
                    f"{at}: trial {trial_id!r}: participant {pid!r} answers HIT {hit_id!r} after HIT "
                    f"{person['hit_id']!r}; each participant answers one HIT (is one file two runs?)"
                )
            if (pid, trial_id) in seen:
                raise StudyError(
                    f"{at}: participant {pid!r} answers trial {trial_id!r} again (first at {seen[(pid, trial_id)]}); "
                    "each participant answers each trial once: remove the repeated data"
                )
            seen[(pid, trial_id)] = at
            choice = _text(row.get("choice")).lower()
            if choice not in ("a", "b"):
                raise StudyError(f"{at}: trial {trial_id!r} has no response (choice {choice!r}; expected a or b)")
            rt = _number(row.get("rt"))
            problem = "rt is not a number" if np.isnan(rt) else rt_ms_problem(rt)
            if problem:
                raise StudyError(f"{at}: trial {trial_id!r}: {problem}")
            where.setdefault(pid, path)
            for key in ("study_id", "session_id", "completion_code"):
                person.setdefault(key, _text(row.get(key)))
            rows.append(
                response_row(pid, trial, choice, rt, study_id=person["study_id"], session_id=person["session_id"])
            )
        if found == 0:
            raise StudyError(
                f"{path}: no 2AFC trials (rows with task {JSPSYCH_TASK!r}): not the data of "
                "'translucency study export --format jspsych'"
            )
    answered = {pid for pid, _ in seen}
    for pid in answered:
        hit_id = people[pid]["hit_id"]
        missing = [t for t in hit_trials[hit_id] if (pid, t) not in seen]
        if missing:
            total = len(hit_trials[hit_id])
            raise StudyError(
                f"{where[pid]}: participant {pid!r} answered {total - len(missing)} of the {total} trials of HIT "
                f"{hit_id!r}; trial {missing[0]!r} has no answer (an unfinished run or a truncated file)"
            )
    responses = pd.DataFrame(rows, columns=list(RESPONSE_COLUMNS) + list(OPTIONAL_RESPONSE_COLUMNS))
    return JspsychData(responses, _participants_frame(people, responses))


def _designed_trial(
    at: str, row: dict[str, Any], trial_id: str, trials: dict[str, dict[str, Any]], study: Study
) -> tuple[str, dict[str, Any], str]:
    """(participant id, design row, HIT) of a 2AFC data row, which must be this export's (its data
    format), a valid id's, and the design's trial as shown and in its HIT; else one line naming ``at``."""
    if _text(row.get("data_format")) != DATA_FORMAT:
        raise StudyError(
            f"{at}: trial {trial_id!r} has data_format {_text(row.get('data_format'))!r}, not "
            f"{DATA_FORMAT!r}: data of another export; export the study again with this toolkit"
        )
    pid = _text(row.get("participant_id"))
    if not PARTICIPANT_ID_PATTERN.match(pid):
        raise StudyError(f"{at}: trial {trial_id!r} has participant_id {pid!r}; ids are letters, digits, . _ -")
    trial = trials.get(trial_id)
    if trial is None:
        raise StudyError(f"{at}: trial {trial_id!r} is not in the design of {study.root}: data of another study")
    shown = tuple(_text(row.get(c)) for c in ("reference", "candidate_a", "candidate_b"))
    designed = (trial["reference"], trial["candidate_a"], trial["candidate_b"])
    if shown != designed:
        raise StudyError(
            f"{at}: trial {trial_id!r} shows {' / '.join(shown)} but the design of {study.root} has "
            f"{' / '.join(designed)} (reference / a / b): data of another study"
        )
    hit_id = _text(row.get("hit_id"))
    if hit_id != trial["hit_id"]:
        raise StudyError(
            f"{at}: trial {trial_id!r} is recorded in HIT {hit_id!r} but belongs to HIT "
            f"{trial['hit_id']!r} of {study.root}: data of another study"
        )
    return pid, trial, hit_id


def _participants_frame(people: dict[str, dict[str, Any]], responses: pd.DataFrame) -> pd.DataFrame:
    """One row per participant who answered, in the order of their first answer: the browser check's
    display and the ids, typed."""
    participants = pd.DataFrame(
        [{"participant_id": pid, **people[pid]} for pid in dict.fromkeys(responses["participant_id"])],
        columns=list(JSPSYCH_PARTICIPANT_COLUMNS),
    )
    for column in ("viewport_w", "viewport_h", "screen_w", "screen_h"):
        participants[column] = participants[column].map(_number).round().astype("Int64")
    participants["device_pixel_ratio"] = participants["device_pixel_ratio"].map(_number)
    for column in ("fullscreen", "mobile"):
        participants[column] = participants[column].map(_flag)
    return participants


def import_jspsych(
    paths: Sequence[str | os.PathLike],
    study_dir: str | os.PathLike,
    out: str | os.PathLike,
    *,
    participants_out: str | os.PathLike | None = None,
    keep_identifiers: bool = False,
    salt_file: str | os.PathLike | None = None,
) -> dict[str, Any]:
    """Import jsPsych data files into a responses CSV and a participants CSV.

    Parameters
    ----------
    paths : sequence of path
        jsPsych JSON or CSV files (see the module docstring).
    study_dir : path
        The study folder the export was made from.
    out : path
        The responses CSV to write (:data:`~translucency.studies.io.RESPONSE_COLUMNS` and
        ``study_id, session_id``: ``study filter``, ``study accuracy``, ``study export-data`` read it).
    participants_out : path, optional
        The participants CSV (default ``<out's stem>-participants.csv`` beside ``out``).
    keep_identifiers : bool, default=False
        Keep participant and session ids, completion codes and User-Agents (a private archive).
    salt_file : path, optional
        The pseudonyms' secret salt (default ``<first file>.salt`` beside it; created the first
        time, as ``study export-data`` does).

    Returns
    -------
    dict
        ``out, participants_out, responses, participants, controls, pseudonymous, salt_file``.

    Raises
    ------
    StudyError
        What :func:`jspsych_answers` refuses; nothing is written then.
    """
    study = read_study(study_dir)
    data = jspsych_answers(paths, study)
    out = Path(out)
    participants_out = (
        Path(participants_out) if participants_out is not None else out.with_name(f"{out.stem}-participants.csv")
    )
    if participants_out.resolve() == out.resolve():
        raise StudyError(f"--participants-out {participants_out} is --out: give two files")
    tables = {"responses": data.responses, "participants": data.participants}
    salt_path = None
    if not keep_identifiers:
        salt_path = (
            Path(salt_file) if salt_file is not None else Path(paths[0]).with_name(Path(paths[0]).name + ".salt")
        )
        tables = pseudonymise(tables, load_salt(salt_path))
    write_responses(out, tables["responses"])
    atomic_write_csv(participants_out, tables["participants"])
    return {
        "out": str(out),
        "participants_out": str(participants_out),
        "responses": len(data.responses),
        "participants": len(data.participants),
        "controls": int(data.responses["is_control"].sum()),
        "pseudonymous": salt_path is not None,
        "salt_file": None if salt_path is None else str(salt_path),
    }
