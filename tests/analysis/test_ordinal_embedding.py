"""Ordinal embedding (SOE, t-STE, CKL): analytic gradients, seeded fits, recovery of a known
configuration from its triplets, the split by triplet, and the Lagunas et al. 2019 human space."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.optimize import check_grad

from translucency.analysis.ordinal_embedding import (
    EMBEDDING_METHODS,
    _loss_function,
    embedding_accuracy,
    fit_ordinal_embedding,
    split_triplets,
)
from translucency.analysis.procrustes import procrustes_distance
from translucency.errors import AnalysisError


def _votes_from_points(points: np.ndarray, *, n_triplets: int, seed: int, flip: float = 0.0) -> pd.DataFrame:
    """Triplets of random items answered by the true distances (3 answers, each wrong with ``flip``)."""
    rng = np.random.default_rng(seed)
    n = len(points)
    rows = []
    for _ in range(n_triplets):
        r, a, b = rng.choice(n, 3, replace=False)
        a_closer = np.linalg.norm(points[r] - points[a]) < np.linalg.norm(points[r] - points[b])
        right = int((rng.random(3) >= flip).sum())
        votes_a = right if a_closer else 3 - right
        rows.append((f"i{r:02d}", f"i{a:02d}", f"i{b:02d}", votes_a, 3 - votes_a))
    return pd.DataFrame(rows, columns=["reference", "candidate_a", "candidate_b", "votes_a", "votes_b"])


@pytest.mark.parametrize("method", EMBEDDING_METHODS)
def test_gradient_is_the_derivative_of_the_loss(method):
    rng = np.random.default_rng(0)
    n, k = 9, 3
    anchor, near, far = (rng.integers(0, n, 150) for _ in range(3))
    weight = rng.integers(1, 4, 150).astype(float)
    f = _loss_function(method, n, k, anchor, near, far, weight)
    x = rng.normal(size=n * k)
    assert check_grad(lambda z: f(z)[0], lambda z: f(z)[1], x) < 1e-5 * max(1.0, np.linalg.norm(f(x)[1]))


@pytest.mark.parametrize("method", EMBEDDING_METHODS)
def test_a_known_configuration_is_recovered_from_its_triplets(method):
    points = np.random.default_rng(1).uniform(0, 1, (15, 2))
    votes = _votes_from_points(points, n_triplets=900, seed=2)
    train, test = split_triplets(votes, test_fraction=0.2, seed=0)
    fit = fit_ordinal_embedding(train, dims=2, method=method, seed=0)
    assert fit.coords.shape == (15, 2) and list(fit.coords.columns) == ["x1", "x2"]
    # noiseless answers, unseen triplets (measured 0.89-0.96; many held-out triplets are near ties)
    assert embedding_accuracy(fit.coords, test).majority > 0.85
    truth = pd.DataFrame(points, index=[f"i{i:02d}" for i in range(15)])
    assert procrustes_distance(truth, fit.coords.set_axis([0, 1], axis=1)).distance < 0.06  # measured 0.01-0.04
    # a configuration the triplets do not describe is far away: the check can fail
    other = pd.DataFrame(np.random.default_rng(9).uniform(0, 1, (15, 2)), index=truth.index)
    assert procrustes_distance(other, fit.coords.set_axis([0, 1], axis=1)).distance > 0.3


def test_a_seed_gives_the_same_coordinates():
    votes = _votes_from_points(np.random.default_rng(3).normal(size=(8, 2)), n_triplets=200, seed=4, flip=0.2)
    a = fit_ordinal_embedding(votes, dims=2, method="tste", seed=5, n_init=2)
    b = fit_ordinal_embedding(votes, dims=2, method="tste", seed=5, n_init=2)
    pd.testing.assert_frame_equal(a.coords, b.coords)
    assert abs(a.coords.to_numpy().mean(axis=0)).max() < 1e-9  # centred
    assert a.n_votes == 600 and a.n_triplets == 200


def test_split_keeps_a_triplet_and_its_lightings_together():
    votes = _votes_from_points(np.random.default_rng(3).normal(size=(8, 2)), n_triplets=50, seed=4)
    votes = votes.drop_duplicates(["reference", "candidate_a", "candidate_b"])
    twice = pd.concat([votes.assign(lighting="front"), votes.assign(lighting="back")], ignore_index=True)
    # the second lighting's copy shown with the candidates swapped
    back = twice["lighting"] == "back"
    twice.loc[back, ["candidate_a", "candidate_b"]] = twice.loc[back, ["candidate_b", "candidate_a"]].to_numpy()
    train, test = split_triplets(twice, test_fraction=0.25, seed=1)
    assert len(train) + len(test) == len(twice) and len(test) == 2 * round(0.25 * len(votes))
    key = lambda f: set(
        zip(f.reference, np.minimum(f.candidate_a, f.candidate_b), np.maximum(f.candidate_a, f.candidate_b))
    )  # noqa: E731
    assert not key(train) & key(test)
    again, _ = split_triplets(twice, test_fraction=0.25, seed=1)
    pd.testing.assert_frame_equal(train, again)
    with pytest.raises(AnalysisError, match="between 0 and 1"):
        split_triplets(twice, test_fraction=1.0)
    with pytest.raises(AnalysisError, match="a side would be empty"):
        split_triplets(twice.head(2), test_fraction=0.1)


def test_bad_arguments_are_named():
    votes = _votes_from_points(np.random.default_rng(3).normal(size=(5, 2)), n_triplets=20, seed=4)
    with pytest.raises(AnalysisError, match="unknown embedding method 'mds'"):
        fit_ordinal_embedding(votes, dims=2, method="mds")
    with pytest.raises(AnalysisError, match="dims=0"):
        fit_ordinal_embedding(votes, dims=0)
    with pytest.raises(AnalysisError, match="negative"):
        fit_ordinal_embedding(votes.assign(votes_a=-1), dims=2)
    with pytest.raises(AnalysisError, match="no coordinates"):
        embedding_accuracy(pd.DataFrame({"x1": [0.0]}, index=["i00"]), votes)


def test_lagunas2019_human_space(shared_data, tmp_path):
    """Train fitted, test scored: the split's counts, and a space that beats every metric (0.80 at best)."""
    from translucency.studies.triplets.embedding import embed_lagunas2019

    folder = shared_data / "lagunas2019"
    if not folder.is_dir():
        pytest.skip(f"{folder} not present")
    result = embed_lagunas2019(folder, tmp_path / "human", dims=2, method="soe", n_init=1)
    assert (result["train_triplets"], result["train_votes"], result["train_ties"]) == (22801, 92892, 1395)
    assert (result["test_triplets"], result["test_votes"], result["test_ties"]) == (3000, 11800, 262)
    assert (result["n_triplets"], result["n_votes"], result["materials"]) == (25801, 104692, 100)
    assert result["test_unscored_triplets"] == 0
    assert 0.82 < result["test_accuracy"] <= result["train_accuracy"] + 0.02
    coords = pd.read_csv(tmp_path / "human" / "coords.csv")
    assert list(coords.columns) == ["material_id", "x1", "x2"] and len(coords) == 100
