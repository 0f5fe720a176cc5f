"""Real crowd-sourced 2AFC data (Lagunas et al. 2019, test split), read in place.

The JSON is converted to the votes CSV here, independently of the package's converter; the
package's accuracy is checked against (1) a plain loop written in this test and (2) the reference
figures of the data set's SOURCES.md: a plain pixel MSE on the JPEGs at 0-1 scale agrees with the
majority on 0.675 of the test ``_diff`` triplets, 0.649 weighted by votes (train: 0.657, 0.633).
(Measured here: test 0.6746 and 0.6483, train 0.6565 and 0.6321; the vote-weighted figures are
0.001 under the stated ones, within JPEG-decoder differences.)
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from translucency.analysis.accuracy import triplet_distances, votes_accuracy
from translucency.cli import main
from translucency.studies.triplets.lagunas_votes import lagunas2019_votes


@pytest.fixture(scope="module")
def lagunas(shared_data):
    root = shared_data / "lagunas2019" / "data"
    if not root.is_dir():
        pytest.skip(f"{root} not present")
    return root


def _convert(root, tmp_path):
    """The test's own conversion: index i = i-th file name in sorted order."""
    names = sorted(p.stem for p in (root / "havran1_ennis_298x298_LDR").glob("*.jpg"))
    data = json.loads((root / "answers_processed_test.json").read_text())
    votes = pd.DataFrame(
        [(names[r], names[a], names[b], na, nb) for (r, a, b), (na, nb) in zip(data["answers"], data["agreement"])],
        columns=["reference", "candidate_a", "candidate_b", "votes_a", "votes_b"],
    )
    votes.to_csv(tmp_path / "lagunas_test_votes.csv", index=False)
    return names, data, votes


class _PlainMSE:
    """Mean squared difference of the 8-bit values / 255 (what SOURCES.md's reference uses)."""

    name = "mse_8bit"

    def distance(self, a, b):
        return float(np.mean((a - b) ** 2))

    def pairwise(self, images, masks=None):
        x = np.asarray(images, dtype=np.float64).reshape(len(images), -1)
        sq = (x**2).mean(axis=1)  # mean((p - q)^2) = mean(p^2) + mean(q^2) - 2 mean(p q)
        return np.maximum(sq[:, None] + sq[None, :] - 2 * (x @ x.T) / x.shape[1], 0.0)


def test_conversion_matches_the_package(lagunas, tmp_path):
    names, data, votes = _convert(lagunas, tmp_path)
    assert len(names) == 100 and names[0] == "alum-bronze" and names[99] == "yellow-plastic"
    assert len(votes) == 3000 and votes[["votes_a", "votes_b"]].to_numpy().sum() == 11800  # SOURCES.md
    assert (votes["votes_a"] >= votes["votes_b"]).all()  # the ordering convention
    assert (votes["votes_a"] == votes["votes_b"]).sum() == 262
    ours, _ = lagunas2019_votes(lagunas.parent, "test")
    pd.testing.assert_frame_equal(ours, votes)


def test_mse_reproduces_the_reference_figures(lagunas, tmp_path):
    names, data, votes = _convert(lagunas, tmp_path)
    images = {
        n: np.asarray(Image.open(lagunas / "havran1_ennis_298x298_LDR" / f"{n}.jpg").convert("RGB"), np.float64) / 255
        for n in names
    }
    scored = triplet_distances(votes, images, _PlainMSE())
    result = votes_accuracy(scored, metric="mse_8bit", n_boot=0)
    assert result.ties == 262 and result.triplets == 3000
    assert result.majority == pytest.approx(0.675, abs=6e-4)  # SOURCES.md: 0.675
    diff = scored[scored["votes_a"] != scored["votes_b"]]
    assert votes_accuracy(diff, n_boot=0).raw == pytest.approx(0.649, abs=1.5e-3)  # SOURCES.md: 0.649 (we get 0.6483)
    # the plain calculation, straight from the JSON's _diff rows (direct MSE, each needed pair once)
    stack = [images[n] for n in names]
    cache: dict = {}

    def mse(i, j):
        key = (min(i, j), max(i, j))
        if key not in cache:
            cache[key] = float(np.mean((stack[i] - stack[j]) ** 2))
        return cache[key]

    hits, agree, total = 0.0, 0.0, 0
    for (r, a, b), (na, nb) in zip(data["answers_diff"], data["agreement_diff"]):
        da, db = mse(r, a), mse(r, b)
        credit = 1.0 if da < db else 0.0 if db < da else 0.5
        hits += credit
        agree += credit * na + (1 - credit) * nb
        total += na + nb
    assert result.majority == pytest.approx(hits / len(data["answers_diff"]), abs=1e-12)
    assert votes_accuracy(diff, n_boot=0).raw == pytest.approx(agree / total, abs=1e-12)


def test_cli_cubic_root_matches_a_plain_loop(lagunas, tmp_path, capsys):
    from translucency.images import read_image

    names, data, votes = _convert(lagunas, tmp_path)
    rc = main(
        [
            "study",
            "accuracy",
            "--votes",
            str(tmp_path / "lagunas_test_votes.csv"),
            "--images",
            str(lagunas / "havran1_ennis_298x298_LDR"),
            "--metric",
            "cubic_root",
            "--bootstrap",
            "200",
            "--json",
        ]
    )
    result = json.loads(capsys.readouterr().out)
    assert rc == 0
    # plain: cube roots of the linear (sRGB-decoded) images, L2 of the difference
    roots = np.stack(
        [
            np.cbrt(read_image(lagunas / "havran1_ennis_298x298_LDR" / f"{n}.jpg").astype(np.float64)).ravel()
            for n in names
        ]
    )
    sq = (roots**2).sum(axis=1)
    dist = np.sqrt(np.maximum(sq[:, None] + sq[None, :] - 2 * roots @ roots.T, 0))
    index = {n: i for i, n in enumerate(names)}
    va, vb = votes["votes_a"].to_numpy(), votes["votes_b"].to_numpy()
    d_a = np.array([dist[index[r], index[a]] for r, a in zip(votes.reference, votes.candidate_a)])
    d_b = np.array([dist[index[r], index[b]] for r, b in zip(votes.reference, votes.candidate_b)])
    s = np.where(np.isclose(d_a, d_b, rtol=1e-12, atol=0), 0.5, (d_a < d_b).astype(float))
    raw = (va * s + vb * (1 - s)).sum() / (va + vb).sum()
    majority = s[va > vb].mean()  # A is always the majority when not tied
    assert result["raw"] == pytest.approx(raw, abs=1e-9)
    assert result["majority"] == pytest.approx(majority, abs=1e-9)
    assert 0.6 < result["majority"] < 0.75  # measured 0.669 (cubic root on the sRGB-decoded JPEGs)
    assert result["ceiling"] == pytest.approx(np.maximum(va, vb).sum() / (va + vb).sum())
    assert result["ties"] == 262 and result["triplets"] == 3000 and result["answers"] == 11800
    assert result["majority_ci"][0] < result["majority"] < result["majority_ci"][1]


def test_mse_reference_on_the_train_split(lagunas):
    """SOURCES.md: train split, plain MSE agrees with the majority on 0.657, weighted by votes 0.633."""
    votes, images_dir = lagunas2019_votes(lagunas.parent, "train")
    assert len(votes) == 22801 and votes[["votes_a", "votes_b"]].to_numpy().sum() == 92892
    images = {
        p.stem: np.asarray(Image.open(p).convert("RGB"), np.float64) / 255 for p in sorted(images_dir.glob("*.jpg"))
    }
    scored = triplet_distances(votes, images, _PlainMSE())
    assert votes_accuracy(scored, n_boot=0).majority == pytest.approx(0.657, abs=6e-4)
    diff = scored[scored["votes_a"] != scored["votes_b"]]
    assert votes_accuracy(diff, n_boot=0).raw == pytest.approx(0.633, abs=1.5e-3)
