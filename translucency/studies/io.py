"""Study-folder I/O: the design, the responses and votes tables of DESIGN.md, and image look-up.

A *study folder* (written by ``translucency study design``) holds

- ``design.csv``: one row per trial (:data:`DESIGN_COLUMNS`);
- ``study.json``: the design parameters (answers per triplet, HIT size, controls, seed, lightings,
  materials, the stimulus set it came from);
- ``stimuli.csv``: ``stimulus_id, material_id, lighting, image`` (``image`` relative to the folder);
- ``images/<stimulus_id>.png``: the sRGB previews shown to participants;
- ``provenance.json``.

Everything else in the package works on the in-memory :class:`Study` and DataFrames.
"""

from __future__ import annotations

import json
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np
import pandas as pd

from .._io import atomic_write_csv, atomic_write_json, check_inside, check_safe_id
from .._io import read_csv_table as _read_csv_table
from ..errors import InputFileError, StudyError
from ..images import IMAGE_SUFFIXES, read_image, read_mask

__all__ = [
    "STUDY_FILES",
    "DESIGN_COLUMNS",
    "RESPONSE_COLUMNS",
    "OPTIONAL_RESPONSE_COLUMNS",
    "response_row",
    "MAX_RT_MS",
    "rt_ms_problem",
    "VOTE_COLUMNS",
    "Study",
    "read_study",
    "write_design",
    "read_csv_table",
    "read_responses",
    "write_responses",
    "read_votes",
    "write_votes",
    "image_paths",
    "load_images",
    "load_masks",
]

#: One row per trial of the design (``expected`` is ``a``/``b`` for controls, empty otherwise).
DESIGN_COLUMNS = (
    "hit_id",
    "trial_id",
    "position",
    "reference",
    "candidate_a",
    "candidate_b",
    "lighting",
    "is_control",
    "expected",
)
#: One row per answer (DESIGN.md "2AFC responses").
RESPONSE_COLUMNS = (
    "participant_id",
    "trial_id",
    "reference",
    "candidate_a",
    "candidate_b",
    "choice",
    "is_control",
    "expected",
    "lighting",
    "rt_ms",
)
#: Columns a responses CSV keeps when its source has them: Prolific's STUDY_ID and SESSION_ID
#: (the participant id is PROLIFIC_PID).
OPTIONAL_RESPONSE_COLUMNS = ("study_id", "session_id")
#: The longest response time taken as real (a day): more, a negative one or a non-finite one is
#: impossible and refused by the runner and the runner-export import.
MAX_RT_MS = 86_400_000.0


def response_row(
    participant_id: str, trial: Mapping[str, Any], choice: str, rt_ms: float, **extra: Any
) -> dict[str, Any]:
    """One row of a responses CSV: :data:`RESPONSE_COLUMNS` from who answered, the design's
    ``trial`` (its ids, images, control flag and lighting), the choice (a or b) and the response
    time (NaN: not recorded), then ``extra`` columns (:data:`OPTIONAL_RESPONSE_COLUMNS`)."""
    return {
        "participant_id": participant_id,
        "trial_id": trial["trial_id"],
        "reference": trial["reference"],
        "candidate_a": trial["candidate_a"],
        "candidate_b": trial["candidate_b"],
        "choice": choice,
        "is_control": bool(trial["is_control"]),
        "expected": trial["expected"],
        "lighting": trial["lighting"],
        "rt_ms": rt_ms,
        **extra,
    }


def rt_ms_problem(value: float) -> str | None:
    """Why ``value`` cannot be a response time in ms (None when it can; NaN means "not recorded").

    >>> rt_ms_problem(321.0) is None, rt_ms_problem(-5000.0) is None, rt_ms_problem(float("inf")) is None
    (True, False, False)
    """
    if value != value:  # NaN: not recorded (the runner without JavaScript)
        return None
    if not 0.0 <= value <= MAX_RT_MS:
        return f"rt_ms={value!r} is impossible; a response time is 0 to {MAX_RT_MS:.0f} ms"
    return None


#: Aggregated answers (DESIGN.md "2AFC votes"); ``lighting`` is optional.
VOTE_COLUMNS = ("reference", "candidate_a", "candidate_b", "votes_a", "votes_b")


@dataclass(frozen=True)
class Study:
    """A study folder read back.

    Attributes
    ----------
    root : Path
        The folder.
    design : DataFrame
        ``design.csv`` (:data:`DESIGN_COLUMNS`; ``is_control`` bool, ``expected`` '' for test trials).
    config : dict
        ``study.json``.
    stimuli : DataFrame
        ``stimuli.csv``: ``stimulus_id, material_id, lighting, image``.
    """

    root: Path
    design: pd.DataFrame
    config: dict
    stimuli: pd.DataFrame

    @property
    def images_dir(self) -> Path:
        return self.root / "images"

    @property
    def hit_ids(self) -> list[str]:
        return list(dict.fromkeys(self.design["hit_id"]))

    @property
    def answers_per_triplet(self) -> int:
        return int(self.config["answers_per_triplet"])

    def hit_for_seed(self, seed: int) -> str:
        """The HIT of participant ``seed`` (0, 1, ...): the one the runner gives its ``seed``-th
        participant (counting from 0, nobody having abandoned: it hands out the HIT with the fewest
        participants, the first of equals), and the one the jsPsych export's ``?seed=`` picks.

        >>> s = Study(Path("."), pd.DataFrame({"hit_id": ["h1", "h1", "h2"]}), {}, pd.DataFrame())
        >>> [s.hit_for_seed(k) for k in range(3)]
        ['h1', 'h2', 'h1']
        """
        if int(seed) != seed or seed < 0:
            raise StudyError(f"participant seed {seed!r} must be a whole number >= 0")
        hits = self.hit_ids
        return hits[int(seed) % len(hits)]

    def hit(self, hit_id: str) -> pd.DataFrame:
        """The trials of one HIT in page order (the order the runner and the jsPsych export show them)."""
        rows = self.design[self.design["hit_id"] == hit_id]
        if rows.empty:
            raise StudyError(f"{self.root}: no HIT {hit_id!r} in design.csv")
        return rows.sort_values("position")

    def image_file(self, stimulus_id: str) -> Path:
        return self.images_dir / f"{stimulus_id}.png"


def read_csv_table(path: str | os.PathLike, columns: Iterable[str], *, what: str) -> pd.DataFrame:
    """Read a study CSV as text (types are checked per column so errors can name the row)."""
    return _read_csv_table(path, columns, what=what, strings=True)


def _parse_bool(series: pd.Series, p: Path, column: str) -> pd.Series:
    mapping = {"true": True, "1": True, "false": False, "0": False, "": False}
    low = series.astype(str).str.strip().str.lower()
    bad = ~low.isin(list(mapping))
    if bad.any():
        i = int(np.flatnonzero(bad.to_numpy())[0])
        raise InputFileError(f"{p} row {i + 1}: column {column} is {series.iloc[i]!r}; use true/false")
    return low.map(mapping).astype(bool)


def _parse_int(
    series: pd.Series, p: Path, column: str, *, nonnegative: bool = True, allow_empty: bool = False
) -> pd.Series:
    values = pd.to_numeric(series.astype(str).str.strip().replace("", np.nan), errors="coerce")
    bad = values.isna() if not allow_empty else (values.isna() & (series.astype(str).str.strip() != ""))
    if not bad.any():
        finite = values.dropna()
        bad_frac = pd.Series(False, index=values.index)
        bad_frac.loc[finite.index] = finite != np.round(finite)
        bad = bad | bad_frac
    if bad.any():
        i = int(np.flatnonzero(bad.to_numpy())[0])
        raise InputFileError(f"{p} row {i + 1}: column {column} is {series.iloc[i]!r}; it must be a whole number")
    if nonnegative and (values.dropna() < 0).any():
        i = int(np.flatnonzero((values < 0).to_numpy())[0])
        raise InputFileError(f"{p} row {i + 1}: column {column} is {series.iloc[i]!r}; counts cannot be negative")
    return values


#: The files a study folder is read through (fnmatch patterns): no output may replace them.
STUDY_FILES = ("design.csv", "study.json", "stimuli.csv", "provenance.json", "images")


def read_study(folder: str | os.PathLike) -> Study:
    """Read a study folder written by ``translucency study design``.

    Raises
    ------
    InputFileError
        The folder or one of its files is missing or malformed.
    """
    root = Path(folder)
    if not root.is_dir():
        raise InputFileError(f"study folder {root} not found (run 'translucency study design --out {root}' first)")
    try:
        config = json.loads((root / "study.json").read_text())
    except FileNotFoundError:
        raise InputFileError(f"{root / 'study.json'} not found: is {root} a study folder?") from None
    except (OSError, ValueError) as exc:
        raise InputFileError(f"{root / 'study.json'} cannot be read: {exc}") from None
    design_path = root / "design.csv"
    design = read_csv_table(design_path, DESIGN_COLUMNS, what="design")
    design["is_control"] = _parse_bool(design["is_control"], design_path, "is_control")
    design["position"] = _parse_int(design["position"], design_path, "position").astype(int)
    stimuli = read_csv_table(
        root / "stimuli.csv", ("stimulus_id", "material_id", "lighting", "image"), what="study stimuli"
    )
    for i, (sid, img) in enumerate(zip(stimuli["stimulus_id"], stimuli["image"]), start=1):
        check_safe_id(sid, what=f"{root / 'stimuli.csv'} row {i} column stimulus_id")
        check_inside(root, img, what=f"{root / 'stimuli.csv'} row {i} column image")
    return Study(root, design, config, stimuli)


def write_design(
    folder: str | os.PathLike, design: pd.DataFrame, config: Mapping[str, Any], stimuli: pd.DataFrame
) -> Path:
    """Write ``design.csv``, ``study.json`` and ``stimuli.csv`` into ``folder`` (atomically each)."""
    root = Path(folder)
    frame = design.loc[:, list(DESIGN_COLUMNS)].copy()
    frame["is_control"] = frame["is_control"].map(lambda v: "true" if v else "false")
    atomic_write_csv(root / "stimuli.csv", stimuli)
    atomic_write_json(root / "study.json", dict(config))
    atomic_write_csv(root / "design.csv", frame)
    return root


def read_responses(path: str | os.PathLike) -> pd.DataFrame:
    """Read a responses CSV (DESIGN.md): ``choice`` and ``expected`` are ``a``/``b`` (``expected``
    empty on test trials), ``is_control`` bool, ``rt_ms`` float (may be empty).

    Raises
    ------
    InputFileError
        Missing file or column, an empty file, a bad value (row and column named), a row whose two
        candidates are one stimulus, or a participant answering one trial on two rows.
    """
    p = Path(path)
    frame = read_csv_table(p, RESPONSE_COLUMNS, what="responses")
    frame["is_control"] = _parse_bool(frame["is_control"], p, "is_control")
    for column, allowed in (("choice", {"a", "b"}), ("expected", {"a", "b", ""})):
        values = frame[column].str.strip().str.lower()
        bad = ~values.isin(list(allowed))
        if bad.any():
            i = int(np.flatnonzero(bad.to_numpy())[0])
            raise InputFileError(f"{p} row {i + 1}: column {column} is {frame[column].iloc[i]!r}; use a or b")
        frame[column] = values
    missing_expected = frame["is_control"] & (frame["expected"] == "")
    if missing_expected.any():
        i = int(np.flatnonzero(missing_expected.to_numpy())[0])
        raise InputFileError(f"{p} row {i + 1}: a control trial needs expected a or b")
    same = frame["candidate_a"].astype(str).str.strip() == frame["candidate_b"].astype(str).str.strip()
    if same.any():
        # such a trial asks nothing: it was fitted and scored as a triplet (issue 31)
        i = int(np.flatnonzero(same.to_numpy())[0])
        raise InputFileError(
            f"{p} row {i + 1}: candidate_a and candidate_b are both {frame['candidate_a'].iloc[i]!r} "
            f"(trial {frame['trial_id'].iloc[i]!r}); a trial shows two different candidates: drop or fix the row"
        )
    frame["rt_ms"] = pd.to_numeric(frame["rt_ms"].replace("", np.nan), errors="coerce")
    key = frame["participant_id"].astype(str).str.strip() + "\x00" + frame["trial_id"].astype(str).str.strip()
    repeated = key.duplicated()
    if repeated.any():
        # one answer per participant and trial: a repeated row would be counted twice
        i = int(np.flatnonzero(repeated.to_numpy())[0])
        first = int(np.flatnonzero((key == key.iloc[i]).to_numpy())[0])
        raise InputFileError(
            f"{p} row {i + 1}: participant {frame['participant_id'].iloc[i]!r} answers trial "
            f"{frame['trial_id'].iloc[i]!r} again (first at row {first + 1}); keep one row per participant and trial"
        )
    return frame


def write_responses(path: str | os.PathLike, responses: pd.DataFrame) -> Path:
    """Write a responses CSV with :data:`RESPONSE_COLUMNS` (and those of
    :data:`OPTIONAL_RESPONSE_COLUMNS` it has), atomically."""
    frame = responses.loc[:, list(RESPONSE_COLUMNS) + [c for c in OPTIONAL_RESPONSE_COLUMNS if c in responses]].copy()
    frame["is_control"] = frame["is_control"].map(lambda v: "true" if bool(v) else "false")
    frame["expected"] = frame["expected"].fillna("")
    return atomic_write_csv(path, frame)


def read_votes(path: str | os.PathLike) -> pd.DataFrame:
    """Read a votes CSV (DESIGN.md "2AFC votes"); ``votes_a``/``votes_b`` become ints.

    Raises
    ------
    InputFileError
        Missing file or column, empty file, non-integer or negative counts, a triplet with no votes,
        or a triplet whose candidates repeat (row and column named).

    Warns
    -----
    UserWarning
        The same triplet (reference, candidate pair, lighting) on several rows.
    """
    p = Path(path)
    frame = read_csv_table(p, VOTE_COLUMNS, what="votes")
    for column in ("votes_a", "votes_b"):
        frame[column] = _parse_int(frame[column], p, column).astype(int)
    empty = (frame["votes_a"] + frame["votes_b"]) == 0
    if empty.any():
        i = int(np.flatnonzero(empty.to_numpy())[0])
        raise InputFileError(f"{p} row {i + 1}: votes_a and votes_b are both 0; drop triplets nobody answered")
    same = frame["candidate_a"] == frame["candidate_b"]
    if same.any():
        i = int(np.flatnonzero(same.to_numpy())[0])
        raise InputFileError(f"{p} row {i + 1}: candidate_a and candidate_b are both {frame['candidate_a'].iloc[i]!r}")
    lo = np.minimum(frame["candidate_a"], frame["candidate_b"])
    hi = np.maximum(frame["candidate_a"], frame["candidate_b"])
    key = frame["reference"] + "|" + lo + "|" + hi + ("|" + frame["lighting"] if "lighting" in frame.columns else "")
    repeated = key.duplicated()
    if repeated.any():
        i = int(np.flatnonzero(repeated.to_numpy())[0])
        warnings.warn(
            f"{p}: {int(repeated.sum())} triplet(s) appear more than once (first at row {i + 1}); "
            "each row is scored as its own triplet",
            stacklevel=2,
        )
    return frame


def write_votes(path: str | os.PathLike, votes: pd.DataFrame) -> Path:
    """Write a votes CSV (:data:`VOTE_COLUMNS` plus ``lighting`` when present), atomically."""
    columns = list(VOTE_COLUMNS) + (["lighting"] if "lighting" in votes.columns else [])
    return atomic_write_csv(path, votes.loc[:, columns])


def image_paths(folder: str | os.PathLike) -> dict[str, Path]:
    """Image id -> file for an image folder.

    A folder with a ``stimuli.csv`` holding ``stimulus_id`` and ``image`` columns (a stimulus set or
    a study folder) maps stimulus ids to those files; any other folder maps the file stem of every
    EXR, PNG or JPEG in it (an EXR wins over a PNG/JPEG of the same stem: it is the linear original).

    Raises
    ------
    InputFileError
        The folder does not exist or holds no images.
    """
    root = Path(folder)
    if not root.is_dir():
        raise InputFileError(f"image folder {root} not found")
    table = root / "stimuli.csv"
    if table.is_file():
        frame = read_csv_table(table, (), what="stimuli")
        if {"stimulus_id", "image"} <= set(frame.columns):
            return {
                str(sid): check_inside(root, img, what=f"{table} row {i} column image")
                for i, (sid, img) in enumerate(zip(frame["stimulus_id"], frame["image"]), start=1)
            }
    rank = {".exr": 0, ".png": 1, ".jpg": 2, ".jpeg": 2}
    found: dict[str, Path] = {}
    for f in sorted(root.iterdir()):
        suffix = f.suffix.lower()
        if f.is_file() and suffix in IMAGE_SUFFIXES:
            old = found.get(f.stem)
            if old is None or rank[suffix] < rank[old.suffix.lower()]:
                found[f.stem] = f
    if not found:
        raise InputFileError(f"image folder {root} holds no EXR, PNG or JPEG files")
    return found


def load_images(folder: str | os.PathLike, ids: Iterable[str]) -> dict[str, np.ndarray]:
    """Read the images ``ids`` from ``folder`` (see :func:`image_paths`) as linear float32 arrays.

    Raises
    ------
    StudyError
        An id has no image in the folder (the first few are named).
    """
    paths = image_paths(folder)
    wanted = list(dict.fromkeys(str(i) for i in ids))
    unknown = [i for i in wanted if i not in paths]
    if unknown:
        shown = ", ".join(unknown[:5]) + (f" and {len(unknown) - 5} more" if len(unknown) > 5 else "")
        raise StudyError(
            f"{len(unknown)} image id(s) not found in {folder}: {shown}; ids are stimulus ids or file stems"
        )
    out = {}
    for i in wanted:
        image = read_image(paths[i])
        if not np.isfinite(image).all():
            bad = int(image.size - np.count_nonzero(np.isfinite(image)))
            raise StudyError(
                f"{paths[i]} (image {i!r}) has {bad} non-finite value(s) (NaN or inf); fix or re-render it"
            )
        out[i] = image
    return out


def load_masks(folder: str | os.PathLike, ids: Iterable[str]) -> dict[str, np.ndarray]:
    """Object masks (H x W bool) of ``ids`` from a stimulus set's ``mask`` column, where it has one.

    Returns an empty dict for folders without ``stimuli.csv`` or without a ``mask`` column; ids
    with an empty mask entry are left out (metrics then fall back to their own mask rule).
    """
    root = Path(folder)
    table = root / "stimuli.csv"
    if not table.is_file():
        return {}
    frame = read_csv_table(table, (), what="stimuli")
    if not {"stimulus_id", "mask"} <= set(frame.columns):
        return {}
    paths = dict(zip(frame["stimulus_id"], frame["mask"]))
    masks: dict[str, np.ndarray] = {}
    cache: dict[str, np.ndarray] = {}
    for i in dict.fromkeys(str(x) for x in ids):
        rel = paths.get(i, "")
        if not rel:
            continue
        if rel not in cache:
            try:
                cache[rel] = read_mask(root / rel)
            except InputFileError as exc:
                raise InputFileError(f"{exc} (the mask of {i})") from None
        masks[i] = cache[rel]
    return masks
