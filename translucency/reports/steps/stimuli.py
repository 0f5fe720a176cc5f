"""Pipeline step: render the stimulus set and add its contact sheet to the report.

Renders ``config.materials`` Halton materials (seed ``config.seed``) on ``config.geometry`` under
``config.lightings`` at ``config.resolution`` and ``config.spp`` into ``work_dir/stimuli`` (cached
in ``config.cache_dir``), and returns that folder and the Mitsuba variant used
(:class:`~translucency.reports.artifacts.StimuliArtifacts`).
"""

from __future__ import annotations

from typing import Any

from pathlib import Path

from translucency.reports.artifacts import StimuliArtifacts
from translucency.reports.pipeline import PipelineConfig, PipelineContext
from translucency.reports.prose import lighting_fill
from translucency.reports.report import save_figure
from translucency.stimuli.batch import PARTS, PREVIEW_EXPOSURE
from translucency.stimuli.io import read_stimulus_set

__all__ = ["run", "contact_sheet", "render_noise_options", "table2_noise_options"]

_ORDER = 10
_FIGURE = "stimuli_contact_sheet.png"


def contact_sheet(stimulus_dir: Path, path: Path) -> Path:
    """Save a grid of the previews of a stimulus set: materials as rows, lightings as columns."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image

    stim = read_stimulus_set(stimulus_dir)
    ids, lightings = stim.material_ids, stim.lightings
    frame = stim.stimuli.set_index(["material_id", "lighting"])
    cell = 1.1
    fig, axes = plt.subplots(
        len(ids), len(lightings), figsize=(cell * len(lightings) + 0.9, cell * len(ids) + 0.4), squeeze=False
    )
    for i, mid in enumerate(ids):
        m = stim.material(mid)
        for j, lighting in enumerate(lightings):
            ax = axes[i][j]
            ax.set_xticks([])
            ax.set_yticks([])
            try:
                preview = frame.loc[(mid, lighting), "preview"]
                ax.imshow(Image.open(stimulus_dir / str(preview)))
            except KeyError:
                ax.set_facecolor("0.85")
            if i == 0:
                ax.set_title(lighting, fontsize=8)
            if j == 0:
                ax.set_ylabel(
                    f"{mid}\nr{m.roughness:.2f} s{m.sigma_t:.3g}\na{m.albedo:.2f} g{m.g:+.2f}",
                    fontsize=5,
                    rotation=0,
                    ha="right",
                    va="center",
                )
    fig.subplots_adjust(
        left=0.9 / (cell * len(lightings) + 0.9), right=0.99, top=0.97, bottom=0.01, wspace=0.04, hspace=0.04
    )
    return save_figure(fig, path, dpi=150)


def render_noise_options(config: PipelineConfig) -> dict:
    """The noise-target options of every stimulus render of a run (none without a target)."""
    if config.noise_target is None:
        return {}
    return {"noise_target": float(config.noise_target), **({"max_spp": int(config.max_spp)} if config.max_spp else {})}


def table2_noise_options(config: PipelineConfig, method: Any) -> dict:
    """The noise-target options of Table 2's renders under ``method``: the stimuli's, or none where
    the method renders them at the first batch alone (``Method.table2_first_batch``)."""
    return {} if method.table2_first_batch else render_noise_options(config)


def run(ctx: PipelineContext) -> StimuliArtifacts:
    """Render the demo stimulus set into ``ctx.work_dir/"stimuli"`` and add its section."""
    config = ctx.config
    out = Path(ctx.work_dir) / "stimuli"
    summary = ctx.ops.render_set(
        out=out,
        count=config.materials,
        seed=config.seed,
        geometry=config.geometry,
        lightings=list(config.lightings),
        resolution=config.resolution,
        spp=config.spp,
        cache_dir=config.cache_dir,
        variant=config.variant,
        show_progress=ctx.show_progress,
        distribution=config.distribution,
        scheduler=config.scheduler,
        envmap=config.envmap,
        **render_noise_options(config),
    )
    contact_sheet(out, ctx.report.figure_path(_FIGURE))
    stimuli = read_stimulus_set(out).stimuli

    table = (
        stimuli.groupby("lighting", sort=False)
        .agg(
            stimuli=("stimulus_id", "size"),
            spp=("spp", "median"),
            seconds_per_image=("render_seconds", "mean"),
            noise_ratio_median=("noise_ratio", "median"),
            noise_ratio_max=("noise_ratio", "max"),
        )
        .reset_index()
    )
    scale = summary["noise_scale"]["values"]
    table["median_distance"] = table["lighting"].map(scale)
    ctx.report.add_section(
        "Stimuli",
        f"{len(stimuli['material_id'].unique())} Halton materials (paper's warps, seed {config.seed}) on "
        f"`{config.geometry}` under {', '.join(config.lightings)} lighting, {config.resolution} x "
        f"{config.resolution} px, "
        + (
            f"{config.spp} spp"
            if config.noise_target is None
            else f"{config.spp} spp at first, then more samples until every stimulus's noise ratio is at most "
            f"{config.noise_target:g} (at most {summary.get('max_spp') or config.max_spp} spp; median "
            f"{float(stimuli['spp'].median()):g}, max {int(stimuli['spp'].max())})"
        )
        + f" in {PARTS} independent parts, Mitsuba `{summary['variant']}`, "
        f"fill light {lighting_fill(config.envmap)}, "
        f"volpath with unbounded depth, rough dielectric with the {summary['distribution']} distribution. {summary['rendered']} stimuli rendered and {summary['cached']} "
        f"taken from the cache in {summary['seconds']:.1f} s. Previews are sRGB at exposure "
        f"{PREVIEW_EXPOSURE:+.0f} EV (linear radiance 1 is white).",
        "Noise ratio: the expected cubic root distance between two independent renders of a stimulus "
        "(sqrt(2 x noise_cubic_root), from its parts) as a fraction of the median debiased distance "
        "between different materials under the same lighting.",
        tables=[("stimuli_noise", table, "Render noise and time per lighting")],
        figures=[
            (_FIGURE, "Contact sheet: materials (rows; roughness r, sigma_t s, albedo a, g) x lightings (columns)")
        ],
        order=_ORDER,
    )
    return StimuliArtifacts(dir=out, variant=summary["variant"])
