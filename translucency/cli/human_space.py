"""``translucency study embed`` and ``translucency manifold compare-human``: the human perceptual space.

In a module of their own (both groups), so that the study and manifold parsers stay as they are.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, Mapping

from translucency.cli import deferred, given, named

# the library's defaults and allowed values, from modules that import nothing (the parser loads no study
# or manifold code); the embedding methods are the fitter's registry, read on first use
import translucency.studies.triplets.defaults as study_defaults

__all__ = ["register"]

_EMBEDDING_METHODS = deferred("translucency.analysis.ordinal_embedding", "EMBEDDING_METHODS")


def format_split_accuracy(result: dict, *, test_interval: str = "") -> str:
    """The train and test lines of a fit to triplet answers (study embed, study learn-metric);
    ``test_interval`` follows test_accuracy (a bootstrap interval, or nothing)."""
    return (
        f"train_accuracy {result['train_accuracy']:.3f} on {result['train_triplets']} triplets "
        f"({result['train_ties']} ties left out), {result['train_votes']} votes\n"
        f"test_accuracy {result['test_accuracy']:.3f}{test_interval} on {result['test_triplets']} held-out triplets "
        f"({result['test_ties']} ties left out), {result['test_votes']} votes\n"
    )


def add_triplet_source_options(p: argparse.ArgumentParser, *, study_help: str, held_out: str, seed_help: str) -> None:
    """The answers a fit to triplets reads and how it splits them (study embed, study learn-metric):
    a data set's folder with --format lagunas2019, else --responses and --study (``study_help``);
    --test-fraction (the share of ``held_out``) and --seed (``seed_help``)."""
    p.add_argument(
        "data",
        nargs="?",
        type=Path,
        metavar="DIR",
        help="with --format lagunas2019: the data set's folder (train split fitted, test split scored)",
    )
    p.add_argument(
        "--format",
        choices=study_defaults.EMBED_FORMATS,
        help=f"study (--responses and --study) or lagunas2019 (DIR) (default {study_defaults.EMBED_FORMATS[0]})",
    )
    p.add_argument("--responses", type=Path, metavar="CSV", help="responses CSV (study import); controls are left out")
    p.add_argument("--study", type=Path, metavar="DIR", help=study_help)
    p.add_argument(
        "--test-fraction",
        type=float,
        metavar="X",
        help=f"share of {held_out} (format study; default {study_defaults.TEST_FRACTION})",
    )
    p.add_argument("--seed", type=int, metavar="K", help=f"{seed_help} (default: the library's)")


def _format_embed(result: Mapping[str, Any]) -> str:
    label = " (SIMULATED answers)" if result.get("simulated") else ""
    return (
        f"human space{label}: {result['method']} in {result['dims']} dimensions, {result['materials']} materials\n"
        + format_split_accuracy(result)
        + f"n_triplets {result['n_triplets']}  n_votes {result['n_votes']}  fit {result['seconds']:.1f} s\n"
        f"wrote {result['coords']}"
    )


def _embed(args: argparse.Namespace) -> dict:
    from translucency.studies.triplets.embedding import embed

    return embed(
        **named(args, "out", "dims", "responses", "study", "data", "test_fraction"),
        **given(args, "method", "format", "seed", "n_init"),
    )


def _compare_human(args: argparse.Namespace) -> dict:
    from translucency.manifold.human import compare_with_human

    return compare_with_human(args.manifold, args.human, figure=args.figure, **given(args, "permutations", "seed"))


def register(top: argparse._SubParsersAction, groups: dict) -> None:
    from translucency.cli import MANIFOLD_FILES, STUDY_FILES, add_command
    from translucency.cli.manifold import _mantel_options

    EMBEDDING_FILES = deferred("translucency.studies.triplets.embedding", "EMBEDDING_FILES")

    p = add_command(
        groups["study"],
        "embed",
        _embed,
        "the human perceptual space: an ordinal embedding of the materials fitted to the triplet answers",
        inputs=[("responses", None), ("study", STUDY_FILES), ("data", ("*",))],
        outputs=[("out", EMBEDDING_FILES)],
        text=_format_embed,
    )
    add_triplet_source_options(
        p,
        study_help="the study folder (its stimuli.csv maps stimuli to materials)",
        held_out="the triplets held out to score the embedding",
        seed_help="seed of the split and the starts",
    )
    p.add_argument("--dims", type=int, required=True, metavar="K", help="dimensions of the embedding")
    p.add_argument(
        "--method",
        choices=_EMBEDDING_METHODS,
        metavar="NAME",
        help=f"loss: soe (soft ordinal embedding), tste (t-STE) or ckl (crowd kernel) (default {study_defaults.EMBEDDING_METHOD})",
    )
    p.add_argument(
        "--starts",
        dest="n_init",
        type=int,
        metavar="N",
        help=f"random starts, the lowest loss kept (default {study_defaults.N_INIT})",
    )
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="folder for coords.csv and embedding.json")

    p = add_command(
        groups["manifold"],
        "compare-human",
        _compare_human,
        "Procrustes distance and Mantel r between a manifold and the human space, and a figure of both",
        inputs=[("manifold", MANIFOLD_FILES), ("human", None)],
        outputs=[("figure", None)],
    )
    p.add_argument("--manifold", required=True, type=Path, metavar="DIR", help="manifold folder (manifold build)")
    p.add_argument(
        "--human", required=True, type=Path, metavar="CSV", help="the human space's coords.csv (study embed)"
    )
    p.add_argument(
        "--figure",
        type=Path,
        metavar="PNG",
        help="figure to write (default: compare_human_<manifold folder>.png beside --human)",
    )
    _mantel_options(p)
