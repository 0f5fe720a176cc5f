"""``translucency study learn-metric``: channel weights over LPIPS's backbone fitted to a study's triplets.

Its weights file is then a metric like the others: ``--metric learned --metric-weights FILE``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, Mapping

from translucency.cli import given, named
from translucency.cli.human_space import add_triplet_source_options, format_split_accuracy

# the library's defaults and allowed values, from a module that imports nothing (the parser loads no torch)
import translucency.metrics.defaults as metric_defaults
import translucency.studies.triplets.defaults as study_defaults

__all__ = ["register"]


def _format(result: Mapping[str, Any]) -> str:
    label = " (SIMULATED answers)" if result.get("simulated") else ""
    ci = result["test_accuracy_ci"]
    interval = f" [{ci[0]:.3f}, {ci[1]:.3f}]" if result["n_boot"] else ""
    return (
        f"learned metric{label}: {result['nonzero_channels']} of {result['channels']} channels of {result['net']}"
        f" weighted, {result['images']} images\n"
        + format_split_accuracy(result, test_interval=interval)
        + f"features {result['feature_seconds']:.1f} s  fit {result['fit_seconds']:.1f} s\n"
        f"wrote {result['weights']} (use: --metric learned --metric-weights {result['weights']})"
    )


def _learn(args: argparse.Namespace) -> dict:
    from translucency.studies.triplets.learned_metric import learn_metric

    return learn_metric(
        **named(args, "out", "responses", "study", "data", "test_fraction", "lpips_weights", "device"),
        **given(args, "format", "seed", "l2", "n_boot", "net"),
    )


def register(top: argparse._SubParsersAction, groups: dict) -> None:
    from translucency.cli import STUDY_FILES, add_command, deferred

    LEARNED_FILES = deferred("translucency.studies.triplets.learned_metric", "LEARNED_FILES")

    p = add_command(
        groups["study"],
        "learn-metric",
        _learn,
        "an image metric learned from the triplet answers: non-negative channel weights over LPIPS's backbone",
        inputs=[("responses", None), ("study", STUDY_FILES), ("data", ("*",)), ("lpips_weights", None)],
        outputs=[("out", LEARNED_FILES)],
        text=_format,
    )
    add_triplet_source_options(
        p,
        study_help="the study folder (its images and stimuli.csv)",
        held_out="the material triplets held out, as study embed holds them out",
        seed_help="seed of the split and the start",
    )
    p.add_argument(
        "--l2", type=float, metavar="X", help=f"penalty on the scaled weights (default {study_defaults.LEARNED_L2:g})"
    )
    p.add_argument(
        "--bootstrap",
        dest="n_boot",
        type=int,
        metavar="N",
        help=f"bootstrap replicates of test_accuracy (default {study_defaults.N_BOOT})",
    )
    p.add_argument(
        "--lpips-net",
        dest="net",
        metavar="NAME",
        help=f"backbone: squeeze, alex or vgg (default {study_defaults.LEARNED_NET})",
    )
    p.add_argument(
        "--lpips-weights",
        type=Path,
        metavar="PATH",
        help="backbone weights file (e.g. ../shared/data/lpips/squeezenet1_1_features.pth; default:"
        f" ${metric_defaults.WEIGHTS_ENV}, then torch's cache; never downloaded)",
    )
    p.add_argument("--device", metavar="DEV", help=f"torch device of the backbone (default {metric_defaults.DEVICE})")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="folder for weights.json and learned.json")
