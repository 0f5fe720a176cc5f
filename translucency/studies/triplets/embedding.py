"""The human perceptual space: an ordinal embedding of the materials fitted to a study's own answers.

``translucency study embed`` reads a 2AFC responses CSV (controls left out) and the study folder,
maps every stimulus to its material (``stimuli.csv``), pools the lightings and fits
:func:`translucency.analysis.ordinal_embedding.fit_ordinal_embedding` on a seeded share of the
triplets; the held-out triplets score it exactly as ``study accuracy`` scores a metric (majority
over triplets with a strict majority, ties left out). With ``format="lagunas2019"`` the data set's
own train split is fitted and its test split scored. The output folder holds ``coords.csv``
(``material_id,x1..xK``), ``embedding.json`` (the summary) and ``provenance.json``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import pandas as pd

from ..._io import (
    atomic_write_csv,
    atomic_write_json,
    ensure_writable_dir,
    hash_files,
    write_provenance,
)
from ...analysis.accuracy import votes_from_responses
from ...analysis.ordinal_embedding import (
    EMBEDDING_METHODS,
    OrdinalEmbedding,
    embedding_accuracy,
    fit_ordinal_embedding,
    split_triplets,
)
from ...errors import StudyError
from .evaluate import is_simulated
from ..io import read_responses, read_study
from .defaults import EMBED_FORMATS, EMBEDDING_METHOD, N_INIT, TEST_FRACTION
from .lagunas_votes import lagunas2019_votes

__all__ = [
    "EMBEDDING_FILES",
    "EMBED_FORMATS",
    "check_triplet_source",
    "HUMAN_COORDS_FILE",
    "embed",
    "embed_lagunas2019",
    "embed_study",
    "embed_votes",
    "material_votes",
]

HUMAN_COORDS_FILE = "coords.csv"
#: What ``study embed`` writes into its folder.
EMBEDDING_FILES = (HUMAN_COORDS_FILE, "embedding.json", "provenance.json")


def material_votes(responses: pd.DataFrame, stimuli: pd.DataFrame, *, source: str = "responses") -> pd.DataFrame:
    """Votes per triplet (controls left out, :func:`votes_from_responses`) with every stimulus id
    replaced by its material id (``stimuli``: ``stimulus_id, material_id``).

    Raises
    ------
    StudyError
        A stimulus id the study's ``stimuli.csv`` does not list.
    """
    votes = votes_from_responses(responses)
    material_of = dict(zip(stimuli["stimulus_id"].astype(str), stimuli["material_id"].astype(str)))
    for column in ("reference", "candidate_a", "candidate_b"):
        ids = votes[column].astype(str)
        unknown = ids[~ids.isin(list(material_of))]
        if not unknown.empty:
            raise StudyError(f"{source}: stimulus {unknown.iloc[0]!r} ({column}) is not in the study's stimuli.csv")
        votes[column] = ids.map(material_of)
    return votes


def _scored(embedding: OrdinalEmbedding, votes: pd.DataFrame, split: str) -> dict[str, Any]:
    """Accuracy of the embedding on ``votes`` (rows naming an item it lacks are left out, counted)."""
    known = set(embedding.coords.index)
    inside = votes[votes[["reference", "candidate_a", "candidate_b"]].isin(known).all(axis=1)]
    result = embedding_accuracy(embedding.coords, inside, name="human space")
    return {
        f"{split}_accuracy": result.majority,
        f"{split}_raw": result.raw,
        f"{split}_triplets": result.triplets,
        f"{split}_ties": result.ties,
        f"{split}_votes": result.answers,
        f"{split}_unscored_triplets": int(len(votes) - len(inside)),
    }


def embed_votes(
    train: pd.DataFrame,
    test: pd.DataFrame,
    *,
    dims: int,
    method: str = EMBEDDING_METHOD,
    seed: int = 0,
    n_init: int = N_INIT,
) -> tuple[OrdinalEmbedding, dict[str, Any]]:
    """Fit on ``train`` (every answer), score on ``train`` and ``test``; the embedding and its summary."""
    embedding = fit_ordinal_embedding(train, dims=dims, method=method, seed=seed, n_init=n_init)
    summary = {**_scored(embedding, train, "train"), **_scored(embedding, test, "test")}
    summary["n_triplets"] = summary["train_triplets"] + summary["test_triplets"] + summary["test_unscored_triplets"]
    summary["n_votes"] = int(
        train[["votes_a", "votes_b"]].to_numpy().sum() + test[["votes_a", "votes_b"]].to_numpy().sum()
    )
    summary["materials"] = len(embedding.coords)
    summary.update(embedding.to_dict())
    return embedding, summary


def _write(
    out: str | os.PathLike, embedding: OrdinalEmbedding, summary: dict[str, Any], *, config: dict, inputs: list[Path]
) -> dict[str, Any]:
    folder = ensure_writable_dir(out)
    atomic_write_csv(folder / HUMAN_COORDS_FILE, embedding.coords.reset_index())
    record = {**summary, "coords": str(folder / HUMAN_COORDS_FILE), "out": str(folder)}
    atomic_write_json(folder / "embedding.json", record)
    write_provenance(
        folder,
        config=config,
        seeds={"split_and_starts": summary["seed"]},
        inputs_hash=hash_files(inputs),
        extra={"materials": summary["materials"]},
    )
    return record


def _check_method(method: str) -> None:
    if method not in EMBEDDING_METHODS:
        raise StudyError(f"unknown embedding method {method!r}: choose from {', '.join(EMBEDDING_METHODS)}")


def embed_study(
    responses: str | os.PathLike,
    study: str | os.PathLike,
    out: str | os.PathLike,
    *,
    dims: int,
    method: str = EMBEDDING_METHOD,
    test_fraction: float = TEST_FRACTION,
    seed: int = 0,
    n_init: int = N_INIT,
) -> dict[str, Any]:
    """The human space of a study's materials from its responses (see the module docstring).

    Returns
    -------
    dict
        ``train_accuracy, test_accuracy`` (majority), ``*_raw, *_triplets, *_ties, *_votes``,
        ``n_triplets, n_votes, materials, simulated``, the fit (``method, dims, loss, seconds``...),
        ``coords`` and ``out``; ``_test_votes`` (not printed) is the held-out votes table.
    """
    _check_method(method)
    frame = read_responses(responses)
    if (~frame["is_control"]).sum() == 0:
        raise StudyError(f"{responses} holds only control trials; nothing to embed")
    study_obj = read_study(study)
    votes = material_votes(frame, study_obj.stimuli, source=str(responses))
    train, test = split_triplets(votes, test_fraction=test_fraction, seed=seed)
    embedding, summary = embed_votes(train, test, dims=dims, method=method, seed=seed, n_init=n_init)
    summary.update({"format": "study", "test_fraction": test_fraction, "simulated": is_simulated(frame)})
    config = {
        "responses": str(responses),
        "study": str(study),
        "dims": dims,
        "method": method,
        "test_fraction": test_fraction,
        "n_init": n_init,
    }
    record = _write(out, embedding, summary, config=config, inputs=[Path(responses), Path(study) / "stimuli.csv"])
    record["_test_votes"] = test  # the held-out triplets (material ids), for callers that score more on them
    return record


def embed_lagunas2019(
    folder: str | os.PathLike,
    out: str | os.PathLike,
    *,
    dims: int,
    method: str = EMBEDDING_METHOD,
    seed: int = 0,
    n_init: int = N_INIT,
) -> dict[str, Any]:
    """The human space of the 100 Lagunas et al. 2019 materials: the train split fitted, the test split scored."""
    _check_method(method)
    train, images = lagunas2019_votes(folder, "train")
    test, _ = lagunas2019_votes(folder, "test")
    embedding, summary = embed_votes(train, test, dims=dims, method=method, seed=seed, n_init=n_init)
    summary.update({"format": "lagunas2019", "simulated": False})
    config = {"data": str(folder), "dims": dims, "method": method, "n_init": n_init}
    answers = images.parent
    return _write(
        out,
        embedding,
        summary,
        config=config,
        inputs=[answers / "answers_processed_train.json", answers / "answers_processed_test.json"],
    )


def check_triplet_source(
    format: str,
    *,
    responses: str | os.PathLike | None,
    study: str | os.PathLike | None,
    data: str | os.PathLike | None,
    test_fraction: float | None,
    command: str,
) -> None:
    """Check the inputs of a command that reads triplet answers in one of :data:`EMBED_FORMATS`
    (``study embed``, ``study learn-metric``): ``format="study"`` needs ``responses`` and ``study``
    and no ``data``; ``format="lagunas2019"`` needs ``data`` alone (its own split, so no
    ``test_fraction``). ``command`` names the command in the error for missing study inputs.

    Raises
    ------
    StudyError
        An unknown format, or inputs missing or given for the other format.
    """
    if format not in EMBED_FORMATS:
        raise StudyError(f"unknown format {format!r}: choose from {', '.join(EMBED_FORMATS)}")
    if format == "lagunas2019":
        if data is None:
            raise StudyError("--format lagunas2019 needs the data set's folder (e.g. ../shared/data/lagunas2019)")
        if responses is not None or study is not None:
            raise StudyError("--format lagunas2019 reads the data set's own train/test files: drop --responses/--study")
        if test_fraction is not None:
            raise StudyError("--format lagunas2019 scores the data set's own test split: drop --test-fraction")
        return
    if data is not None:
        raise StudyError(
            f"a folder ({data}) is only read with --format lagunas2019; a study needs --responses and --study"
        )
    if responses is None or study is None:
        raise StudyError(f"{command} needs --responses CSV and --study DIR (or --format lagunas2019 DIR)")


def embed(
    *,
    out: str | os.PathLike,
    dims: int,
    method: str = EMBEDDING_METHOD,
    format: str = "study",
    responses: str | os.PathLike | None = None,
    study: str | os.PathLike | None = None,
    data: str | os.PathLike | None = None,
    test_fraction: float | None = None,
    seed: int = 0,
    n_init: int = N_INIT,
) -> dict[str, Any]:
    """``study embed``: :func:`embed_study` (``format="study"``: ``responses`` and ``study``;
    ``test_fraction`` default 0.2) or :func:`embed_lagunas2019` (``format="lagunas2019"``: ``data``,
    whose own split is used)."""
    check_triplet_source(
        format, responses=responses, study=study, data=data, test_fraction=test_fraction, command="study embed"
    )
    if format == "lagunas2019":
        return embed_lagunas2019(data, out, dims=dims, method=method, seed=seed, n_init=n_init)
    return embed_study(
        responses,
        study,
        out,
        dims=dims,
        method=method,
        test_fraction=TEST_FRACTION if test_fraction is None else test_fraction,
        seed=seed,
        n_init=n_init,
    )
