"""Import of MTurk Batch results (JSON taskAnswers and flattened Answer.* columns) and runner exports:
rejected assignments, a worker twice on one HIT, malformed rows, another layout, empty files; and
the control-trial filter."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from _twoafc_helpers import make_stimulus_set
from translucency.cli import main
from translucency.errors import InputFileError, StudyError
from translucency.studies.triplets.design import DesignSpec, create_study
from translucency.studies.triplets.filtering import control_accuracy, filter_participants
from translucency.studies.triplets.importer import import_batch_results, import_runner_export
from translucency.studies.io import RESPONSE_COLUMNS, read_responses, read_study
from translucency.studies.triplets.simulate import simulate_study


@pytest.fixture(scope="module")
def study_and_batch(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("import")
    stimuli = make_stimulus_set(tmp / "set", n_materials=4)
    create_study(stimuli, tmp / "study", spec=DesignSpec(hit_size=9, controls_per_hit=2, answers_per_triplet=3, seed=5))
    simulate_study(tmp / "study", tmp / "batch.csv", participants=6, random_fraction=0.0, seed=1)
    simulate_study(
        tmp / "study", tmp / "batch_flat.csv", participants=6, random_fraction=0.0, seed=1, answer_format="flat"
    )
    return tmp, read_study(tmp / "study")


def test_json_and_flat_answers_import_the_same(study_and_batch):
    tmp, study = study_and_batch
    a = import_batch_results(tmp / "batch.csv", study)
    b = import_batch_results(tmp / "batch_flat.csv", study)
    assert list(a.responses.columns) == list(RESPONSE_COLUMNS)
    assert len(a.responses) == 3 * len(study.design)  # every trial, 3 assignments per HIT
    pd.testing.assert_frame_equal(a.responses, b.responses)
    assert a.simulated and a.rejected == 0 and a.duplicates == []
    # each triplet answered by 3 distinct participants
    per_trial = a.responses.groupby("trial_id")["participant_id"].nunique()
    assert (per_trial == 3).all()
    # the answers are the simulated ones, in the design's orientation
    batch = pd.read_csv(tmp / "batch.csv", dtype=str, keep_default_na=False)
    first = json.loads(batch.loc[0, "Answer.taskAnswers"])[0]
    hit = study.hit(batch.loc[0, "Input.hit_id"])
    got = a.responses[
        (a.responses.participant_id == batch.loc[0, "WorkerId"]) & (a.responses.trial_id == hit.iloc[0].trial_id)
    ]
    assert got["choice"].item() == first["t01_choice"]


def test_rejected_and_duplicate_assignments(study_and_batch, tmp_path):
    tmp, study = study_and_batch
    batch = pd.read_csv(tmp / "batch.csv", dtype=str, keep_default_na=False)
    batch.loc[1, "AssignmentStatus"] = "Rejected"
    # the worker of row 0 answers the same HIT again, submitted later; that second one is dropped
    again = batch.iloc[[0]].copy()
    again["AssignmentId"] = "REPEAT1"
    again["SubmitTime"] = "Mon Dec 31 23:59:59 UTC 2029"
    flipped = json.loads(again.iloc[0]["Answer.taskAnswers"])
    flipped[0] = {k: ({"a": "b", "b": "a"}.get(v, v) if k.endswith("_choice") else v) for k, v in flipped[0].items()}
    again["Answer.taskAnswers"] = json.dumps(flipped)
    pd.concat([again, batch]).to_csv(tmp_path / "b.csv", index=False)
    result = import_batch_results(tmp_path / "b.csv", study)
    assert result.rejected == 1
    assert [d["assignment_id"] for d in result.duplicates] == ["REPEAT1"]
    reference = import_batch_results(tmp / "batch.csv", study).responses
    rejected_worker, rejected_hit = batch.loc[1, "WorkerId"], batch.loc[1, "Input.hit_id"]
    kept = reference[
        ~((reference.participant_id == rejected_worker) & reference.trial_id.isin(study.hit(rejected_hit).trial_id))
    ]
    key = ["participant_id", "trial_id"]
    pd.testing.assert_frame_equal(
        result.responses.sort_values(key).reset_index(drop=True), kept.sort_values(key).reset_index(drop=True)
    )


def test_malformed_row_is_named(study_and_batch, tmp_path):
    tmp, study = study_and_batch
    batch = pd.read_csv(tmp / "batch_flat.csv", dtype=str, keep_default_na=False)
    batch.loc[2, "Answer.t03_choice"] = "left"
    batch.to_csv(tmp_path / "bad.csv", index=False)
    with pytest.raises(StudyError, match=r"row 3: answer t03_choice is 'left'"):
        import_batch_results(tmp_path / "bad.csv", study)
    batch = pd.read_csv(tmp / "batch.csv", dtype=str, keep_default_na=False)
    batch.loc[1, "Answer.taskAnswers"] = "{not json"
    batch.to_csv(tmp_path / "bad2.csv", index=False)
    with pytest.raises(StudyError, match=r"row 2: Answer.taskAnswers is not JSON"):
        import_batch_results(tmp_path / "bad2.csv", study)
    batch = pd.read_csv(tmp / "batch.csv", dtype=str, keep_default_na=False)
    batch.loc[0, "Input.t02_id"] = "t999"
    batch.to_csv(tmp_path / "bad3.csv", index=False)
    with pytest.raises(StudyError, match=r"row 1: Input.t02_id is 't999'"):
        import_batch_results(tmp_path / "bad3.csv", study)


def test_another_layout_and_empty_files(study_and_batch, tmp_path, capsys):
    tmp, study = study_and_batch
    other = pd.DataFrame(
        {
            "HITId": ["H1"],
            "AssignmentId": ["A1"],
            "WorkerId": ["W1"],
            "AssignmentStatus": ["Submitted"],
            "WorkTimeInSeconds": ["30"],
            "Input.image_url": ["x"],
            "Answer.category.label": ["cat"],
        }
    )
    other.to_csv(tmp_path / "other.csv", index=False)
    with pytest.raises(StudyError, match="another HIT layout"):
        import_batch_results(tmp_path / "other.csv", study)
    batch = pd.read_csv(tmp / "batch.csv", dtype=str, keep_default_na=False)
    batch["Answer.taskAnswers"] = batch["Answer.taskAnswers"].str.replace("translucency-2afc-1", "someone-else-v3")
    batch.to_csv(tmp_path / "layout.csv", index=False)
    with pytest.raises(StudyError, match="another HIT layout"):
        import_batch_results(tmp_path / "layout.csv", study)
    (tmp_path / "empty.csv").write_text("")
    with pytest.raises(InputFileError, match="is empty"):
        import_batch_results(tmp_path / "empty.csv", study)
    rc = main(
        [
            "study",
            "import",
            "--batch-results",
            str(tmp_path / "other.csv"),
            "--study",
            str(tmp / "study"),
            "--out",
            str(tmp_path / "r.csv"),
        ]
    )
    err = capsys.readouterr().err
    assert rc == 1 and "another HIT layout" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "r.csv").exists()


def test_runner_export_import(study_and_batch, tmp_path):
    tmp, study = study_and_batch
    hit = study.hit(study.hit_ids[0])
    export = pd.DataFrame(
        {
            "participant_id": "P1",
            "trial_id": list(hit["trial_id"]) + [hit["trial_id"].iloc[0]],
            "choice": ["a"] * len(hit) + ["b"],
            "rt_ms": 900,
        }
    )
    export.to_csv(tmp_path / "export.csv", index=False)
    result = import_runner_export(tmp_path / "export.csv", study)
    assert len(result.responses) == len(hit) and (result.responses["choice"] == "a").all()
    assert len(result.duplicates) == 1
    assert list(result.responses["reference"]) == list(hit["reference"])
    assert result.duplicates == [
        {"participant_id": "P1", "hit_id": study.hit_ids[0], "trial_id": hit["trial_id"].iloc[0]}
    ]
    for column in ("candidate_a", "candidate_b", "is_control", "expected", "lighting"):  # taken from the design
        assert list(result.responses[column]) == list(hit[column]), column
    assert (result.responses["rt_ms"] == 900.0).all() and result.assignments == 1
    export.loc[0, "trial_id"] = "t_nope"
    export.to_csv(tmp_path / "export2.csv", index=False)
    with pytest.raises(StudyError, match="row 1: trial_id 't_nope' is not in the design"):
        import_runner_export(tmp_path / "export2.csv", study)


def test_cli_import_and_filter(study_and_batch, tmp_path):
    tmp, study = study_and_batch
    assert (
        main(
            [
                "study",
                "import",
                "--batch-results",
                str(tmp / "batch.csv"),
                "--study",
                str(tmp / "study"),
                "--out",
                str(tmp_path / "responses.csv"),
                "--json",
            ]
        )
        == 0
    )
    responses = read_responses(tmp_path / "responses.csv")
    assert len(responses) == 3 * len(study.design)
    assert (
        main(["study", "filter", "--responses", str(tmp_path / "responses.csv"), "--out", str(tmp_path / "kept.csv")])
        == 0
    )


def test_filter_threshold():
    rows = []
    for pid, right in (("good", 4), ("slip", 3), ("bad", 1)):
        for k in range(4):
            rows.append(
                {"participant_id": pid, "is_control": True, "expected": "a", "choice": "a" if k < right else "b"}
            )
        rows.append({"participant_id": pid, "is_control": False, "expected": "", "choice": "a"})
    rows.append({"participant_id": "nocontrols", "is_control": False, "expected": "", "choice": "b"})
    responses = pd.DataFrame(rows)
    table = control_accuracy(responses)
    assert table.set_index("participant_id")["control_accuracy"].to_dict() == pytest.approx(
        {"good": 1.0, "slip": 0.75, "bad": 0.25, "nocontrols": float("nan")}, nan_ok=True
    )
    result = filter_participants(responses)
    assert result.discarded == ["bad", "nocontrols"]
    assert set(result.responses["participant_id"]) == {"good", "slip"}
    assert filter_participants(responses, keep_unchecked=True).discarded == ["bad"]
    assert filter_participants(responses, threshold=0.8).discarded == ["slip", "bad", "nocontrols"]
    with pytest.raises(StudyError, match="between 0 and 1"):
        filter_participants(responses, threshold=75)


def test_votes_round_trip_and_repeated_triplets(tmp_path):
    from translucency.studies.io import read_votes, write_votes

    votes = pd.DataFrame(
        {
            "reference": ["r", "r"],
            "candidate_a": ["x", "y"],
            "candidate_b": ["y", "x"],
            "votes_a": [3, 1],
            "votes_b": [2, 4],
            "lighting": ["side", "back"],
            "extra": [0, 0],
        }
    )
    write_votes(tmp_path / "v.csv", votes)
    back = read_votes(tmp_path / "v.csv")
    assert list(back.columns) == ["reference", "candidate_a", "candidate_b", "votes_a", "votes_b", "lighting"]
    assert back["votes_a"].tolist() == [3, 1] and back["votes_b"].dtype.kind == "i"
    write_votes(tmp_path / "same.csv", votes.assign(lighting="side"))  # (r, {x, y}, side) twice, either way round
    with pytest.warns(UserWarning, match="1 triplet"):
        read_votes(tmp_path / "same.csv")
