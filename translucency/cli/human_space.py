"""``translucency study embed`` and ``translucency manifold compare-human``: the human perceptual space.

In a module of their own (both groups), so that the study and manifold parsers stay as they are.
"""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["register"]

# translucency.analysis.ordinal_embedding.EMBEDDING_METHODS and studies.triplets.embedding.EMBED_FORMATS,
# spelled out so that building the parser imports neither (tests/studies/test_embedding.py checks them).
EMBEDDING_METHOD_NAMES = ("soe", "tste", "ckl")
EMBED_FORMAT_NAMES = ("study", "lagunas2019")


def _format_embed(result: dict) -> str:
    label = " (SIMULATED answers)" if result.get("simulated") else ""
    return (
        f"human space{label}: {result['method']} in {result['dims']} dimensions, {result['materials']} materials\n"
        f"train_accuracy {result['train_accuracy']:.3f} on {result['train_triplets']} triplets "
        f"({result['train_ties']} ties left out), {result['train_votes']} votes\n"
        f"test_accuracy {result['test_accuracy']:.3f} on {result['test_triplets']} held-out triplets "
        f"({result['test_ties']} ties left out), {result['test_votes']} votes\n"
        f"n_triplets {result['n_triplets']}  n_votes {result['n_votes']}  fit {result['seconds']:.1f} s\n"
        f"wrote {result['coords']}"
    )


def _embed(args: argparse.Namespace) -> dict:
    from translucency.studies.triplets.embedding import embed

    result = embed(
        out=args.out,
        dims=args.dims,
        method=args.method,
        format=args.format,
        responses=args.responses,
        study=args.study,
        data=args.data,
        test_fraction=args.test_fraction,
        seed=args.seed,
        n_init=args.starts,
    )
    result["_text"] = _format_embed(result)
    return result


def _compare_human(args: argparse.Namespace) -> dict:
    from translucency.manifold.human import compare_with_human

    return compare_with_human(
        args.manifold, args.human, permutations=args.permutations, seed=args.seed, figure=args.figure
    )


def register(top: argparse._SubParsersAction, groups: dict) -> None:
    from translucency.cli import add_command, deferred

    STUDY_FILES = deferred("translucency.studies.io", "STUDY_FILES")
    MANIFOLD_FILES = deferred("translucency.manifold.io", "MANIFOLD_FILES")
    EMBEDDING_FILES = deferred("translucency.studies.triplets.embedding", "EMBEDDING_FILES")

    p = add_command(
        groups["study"],
        "embed",
        _embed,
        "the human perceptual space: an ordinal embedding of the materials fitted to the triplet answers",
        inputs=[("responses", None), ("study", STUDY_FILES), ("data", ("*",))],
        outputs=[("out", EMBEDDING_FILES)],
    )
    p.add_argument(
        "data",
        nargs="?",
        type=Path,
        metavar="DIR",
        help="with --format lagunas2019: the data set's folder (train split fitted, test split scored)",
    )
    p.add_argument(
        "--format",
        choices=EMBED_FORMAT_NAMES,
        default="study",
        help="study (--responses and --study, default) or lagunas2019 (DIR)",
    )
    p.add_argument("--responses", type=Path, metavar="CSV", help="responses CSV (study import); controls are left out")
    p.add_argument(
        "--study", type=Path, metavar="DIR", help="the study folder (its stimuli.csv maps stimuli to materials)"
    )
    p.add_argument("--dims", type=int, required=True, metavar="K", help="dimensions of the embedding")
    p.add_argument(
        "--method",
        choices=EMBEDDING_METHOD_NAMES,
        default="soe",
        help="loss: soe (soft ordinal embedding, default), tste (t-STE) or ckl (crowd kernel)",
    )
    p.add_argument(
        "--test-fraction",
        type=float,
        metavar="X",
        help="share of the triplets held out to score the embedding (format study; default 0.2)",
    )
    p.add_argument("--starts", type=int, default=4, metavar="N", help="random starts, the lowest loss kept (default 4)")
    p.add_argument("--seed", type=int, default=0, metavar="K", help="seed of the split and the starts (default 0)")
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
    p.add_argument("--permutations", type=int, default=999, metavar="N", help="Mantel permutations (default 999)")
    p.add_argument("--seed", type=int, default=0, metavar="K", help="seed of the permutations (default 0)")
