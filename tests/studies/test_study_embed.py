"""``study embed`` and ``manifold compare-human`` on simulated observers whose answers come from a
known metric: the human space scores held-out triplets as well as the observers' own metric does,
and lies close to that metric's manifold (and far from another's)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from _twoafc_helpers import make_stimulus_set
from translucency.analysis.accuracy import votes_accuracy
from translucency.analysis.ordinal_embedding import EMBEDDING_METHODS, split_triplets
from translucency.cli import main
from translucency.manifold.build import build_manifold
from translucency.studies.triplets.design import DesignSpec, create_study
from translucency.studies.triplets.embedding import material_votes
from translucency.studies.triplets.importer import import_batch_results
from translucency.studies.io import read_study, write_responses
from translucency.studies.triplets.simulate import simulate_batch_results

N = 10


def _level(stimulus_id: str) -> int:
    return int(stimulus_id[1:4])  # m003_front -> material 3


def _distance_frame(points: np.ndarray) -> pd.DataFrame:
    ids = [f"m{i:03d}" for i in range(len(points))]
    return pd.DataFrame(np.linalg.norm(points[:, None] - points[None], axis=2), index=ids, columns=ids)


def _with_distances(frame: pd.DataFrame, points: np.ndarray) -> pd.DataFrame:
    d = lambda x, y: float(np.linalg.norm(points[_level(x)] - points[_level(y)]))  # noqa: E731
    return frame.assign(
        d_a=[d(r, a) for r, a in zip(frame.reference, frame.candidate_a)],
        d_b=[d(r, b) for r, b in zip(frame.reference, frame.candidate_b)],
    )


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    """10 materials at known 2-D points; simulated observers judge their Euclidean distances."""
    root = tmp_path_factory.mktemp("human")
    points = np.random.default_rng(3).uniform(0, 1, (N, 2))
    stimuli = make_stimulus_set(root / "set", n_materials=N)
    create_study(
        stimuli, root / "study", spec=DesignSpec(hit_size=40, controls_per_hit=2, answers_per_triplet=3, seed=0)
    )
    study = read_study(root / "study")
    table, _ = simulate_batch_results(
        study,
        _with_distances(study.design, points),
        participants=12,
        random_fraction=0.0,
        slope=2.0,
        lapse=0.02,
        seed=1,
    )
    table.to_csv(root / "batch.csv", index=False)
    responses = import_batch_results(root / "batch.csv", study).responses
    write_responses(root / "responses.csv", responses)
    build_manifold(stimuli, root / "manifold", distances=_distance_frame(points), n_neighbors=5)
    other = np.random.default_rng(11).uniform(0, 1, (N, 2))
    build_manifold(stimuli, root / "other_manifold", distances=_distance_frame(other), n_neighbors=5)
    return {"root": root, "points": points, "study": study, "responses": responses}


def _run(capsys, *argv):
    assert main([*map(str, argv), "--json"]) == 0, capsys.readouterr().err
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("method", EMBEDDING_METHODS)
def test_the_human_space_recovers_the_observers_metric(simulated, capsys, method):
    root = simulated["root"]
    out = root / f"embed_{method}"
    result = _run(
        capsys,
        "study",
        "embed",
        "--responses",
        root / "responses.csv",
        "--study",
        root / "study",
        "--dims",
        "2",
        "--method",
        method,
        "--out",
        out,
    )
    responses = simulated["responses"]
    tests = responses[~responses["is_control"]]
    assert result["n_votes"] == len(tests)  # every test answer, no control
    assert (
        result["n_triplets"]
        == len(tests.drop_duplicates("trial_id"))
        == result["train_triplets"] + result["test_triplets"]
    )
    assert result["simulated"] is True and result["materials"] == N
    # the observers' own consistency: their metric's majority accuracy on the same held-out triplets
    _, held_out = split_triplets(material_votes(responses, simulated["study"].stimuli), test_fraction=0.2, seed=0)
    level_points = simulated["points"]
    truth = votes_accuracy(
        _with_distances(
            held_out.assign(
                reference="m" + held_out.reference.str[1:4],
                candidate_a="m" + held_out.candidate_a.str[1:4],
                candidate_b="m" + held_out.candidate_b.str[1:4],
            ),
            level_points,
        ),
        n_boot=0,
    ).majority
    assert result["test_triplets"] == len(held_out)
    assert result["test_accuracy"] >= truth - 0.05, (result["test_accuracy"], truth)
    coords = pd.read_csv(out / "coords.csv")
    assert list(coords.columns) == ["material_id", "x1", "x2"] and sorted(coords.material_id) == [
        f"m{i:03d}" for i in range(N)
    ]

    near = _run(
        capsys,
        "manifold",
        "compare-human",
        "--manifold",
        root / "manifold",
        "--human",
        out / "coords.csv",
        "--permutations",
        "99",
    )
    far = _run(
        capsys,
        "manifold",
        "compare-human",
        "--manifold",
        root / "other_manifold",
        "--human",
        out / "coords.csv",
        "--permutations",
        "99",
        "--figure",
        root / f"other_{method}.png",
    )
    assert near["n"] == N and near["procrustes"] < 0.06 and near["mantel_r"] > 0.9
    assert far["procrustes"] > 0.3 and far["mantel_r"] < near["mantel_r"] - 0.3
    assert (
        near["figure"] == str(out / "compare_human_manifold.png")
        and (out / "compare_human_manifold.png").is_file()
        and (root / f"other_{method}.png").is_file()
    )
    assert len(near["largest_displacements"]) == 5


def test_a_seed_gives_the_same_space_and_dims_are_kept(simulated, capsys):
    root = simulated["root"]
    args = (
        "study",
        "embed",
        "--responses",
        root / "responses.csv",
        "--study",
        root / "study",
        "--dims",
        "3",
        "--method",
        "tste",
        "--seed",
        "4",
    )
    a = _run(capsys, *args, "--out", root / "seed_a")
    b = _run(capsys, *args, "--out", root / "seed_b")
    assert a["test_accuracy"] == b["test_accuracy"] and a["dims"] == 3
    assert (root / "seed_a" / "coords.csv").read_bytes() == (root / "seed_b" / "coords.csv").read_bytes()
    # a 3-D human space against the 2-D manifold: the manifold is padded with a zero axis
    compared = _run(
        capsys,
        "manifold",
        "compare-human",
        "--manifold",
        root / "manifold",
        "--human",
        root / "seed_a" / "coords.csv",
        "--permutations",
        "0",
    )
    assert compared["human_dims"] == 3 and 0 <= compared["procrustes"] < 0.2
