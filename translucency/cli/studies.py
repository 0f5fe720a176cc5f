"""``translucency study ...``: registers the study subcommands in the order of ``study --help``.

The answers' analyses (``filter | accuracy | table | agreement``) live here; a 2AFC study's files
(``design | export | import | export-data | simulate``) in :mod:`translucency.cli.studies_triplets`,
the matching studies (``evaluate-matching | matching-from-sessions``) in
:mod:`translucency.cli.studies_matching`. Parsing only: each handler calls one library function and
formats its result.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, Mapping

from translucency.cli import given, named
from translucency.cli.options import add_bootstrap_options, add_metric_options

# the library's defaults, from a module that imports nothing (the parser loads no study code)
import translucency.studies.triplets.defaults as study_defaults

from .studies_triplets import register_design, register_export, register_export_data, register_import, register_simulate
from .studies_matching import register_evaluate_matching, register_matching_from_sessions

__all__ = ["register"]


def _filter(args: argparse.Namespace) -> dict:
    from translucency.studies.triplets.filtering import filter_responses_file

    return filter_responses_file(
        args.responses, args.out, keep_unchecked=args.keep_unchecked, **given(args, "threshold")
    )


def _format_filter(result: Mapping[str, Any]) -> str:
    ids = ", ".join(result["discarded_ids"]) or "none"
    return ("(SIMULATED participants) " if result["simulated"] else "") + (
        f"kept {result['kept']} of {result['participants']} participants; discarded {result['discarded']} "
        f"({100 * result['discarded_share']:.0f}%) with control accuracy < {result['threshold']}: {ids}\n"
        f"wrote {result['out']}"
    )


def _format_accuracy(result: Mapping[str, Any]) -> str:
    def line(name: str, r: dict) -> str:
        return (
            f"{name:<10} majority {r['majority']:.3f} [{r['majority_ci'][0]:.3f}, {r['majority_ci'][1]:.3f}]  "
            f"raw {r['raw']:.3f} [{r['raw_ci'][0]:.3f}, {r['raw_ci'][1]:.3f}]  ceiling {r['ceiling']:.3f}  "
            f"triplets {r['triplets']} (ties {r['ties']})  answers {r['answers']}"
        )

    label = " (SIMULATED answers)" if result.get("simulated") else ""
    units = result["resampled"]
    lines = [
        f"metric {result['metric']}{label}; 95% bootstrap intervals (raw over {units['raw']}, "
        f"majority and ceiling over {units['majority']})"
    ]
    for lighting, r in result.get("by_lighting", {}).items():
        lines.append(line(lighting, r))
    lines.append(line("all", result))
    return "\n".join(lines)


def _accuracy(args: argparse.Namespace) -> dict:
    from translucency.studies.triplets.evaluate import study_accuracy

    return study_accuracy(
        **named(args, "images", "metric", "votes", "responses", "metric_weights", "lpips_net", "lpips_weights"),
        **_bootstrap(args, "confidence", "seed"),
    )


def _table(args: argparse.Namespace) -> dict:
    from translucency.studies.triplets.evaluate import study_table

    names = [m.strip() for m in args.metrics.split(",") if m.strip()] if args.metrics else None
    metrics: list[str] | dict[str, dict] | None = names
    if args.metric_weights is not None:
        from translucency.errors import StudyError
        from translucency.metrics import names as registered

        chosen = names or list(registered())
        if "learned" not in chosen:
            raise StudyError(f"--metric-weights applies to the learned metric: add learned to --metrics {args.metrics}")
        # the learned metric built with the weights file; every other metric with its defaults
        metrics = {name: ({"weights": args.metric_weights} if name == "learned" else {}) for name in chosen}
    return study_table(
        images=args.images,
        metrics=metrics,
        out_dir=args.out,
        votes=args.votes,
        responses=args.responses,
        **_bootstrap(args, "seed"),
    )


def _format_table(result: Mapping[str, Any]) -> str:
    skipped = "".join(f"\nskipped {k}: {v}" for k, v in result["skipped"].items())
    return Path(result["markdown"]).read_text() + f"\nwrote {result['csv']} and {result['markdown']}" + skipped


def _agreement(args: argparse.Namespace) -> dict:
    from translucency.studies.triplets.evaluate import study_agreement

    return study_agreement(
        votes=args.votes, responses=args.responses, raters=args.raters, out=args.out, **given(args, "seed")
    )


def _bootstrap(args: argparse.Namespace, *names: str) -> dict:
    """--bootstrap (as n_boot) and ``names``, where given: the library's defaults otherwise."""
    options = given(args, *names)
    if args.bootstrap is not None:
        options["n_boot"] = args.bootstrap
    return options


def _answers_source(p: argparse.ArgumentParser) -> None:
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument(
        "--votes",
        type=Path,
        metavar="CSV",
        help="votes CSV: reference, candidate_a, candidate_b, votes_a, votes_b[, lighting]",
    )
    source.add_argument(
        "--responses", type=Path, metavar="CSV", help="responses CSV (one row per answer; from 'study import')"
    )


def _images_option(p: argparse.ArgumentParser) -> None:
    """--images: the stimuli the metric compares, for the answers of :func:`_answers_source`."""
    p.add_argument(
        "--images",
        type=Path,
        required=True,
        metavar="DIR",
        help="image folder (by file stem) or a stimulus-set/study folder",
    )


# the answer files of the commands that take --votes or --responses (_answers_source)
_ANSWERS = (("votes", None), ("responses", None))


def register(top: argparse._SubParsersAction, groups: dict) -> None:
    study = groups["study"]
    register_design(study)
    register_export(study)
    register_import(study)
    register_export_data(study)
    _register_filter(study)
    _register_accuracy(study)
    register_simulate(study)
    _register_table(study)
    _register_agreement(study)
    register_evaluate_matching(study)
    register_matching_from_sessions(study)


def _register_filter(study: argparse._SubParsersAction) -> None:
    from translucency.cli import add_command

    p = add_command(
        study,
        "filter",
        _filter,
        "discard participants whose control-trial accuracy is below a threshold",
        inputs=[("responses", None)],
        outputs=[("out", None)],
        text=_format_filter,
    )
    p.add_argument("--responses", type=Path, required=True, metavar="CSV", help="responses CSV (study import)")
    p.add_argument(
        "--out", type=Path, required=True, metavar="CSV", help="responses CSV of the kept participants to write"
    )
    p.add_argument(
        "--threshold",
        type=float,
        metavar="X",
        help=f"minimum control accuracy (default {study_defaults.DEFAULT_CONTROL_THRESHOLD}; see docs/studies.md)",
    )
    p.add_argument("--keep-unchecked", action="store_true", help="keep participants who saw no control trial")


def _register_accuracy(study: argparse._SubParsersAction) -> None:
    from translucency.cli import add_command

    p = add_command(
        study,
        "accuracy",
        _accuracy,
        "raw, majority and ceiling accuracy of a metric, with bootstrap intervals",
        text=_format_accuracy,
    )
    _answers_source(p)
    _images_option(p)
    p.add_argument("--metric", required=True, metavar="NAME", help="a registered metric (translucency.metrics.names())")
    add_metric_options(p, device=False)
    add_bootstrap_options(p, n_boot=study_defaults.N_BOOT, confidence=study_defaults.CONFIDENCE)


def _register_table(study: argparse._SubParsersAction) -> None:
    from translucency.cli import STIMULUS_SET_FILES, add_command

    p = add_command(
        study,
        "table",
        _table,
        "Table 1: metrics x majority/raw accuracy per lighting (CSV and Markdown)",
        inputs=[*_ANSWERS, ("images", STIMULUS_SET_FILES), ("metric_weights", None)],
        outputs=[("out", ("table1.csv", "table1.md", "provenance.json"))],
        text=_format_table,
    )
    _answers_source(p)
    _images_option(p)
    p.add_argument("--metrics", metavar="NAME,NAME", help="comma-separated metrics (default: every registered one)")
    p.add_argument(
        "--metric-weights",
        type=Path,
        metavar="FILE",
        help="the learned metric's weights.json (study learn-metric); without it learned is skipped with its reason",
    )
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="folder for table1.csv and table1.md")
    add_bootstrap_options(p, n_boot=study_defaults.N_BOOT, confidence=None)


def _register_agreement(study: argparse._SubParsersAction) -> None:
    from translucency.cli import add_command

    p = add_command(
        study,
        "agreement",
        _agreement,
        "per-triplet agreement and Fleiss' kappa",
        inputs=_ANSWERS,
        outputs=[("out", None)],
    )
    _answers_source(p)
    p.add_argument(
        "--raters", type=int, metavar="N", help="answers per triplet for kappa (default: the most common count)"
    )
    p.add_argument(
        "--seed", type=int, metavar="K", help="seed of the subsampling to --raters answers (default: the library's)"
    )
    p.add_argument("--out", type=Path, metavar="CSV", help="per-triplet agreement CSV to write")
