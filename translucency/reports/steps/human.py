"""Pipeline step (beyond the paper): the human perceptual space from the study's own triplets.

Demo: an ordinal embedding (:mod:`translucency.studies.triplets.embedding`, SOE, 2-D, 20% of the triplets
held out) of the study materials fitted to the studies step's SIMULATED answers, scored on the
held-out triplets beside every metric's distance matrix (mean over lightings, from the metrics
step) on the same triplets, with each metric's Mantel r to the space and the Procrustes distance
and figure against the manifold step's manifold (``compare-human``). The simulated observers
answer by cubic root distance, so cubic root is the metric the space should resemble most.
With ``config.data_dir`` holding ``lagunas2019``: the human space of its 100 real materials (train
split fitted, test split scored) as the ceiling row beside cubic root's accuracy on that test split.
Runs after the studies, metrics and manifold steps when they are selected (it uses what they
produce, :data:`translucency.reports.plan.STEPS`); its sections sit with the study's.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from translucency.analysis.accuracy import votes_accuracy
from translucency.analysis.mantel import mantel_test
from translucency.analysis.ordinal_embedding import embedding_accuracy
from translucency.manifold.human import (
    compare_with_human,
    human_distances,
    read_human_coords,
)
from translucency.metrics.io import read_distances
from translucency.reports.pipeline import PipelineContext
from translucency.reports.steps.studies import lagunas_cubic_root
from translucency.studies.triplets.embedding import embed_lagunas2019, embed_study

__all__ = ["LAGUNAS_SPACE", "run"]

_ORDER = 32
#: Method and dimensions of the Lagunas ceiling row: the best test accuracy of docs/human-space.json.
LAGUNAS_SPACE = ("tste", 4)


def _matrix_distances(matrix: pd.DataFrame, triplets: pd.DataFrame) -> pd.DataFrame:
    """``d_a``/``d_b`` of each triplet (material ids) read from a labelled distance matrix."""
    m = matrix.copy()
    m.index, m.columns = m.index.astype(str), m.columns.astype(str)
    return triplets.assign(
        d_a=[float(m.at[r, a]) for r, a in zip(triplets["reference"], triplets["candidate_a"])],
        d_b=[float(m.at[r, b]) for r, b in zip(triplets["reference"], triplets["candidate_b"])],
    )


def _simulated_section(ctx: PipelineContext) -> None:
    study = ctx.artifacts.study
    seed = int(ctx.config.seed)
    work = ctx.work_dir / "human_space"
    result = embed_study(study.responses, study.dir, work / "simulated", dims=2, method="soe", seed=seed)
    coords = read_human_coords(result["coords"])
    held_out = result["_test_votes"]
    rows = [
        {
            "space": "human space (SIMULATED observers, soe 2-D)",
            "held_out_majority": result["test_accuracy"],
            "mantel_r_with_human_space": float("nan"),
        }
    ]
    for metric, path in (ctx.artifacts.metrics.distances if ctx.artifacts.metrics is not None else {}).items():
        matrix = read_distances(path)
        scored = votes_accuracy(_matrix_distances(matrix, held_out), metric=metric, n_boot=0)
        mantel = mantel_test(matrix, human_distances(coords), permutations=999, seed=seed)
        rows.append({"space": metric, "held_out_majority": scored.majority, "mantel_r_with_human_space": mantel.r})
    table = pd.DataFrame(rows)
    ranked = table.iloc[1:].sort_values("mantel_r_with_human_space", ascending=False)
    closest = ranked["space"].iloc[0] if len(ranked) else "none"
    paragraphs = [
        "**SIMULATED observers, not people.** Beyond the paper: every triplet answer (r is closer to a than to b) is an "
        "ordinal constraint, and together they place the materials in a space fitted to the answers themselves "
        "(`translucency study embed`: soft ordinal embedding, every test answer, controls left out; docs/human-space.md).",
        f"The {result['materials']} study materials in 2 dimensions, fitted on {result['train_triplets']} triplets "
        f"({result['train_votes']} answers) and scored on {result['test_triplets']} held-out triplets "
        f"({result['test_ties']} tied, left out), as `study accuracy` scores a metric: held-out majority accuracy "
        f"{result['test_accuracy']:.3f} (train {result['train_accuracy']:.3f}). The metrics' rows score their distance "
        "matrices (mean over lightings) on the same held-out triplets.",
        f"The simulated observers answer by cubic root distance; the metric whose distances the space matches best "
        f"(Mantel r, Pearson, 999 permutations, over {result['materials']} materials) is **{closest}**.",
    ]
    figures = []
    if ctx.artifacts.manifold is not None:
        compared = compare_with_human(
            ctx.artifacts.manifold.primary.dir,
            result["coords"],
            seed=seed,
            figure=ctx.report.figure_path("human_space_simulated.png"),
        )
        paragraphs.append(
            f"Against the manifold (`manifold compare-human`, {compared['n']} shared materials): Procrustes distance "
            f"{compared['procrustes']:.3f} (0: the same configuration up to rotation, scale and shift), Mantel r "
            f"{compared['mantel_r']:.3f} (p = {compared['mantel_p']:.3g}). Largest displacement: "
            f"{compared['largest_displacements'][0]['material_id']}."
        )
        figures.append(
            (
                "human_space_simulated.png",
                "The manifold and the SIMULATED observers' space, aligned "
                "(Procrustes); grey: each material's displacement",
            )
        )
    ctx.report.add_section(
        "Human perceptual space (SIMULATED observers)",
        *paragraphs,
        tables=[
            (
                "human_space_simulated",
                table,
                "SIMULATED: held-out majority accuracy of the fitted space and of each metric",
            )
        ],
        figures=figures,
        order=_ORDER,
    )


def _lagunas_section(ctx: PipelineContext, folder: Path) -> None:
    seed = int(ctx.config.seed)
    method, dims = LAGUNAS_SPACE
    result = embed_lagunas2019(
        folder, ctx.work_dir / "human_space" / "lagunas2019", dims=dims, method=method, seed=seed
    )
    study = ctx.artifacts.study
    metric, test = lagunas_cubic_root(ctx, folder, study.lagunas_cubic_root if study is not None else None)
    space = embedding_accuracy(
        read_human_coords(result["coords"]),
        test,
        name=f"human space ({method}, {dims}-D): ceiling",
        n_boot=500,
        seed=seed,
    )
    table = pd.DataFrame(
        [
            {
                "metric": r.metric,
                "majority": r.majority,
                "majority_low": r.majority_ci[0],
                "majority_high": r.majority_ci[1],
                "raw": r.raw,
                "triplets": r.triplets,
                "ties": r.ties,
            }
            for r in (metric, space)
        ]
    )
    ctx.report.add_section(
        "Human perceptual space: Lagunas et al. 2019 (real data)",
        f"The human space of the 100 real materials: {method} in {dims} dimensions fitted on the data set's train split "
        f"({result['train_triplets']} triplets, {result['train_votes']} answers, {result['seconds']:.0f} s) and scored on "
        f"its test split as a metric is: majority accuracy {space.majority:.3f} [{space.majority_ci[0]:.3f}, "
        f"{space.majority_ci[1]:.3f}] over {space.triplets} triplets ({space.ties} tied, left out). It is the "
        "ceiling row: an empirical ceiling (what a distance fitted to people's own answers reaches on unseen triplets), "
        "not a bound (docs/human-space.md, Limits). Opaque MERL materials, not the paper's translucent stimuli; "
        "docs/human-space.md has every method and docs/studies.md the other metrics on this split.",
        tables=[
            (
                "human_space_lagunas2019",
                table,
                "Lagunas et al. 2019 test split: cubic root and the human-space ceiling (95% bootstrap over triplets)",
            )
        ],
        order=_ORDER + 1,
    )


def run(ctx: PipelineContext) -> None:
    """The simulated study's human space (when the studies step ran), and Lagunas' with the data."""
    if ctx.artifacts.study is None:
        ctx.report.add_section(
            "Human perceptual space (SIMULATED observers)", "Skipped: the studies step left no study.", order=_ORDER
        )
    else:
        _simulated_section(ctx)
    data_dir = Path(ctx.config.data_dir) if ctx.config.data_dir else None
    if data_dir is not None and (data_dir / "lagunas2019").is_dir():
        _lagunas_section(ctx, data_dir / "lagunas2019")
