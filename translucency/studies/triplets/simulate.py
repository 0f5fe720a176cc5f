"""Simulated observers answering a study, written as MTurk Batch results (for tests and the demo).

Everything produced here is SIMULATED: the rows carry ``RequesterAnnotation`` =
``translucency simulated observers`` and worker ids ``SIMW0001``..., and the importer reports
``simulated: true``.

Psychometric function of an attentive observer, for a trial (r, a, b) and a metric d:

    P(choose a) = lapse / 2 + (1 - lapse) * Phi(slope * (d(r, b) - d(r, a)) / scale)

with ``Phi`` the standard normal CDF and ``scale`` the median of |d(r, b) - d(r, a)| over the
design's test triplets, so ``slope`` is unit-free (slope 1: a median-sized difference is answered
"correctly" 84% of the time). ``lapse`` is the rate of attention slips (answers at random).
A ``random_fraction`` of the participants are random clickers (P = 0.5 on every trial, controls
included), the unreliable participants control trials are there to catch.

Each HIT gets ``answers_per_triplet`` assignments by distinct simulated workers, handed out
round-robin over ``participants`` workers (so ``participants`` must be at least that many).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..._io import atomic_write_csv
from ...analysis.accuracy import triplet_distances
from ...errors import StudyError
from ...metrics import get as get_metric
from .defaults import (
    ANSWER_FORMATS,
    LAPSE,
    RANDOM_FRACTION,
    SIMULATED_METRIC,
    SIMULATED_PARTICIPANTS,
    SLOPE,
)
from .importer import SIMULATED_ANNOTATION
from ..io import Study, load_images, load_masks, read_study
from .mturk import LAYOUT_VERSION, batch_input

__all__ = ["choice_probability", "simulate_batch_results", "simulate_study", "SIMULATED_IMAGE_URL"]

SIMULATED_IMAGE_URL = "https://example.invalid/translucency-simulated/"


def choice_probability(d_a: np.ndarray, d_b: np.ndarray, *, slope: float, scale: float, lapse: float) -> np.ndarray:
    """P(an attentive simulated observer chooses candidate a); see the module docstring.

    Examples
    --------
    >>> float(choice_probability(np.array([1.0]), np.array([1.0]), slope=2.0, scale=1.0, lapse=0.0)[0])
    0.5
    """
    from scipy.stats import norm  # here, not at import: scipy.stats costs most of a second on every CLI start

    if scale <= 0:
        raise StudyError(f"psychometric scale is {scale}; it must be positive")
    if not 0 <= lapse <= 1:
        raise StudyError(f"lapse rate {lapse} must be between 0 and 1")
    p = norm.cdf(float(slope) * (np.asarray(d_b, float) - np.asarray(d_a, float)) / float(scale))
    return lapse / 2 + (1 - lapse) * p


def _check_simulation_options(participants: int, k: int, random_fraction: float, answer_format: str) -> None:
    """Raise a :class:`StudyError` for too few participants, a bad random fraction or answer format."""
    if participants < k:
        raise StudyError(
            f"{participants} simulated participants cannot give {k} distinct answers per HIT; use at least {k}"
        )
    if not 0 <= random_fraction <= 1:
        raise StudyError(f"random fraction {random_fraction} must be between 0 and 1")
    if answer_format not in ANSWER_FORMATS:
        raise StudyError(f"answer format {answer_format!r}: use json or flat")


def _distance_scale(study: Study, d: pd.DataFrame) -> float:
    """The psychometric scale: the median non-zero |d_b - d_a| of the test trials (1 when there is none)."""
    test = ~study.design["is_control"].to_numpy()
    diff = np.abs(
        d.loc[study.design["trial_id"][test], "d_b"].to_numpy()
        - d.loc[study.design["trial_id"][test], "d_a"].to_numpy()
    )
    diff = diff[diff > 0]
    return float(np.median(diff)) if diff.size else 1.0


def _simulated_answers(
    rng: np.random.Generator, p: np.ndarray, hit_id: Any, slot_width: int
) -> tuple[dict[str, Any], np.ndarray]:
    """One assignment's answers (choice "a" with probability ``p``, lognormal times) and its times in ms."""
    choices = np.where(rng.random(len(p)) < p, "a", "b")
    rts = np.round(rng.lognormal(np.log(1400.0), 0.4, size=len(p)))
    answers = {"layout": LAYOUT_VERSION, "hit_id": hit_id}
    for n, (c, rt) in enumerate(zip(choices, rts), start=1):
        answers[f"t{n:0{slot_width}d}_choice"] = str(c)
        answers[f"t{n:0{slot_width}d}_rt_ms"] = str(int(rt))
    return answers, rts


def _assignment_row(
    h: int, k: int, assignment_no: int, worker: str, accept: pd.Timestamp, rts: np.ndarray
) -> dict[str, Any]:
    """The MTurk columns of one simulated assignment (before its ``Input.*`` and ``Answer.*``)."""
    work = int(rts.sum() / 1000) + 20
    return {
        "HITId": f"SIMHIT{h + 1:05d}",
        "HITTypeId": "SIMHITTYPE",
        "Title": "translucency 2AFC (simulated)",
        "RequesterAnnotation": SIMULATED_ANNOTATION,
        "MaxAssignments": k,
        "AssignmentId": f"SIMASSIGN{assignment_no:06d}",
        "WorkerId": worker,
        "AssignmentStatus": "Submitted",
        "AcceptTime": accept.strftime("%a %b %d %H:%M:%S UTC %Y"),
        "SubmitTime": (accept + pd.Timedelta(seconds=work)).strftime("%a %b %d %H:%M:%S UTC %Y"),
        "WorkTimeInSeconds": work,
    }


def simulate_batch_results(
    study: Study,
    distances: pd.DataFrame,
    *,
    participants: int,
    random_fraction: float = RANDOM_FRACTION,
    slope: float = SLOPE,
    lapse: float = LAPSE,
    seed: int = 0,
    answer_format: str = ANSWER_FORMATS[0],
) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Simulated Batch results of ``study``.

    Parameters
    ----------
    study : Study
    distances : DataFrame
        The design with ``d_a, d_b`` per trial (``trial_id, d_a, d_b``), e.g. from
        :func:`translucency.analysis.accuracy.triplet_distances`.
    participants : int
        Simulated workers (at least ``answers_per_triplet``).
    random_fraction : float, default=0.2
        Share of workers who click at random.
    slope, lapse : float
        Psychometric function (module docstring).
    seed : int
    answer_format : {"json", "flat"}
        ``json``: one ``Answer.taskAnswers`` column (crowd-form's JSON); ``flat``: ``Answer.<name>``.

    Returns
    -------
    (DataFrame, dict)
        The Batch results (MTurk columns, ``Input.*``, ``Answer.*``) and a summary
        (``assignments, participants, random_clickers, random_ids, scale, slope, lapse``).
    """
    k = study.answers_per_triplet
    _check_simulation_options(participants, k, random_fraction, answer_format)
    rng = np.random.default_rng(seed)
    d = distances.set_index("trial_id")
    scale = _distance_scale(study, d)
    width = max(4, len(str(participants)))
    workers = [f"SIMW{i + 1:0{width}d}" for i in range(participants)]
    n_random = int(round(random_fraction * participants))
    random_ids = set(rng.choice(workers, size=n_random, replace=False)) if n_random else set()
    inputs = batch_input(study, SIMULATED_IMAGE_URL)
    n_slots = (len(inputs.columns) - 1) // 4
    slot_width = max(2, len(str(n_slots)))
    start = pd.Timestamp("2026-01-05T09:00:00Z")
    rows = []
    assignment_no = 0
    for h, hit_id in enumerate(study.hit_ids):
        trials = study.hit(hit_id)
        d_a = d.loc[trials["trial_id"], "d_a"].to_numpy()
        d_b = d.loc[trials["trial_id"], "d_b"].to_numpy()
        p_attentive = choice_probability(d_a, d_b, slope=slope, scale=scale, lapse=lapse)
        input_row = inputs.iloc[h]
        for j in range(k):
            worker = workers[(h * k + j) % participants]
            assignment_no += 1
            p = np.full(len(trials), 0.5) if worker in random_ids else p_attentive
            answers, rts = _simulated_answers(rng, p, hit_id, slot_width)
            accept = start + pd.Timedelta(minutes=7 * assignment_no)
            row = _assignment_row(h, k, assignment_no, worker, accept, rts)
            row.update({f"Input.{c}": input_row[c] for c in inputs.columns})
            if answer_format == "json":
                row["Answer.taskAnswers"] = json.dumps([answers])
            else:
                row.update({f"Answer.{key}": value for key, value in answers.items()})
            rows.append(row)
    summary = {
        "assignments": assignment_no,
        "participants": participants,
        "random_clickers": n_random,
        "random_ids": sorted(str(w) for w in random_ids),
        "scale": scale,
        "slope": slope,
        "lapse": lapse,
    }
    return pd.DataFrame(rows), summary


def simulate_study(
    study_dir: str | os.PathLike,
    out: str | os.PathLike,
    *,
    metric: str = SIMULATED_METRIC,
    images_dir: str | os.PathLike | None = None,
    participants: int = SIMULATED_PARTICIPANTS,
    random_fraction: float = RANDOM_FRACTION,
    slope: float = SLOPE,
    lapse: float = LAPSE,
    seed: int = 0,
    answer_format: str = ANSWER_FORMATS[0],
) -> dict[str, Any]:
    """Simulate observers answering ``study_dir`` with ``metric`` and write the Batch results ``out``.

    ``images_dir`` defaults to the stimulus set the study was designed from (its linear EXRs), or the
    study's own PNGs when that set is gone.

    Returns
    -------
    dict
        ``out, simulated`` (always true), ``metric`` and the summary of :func:`simulate_batch_results`.
    """
    study = read_study(study_dir)
    if images_dir is None:
        source = Path(study.config.get("stimuli_dir", ""))
        images_dir = source if (source / "stimuli.csv").is_file() else study.root
    design = study.design
    ids = set(design["reference"]) | set(design["candidate_a"]) | set(design["candidate_b"])
    images = load_images(images_dir, ids)
    distances = triplet_distances(design, images, get_metric(metric), masks=load_masks(images_dir, ids) or None)
    table, summary = simulate_batch_results(
        study,
        distances,
        participants=participants,
        random_fraction=random_fraction,
        slope=slope,
        lapse=lapse,
        seed=seed,
        answer_format=answer_format,
    )
    atomic_write_csv(out, table)
    return {"out": str(out), "simulated": True, "metric": metric, "images": str(images_dir), **summary}
