"""The Lagunas et al. 2019 crowd-sourced 2AFC data set as a votes table (DESIGN.md "2AFC votes").

``answers_processed_{train,test}.json`` hold parallel lists ``answers`` ([R, A, B] indices into the
sorted list of image file names) and ``agreement`` ([votes for A, votes for B]); the judged images
are ``havran1_ennis_298x298_LDR/<material>.jpg``. In every row votes_a >= votes_b (A is the
majority or tied choice), so the candidates are *not* in random order: accuracy must be computed
from the counts, never from the column order.

References
----------
M. Lagunas, S. Malpica, A. Serrano, E. Garces, D. Gutierrez, B. Masia (2019), "A Similarity
Measure for Material Appearance", ACM TOG 38(4). Data: github.com/mlagunas/material-appearance-similarity.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pandas as pd

from ...errors import InputFileError

__all__ = ["LAGUNAS2019_IMAGES", "lagunas2019_votes"]

#: The folder of the judged images, relative to the data set's ``data/`` folder.
LAGUNAS2019_IMAGES = "havran1_ennis_298x298_LDR"


def lagunas2019_votes(folder: str | os.PathLike, split: str = "test") -> tuple[pd.DataFrame, Path]:
    """The votes table of one split and the image folder.

    Parameters
    ----------
    folder : path
        The data set (``.../lagunas2019``, or its ``data/`` folder).
    split : {"test", "train"}

    Returns
    -------
    (DataFrame, Path)
        ``reference, candidate_a, candidate_b, votes_a, votes_b`` (image file stems) and the image folder.

    Raises
    ------
    InputFileError
        Missing files; an answers file that is not an object with the parallel lists ``answers``
        and ``agreement`` of one length; an entry that is not 3 (2) integers (a NaN, a string,
        1.5), an index outside the image list, an image twice in one triplet or a negative count.
        The message names the entry.
    """
    root = Path(folder)
    if (root / "data").is_dir():
        root = root / "data"
    images = root / LAGUNAS2019_IMAGES
    answers = root / f"answers_processed_{split}.json"
    if not images.is_dir() or not answers.is_file():
        raise InputFileError(f"{root} is not the lagunas2019 data set (needs {LAGUNAS2019_IMAGES}/ and {answers.name})")
    names = sorted(p.stem for p in images.glob("*.jpg"))
    try:
        data = json.loads(answers.read_text())
    except (OSError, ValueError) as exc:
        raise InputFileError(f"{answers}: cannot read answers/agreement ({exc})") from None
    if not isinstance(data, dict) or not all(isinstance(data.get(k), list) for k in ("answers", "agreement")):
        raise InputFileError(
            f"{answers}: expected an object with the lists 'answers' and 'agreement', got {type(data).__name__}"
            + (f" with {', '.join(sorted(map(str, data)))}" if isinstance(data, dict) else "")
        )
    triplets, counts = data["answers"], data["agreement"]
    if len(triplets) != len(counts):
        # zip() kept the shorter list: the extra entries were dropped without a word
        raise InputFileError(
            f"{answers}: 'answers' has {len(triplets)} entries but 'agreement' {len(counts)}: they are parallel lists"
        )
    rows = []
    for i, (triplet, count) in enumerate(zip(triplets, counts)):
        r, a, b = _integers(triplet, 3, f"{answers} answers entry {i}", "[reference, a, b] image indices")
        na, nb = _integers(count, 2, f"{answers} agreement entry {i}", "[votes for a, votes for b] counts")
        if max(r, a, b) >= len(names) or min(r, a, b) < 0:
            raise InputFileError(f"{answers} entry {i}: index outside the {len(names)} images")
        if len({r, a, b}) < 3:
            raise InputFileError(f"{answers} answers entry {i} is {[r, a, b]}: a triplet needs three different images")
        if na < 0 or nb < 0:
            raise InputFileError(f"{answers} agreement entry {i} is {count}: vote counts cannot be negative")
        rows.append((names[r], names[a], names[b], na, nb))
    frame = pd.DataFrame(rows, columns=["reference", "candidate_a", "candidate_b", "votes_a", "votes_b"])
    return frame, images


def _integers(entry: object, n: int, where: str, what: str) -> tuple[int, ...]:
    """The ``n`` integers of one JSON entry; :class:`InputFileError` naming it otherwise (a NaN or
    1.5 was cut by ``int()``, a string failed with a TypeError)."""
    if not isinstance(entry, list) or len(entry) != n:
        raise InputFileError(f"{where} is {json.dumps(entry)}: expected {what}")
    for value in entry:
        if isinstance(value, bool) or not isinstance(value, int):
            raise InputFileError(f"{where} is {json.dumps(entry)}: {json.dumps(value)} is not an integer ({what})")
    return tuple(entry)
