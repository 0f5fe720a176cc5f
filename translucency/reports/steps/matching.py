"""Pipeline step: the five metrics ranked on real translucency judgements (Lanza et al. 2022 matching).

Runs only when ``ctx.config.data_dir`` holds ``lanza2021_dynamic``. For every metric that can run
here it evaluates the metric's predicted matches against the people's
(:func:`translucency.studies.matching.evaluate.evaluate_matching_study`), ranks the metrics by ``r_human``
beside the paper's Table 1 ranking, and draws metric value against human mean per cell, one panel
per metric.

Speed: on the 512 x 512 images the five metrics take minutes on two cores, almost all of it in
``ms_ssim``, ``fovvideovdp`` and ``lpips`` (docs/matching.md has the measured seconds). The demo
therefore box-averages the linear images by 4 (128 x 128) before the metrics see them; the paper
scale uses the images as stored. Either way the distances are kept in the render cache
(``--cache``) when one is given, else in the report's ``work/matching/cache``, keyed by image
content, so a second run computes none.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

from translucency._io import atomic_write_csv
from translucency.analysis.matching import paired_difference
from translucency.reports.paper_values import PAPER_TABLE1_MAJORITY  # the ranking beside ours
from translucency.reports.artifacts import MatchingArtifacts
from translucency.reports.pipeline import PipelineContext
from translucency.reports.report import save_figure
from translucency.studies.matching.evaluate import MatchingSet, evaluate_matching_study, read_lanza2021_matching

__all__ = ["run", "PAPER_TABLE1_MAJORITY", "DOWNSAMPLE"]

_ORDER = 31
#: Box-average factor of the matching images per pipeline scale (``config.label``); others: 4.
DOWNSAMPLE = {"paper": 1, "demo": 4}


def _paper_ranks() -> dict[str, str]:
    """Rank by mean majority accuracy over the three lightings; equal means share a rank ("4=")."""
    means = {m: round(float(np.mean(v)), 6) for m, v in PAPER_TABLE1_MAJORITY.items()}
    ranks = {}
    for m, v in means.items():
        rank = 1 + sum(1 for other in means.values() if other > v)
        tied = sum(1 for other in means.values() if other == v) > 1
        ranks[m] = f"{rank}=" if tied else str(rank)
    return ranks


def _ci(result: dict, name: str) -> tuple[float, float]:
    lo, hi = result.get(f"{name}_ci", (None, None))
    return (math.nan if lo is None else lo, math.nan if hi is None else hi)


def _num(value) -> float:
    return math.nan if value is None else float(value)


def ranking_table(results: dict[str, dict]) -> pd.DataFrame:
    """The metrics ranked by ``r_human`` (NaN last), with intervals, the paired difference to the
    first metric (``r_below_first`` and its interval) and the paper's Table 1 rank."""
    paper = _paper_ranks()
    rows = []
    for metric, r in results.items():
        r_lo, r_hi = _ci(r, "r_human")
        m_lo, m_hi = _ci(r, "mae_human")
        rows.append(
            {
                "metric": metric,
                "r_human": _num(r["r_human"]),
                "r_human_low": r_lo,
                "r_human_high": r_hi,
                "mae_human": _num(r["mae_human"]),
                "mae_human_low": m_lo,
                "mae_human_high": m_hi,
                "r_truth": _num(r["r_truth"]),
                "mae_truth": _num(r["mae_truth"]),
                "seconds": float(r["seconds"]),
                "paper_majority_mean": float(np.mean(PAPER_TABLE1_MAJORITY[metric]))
                if metric in PAPER_TABLE1_MAJORITY
                else math.nan,
                "paper_rank": paper.get(metric, ""),
            }
        )
    table = pd.DataFrame(rows)
    table = table.sort_values("r_human", ascending=False, na_position="last", kind="stable").reset_index(drop=True)
    table.insert(0, "rank", np.arange(1, len(table) + 1))
    # The first metric's r_human minus each one's, over the same participant resamples (same seed):
    # the marginal intervals overlap even where the paired difference excludes 0.
    best = results[table.loc[0, "metric"]]["_result"]
    below = [
        paired_difference(best, results[m]["_result"], "r_human") if i else (0.0, (0.0, 0.0))
        for i, m in enumerate(table["metric"])
    ]
    position = table.columns.get_loc("r_human_high") + 1
    table.insert(position, "r_below_first", [d for d, _ in below])
    table.insert(position + 1, "r_below_first_low", [ci[0] for _, ci in below])
    table.insert(position + 2, "r_below_first_high", [ci[1] for _, ci in below])
    return table


def _figure(results: dict[str, dict], path: Path, note: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    metrics = list(results)
    fig, axes = plt.subplots(
        1, len(metrics), figsize=(3.0 * len(metrics), 3.3), squeeze=False, sharex=True, sharey=True
    )
    colours = {"front": "tab:blue", "back": "tab:orange", "side_left": "tab:green"}
    for ax, metric in zip(axes[0], metrics):
        table = results[metric]["_result"].table
        positions = table["match_position"] if "match_position" in table.columns else pd.Series(["cell"] * len(table))
        for position in pd.unique(positions):
            sel = (positions == position).to_numpy()
            ax.scatter(
                table["human_mean"][sel],
                table["metric_value"][sel],
                s=16,
                label=str(position),
                color=colours.get(str(position), "tab:grey"),
            )
        ax.plot([1.5, 7.5], [1.5, 7.5], color="0.6", lw=0.8, ls="--")
        r = results[metric]["r_human"]
        ax.set_title(f"{metric}\nr_human = {'nan' if r is None else f'{r:.2f}'}", fontsize=9)
        ax.set_xlabel("human mean (log2 density)", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0][0].set_ylabel("metric's match (log2 density)", fontsize=8)
    axes[0][-1].legend(fontsize=7, title="match light", title_fontsize=7, loc="upper left")
    fig.suptitle(note, fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)


def _evaluate_metrics(
    ctx: PipelineContext, usable: dict[str, dict], mset: MatchingSet, downsample: int, work: Path, cache_dir: Path
) -> dict[str, dict]:
    """Each usable metric's matching evaluation (its cells table written to ``work``), by metric name."""
    config = ctx.config
    results: dict[str, dict] = {}
    for metric, options in usable.items():
        if metric == "lpips":
            flags = {"lpips_net": options.get("net"), "lpips_weights": options.get("weights")}
        elif metric == "learned":  # its backbone file is --lpips-weights beside --metric-weights
            flags = {"metric_weights": options.get("weights"), "lpips_weights": options.get("backbone_weights")}
        else:
            flags = {}
        result = evaluate_matching_study(
            None,
            metric=metric,
            matching_set=mset,
            downsample=downsample,
            n_boot=1000,
            seed=config.seed,
            cache_dir=cache_dir,
            show_progress=getattr(ctx, "show_progress", None),
            **flags,
        )
        atomic_write_csv(work / f"{metric}_cells.csv", result["_result"].table)
        results[metric] = result
    return results


def _section_paragraphs(results: dict[str, dict], reasons: dict[str, str], downsample: int) -> list[str]:
    """The section's text: what the data is and is not, the statistics, people against the truth, the images."""
    first = next(iter(results.values()))
    size = 512 // downsample
    timing = ", ".join(
        f"{m} {r['seconds']:.1f} s ({r['distances']['computed']} computed, {r['distances']['cached']} cached)"
        for m, r in results.items()
    )
    paragraphs = [
        "**Real human data, but not the paper's.** The paper's Table 1 ranks the metrics on crowd 2AFC "
        "similarity answers about its own translucent stimuli; those answers are not public. This section ranks them "
        f"on the one public set of real translucency judgements at hand: {first['data']} (D. Lanza, B. Masia, A. Jarabo, "
        "SAP 2022; no licence, internal use only). It is an asymmetric matching task: a participant set the density of a "
        "match Lucy under one light until it looked like a static target Lucy under another. The dynamic (video) targets "
        "are not in the data set, and only the match images at the integer log2 densities 2..7 are, of the slider's "
        "0.25 steps. So this measures something related to Table 1 but different: which image the metric finds closest "
        "across a change of lighting, against which density people chose.",
        "Per cell (phase function x target density x match light, 36 cells of 12 trials): the human value is the mean "
        "estimated log2 density; the metric's value is the density of the match image closest to the target, refined to "
        "the vertex of the parabola through the minimum and its neighbours when the minimum is interior. r_human and "
        "mae_human compare the two (Pearson r, mean absolute error in log2 density); r_truth and mae_truth compare the "
        "metric with the true target density. 95% percentile intervals from 1000 resamples of the 12 participants; "
        "r_below_first is the first metric's r_human minus this one's, with its interval over the same resamples "
        "(paired), which is what says whether two metrics differ.",
        f"People against the truth: r = {first['human_r_truth']:.3f} [{first['human_r_truth_ci'][0]:.3f}, "
        f"{first['human_r_truth_ci'][1]:.3f}], MAE = {first['human_mae_truth']:.3f} [{first['human_mae_truth_ci'][0]:.3f}, "
        f"{first['human_mae_truth_ci'][1]:.3f}] log2 density. A metric can agree with people, biases included, without "
        "agreeing with the truth; r_human is the ranking criterion.",
        f"Images: the 512 x 512 sRGB PNGs decoded to linear, box-averaged {downsample} x {downsample} "
        f"({size} x {size}) before the metrics see them"
        + (
            " (the demo's speed choice; the paper scale and "
            "`translucency study evaluate-matching` use the images as stored, see docs/matching.md for that table)"
            if downsample > 1
            else ""
        )
        + ". Seconds for the distances: "
        + timing
        + ".",
    ]
    if reasons:
        paragraphs.append(
            "Metrics left out (cannot run here): " + "; ".join(f"{k} ({v})" for k, v in reasons.items()) + "."
        )
    return paragraphs


def run(ctx: PipelineContext, *, available: Callable[..., tuple[dict, dict]] | None = None) -> MatchingArtifacts | None:
    """Evaluate every usable metric on the lanza2021 matching data; add the section and figure.

    ``available`` gives ``(usable metrics with their options, reasons for the others)`` like
    :func:`translucency.metrics.matrix.available_metrics` (the default); a test passes a shorter list.
    Returns None without the matching data (no section) and where no metric can run (a section says why).
    """
    if available is None:
        from translucency.metrics.matrix import available_metrics as available

    config = ctx.config
    data_dir = Path(config.data_dir) if config.data_dir else None
    if data_dir is None or not (data_dir / "lanza2021_dynamic").is_dir():
        return None
    downsample = DOWNSAMPLE.get(config.label, 4)
    mset = read_lanza2021_matching(data_dir / "lanza2021_dynamic")
    usable, reasons = available(data_dir, metric_weights=config.metric_weights)
    work = ctx.work_dir / "matching"
    # the render cache when given (shared between reports), else the report's own work folder
    cache_dir = Path(config.cache_dir) if config.cache_dir else work / "cache"
    results = _evaluate_metrics(ctx, usable, mset, downsample, work, cache_dir)
    if not results:
        ctx.report.add_section(
            "Metrics on real translucency judgements (Lanza et al. 2022)",
            "Skipped: no metric can run here (" + "; ".join(f"{k}: {v}" for k, v in reasons.items()) + ").",
            order=_ORDER,
        )
        return None
    table = ranking_table(results)
    paragraphs = _section_paragraphs(results, reasons, downsample)
    size = 512 // downsample
    _figure(
        results,
        ctx.report.figure_path("matching_lanza2021.png"),
        f"Lanza et al. 2022, static targets ({size} px): metric's match against human mean per cell; dashed: equality",
    )
    ctx.report.add_section(
        "Metrics on real translucency judgements (Lanza et al. 2022 matching; not the paper's 2AFC data)",
        *paragraphs,
        tables=[
            (
                "matching_lanza2021",
                table,
                "Metrics ranked by r_human on the Lanza et al. 2022 matching data (95% participant-bootstrap intervals), "
                "beside the paper's Table 1 rank (by mean majority accuracy over its three lightings)",
            )
        ],
        figures=[
            ("matching_lanza2021.png", "Metric's match against human mean per cell, one panel per metric (real data)")
        ],
        order=_ORDER,
    )
    return MatchingArtifacts(
        dir=work,
        downsample=downsample,
        ranking=table["metric"].tolist(),
        results={m: {k: v for k, v in r.items() if k != "_result"} for m, r in results.items()},
    )
