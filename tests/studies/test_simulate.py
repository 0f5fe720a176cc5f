"""Simulated observers: the stated psychometric function, distinct workers per HIT, random clickers
caught by the control filter, and the whole loop design -> export -> simulate -> import -> filter ->
accuracy -> table -> agreement through the command line."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from scipy.stats import norm

from _twoafc_helpers import make_stimulus_set
from translucency.cli import main
from translucency.errors import StudyError
from translucency.studies.triplets.design import DesignSpec, create_study
from translucency.studies.io import read_study
from translucency.studies.triplets.simulate import choice_probability, simulate_batch_results


def test_choice_probability():
    d_a = np.array([1.0, 0.5, 2.0])
    d_b = np.array([1.0, 1.0, 1.0])
    p = choice_probability(d_a, d_b, slope=2.0, scale=0.5, lapse=0.1)
    assert p[0] == pytest.approx(0.5)
    assert p[1] == pytest.approx(0.05 + 0.9 * norm.cdf(2.0))  # d_b - d_a = 0.5 = one scale
    assert p[2] == pytest.approx(0.05 + 0.9 * norm.cdf(-4.0))
    assert choice_probability(np.array([0.0]), np.array([1e9]), slope=1, scale=1, lapse=0.2)[0] == pytest.approx(0.9)
    with pytest.raises(StudyError, match="scale"):
        choice_probability(d_a, d_b, slope=1, scale=0, lapse=0)


def _distances(study):
    # distance = |brightness index difference|: material i of make_stimulus_set is grey level i
    level = lambda s: int(s[1:4])  # noqa: E731
    d = study.design
    return d.assign(
        d_a=[abs(level(r) - level(a)) for r, a in zip(d.reference, d.candidate_a)],
        d_b=[abs(level(r) - level(b)) for r, b in zip(d.reference, d.candidate_b)],
    )


def test_workers_hits_and_random_clickers(tmp_path):
    stimuli = make_stimulus_set(tmp_path / "set", n_materials=6)
    create_study(
        stimuli, tmp_path / "study", spec=DesignSpec(hit_size=10, controls_per_hit=6, answers_per_triplet=4, seed=0)
    )
    study = read_study(tmp_path / "study")
    table, summary = simulate_batch_results(
        study, _distances(study), participants=30, random_fraction=0.2, slope=3.0, lapse=0.0, seed=4
    )
    assert summary["random_clickers"] == 6 and len(summary["random_ids"]) == 6
    assert (table["RequesterAnnotation"] == "translucency simulated observers").all()
    per_hit = table.groupby("Input.hit_id")["WorkerId"]
    assert (per_hit.nunique() == 4).all() and (per_hit.size() == 4).all()  # K distinct workers per HIT
    # random clickers fail controls; attentive observers with no lapse never do (controls have d = 0 on one side)
    from translucency.studies.triplets.importer import import_batch_results
    from translucency.studies.triplets.filtering import filter_participants

    table.to_csv(tmp_path / "batch.csv", index=False)
    responses = import_batch_results(tmp_path / "batch.csv", study).responses
    result = filter_participants(responses, threshold=0.75)
    assert set(result.discarded) <= set(summary["random_ids"])
    assert len(result.discarded) >= 4  # a random clicker passes 6 controls at >= 0.75 with p = 0.34; 6 of them
    attentive = responses[~responses.participant_id.isin(summary["random_ids"]) & responses.is_control]
    assert (attentive["choice"] == attentive["expected"]).all()
    with pytest.raises(StudyError, match="at least 4"):
        simulate_batch_results(study, _distances(study), participants=3)


def test_end_to_end_cli(tmp_path, capsys):
    stimuli = make_stimulus_set(tmp_path / "set", n_materials=5)
    study = tmp_path / "study"

    def run(*argv):
        assert main([*argv, "--json"]) == 0, capsys.readouterr().err
        return json.loads(capsys.readouterr().out)

    design = run(
        "study",
        "design",
        "--stimuli",
        str(stimuli),
        "--out",
        str(study),
        "--hit-size",
        "15",
        "--controls-per-hit",
        "4",
        "--answers-per-triplet",
        "5",
        "--seed",
        "2",
    )
    assert design["triplets"] == 3 * 5 * 6 and design["answers_needed"] == 450
    export = run("study", "export", "--study", str(study), "--format", "mturk", "--image-url", "https://example.org/i/")
    assert export["hits"] == design["hits"]
    sim = run(
        "study",
        "simulate",
        "--study",
        str(study),
        "--images",
        str(stimuli),
        "--metric",
        "cubic_root",
        "--participants",
        "20",
        "--random-fraction",
        "0.2",
        "--slope",
        "3",
        "--seed",
        "1",
        "--out",
        str(tmp_path / "batch.csv"),
    )
    assert sim["simulated"] is True and sim["random_clickers"] == 4
    imported = run(
        "study",
        "import",
        "--batch-results",
        str(tmp_path / "batch.csv"),
        "--study",
        str(study),
        "--out",
        str(tmp_path / "responses.csv"),
    )
    assert imported["simulated"] is True and imported["assignments"] == 5 * design["hits"]
    filtered = run(
        "study", "filter", "--responses", str(tmp_path / "responses.csv"), "--out", str(tmp_path / "kept.csv")
    )
    assert set(filtered["discarded_ids"]) <= set(sim["random_ids"]) and filtered["discarded"] >= 2
    acc = run(
        "study",
        "accuracy",
        "--responses",
        str(tmp_path / "kept.csv"),
        "--images",
        str(stimuli),
        "--metric",
        "cubic_root",
        "--bootstrap",
        "200",
    )
    assert set(acc) >= {"metric", "majority", "raw", "ceiling", "triplets", "ties", "by_lighting"}
    assert set(acc["by_lighting"]) == {"front", "side", "back"}
    assert acc["simulated"] is True and acc["resampled"]["raw"] == "participants"
    # the observers use cubic root, so it predicts them well; raw cannot beat the ceiling
    assert acc["majority"] > 0.8 and acc["raw"] <= acc["ceiling"] + 1e-12
    assert acc["raw_ci"][0] <= acc["raw"] <= acc["raw_ci"][1]
    table = run(
        "study",
        "table",
        "--responses",
        str(tmp_path / "kept.csv"),
        "--images",
        str(stimuli),
        "--metrics",
        "cubic_root",
        "--bootstrap",
        "50",
        "--out",
        str(tmp_path / "table"),
    )
    frame = pd.read_csv(table["csv"])
    assert list(frame.columns[:5]) == ["metric", "majority_side", "majority_back", "majority_front", "majority_all"]
    assert frame.loc[0, "majority_all"] == pytest.approx(acc["majority"])
    assert "SIMULATED" in (tmp_path / "table" / "table1.md").read_text()
    agreement = run("study", "agreement", "--responses", str(tmp_path / "kept.csv"))
    assert 0.5 <= agreement["mean_agreement"] <= 1 and agreement["simulated"] is True
