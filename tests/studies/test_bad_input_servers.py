"""Bad requests to every route of the three servers (the 2AFC runner, the editor, the editing study),
in process through FastAPI's TestClient: each is refused with its status code and a one-line
error, and leaves every stored answer, event and input file as it was.

One table per server. A case is (client, method, path, request keywords, status, error fragment).
The clients: ``alice``/``bob``/``me`` hold their own session; ``stranger`` holds none; ``forger``
holds a made-up secret for a participant who exists.
"""

from __future__ import annotations

import hashlib
import sqlite3
import sys
import warnings
from pathlib import Path
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "editor"))  # the editor tests' helpers

from _twoafc_helpers import make_stimulus_set  # noqa: E402
from editor_helpers import fake_render, stop_server, write_study_config, write_synthetic_manifold  # noqa: E402
from translucency._web import MAX_BODY_BYTES  # noqa: E402
from translucency.studies.triplets.design import DesignSpec, create_study  # noqa: E402
from translucency.studies.io import read_study  # noqa: E402

warnings.filterwarnings("ignore", message=".*httpx.*")
from fastapi.testclient import TestClient  # noqa: E402

TOKEN = "admin-token-for-tests"
JSON = {"accept": "application/json"}
BIG = b"x" * (MAX_BODY_BYTES + 1)


def _chunked(data: bytes):
    """A body sent without Content-Length (chunked): the limit must hold while it arrives."""

    def gen():
        for i in range(0, len(data), 8192):
            yield data[i : i + 8192]

    return gen()


def _tree_digest(root: Path, skip: tuple[str, ...] = ()) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file() and not p.name.startswith(skip)
    }


def _db_digest(path: Path) -> dict[str, list]:
    """Every row of every table (read through SQLite: the WAL file's bytes are not the data)."""
    with sqlite3.connect(path) as con:
        tables = [r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type = 'table' ORDER BY name")]
        return {t: con.execute(f"SELECT * FROM {t} ORDER BY 1, 2").fetchall() for t in tables}


def _one_line_error(r, key: str) -> str:
    """The error message of a refused request, checked to be one non-empty line (``detail``: the
    framework's own 404 for a path no route matches)."""
    if r.headers.get("content-type", "").startswith("application/json"):
        body = r.json()
        message = body[key] if key in body else body["detail"]
    else:
        message = r.text
    assert isinstance(message, str) and message.strip(), r.text
    assert "\n" not in message.strip() and "Traceback" not in message, message
    return message


def _resolve_content(kw: dict) -> dict:
    if kw.get("content") == "chunked":  # a generator is used up once: a fresh one per run
        return {**kw, "content": _chunked(BIG)}
    return kw


def _send(clients: dict, case: tuple) -> Any:
    who, method, path, kw, status, fragment = case
    client = clients[who]
    r = client.request(method, path, follow_redirects=False, **kw)
    assert r.status_code == status, (case, r.status_code, r.text[:300])
    return r


# ------------------------------------------------------------------------------------------------
# The 2AFC runner
# ------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def runner(tmp_path_factory):
    """A running study: alice and bob have consented (different HITs), alice answered one trial,
    zed finished and has a completion code."""
    from translucency.studies.triplets.runner import create_app

    root = tmp_path_factory.mktemp("runner")
    stimuli = make_stimulus_set(root / "set", n_materials=4, lightings=("front", "back"))
    create_study(
        stimuli, root / "study", spec=DesignSpec(hit_size=4, controls_per_hit=1, answers_per_triplet=2, seed=3)
    )
    db = root / "runner.sqlite"
    app = create_app(root / "study", db_path=db, admin_token=TOKEN)
    clients = {name: TestClient(app) for name in ("alice", "bob", "zed", "stranger", "forger")}
    for name in ("alice", "bob", "zed"):
        r = clients[name].post("/consent", data={"participant_id": name, "consent": "yes"}, follow_redirects=False)
        assert r.status_code == 303
    with sqlite3.connect(db) as con:
        hits = dict(con.execute("SELECT participant_id, hit_id FROM participants"))
    study = read_study(root / "study")
    assert hits["alice"] != hits["bob"]
    alice_trials = list(study.hit(hits["alice"])["trial_id"])
    for name, trials in (("alice", alice_trials[:1]), ("zed", list(study.hit(hits["zed"])["trial_id"]))):
        for t in trials:
            r = clients[name].post("/answer", json={"participant_id": name, "trial_id": t, "choice": "a", "rt_ms": 500})
            assert r.status_code == 200 and r.json()["stored"], r.text
    done = clients["zed"].get("/done", params={"participant": "zed"})
    code = done.text.split('id="completion-code">')[1].split("<")[0]
    for pid in ("alice", "zed"):
        clients["forger"].cookies.set(f"tl2afc_{pid}", "made-up-secret")
    return {
        "clients": clients,
        "db": db,
        "root": root,
        "code": code,
        "alice_next": alice_trials[1],
        "bob_trial": study.hit(hits["bob"])["trial_id"].iloc[0],
    }


def _answer(pid="alice", trial="@next", choice="a", rt="321", **extra):
    return {"json": {"participant_id": pid, "trial_id": trial, "choice": choice, "rt_ms": rt, **extra}}


CONSENT = {"participant_id": "carl", "consent": "yes"}
RUNNER_CASES = [
    # consent
    (
        "stranger",
        "POST",
        "/consent",
        {"data": {"participant_id": "<bad>", "consent": "yes"}, "headers": JSON},
        400,
        "invalid participant id",
    ),
    (
        "stranger",
        "POST",
        "/consent",
        {"data": {"participant_id": "x" * 65, "consent": "yes"}, "headers": JSON},
        400,
        "invalid participant id",
    ),
    ("stranger", "POST", "/consent", {"data": {"participant_id": "carl"}, "headers": JSON}, 400, "consent box"),
    (
        "stranger",
        "POST",
        "/consent",
        {"data": {"participant_id": "carl", "consent": "no"}, "headers": JSON},
        400,
        "consent box",
    ),
    (
        "stranger",
        "POST",
        "/consent",
        {"data": {"participant_id": "alice", "consent": "yes"}, "headers": JSON},
        403,
        "another browser",
    ),
    (
        "forger",
        "POST",
        "/consent",
        {"data": {"participant_id": "alice", "consent": "yes"}, "headers": JSON},
        403,
        "another browser",
    ),
    (
        "stranger",
        "POST",
        "/consent",
        {"data": {**CONSENT, "hit_id": "h01"}, "headers": JSON},
        422,
        "Unknown field 'hit_id'",
    ),
    (
        "stranger",
        "POST",
        "/consent",
        {
            "content": b"participant_id=carl&participant_id=dan&consent=yes",
            "headers": {**JSON, "content-type": "application/x-www-form-urlencoded"},
        },
        422,
        "more than once",
    ),
    (
        "stranger",
        "POST",
        "/consent",
        {"content": b"x" * (8 << 20), "headers": {**JSON, "content-type": "application/x-www-form-urlencoded"}},
        413,
        "over the limit",
    ),
    (
        "stranger",
        "POST",
        "/consent",
        {"content": "chunked", "headers": {**JSON, "content-type": "application/x-www-form-urlencoded"}},
        413,
        "over the limit",
    ),
    (
        "stranger",
        "POST",
        "/consent",
        {"content": b'{"participant_id": ', "headers": {"content-type": "application/json"}},
        422,
        "not valid JSON",
    ),
    ("stranger", "POST", "/consent", {"json": ["carl", "yes"]}, 422, "JSON object"),
    ("stranger", "POST", "/consent", {"json": {"participant_id": {"$ne": ""}, "consent": "yes"}}, 422, "JSON object"),
    (
        "stranger",
        "POST",
        "/consent",
        {
            "content": b"participant_id=\xff\xfe&consent=yes",
            "headers": {**JSON, "content-type": "application/x-www-form-urlencoded"},
        },
        422,
        "UTF-8",
    ),
    # Prolific ids and the display the consent form records
    (
        "stranger",
        "GET",
        "/?PROLIFIC_PID=carl&STUDY_ID=a%20b",
        {"headers": JSON},
        400,
        "STUDY_ID in this link is not valid",
    ),
    (
        "stranger",
        "GET",
        "/?PROLIFIC_PID=carl&SESSION_ID=%3Cx%3E",
        {"headers": JSON},
        400,
        "SESSION_ID in this link is not valid",
    ),
    (
        "stranger",
        "POST",
        "/consent",
        {"data": {**CONSENT, "session_id": "a/b"}, "headers": JSON},
        400,
        "Invalid session_id",
    ),
    (
        "stranger",
        "POST",
        "/consent",
        {"data": {**CONSENT, "viewport_w": "wide"}, "headers": JSON},
        422,
        "viewport_w='wide' is not a number",
    ),
    ("stranger", "POST", "/consent", {"data": {**CONSENT, "viewport_h": "0"}, "headers": JSON}, 422, "outside"),
    (
        "stranger",
        "POST",
        "/consent",
        {"data": {**CONSENT, "device_pixel_ratio": "nan"}, "headers": JSON},
        422,
        "outside",
    ),
    ("stranger", "POST", "/consent", {"data": {**CONSENT, "screen_w": "1e999"}, "headers": JSON}, 422, "not a number"),
    (
        "stranger",
        "POST",
        "/consent",
        {"data": {**CONSENT, "fullscreen": "maybe"}, "headers": JSON},
        422,
        "true or false",
    ),
    # participant pages without the participant's secret
    ("stranger", "GET", "/?participant=alice", {"headers": JSON}, 403, "another browser"),
    ("stranger", "GET", "/?PROLIFIC_PID=a%20b", {"headers": JSON}, 400, "not valid"),
    ("stranger", "GET", "/instructions?participant=alice", {"headers": JSON}, 403, "no session"),
    ("stranger", "GET", "/trial?participant=alice", {"headers": JSON}, 403, "no session"),
    ("forger", "GET", "/trial?participant=alice", {"headers": JSON}, 403, "no session"),
    ("stranger", "GET", "/done?participant=zed", {"headers": JSON}, 403, "no session"),
    ("forger", "GET", "/done?participant=zed", {"headers": JSON}, 403, "no session"),
    ("bob", "GET", "/done?participant=zed", {"headers": JSON}, 403, "no session"),
    # answers
    ("stranger", "POST", "/answer", _answer(), 403, "does not carry the participant's session"),
    ("forger", "POST", "/answer", _answer(), 403, "does not carry the participant's session"),
    ("bob", "POST", "/answer", _answer(), 403, "does not carry the participant's session"),
    ("alice", "POST", "/answer", _answer(pid="mallory"), 403, "Unknown participant"),
    ("alice", "POST", "/answer", _answer(pid="../alice"), 403, "Unknown participant"),
    ("alice", "POST", "/answer", _answer(pid=""), 403, "Unknown participant"),
    ("alice", "POST", "/answer", _answer(trial="t_nope"), 404, "No trial 't_nope'"),
    ("alice", "POST", "/answer", _answer(trial="@bob"), 403, "another participant's set"),
    ("alice", "POST", "/answer", _answer(choice="c"), 422, "a or b"),
    ("alice", "POST", "/answer", _answer(choice=""), 422, "a or b"),
    ("alice", "POST", "/answer", _answer(choice="A"), 422, "a or b"),
    ("alice", "POST", "/answer", _answer(rt="1e999"), 422, "impossible"),
    ("alice", "POST", "/answer", _answer(rt="-5000"), 422, "impossible"),
    ("alice", "POST", "/answer", _answer(rt=1e12), 422, "impossible"),
    ("alice", "POST", "/answer", _answer(rt="abc"), 422, "not a number"),
    ("alice", "POST", "/answer", _answer(rt="nan"), 422, "not a number"),
    (
        "alice",
        "POST",
        "/answer",
        {
            "content": b'{"participant_id": "alice", "trial_id": "@next", "choice": "a", "rt_ms": 1e999}',
            "headers": {"content-type": "application/json"},
        },
        422,
        "impossible",
    ),
    ("alice", "POST", "/answer", _answer(rt=True), 422, "JSON object of strings and numbers"),
    ("alice", "POST", "/answer", _answer(correct="yes"), 422, "Unknown field 'correct'"),
    (
        "alice",
        "POST",
        "/answer",
        {
            "content": b"participant_id=alice&trial_id=@next&choice=a&choice=b",
            "headers": {**JSON, "content-type": "application/x-www-form-urlencoded"},
        },
        422,
        "more than once",
    ),
    (
        "alice",
        "POST",
        "/answer",
        {"content": BIG, "headers": {"content-type": "application/json"}},
        413,
        "over the limit",
    ),
    (
        "alice",
        "POST",
        "/answer",
        {"content": "chunked", "headers": {"content-type": "application/json"}},
        413,
        "over the limit",
    ),
    (
        "alice",
        "POST",
        "/answer",
        {"content": b"x" * MAX_BODY_BYTES, "headers": {"content-type": "application/json"}},
        422,
        "not valid JSON",
    ),  # exactly at the limit: read, then refused as what it is
    # files
    ("stranger", "GET", "/images/..%2Fdesign.csv", {}, 404, "not found"),
    ("stranger", "GET", "/images/%00.png", {}, 404, "not found"),
    ("stranger", "GET", "/static/..%00/runner.py", {}, 404, "not found"),
    ("stranger", "GET", "/static/..%2Frunner.py", {}, 404, "not found"),
    # admin
    ("stranger", "GET", "/admin/export", {}, 401, "admin token required"),
    ("stranger", "GET", "/admin/export?token=x", {}, 401, "admin token required"),
    ("stranger", "GET", "/admin/export?token=" + TOKEN[:-1], {}, 401, "admin token required"),
    (
        "stranger",
        "GET",
        "/admin/status",
        {"headers": {"authorization": "Bearer wrong-token-here"}},
        401,
        "admin token required",
    ),
    ("stranger", "GET", "/admin/participants?token=x", {}, 401, "admin token required"),
    ("stranger", "GET", "/admin/status", {"headers": {"x-admin-token": TOKEN + "x"}}, 401, "admin token required"),
]


@pytest.mark.parametrize("case", RUNNER_CASES, ids=lambda c: f"{c[0]}-{c[1]}-{c[2][:40]}-{c[4]}")
def test_runner_refuses_bad_requests(runner, case):
    who, method, path, kw, status, fragment = case
    kw = dict(kw)
    if "json" in kw and isinstance(kw["json"], dict) and "trial_id" in kw["json"]:
        alias = {"@next": runner["alice_next"], "@bob": runner["bob_trial"]}
        kw["json"] = {**kw["json"], "trial_id": alias.get(kw["json"]["trial_id"], kw["json"]["trial_id"])}
    if isinstance(kw.get("content"), bytes):
        kw["content"] = kw["content"].replace(b"@next", runner["alice_next"].encode())
    kw = _resolve_content(kw)
    db_before, files_before = _db_digest(runner["db"]), _tree_digest(runner["root"], skip=("runner.sqlite",))
    r = _send(runner["clients"], (who, method, path, kw, status, fragment))
    message = _one_line_error(r, "error")
    assert fragment.lower() in message.lower(), message
    assert runner["code"] not in r.text  # never a completion code in a refusal
    assert "set-cookie" not in r.headers  # and never a new session
    assert _db_digest(runner["db"]) == db_before
    assert _tree_digest(runner["root"], skip=("runner.sqlite",)) == files_before


def test_runner_authenticates_participants(runner):
    """A forged answer for another participant is refused; /done shows the code only to its owner."""
    clients, db = runner["clients"], runner["db"]
    # with the participant's own session, the same answer is stored
    r = clients["alice"].post("/answer", **_answer(trial=runner["alice_next"]))
    assert r.status_code == 200 and r.json()["stored"] is True
    with sqlite3.connect(db) as con:
        assert con.execute("SELECT COUNT(*) FROM answers WHERE participant_id = 'alice'").fetchone()[0] == 2
        secret_hashes = [r[0] for r in con.execute("SELECT secret_sha256 FROM participants")]
    assert all(h and len(h) == 64 for h in secret_hashes)  # stored hashed, one per participant
    own = clients["zed"].get("/done", params={"participant": "zed"})
    assert own.status_code == 200 and runner["code"] in own.text
    for who in ("stranger", "forger", "bob"):
        page = clients[who].get("/done", params={"participant": "zed"})  # the HTML page, no JSON asked
        assert page.status_code == 403 and runner["code"] not in page.text
    # the cookie is HttpOnly, SameSite=Lax and scoped to one participant
    fresh = TestClient(clients["alice"].app)
    r = fresh.post("/consent", data={"participant_id": "hana", "consent": "yes"}, follow_redirects=False)
    cookie = r.headers["set-cookie"]
    assert cookie.startswith("tl2afc_hana=") and "HttpOnly" in cookie and "samesite=lax" in cookie.lower()


# ------------------------------------------------------------------------------------------------
# The editor (serve --manifold)
# ------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def editor(tmp_path_factory):
    from translucency.editor.server import create_app

    manifold = write_synthetic_manifold(tmp_path_factory.mktemp("editor"))
    app = create_app(manifold_dir=manifold, admin_token=TOKEN, renderer=lambda geometry: fake_render, warm_up=False)
    with TestClient(app) as client:
        yield {"clients": {"me": client}, "root": manifold.parent}


PREVIEW = {
    "client": "c-0001",
    "lighting": "front",
    "params": {"roughness": 0.2, "sigma_t": 5.0, "albedo": 0.5, "g": 0.0},
}
EDITOR_CASES = [
    ("me", "GET", "/static/..%00/server.py", {}, 404, "no static file"),
    ("me", "GET", "/static/%00", {}, 404, "no static file"),
    ("me", "GET", "/static/" + "a" * 5000 + ".js", {}, 404, "no static file"),
    ("me", "GET", "/static/..%2fserver.py", {}, 404, "no static file"),
    ("me", "GET", "/api/field.png?lighting=disco&x0=-1&y0=-1&x1=1&y1=1", {}, 422, "lighting='disco'"),
    ("me", "GET", "/api/field.png?lighting=front&x0=nan&y0=-1&x1=1&y1=1", {}, 422, "not finite"),
    ("me", "GET", "/api/field.png?lighting=front&x0=1&y0=-1&x1=-1&y1=1", {}, 422, "x1 > x0"),
    ("me", "GET", "/api/field.png?lighting=front&x0=-1&y0=-1&x1=1&y1=1&cols=1000", {}, 422, "cols=1000"),
    ("me", "GET", "/api/field.png?lighting=front&x0=-1&y0=-1&x1=1&y1=1&px=abc", {}, 422, "not an integer"),
    ("me", "GET", "/api/image.png?lighting=front&x=100&y=0", {}, 422, "outside the manifold's hull"),
    ("me", "GET", "/api/image.png?lighting=front&x=0&y=0&size=0", {}, 422, "size=0"),
    ("me", "GET", "/api/params?x=0", {}, 422, "y=None"),
    ("me", "GET", "/api/params?x=inf&y=0", {}, 422, "not finite"),
    (
        "me",
        "POST",
        "/api/preview",
        {"content": b"not json", "headers": {"content-type": "application/json"}},
        422,
        "JSON object",
    ),
    ("me", "POST", "/api/preview", {"json": [1, 2]}, 422, "JSON object"),
    ("me", "POST", "/api/preview", {"json": {**PREVIEW, "client": "ab"}}, 422, "4..64 characters"),
    ("me", "POST", "/api/preview", {"json": {**PREVIEW, "lighting": "disco"}}, 422, "lighting='disco'"),
    (
        "me",
        "POST",
        "/api/preview",
        {"json": {**PREVIEW, "params": {**PREVIEW["params"], "albedo": 2.0}}},
        422,
        "albedo",
    ),
    (
        "me",
        "POST",
        "/api/preview",
        {"content": BIG, "headers": {"content-type": "application/json"}},
        413,
        "over the limit",
    ),
    (
        "me",
        "POST",
        "/api/preview",
        {"content": "chunked", "headers": {"content-type": "application/json"}},
        413,
        "over the limit",
    ),
    ("me", "GET", "/api/preview.png?client=nobody-here", {}, 404, "no preview requested"),
    ("me", "GET", "/api/preview.png?client=c-0001&after=-1", {}, 422, "after=-1"),
    ("me", "GET", "/api/preview.png?client=c-0001&wait=nan", {}, 422, "not finite"),
    ("me", "GET", "/api/export/exe", {}, 404, "unknown export"),
    ("me", "GET", "/api/export/json?roughness=0.1", {}, 422, "missing parameter"),
    (
        "me",
        "GET",
        "/api/export/blender.py?roughness=0.1&sigma_t=1&albedo=0.5&g=0&object_size=-1",
        {},
        422,
        "object_size",
    ),
    ("me", "POST", "/api/study/join", {"json": {}}, 404, "Not Found"),
]


@pytest.mark.parametrize("case", EDITOR_CASES, ids=lambda c: f"{c[1]}-{c[2][:40]}-{c[4]}")
def test_editor_refuses_bad_requests(editor, case):
    who, method, path, kw, status, fragment = case
    before = _tree_digest(editor["root"])
    r = _send(editor["clients"], (who, method, path, _resolve_content(kw), status, fragment))
    message = _one_line_error(r, "detail")
    assert fragment.lower() in message.lower(), message
    assert _tree_digest(editor["root"]) == before


# ------------------------------------------------------------------------------------------------
# The editing study (serve --user-study), on a manifold with front and back lighting only
# ------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def study(tmp_path_factory):
    from translucency.editor.server import SESSION_COOKIE, create_app

    root = tmp_path_factory.mktemp("editing")
    manifold = write_synthetic_manifold(root / "m", lightings=("front", "back"))
    config = write_study_config(root / "study", manifold, lightings=("front", "back"))
    db = root / "log.sqlite"
    app = create_app(
        user_study_config=config, db_path=db, admin_token=TOKEN, renderer=lambda geometry: fake_render, warm_up=False
    )
    with TestClient(app) as me:
        assert me.post("/api/study/join", json={}).json()["participant_id"] == "p001"
        r = me.post("/api/study/demographics", json={"answers": {"age": 30, "gender": "male"}})
        assert r.status_code == 200 and r.json()["trial"]["condition"] == "manifold", r.text
        assert me.get("/api/study/state").json()["trial"]["seq"] == 0  # shown: its clock has started
        forger = TestClient(app)
        forger.cookies.set(SESSION_COOKIE, "p001.made-up-secret")
        yield {"clients": {"me": me, "stranger": TestClient(app), "forger": forger}, "db": db, "root": root}


EVENT = {"seq": 0, "type": "navigate", "payload": {"x": 0.0, "y": 0.0, "lighting": "front"}}
PARAMS = {"roughness": 0.2, "sigma_t": 12.0, "albedo": 0.7, "g": 0.1}
SUBMIT = {"seq": 0, "params": PARAMS, "x": 0.0, "y": 0.0, "lighting": "front"}
STUDY_CASES = [
    # sessions
    ("stranger", "POST", "/api/study/event", {"json": EVENT}, 401, "no study session"),
    ("forger", "POST", "/api/study/event", {"json": EVENT}, 401, "unknown session"),
    (
        "stranger",
        "POST",
        "/api/study/event",
        {"json": EVENT, "headers": {"x-session": "p001.guess"}},
        401,
        "unknown session",
    ),
    ("stranger", "GET", "/api/study/state", {}, 401, "no study session"),
    ("stranger", "GET", "/api/study/target.png?seq=0", {}, 401, "no study session"),
    (
        "me",
        "POST",
        "/api/study/event",
        {"json": {**EVENT, "participant_id": "p002"}},
        403,
        "not this session's participant",
    ),
    # events
    ("me", "POST", "/api/study/event", {"json": {**EVENT, "seq": "0"}}, 422, "must be an integer"),
    ("me", "POST", "/api/study/event", {"json": {**EVENT, "seq": 99}}, 409, "not the current trial"),
    ("me", "POST", "/api/study/event", {"json": {**EVENT, "type": 5}}, 422, "must be a string"),
    ("me", "POST", "/api/study/event", {"json": {**EVENT, "type": "start"}}, 422, "unknown event type"),
    ("me", "POST", "/api/study/event", {"json": {**EVENT, "type": "teleport"}}, 422, "unknown event type"),
    (
        "me",
        "POST",
        "/api/study/event",
        {"json": {"seq": 0, "type": "lighting", "payload": {"lighting": "side"}}},
        422,
        "no such lighting",
    ),
    (
        "me",
        "POST",
        "/api/study/event",
        {"json": {**EVENT, "payload": {**EVENT["payload"], "lighting": "side"}}},
        422,
        "no such lighting",
    ),
    (
        "me",
        "POST",
        "/api/study/event",
        {"json": {"seq": 0, "type": "lighting", "payload": {"lighting": ["front"]}}},
        422,
        "no such lighting",
    ),
    (
        "me",
        "POST",
        "/api/study/event",
        {"json": {"seq": 0, "type": "lighting", "payload": {}}},
        422,
        "needs the new lighting",
    ),
    ("me", "POST", "/api/study/event", {"json": {**EVENT, "payload": "x=0"}}, 422, "must be an object"),
    (
        "me",
        "POST",
        "/api/study/event",
        {"json": {**EVENT, "payload": {**EVENT["payload"], "color": "red"}}},
        422,
        "unknown field 'color'",
    ),
    (
        "me",
        "POST",
        "/api/study/event",
        {
            "content": b'{"seq": 0, "type": "navigate", "payload": {"x": NaN, "y": 0}}',
            "headers": {"content-type": "application/json"},
        },
        422,
        "must be finite",
    ),
    (
        "me",
        "POST",
        "/api/study/event",
        {"json": {**EVENT, "payload": {"x": 50.0, "y": 0.0}}},
        422,
        "outside the manifold's hull",
    ),
    (
        "me",
        "POST",
        "/api/study/event",
        {"json": {**EVENT, "type": "zoom", "payload": {"zoom": -1.0}}},
        422,
        "must be positive",
    ),
    (
        "me",
        "POST",
        "/api/study/event",
        {"json": {**EVENT, "type": "slider", "payload": {"params": {**PARAMS, "albedo": 2.0}}}},
        422,
        "albedo",
    ),
    ("me", "POST", "/api/study/event", {"json": {**EVENT, "when": 0}}, 422, "unknown field 'when'"),
    ("me", "POST", "/api/study/event", {"json": {**EVENT, "client_event_id": "e" * 100}}, 422, "client_event_id"),
    (
        "me",
        "POST",
        "/api/study/event",
        {"content": b"x" * (8 << 20), "headers": {"content-type": "application/json"}},
        413,
        "over the limit",
    ),
    (
        "me",
        "POST",
        "/api/study/event",
        {"content": "chunked", "headers": {"content-type": "application/json"}},
        413,
        "over the limit",
    ),
    (
        "me",
        "POST",
        "/api/study/event",
        {"content": b"\xff\xfe", "headers": {"content-type": "application/json"}},
        422,
        "JSON object",
    ),
    # submit, rate, demographics, break, join
    ("me", "POST", "/api/study/submit", {"json": {**SUBMIT, "y": None}}, 422, "both x and y"),
    ("me", "POST", "/api/study/submit", {"json": {**SUBMIT, "lighting": "side"}}, 422, "submitted lighting 'side'"),
    ("me", "POST", "/api/study/submit", {"json": {**SUBMIT, "lighting": 3}}, 422, "no such lighting"),
    (
        "me",
        "POST",
        "/api/study/submit",
        {"json": {**SUBMIT, "params": {k: v for k, v in PARAMS.items() if k != "g"}}},
        422,
        "missing ['g']",
    ),
    ("me", "POST", "/api/study/submit", {"json": {**SUBMIT, "x": "0.1"}}, 422, "must be numbers"),
    ("me", "POST", "/api/study/submit", {"json": {**SUBMIT, "x": 50.0}}, 422, "outside the manifold's hull"),
    ("me", "POST", "/api/study/submit", {"json": {**SUBMIT, "seq": 3}}, 409, "not the current trial"),
    ("me", "POST", "/api/study/submit", {"json": {**SUBMIT, "time_s": 1.0}}, 422, "unknown field 'time_s'"),
    ("me", "POST", "/api/study/rate", {"json": {"seq": 0, "satisfaction": 5}}, 409, "not rating"),
    ("me", "POST", "/api/study/rate", {"json": {"seq": 0, "satisfaction": 8}}, 422, "from 1 to 7"),
    ("me", "POST", "/api/study/rate", {"json": {"seq": 0, "satisfaction": "5"}}, 422, "from 1 to 7"),
    (
        "me",
        "POST",
        "/api/study/rate",
        {"json": {"seq": 0, "satisfaction": 5, "comment": "ok"}},
        422,
        "unknown field 'comment'",
    ),
    (
        "me",
        "POST",
        "/api/study/demographics",
        {"json": {"answers": {"age": 31, "gender": "male"}}},
        409,
        "already answered",
    ),
    ("me", "POST", "/api/study/demographics", {"json": {"answers": {"age": 5}}}, 422, "16 to 110"),
    (
        "me",
        "POST",
        "/api/study/demographics",
        {"json": {"answers": {"age": 30, "ssn": "123"}}},
        422,
        "unknown or too long",
    ),
    (
        "me",
        "POST",
        "/api/study/demographics",
        {"json": {"answers": {"age": 30, "gender": "x" * 500}}},
        422,
        "unknown or too long",
    ),
    ("me", "POST", "/api/study/continue", {"json": {"skip": True}}, 422, "unknown field 'skip'"),
    ("me", "POST", "/api/study/join", {"json": {"participant_id": "p009"}}, 422, "join takes no fields"),
    ("stranger", "POST", "/api/study/join", {"content": b"x" * (MAX_BODY_BYTES + 1)}, 413, "over the limit"),
    # targets, previews, navigation images under a lighting the study does not have
    ("me", "GET", "/api/study/target.png?seq=abc", {}, 422, "not an integer"),
    ("me", "GET", "/api/study/target.png?seq=999", {}, 404, "not one of yours"),
    ("me", "POST", "/api/preview", {"json": {**PREVIEW, "lighting": "side"}}, 422, "lighting='side'"),
    ("me", "GET", "/api/field.png?lighting=side&x0=-1&y0=-1&x1=1&y1=1", {}, 422, "lighting='side'"),
    # admin
    ("me", "GET", "/admin", {}, 403, "admin pages need the token"),
    ("me", "GET", "/admin/trials.csv?token=wrong-token-1", {}, 403, "admin pages need the token"),
    ("me", "GET", "/admin/events.csv?token=x", {}, 403, "admin pages need the token"),
    (
        "me",
        "GET",
        "/admin/events.csv",
        {"headers": {"authorization": "Bearer " + TOKEN[:-1]}},
        403,
        "admin pages need the token",
    ),
]


@pytest.mark.parametrize("case", STUDY_CASES, ids=lambda c: f"{c[0]}-{c[1]}-{c[2]}-{c[4]}-{c[5][:20]}")
def test_editing_study_refuses_bad_requests(study, case):
    who, method, path, kw, status, fragment = case
    db_before, files_before = _db_digest(study["db"]), _tree_digest(study["root"], skip=("log.sqlite",))
    r = _send(study["clients"], (who, method, path, _resolve_content(kw), status, fragment))
    message = _one_line_error(r, "detail")
    assert fragment.lower() in message.lower(), message
    assert "set-cookie" not in r.headers
    assert _db_digest(study["db"]) == db_before
    assert _tree_digest(study["root"], skip=("log.sqlite",)) == files_before


def test_the_case_tables_cover_every_route():
    """Every route of the three servers appears in a table (a new route needs its bad cases)."""
    from translucency.editor.server import create_app as editor_app
    from translucency.studies.triplets.runner import create_app as runner_app

    def paths(app) -> set[str]:
        return {r.path.split("{")[0].rstrip("/") or "/" for r in app.routes if hasattr(r, "methods")}

    def covered(cases) -> set[str]:
        return {c[2].split("?")[0] for c in cases}

    def is_covered(route: str, cases) -> bool:
        return any(p == route or (route != "/" and p.startswith(route)) for p in covered(cases))

    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        stimuli = make_stimulus_set(tmp / "set", n_materials=4, lightings=("front", "back"))
        create_study(stimuli, tmp / "study", spec=DesignSpec(hit_size=4, controls_per_hit=1, seed=3))
        runner_routes = paths(runner_app(tmp / "study", db_path=tmp / "r.sqlite", admin_token=TOKEN))
        manifold = write_synthetic_manifold(tmp / "m")
        editor_routes = paths(
            editor_app(manifold_dir=manifold, admin_token=TOKEN, renderer=lambda g: fake_render, warm_up=False)
        )
        config = write_study_config(tmp / "s", manifold)
        study_routes = paths(
            editor_app(
                user_study_config=config,
                db_path=tmp / "l.sqlite",
                admin_token=TOKEN,
                renderer=lambda g: fake_render,
                warm_up=False,
            )
        )
    pages = {"/", "/sliders", "/study", "/api/manifold", "/favicon.ico"}  # take no input: nothing to refuse
    missing = [("runner", r) for r in runner_routes - pages if not is_covered(r, RUNNER_CASES)]
    missing += [("editor", r) for r in editor_routes - pages if not is_covered(r, EDITOR_CASES)]
    missing += [("study", r) for r in study_routes - pages if not is_covered(r, STUDY_CASES + EDITOR_CASES)]
    assert missing == []
    assert len(RUNNER_CASES) + len(EDITOR_CASES) + len(STUDY_CASES) >= 100


# ------------------------------------------------------------------------------------------------
# Behaviour behind the tables
# ------------------------------------------------------------------------------------------------
def test_editing_study_lightings_and_toggles(tmp_path):
    """Only the lightings the study's editor offers are logged; a repeat of the current lighting is
    logged but not counted as a toggle; the resumed state never holds a refused lighting."""
    from translucency.editor.server import create_app

    manifold = write_synthetic_manifold(tmp_path / "m", lightings=("front", "back"))
    config = write_study_config(tmp_path / "study", manifold, lightings=("front", "back"))
    app = create_app(
        user_study_config=config,
        db_path=tmp_path / "log.sqlite",
        admin_token=TOKEN,
        renderer=lambda geometry: fake_render,
        warm_up=False,
    )
    with TestClient(app) as c:
        c.post("/api/study/join", json={})
        state = c.post("/api/study/demographics", json={"answers": {"age": 40}}).json()
        assert state["trial"]["state"]["lighting"] == "front"  # the trial's own lighting
        codes = [
            c.post("/api/study/event", json={"seq": 0, "type": "lighting", "payload": {"lighting": l}}).status_code
            for l in ("front", "back", "back", "side", "front", "front")
        ]
        assert codes == [200, 200, 200, 422, 200, 200]
        trial = c.get("/api/study/state").json()["trial"]
        assert trial["lighting_toggles"] == 2  # front->back and back->front; the repeats and 'side' do not count
        assert trial["state"]["lighting"] == "front"
        r = c.post("/api/study/submit", json={**SUBMIT, "lighting": "side"})
        assert r.status_code == 422 and "side" in r.json()["detail"]
    with sqlite3.connect(tmp_path / "log.sqlite") as con:
        logged = [r[0] for r in con.execute("SELECT payload FROM events WHERE type = 'lighting' ORDER BY event_id")]
        assert len(logged) == 5 and not any("side" in p for p in logged)
        assert con.execute("SELECT COUNT(*) FROM events WHERE type = 'submit'").fetchone()[0] == 0


def test_a_refused_event_does_not_start_the_trial_clock(tmp_path):
    from translucency.editor.server import create_app

    manifold = write_synthetic_manifold(tmp_path / "m")
    config = write_study_config(tmp_path / "study", manifold)
    app = create_app(
        user_study_config=config,
        db_path=tmp_path / "log.sqlite",
        admin_token=TOKEN,
        renderer=lambda geometry: fake_render,
        warm_up=False,
    )
    with TestClient(app) as c:
        c.post("/api/study/join", json={})
        c.post("/api/study/demographics", json={"answers": {"age": 40}})  # the state it returns starts trial 0
        with sqlite3.connect(tmp_path / "log.sqlite") as con:
            con.execute("UPDATE trials SET started_at = NULL")  # as if the page had not been shown yet
            con.execute("DELETE FROM events")
        r = c.post("/api/study/event", json={"seq": 0, "type": "zoom", "payload": {"zoom": -2.0}})
        assert r.status_code == 422
        with sqlite3.connect(tmp_path / "log.sqlite") as con:
            assert con.execute("SELECT COUNT(*) FROM events").fetchone()[0] == 0
            assert con.execute("SELECT started_at FROM trials WHERE seq = 0").fetchone()[0] is None


@pytest.mark.parametrize("token", ["x", "short12", "has space!", "é" * 10, ""])
def test_one_admin_token_rule_for_every_server(token, tmp_path):
    from translucency.editor.server import create_app as editor_app
    from translucency.errors import TranslucencyError
    from translucency.studies.triplets.runner import create_app as runner_app

    stimuli = make_stimulus_set(tmp_path / "set", n_materials=4, lightings=("front", "back"))
    create_study(stimuli, tmp_path / "study", spec=DesignSpec(hit_size=4, controls_per_hit=1, seed=3))
    manifold = write_synthetic_manifold(tmp_path / "m")
    with pytest.raises(TranslucencyError, match="admin token must"):
        runner_app(tmp_path / "study", db_path=tmp_path / "r.sqlite", admin_token=token)
    with pytest.raises(TranslucencyError, match="admin token must"):
        editor_app(manifold_dir=manifold, admin_token=token, renderer=lambda g: fake_render, warm_up=False)
    assert not (tmp_path / "r.sqlite").exists()  # refused before the database is made
    runner_app(tmp_path / "study", db_path=tmp_path / "r.sqlite", admin_token="eight-ch")  # 8 characters: fine


def test_runner_export_import_refuses_impossible_response_times(runner, tmp_path):
    from translucency.errors import StudyError
    from translucency.studies.triplets.importer import import_runner_export

    export = runner["clients"]["alice"].get("/admin/export", params={"token": TOKEN}).text
    study = read_study(runner["root"] / "study")
    good = tmp_path / "good.csv"
    good.write_text(export)
    assert import_runner_export(good, study).responses["rt_ms"].eq(500).any()
    header, first, *rest = export.splitlines()
    column = header.split(",").index("rt_ms")
    for bad in ("1e999", "-5000", "inf", "nan", "soon", "86400001"):
        cells = first.split(",")
        cells[column] = bad
        path = tmp_path / "bad.csv"
        path.write_text("\n".join([header, ",".join(cells), *rest]) + "\n")
        with pytest.raises(StudyError, match=rf"bad.csv row 1: rt_ms '{bad}' is not a possible response time"):
            import_runner_export(path, study)
    cells = first.split(",")
    cells[column] = ""  # not recorded (answered without JavaScript): kept as missing
    path.write_text("\n".join([header, ",".join(cells), *rest]) + "\n")
    assert import_runner_export(path, study).responses["rt_ms"].isna().sum() == 1


# ------------------------------------------------------------------------------------------------
# translucency serve: bad ports, hosts, tokens and databases are one line, exit 1, nothing created
# ------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def serve_study(tmp_path_factory):
    root = tmp_path_factory.mktemp("serve")
    stimuli = make_stimulus_set(root / "set", n_materials=4, lightings=("front", "back"))
    create_study(stimuli, root / "study", spec=DesignSpec(hit_size=4, controls_per_hit=1, seed=3))
    (root / "notes.txt").write_text("not a database\n")
    return root


@pytest.fixture(scope="module")
def busy_port():
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen()
        yield sock.getsockname()[1]


SERVE_CASES = [
    (["--port", "70000"], "--port 70000 is not a TCP port"),
    (["--port", "-1"], "--port -1 is not a TCP port"),
    (["--port", "@busy"], "is in use by another program"),
    (["--host", "no-such-host.invalid", "--port", "0"], "--host 'no-such-host.invalid'"),
    (["--host", "192.0.2.1", "--port", "0"], "cannot listen on 192.0.2.1:0"),  # TEST-NET: not this machine's
    (["--token", "x"], "--token: the admin token must have at least 8 characters"),
    (["--port", "0", "--db", "@notes"], "notes.txt cannot be the runner's database"),
    (["--port", "0", "--db", "@dir"], "cannot be the runner's database"),
]


@pytest.mark.parametrize("extra, message", SERVE_CASES, ids=[" ".join(c[0]) for c in SERVE_CASES])
def test_serve_bad_arguments_are_one_line(serve_study, busy_port, extra, message, capsys):
    from translucency.cli import main

    alias = {"@busy": str(busy_port), "@notes": str(serve_study / "notes.txt"), "@dir": str(serve_study / "set")}
    argv = ["serve", "--study", str(serve_study / "study"), *(alias.get(a, a) for a in extra)]
    before = _tree_digest(serve_study)
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("translucency: ") and message in err, err
    assert "serving on" not in err
    assert _tree_digest(serve_study) == before  # no responses.sqlite, the text file untouched


# Options one mode reads, given with another mode (they were ignored without a word; issue 24).
MODE_CASES = [
    (
        ["--manifold", "@set", "--completion-code", "C0DE1234"],
        "--completion-code is read only with --study; --manifold would ignore it",
    ),
    (["--manifold", "@set", "--image-display", "native"], "--image-display is read only with --study"),
    (
        ["--user-study", "@notes", "--completion-url", "https://x/{code}"],
        "--completion-url is read only with --study; --user-study",
    ),
    (["--user-study", "@notes", "--completion-code", "C0DE1234"], "--completion-code is read only with --study"),
    (
        ["--study", "@study", "--preview-size", "64"],
        "--preview-size is read only with --manifold or --user-study; --study",
    ),
    (["--study", "@study", "--workers", "2"], "--workers is read only with --manifold or --user-study; --study"),
]


@pytest.mark.parametrize("argv, message", MODE_CASES, ids=[" ".join(c[0][::2]) for c in MODE_CASES])
def test_serve_options_of_another_mode_are_refused(serve_study, argv, message, capsys):
    from translucency.cli import main

    alias = {
        "@set": str(serve_study / "set"),
        "@notes": str(serve_study / "notes.txt"),
        "@study": str(serve_study / "study"),
    }
    before = _tree_digest(serve_study)
    assert main(["serve", "--port", "0", *(alias.get(a, a) for a in argv)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("translucency: ") and message in err, err
    assert _tree_digest(serve_study) == before


def test_the_served_socket_takes_connections_before_the_server_accepts():
    """A client who connects as soon as "serving on" is printed is queued, not refused: the socket
    listens before uvicorn's start-up (a refused connection once failed CI here)."""
    import socket

    from translucency.cli.serve import listen_socket

    sock = listen_socket("127.0.0.1", 0)
    try:
        with socket.create_connection(sock.getsockname(), timeout=5):
            pass
    finally:
        sock.close()


@pytest.mark.slow
def test_real_runner_on_any_port_with_limit_and_a_second_server_refused(serve_study, tmp_path):
    """The command itself (uvicorn on the socket it bound): --port 0 serves on the port it prints,
    a chunked 8 MiB consent form is a 413, and a second server on that port is one line, exit 1,
    with no "serving on" and no database."""
    import re
    import subprocess

    import httpx

    exe = Path(sys.executable).with_name("translucency")
    db = tmp_path / "r.sqlite"
    proc = subprocess.Popen(
        [str(exe), "serve", "--study", str(serve_study / "study"), "--port", "0", "--db", str(db)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = proc.stderr.readline()
        port = int(re.search(r"serving on http://127\.0\.0\.1:(\d+)/", line).group(1))
        base = f"http://127.0.0.1:{port}"
        assert httpx.get(base + "/", params={"participant": "ann"}, timeout=10).status_code == 200
        r = httpx.post(
            base + "/consent",
            content=_chunked(b"a" * (8 << 20)),
            timeout=30,
            headers={"content-type": "application/x-www-form-urlencoded", "accept": "application/json"},
        )
        assert r.status_code == 413 and "over the limit" in r.json()["error"]
        second = subprocess.run(
            [
                str(exe),
                "serve",
                "--study",
                str(serve_study / "study"),
                "--port",
                str(port),
                "--db",
                str(tmp_path / "second.sqlite"),
            ],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert second.returncode == 1 and second.stderr.count("\n") == 1, second.stderr
        assert "in use" in second.stderr and "serving on" not in second.stderr
        assert not (tmp_path / "second.sqlite").exists()
    finally:
        stop_server(proc)
    with sqlite3.connect(db) as con:
        assert con.execute("SELECT COUNT(*) FROM participants").fetchone()[0] == 0
