"""Export a study to Amazon Mechanical Turk: HIT layout, batch input CSV, HTMLQuestion XML, images.

What is written (``translucency study export --format mturk``), checked against AWS's requester
documentation ("Crowd HTML Elements", "HTMLQuestion", "Question definitions"):

- ``layout.html``: the HIT layout for a requester-UI project. It loads
  ``https://assets.crowd.aws/crowd-html-elements.js`` (MTurk's script; only referenced, never
  fetched here) and wraps everything in ``<crowd-form answer-format="flatten-objects">``. All
  trials of a HIT are on one page, shown one at a time, answered with the keyboard (F/left arrow,
  J/right arrow; Backspace goes back) or a click, with a progress bar. Images come by URL through
  ``${...}`` variables; hidden inputs ``tNN_choice`` (``a``/``b``) and ``tNN_rt_ms`` carry the
  answers, and ``layout`` names the layout so the importer can refuse results of another one.
  The layout's JavaScript never uses ``${``: MTurk would substitute it.
- ``batch_input.csv``: one row per HIT; its columns are exactly the layout's variables.
- ``questions/<hit_id>.xml``: for API users (``CreateHIT``/``create_hit(Question=...)``), one
  ``HTMLQuestion`` per HIT with the variables already filled in (the API does no substitution),
  the HTML in a CDATA section and ``FrameHeight`` 0 (use the whole window, as AWS's example does).
- ``images/``: the PNGs to upload so that ``--image-url PREFIX`` + ``<stimulus_id>.png`` resolves.
- ``hit_properties.json``: ``MaxAssignments`` = answers per triplet, and the rest of what a HIT needs.
"""

from __future__ import annotations

import csv
import html
import io
import os
import re
from pathlib import Path
from typing import Any

import pandas as pd

from ..._io import atomic_write_bytes, atomic_write_json, atomic_write_text, ensure_writable_dir, write_provenance
from ...errors import StudyError
from ..io import Study, read_study

__all__ = [
    "LAYOUT_VERSION",
    "HTMLQUESTION_NAMESPACE",
    "layout_variables",
    "render_layout",
    "batch_input",
    "substitute",
    "html_question",
    "export_mturk",
]

#: Written into every HIT as the hidden ``layout`` answer; the importer checks it.
LAYOUT_VERSION = "translucency-2afc-1"
#: The HTMLQuestion schema namespace (AWS "Data Structure Schema Locations").
HTMLQUESTION_NAMESPACE = "http://mechanicalturk.amazonaws.com/AWSMechanicalTurkDataSchemas/2011-11-11/HTMLQuestion.xsd"
_VARIABLE = re.compile(r"\$\{([A-Za-z0-9_]+)\}")


def _slots(n_slots: int) -> list[str]:
    width = max(2, len(str(n_slots)))
    return [f"{i:0{width}d}" for i in range(1, n_slots + 1)]


def render_layout(n_slots: int) -> str:
    """The HIT layout HTML with ``n_slots`` trial slots (see the module docstring)."""
    import jinja2

    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(Path(__file__).with_name("templates"))),
        autoescape=False,
        keep_trailing_newline=True,
    )
    return env.get_template("mturk_layout.html").render(
        slots=_slots(n_slots),
        n_slots=n_slots,
        layout_version=LAYOUT_VERSION,
    )


def layout_variables(layout: str) -> list[str]:
    """The ``${...}`` variable names of a layout, in order of first appearance."""
    return list(dict.fromkeys(_VARIABLE.findall(layout)))


def batch_input(study: Study, image_url: str) -> pd.DataFrame:
    """The batch input table: one row per HIT, columns ``hit_id`` and ``tNN_id, tNN_ref, tNN_a,
    tNN_b`` per slot (image URLs are ``image_url`` + ``<stimulus_id>.png``; unused slots of a
    shorter HIT are empty and the layout skips them).

    Returns
    -------
    DataFrame
        Columns in the order the layout uses them.
    """
    if not image_url:
        raise StudyError("--image-url is empty; give the URL prefix the images/ folder will be uploaded to")
    n_slots = int(study.design.groupby("hit_id").size().max())
    slots = _slots(n_slots)
    rows = []
    for hit_id in study.hit_ids:
        trials = study.hit(hit_id)
        row: dict[str, str] = {"hit_id": hit_id}
        for slot, (_, t) in zip(slots, list(trials.iterrows()) + [(None, None)] * (n_slots - len(trials))):
            if t is None:
                row.update({f"t{slot}_id": "", f"t{slot}_ref": "", f"t{slot}_a": "", f"t{slot}_b": ""})
                continue
            row.update(
                {
                    f"t{slot}_id": t["trial_id"],
                    f"t{slot}_ref": f"{image_url}{t['reference']}.png",
                    f"t{slot}_a": f"{image_url}{t['candidate_a']}.png",
                    f"t{slot}_b": f"{image_url}{t['candidate_b']}.png",
                }
            )
        rows.append(row)
    columns = ["hit_id"] + [f"t{s}_{k}" for s in slots for k in ("id", "ref", "a", "b")]
    return pd.DataFrame(rows, columns=columns)


def substitute(layout: str, values: dict[str, Any]) -> str:
    """Fill the layout's ``${name}`` variables with ``values`` (HTML-escaped), as MTurk does.

    Raises
    ------
    StudyError
        A variable has no value.
    """

    def fill(match: re.Match) -> str:
        name = match.group(1)
        if name not in values:
            raise StudyError(f"layout variable ${{{name}}} has no value")
        return html.escape(str(values[name]), quote=True)

    return _VARIABLE.sub(fill, layout)


def html_question(content: str, frame_height: int = 0) -> str:
    """An ``HTMLQuestion`` XML document wrapping ``content`` in CDATA.

    Raises
    ------
    StudyError
        ``content`` contains ``]]>`` (it would end the CDATA section).
    """
    if "]]>" in content:
        raise StudyError("the HIT HTML contains ']]>', which cannot be wrapped in CDATA")
    return (
        f'<?xml version="1.0" encoding="UTF-8"?>\n<HTMLQuestion xmlns="{HTMLQUESTION_NAMESPACE}">\n'
        f"  <HTMLContent><![CDATA[\n{content}]]></HTMLContent>\n"
        f"  <FrameHeight>{int(frame_height)}</FrameHeight>\n</HTMLQuestion>\n"
    )


def export_mturk(
    study_dir: str | os.PathLike, image_url: str | None, out_dir: str | os.PathLike | None = None
) -> dict[str, Any]:
    """Write the MTurk export of a study (see the module docstring) into ``out_dir``
    (default ``STUDY/mturk``).

    Returns
    -------
    dict
        ``out, hits, slots, variables, images, max_assignments`` and the written file paths.
    """
    if image_url is None:
        raise StudyError(
            "--format mturk: an argument is required: --image-url (the URL prefix the images/ folder will be uploaded to)"
        )
    study = read_study(study_dir)
    if not re.match(r"^https?://", image_url or ""):
        raise StudyError(
            f"--image-url {image_url!r} must start with http:// or https:// (where images/ will be uploaded)"
        )
    if not image_url.endswith("/"):
        image_url += "/"
    out = ensure_writable_dir(out_dir if out_dir is not None else study.root / "mturk")
    table = batch_input(study, image_url)
    n_slots = (len(table.columns) - 1) // 4
    layout = render_layout(n_slots)
    variables = layout_variables(layout)
    if variables != list(table.columns):
        raise StudyError("internal: the layout's variables and the batch input columns differ")  # guarded by tests
    buf = io.StringIO()
    table.to_csv(buf, index=False, quoting=csv.QUOTE_MINIMAL)
    atomic_write_text(out / "layout.html", layout)
    atomic_write_text(out / "batch_input.csv", buf.getvalue())
    questions = out / "questions"
    questions.mkdir(exist_ok=True)
    for record in table.to_dict(orient="records"):
        atomic_write_text(questions / f"{record['hit_id']}.xml", html_question(substitute(layout, record)))
    images = out / "images"
    images.mkdir(exist_ok=True)
    used = set(study.design["reference"]) | set(study.design["candidate_a"]) | set(study.design["candidate_b"])
    for stimulus_id in sorted(used):
        src = study.image_file(stimulus_id)
        if not src.is_file():
            raise StudyError(f"{src} is missing; re-run 'translucency study design' for {study.root}")
        atomic_write_bytes(images / src.name, src.read_bytes())
    max_trials = int(study.design.groupby("hit_id").size().max())
    properties = {
        "Title": "Which material looks more similar? (2AFC image comparison)",
        "Description": f"Compare {max_trials} sets of three images of objects and pick the more similar material.",
        "Keywords": "image, comparison, material, perception",
        "MaxAssignments": study.answers_per_triplet,
        "AssignmentDurationInSeconds": max(600, 20 * max_trials),
        "LifetimeInSeconds": 7 * 24 * 3600,
        "AutoApprovalDelayInSeconds": 3 * 24 * 3600,
        "Reward": None,
        "_note": "Set Reward (a string in USD) before creating the HITs; MaxAssignments workers answer each HIT.",
    }
    atomic_write_json(out / "hit_properties.json", properties)
    write_provenance(out, config={"study": str(study.root), "image_url": image_url, "layout": LAYOUT_VERSION})
    return {
        "out": str(out),
        "hits": len(table),
        "slots": n_slots,
        "variables": len(variables),
        "images": len(used),
        "max_assignments": study.answers_per_triplet,
        "layout": str(out / "layout.html"),
        "batch_input": str(out / "batch_input.csv"),
        "questions": str(questions),
    }
