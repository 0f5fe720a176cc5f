"""The editing study's export (``translucency.studies.editing.export`` and ``translucency study
export-sessions``): the trials table of DESIGN.md and the event log."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np
import pandas as pd
from fastapi.testclient import TestClient

from _editing_helpers import PARAMS, TOKEN, finish_trial, joined
from editor_helpers import write_study_config
from translucency.cli import main as cli_main
from translucency.editor.server import create_app
from translucency.studies.editing import EVENTS_COLUMNS, export_sessions
from translucency.studies.trials import TRIAL_COLUMNS, read_trials


def test_whole_session_and_export(app_factory, tmp_path):
    app = app_factory()
    with TestClient(app) as c:
        assert c.get("/api/study/state").status_code == 401
        state = joined(c)
        assert state["stage"] == "trial" and state["trial"]["phase"] == "training"
        n = 0
        while state["stage"] != "done":
            state = finish_trial(c, state, rating=1 + n % 7, toggles=n % 3)
            n += 1
        assert n == 10 and state["completed"] == 10
        admin = c.get("/admin", params={"token": TOKEN})
        assert admin.status_code == 200 and "p001" in admin.text
        csv = c.get("/admin/trials.csv", params={"token": TOKEN})
        assert csv.status_code == 200 and csv.text.splitlines()[0] == ",".join(TRIAL_COLUMNS)
    out = tmp_path / "export"
    result = export_sessions(tmp_path / "log.sqlite", out, error=lambda row, cfg: 0.25)
    assert result["n_trials"] == 8 and result["participants"] == 1
    trials = read_trials(out / "trials.csv")  # the analysis' own loader validates it
    assert list(trials.columns[: len(TRIAL_COLUMNS)]) == list(TRIAL_COLUMNS)
    assert (trials["time_s"] > 0).all() and set(trials["task"]) == {"matching"}
    assert sorted(trials["block"].unique()) == [1, 2]
    assert (trials["error"] == 0.25).all()
    assert trials["roughness"].eq(0.2).all() and trials["sigma_t"].eq(12.0).all()
    toggles = [k % 3 for k in range(2, 10)]  # training trials are not in the table
    assert trials["lighting_toggles"].tolist() == toggles
    assert trials["satisfaction"].tolist() == [1 + k % 7 for k in range(2, 10)]
    events = pd.read_csv(out / "events.csv")
    assert list(events.columns) == list(EVENTS_COLUMNS)
    assert Counter(events["type"])["submit"] == 10 and Counter(events["type"])["rate"] == 10
    assert Counter(events["type"])["lighting"] == sum(k % 3 for k in range(10))
    assert json.loads((out / "provenance.json").read_text())["config"]["study"]["name"] == "test-study"


def test_natural_task_has_no_error_and_serves_its_image(tmp_path, synthetic_manifold, fake_renderer):
    from translucency.images import write_png

    write_png(tmp_path / "dragon.png", np.full((12, 12, 3), 0.4, np.float32))
    path = write_study_config(
        tmp_path,
        synthetic_manifold,
        task="natural",
        extra_targets='[[targets]]\nid = "d1"\nimage = "dragon.png"\n'
        '[[targets]]\nid = "d2"\nimage = "dragon.png"\nlighting = "sunset"\n',
    )
    app = create_app(user_study_config=path, db_path=tmp_path / "n.sqlite", admin_token=TOKEN, renderer=fake_renderer)
    with TestClient(app) as c:
        state = joined(c)
        while state["stage"] != "done":
            if state["trial"]["phase"] == "main":
                img = c.get(state["trial"]["target_image"])
                assert img.status_code == 200 and img.headers["content-type"] == "image/png"
            state = finish_trial(c, state)
    export_sessions(tmp_path / "n.sqlite", tmp_path / "out", error=lambda row, cfg: 1.0)
    trials = read_trials(tmp_path / "out" / "trials.csv")
    assert set(trials["task"]) == {"natural"} and trials["error"].isna().all()
    assert sorted(set(trials["lighting"])) == ["envmap", "sunset"]


def test_cli_export_sessions(app_factory, tmp_path, capsys):
    app = app_factory()
    with TestClient(app) as c:
        state = joined(c)
        for _ in range(4):
            state = finish_trial(c, state)
    code = cli_main(
        [
            "study",
            "export-sessions",
            "--db",
            str(tmp_path / "log.sqlite"),
            "--out",
            str(tmp_path / "o"),
            "--no-error",
            "--json",
        ]
    )
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["n_trials"] == 2 and Path(out["trials"]).is_file()
    assert read_trials(out["trials"])["error"].isna().all()
    code = cli_main(["study", "export-sessions", "--db", str(tmp_path / "none.sqlite"), "--out", str(tmp_path / "o2")])
    err = capsys.readouterr().err
    assert code == 1 and err.startswith("translucency: session log") and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o2").exists()


def test_export_feeds_the_fine_tuning_analysis(app_factory, tmp_path, capsys):
    """The editor's own log, exported, gives the share of manifold trials finished without a slider
    move (here: every other manifold trial moves one) through ``analyze user-study --events``."""
    app = app_factory()
    moved = []
    n = 0
    with TestClient(app) as c:
        for _participant in range(2):  # the ANOVA beside it needs two subjects
            c.cookies.clear()  # a new browser: a new participant
            state = joined(c)
            while state["stage"] != "done":
                t = state["trial"]
                if t["phase"] == "main" and t["condition"] == "manifold":
                    n += 1
                    if n % 2:
                        r = c.post(
                            "/api/study/event",
                            json={
                                "seq": t["seq"],
                                "type": "slider",
                                "payload": {"params": PARAMS, "param": "roughness"},
                            },
                        )
                        assert r.status_code == 200, r.text
                        moved.append(t["seq"])
                state = finish_trial(c, state)
    assert n >= 2 and moved
    export_sessions(tmp_path / "log.sqlite", tmp_path / "out")
    code = cli_main(
        [
            "analyze",
            "user-study",
            "--trials",
            str(tmp_path / "out" / "trials.csv"),
            "--no-likert",
            "--events",
            str(tmp_path / "out" / "events.csv"),
            "--json",
        ]
    )
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    overall = [r for r in result["fine_tuning"] if r["task"] == "all"][0]
    assert overall["trials"] == n and overall["without_fine_tuning"] == n - len(moved)
    assert result["paper_share_without_fine_tuning"] == 0.42
    assert result["fine_tuning_condition"] == "manifold"
    # the text says the same (the command's text= function, from the result)
    argv = ["analyze", "user-study", "--trials", str(tmp_path / "out" / "trials.csv"), "--no-likert"]
    assert cli_main([*argv, "--events", str(tmp_path / "out" / "events.csv")]) == 0
    text = capsys.readouterr().out
    assert f"fine-tuning (manifold, all): {n - len(moved)} of {n} trials finished without slider fine-tuning" in text
    assert text.startswith("task: ")
