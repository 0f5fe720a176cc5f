"""Pipeline step: the distance matrix of every available metric on the stimulus set.

Reads the stimulus set of the stimuli step (``ctx.artifacts.stimuli``), writes
``work_dir/distances/<metric>.csv`` (each with ``<metric>.csv.provenance.json``, and a
``provenance.json`` for the folder), adds a section with each metric's seconds and the rank
correlations between the metrics' distances, and returns a
:class:`~translucency.reports.artifacts.MetricsArtifacts`: ``distances = {metric: path}``, when the
set has noise estimates ``debiased = {"cubic_root": path}`` of ``cubic_root_debiased.csv``, and
``options = {metric: options}`` of the metrics it computed, which the studies step scores Table 1
with. Metrics that cannot run here (no torch; no LPIPS backbone weights; ``learned`` without
``config.metric_weights``) are named in the report with the reason, never skipped silently.
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from translucency._io import write_provenance
from translucency.errors import MetricError
from translucency.metrics.matrix import available_metrics
from translucency.reports.artifacts import MetricsArtifacts
from translucency.reports.pipeline import PipelineContext, metric_weights_record
from translucency.reports.report import save_figure
from translucency.stimuli.distances import NOISE_COLUMN, compute_distances

__all__ = ["run", "metric_correlations"]

_ORDER = 20
_FIGURE = "metrics_distance_matrices.png"


def metric_correlations(frames: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """Spearman and Pearson correlations between the off-diagonal distances of every two metrics.

    Returns
    -------
    DataFrame
        Columns ``metric_a, metric_b, spearman, pearson, pairs`` (one row per pair of metrics;
        ``pairs`` is the number of material pairs compared).
    """
    from scipy.stats import pearsonr, spearmanr

    rows = []
    for a, b in itertools.combinations(frames, 2):
        iu = np.triu_indices(len(frames[a]), k=1)
        x = frames[a].to_numpy()[iu]
        y = frames[b].loc[frames[a].index, frames[a].columns].to_numpy()[iu]
        if len(x) < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
            rho = r = float("nan")
        else:
            rho = float(spearmanr(x, y).statistic)
            r = float(pearsonr(x, y).statistic)
        rows.append({"metric_a": a, "metric_b": b, "spearman": rho, "pearson": r, "pairs": len(x)})
    return pd.DataFrame(rows, columns=["metric_a", "metric_b", "spearman", "pearson", "pairs"])


def _matrices_figure(frames: dict[str, pd.DataFrame], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(frames), figsize=(2.4 * len(frames), 2.6), squeeze=False)
    for ax, (name, frame) in zip(axes[0], frames.items()):
        ax.imshow(frame.to_numpy(), cmap="viridis")
        ax.set_title(name, fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.tight_layout()
    return save_figure(fig, path, dpi=130)


def _summary_row(metric: str, options: str, result: Any) -> dict[str, Any]:
    off = result.frame.to_numpy()[np.triu_indices(result.materials, k=1)]
    return {
        "metric": metric,
        "options": options,
        "seconds": round(result.seconds, 2),
        "median_distance": float(np.median(off)) if off.size else float("nan"),
        "max_distance": float(off.max()) if off.size else float("nan"),
    }


def run(ctx: PipelineContext) -> MetricsArtifacts:
    """Compute and write every available metric's matrix; add the report section."""
    stimuli = ctx.artifacts.stimuli.dir
    out_dir = Path(ctx.work_dir) / "distances"
    usable, skipped = available_metrics(ctx.config.data_dir, metric_weights=ctx.config.metric_weights)
    paths: dict[str, Path] = {}
    frames: dict[str, pd.DataFrame] = {}
    summary = []
    for name, options in usable.items():
        try:
            result = compute_distances(
                stimuli, name, out_dir / f"{name}.csv", show_progress=ctx.show_progress, **options
            )
        except MetricError as exc:
            skipped[name] = str(exc)
            continue
        paths[name] = result.out
        frames[name] = result.frame  # the matrix just written: no need to read the CSV back
        shown = ", ".join(f"{k}={Path(v).name if isinstance(v, Path) else v}" for k, v in options.items())
        summary.append(_summary_row(name, shown or "defaults", result))
    debiased: dict[str, Path] = {}
    if "cubic_root" in frames:
        # The header is enough: reading the whole set would hash every EXR once more (image_sha256),
        # and compute_distances below reads and checks it anyway.
        if NOISE_COLUMN in pd.read_csv(Path(stimuli) / "stimuli.csv", nrows=0).columns:
            result = compute_distances(
                stimuli, "cubic_root", out_dir / "cubic_root_debiased.csv", debias=True, show_progress=ctx.show_progress
            )
            debiased["cubic_root"] = result.out
            summary.append(_summary_row("cubic_root (debiased)", "debias=True", result))
    write_provenance(
        out_dir,
        config={
            "stimuli": str(stimuli),
            "metrics": {k: {o: str(v) for o, v in opts.items()} for k, opts in usable.items()},
            "skipped": skipped,
        },
        seeds={"seed": ctx.config.seed},
        variant=ctx.artifacts.stimuli.variant,
        extra={
            "files": {k: v.name for k, v in paths.items()},
            "debiased_files": {k: v.name for k, v in debiased.items()},
            **metric_weights_record(ctx.config),
        },
    )

    tables = [
        (
            "metrics_seconds",
            pd.DataFrame(summary),
            "Distance matrices (mean over lightings): seconds to compute, median and largest distance between materials",
        )
    ]
    figures = []
    if len(frames) >= 2:
        tables.append(
            (
                "metrics_correlations",
                metric_correlations(frames),
                "Rank (Spearman) and linear (Pearson) correlation between the metrics' distances over all material pairs",
            )
        )
    if frames:
        _matrices_figure(frames, ctx.report.figure_path(_FIGURE))
        figures.append(
            (_FIGURE, "Material x material distance matrices (mean over lightings), one colour scale per metric")
        )
    n = len(next(iter(frames.values()))) if frames else 0
    paragraphs = [
        f"Distances between the {n} materials of the stimulus set under every metric that can run here, each the mean "
        "over lightings of the per-lighting matrices (`translucency distances`; files in `work/distances/`). Rendered "
        "images, not simulated. HDR renders are compared as linear radiance (cubic root, anisoshading), display-encoded "
        "(exposure 0, clipped, sRGB: MS-SSIM, LPIPS) or in absolute luminance (FovVideoVDP on pyfvvdp's "
        "`standard_hdr_linear` display, linear 1.0 = 200 cd/m^2); see docs/metrics.md.",
    ]
    if debiased:
        paragraphs.append(
            "cubic_root (debiased): the same matrix with each stimulus's render-noise variance (`noise_cubic_root` of "
            "stimuli.csv) taken out of the squared distances per lighting, `sqrt(max(d^2 - v_i - v_j, 0))` "
            "(`--debias`); the difference of the medians is what render noise adds to a typical distance."
        )
    if "learned" in paths:
        record = metric_weights_record(ctx.config)
        paragraphs.append(
            f"learned: the channel weights of `{record['metric_weights']}` (`--metric-weights`, SHA-256 "
            f"{record['metric_weights_sha256']}; fitted by `translucency study learn-metric`) over LPIPS's frozen backbone."
        )
    if skipped:
        paragraphs.append("Not computed: " + "; ".join(f"**{k}**: {v}" for k, v in skipped.items()))
    ctx.report.add_section("Image metrics", *paragraphs, tables=tables, figures=figures, order=_ORDER)
    return MetricsArtifacts(distances=paths, options={k: usable[k] for k in paths}, debiased=debiased)
