"""``study learn-metric`` on simulated observers whose metric is a known channel weighting of a small
fake backbone (passed in as an argument): the fit recovers their agreement, its weights are
non-negative and reproducible, the split is study embed's, and bad input is one clear line."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from _twoafc_helpers import make_stimulus_set
from translucency.analysis.accuracy import votes_accuracy
from translucency.analysis.ordinal_embedding import split_triplets, triplet_key
from translucency.cli import main
from translucency.errors import StudyError
from translucency.metrics.io import read_channel_weights
from translucency.metrics.learned import channel_distances
from translucency.studies.triplets.design import DesignSpec, create_study
from translucency.studies.triplets.embedding import material_votes
from translucency.studies.triplets.importer import import_batch_results
from translucency.studies.io import read_study, write_responses
from translucency.studies.triplets.learned_metric import learn_metric, learn_votes, split_study_votes
from translucency.studies.triplets.simulate import choice_probability, simulate_batch_results

pytest.importorskip("torch")

_PROJ1 = np.random.default_rng(100).normal(size=(3, 5))
_PROJ2 = np.random.default_rng(101).normal(size=(5, 4))


def _unit(f: np.ndarray) -> np.ndarray:
    return f / np.sqrt((f * f).sum(axis=1, keepdims=True) + 1e-10)


def fake_backbone(batch: np.ndarray) -> list[np.ndarray]:
    """Two layers: a 1x1 'conv' of the pixels (5 channels, full size) and of its 2x2 means (4 channels)."""
    x = np.asarray(batch, dtype=np.float64)
    l1 = np.tanh(x @ _PROJ1)  # N x H x W x 5
    n, h, w, c = l1.shape
    pooled = l1.reshape(n, h // 2, 2, w // 2, 2, c).mean(axis=(2, 4))
    l2 = np.tanh(pooled @ _PROJ2)
    return [_unit(np.moveaxis(f, -1, 1)).astype(np.float32) for f in (l1, l2)]


def _reference_terms(layers, i, j) -> np.ndarray:
    """mean_hw (f_i - f_j)^2 per channel, written out plainly."""
    return np.concatenate(
        [((np.asarray(f[i], float) - np.asarray(f[j], float)) ** 2).mean(axis=(1, 2)) for f in layers]
    )


#: The observers' metric: a known non-negative channel weighting (5 + 4 channels), some channels unused.
TRUE_WEIGHTS = np.array([2.0, 0.0, 1.0, 0.0, 3.0, 0.5, 0.0, 4.0, 0.0])


def _images(n: int, size: int = 6, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {f"img{k:02d}": rng.uniform(0.0, 1.0, (size, size, 3)).astype(np.float32) for k in range(n)}


def _simulated_votes(images: dict, weights: np.ndarray, *, triplets: int, answers: int, seed: int) -> pd.DataFrame:
    """Votes of simulated observers (translucency.studies.triplets.simulate's psychometric function) whose
    distance is ``weights`` over the fake backbone's channel terms."""
    rng = np.random.default_rng(seed)
    ids = list(images)
    layers = fake_backbone(np.stack([images[i] for i in ids]))
    rows, seen = [], set()
    while len(rows) < triplets:
        r, a, b = (int(v) for v in rng.choice(len(ids), 3, replace=False))
        key = (r, min(a, b), max(a, b))
        if key in seen:
            continue
        seen.add(key)
        d_a = _reference_terms(layers, r, a) @ weights
        d_b = _reference_terms(layers, r, b) @ weights
        rows.append((ids[r], ids[a], ids[b], d_a, d_b))
    frame = pd.DataFrame(rows, columns=["reference", "candidate_a", "candidate_b", "d_a", "d_b"])
    scale = float(np.std(frame["d_b"] - frame["d_a"]))
    p = choice_probability(frame["d_a"], frame["d_b"], slope=1.5, scale=scale, lapse=0.02)
    frame["votes_a"] = rng.binomial(answers, p)
    frame["votes_b"] = answers - frame["votes_a"]
    return frame


@pytest.fixture(scope="module")
def observers():
    images = _images(30)
    votes = _simulated_votes(images, TRUE_WEIGHTS, triplets=1500, answers=5, seed=1)
    train, test = split_triplets(votes, test_fraction=0.2, seed=0)
    return images, train, test


def test_channel_terms_match_a_plain_calculation():
    images = _images(5)
    layers = fake_backbone(np.stack(list(images.values())))
    pairs = np.array([[0, 1], [2, 4], [3, 0]])
    got = channel_distances(layers, pairs)
    want = np.stack([_reference_terms(layers, i, j) for i, j in pairs])
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)


def test_the_fit_recovers_the_observers_agreement(observers):
    images, train, test = observers
    learned, summary = learn_votes(train, test, images, backbone=fake_backbone, net="fake")
    own = votes_accuracy(test, metric="observers", n_boot=0).majority  # the observers' own metric
    assert summary["test_accuracy"] == pytest.approx(own, abs=0.03)
    assert own > 0.75  # the observers are informative, so the comparison can fail
    # an unrelated weighting (the channels the observers ignore) is far worse: the fit learned something
    unused = (TRUE_WEIGHTS == 0).astype(float)
    layers = fake_backbone(np.stack([images[i] for i in images]))
    where = {k: n for n, k in enumerate(images)}
    d = lambda r, c: _reference_terms(layers, where[r], where[c]) @ unused  # noqa: E731
    other = test.assign(
        d_a=[d(r, a) for r, a in zip(test.reference, test.candidate_a)],
        d_b=[d(r, b) for r, b in zip(test.reference, test.candidate_b)],
    )
    assert votes_accuracy(other, metric="unused", n_boot=0).majority < own - 0.1
    assert learned.layer_channels == (5, 4) and summary["channels"] == 9


def test_weights_stay_non_negative_where_the_observers_reward_difference():
    # observers for whom channel 1 makes images look *closer* when it differs: an unconstrained fit
    # would give it a negative weight; the learned metric must clip it at zero and remain a distance
    images = _images(30, seed=4)
    signed = TRUE_WEIGHTS.copy()
    signed[1] = -3.0
    votes = _simulated_votes(images, signed, triplets=1200, answers=5, seed=2)
    train, test = split_triplets(votes, test_fraction=0.2, seed=0)
    learned, _ = learn_votes(train, test, images, backbone=fake_backbone, net="fake")
    assert (learned.weights >= 0).all()
    assert learned.weights[1] == 0.0


def test_the_same_seed_gives_the_same_weights(observers):
    images, train, test = observers
    first, _ = learn_votes(train, test, images, backbone=fake_backbone, net="fake", seed=3)
    again, _ = learn_votes(train, test, images, backbone=fake_backbone, net="fake", seed=3)
    np.testing.assert_array_equal(first.weights, again.weights)


@pytest.fixture(scope="module")
def simulated_study(tmp_path_factory):
    """A study of 8 materials (3 lightings) answered by simulated observers."""
    root = tmp_path_factory.mktemp("learned")
    stimuli = make_stimulus_set(root / "set", n_materials=8)
    create_study(
        stimuli, root / "study", spec=DesignSpec(hit_size=40, controls_per_hit=2, answers_per_triplet=3, seed=0)
    )
    study = read_study(root / "study")
    level = lambda s: int(s[1:4])  # noqa: E731
    design = study.design.assign(
        d_a=[abs(level(r) - level(a)) for r, a in zip(study.design.reference, study.design.candidate_a)],
        d_b=[abs(level(r) - level(b)) for r, b in zip(study.design.reference, study.design.candidate_b)],
    )
    table, _ = simulate_batch_results(study, design, participants=8, random_fraction=0.0, slope=2.0, seed=1)
    table.to_csv(root / "batch.csv", index=False)
    responses = import_batch_results(root / "batch.csv", study).responses
    write_responses(root / "responses.csv", responses)
    return {"root": root, "study": study, "responses": responses}


def test_the_split_is_study_embeds(simulated_study):
    responses, study = simulated_study["responses"], simulated_study["study"]
    train, test = split_study_votes(responses, study.stimuli, test_fraction=0.25, seed=5)
    materials = material_votes(responses, study.stimuli)
    _, embed_test = split_triplets(materials, test_fraction=0.25, seed=5)  # what study embed holds out
    to_material = dict(zip(study.stimuli["stimulus_id"], study.stimuli["material_id"]))
    as_materials = lambda v: set(
        triplet_key(v.assign(**{c: v[c].map(to_material) for c in ("reference", "candidate_a", "candidate_b")}))
    )  # noqa: E501,E731
    assert as_materials(test) == set(triplet_key(embed_test))
    assert not as_materials(test) & as_materials(train)  # no lighting of a held-out triplet was trained on


def test_learn_metric_writes_weights_with_provenance(simulated_study, tmp_path):
    root = simulated_study["root"]
    summary = learn_metric(
        out=tmp_path / "learned",
        responses=root / "responses.csv",
        study=root / "study",
        backbone=lambda batch: fake_backbone(np.asarray(batch)[:, :8, :8]),
        net="fake",
        n_boot=50,
    )
    weights = read_channel_weights(summary["weights"])
    assert weights.provenance["split"] == {
        "format": "study",
        "test_fraction": 0.2,
        "split_seed": 0,
        "by": "material triplet",
    }
    assert len(weights.provenance["training_data_hash"]) == 64
    assert weights.provenance["seed"] == 0 and weights.net == "fake"
    assert summary["test_accuracy_ci"][0] <= summary["test_accuracy"] <= summary["test_accuracy_ci"][1]
    assert json.loads((tmp_path / "learned" / "learned.json").read_text())["test_accuracy"] == summary["test_accuracy"]


def test_too_few_triplets_is_one_clear_error(observers):
    images, train, test = observers
    with pytest.raises(
        StudyError, match=r"only 10 training triplet\(s\) with an answer; learn-metric needs at least 20"
    ):
        learn_votes(train.head(10), test, images, backbone=fake_backbone, net="fake")


def test_an_unknown_image_is_one_clear_error(observers):
    images, train, test = observers
    partial = {k: v for k, v in images.items() if k != "img07"}
    with pytest.raises(StudyError, match="have no image, e.g. 'img07'"):
        learn_votes(train, test, partial, backbone=fake_backbone, net="fake")


def test_the_command_prints_one_line_for_bad_responses(simulated_study, tmp_path, capsys):
    root = simulated_study["root"]
    bad = simulated_study["responses"].copy()
    bad.loc[bad.index[~bad["is_control"]][0], "reference"] = "nosuch_front"
    write_responses(tmp_path / "bad.csv", bad)
    code = main(["study", "learn-metric", "--responses", str(tmp_path / "bad.csv"), "--study", str(root / "study"),
                 "--out", str(tmp_path / "out")])  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert code != 0 and len(err) == 1
    assert err[0].startswith("translucency: ") and "'nosuch_front'" in err[0] and "stimuli.csv" in err[0]
    assert not (tmp_path / "out" / "weights.json").exists()
