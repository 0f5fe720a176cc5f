"""Psych-DS export (study export-data): the layout passes the standard's offline rules, every
column is described, the data round-trip, and the checker catches what breaks the rules."""

from __future__ import annotations

import json
import warnings

import pandas as pd
import pytest

from _twoafc_helpers import make_stimulus_set
from translucency.cli import main
from translucency.errors import StudyError
from translucency.studies.triplets.design import DesignSpec, create_study
from translucency.studies.triplets.psychds import PSYCHDS_VARIABLES, export_psychds, psychds_problems
from translucency.studies.trials import simulated_editing_trials, write_trials

warnings.filterwarnings("ignore", message=".*httpx.*")
from fastapi.testclient import TestClient  # noqa: E402

from translucency.studies.triplets.runner import create_app  # noqa: E402

TOKEN = "secret-admin-token"


@pytest.fixture()
def runner_db(tmp_path):
    stimuli = make_stimulus_set(tmp_path / "set", n_materials=4, lightings=("front", "back"))
    study = tmp_path / "My Study-1"
    create_study(stimuli, study, spec=DesignSpec(hit_size=4, controls_per_hit=1, answers_per_triplet=2, seed=3))
    db = tmp_path / "runner.sqlite"
    client = TestClient(create_app(study, db_path=db, admin_token=TOKEN))
    for pid, extra in (
        (
            "5f1d2c3b4a5e6f7a8b9c0d1e",
            {
                "study_id": "s1",
                "session_id": "x1",
                "viewport_w": "1280",
                "viewport_h": "720",
                "device_pixel_ratio": "1.25",
                "screen_w": "1536",
                "screen_h": "864",
                "fullscreen": "true",
            },
        ),
        ("labpc", {}),
    ):
        client.post(
            "/consent",
            data={"participant_id": pid, "consent": "yes", **extra},
            headers={"user-agent": 'Mozilla/5.0 (X11; "quoted", comma)'},
        )
        for _ in range(2):
            r = client.get("/trial", params={"participant": pid})
            import re

            trial = re.search(r'name="trial_id" value="([^"]+)"', r.text).group(1)
            client.post("/answer", data={"participant_id": pid, "trial_id": trial, "choice": "a", "rt_ms": "512"})
    return study, db


def _load(root):
    meta = json.loads((root / "dataset_description.json").read_text())
    files = sorted((root / "data").glob("*.csv"))
    return meta, {f.name: pd.read_csv(f, dtype=str, keep_default_na=False) for f in files}


def test_runner_database_export_is_valid_psychds(runner_db, tmp_path):
    study, db = runner_db
    result = export_psychds(tmp_path / "ds", db=db, study=study, keep_identifiers=True)
    root = tmp_path / "ds"
    assert psychds_problems(root) == []
    meta, tables = _load(root)
    assert (meta["@context"], meta["@type"], meta["name"]) == ("https://schema.org", "Dataset", "My Study-1")
    assert sorted(tables) == [
        "study-MyStudy1_task-2afc_data.csv",
        "study-MyStudy1_task-2afc_description-participants_data.csv",
    ]
    assert result["files"] == [f"data/{n}" for n in sorted(tables)]
    responses = tables["study-MyStudy1_task-2afc_data.csv"]
    assert len(responses) == 4 and set(responses["participant_id"]) == {"5f1d2c3b4a5e6f7a8b9c0d1e", "labpc"}
    prolific = responses[responses["participant_id"] == "5f1d2c3b4a5e6f7a8b9c0d1e"]
    assert set(prolific["study_id"]) == {"s1"} and set(prolific["session_id"]) == {"x1"}
    assert set(responses["rt_ms"]) == {"512.0"} and set(responses["is_control"]) <= {"true", "false"}
    people = tables["study-MyStudy1_task-2afc_description-participants_data.csv"].set_index("participant_id")
    assert people.loc["5f1d2c3b4a5e6f7a8b9c0d1e", "device_pixel_ratio"] == "1.25"
    assert people.loc["5f1d2c3b4a5e6f7a8b9c0d1e", "user_agent"] == 'Mozilla/5.0 (X11; "quoted", comma)'
    assert people.loc["labpc", "viewport_w"] == "NA" and people.loc["labpc", "fullscreen"] == "NA"
    # every column is a described PropertyValue, the same as in the people-readable dictionary
    described = {v["name"]: v for v in meta["variableMeasured"]}
    columns = {c for t in tables.values() for c in t.columns}
    assert set(described) == columns
    assert all(
        v["@type"] == "PropertyValue" and v["description"] and not v["description"].startswith("Column ")
        for v in described.values()
    )
    assert described["rt_ms"]["unitText"] == "millisecond" and described["rt_ms"]["minValue"] == 0
    dictionary = pd.read_csv(root / "documentation" / "data_dictionary.csv")
    assert set(dictionary["name"]) == columns
    assert json.loads((root / "provenance.json").read_text())["inputs_hash"]


def test_responses_and_trials_exports(tmp_path, runner_db):
    study, db = runner_db
    client_export = tmp_path / "export.csv"
    from translucency.studies.triplets.importer import import_answers
    from translucency.studies.triplets.runner import export_responses
    from translucency.studies.io import read_study

    export_responses(db, read_study(study).design).to_csv(client_export, index=False)
    import_answers(study, tmp_path / "responses.csv", runner_export=client_export)
    export_psychds(tmp_path / "r", responses=tmp_path / "responses.csv", name="mturk 2024")
    assert psychds_problems(tmp_path / "r") == []
    people_meta, tables = _load(tmp_path / "r")
    assert list(tables) == ["study-mturk2024_task-2afc_data.csv"]
    assert not people_meta["description"].startswith("SIMULATED")  # people's answers are not labelled
    trials = simulated_editing_trials(seed=0)
    write_trials(tmp_path / "edit" / "trials.csv", trials)
    assert (
        main(
            [
                "study",
                "export-data",
                "--format",
                "psych-ds",
                "--trials",
                str(tmp_path / "edit" / "trials.csv"),
                "--out",
                str(tmp_path / "e"),
            ]
        )
        == 0
    )
    assert psychds_problems(tmp_path / "e") == []
    meta, tables = _load(tmp_path / "e")
    (only,) = tables.values()
    assert list(tables) == ["study-edit_task-editing_data.csv"] and len(only) == len(trials)
    assert set(only.columns) <= set(PSYCHDS_VARIABLES)


def test_imported_mturk_results_export(tmp_path):
    # The third source: MTurk Batch results (simulated workers here) through 'study import'.
    stimuli = make_stimulus_set(tmp_path / "set", n_materials=4, lightings=("front",))
    study, batch, responses = tmp_path / "study", tmp_path / "batch.csv", tmp_path / "responses.csv"
    assert main(["study", "design", "--stimuli", str(stimuli), "--out", str(study), "--hit-size", "4"]) == 0
    assert main(["study", "simulate", "--study", str(study), "--participants", "6", "--out", str(batch)]) == 0
    assert main(["study", "import", "--study", str(study), "--batch-results", str(batch), "--out", str(responses)]) == 0
    assert (
        main(["study", "export-data", "--responses", str(responses), "--name", "mturk", "--out", str(tmp_path / "ds")])
        == 0
    )
    assert psychds_problems(tmp_path / "ds") == []
    meta, tables = _load(tmp_path / "ds")
    (rows,) = tables.values()
    assert list(tables) == ["study-mturk_task-2afc_data.csv"]
    imported = pd.read_csv(responses, dtype=str, keep_default_na=False)
    assert len(rows) == len(imported) and rows["participant_id"].nunique() == imported["participant_id"].nunique()
    assert not set(rows["participant_id"]) & set(imported["participant_id"])  # pseudonyms, not WorkerIds
    assert {v["name"] for v in meta["variableMeasured"]} == set(rows.columns)
    assert meta["description"].startswith("SIMULATED")  # simulated workers are labelled as such


def test_checker_catches_broken_datasets(runner_db, tmp_path):
    study, db = runner_db
    root = tmp_path / "ds"
    export_psychds(root, db=db, study=study)
    meta_path = root / "dataset_description.json"
    meta = json.loads(meta_path.read_text())
    data = sorted((root / "data").glob("*.csv"))[0]

    def broken(edit):
        import shutil

        copy = tmp_path / f"b{len(list(tmp_path.iterdir()))}"
        shutil.copytree(root, copy)
        edit(copy)
        return psychds_problems(copy)

    assert (
        "variableMeasured"
        in broken(
            lambda r: (r / "dataset_description.json").write_text(
                json.dumps({**meta, "variableMeasured": meta["variableMeasured"][1:]})
            )
        )[0]
    )
    assert (
        "@context"
        in broken(lambda r: (r / "dataset_description.json").write_text(json.dumps({**meta, "@context": "x"})))[0]
    )
    assert (
        "name is missing"
        in broken(
            lambda r: (r / "dataset_description.json").write_text(
                json.dumps({k: v for k, v in meta.items() if k != "name"})
            )
        )[0]
    )
    assert "keyword-value" in broken(lambda r: (r / "data" / data.name).rename(r / "data" / "responses.csv"))[0]
    assert "cells" in broken(lambda r: (r / "data" / data.name).write_text(data.read_text() + "a,b\n"))[0]
    assert "not UTF-8" in broken(lambda r: (r / "data" / data.name).write_bytes(b"participant_id\n\xff\xfe\n"))[0]
    assert "data/ is missing" in broken(lambda r: __import__("shutil").rmtree(r / "data"))[-1]
    assert broken(lambda r: meta_path.with_name("x").touch()) == []  # an extra file is allowed


def test_export_errors_and_nothing_half_written(runner_db, tmp_path):
    study, db = runner_db
    with pytest.raises(StudyError, match="exactly one"):
        export_psychds(tmp_path / "x", db=db, trials=tmp_path / "t.csv")
    with pytest.raises(StudyError, match="--db needs --study"):
        export_psychds(tmp_path / "x", db=db)
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "keep.txt").write_text("mine")
    with pytest.raises(StudyError, match="not an empty folder"):
        export_psychds(tmp_path / "full", db=db, study=study)
    assert [p.name for p in (tmp_path / "full").iterdir()] == ["keep.txt"]
    with pytest.raises(StudyError, match="empty Psych-DS label"):
        export_psychds(tmp_path / "y", db=db, study=study, name="---")
    assert not (tmp_path / "y").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no staging folder left behind


def _every_exported_text(root):
    return {p: p.read_text(errors="replace") for p in root.rglob("*") if p.is_file()}


def test_published_export_is_pseudonymous(runner_db, tmp_path):
    # Prolific ids, session ids, completion codes and User-Agent strings are personal data: none of
    # the source's values may appear in any file of the published dataset (issue 24).
    from translucency.studies.session_store import SessionStore

    study, db = runner_db
    with SessionStore(db) as store:
        people = store.frame("SELECT participant_id, session_id, completion_code, user_agent FROM participants")
    secret_values = {v for v in people.to_numpy().ravel() if isinstance(v, str) and len(v) >= 2}
    assert {"5f1d2c3b4a5e6f7a8b9c0d1e", "labpc", "x1"} <= secret_values
    salt = tmp_path / "private" / "study.salt"
    result = export_psychds(tmp_path / "ds", db=db, study=study, salt_file=salt)
    assert result["pseudonymous"] and salt.is_file() and oct(salt.stat().st_mode & 0o777) == "0o600"
    texts = _every_exported_text(tmp_path / "ds")
    for path, text in texts.items():
        leaked = sorted(v for v in secret_values | {salt.read_text().strip()} if v in text)
        assert not leaked, (path, leaked)
    assert psychds_problems(tmp_path / "ds") == []
    meta, tables = _load(tmp_path / "ds")
    assert "pseudonyms" in meta["description"] and "User-Agent" in meta["description"]
    answers = tables["study-MyStudy1_task-2afc_data.csv"]
    participants = tables["study-MyStudy1_task-2afc_description-participants_data.csv"]
    assert "completion_code" not in participants and "user_agent" not in participants
    assert set(participants["device_class"]) == {"desktop"} and "viewport_w" in participants
    # one participant, one pseudonym, in both files; the same salt gives the same pseudonyms again
    assert set(answers["participant_id"]) == set(participants["participant_id"])
    assert all(p.startswith("P") and len(p) == 17 for p in participants["participant_id"])
    export_psychds(tmp_path / "again", db=db, study=study, salt_file=salt)
    again = _load(tmp_path / "again")[1]
    assert sorted(again) == sorted(tables) and all(again[k].equals(v) for k, v in tables.items())
    other = export_psychds(tmp_path / "other", db=db, study=study, salt_file=tmp_path / "another.salt")
    assert (
        set(_load(tmp_path / "other")[1]["study-MyStudy1_task-2afc_data.csv"]["participant_id"]).isdisjoint(
            answers["participant_id"]
        )
        and other["pseudonymous"]
    )


def test_default_salt_lies_beside_the_source_and_keep_identifiers_keeps_them(runner_db, tmp_path):
    study, db = runner_db
    assert main(["study", "export-data", "--db", str(db), "--study", str(study), "--out", str(tmp_path / "pub")]) == 0
    assert (tmp_path / "runner.sqlite.salt").is_file() and not (tmp_path / "pub" / "runner.sqlite.salt").exists()
    assert "5f1d2c3b4a5e6f7a8b9c0d1e" not in "".join(_every_exported_text(tmp_path / "pub").values())
    assert (
        main(
            [
                "study",
                "export-data",
                "--db",
                str(db),
                "--study",
                str(study),
                "--keep-identifiers",
                "--out",
                str(tmp_path / "private"),
            ]
        )
        == 0
    )
    texts = "".join(_every_exported_text(tmp_path / "private").values())
    assert "5f1d2c3b4a5e6f7a8b9c0d1e" in texts and "quoted" in texts
    assert (
        "private archive" in json.loads((tmp_path / "private" / "dataset_description.json").read_text())["description"]
    )
