"""The self-hosted 2AFC study runner: FastAPI + SQLite (``translucency serve --study STUDY``).

Flow for a participant: ``/`` (consent; the id comes from ``PROLIFIC_PID`` or ``participant`` in
the link, else one is generated; Prolific's ``STUDY_ID`` and ``SESSION_ID`` are kept with it) -> ``/instructions`` -> ``/trial`` (one trial at a time, keyboard
or click) -> ``/done`` (completion code). On consent the participant is given the HIT (the
design's page of trials, controls included) with the fewest participants so far, so each HIT
collects ``answers_per_triplet`` participants before any gets more. Participants who stop without
finishing stop counting after ``abandon_after_s`` without an answer, so their HIT is handed out again.

Storage: one SQLite file in WAL mode, kept by :class:`~translucency.studies.triplets.runner_sessions.RunnerSessions`
(on :class:`~translucency.studies.session_store.SessionStore`; the routes hold no SQL). Each answer is one ``INSERT`` committed before the response
goes back; ``UNIQUE(participant_id, trial_id)`` makes a repeated POST (double click, resubmitted
form, retry after a lost connection) store the answer once (the first one counts). ``/trial``
always shows the first unanswered trial, so a reload resumes.

Participants are authenticated: consent issues a random secret in an HttpOnly cookie
(``tl2afc_<participant id>``, SameSite=Lax; only its SHA-256 is stored), and every participant page,
answer and ``/done`` checks it. Knowing a participant id alone lets nobody answer for them or see
their completion code; a second consent for an id that has started is refused, so an id cannot be
taken over either. (A participant who has started can continue only in the browser where they gave
consent.)

Rejected without storing anything: an unknown participant (403), a request without that
participant's secret (403), a trial that does not exist (404), a trial of another participant's
HIT (403), a choice other than a/b, a response time that is not a number from 0 to a day, an unknown
or repeated form field (422), a body over :data:`~translucency._web.MAX_BODY_BYTES` (413).
Images are served only from the study's ``images/`` folder and only those the design shows, looked up by
file name in a table built at start (no path traversal);
scripts and styles are served locally from the package (nothing is loaded from elsewhere).

Completion: by default each participant gets a random code (MTurk-style). With
``completion_code`` (``serve --completion-code``, the Prolific study's one code) every participant
gets that code, and the done page shows it and sends the browser on to Prolific's completion URL
(``completion_url``, default :data:`PROLIFIC_COMPLETION_URL`) by itself.

Display: the consent form records the participant's viewport, ``devicePixelRatio``, screen size,
full-screen state (and the ``User-Agent`` header). A trial shows its images once all three have
decoded, and the response-time clock starts on the frame they are painted; the next trial's images
are preloaded. Images are scaled by a whole number with ``image-rendering: pixelated`` (or shown
at native size, ``image_display="native"``), never smoothed; a window too small for both
candidates at native size gets a message instead of the trial.

jsPsych: ``POST /jspsych`` takes one participant's data from the jsPsych export
(``study export --format jspsych --save url RUNNER/jspsych``, hosted anywhere: the route answers
CORS), checks them as ``study import --format jspsych`` checks a file, and stores the participant
(HIT, display, completion code) and their answers as if answered here, so the exports below hold
them. An id that has consented or been stored before is refused (409).

Admin (``?token=``, ``Authorization: Bearer`` or ``X-Admin-Token``; at least 8 characters): ``/admin/export`` (the responses CSV of
DESIGN.md plus ``hit_id, answered_at, study_id, session_id``), ``/admin/participants`` (one row per
participant: ids, HIT, times, completion code and the recorded display) and ``/admin/status``.
"""

from __future__ import annotations

import io
import json
import math
import secrets
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import quote, urlencode

import jinja2
import pandas as pd

# at module level: handler annotations are resolved from module globals
from fastapi import APIRouter, FastAPI, Request
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, PlainTextResponse, RedirectResponse, Response

from ..._web import BodyLimit, admin_token_matches, admin_token_problem
from ...errors import StudyError
from .design import IMAGE_DISPLAYS  # one list: the study's setting (study.json) and serve's override
from ..io import Study, read_study
from .runner_forms import BadForm, client_values, form_data, rt_ms, wants_json
from .runner_sessions import (
    CLIENT_FIELDS,
    COMPLETION_CODE_PATTERN,
    PARTICIPANT_COLUMNS,
    PARTICIPANT_ID_PATTERN,
    PROLIFIC_COMPLETION_URL,
    Participant,
    RunnerSessions,
    completion_link,
    export_participants,
    export_responses,
)

__all__ = [
    "create_app",
    "PARTICIPANT_ID_PATTERN",
    "PROLIFIC_COMPLETION_URL",
    "PARTICIPANT_COLUMNS",
    "IMAGE_DISPLAYS",
    "export_responses",
    "export_participants",
]

_STATIC = Path(__file__).with_name("static")
_STATIC_FILES = {
    "study.css": "text/css",
    "stage.js": "text/javascript",
    "trial.js": "text/javascript",
    "instructions.js": "text/javascript",
    "consent.js": "text/javascript",
    "favicon.svg": "image/svg+xml",
}

#: The cookie that carries a participant's secret; one per participant id, so that several
#: participants in one browser (a lab machine) do not log each other out.
SECRET_COOKIE_PREFIX = "tl2afc_"
_SECRET_MAX_AGE_S = 7 * 86400


class _Reply(Exception):
    """A page answers with ``response`` instead (raised by :meth:`_Runner.progress`)."""

    def __init__(self, response: Response) -> None:
        super().__init__(response.status_code)
        self.response = response


def _to(path: str, participant: str) -> RedirectResponse:
    return RedirectResponse(f"{path}?{urlencode({'participant': participant})}", status_code=303)


@dataclass(frozen=True)
class _Runner:
    """What the routes share: the study, its sessions, the files served and the checked settings."""

    study: Study
    sessions: RunnerSessions
    trials_by_hit: dict[str, pd.DataFrame]
    trial_hit: dict[str, str]
    #: The only images served: the design's, checked once at start, so a request is a dict
    #: look-up (no path from the URL ever reaches the file system).
    image_files: dict[str, Path]
    static_files: dict[str, bytes]
    admin_token: str
    completion_url: str | None
    completion_code: str | None
    image_display: str
    templates: jinja2.Environment

    @property
    def n_trials(self) -> int:
        return int(max(len(t) for t in self.trials_by_hit.values()))

    def page(self, name: str, status_code: int = 200, **context: Any) -> HTMLResponse:
        context.setdefault("title", "Material similarity study")
        return HTMLResponse(self.templates.get_template(name).render(**context), status_code=status_code)

    def refuse(self, status_code: int, message: str, request: Request) -> Response:
        """The one-line refusal: JSON ``{"error": ...}`` to a JSON client, else the message page."""
        if wants_json(request):
            return JSONResponse({"error": message}, status_code=status_code)
        return self.page("runner_message.html", status_code, title="Cannot continue", message=message)

    def not_yours(self, request: Request) -> Response:
        return self.refuse(
            403,
            "This browser has no session for that participant: continue in the browser where you gave consent.",
            request,
        )

    def taken(self, request: Request) -> Response:
        return self.refuse(
            403, "This participant id has already started the study in another browser: continue there.", request
        )

    @staticmethod
    def holds_secret(request: Request, participant: Participant) -> bool:
        """Whether the request carries the secret issued to ``participant`` at consent."""
        return participant.holds(request.cookies.get(SECRET_COOKIE_PREFIX + participant.participant_id, ""))

    def consented(self, request: Request, pid: str) -> Participant:
        """The participant, for the browser that holds their session; else :class:`_Reply` with
        the response to send: to the start page for an unknown participant, :meth:`not_yours` for
        another browser."""
        person = self.sessions.participant(pid)
        if person is None:
            raise _Reply(RedirectResponse("/", status_code=303))
        if not self.holds_secret(request, person):
            raise _Reply(self.not_yours(request))
        return person

    def progress(self, request: Request, pid: str) -> tuple[Participant, pd.DataFrame, set[str]]:
        """(participant, their HIT's trials, answered trial ids), as :meth:`consented`."""
        person = self.consented(request, pid)
        return person, self.trials_by_hit[person.hit_id], self.sessions.answered(pid)


def _runner(
    study_dir: Path,
    db_path: Path,
    admin_token: str,
    completion_url: str | None,
    completion_code: str | None,
    image_display: str | None,
    abandon_after_s: float,
) -> _Runner:
    """create_app's arguments checked, the study read and its database opened."""
    problem = admin_token_problem(admin_token)
    if problem:
        raise StudyError(problem)
    completion_url = completion_link(completion_url, completion_code)
    study = read_study(study_dir)
    if image_display is None:
        image_display = study.config.get("image_display", "pixelated")
    if image_display not in IMAGE_DISPLAYS:
        raise StudyError(f"image display {image_display!r} is unknown: use {' or '.join(IMAGE_DISPLAYS)}")
    images_dir = study.images_dir.resolve()
    image_files = {
        f"{s}.png": images_dir / f"{s}.png"
        for s in pd.unique(study.design[["reference", "candidate_a", "candidate_b"]].to_numpy().ravel())
    }
    missing = [name for name, path in image_files.items() if not path.is_file()]
    if missing:
        raise StudyError(
            f"{images_dir} lacks {len(missing)} image(s), e.g. {missing[0]}; re-run 'translucency study design'"
        )
    templates = jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(Path(__file__).with_name("templates"))),
        autoescape=jinja2.select_autoescape(["html"]),
        auto_reload=False,  # package templates do not change while serving: no stat per page
    )
    return _Runner(
        study=study,
        sessions=RunnerSessions(Path(db_path), study.hit_ids, abandon_after_s=abandon_after_s),
        trials_by_hit={h: study.hit(h) for h in study.hit_ids},
        trial_hit=dict(zip(study.design["trial_id"], study.design["hit_id"])),
        image_files=image_files,
        static_files={name: (_STATIC / name).read_bytes() for name in _STATIC_FILES},  # a few kB, read once
        admin_token=admin_token,
        completion_url=completion_url,
        completion_code=completion_code,
        image_display=image_display,
        templates=templates,
    )


def create_app(
    study_dir: Path,
    *,
    db_path: Path,
    admin_token: str,
    completion_url: str | None = None,
    completion_code: str | None = None,
    image_display: str | None = None,
    abandon_after_s: float = 1800.0,
) -> FastAPI:
    """The FastAPI app running ``study_dir`` for participants (see the module docstring).

    Parameters
    ----------
    study_dir : Path
        A study folder (``translucency study design``).
    db_path : Path
        The SQLite file (created; WAL mode).
    admin_token : str
        Needed for ``/admin/*``.
    completion_url : str, optional
        Where the done page sends participants back to, with ``{code}`` replaced by their
        completion code (e.g. ``https://app.prolific.com/submissions/complete?cc={code}``). With
        ``completion_code`` it defaults to :data:`PROLIFIC_COMPLETION_URL`.
    completion_code : str, optional
        The study's one completion code (Prolific's): every participant is shown it and the done
        page redirects to ``completion_url`` by itself. Without it each participant gets a random
        code of their own (MTurk-style) and the done page only links to ``completion_url``.
    image_display : {"pixelated", "native"}, optional
        Images scaled by the largest whole number that fits, without smoothing, or shown at their
        pixel size. Default: the study's setting (``study.json``'s ``image_display``, written by
        ``study design --image-display``; ``"pixelated"`` for a study designed without one).
    abandon_after_s : float, default=1800
        A participant who has not finished and has not answered for this long stops counting
        towards their HIT's quota, so the HIT is handed to someone else (their answers are kept).

    Raises
    ------
    StudyError
        An admin token under 8 characters, a study whose images are missing, or a ``db_path``
        that is not (and cannot become) the runner's SQLite database.
    """
    runner = _runner(
        Path(study_dir), Path(db_path), admin_token, completion_url, completion_code, image_display, abandon_after_s
    )
    app = FastAPI(title="translucency 2AFC study", docs_url=None, redoc_url=None, openapi_url=None)
    app.add_middleware(BodyLimit, error_key="error")

    async def bad_form(request: Request, exc: Exception) -> Response:
        return runner.refuse(422, str(exc), request)

    async def reply(request: Request, exc: Exception) -> Response:
        return exc.response  # type: ignore[attr-defined]

    app.add_exception_handler(BadForm, bad_form)
    app.add_exception_handler(_Reply, reply)
    for routes in (_consent_routes, _trial_routes, _file_routes, _admin_routes, _jspsych_routes):
        app.include_router(routes(runner))
    return app


def _consent_routes(r: _Runner) -> APIRouter:
    """``/`` (the consent page; a returning participant goes on) and ``POST /consent`` (joining)."""
    router = APIRouter()

    @router.get("/", response_class=HTMLResponse)
    def consent(request: Request):
        pid = request.query_params.get("PROLIFIC_PID") or request.query_params.get("participant") or ""
        if pid and not PARTICIPANT_ID_PATTERN.match(pid):
            return r.refuse(400, "The participant id in this link is not valid (letters, digits, . _ - only).", request)
        prolific = {
            "study_id": request.query_params.get("STUDY_ID", ""),
            "session_id": request.query_params.get("SESSION_ID", ""),
        }
        for key, value in prolific.items():
            if value and not PARTICIPANT_ID_PATTERN.match(value):
                return r.refuse(
                    400, f"The {key.upper()} in this link is not valid (letters, digits, . _ - only).", request
                )
        if pid:
            person = r.sessions.participant(pid)
            if person is not None:
                return _to("/trial", pid) if r.holds_secret(request, person) else r.taken(request)
        else:
            pid = "P" + secrets.token_hex(6)
        return r.page(
            "runner_consent.html",
            participant_id=pid,
            n_trials=r.n_trials,
            minutes=max(1, round(r.n_trials * 4 / 60)),
            **prolific,
        )

    @router.post("/consent")
    async def give_consent(request: Request):
        data = await form_data(request, "/consent")
        pid = data.get("participant_id", "")
        if not PARTICIPANT_ID_PATTERN.match(pid):
            return r.refuse(400, "Missing or invalid participant id.", request)
        if data.get("consent") != "yes":
            return r.refuse(400, "Please tick the consent box to take part.", request)
        prolific = {k: data.get(k, "") for k in ("study_id", "session_id")}
        for key, value in prolific.items():
            if value and not PARTICIPANT_ID_PATTERN.match(value):
                return r.refuse(400, f"Invalid {key} (letters, digits, . _ - only).", request)
        try:
            client = client_values(data)
        except ValueError as exc:
            return r.refuse(422, str(exc), request)
        client["user_agent"] = request.headers.get("user-agent", "")[:512]
        person, secret = r.sessions.join(pid, {**{k: v or None for k, v in prolific.items()}, **client})
        if secret is None and not r.holds_secret(request, person):
            # A repeated consent from the participant's own browser is harmless; from anyone else it
            # would take the id over.
            return r.taken(request)
        resp = _to("/instructions", pid)
        if secret is not None:
            resp.set_cookie(
                SECRET_COOKIE_PREFIX + pid,
                secret,
                max_age=_SECRET_MAX_AGE_S,
                path="/",
                httponly=True,
                samesite="lax",
                secure=request.url.scheme == "https",
            )
        return resp

    return router


def _trial_routes(r: _Runner) -> APIRouter:
    """A consented participant's pages: instructions, one trial at a time, answers, the done page."""
    router = APIRouter()

    @router.get("/instructions", response_class=HTMLResponse)
    def instructions(request: Request, participant: str = ""):
        r.consented(request, participant)
        return r.page("runner_instructions.html", participant_id=participant)

    @router.get("/trial", response_class=HTMLResponse)
    def trial(request: Request, participant: str = ""):
        person, trials, done = r.progress(request, participant)
        remaining = trials[~trials["trial_id"].isin(done)]
        if remaining.empty:
            return _to("/done", participant)
        t = remaining.iloc[0]
        upcoming = remaining.iloc[1:2]  # the next trial's images, preloaded while this one is answered
        preload = [f"{s}.png" for s in upcoming[["reference", "candidate_a", "candidate_b"]].to_numpy().ravel()]
        return r.page(
            "runner_trial.html",
            participant_id=participant,
            trial_id=t["trial_id"],
            reference=t["reference"],
            candidate_a=t["candidate_a"],
            candidate_b=t["candidate_b"],
            done=len(trials) - len(remaining),
            total=len(trials),
            preload=preload,
            image_display=r.image_display,
        )

    @router.post("/answer")
    async def answer(request: Request):
        data = await form_data(request, "/answer")
        pid, trial_id, choice = data.get("participant_id", ""), data.get("trial_id", ""), data.get("choice", "")
        person = r.sessions.participant(pid)
        if person is None:
            return r.refuse(403, "Unknown participant: start from the study link.", request)
        if not r.holds_secret(request, person):
            return r.refuse(
                403,
                "This request does not carry the participant's session: answer from the browser "
                "where consent was given.",
                request,
            )
        if trial_id not in r.trial_hit:
            return r.refuse(404, f"No trial {trial_id[:80]!r} in this study.", request)
        if r.trial_hit[trial_id] != person.hit_id:
            return r.refuse(403, "That trial belongs to another participant's set.", request)
        if choice not in ("a", "b"):
            return r.refuse(422, "The answer must be a or b.", request)
        try:
            rt = rt_ms(data.get("rt_ms", "").strip())
        except ValueError as exc:
            return r.refuse(422, str(exc), request)
        stored = r.sessions.record_answer(pid, trial_id, choice, None if math.isnan(rt) else rt)
        next_url = f"/trial?{urlencode({'participant': pid})}"
        if wants_json(request):
            return JSONResponse({"stored": stored, "next": next_url})
        return RedirectResponse(next_url, status_code=303)

    @router.get("/done", response_class=HTMLResponse)
    def finished(request: Request, participant: str = ""):
        person, trials, done = r.progress(request, participant)
        if len(done & set(trials["trial_id"])) < len(trials):
            return _to("/trial", participant)
        code = person.completion_code
        if code is None:
            code = r.sessions.complete(participant, r.completion_code or secrets.token_hex(4).upper())
        back = r.completion_url.replace("{code}", quote(code, safe="")) if r.completion_url else None
        return r.page(
            "runner_done.html",
            code=code,
            total=len(trials),
            completion_link=back,
            redirect=back if r.completion_code else None,
        )

    return router


def _file_routes(r: _Runner) -> APIRouter:
    """The design's images and the package's scripts, styles and icon (nothing else from disk)."""
    router = APIRouter()

    @router.get("/images/{name}")
    def image(name: str):
        path = r.image_files.get(name)
        if path is None:
            return PlainTextResponse("not found", status_code=404)
        # cacheable: the next trial's images are fetched ahead and must still be there after the
        # page changes (a study's images do not change while it runs)
        return FileResponse(path, media_type="image/png", headers={"Cache-Control": "private, max-age=86400"})

    @router.get("/favicon.ico")
    def favicon():  # browsers ask for it whatever the page links; answer with the page's icon
        return Response(r.static_files["favicon.svg"], media_type="image/svg+xml")

    @router.get("/static/{name}")
    def static(name: str):
        if name not in r.static_files:
            return PlainTextResponse("not found", status_code=404)
        return Response(r.static_files[name], media_type=_STATIC_FILES[name])

    return router


#: The jsPsych export is hosted elsewhere (JATOS, a lab's server): its POST comes from another origin.
_CORS = {
    "Access-Control-Allow-Origin": "*",
    "Access-Control-Allow-Methods": "POST, OPTIONS",
    "Access-Control-Allow-Headers": "Content-Type",
}


def _jspsych_routes(r: _Runner) -> APIRouter:
    """``POST /jspsych``: one participant's data from the jsPsych export (``--save url
    RUNNER/jspsych``), checked as ``study import --format jspsych`` checks a file and stored as
    if answered here; refused with ``{"error": ...}`` (422, or 409 for an id already stored)."""
    from .jspsych_import import answers_of_rows

    router = APIRouter()

    @router.options("/jspsych")
    def preflight():
        return Response(status_code=204, headers=_CORS)

    @router.post("/jspsych")
    async def jspsych_data(request: Request):
        def refuse(status: int, message: str) -> JSONResponse:
            return JSONResponse({"error": message}, status_code=status, headers=_CORS)

        try:
            rows = json.loads((await request.body()).decode("utf-8"))
        except (UnicodeDecodeError, ValueError):
            return refuse(422, "The body is not JSON: POST the jsPsych data array (jsPsych.data.get().json()).")
        if not isinstance(rows, list):
            return refuse(422, "The body must be the jsPsych data array of one participant.")
        try:
            data = answers_of_rows([("POST /jspsych", rows)], r.study)
        except StudyError as exc:
            return refuse(422, str(exc))
        if len(data.participants) != 1:
            return refuse(422, f"The data hold {len(data.participants)} participants: POST one participant's data.")
        # missing values as '' and booleans as the consent form sends them, for the same checks
        person = {k: "" if v is None or v is pd.NA or v != v else v for k, v in data.participants.iloc[0].items()}
        text = {name: str(person[name]) for name, *_ in CLIENT_FIELDS}
        text["fullscreen"] = text["fullscreen"].lower()
        try:
            details = client_values(text)
        except ValueError as exc:
            return refuse(422, f"The browser check's data: {exc}")
        details["user_agent"] = str(person["user_agent"])[:512] or None
        for key in ("study_id", "session_id"):
            value = str(person[key])
            if value and not PARTICIPANT_ID_PATTERN.match(value):
                return refuse(422, f"Invalid {key} (letters, digits, . _ - only).")
            details[key] = value or None
        code = str(person["completion_code"])
        if not COMPLETION_CODE_PATTERN.match(code):
            return refuse(422, "The completion code must be 1 to 64 letters, digits, _ or -.")
        answers = [
            (t, c, float(rt)) for t, c, rt in data.responses[["trial_id", "choice", "rt_ms"]].itertuples(index=False)
        ]
        if not r.sessions.add_finished(person["participant_id"], person["hit_id"], details, answers, code):
            return refuse(409, f"Participant {person['participant_id']!r} has already taken part: nothing stored.")
        return JSONResponse({"stored": len(answers)}, headers=_CORS)

    return router


def _admin_routes(r: _Runner) -> APIRouter:
    """``/admin/*``: the responses and participants CSVs and the counts, behind the admin token."""
    router = APIRouter()

    @router.get("/admin/export")
    def admin_export(request: Request):
        if not admin_token_matches(request, r.admin_token):
            return PlainTextResponse("admin token required", status_code=401)
        buf = io.StringIO()
        frame = r.sessions.responses(r.study.design)
        frame.assign(is_control=frame["is_control"].map(lambda v: "true" if v else "false")).to_csv(buf, index=False)
        return Response(
            buf.getvalue(),
            media_type="text/csv",
            headers={"Content-Disposition": 'attachment; filename="responses.csv"'},
        )

    @router.get("/admin/participants")
    def admin_participants(request: Request):
        if not admin_token_matches(request, r.admin_token):
            return PlainTextResponse("admin token required", status_code=401)
        frame = r.sessions.participants()
        frame["fullscreen"] = frame["fullscreen"].map({True: "true", False: "false"}).fillna("")
        return Response(
            frame.to_csv(index=False),
            media_type="text/csv",
            headers={"Content-Disposition": 'attachment; filename="participants.csv"'},
        )

    @router.get("/admin/status")
    def admin_status(request: Request):
        if not admin_token_matches(request, r.admin_token):
            return JSONResponse({"error": "admin token required"}, status_code=401)
        return JSONResponse(r.sessions.status(r.study.answers_per_triplet))

    return router
