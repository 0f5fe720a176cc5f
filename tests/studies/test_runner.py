"""The self-hosted 2AFC runner: FastAPI TestClient (consent, one trial at a time, resume, idempotent
answers, rejections, images without traversal, completion code, admin export) and a real Chromium
driven by Playwright (keyboard answers, reload resumes)."""
from __future__ import annotations

import re
import socket
import sqlite3
import threading
import time
import warnings
from pathlib import Path

import pandas as pd
import pytest

from _twoafc_helpers import make_stimulus_set
from translucency.errors import StudyError
from translucency.studies.design import DesignSpec, create_study
from translucency.studies.importer import import_runner_export
from translucency.studies.io import read_study

warnings.filterwarnings("ignore", message=".*httpx.*")
from fastapi.testclient import TestClient  # noqa: E402

from translucency.studies.runner import create_app  # noqa: E402

TOKEN = "secret-admin-token"


@pytest.fixture()
def study_dir(tmp_path):
    stimuli = make_stimulus_set(tmp_path / "set", n_materials=4, lightings=("front", "back"))
    create_study(stimuli, tmp_path / "study", spec=DesignSpec(hit_size=4, controls_per_hit=1, answers_per_triplet=2, seed=3))
    return tmp_path / "study"


@pytest.fixture()
def client(study_dir, tmp_path):
    app = create_app(study_dir, db_path=tmp_path / "runner.sqlite", admin_token=TOKEN)
    return TestClient(app)


def _join(client, pid):
    r = client.post("/consent", data={"participant_id": pid, "consent": "yes"}, follow_redirects=False)
    assert r.status_code == 303
    return r


def _current_trial(client, pid) -> str | None:
    r = client.get("/trial", params={"participant": pid}, follow_redirects=False)
    if r.status_code == 303:
        return None
    return re.search(r'name="trial_id" value="([^"]+)"', r.text).group(1)


def _answer(client, pid, trial_id, choice="a"):
    return client.post("/answer", data={"participant_id": pid, "trial_id": trial_id, "choice": choice, "rt_ms": "321"},
                       follow_redirects=False)


def test_consent_uses_prolific_id_or_generates_one(client):
    r = client.get("/", params={"PROLIFIC_PID": "5f1d2c3b4a5e6f7a8b9c0d1e"})
    assert r.status_code == 200 and 'value="5f1d2c3b4a5e6f7a8b9c0d1e"' in r.text
    r = client.get("/", params={"participant": "alice"})
    assert 'value="alice"' in r.text
    generated = re.search(r'name="participant_id" value="([^"]+)"', client.get("/").text).group(1)
    assert generated.startswith("P") and len(generated) > 6
    assert client.get("/", params={"participant": "<script>"}).status_code == 400
    r = client.post("/consent", data={"participant_id": "bob"})  # box not ticked
    assert r.status_code == 400
    r = _join(client, "bob")
    assert r.headers["location"] == "/instructions?participant=bob"
    assert "Instructions" in client.get(r.headers["location"]).text
    # returning to the link after consent goes straight to the trials
    assert client.get("/", params={"participant": "bob"}, follow_redirects=False).headers["location"].startswith("/trial")


def test_trials_one_at_a_time_resume_and_completion(client, study_dir, tmp_path):
    study = read_study(study_dir)
    _join(client, "carol")
    seen = []
    while (trial := _current_trial(client, "carol")) is not None:
        assert _current_trial(client, "carol") == trial  # a reload shows the same unanswered trial
        seen.append(trial)
        assert _answer(client, "carol", trial, "a" if len(seen) % 2 else "b").status_code == 303
    with sqlite3.connect(tmp_path / "runner.sqlite") as con:
        hit = con.execute("SELECT hit_id FROM participants WHERE participant_id = 'carol'").fetchone()[0]
    assert seen == list(study.hit(hit)["trial_id"])  # the HIT's trials in page order, controls included
    done = client.get("/done", params={"participant": "carol"})
    code = re.search(r'id="completion-code">([^<]+)<', done.text).group(1)
    assert re.fullmatch(r"[0-9A-F]{8}", code)
    assert code in client.get("/done", params={"participant": "carol"}).text  # stable


def test_repeated_post_stores_once_and_rejections(client, tmp_path, study_dir):
    _join(client, "dave")
    _join(client, "erin")
    trial = _current_trial(client, "dave")
    assert _answer(client, "dave", trial, "a").status_code == 303
    r = client.post("/answer", json={"participant_id": "dave", "trial_id": trial, "choice": "b"})
    assert r.status_code == 200 and r.json()["stored"] is False
    export = client.get("/admin/export", params={"token": TOKEN})
    assert export.status_code == 200
    rows = pd.read_csv(pd.io.common.StringIO(export.text))
    assert len(rows) == 1 and rows["choice"].item() == "a"  # the first answer counts
    # other participant's trial, unknown trial, unknown participant, bad choice: 4xx, nothing stored
    with sqlite3.connect(tmp_path / "runner.sqlite") as con:
        hits = dict(con.execute("SELECT participant_id, hit_id FROM participants"))
    assert hits["dave"] != hits["erin"]  # the HITs are handed out evenly
    study = read_study(study_dir)
    foreign = study.hit(hits["erin"])["trial_id"].iloc[0]
    assert _answer(client, "dave", foreign).status_code == 403
    assert _answer(client, "dave", "t_does_not_exist").status_code == 404
    assert _answer(client, "mallory", trial).status_code == 403
    assert _answer(client, "dave", _current_trial(client, "dave"), "c").status_code == 422
    with sqlite3.connect(tmp_path / "runner.sqlite") as con:
        assert con.execute("SELECT COUNT(*) FROM answers").fetchone()[0] == 1
        assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"


def test_images_only_from_the_study_folder(client, study_dir):
    sid = read_study(study_dir).design["reference"].iloc[0]
    r = client.get(f"/images/{sid}.png")
    assert r.status_code == 200 and r.content[:8] == b"\x89PNG\r\n\x1a\n"
    for bad in ("..%2Fstudy.json", "..%2F..%2Fset%2Fm000_front.png", "%2Fetc%2Fpasswd", "design.csv", "missing.png"):
        assert client.get(f"/images/{bad}").status_code == 404
    assert client.get("/static/study.css").status_code == 200
    assert client.get("/static/..%2Frunner.py").status_code == 404
    import translucency.studies.runner as runner_module

    r = client.get("/static/trial.js")
    assert r.content == (Path(runner_module.__file__).with_name("static") / "trial.js").read_bytes()
    assert r.headers["content-type"].startswith("text/javascript")


def test_only_the_designs_images_are_served(study_dir, tmp_path):
    images = study_dir / "images"
    (images / "extra.png").write_bytes((images / next(images.glob("*.png")).name).read_bytes())
    c = TestClient(create_app(study_dir, db_path=tmp_path / "other.sqlite", admin_token=TOKEN))
    assert c.get("/images/extra.png").status_code == 404  # in the folder, but no trial shows it
    sid = read_study(study_dir).design["candidate_b"].iloc[-1]
    assert c.get(f"/images/{sid}.png").content == (images / f"{sid}.png").read_bytes()
    (images / f"{sid}.png").unlink()
    with pytest.raises(StudyError, match=f"lacks 1 image.*{sid}.png"):
        create_app(study_dir, db_path=tmp_path / "third.sqlite", admin_token=TOKEN)


def test_admin_needs_token_and_export_imports(client, study_dir, tmp_path):
    assert client.get("/admin/export").status_code == 401
    assert client.get("/admin/export", params={"token": "wrong"}).status_code == 401
    _join(client, "frank")
    for _ in range(3):
        _answer(client, "frank", _current_trial(client, "frank"))
    r = client.get("/admin/export", headers={"Authorization": f"Bearer {TOKEN}"})
    (tmp_path / "export.csv").write_text(r.text)
    result = import_runner_export(tmp_path / "export.csv", read_study(study_dir))
    assert len(result.responses) == 3 and set(result.responses["participant_id"]) == {"frank"}
    status = client.get("/admin/status", params={"token": TOKEN}).json()
    assert status["participants"] == 1 and status["answers"] == 3
    hit_ids = read_study(study_dir).hit_ids
    assert status["hits"] == len(hit_ids) and list(status["participants_per_hit"]) == hit_ids
    # every HIT empty: the first one in design order goes out first
    assert status["participants_per_hit"] == {h: int(h == hit_ids[0]) for h in hit_ids}
    assert status["completed"] == 0 and status["hits_with_enough_participants"] == 0  # 2 wanted per HIT


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
@pytest.mark.browser
def test_browser_keyboard_and_resume(study_dir, tmp_path, artifacts_dir):
    import uvicorn
    from playwright.sync_api import sync_playwright

    app = create_app(study_dir, db_path=tmp_path / "browser.sqlite", admin_token=TOKEN)
    port = _free_port()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    try:
        deadline = time.time() + 20
        while not server.started:
            assert time.time() < deadline and thread.is_alive(), "uvicorn did not start"
            time.sleep(0.05)
        base = f"http://127.0.0.1:{port}"
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path="/usr/bin/chromium",
                                        args=["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking"])
            try:
                page = browser.new_page()
                external = []
                page.on("request", lambda req: None if req.url.startswith(base) else external.append(req.url))
                page.goto(f"{base}/?PROLIFIC_PID=browser01")
                page.check("#consent-box")
                page.screenshot(path=str(artifacts_dir / "runner_consent.png"))
                page.click("#consent-button")
                page.wait_for_url("**/instructions*")
                page.keyboard.press("Space")
                page.wait_for_selector("#trial-form")
                first = page.get_attribute("#trial-form", "data-trial")
                page.screenshot(path=str(artifacts_dir / "runner_trial.png"))
                answered = []
                for key in ("f", "ArrowRight"):
                    trial = page.get_attribute("#trial-form", "data-trial")
                    page.keyboard.press(key)
                    page.wait_for_function(f"document.querySelector('#trial-form')?.dataset.trial !== '{trial}'")
                    answered.append(trial)
                assert answered[0] == first
                current = page.get_attribute("#trial-form", "data-trial")
                assert "Trial 3 of" in page.inner_text("#progress-text")
                page.reload()
                assert page.get_attribute("#trial-form", "data-trial") == current  # resumes where it left off
                while page.query_selector("#trial-form") is not None:
                    trial = page.get_attribute("#trial-form", "data-trial")
                    page.keyboard.press("j")
                    page.wait_for_function(
                        f"!document.querySelector('#trial-form') || document.querySelector('#trial-form').dataset.trial !== '{trial}'")
                    answered.append(trial)
                code = page.inner_text("#completion-code")
                page.screenshot(path=str(artifacts_dir / "runner_done.png"))
                assert re.fullmatch(r"[0-9A-F]{8}", code)
                assert external == []  # every script, style and image came from the runner
            finally:
                browser.close()
        with sqlite3.connect(tmp_path / "browser.sqlite") as con:
            rows = con.execute("SELECT trial_id, choice, rt_ms FROM answers WHERE participant_id = 'browser01' ORDER BY rowid").fetchall()
        assert [r[0] for r in rows] == answered and len(set(answered)) == len(answered)
        assert [r[1] for r in rows[:2]] == ["a", "b"] and all(r[1] == "b" for r in rows[2:])
        assert all(r[2] is not None and r[2] >= 0 for r in rows)
    finally:
        server.should_exit = True
        thread.join(timeout=10)
    assert not thread.is_alive()


def test_serve_dispatches_to_the_runner(study_dir, tmp_path):
    from translucency._serve_cli import build_app
    from translucency.cli import build_parser

    args = build_parser().parse_args(["serve", "--study", str(study_dir), "--db", str(tmp_path / "s.sqlite")])
    client = TestClient(build_app(args, TOKEN))
    assert client.get("/", params={"participant": "zoe"}).status_code == 200
    assert (tmp_path / "s.sqlite").is_file()


def test_completion_link(study_dir, tmp_path):
    app = create_app(study_dir, db_path=tmp_path / "c.sqlite", admin_token=TOKEN,
                     completion_url="https://app.prolific.com/submissions/complete?cc={code}")
    client = TestClient(app)
    _join(client, "gina")
    while (trial := _current_trial(client, "gina")) is not None:
        _answer(client, "gina", trial)
    page = client.get("/done", params={"participant": "gina"}).text
    code = re.search(r'id="completion-code">([^<]+)<', page).group(1)
    assert f'href="https://app.prolific.com/submissions/complete?cc={code}"' in page
    from translucency.errors import StudyError

    with pytest.raises(StudyError, match="http"):
        create_app(study_dir, db_path=tmp_path / "d.sqlite", admin_token=TOKEN, completion_url="javascript:alert(1)")


def test_abandoned_participants_free_their_hit(study_dir, tmp_path):
    def hits_of(db, *pids):
        with sqlite3.connect(db) as con:
            got = dict(con.execute("SELECT participant_id, hit_id FROM participants"))
        return [got[p] for p in pids]

    patient = TestClient(create_app(study_dir, db_path=tmp_path / "a.sqlite", admin_token=TOKEN))
    _join(patient, "p1")
    _join(patient, "p2")
    first, second = hits_of(tmp_path / "a.sqlite", "p1", "p2")
    assert first != second  # p1 is active: the next participant gets another HIT
    hasty = TestClient(create_app(study_dir, db_path=tmp_path / "b.sqlite", admin_token=TOKEN, abandon_after_s=-60))
    _join(hasty, "q1")
    _join(hasty, "q2")
    assert len(set(hits_of(tmp_path / "b.sqlite", "q1", "q2"))) == 1  # q1 counts as gone: q2 gets the same HIT
