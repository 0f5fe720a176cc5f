"""``translucency study evaluate-matching | matching-from-sessions``: asymmetric matching studies.

Parsing only: each handler calls one library function and formats its result.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, Mapping

from translucency.cli import given, named
from translucency.cli.options import add_bootstrap_options, add_metric_options

# the library's defaults and allowed values, from a module that imports nothing (the parser loads no
# study code or renderer)
import translucency.studies.matching.defaults as matching_defaults

__all__ = ["register_evaluate_matching", "register_matching_from_sessions"]


def _format_matching(result: Mapping[str, Any]) -> str:
    def ci(name: str) -> str:
        lo, hi = result.get(f"{name}_ci", (None, None))
        return "" if lo is None or hi is None else f" [{lo:.3f}, {hi:.3f}]"

    def num(v) -> str:
        return "nan" if v is None else f"{v:.3f}"

    lines = [
        f"metric {result['metric']} on {result['data']}",
        f"cells {result['cells']}  participants {result['participants']}  trials {result['trials']}  "
        f"(95% bootstrap over participants, {result['n_boot']} resamples)",
    ]
    for name in ("r_human", "mae_human", "r_truth", "mae_truth", "human_r_truth", "human_mae_truth"):
        lines.append(f"{name:<16} {num(result[name])}{ci(name)}")
    lines.append(
        f"distances: {result['distances']['computed']} computed, {result['distances']['cached']} cached, "
        f"{result['seconds']:.1f} s"
    )
    if result.get("out"):
        lines.append(f"wrote {result['out']}")
    return "\n".join(lines)


def _evaluate_matching(args: argparse.Namespace) -> dict:
    from translucency.studies.matching.evaluate import evaluate_matching_study

    result = evaluate_matching_study(
        args.dir,
        **named(args, "metric", "lpips_net", "lpips_weights", "device", "metric_weights", "out"),
        cache_dir=args.cache,
        **given(args, "format", "downsample", "n_boot", "confidence", "seed"),
    )
    result.pop("_result", None)
    return result


def register_evaluate_matching(study: argparse._SubParsersAction) -> None:
    from translucency.cli import add_command

    p = add_command(
        study,
        "evaluate-matching",
        _evaluate_matching,
        "a metric's predicted matches against people's in an asymmetric matching study (r, MAE, bootstrap)",
        inputs=[("dir", ("*",)), ("metric_weights", None)],
        outputs=[("out", None), ("cache", ("matching-distances",))],
        text=_format_matching,
    )
    p.add_argument("dir", metavar="DIR", help="the study folder (lanza2021_dynamic, or trials.csv + candidates.csv)")
    p.add_argument(
        "--format",
        choices=matching_defaults.MATCHING_FORMATS,
        metavar="NAME",
        help=f"layout of DIR: %(choices)s (default {matching_defaults.MATCHING_FORMATS[0]})",
    )
    p.add_argument("--metric", required=True, metavar="NAME", help="a registered metric (translucency.metrics.names())")
    add_metric_options(p)
    p.add_argument(
        "--downsample",
        type=int,
        metavar="K",
        help=f"box-average KxK blocks of the linear images first (default {matching_defaults.DOWNSAMPLE})",
    )
    add_bootstrap_options(
        p,
        n_boot=matching_defaults.N_BOOT,
        confidence=matching_defaults.CONFIDENCE,
        resamples="participant resamples",
        dest="n_boot",
    )
    p.add_argument("--cache", type=Path, metavar="DIR", help="folder to keep the distances in (keyed by image content)")
    p.add_argument("--out", type=Path, metavar="CSV", help="per-cell table CSV to write (atomically)")


def _matching_from_sessions(args: argparse.Namespace) -> dict:
    from translucency.studies.matching.sessions import matching_from_sessions

    return matching_from_sessions(
        args.trials,
        args.out,
        target_lighting=args.target_lighting,
        targets=args.targets,
        cache_dir=args.cache,
        stimuli=args.stimuli,
        **given(args, "axis", "steps", "geometry", "resolution", "spp", "seed"),
    )


def _format_from_sessions(result: Mapping[str, Any]) -> str:
    return (
        f"{result['n_trials']} trials in {result['cells']} cells, {result['n_candidates']} candidates "
        f"(axis {result['axis']}, targets under {result['target_lighting']}); images "
        f"{result['images']['rendered']} rendered, {result['images']['cached']} cached; "
        f"skipped {result['skipped']}\nwrote {result['trials']} and {result['candidates']}"
    )


def register_matching_from_sessions(study: argparse._SubParsersAction) -> None:
    from translucency.cli import add_command, deferred

    p = add_command(
        study,
        "matching-from-sessions",
        _matching_from_sessions,
        "the editing study's matching trials as a tidy matching study (for evaluate-matching --format tidy)",
        inputs=[("trials", None), ("targets", None), ("stimuli", ("*",))],
        outputs=[("out", ("trials.csv", "candidates.csv", "images", "provenance.json")), ("cache", ())],
        text=_format_from_sessions,
    )
    p.add_argument(
        "--stimuli",
        type=Path,
        metavar="DIR",
        help="stimulus set whose scene options (distribution, medium scale) the renders take "
        "(default: the set of the study's manifold, from the provenance beside --trials)",
    )
    p.add_argument(
        "--trials",
        type=Path,
        required=True,
        metavar="FILE",
        help="the editing study's trials CSV (study export-sessions)",
    )
    p.add_argument(
        "--out",
        type=Path,
        required=True,
        metavar="DIR",
        help="folder to write trials.csv, candidates.csv and images/ to",
    )
    p.add_argument(
        "--target-lighting",
        metavar="NAME",
        help="lighting to show the target under; must differ from the trials' (required: see docs/matching.md)",
    )
    p.add_argument(
        "--targets",
        type=Path,
        metavar="FILE",
        help="CSV of target_id, roughness, sigma_t, albedo, g (default: the study's targets in the "
        "provenance.json beside --trials)",
    )
    p.add_argument(
        "--axis",
        choices=deferred("translucency.studies.matching.sessions", "AXES"),
        metavar="NAME",
        help="candidate family: path (target to final and beyond) or one parameter "
        f"(%(choices)s; default {matching_defaults.AXIS})",
    )
    p.add_argument("--steps", type=int, metavar="N", help=f"candidates per family (default {matching_defaults.STEPS})")
    p.add_argument(
        "--geometry", metavar="NAME|PATH", help=f"geometry name or mesh file (default {matching_defaults.GEOMETRY})"
    )
    p.add_argument(
        "--resolution",
        type=int,
        metavar="N",
        help=f"image width and height in pixels (default {matching_defaults.RESOLUTION})",
    )
    p.add_argument("--spp", type=int, metavar="N", help=f"samples per pixel (default {matching_defaults.SPP})")
    p.add_argument("--seed", type=int, metavar="N", help="render seed (default: the library's)")
    p.add_argument(
        "--cache", type=Path, metavar="DIR", help="render cache folder (default: the toolkit's render cache)"
    )
