"""What a participant's browser posts to the 2AFC runner (:mod:`.runner`), checked: the consent
and answer forms' fields (a form or a JSON object, no unknown or repeated field), the display
values of the consent form and the response time."""

from __future__ import annotations

import json
import math
from typing import Any
from urllib.parse import parse_qs

from fastapi import Request

from ..io import rt_ms_problem
from .runner_sessions import CLIENT_FIELDS

__all__ = ["FORM_FIELDS", "BadForm", "client_values", "rt_ms", "wants_json", "form_data"]

#: The fields each posted form takes.
FORM_FIELDS = {
    "/consent": {"participant_id", "consent", "study_id", "session_id", *(f[0] for f in CLIENT_FIELDS)},
    "/answer": {"participant_id", "trial_id", "choice", "rt_ms"},
}


def client_values(data: dict[str, str]) -> dict[str, Any]:
    """The display fields of a consent form, checked (missing ones are None: a browser without
    JavaScript sends none); ValueError names a bad one."""
    values: dict[str, Any] = {}
    for name, kind, low, high in CLIENT_FIELDS:
        text = data.get(name, "").strip()
        if not text:
            values[name] = None
        elif kind is bool:
            if text not in ("true", "false"):
                raise ValueError(f"{name}={text[:20]!r} must be true or false.")
            values[name] = int(text == "true")
        else:
            try:
                number = kind(float(text)) if kind is int and float(text).is_integer() else kind(text)
            except ValueError:
                raise ValueError(f"{name}={text[:20]!r} is not a number.") from None
            if not (low <= number <= high):
                raise ValueError(f"{name}={text[:20]!r} is outside {low}..{high}.")
            values[name] = number
    return values


def rt_ms(text: str) -> float:
    """A posted response time in ms (NaN when empty: sent without JavaScript); ValueError says why not."""
    try:
        rt = float(text) if text else math.nan
        if text and math.isnan(rt):
            raise ValueError(text)
    except ValueError:
        raise ValueError(f"rt_ms={text[:40]!r} is not a number of milliseconds.") from None
    problem = rt_ms_problem(rt)
    if problem:
        raise ValueError(problem)
    return rt


class BadForm(Exception):
    """A request body that is not a form of the route's fields (answered 422)."""


def wants_json(request: Request) -> bool:
    return "application/json" in request.headers.get("accept", "") or "json" in request.headers.get("content-type", "")


async def form_data(request: Request, route: str) -> dict[str, str]:
    """The posted fields (form or JSON object) as strings; :class:`BadForm` for a body that is
    not one, or for an unknown or repeated field."""
    raw = await request.body()
    try:
        body = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise BadForm("The request body is not UTF-8 text.") from None
    if "json" in request.headers.get("content-type", ""):
        try:
            data = json.loads(body or "{}")
        except ValueError:
            raise BadForm("The request body is not valid JSON.") from None
        if not isinstance(data, dict) or not all(
            isinstance(v, (str, int, float)) and not isinstance(v, bool) for v in data.values()
        ):
            raise BadForm("The request body must be a JSON object of strings and numbers.")
        fields = {str(k): str(v) for k, v in data.items()}
    else:
        # Parsed by hand: FastAPI's Form() needs python-multipart, which this toolkit does not depend on.
        parsed = parse_qs(body, keep_blank_values=True)
        repeated = sorted(k for k, v in parsed.items() if len(v) > 1)
        if repeated:
            raise BadForm(f"The field {repeated[0]!r} is given more than once.")
        fields = {k: v[0] for k, v in parsed.items()}
    unknown = sorted(set(fields) - FORM_FIELDS[route])
    if unknown:
        raise BadForm(f"Unknown field {unknown[0][:40]!r}; this form takes {', '.join(sorted(FORM_FIELDS[route]))}.")
    return fields
