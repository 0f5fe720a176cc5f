"""``translucency study design | export | import | export-data | simulate``: a 2AFC study's files.

The design, the Mechanical Turk export, the answers imported, the Psych-DS export and simulated
answers; :mod:`translucency.cli.studies` registers them in the order of ``study --help``.
Parsing only: each handler calls one library function and returns its result.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from translucency.cli import given, named

# the library's defaults and allowed values, from a module that imports nothing (the parser loads no study code)
import translucency.studies.triplets.defaults as study_defaults

__all__ = ["register_design", "register_export", "register_import", "register_export_data", "register_simulate"]


def _design(args: argparse.Namespace) -> dict:
    from translucency.studies.triplets.design import DesignSpec, create_study

    spec = DesignSpec(**given(args, "answers_per_triplet", "hit_size", "controls_per_hit", "seed", "image_display"))
    lightings = [x.strip() for x in args.lightings.split(",") if x.strip()] if args.lightings else None
    materials = args.count if args.count is not None else args.material_ids
    return create_study(
        args.stimuli, args.out, materials=materials, lightings=lightings, spec=spec, chromatic=args.chromatic
    )


def _export(args: argparse.Namespace) -> dict:
    if args.format == "jspsych":
        from translucency.studies.triplets.jspsych import export_jspsych, save_option

        # an absent --save leaves export_jspsych's default
        saving = dict(zip(("save", "save_url"), save_option(args.save))) if args.save is not None else {}
        return export_jspsych(
            args.study,
            args.out,
            **saving,
            **named(args, "completion_url", "completion_code", "jspsych_dir"),
        )
    from translucency.studies.triplets.mturk import export_mturk

    return export_mturk(args.study, args.image_url, args.out)


def _export_data(args: argparse.Namespace) -> dict:
    from translucency.studies.triplets.psychds import export_psychds

    return export_psychds(
        args.out,
        **named(args, "db", "responses", "trials", "study", "name", "keep_identifiers", "salt_file"),
    )


def _import(args: argparse.Namespace) -> dict:
    from translucency.studies.triplets.importer import import_answers

    return import_answers(
        args.study,
        args.out,
        batch_results=args.batch_results,
        runner_export=args.runner_export,
        answer_format=args.format,
        **named(args, "files", "participants_out", "keep_identifiers", "salt_file"),
    )


def _simulate(args: argparse.Namespace) -> dict:
    from translucency.studies.triplets.simulate import simulate_study

    return simulate_study(
        args.study,
        args.out,
        images_dir=args.images,
        **given(args, "metric", "participants", "random_fraction", "slope", "lapse", "seed", "answer_format"),
    )


def _privacy_options(p: argparse.ArgumentParser, *, keep: str, salt: str) -> None:
    """The identifiers' choice of the commands that pseudonymise (import, export-data): either
    --keep-identifiers or --salt-file (the pseudonyms' salt), with each command's help."""
    privacy = p.add_mutually_exclusive_group()
    privacy.add_argument("--keep-identifiers", action="store_true", help=keep)
    privacy.add_argument("--salt-file", type=Path, metavar="FILE", help=salt)


def register_design(study: argparse._SubParsersAction) -> None:
    from translucency.cli import STIMULUS_SET_FILES, STUDY_FILES, add_command, add_deprecated_alias

    p = add_command(
        study,
        "design",
        _design,
        "design a 2AFC study from a stimulus set: triplets, controls, HITs",
        inputs=[("stimuli", STIMULUS_SET_FILES)],
        outputs=[("out", STUDY_FILES)],
    )
    p.add_argument(
        "--stimuli", type=Path, required=True, metavar="DIR", help="stimulus-set folder (translucency render)"
    )
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="study folder to write")
    chosen = p.add_mutually_exclusive_group()
    chosen.add_argument(
        "--count", type=int, metavar="N", help="the first N materials in materials.csv order (default: all)"
    )
    ids = chosen.add_argument("--material-ids", metavar="ID,ID", help="comma-separated material ids (default: all)")
    add_deprecated_alias(p, "--materials", ids, use="--count N or --material-ids ID,ID")  # a count or ids, as before
    p.add_argument("--lightings", metavar="L,L", help="comma-separated lightings (default: all in the set)")
    p.add_argument(
        "--controls-per-hit",
        type=int,
        metavar="N",
        help=f"control trials per HIT (default {study_defaults.CONTROLS_PER_HIT})",
    )
    p.add_argument(
        "--hit-size", type=int, metavar="N", help=f"test triplets per HIT (default {study_defaults.HIT_SIZE})"
    )
    p.add_argument(
        "--answers-per-triplet",
        type=int,
        metavar="N",
        help=f"participants per HIT = answers per triplet (default {study_defaults.ANSWERS_PER_TRIPLET})",
    )
    p.add_argument(
        "--image-display",
        choices=study_defaults.IMAGE_DISPLAYS,
        help="how the runner shows the images: scaled by a whole number without smoothing, or at their "
        f"pixel size; stored in study.json, 'serve --image-display' overrides it (default: {study_defaults.IMAGE_DISPLAY})",
    )
    p.add_argument(
        "--seed", type=int, metavar="K", help="seed of the triplet order and HIT packing (default: the library's)"
    )
    p.add_argument(
        "--chromatic",
        action="store_true",
        help="triplets that pit a hue change against a translucency change (reference, same translucency "
        "in another hue, another translucency in the same hue); needs a set with albedo_r,g,b columns",
    )


def register_export(study: argparse._SubParsersAction) -> None:
    from translucency.cli import STUDY_FILES, add_command

    # both formats' files: mturk's, then jspsych's (translucency.studies.triplets.jspsych.EXPORT_FILES)
    files = ("layout.html", "batch_input.csv", "questions", "images", "hit_properties.json", "provenance.json")
    files += ("index.html", "experiment.js", "study.js", "study.css", "favicon.svg", "jspsych", "README.md")

    p = add_command(
        study,
        "export",
        _export,
        "export a study for Mechanical Turk (layout, batch CSV, HTMLQuestion XML, images) or as a "
        "jsPsych experiment (a folder for JATOS, Pavlovia or any web server)",
        inputs=[("study", STUDY_FILES), ("jspsych_dir", None)],
        outputs=[("out", files)],
    )
    p.add_argument("--study", type=Path, required=True, metavar="DIR", help="study folder (study design)")
    p.add_argument(
        "--format",
        choices=["mturk", "jspsych"],
        default="mturk",
        help="export layout: %(choices)s (default: %(default)s)",
    )
    p.add_argument(
        "--image-url", metavar="URL", help="mturk: URL prefix the exported images/ folder will be served from"
    )
    p.add_argument("--out", type=Path, metavar="DIR", help="export folder (default STUDY/mturk or STUDY/jspsych)")
    p.add_argument(
        "--save",
        nargs="+",
        metavar="MODE",
        help="jspsych: where the data go: local (the browser downloads them), jatos (jatos.js) or "
        f"url URL (a POST of the JSON data, e.g. to a runner's /jspsych) (default: {study_defaults.SAVE_MODES[0]})",
    )
    p.add_argument(
        "--completion-url",
        metavar="URL",
        help="jspsych: where a finished participant is sent, {code} replaced by their code (as serve's)",
    )
    p.add_argument(
        "--completion-code",
        metavar="CODE",
        help="jspsych: the study's one completion code (Prolific's); participants are sent on to the completion URL",
    )
    p.add_argument(
        "--jspsych-dir",
        type=Path,
        metavar="DIR",
        help="jspsych: the node_modules to copy jsPsych from (default: the checkout's, made by make setup)",
    )


def register_import(study: argparse._SubParsersAction) -> None:
    from translucency.cli import STUDY_FILES, add_command

    p = add_command(
        study,
        "import",
        _import,
        "import MTurk Batch results, a runner export or jsPsych data into a responses CSV",
        inputs=[("study", STUDY_FILES), ("batch_results", None), ("runner_export", None), ("salt_file", None)],
        outputs=[("out", None), ("participants_out", None)],
    )
    p.add_argument(
        "files", nargs="*", type=Path, metavar="FILE", help="with --format jspsych: jsPsych data files (JSON or CSV)"
    )
    p.add_argument(
        "--format",
        choices=("mturk", "jspsych"),
        help="the files' format: mturk (one Batch results CSV, as --batch-results) or jspsych",
    )
    source = p.add_mutually_exclusive_group()
    source.add_argument("--batch-results", type=Path, metavar="CSV", help="MTurk Batch results CSV")
    source.add_argument("--runner-export", type=Path, metavar="CSV", help="CSV from the runner's /admin/export")
    p.add_argument("--study", type=Path, required=True, metavar="DIR", help="study folder the answers belong to")
    p.add_argument("--out", type=Path, required=True, metavar="CSV", help="responses CSV to write")
    p.add_argument(
        "--participants-out",
        type=Path,
        metavar="CSV",
        help="jspsych: the participants' browser and display CSV (default: OUT's stem + -participants.csv)",
    )
    _privacy_options(
        p,
        keep="jspsych: keep participant and session ids, completion codes and User-Agents (default: pseudonyms)",
        salt="jspsych: secret salt of the pseudonyms, created the first time (default: FILE.salt beside the first file)",
    )


def register_export_data(study: argparse._SubParsersAction) -> None:
    from translucency.cli import STUDY_FILES, add_command

    p = add_command(
        study,
        "export-data",
        _export_data,
        "export responses or trials as a self-describing Psych-DS dataset (dataset_description.json, data/)",
        inputs=[("db", None), ("responses", None), ("trials", None), ("study", STUDY_FILES)],
        outputs=[
            ("out", ("dataset_description.json", "data", "documentation", "provenance.json")),
            ("salt_file", None),
        ],
    )
    p.add_argument("--format", choices=("psych-ds",), default="psych-ds", help="dataset layout (default: %(default)s)")
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--db", type=Path, metavar="SQLITE", help="the 2AFC runner's database (with --study)")
    source.add_argument(
        "--responses", type=Path, metavar="CSV", help="a responses CSV (study import: MTurk or runner export)"
    )
    source.add_argument("--trials", type=Path, metavar="CSV", help="the editing study's trials CSV")
    p.add_argument("--study", type=Path, metavar="DIR", help="the runner's study folder (needed with --db)")
    p.add_argument(
        "--name",
        metavar="NAME",
        help="dataset name; its letters and digits label the data files (default: the source's name)",
    )
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="dataset folder to create (new or empty)")
    _privacy_options(
        p,
        keep="keep participant and session ids, completion codes and User-Agent strings (a private "
        "archive; default: pseudonyms, and neither codes nor User-Agents)",
        salt="secret salt of the pseudonyms, created the first time; keep it private and outside the "
        "dataset (default: SOURCE.salt beside the source)",
    )


def register_simulate(study: argparse._SubParsersAction) -> None:
    from translucency.cli import STIMULUS_SET_FILES, STUDY_FILES, add_command

    p = add_command(
        study,
        "simulate",
        _simulate,
        "simulated observers' answers in MTurk Batch-results format (SIMULATED)",
        inputs=[("study", STUDY_FILES), ("images", STIMULUS_SET_FILES)],
        outputs=[("out", None)],
    )
    p.add_argument("--study", type=Path, required=True, metavar="DIR", help="study folder (study design)")
    p.add_argument(
        "--images", type=Path, metavar="DIR", help="images for the metric (default: the study's stimulus set)"
    )
    p.add_argument(
        "--metric",
        metavar="NAME",
        help=f"metric the simulated observers perceive (default {study_defaults.SIMULATED_METRIC})",
    )
    p.add_argument(
        "--participants",
        type=int,
        metavar="N",
        help=f"simulated participants (default {study_defaults.SIMULATED_PARTICIPANTS})",
    )
    p.add_argument(
        "--random-fraction",
        type=float,
        metavar="X",
        help=f"share of random clickers (default {study_defaults.RANDOM_FRACTION})",
    )
    p.add_argument(
        "--slope",
        type=float,
        metavar="X",
        help=f"psychometric slope in median-difference units (default {study_defaults.SLOPE:g})",
    )
    p.add_argument(
        "--lapse",
        type=float,
        metavar="X",
        help=f"attention-slip rate of attentive observers (default {study_defaults.LAPSE})",
    )
    p.add_argument(
        "--answer-format",
        choices=study_defaults.ANSWER_FORMATS,
        help=f"Answer.taskAnswers JSON or flattened Answer.* columns (default {study_defaults.ANSWER_FORMATS[0]})",
    )
    p.add_argument("--seed", type=int, metavar="K", help="seed of the simulated answers (default: the library's)")
    p.add_argument("--out", type=Path, required=True, metavar="CSV", help="Batch-results CSV to write")
