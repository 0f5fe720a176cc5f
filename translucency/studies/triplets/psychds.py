"""Psych-DS export of study data: a self-describing dataset folder (``study export-data``).

Psych-DS (https://psych-ds.github.io/) is a community standard for behavioural data sets:

- ``dataset_description.json`` at the root, JSON-LD with ``"@context": "https://schema.org"``,
  ``"@type": "Dataset"``, ``name``, ``description`` and ``variableMeasured``; here every column of
  every data file is one schema.org ``PropertyValue`` (name, description, unit, range), which makes
  it the machine-readable data dictionary;
- ``data/`` with CSV files (UTF-8, a header row, the same number of cells in every row) whose names
  are keyword-value pairs ending in ``_data.csv`` (``study-<label>_task-2afc_data.csv``), long
  format (one observation per row);
- conventional extra folders: ``documentation/data_dictionary.csv`` (the same dictionary as a
  table, for people) and ``provenance.json``.

Published data are pseudonymous by default: participant and session ids become stable pseudonyms
(``P`` and 16 hex digits of an HMAC-SHA256 of the id under a secret salt that is kept in a file
outside the dataset, beside the source unless ``salt_file`` says where), completion codes and
User-Agent strings are left out (the User-Agent's device class and the recorded viewport stay), and
the dataset description says so. ``keep_identifiers=True`` keeps the raw values, for a private archive.

Three sources: the 2AFC runner's database (responses with Prolific's study and session ids, and
one row per participant with the recorded display), a responses CSV (imported MTurk results or a
runner export, :func:`translucency.studies.io.read_responses`) and the editing study's trials CSV.
:func:`psychds_problems` checks a folder against the rules of the standard that can be checked
offline (the official validator is a JavaScript application).
"""

from __future__ import annotations

import csv
import hashlib
import hmac
import io
import json
import os
import re
import secrets
import shutil
import sqlite3
import tempfile
from pathlib import Path
from typing import Any, Mapping

import pandas as pd

from ..._io import (
    atomic_write_bytes,
    atomic_write_csv,
    atomic_write_json,
    hash_files,
    is_inside,
    write_provenance,
)
from ...errors import InputFileError, StudyError
from .evaluate import is_simulated
from ..io import read_responses, read_study
from .runner_sessions import export_participants, export_responses
from ..trials import read_trials

__all__ = [
    "PSYCHDS_VARIABLES",
    "PSEUDONYMISED_COLUMNS",
    "LEFT_OUT_COLUMNS",
    "export_psychds",
    "psychds_problems",
    "pseudonymise",
    "load_salt",
    "write_psychds",
]

#: Columns whose values identify a person and become salted-hash pseudonyms in a published dataset.
PSEUDONYMISED_COLUMNS = ("participant_id", "session_id")
#: Columns left out of a published dataset: the code that pays a participant, and the browser's
#: User-Agent string (with the screen, close to a fingerprint); ``device_class`` replaces the latter.
LEFT_OUT_COLUMNS = ("completion_code", "user_agent")
#: The longest dataset name: it labels file names, which file systems cap at 255 bytes.
MAX_NAME_LENGTH = 64

_ID = "identifier"
# column -> (description, unit or None, minValue, maxValue); shared by every source
PSYCHDS_VARIABLES: dict[str, tuple[str, str | None, float | None, float | None]] = {
    "participant_id": (
        "Participant identifier (Prolific's PROLIFIC_PID, MTurk's WorkerId or the runner's own id; a pseudonym P + 16 hex digits in a published dataset).",
        _ID,
        None,
        None,
    ),
    "study_id": ("Prolific's STUDY_ID from the participant's link; empty when the link had none.", _ID, None, None),
    "session_id": (
        "Prolific's SESSION_ID from the participant's link (a pseudonym in a published dataset); empty when the link had none.",
        _ID,
        None,
        None,
    ),
    "hit_id": ("The page of trials (HIT) the participant was given.", _ID, None, None),
    "trial_id": ("Trial identifier in the study design.", _ID, None, None),
    "reference": ("Stimulus id of the reference image (shown on top).", _ID, None, None),
    "candidate_a": ("Stimulus id of the left candidate (key F or left arrow).", _ID, None, None),
    "candidate_b": ("Stimulus id of the right candidate (key J or right arrow).", _ID, None, None),
    "choice": ("The candidate judged more similar to the reference: a (left) or b (right).", None, None, None),
    "is_control": (
        "Whether the trial is a control trial (one candidate is the reference itself): true or false.",
        None,
        None,
        None,
    ),
    "expected": ("Control trials: the correct answer (a or b); empty on test trials.", None, None, None),
    "lighting": ("Lighting of the images: front, side or back.", None, None, None),
    "rt_ms": (
        "Response time from the frame the three decoded images were displayed to the answer; NA when not recorded.",
        "millisecond",
        0,
        86_400_000,
    ),
    "answered_at": ("When the answer was stored (UTC, ISO 8601).", "ISO 8601 UTC timestamp", None, None),
    "consented_at": ("When the participant gave consent (UTC, ISO 8601).", "ISO 8601 UTC timestamp", None, None),
    "completed_at": (
        "When the participant finished (UTC, ISO 8601); NA when they did not.",
        "ISO 8601 UTC timestamp",
        None,
        None,
    ),
    "completion_code": ("The completion code shown to the participant; NA when they did not finish.", None, None, None),
    "viewport_w": ("Browser viewport width at consent.", "CSS pixel", 1, None),
    "viewport_h": ("Browser viewport height at consent.", "CSS pixel", 1, None),
    "device_pixel_ratio": (
        "window.devicePixelRatio at consent: device pixels per CSS pixel.",
        "device pixels per CSS pixel",
        0,
        None,
    ),
    "screen_w": ("Screen width (window.screen.width) at consent.", "CSS pixel", 1, None),
    "screen_h": ("Screen height (window.screen.height) at consent.", "CSS pixel", 1, None),
    "fullscreen": (
        "Whether the page was in full-screen mode at consent: true or false; NA when not recorded.",
        None,
        None,
        None,
    ),
    "user_agent": ("The browser's User-Agent header at consent.", None, None, None),
    "device_class": (
        "Kind of device, read from the browser's User-Agent at consent: desktop, tablet or mobile; NA when not recorded.",
        None,
        None,
        None,
    ),
    "task": (
        "Editing-study task: matching (reproduce a target) or natural (edit to a described material).",
        None,
        None,
        None,
    ),
    "condition": ("Interface used (e.g. manifold or sliders).", None, None, None),
    "block": ("Block number within the session.", None, 1, None),
    "trial": ("Trial number within the block.", None, 1, None),
    "target_id": ("Target material (matching) or description (natural) of the trial.", _ID, None, None),
    "time_s": ("Time from the trial's start to the participant's submission.", "second", 0, None),
    "satisfaction": ("Participant's satisfaction with the result, 1 (not at all) to 7 (completely).", None, 1, 7),
    "error": (
        "Cubic-root image error between the result and the target (Eq. 5 of the paper); NA without a target.",
        None,
        0,
        None,
    ),
    "roughness": ("Submitted surface roughness (GGX alpha).", None, 0, 1),
    "sigma_t": ("Submitted extinction coefficient of the medium.", "inverse scene unit", 0, None),
    "albedo": ("Submitted single-scattering albedo.", None, 0, 1),
    "g": ("Submitted Henyey-Greenstein phase-function asymmetry.", None, -1, 1),
    "lighting_toggles": (
        "How many times the participant switched the preview lighting during the trial.",
        None,
        0,
        None,
    ),
}

_KEYWORD_FILE = re.compile(r"^[a-z]+-[a-zA-Z0-9]+(_[a-z]+-[a-zA-Z0-9]+)*_data\.csv$")
_SCHEMA_ORG = ("https://schema.org", "https://schema.org/", "http://schema.org", "http://schema.org/")
# schema.org properties of PropertyValue (and its parents) this export uses
_PROPERTY_VALUE_KEYS = {"@type", "type", "name", "description", "unitText", "unitCode", "minValue", "maxValue", "value"}


def _label(text: str) -> str:
    """A Psych-DS keyword value: letters and digits only."""
    label = re.sub(r"[^A-Za-z0-9]", "", str(text))
    if not label:
        raise StudyError(f"{text!r} gives an empty Psych-DS label: use --name with letters or digits")
    if len(label) > MAX_NAME_LENGTH:
        raise StudyError(
            f"--name {str(text)[:20]}... has {len(label)} letters and digits: use at most {MAX_NAME_LENGTH} "
            "(they label the data files' names)"
        )
    return label


def _device_class(user_agent: Any) -> Any:
    """desktop, tablet or mobile from a User-Agent string (the browsers' own conventions: phones say
    "Mobi", iPads and Android tablets do not); NA when none was recorded."""
    if not isinstance(user_agent, str) or not user_agent.strip():
        return pd.NA
    if re.search(r"iPad|Tablet|Android(?!.*Mobi)", user_agent):
        return "tablet"
    return "mobile" if "Mobi" in user_agent else "desktop"


def load_salt(path: Path) -> bytes:
    """The secret salt in ``path``, created (32 random bytes, hex, owner-only) the first time."""
    try:
        text = path.read_text().strip()
    except FileNotFoundError:
        text = secrets.token_hex(32)
        atomic_write_bytes(path, (text + "\n").encode())
        os.chmod(path, 0o600)
    except (OSError, UnicodeDecodeError) as exc:
        raise InputFileError(f"--salt-file {path}: cannot read the salt ({exc})") from None
    if len(text) < 32:
        raise InputFileError(f"--salt-file {path} holds {len(text)} characters: a salt needs at least 32")
    return text.encode()


def pseudonymise(tables: Mapping[str, pd.DataFrame], salt: bytes) -> dict[str, pd.DataFrame]:
    """``tables`` with :data:`PSEUDONYMISED_COLUMNS` replaced by ``P`` + 16 hex digits of
    HMAC-SHA256(salt, value) (one id, one pseudonym, in every table), :data:`LEFT_OUT_COLUMNS`
    removed and a ``device_class`` column in place of ``user_agent``. Empty values stay empty."""

    def pseudonym(value: Any) -> Any:
        if (not isinstance(value, str) and pd.isna(value)) or value == "":
            return value  # missing stays missing
        return "P" + hmac.new(salt, str(value).encode(), hashlib.sha256).hexdigest()[:16]

    out = {}
    for stem, table in tables.items():
        frame = table.copy()
        if "user_agent" in frame.columns:
            frame.insert(
                list(frame.columns).index("user_agent"), "device_class", frame["user_agent"].map(_device_class)
            )
        for column in PSEUDONYMISED_COLUMNS:
            if column in frame.columns:
                frame[column] = frame[column].map(pseudonym)
        out[stem] = frame.drop(columns=[c for c in LEFT_OUT_COLUMNS if c in frame.columns])
    return out


def _runner_tables(db: Path, design: pd.DataFrame, study: Any) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The runner database's answers (joined with the study's design) and participants.

    Raises
    ------
    InputFileError
        ``db`` is not SQLite, is another server's log (the editing study's), or answers trials
        the study's design does not have (the database of another study).
    """
    try:
        responses, participants = export_responses(db, design), export_participants(db)
    except (sqlite3.DatabaseError, pd.errors.DatabaseError) as exc:  # pandas wraps the errors of its queries
        cause = exc.__cause__ if isinstance(exc.__cause__, sqlite3.Error) else exc
        if "no such table" in str(cause) or "no such column" in str(cause):
            raise InputFileError(
                f"--db {db} is not a 2AFC runner database ({cause}): give the responses.sqlite "
                "of 'translucency serve --study' (the editing study exports with 'study export-sessions')"
            ) from None
        raise InputFileError(f"--db {db} is not a SQLite database ({cause})") from None
    unknown = responses.loc[~responses["trial_id"].isin(design["trial_id"]), "trial_id"]
    if len(unknown):
        raise InputFileError(
            f"--db {db} answers trial {unknown.iloc[0]!r} ({len(unknown)} answers in all), which the design "
            f"of --study {study} does not have: is it another study's database?"
        )
    return responses, participants


def _variable(column: str) -> dict[str, Any]:
    description, unit, low, high = PSYCHDS_VARIABLES.get(column, (f"Column {column}.", None, None, None))
    entry: dict[str, Any] = {"@type": "PropertyValue", "name": column, "description": description}
    if unit:
        entry["unitText"] = unit
    if low is not None:
        entry["minValue"] = low
    if high is not None:
        entry["maxValue"] = high
    return entry


def check_new_dataset_folder(out: str | os.PathLike, tables: Mapping[str, pd.DataFrame]) -> None:
    """Refuse an ``out`` that exists and is not an empty folder (a dataset is written whole, new),
    no rows, or a file stem that is not keyword-value pairs."""
    out = Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise StudyError(f"{out} exists and is not an empty folder: give a new --out folder")
    if not tables or all(len(t) == 0 for t in tables.values()):
        raise StudyError("nothing to export: the source has no rows")
    for stem in tables:
        if not _KEYWORD_FILE.match(f"{stem}_data.csv"):
            raise StudyError(f"{stem!r} is not Psych-DS keyword-value pairs (key-value, keys a-z, values a-z A-Z 0-9)")


def write_psychds(
    out: str | os.PathLike,
    tables: Mapping[str, pd.DataFrame],
    *,
    name: str,
    description: str,
    keywords: tuple[str, ...] = (),
    inputs: tuple[Path, ...] = (),
) -> dict[str, Any]:
    """Write a Psych-DS dataset folder holding ``tables`` (file stem without ``_data`` -> table).

    The folder is built next to ``out`` and renamed into place, so a failure leaves nothing; an
    ``out`` that exists and is not empty is refused.

    Returns
    -------
    dict
        ``out``, ``files`` (the data files, relative), ``rows`` per file, ``variables``.

    Raises
    ------
    StudyError
        A non-empty ``out``, a file stem that is not keyword-value pairs, or no data.
    """
    out = Path(out)
    check_new_dataset_folder(out, tables)
    columns = list(dict.fromkeys(c for t in tables.values() for c in t.columns))
    variables = [_variable(c) for c in columns]
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        files = {}
        for stem, table in tables.items():
            frame = table.copy()
            for column in frame.columns:
                if frame[column].dtype == bool:
                    frame[column] = frame[column].map({True: "true", False: "false"})
            path = atomic_write_csv(staging / "data" / f"{stem}_data.csv", frame, na_rep="NA")
            files[str(path.relative_to(staging))] = len(frame)
        atomic_write_json(
            staging / "dataset_description.json",
            {
                "@context": "https://schema.org",
                "@type": "Dataset",
                "name": name,
                "description": description,
                "schemaVersion": "Psych-DS 1.0.0",
                "keywords": list(keywords),
                "variableMeasured": variables,
            },
        )
        atomic_write_csv(
            staging / "documentation" / "data_dictionary.csv",
            pd.DataFrame(
                [
                    {
                        "name": v["name"],
                        "description": v["description"],
                        "unit": v.get("unitText", ""),
                        "min": v.get("minValue", ""),
                        "max": v.get("maxValue", ""),
                    }
                    for v in variables
                ]
            ),
        )
        write_provenance(
            staging,
            config={"name": name, "files": files},
            inputs_hash=hash_files(p for p in inputs if Path(p).is_file()) if inputs else None,
        )
        if out.exists():
            out.rmdir()  # empty (checked above)
        os.replace(staging, out)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return {"out": str(out), "files": sorted(files), "rows": files, "variables": len(variables)}


def _source_tables(
    *,
    db: str | os.PathLike | None,
    responses: str | os.PathLike | None,
    trials: str | os.PathLike | None,
    study: str | os.PathLike | None,
    name: str | None,
) -> tuple[str, dict[str, pd.DataFrame], str, tuple[Path, ...]]:
    """The one source's dataset name, labelled tables, description of what they hold and input files."""
    if sum(x is not None for x in (db, responses, trials)) != 1:
        raise StudyError("give exactly one of --db (with --study), --responses or --trials")
    if db is not None:
        if study is None:
            raise StudyError("--db needs --study (the runner's study folder, for its design)")
        if not Path(db).is_file():
            raise StudyError(f"--db {db} not found: give the runner's responses.sqlite")
        design = read_study(study).design
        name = name or Path(study).resolve().name
        label = _label(name)
        answers, people = _runner_tables(Path(db), design, study)
        tables = {f"study-{label}_task-2afc": answers, f"study-{label}_task-2afc_description-participants": people}
        what, inputs = "2AFC material-similarity responses collected with the translucency study runner", (Path(db),)
    elif responses is not None:
        frame = read_responses(responses)
        name = name or Path(responses).stem
        label = _label(name)
        tables = {f"study-{label}_task-2afc": frame}
        what, inputs = (
            "2AFC material-similarity responses (imported from MTurk Batch results or a runner export)",
            (Path(responses),),
        )
        if is_simulated(frame):  # 'study simulate' answers: the project labels them wherever they go
            what = "SIMULATED (simulated observers, not people): " + what
    else:
        frame = read_trials(trials)
        name = name or Path(trials).resolve().parent.name
        label = _label(name)
        tables = {f"study-{label}_task-editing": frame}
        what, inputs = "Trials of a translucent-material editing study (one row per trial)", (Path(trials),)
    return name, tables, what, inputs


def _privacy(
    keep_identifiers: bool, salt_file: str | os.PathLike | None, source: Path, out: str | os.PathLike
) -> tuple[str, Path | None]:
    """The description's privacy sentence and the salt file (None when identifiers are kept)."""
    if keep_identifiers:
        keep = (
            "It keeps the source's participant and session ids, completion codes and User-Agent "
            "strings: a private archive, not for publication."
        )
        return keep, None
    privacy = (
        "Participant and session ids are pseudonyms (HMAC-SHA256 of the source's ids under a secret "
        "salt kept outside the dataset; one participant, one pseudonym, in every file); completion codes "
        "and User-Agent strings are left out (device_class, read from the User-Agent, and the recorded "
        "viewport stay)."
    )
    salt_path = Path(salt_file) if salt_file is not None else source.with_name(source.name + ".salt")
    if is_inside(salt_path, out):
        raise StudyError(f"--salt-file {salt_path} is inside the dataset --out {out}: keep the salt outside it")
    return privacy, salt_path


def export_psychds(
    out: str | os.PathLike,
    *,
    db: str | os.PathLike | None = None,
    responses: str | os.PathLike | None = None,
    trials: str | os.PathLike | None = None,
    study: str | os.PathLike | None = None,
    name: str | None = None,
    keep_identifiers: bool = False,
    salt_file: str | os.PathLike | None = None,
) -> dict[str, Any]:
    """Export one source as a Psych-DS dataset (``translucency study export-data --format psych-ds``).

    The dataset is pseudonymous unless ``keep_identifiers``: :func:`pseudonymise` with the salt of
    ``salt_file`` (default: ``SOURCE.salt`` beside the source, created the first time, so that one
    source's exports share pseudonyms; never inside the dataset).

    Parameters
    ----------
    out : path
        The dataset folder to create (new or empty).
    db : path, optional
        The 2AFC runner's SQLite file; needs ``study`` (its design). Writes the responses
        (``task-2afc``) and the participants (``task-2afc_description-participants``).
    responses : path, optional
        A responses CSV (``study import``: MTurk Batch results or a runner export).
    trials : path, optional
        The editing study's trials CSV (``task-editing``).
    study : path, optional
        The 2AFC study folder (with ``db``).
    name : str, optional
        The dataset's name (default: the study or file name); its letters and digits label the files
        (at most :data:`MAX_NAME_LENGTH`).
    keep_identifiers : bool, default=False
        Keep participant and session ids, completion codes and User-Agent strings (a private archive).
    salt_file : path, optional
        The file holding the pseudonyms' secret salt (see above).

    Returns
    -------
    dict
        As :func:`write_psychds`, plus ``pseudonymous`` and ``salt_file`` (None with ``keep_identifiers``).

    Raises
    ------
    StudyError
        Not exactly one source, ``db`` without ``study``, or what :func:`write_psychds` raises.
    InputFileError
        An unreadable source (file and row named).
    """
    name, tables, what, inputs = _source_tables(db=db, responses=responses, trials=trials, study=study, name=name)
    privacy, salt_path = _privacy(keep_identifiers, salt_file, inputs[0], out)
    description = (
        f"{what}. Long format, one row per observation; every column is described in "
        f"variableMeasured. {privacy} Produced by the translucency toolkit (Navigating the Manifold of "
        "Translucent Appearance)."
    )
    check_new_dataset_folder(out, tables)  # before the salt file is created
    if salt_path is not None:
        tables = pseudonymise(tables, load_salt(salt_path))
    result = write_psychds(
        out,
        tables,
        name=name,
        description=description,
        keywords=("translucency", "material perception", "psychophysics"),
        inputs=inputs,
    )
    return {**result, "pseudonymous": salt_path is not None, "salt_file": None if salt_path is None else str(salt_path)}


def psychds_problems(root: str | os.PathLike) -> list[str]:
    """What in ``root`` breaks the Psych-DS rules that can be checked offline (empty: none).

    Checked: ``dataset_description.json`` is JSON with the schema.org context, ``@type``
    ``Dataset``, a ``name``, a ``description`` and a ``variableMeasured`` array naming every column
    of every data file (strings or ``PropertyValue`` objects with schema.org properties only);
    ``data/`` holds at least one CSV; every CSV under ``data/`` is named with keyword-value pairs
    ending in ``_data.csv``, is UTF-8, has a header and as many cells in every row as in it; a
    ``row_id`` column is unique.
    """
    root = Path(root)
    problems: list[str] = []
    meta_path = root / "dataset_description.json"
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return ["dataset_description.json is missing"]
    except (ValueError, UnicodeDecodeError) as exc:
        return [f"dataset_description.json is not valid JSON ({exc})"]
    if not isinstance(meta, dict):
        return ["dataset_description.json is not a JSON object"]
    if meta.get("@context") not in _SCHEMA_ORG:
        problems.append("dataset_description.json: @context is not https://schema.org")
    if meta.get("@type", meta.get("type")) not in ("Dataset", "https://schema.org/Dataset"):
        problems.append("dataset_description.json: @type is not Dataset")
    for key in ("name", "description"):
        if not isinstance(meta.get(key), str) or not meta[key].strip():
            problems.append(f"dataset_description.json: {key} is missing or empty")
    measured = meta.get("variableMeasured")
    names: set[str] = set()
    if not isinstance(measured, list) or not measured:
        problems.append("dataset_description.json: variableMeasured is missing or not a non-empty array")
        measured = []
    for i, entry in enumerate(measured):
        if isinstance(entry, str):
            names.add(entry)
        elif (
            isinstance(entry, dict)
            and entry.get("@type", entry.get("type")) == "PropertyValue"
            and isinstance(entry.get("name"), str)
        ):
            names.add(entry["name"])
            extra = sorted(set(entry) - _PROPERTY_VALUE_KEYS)
            if extra:
                problems.append(f"variableMeasured[{i}] ({entry['name']}): {extra[0]} is not a PropertyValue property")
        else:
            problems.append(f"variableMeasured[{i}] is neither a string nor a PropertyValue with a name")
    data_dir = root / "data"
    if not data_dir.is_dir():
        return problems + ["data/ is missing"]
    csvs = sorted(data_dir.rglob("*.csv"))
    if not csvs:
        problems.append("data/ holds no CSV data file")
    for path in csvs:
        rel = path.relative_to(root)
        if not _KEYWORD_FILE.match(path.name):
            problems.append(f"{rel}: the name is not keyword-value pairs ending in _data.csv")
        try:
            rows = list(csv.reader(io.StringIO(path.read_text(encoding="utf-8"), newline="")))
        except UnicodeDecodeError:
            problems.append(f"{rel} is not UTF-8")
            continue
        if not rows or not any(rows[0]):
            problems.append(f"{rel} has no header row")
            continue
        header = rows[0]
        for n, row in enumerate(rows[1:], start=2):
            if len(row) != len(header):
                problems.append(f"{rel} line {n} has {len(row)} cells, the header {len(header)}")
                break
        missing = [c for c in header if c not in names]
        if missing:
            problems.append(f"{rel}: column {missing[0]} is not in variableMeasured")
        if "row_id" in header:
            k = header.index("row_id")
            values = [r[k] for r in rows[1:] if len(r) == len(header)]
            if len(set(values)) != len(values):
                problems.append(f"{rel}: row_id is not unique")
    return problems
