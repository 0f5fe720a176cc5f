"""Import answers into the responses table of DESIGN.md: MTurk "Batch results" and runner exports.

MTurk's Batch results CSV (requester UI, "Download CSV") has one row per assignment with
``HITId, AssignmentId, WorkerId, AssignmentStatus, WorkTimeInSeconds``, one ``Input.<variable>``
column per layout variable and the answers, either as one ``Answer.taskAnswers`` column holding a
JSON list with one object (crowd-form's default) or as flattened ``Answer.<name>`` columns.
Both are read. Rules:

- ``AssignmentStatus`` ``Rejected``: left out and counted.
- The same worker twice on one HIT (possible when HITs are re-posted): the first assignment in
  ``SubmitTime`` order (file order when there is no ``SubmitTime``) is kept, the others are
  reported.
- A row whose inputs do not match the design, or whose answers are missing or not ``a``/``b``:
  an error naming the row (1-based, after the header) and the column.
- A file without the layout's ``Input.hit_id``/``Input.tNN_id`` columns or ``layout`` answer is
  from another HIT layout: an error saying so.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pandas as pd

from ...errors import StudyError
from ..io import (
    MAX_RT_MS,
    OPTIONAL_RESPONSE_COLUMNS,
    RESPONSE_COLUMNS,
    Study,
    read_csv_table,
    read_study,
    response_row,
    rt_ms_problem,
    write_responses,
)
from .mturk import LAYOUT_VERSION

__all__ = ["ImportResult", "BATCH_REQUIRED_COLUMNS", "import_batch_results", "import_runner_export", "import_answers"]

BATCH_REQUIRED_COLUMNS = ("HITId", "AssignmentId", "WorkerId", "AssignmentStatus", "WorkTimeInSeconds")
#: RequesterAnnotation written by ``translucency study simulate``.
SIMULATED_ANNOTATION = "translucency simulated observers"


@dataclass(frozen=True)
class ImportResult:
    """Answers read from one file.

    Attributes
    ----------
    responses : DataFrame
        :data:`~translucency.studies.io.RESPONSE_COLUMNS`, one row per answer.
    assignments : int
        Assignments (or runner participants) kept.
    rejected : int
        Rejected assignments left out.
    duplicates : list of dict
        ``{"participant_id", "hit_id", "assignment_id"}`` of repeated assignments left out.
    simulated : bool
        Whether the answers come from ``translucency study simulate``.
    """

    responses: pd.DataFrame
    assignments: int
    rejected: int = 0
    duplicates: list = field(default_factory=list)
    simulated: bool = False


def _answers_of_row(row: pd.Series, answer_columns: list[str], i: int, p: Path) -> dict[str, str]:
    if "Answer.taskAnswers" in row.index:
        raw = row["Answer.taskAnswers"]
        try:
            parsed = json.loads(raw)
        except (TypeError, ValueError):
            raise StudyError(f"{p} row {i}: Answer.taskAnswers is not JSON ({str(raw)[:40]!r})") from None
        if isinstance(parsed, list):
            parsed = parsed[0] if parsed else {}
        if not isinstance(parsed, dict):
            raise StudyError(f"{p} row {i}: Answer.taskAnswers holds {type(parsed).__name__}, not an object")
        return {str(k): "" if v is None else str(v) for k, v in parsed.items()}
    return {c[len("Answer.") :]: str(row[c]) for c in answer_columns}


def _check_batch_layout(frame: pd.DataFrame, p: Path) -> None:
    """Raise a :class:`StudyError` when the Batch results lack this toolkit's HIT layout columns."""
    if "Input.hit_id" not in frame.columns or "Input.t01_id" not in frame.columns:
        raise StudyError(
            f"{p} is from another HIT layout: it lacks Input.hit_id/Input.t01_id; "
            "import Batch results of a layout written by 'translucency study export'"
        )
    if "Answer.taskAnswers" not in frame.columns and "Answer.layout" not in frame.columns:
        raise StudyError(f"{p} is from another HIT layout: no Answer.taskAnswers or Answer.layout column")


def _check_unique_assignments(frame: pd.DataFrame, p: Path) -> None:
    """Raise a :class:`StudyError` naming the rows of the first AssignmentId that appears more than once."""
    assignment_ids = frame["AssignmentId"].astype(str).str.strip()
    repeated = assignment_ids.duplicated(keep=False) & assignment_ids.ne("")
    if repeated.any():
        # MTurk gives every assignment its own id: a repeat is a merged or edited file, not a re-take.
        first = assignment_ids[repeated].iloc[0]
        where = [int(k) + 1 for k in assignment_ids.index[assignment_ids == first]]
        workers = sorted(set(frame.loc[assignment_ids == first, "WorkerId"].astype(str).str.strip()))
        raise StudyError(
            f"{p} rows {', '.join(map(str, where))}: AssignmentId {first!r} appears {len(where)} times "
            f"(WorkerId {', '.join(workers)}); every assignment must appear once: remove the repeated rows"
        )


def _assignment_responses(
    row: pd.Series,
    answers: dict[str, str],
    trials: list[dict[str, Any]],
    columns: pd.Index,
    width: int,
    worker: str,
    hit_id: str,
    i: int,
    p: Path,
) -> list[dict[str, Any]]:
    """The response rows of one assignment (row ``i``), checking its trial ids and choices."""
    rows: list[dict[str, Any]] = []
    for n, trial in enumerate(trials, start=1):
        slot = f"t{n:0{width}d}"
        column = f"Input.{slot}_id"
        if column not in columns or row[column].strip() != trial["trial_id"]:
            got = row[column] if column in columns else "(no column)"
            raise StudyError(f"{p} row {i}: {column} is {got!r} but HIT {hit_id} has trial {trial['trial_id']} there")
        choice = answers.get(f"{slot}_choice", "").strip().lower()
        if choice not in ("a", "b"):
            raise StudyError(f"{p} row {i}: answer {slot}_choice is {choice!r}; expected a or b")
        rt = pd.to_numeric(answers.get(f"{slot}_rt_ms", ""), errors="coerce")
        rows.append(response_row(worker, trial, choice, float(rt) if pd.notna(rt) else np.nan))
    return rows


def import_batch_results(path: str | os.PathLike, study: Study) -> ImportResult:
    """Read an MTurk Batch results CSV of ``study`` (see the module docstring).

    Returns
    -------
    ImportResult

    Raises
    ------
    InputFileError
        Missing or empty file, or a missing MTurk column.
    StudyError
        Another HIT layout, or a malformed row (named).
    """
    p = Path(path)
    frame = read_csv_table(p, BATCH_REQUIRED_COLUMNS, what="Batch results")
    answer_columns = [c for c in frame.columns if c.startswith("Answer.")]
    _check_batch_layout(frame, p)
    hit_trials = {h: study.hit(h).to_dict("records") for h in study.hit_ids}
    n_slot_columns = len([c for c in frame.columns if c.startswith("Input.t") and c.endswith("_id")])
    width = max(2, len(str(n_slot_columns)))
    if "SubmitTime" in frame.columns:
        order = pd.to_datetime(frame["SubmitTime"], errors="coerce", format="mixed", utc=True)
        frame = frame.assign(_order=order).sort_values("_order", kind="stable", na_position="last")
    _check_unique_assignments(frame, p)
    rows: list[dict[str, Any]] = []
    seen: set[tuple[str, str]] = set()
    rejected = 0
    duplicates = []
    kept = 0
    simulated = "RequesterAnnotation" in frame.columns and frame["RequesterAnnotation"].eq(SIMULATED_ANNOTATION).any()
    for index, row in frame.iterrows():
        i = int(index) + 1
        status = row["AssignmentStatus"].strip()
        if status == "Rejected":
            rejected += 1
            continue
        worker = row["WorkerId"].strip()
        hit_id = row["Input.hit_id"].strip()
        if not worker:
            raise StudyError(f"{p} row {i}: WorkerId is empty")
        if hit_id not in hit_trials:
            raise StudyError(
                f"{p} row {i}: Input.hit_id {hit_id!r} is not a HIT of study {study.root}; is it another study's results?"
            )
        answers = _answers_of_row(row, answer_columns, i, p)
        if answers.get("layout", "") != LAYOUT_VERSION:
            raise StudyError(
                f"{p} row {i}: answer 'layout' is {answers.get('layout', '(missing)')!r}, not {LAYOUT_VERSION!r}: "
                "results of another HIT layout"
            )
        if (worker, hit_id) in seen:
            duplicates.append({"participant_id": worker, "hit_id": hit_id, "assignment_id": row["AssignmentId"]})
            continue
        seen.add((worker, hit_id))
        kept += 1
        rows.extend(_assignment_responses(row, answers, hit_trials[hit_id], frame.columns, width, worker, hit_id, i, p))
    if kept == 0:
        raise StudyError(f"{p}: no assignment left to import ({rejected} rejected)")
    return ImportResult(pd.DataFrame(rows, columns=list(RESPONSE_COLUMNS)), kept, rejected, duplicates, bool(simulated))


def _runner_rt_ms(text: Any, path: Path, row: int) -> float:
    """A runner export's ``rt_ms`` cell: NaN when empty, else a possible response time."""
    text = "" if text is None or (isinstance(text, float) and np.isnan(text)) else str(text).strip()
    if not text:
        return np.nan
    try:
        rt = float(text)
    except ValueError:
        rt = np.nan
    if np.isnan(rt) or rt_ms_problem(rt):
        raise StudyError(
            f"{path} row {row}: rt_ms {text!r} is not a possible response time "
            f"(0 to {MAX_RT_MS:.0f} ms, or empty); fix or empty the cell"
        )
    return rt


def import_runner_export(path: str | os.PathLike, study: Study) -> ImportResult:
    """Read the runner's export (``/admin/export``) and check it against the study's design.

    The export has at least ``participant_id, trial_id, choice`` (and usually every responses
    column); design columns are taken from the design. A repeated (participant, trial) keeps the
    first answer and is reported.

    Raises
    ------
    InputFileError
        Missing or empty file, or a missing column.
    StudyError
        A trial not in the design, a choice other than a/b, or an impossible ``rt_ms`` (negative,
        non-finite, over a day, not a number) (row named).
    """
    p = Path(path)
    frame = read_csv_table(p, ("participant_id", "trial_id", "choice"), what="runner export")
    trials = {t["trial_id"]: t for t in study.design.to_dict("records")}  # a dict: no pandas look-up per row
    optional = [c for c in OPTIONAL_RESPONSE_COLUMNS if c in frame.columns]  # Prolific's study and session ids
    rows = []
    seen: set[tuple[str, str]] = set()
    duplicates = []
    for index, row in frame.iterrows():
        i = int(index) + 1
        trial_id = row["trial_id"].strip()
        participant = row["participant_id"].strip()
        if trial_id not in trials:
            raise StudyError(f"{p} row {i}: trial_id {trial_id!r} is not in the design of {study.root}")
        choice = row["choice"].strip().lower()
        if choice not in ("a", "b"):
            raise StudyError(f"{p} row {i}: choice is {row['choice']!r}; expected a or b")
        if (participant, trial_id) in seen:
            duplicates.append(
                {"participant_id": participant, "hit_id": trials[trial_id]["hit_id"], "trial_id": trial_id}
            )
            continue
        seen.add((participant, trial_id))
        trial = trials[trial_id]
        rt = _runner_rt_ms(row.get("rt_ms", ""), p, i)
        rows.append(
            response_row(participant, trial, choice, rt, **{c: str(row.get(c) or "").strip() for c in optional})
        )
    responses = pd.DataFrame(rows, columns=list(RESPONSE_COLUMNS) + optional)
    return ImportResult(responses, int(responses["participant_id"].nunique()), 0, duplicates, False)


def import_answers(
    study_dir: str | os.PathLike,
    out: str | os.PathLike,
    *,
    batch_results: str | os.PathLike | None = None,
    runner_export: str | os.PathLike | None = None,
    answer_format: str | None = None,
    files: Sequence[str | os.PathLike] = (),
    participants_out: str | os.PathLike | None = None,
    keep_identifiers: bool = False,
    salt_file: str | os.PathLike | None = None,
) -> dict[str, Any]:
    """Import one file (Batch results or runner export) and write the responses CSV ``out``; or,
    with ``answer_format="jspsych"``, the jsPsych data ``files``
    (:func:`translucency.studies.triplets.jspsych_import.import_jspsych`, which takes the other options).

    Returns
    -------
    dict
        ``out, responses, participants, assignments, rejected, duplicates, simulated`` (jsPsych:
        what :func:`~translucency.studies.triplets.jspsych_import.import_jspsych` returns).
    """
    if answer_format == "jspsych":
        if batch_results is not None or runner_export is not None:
            raise StudyError("--format jspsych takes the data files as arguments, not --batch-results/--runner-export")
        from .jspsych_import import import_jspsych

        return import_jspsych(
            files,
            study_dir,
            out,
            participants_out=participants_out,
            keep_identifiers=keep_identifiers,
            salt_file=salt_file,
        )
    if participants_out is not None or keep_identifiers or salt_file is not None:
        raise StudyError("--participants-out, --keep-identifiers and --salt-file go with --format jspsych")
    if answer_format == "mturk" and len(files) == 1 and batch_results is None and runner_export is None:
        batch_results = files[0]
    elif files:
        raise StudyError("data files as arguments need --format jspsych (or --format mturk with one Batch results CSV)")
    if (batch_results is None) == (runner_export is None):
        raise StudyError("give exactly one of --batch-results or --runner-export (or --format jspsych FILE...)")
    study = read_study(study_dir)
    if batch_results is not None:
        result = import_batch_results(batch_results, study)
    else:
        result = import_runner_export(runner_export, study)
    write_responses(out, result.responses)
    return {
        "out": str(out),
        "responses": len(result.responses),
        "participants": int(result.responses["participant_id"].nunique()),
        "assignments": result.assignments,
        "rejected": result.rejected,
        "duplicates": result.duplicates,
        "simulated": result.simulated,
    }
