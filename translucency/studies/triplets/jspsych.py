"""Export a 2AFC study as a jsPsych experiment (``translucency study export --format jspsych``).

The export is a folder that runs on its own in a browser, from any static web host (JATOS,
Pavlovia, a lab's server, a local ``python -m http.server``), with nothing fetched from elsewhere:

- ``index.html``: loads the files below, in order (and ``jatos.js``, which JATOS serves, with
  ``save="jatos"``);
- ``jspsych/``: the jsPsych library, its CSS and the plugins the experiment uses
  (:data:`JSPSYCH_PACKAGES`), copied from the pinned npm install that ``make setup`` makes
  (``npm ci`` into the checkout's ``node_modules``; the versions are checked);
- ``study.js``: the study (its HITs, each HIT's trials in page order, the image size, how images
  are shown, where data go, the completion step), written here;
- ``stage.js``: how a trial sizes and shows its images (the package's ``static/stage.js``, which
  the runner's trial page loads too, so both follow one display rule);
- ``experiment.js``: the experiment script (the package's ``static/jspsych_experiment.js``): the
  timeline and the 2AFC trial, which does what the runner's trial page does;
- ``study.css``, ``favicon.svg``, ``images/<stimulus_id>.png``, ``README.md`` (hosting and
  collecting, per platform) and ``provenance.json``.

The trials are the runner's (:mod:`translucency.studies.triplets.runner`): a participant answers one HIT of
the design, its trials in page order (:meth:`~translucency.studies.io.Study.hit`), controls
included. The runner gives its participant number ``k`` (0, 1, ...) HIT
:meth:`~translucency.studies.io.Study.hit_for_seed` ``(k)``; the export picks the HIT from the
participant's link: ``hit=<hit_id>``, else ``seed=<k>`` (the same HIT the runner's ``k``-th
participant gets), else a seed from the participant id (32-bit FNV-1a of the id, so one id keeps
its HIT when the link is opened again). The participant id is ``PROLIFIC_PID`` or ``participant``
from the link, else a random one, as in the runner.

The timeline: consent, jsPsych's browser check (window size, browser, OS, mobile and full-screen
state recorded, with the device-pixel ratio, screen size and User-Agent; a window too small for
the images at their native size must be enlarged first), the preload of the HIT's images, the
instructions, the trials (F/left arrow or J/right arrow, or a click; the response-time clock
starts on the frame that shows the three decoded images), then the data are saved
(:data:`SAVE_MODES`) and the completion step shows the code (the study's Prolific code, sending
the browser on to the completion URL; else a random code, as the runner does).

Every trial's data row carries ``task`` = :data:`JSPSYCH_TASK` and the trial's ids, which
:mod:`translucency.studies.triplets.jspsych_import` reads back.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Sequence

import pandas as pd

from ..._io import atomic_write_bytes, atomic_write_text, ensure_writable_dir, hash_files, write_provenance
from ...errors import StudyError
from ..io import Study, read_study
from .defaults import SAVE_MODES
from .runner_sessions import PARTICIPANT_ID_PATTERN, completion_link

__all__ = [
    "JSPSYCH_TASK",
    "DATA_FORMAT",
    "SAVE_MODES",
    "JSPSYCH_PACKAGES",
    "JSPSYCH_FILES",
    "EXPORT_FILES",
    "default_node_modules",
    "save_option",
    "jspsych_study",
    "export_jspsych",
]

#: The ``task`` of every 2AFC trial's data row (the importer reads only those rows as answers).
JSPSYCH_TASK = "translucency-2afc"
#: Written into every data row as ``data_format``; the importer refuses other formats.
DATA_FORMAT = "translucency-jspsych-1"
#: The npm packages copied into the export, at the exact versions of the repository's package.json.
JSPSYCH_PACKAGES = {
    "jspsych": "8.3.0",
    "@jspsych/plugin-browser-check": "2.1.0",
    "@jspsych/plugin-html-button-response": "2.1.0",
    "@jspsych/plugin-preload": "2.1.0",
}
#: (package, file in the package, name under the export's ``jspsych/``).
JSPSYCH_FILES = (
    ("jspsych", "dist/index.browser.min.js", "jspsych.js"),
    ("jspsych", "css/jspsych.css", "jspsych.css"),
    ("@jspsych/plugin-browser-check", "dist/index.browser.min.js", "plugin-browser-check.js"),
    ("@jspsych/plugin-html-button-response", "dist/index.browser.min.js", "plugin-html-button-response.js"),
    ("@jspsych/plugin-preload", "dist/index.browser.min.js", "plugin-preload.js"),
)
#: What an export folder holds (``study export``'s outputs).
EXPORT_FILES = (
    "index.html",
    "experiment.js",
    "stage.js",
    "study.js",
    "study.css",
    "favicon.svg",
    "jspsych",
    "images",
    "README.md",
    "provenance.json",
)
_STATIC = Path(__file__).with_name("static")
#: The package's static files an export copies (its name -> the export's): the runner's own under theirs.
_STATIC_COPIES = {"jspsych_experiment.js": "experiment.js", **{n: n for n in ("stage.js", "study.css", "favicon.svg")}}
_TEMPLATES = Path(__file__).with_name("templates")


def default_node_modules() -> Path:
    """The checkout's ``node_modules`` (``make setup`` runs ``npm ci`` beside pyproject.toml)."""
    return Path(__file__).resolve().parents[3] / "node_modules"


def save_option(values: Sequence[str]) -> tuple[str, str | None]:
    """``--save``'s words as (mode, URL): ``["local"]``, ``["jatos"]`` or ``["url", URL]``.

    >>> save_option(["url", "https://lab.example/collect"])
    ('url', 'https://lab.example/collect')
    """
    values = list(values)
    if not values or values[0] not in SAVE_MODES:
        raise StudyError(f"--save {' '.join(values)!r} is unknown: use local, jatos or url URL")
    if values[0] == "url":
        if len(values) != 2:
            raise StudyError("--save url needs one URL to POST the data to: --save url https://...")
        return "url", values[1]
    if len(values) != 1:
        raise StudyError(f"--save {values[0]} takes no URL; only --save url URL does")
    return values[0], None


def _library(node_modules: Path) -> tuple[dict[str, bytes], dict[str, str]]:
    """The files of :data:`JSPSYCH_FILES` (export name -> bytes) and the packages' licences.

    The bundles' last line points browsers' developer tools at a source map on unpkg.com: it is
    dropped, so that nothing, not even a debugger, fetches from elsewhere.
    """
    setup = "run 'make setup' (npm ci) in the translucency checkout, or pass --jspsych-dir"
    if not node_modules.is_dir():
        raise StudyError(f"the jsPsych library is not installed: {node_modules} does not exist; {setup}")
    licences = {}
    for package, version in JSPSYCH_PACKAGES.items():
        manifest = node_modules / package / "package.json"
        try:
            found = json.loads(manifest.read_text())
        except (OSError, ValueError):
            raise StudyError(f"{node_modules} lacks the npm package {package} {version}; {setup}") from None
        if found.get("version") != version:
            raise StudyError(
                f"{node_modules} has {package} {found.get('version')!r}, the export needs exactly {version}; {setup}"
            )
        licences[package] = str(found.get("license", "see the package"))
    files = {}
    for package, inner, name in JSPSYCH_FILES:
        try:
            data = (node_modules / package / inner).read_bytes()
        except OSError:
            raise StudyError(f"{node_modules / package / inner} is missing; {setup}") from None
        lines = data.rstrip(b"\n").split(b"\n")
        if lines and lines[-1].startswith((b"//# sourceMappingURL=", b"/*# sourceMappingURL=")):
            lines = lines[:-1]
        files[name] = b"\n".join(lines) + b"\n"
    return files, licences


def _image_size(study: Study) -> tuple[int, int]:
    """The largest width and height of the design's images (the browser check's minimum needs them)."""
    from PIL import Image

    width = height = 0
    for stimulus_id in _used_stimuli(study):
        path = study.image_file(stimulus_id)
        try:
            with Image.open(path) as image:
                w, h = image.size
        except OSError:
            raise StudyError(f"{path} is missing or not an image; re-run 'translucency study design'") from None
        width, height = max(width, w), max(height, h)
    return width, height


def _used_stimuli(study: Study) -> list[str]:
    return sorted(pd.unique(study.design[["reference", "candidate_a", "candidate_b"]].to_numpy().ravel()))


def jspsych_study(
    study: Study,
    *,
    save: str,
    save_url: str | None = None,
    completion_url: str | None = None,
    completion_code: str | None = None,
    image_size: tuple[int, int] = (1, 1),
) -> dict[str, Any]:
    """The object ``study.js`` holds: what the experiment script runs.

    Returns
    -------
    dict
        ``data_format, task, study, hit_ids, hits`` (hit id -> its trials in page order, each
        ``trial_id, reference, candidate_a, candidate_b``; which trials are controls stays out of
        the page, as in the runner), ``participant_id_pattern``, ``image_display``,
        ``image_width, image_height``, ``save`` (``mode``, ``url``) and ``completion`` (``code``,
        ``url`` with ``{code}`` in it, or None).

    Raises
    ------
    StudyError
        An unknown save mode, a URL with ``save`` other than ``url`` or none with it, or a bad
        completion URL or code.
    """
    if save not in SAVE_MODES:
        raise StudyError(f"--save {save!r} is unknown: use {', '.join(SAVE_MODES)}")
    if (save == "url") != (save_url is not None):
        raise StudyError("--save url needs the URL to POST the data to (--save url URL), and only --save url takes one")
    if save_url is not None and not save_url.startswith(("http://", "https://", "/")):
        raise StudyError(f"--save url {save_url!r} must start with http://, https:// or / (a path on the same host)")
    hits = {
        h: study.hit(h)[["trial_id", "reference", "candidate_a", "candidate_b"]].to_dict("records")
        for h in study.hit_ids
    }
    return {
        "data_format": DATA_FORMAT,
        "task": JSPSYCH_TASK,
        "study": study.root.resolve().name,
        "hit_ids": study.hit_ids,
        "hits": hits,
        "participant_id_pattern": PARTICIPANT_ID_PATTERN.pattern,
        "image_display": study.config.get("image_display", "pixelated"),
        "image_width": int(image_size[0]),
        "image_height": int(image_size[1]),
        "save": {"mode": save, "url": save_url},
        "completion": {"code": completion_code, "url": completion_link(completion_url, completion_code)},
    }


def _render(name: str, **context: Any) -> str:
    import jinja2

    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(_TEMPLATES)),
        autoescape=jinja2.select_autoescape(["html"]),
        keep_trailing_newline=True,
    )
    return env.get_template(name).render(**context)


def _write_scripts_and_images(out: Path, study: Study, library: dict[str, bytes], config: dict[str, Any]) -> list[str]:
    """Everything an export loads but its two pages: the jsPsych library, the used images, the
    package's static files and ``study.js`` (``config``); the stimulus ids of the images."""
    (out / "jspsych").mkdir(exist_ok=True)
    for name, data in library.items():
        atomic_write_bytes(out / "jspsych" / name, data)
    images = out / "images"
    images.mkdir(exist_ok=True)
    used = _used_stimuli(study)
    for stimulus_id in used:
        src = study.image_file(stimulus_id)
        atomic_write_bytes(images / src.name, src.read_bytes())
    for name, target in _STATIC_COPIES.items():
        atomic_write_bytes(out / target, (_STATIC / name).read_bytes())
    atomic_write_text(
        out / "study.js",
        "// The study this experiment runs, written by 'translucency study export --format jspsych'.\n"
        f"window.TRANSLUCENCY_STUDY = {json.dumps(config, indent=1)};\n",
    )
    return used


def export_jspsych(
    study_dir: str | os.PathLike,
    out_dir: str | os.PathLike | None = None,
    *,
    save: str = SAVE_MODES[0],
    save_url: str | None = None,
    completion_url: str | None = None,
    completion_code: str | None = None,
    jspsych_dir: str | os.PathLike | None = None,
) -> dict[str, Any]:
    """Write the jsPsych export of a study (see the module docstring) into ``out_dir``
    (default ``STUDY/jspsych``).

    Parameters
    ----------
    study_dir : path
        A study folder (``translucency study design``).
    out_dir : path, optional
        The export folder.
    save : {"local", "jatos", "url"}, default="local"
        Where the data go (:data:`SAVE_MODES`).
    save_url : str, optional
        With ``save="url"``: the URL the data are POSTed to (JSON; a server on another origin must
        answer CORS). The runner takes them at ``/jspsych`` (``https://RUNNER/jspsych``).
    completion_url, completion_code : str, optional
        As the runner's (``serve --completion-url/--completion-code``): with a code (Prolific's)
        every participant is shown it and sent on to the URL (default Prolific's).
    jspsych_dir : path, optional
        The ``node_modules`` folder to copy jsPsych from (default :func:`default_node_modules`).

    Returns
    -------
    dict
        ``out, hits, trials, images, save, save_url, jspsych`` (package -> version) and ``index``.

    Raises
    ------
    StudyError
        jsPsych not installed at the pinned versions, a bad option, or a study with missing images.
    """
    study = read_study(study_dir)
    config = jspsych_study(
        study,
        save=save,
        save_url=save_url,
        completion_url=completion_url,
        completion_code=completion_code,
        image_size=_image_size(study),
    )
    node_modules = Path(jspsych_dir) if jspsych_dir is not None else default_node_modules()
    library, licences = _library(node_modules)
    out = ensure_writable_dir(out_dir if out_dir is not None else study.root / "jspsych")
    used = _write_scripts_and_images(out, study, library, config)
    context = dict(
        study=config["study"],
        hits=len(config["hit_ids"]),
        trials=int(study.design.groupby("hit_id").size().max()),
        answers_per_triplet=study.answers_per_triplet,
        save=save,
        save_url=save_url,
        completion=config["completion"],
        packages=[(p, v, licences[p]) for p, v in JSPSYCH_PACKAGES.items()],
        files=[f"jspsych/{name}" for _, _, name in JSPSYCH_FILES],
        jatos=save == "jatos",
        first_hit=config["hit_ids"][0],
    )
    atomic_write_text(out / "README.md", _render("jspsych_README.md", **context))
    # index.html last: a folder with it is a whole export
    atomic_write_text(out / "index.html", _render("jspsych_index.html", **context))
    write_provenance(
        out,
        config={
            "study": str(study.root),
            "save": save,
            "save_url": save_url,
            "completion_url": config["completion"]["url"],
            "completion_code": completion_code is not None,
            "data_format": DATA_FORMAT,
            "jspsych": dict(JSPSYCH_PACKAGES),
        },
        inputs_hash=hash_files([study.root / "design.csv", study.root / "study.json"]),
    )
    return {
        "out": str(out),
        "index": str(out / "index.html"),
        "hits": len(config["hit_ids"]),
        "trials": len(study.design),
        "images": len(used),
        "save": save,
        "save_url": save_url,
        "jspsych": dict(JSPSYCH_PACKAGES),
    }
