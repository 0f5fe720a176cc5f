"""``translucency study learn-metric``: an image metric fitted to a study's own triplets.

A study's responses (controls left out) or the Lagunas et al. 2019 data set give votes per
triplet of images. They are split into train and test exactly as ``study embed`` splits them (a
study: :func:`translucency.analysis.ordinal_embedding.split_triplets` on the material triplets with
the same ``test_fraction`` and ``seed``, every lighting of a triplet on one side; Lagunas: the data
set's own files), so the two commands' ``test_accuracy`` compare. Each image's backbone features are
computed once (:func:`pair_terms`); non-negative channel weights are fitted to the train votes
(:func:`translucency.metrics.learned.fit_channel_weights`), and the test votes are scored by
:func:`translucency.analysis.accuracy.votes_accuracy`, as ``study accuracy`` scores a metric.

The output folder holds ``weights.json`` (the weights and their provenance: backbone and its
SHA-256, training data hash, split, seed, fit; ``--metric learned --metric-weights`` reads it),
``learned.json`` (the summary) and ``provenance.json``.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd

from ..._io import atomic_write_json, ensure_writable_dir, hash_files, write_provenance
from ...analysis.accuracy import AccuracyResult, votes_accuracy, votes_from_responses
from ...analysis.ordinal_embedding import split_triplets, triplet_key
from ...errors import StudyError
from ...metrics.base import as_image_batch
from ...metrics.io import write_channel_weights
from ...metrics.learned import (
    Backbone,
    ChannelFit,
    ChannelWeights,
    channel_distances,
    file_sha256,
    fit_channel_weights,
    lpips_backbone,
)
from ...metrics.lpips import LpipsMetric
from .defaults import LEARNED_L2, LEARNED_NET, N_BOOT, TEST_FRACTION
from .embedding import check_triplet_source, material_votes
from .evaluate import is_simulated
from ..io import load_images, read_responses, read_study
from .lagunas_votes import lagunas2019_votes

__all__ = [
    "LEARNED_FILES",
    "LEARNED_WEIGHTS_FILE",
    "MIN_TRAIN_TRIPLETS",
    "PairTerms",
    "pair_terms",
    "fit_votes",
    "score_votes",
    "split_study_votes",
    "learn_votes",
    "learn_metric",
]

LEARNED_WEIGHTS_FILE = "weights.json"
#: What ``study learn-metric`` writes into its folder.
LEARNED_FILES = (LEARNED_WEIGHTS_FILE, "learned.json", "provenance.json")
#: Fewer training triplets (with an answer) than this are refused: a weight per channel needs data.
MIN_TRAIN_TRIPLETS = 20
_ID_COLUMNS = ("reference", "candidate_a", "candidate_b")


@dataclass(frozen=True)
class PairTerms:
    """Per-channel terms of every image pair the triplets need, computed once.

    Attributes
    ----------
    ids : list of str
        The images, in feature order.
    layer_channels : tuple of int
    terms : ndarray
        P x sum(C): ``mean_hw (f_i - f_j)^2`` per pair and channel.
    pair_index : dict
        (i, j) with i < j -> row of ``terms``.
    feature_seconds, pair_seconds : float
        Wall time of the backbone's forward passes and of the pair terms.
    """

    ids: list[str]
    layer_channels: tuple[int, ...]
    terms: np.ndarray
    pair_index: dict
    feature_seconds: float
    pair_seconds: float

    def triplet_terms(self, votes: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
        """(near, far): the terms of (reference, candidate_a) and (reference, candidate_b) per row."""
        where = {k: i for i, k in enumerate(self.ids)}
        idx = [votes[c].astype(str).map(where) for c in _ID_COLUMNS]
        if any(col.isna().any() for col in idx):
            raise StudyError("a triplet names an image whose features were not computed")
        r, a, b = (col.to_numpy(dtype=np.int64) for col in idx)

        def rows(x: np.ndarray, y: np.ndarray) -> np.ndarray:
            lo, hi = np.minimum(x, y), np.maximum(x, y)
            return np.array([self.pair_index[(int(p), int(q))] for p, q in zip(lo, hi)], dtype=np.int64)

        return self.terms[rows(r, a)], self.terms[rows(r, b)]


def pair_terms(votes: Sequence[pd.DataFrame], images: Mapping[str, np.ndarray], backbone: Backbone) -> PairTerms:
    """The backbone's features of every image the ``votes`` tables name (once each), and the
    per-channel terms of the pairs their triplets compare.

    Raises
    ------
    StudyError
        A triplet names an image that ``images`` lacks, or compares an image with itself.
    MetricError
        Images of different shapes.
    """
    frame = pd.concat([v[list(_ID_COLUMNS)].astype(str) for v in votes], ignore_index=True)
    ids = list(dict.fromkeys(frame.to_numpy().ravel()))
    missing = [i for i in ids if i not in images]
    if missing:
        raise StudyError(f"{len(missing)} image id(s) named by the triplets have no image, e.g. {missing[0]!r}")
    where = {k: i for i, k in enumerate(ids)}
    r, a, b = (frame[c].map(where).to_numpy(dtype=np.int64) for c in _ID_COLUMNS)
    if ((r == a) | (r == b) | (a == b)).any():
        raise StudyError("a triplet repeats an image (reference or candidates); each needs three different images")
    pairs = np.unique(np.sort(np.concatenate([np.stack([r, a], 1), np.stack([r, b], 1)]), axis=1), axis=0)
    t0 = time.perf_counter()
    layers = backbone(as_image_batch([images[i] for i in ids]))
    t1 = time.perf_counter()
    terms = channel_distances(layers, pairs)
    t2 = time.perf_counter()
    return PairTerms(
        ids=ids,
        layer_channels=tuple(int(np.shape(f)[1]) for f in layers),
        terms=terms,
        pair_index={(int(p), int(q)): k for k, (p, q) in enumerate(pairs)},
        feature_seconds=t1 - t0,
        pair_seconds=t2 - t1,
    )


def _answered(votes: pd.DataFrame) -> pd.DataFrame:
    return votes[(votes["votes_a"] + votes["votes_b"]) > 0]


def _enough(train: pd.DataFrame) -> pd.DataFrame:
    answered = _answered(train)
    if len(answered) < MIN_TRAIN_TRIPLETS:
        raise StudyError(
            f"only {len(answered)} training triplet(s) with an answer; learn-metric needs at least"
            f" {MIN_TRAIN_TRIPLETS} (collect more answers or lower --test-fraction)"
        )
    return answered


def fit_votes(terms: PairTerms, train: pd.DataFrame, *, l2: float = LEARNED_L2, seed: int = 0) -> ChannelFit:
    """Channel weights fitted to every answer of ``train`` (votes per triplet).

    Raises
    ------
    StudyError
        Fewer than :data:`MIN_TRAIN_TRIPLETS` answered training triplets.
    """
    answered = _enough(train)
    near, far = terms.triplet_terms(answered)
    return fit_channel_weights(
        near, far, answered["votes_a"].to_numpy(), answered["votes_b"].to_numpy(), l2=l2, seed=seed
    )


def score_votes(
    terms: PairTerms, weights: np.ndarray, votes: pd.DataFrame, *, n_boot: int = 0, seed: int = 0
) -> AccuracyResult:
    """Accuracy of the weighted distance on ``votes``, scored as ``study accuracy`` scores a metric."""
    near, far = terms.triplet_terms(votes)
    scored = votes.assign(d_a=near @ weights, d_b=far @ weights)
    return votes_accuracy(scored, metric="learned", n_boot=n_boot, seed=seed)


def split_study_votes(
    responses: pd.DataFrame,
    stimuli: pd.DataFrame,
    *,
    test_fraction: float = TEST_FRACTION,
    seed: int = 0,
    source: str = "responses",
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Image-level votes (controls left out) split as ``study embed`` splits the material triplets.

    ``material_votes`` and ``votes_from_responses`` give the same rows in the same order, so the
    held-out material triplets of :func:`split_triplets` (same fraction and seed) pick the held-out
    image rows: every lighting of a held-out triplet is held out.
    """
    images = votes_from_responses(responses)
    materials = material_votes(responses, stimuli, source=source)
    _, test_materials = split_triplets(materials, test_fraction=test_fraction, seed=seed)
    held_out = triplet_key(materials).isin(set(triplet_key(test_materials))).to_numpy()
    return images[~held_out].reset_index(drop=True), images[held_out].reset_index(drop=True)


def learn_votes(
    train: pd.DataFrame,
    test: pd.DataFrame,
    images: Mapping[str, np.ndarray],
    *,
    backbone: Backbone,
    net: str,
    backbone_sha256: str = "",
    exposure: float = 0.0,
    l2: float = LEARNED_L2,
    seed: int = 0,
    n_boot: int = 0,
    provenance: Mapping[str, Any] | None = None,
) -> tuple[ChannelWeights, dict[str, Any]]:
    """Fit on ``train``, score ``train`` and ``test``: the learned weights and the summary.

    ``backbone`` is any :data:`translucency.metrics.learned.Backbone` (the tests pass a small fake;
    :func:`learn_metric` passes :func:`translucency.metrics.learned.lpips_backbone`).

    Returns
    -------
    (ChannelWeights, dict)
        The summary holds ``test_accuracy`` (majority, ties left out), ``test_accuracy_ci``,
        ``test_raw``, ``test_triplets``, ``test_ties``, ``test_votes``, the same ``train_*``,
        ``channels``, ``nonzero_channels``, ``images``, ``feature_seconds`` (forward passes and pair
        terms), ``fit_seconds``, ``seconds`` (both), ``loss``, ``iterations``, ``converged``, ``l2``, ``seed``.

    Raises
    ------
    StudyError
        Too few training triplets, an unknown image, an empty test split.
    """
    _check_sides(train, test)
    t0 = time.perf_counter()
    terms = pair_terms([train, test], images, backbone)
    fit = fit_votes(terms, train, l2=l2, seed=seed)
    seconds = time.perf_counter() - t0
    test_result = score_votes(terms, fit.weights, test, n_boot=n_boot, seed=seed)
    train_result = score_votes(terms, fit.weights, train)
    summary: dict[str, Any] = {
        "test_accuracy": test_result.majority,
        "test_accuracy_ci": list(test_result.majority_ci),
        "test_raw": test_result.raw,
        "test_triplets": test_result.triplets,
        "test_ties": test_result.ties,
        "test_votes": test_result.answers,
        "train_accuracy": train_result.majority,
        "train_raw": train_result.raw,
        "train_triplets": train_result.triplets,
        "train_ties": train_result.ties,
        "train_votes": train_result.answers,
        "n_boot": n_boot,
        "net": net,
        "images": len(terms.ids),
        "channels": int(len(fit.weights)),
        "nonzero_channels": int(np.count_nonzero(fit.weights)),
        "feature_seconds": terms.feature_seconds + terms.pair_seconds,
        "fit_seconds": fit.seconds,
        "seconds": seconds,
        "loss": fit.loss,
        "iterations": fit.iterations,
        "converged": fit.converged,
        "l2": fit.l2,
        "seed": seed,
    }
    record = {
        **dict(provenance or {}),
        "l2": fit.l2,
        "seed": seed,
        "loss": fit.loss,
        "converged": fit.converged,
        "train_triplets": train_result.triplets,
        "test_triplets": test_result.triplets,
        "test_accuracy": test_result.majority,
    }
    learned = ChannelWeights(
        net=net,
        layer_channels=terms.layer_channels,
        weights=fit.weights,
        backbone_sha256=backbone_sha256,
        exposure=exposure,
        provenance=record,
    )
    return learned, summary


def _check_sides(train: pd.DataFrame, test: pd.DataFrame) -> None:
    _enough(train)
    if _answered(test).empty:
        raise StudyError("the test split holds no answered triplet; raise --test-fraction or collect more answers")


def _lpips_backbone(net: str, lpips_weights: str | os.PathLike | None, device: str | None) -> tuple[Backbone, dict]:
    metric = LpipsMetric(net=net, weights=lpips_weights, device=device)
    info = {"net": net, "backbone_weights": str(metric.weights_path), "sha256": file_sha256(metric.weights_path)}
    return lpips_backbone(metric), info


def _votes(
    format: str,
    responses: str | os.PathLike | None,
    study: str | os.PathLike | None,
    data: str | os.PathLike | None,
    test_fraction: float | None,
    seed: int,
) -> tuple[pd.DataFrame, pd.DataFrame, list[Path], str | os.PathLike, dict[str, Any], bool]:
    """(train votes, test votes, the files read, where the images are, how they were split, simulated)
    of a lagunas2019 folder (its own split) or a study's responses (split as ``study embed`` splits)."""
    if format == "lagunas2019":
        train, images_dir = lagunas2019_votes(data, "train")
        test, _ = lagunas2019_votes(data, "test")
        inputs = [images_dir.parent / f"answers_processed_{s}.json" for s in ("train", "test")]
        image_source: str | os.PathLike = images_dir
        split = {"format": "lagunas2019", "split": "the data set's train and test files"}
        simulated = False
    else:
        frame = read_responses(responses)
        if (~frame["is_control"]).sum() == 0:
            raise StudyError(f"{responses} holds only control trials; nothing to learn from")
        study_obj = read_study(study)
        fraction = TEST_FRACTION if test_fraction is None else test_fraction
        train, test = split_study_votes(
            frame, study_obj.stimuli, test_fraction=fraction, seed=seed, source=str(responses)
        )
        inputs = [Path(responses), Path(study) / "stimuli.csv"]
        image_source = study
        split = {"format": "study", "test_fraction": fraction, "split_seed": seed, "by": "material triplet"}
        simulated = is_simulated(frame)
    return train, test, inputs, image_source, split, simulated


def learn_metric(
    *,
    out: str | os.PathLike,
    format: str = "study",
    responses: str | os.PathLike | None = None,
    study: str | os.PathLike | None = None,
    data: str | os.PathLike | None = None,
    test_fraction: float | None = None,
    seed: int = 0,
    l2: float = LEARNED_L2,
    n_boot: int = N_BOOT,
    net: str = LEARNED_NET,
    lpips_weights: str | os.PathLike | None = None,
    device: str | None = None,
    backbone: Backbone | None = None,
) -> dict[str, Any]:
    """``study learn-metric``: fit, score, and write ``weights.json``, ``learned.json`` and ``provenance.json``.

    ``format="study"`` reads ``responses`` and ``study`` (``test_fraction`` default 0.2, split as
    ``study embed`` splits); ``format="lagunas2019"`` reads ``data`` and its own split. The backbone
    is LPIPS's ``net`` loaded from ``lpips_weights`` (else ``$TRANSLUCENCY_LPIPS_WEIGHTS`` or
    torch's cache; never downloaded); ``backbone`` replaces it (then ``net`` is only a label).

    Returns
    -------
    dict
        The summary of :func:`learn_votes` plus ``format``, ``simulated``, ``weights`` (the file) and ``out``.

    Raises
    ------
    StudyError
        Conflicting or missing inputs, unknown images, too few triplets.
    MetricError
        Missing backbone weights, images of different shapes.
    """
    check_triplet_source(
        format, responses=responses, study=study, data=data, test_fraction=test_fraction, command="study learn-metric"
    )
    train, test, inputs, image_source, split, simulated = _votes(format, responses, study, data, test_fraction, seed)
    _check_sides(train, test)  # before the images and the backbone are loaded
    ids = pd.unique(pd.concat([train, test])[list(_ID_COLUMNS)].astype(str).to_numpy().ravel())
    images = load_images(image_source, ids)
    if backbone is None:
        backbone, info = _lpips_backbone(net, lpips_weights, device)
    else:
        info = {"net": net, "backbone_weights": "", "sha256": ""}
    training_hash = hash_files(inputs)
    learned, summary = learn_votes(
        train,
        test,
        images,
        backbone=backbone,
        net=net,
        backbone_sha256=info["sha256"],
        l2=l2,
        seed=seed,
        n_boot=n_boot,
        provenance={
            "backbone": info["net"],
            "backbone_weights": info["backbone_weights"],
            "training_data_hash": training_hash,
            "training_data": [str(p) for p in inputs],
            "split": split,
        },
    )
    folder = ensure_writable_dir(out)
    weights_file = write_channel_weights(folder / LEARNED_WEIGHTS_FILE, learned)
    summary.update({"format": format, "simulated": simulated, "weights": str(weights_file), "out": str(folder)})
    summary.update({k: v for k, v in split.items() if k != "format"})
    atomic_write_json(folder / "learned.json", summary)
    write_provenance(
        folder,
        config={
            "format": format,
            "responses": None if responses is None else str(responses),
            "study": None if study is None else str(study),
            "data": None if data is None else str(data),
            "net": net,
            "backbone_weights": info["backbone_weights"],
            "l2": l2,
            "n_boot": n_boot,
            **split,
        },
        seeds={"split_and_start": seed},
        inputs_hash=training_hash,
        extra={"backbone_sha256": info["sha256"]},
    )
    return summary
