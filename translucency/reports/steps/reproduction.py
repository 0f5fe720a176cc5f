"""Pipeline step: Figure 3 judged without render noise, Figure 4's trends, and the run's summary.

Reads what the manifold step left per method (``ctx.artifacts.manifold``). With
``config.judge_spp`` it judges every inverse-rendered grid point again where the method returned
other parameters than Eq. 5's (where it returned Eq. 5 the difference is 0 by construction, and
nothing is rendered): the Eq. 5 parameters and the returned ones are rendered with the debiased estimator
(:func:`translucency.manifold.inverse.evaluate_error_debiased`: two independent halves of
``judge_spp`` samples) under ``config.judge_seeds`` fresh seeds (none a fit's, an evaluation's or a
selection's seed of that point), and each point is below, tied with or above Eq. 5
(:func:`translucency.analysis.figure3.judge_differences`: a two-sided paired t-test at
:data:`~translucency.analysis.figure3.JUDGE_ALPHA`; across the grid a Wilcoxon signed-rank test,
:func:`~translucency.analysis.figure3.grid_wilcoxon`). Every judgement is its own JSON file under ``MDIR/judge_points/`` (named by a hash of
what decides it), so a killed run resumes and a second run renders nothing. The judgements render
in this process, or with a ``--scheduler`` on its workers, a point each (the files are written
here either way).

Then the rank correlations of Figure 4's reduced parameters with the manifold's axes
(:func:`translucency.analysis.figure3.reduced_parameter_trends`), and the run's summary (the
fields of ``paper-count.json``: :func:`run_summary`), written to ``work_dir/reproduction.json``
and returned (``ctx.artifacts.reproduction`` for the steps after it).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import replace
from functools import partial
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pandas as pd

from translucency._io import atomic_write_json, ensure_writable_dir, read_provenance
from translucency._progress import progress
from translucency.stimuli.workers import default_workers
from translucency.analysis.figure3 import (
    JUDGE_ALPHA,
    VERDICTS,
    figure4_claims,
    grid_wilcoxon,
    judge_differences,
    with_start_ties,
    reduced_parameter_trends,
    verdict_counts,
)
from translucency._dask import results_to_files
from translucency.errors import ManifoldError
from translucency.manifold.grid import point_targets, render_context, stimulus_scene_options
from translucency.manifold.grid.points import _cached_context, _cached_model
from translucency.manifold.io import manifold_stimuli_dir
from translucency.manifold.inverse import (
    DEBIASED_SEED_OFFSET,
    evaluate_error_debiased,
    SeedPlan,
    evaluation_seeds,
    selection_seeds,
)
from translucency.manifold.model import load_manifold
from translucency.reports.paper_values import PAPER_D_P, PAPER_KNOWN, PAPER_TABLE2
from translucency.reports.artifacts import ManifoldArtifacts
from translucency.reports.pipeline import (
    PipelineConfig,
    PipelineContext,
    methods_of,
    metric_weights_record,
)
from translucency.reports.prose import lighting_fill
from translucency.reports.steps.stimuli import table2_noise_options
from translucency.stimuli.io import read_stimulus_set
from translucency.stimuli.lighting import file_sha256
from translucency.stimuli.materials import PARAMETERS, Material, luminance

__all__ = [
    "run",
    "judge_seeds",
    "inverted_points",
    "table2_samples",
    "judge_grid",
    "figure4_points",
    "run_summary",
    "SUMMARY_FILE",
    "JUDGE_DIR",
]

_ORDER = 45
SUMMARY_FILE = "reproduction.json"
JUDGE_DIR = "judge_points"
#: Bumped when what a judgement file holds changes.
_JUDGE_SCHEME = 1


def judge_seeds(point_seed: int, count: int, recipe: str, n_lightings: int, renders: int = 2) -> list[int]:
    """``count`` seeds for the noise-free judgements of the point whose fit used ``point_seed``.

    Each seed's ``renders`` renders per lighting (seeds ``seed + j * DEBIASED_SEED_OFFSET + k`` for
    render j and lighting k: two as in
    :func:`~translucency.manifold.inverse.evaluate_error_debiased`, four as in
    :func:`~translucency.manifold.inverse.evaluate_error_extrapolated`) use no seed of that point's
    fit, evaluation or selection, nor another judgement's, so the judgements are fresh.
    """
    taken = evaluation_seeds(point_seed, n_lightings) | selection_seeds(point_seed, n_lightings)
    taken.update(SeedPlan.draw(point_seed, recipe, n_lightings).all())
    # the seeds of one judgement's renders, relative to its base (evaluate_error_debiased's convention)
    offsets = [j * DEBIASED_SEED_OFFSET + k for j in range(renders) for k in range(n_lightings)]
    seeds: list[int] = []
    retry = 0
    while len(seeds) < count:
        digest = hashlib.blake2b(repr(("judge", int(point_seed), len(seeds), retry)).encode(), digest_size=8).digest()
        base = min(int.from_bytes(digest, "little") & 0x7FFFFFFF, 0x7FFFFFFF - max(64, max(offsets) + 1))
        renders = {base + o for o in offsets}
        if renders & taken:
            retry += 1
            continue
        taken |= renders
        seeds.append(base)
    return seeds


def _material(row: dict[str, Any], prefix: str, where: str) -> Material:
    values = {p: row.get(f"{prefix}{p}") for p in PARAMETERS}
    if any(v is None or (isinstance(v, float) and math.isnan(v)) for v in values.values()):
        values = {p: row[p] for p in PARAMETERS}
    return Material.from_mapping(values, where=where)


def _judge_key(fields: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(fields, sort_keys=True, default=str).encode()).hexdigest()[:20]


def _judged(
    model: Any,
    context: Any,
    point: int,
    xy: tuple[float, float],
    eq5: Material,
    inverse: Material,
    spp: int,
    point_seeds: list[int],
    evaluate: Callable[..., float] = evaluate_error_debiased,
) -> dict[str, Any]:
    """One point's judgement record: the errors (by ``evaluate``: the debiased estimator) of its
    Eq. 5 and inverse parameters, a seed each."""
    targets = point_targets(model, xy)
    geometry, scene = context.geometry, context.evaluation
    errors = {
        name: [evaluate(targets, m, geometry, spp=int(spp), seed=s, **scene) for s in point_seeds]
        for name, m in (("eq5", eq5), ("inverse", inverse))
    }
    return {
        "point": point,
        "x": xy[0],
        "y": xy[1],
        "spp": int(spp),
        "seeds": point_seeds,
        "eq5": errors["eq5"],
        "inverse": errors["inverse"],
    }


def _judged_on_worker(mdir: str, *args: Any, **kwargs: Any) -> dict[str, Any]:
    """:func:`_judged` on a dask worker, with the manifold and its render context (the mesh) that
    the worker's grid points loaded: once per worker process, not once per point."""
    return _judged(_cached_model(mdir), _cached_context(mdir, None), *args, **kwargs)


def inverted_points(manifold: ManifoldArtifacts) -> list[tuple[int, tuple[float, float], Material, Material]]:
    """``(point, (x, y), Eq. 5 parameters, returned parameters)`` of each inverse-rendered grid point
    (its ``invert`` row of ``grid.csv`` and the point's ``interp`` row)."""
    grid = manifold.grid
    invert = grid[grid["method"].astype(str) == "invert"]
    interp = grid[grid["method"].astype(str) == "interp"].set_index("point")
    pairs = []
    for row in invert.to_dict("records"):
        point = int(row["point"])
        where = f"{manifold.dir}/grid.csv point {point}"
        pairs.append(
            (
                point,
                (float(row["x"]), float(row["y"])),
                _material(interp.loc[point].to_dict(), "", where),
                _material(row, "", where),
            )
        )
    return pairs


def judge_grid(
    manifold: ManifoldArtifacts,
    *,
    spp: int,
    seeds: int,
    seed: int,
    recipe: str,
    scheduler: str | None = None,
    show_progress: bool | None = None,
    evaluate: Callable[..., float] = evaluate_error_debiased,
) -> pd.DataFrame:
    """Noise-free judgements (one row per inverted point and seed: ``point, x, y, seed, eq5, inverse``)
    of a method's grid, from ``MDIR/judge_points`` where already computed; the missing ones in this
    process, or a point each on the workers of the dask ``scheduler``.

    The Eq. 5 parameters are the point's ``interp`` row; the inverse-rendered ones those the
    ``invert`` row returned (its ``roughness`` ... ``g``: Figure 3's inverse rendering is what the
    method returns; where a recipe's acceptance test refused, the start). Its ``opt_*`` columns,
    the optimiser's own result, are what the recipes without a test returned, so their judgements
    are the same files. A point whose returned parameters are Eq. 5's is not rendered (no rows):
    under common seeds its difference is 0 by construction
    (:func:`~translucency.analysis.figure3.with_start_ties` adds it to the verdicts).
    ``evaluate`` renders and scores each judgement (the debiased estimator; a test passes a fake).
    """
    pairs = [pair for pair in inverted_points(manifold) if pair[3] != pair[2]]
    if not pairs:
        return pd.DataFrame(columns=["point", "x", "y", "seed", "eq5", "inverse"])
    model = load_manifold(manifold.dir)
    scene = stimulus_scene_options(manifold_stimuli_dir(model.root))  # for the keys; no mesh loaded
    stamp = str(read_provenance(manifold.dir).get("inputs_hash"))
    folder = ensure_writable_dir(Path(manifold.dir) / JUDGE_DIR)
    jobs = []  # (file, _judged's arguments after the model and context)
    for point, xy, eq5, inverse in pairs:
        point_seeds = judge_seeds(int(seed) + point, int(seeds), recipe, len(model.lightings))
        fields = {
            "scheme": _JUDGE_SCHEME,
            "x": repr(xy[0]),
            "y": repr(xy[1]),
            "eq5": eq5.to_dict(),
            "inverse": inverse.to_dict(),
            "spp": int(spp),
            "seeds": point_seeds,
            "stamp": stamp,
            **scene,
        }
        if "envmap" in scene:  # the map's bytes decide the renders, not where it lies
            fields["envmap"] = file_sha256(scene["envmap"])
        jobs.append((folder / f"{_judge_key(fields)}.json", (point, xy, eq5, inverse, int(spp), point_seeds)))
    todo = [(path, args) for path, args in jobs if not path.is_file()]
    if scheduler and todo:
        results_to_files(
            scheduler,
            [(path, partial(_judged_on_worker, evaluate=evaluate), (str(manifold.dir), *args)) for path, args in todo],
            ManifoldError,
            what="judging",
            progress=lambda items, total: progress(items, total=total, desc="judge", enabled=show_progress),
        )
    elif todo:
        # one judgement at a time here: its renders may use every core (the same bits)
        context = replace(render_context(model), workers=default_workers())
        for path, args in progress(todo, total=len(todo), desc=f"judge {manifold.method}", enabled=show_progress):
            atomic_write_json(path, _judged(model, context, *args, evaluate=evaluate))
    rows = []
    for path, (point, xy, *_rest) in jobs:
        record = json.loads(path.read_text())
        rows += [
            {"point": point, "x": xy[0], "y": xy[1], "seed": s, "eq5": e, "inverse": i}
            for s, e, i in zip(record["seeds"], record["eq5"], record["inverse"])
        ]
    return pd.DataFrame(rows)


def point_brightness(mdir: str | Path, points: pd.DataFrame) -> tuple[np.ndarray, str]:
    """The mean linear luminance (Rec. 709 Y) of each point's Eq. 3 images, mean over lightings, over
    the object's pixels (the stimulus set's mask), and where it was measured (``object``, or
    ``image`` for a set without a mask of the images' size)."""
    model = load_manifold(mdir)
    size = model.images(model.lightings[0]).shape[1:3]
    mask = read_stimulus_set(manifold_stimuli_dir(model.root)).object_mask()
    if mask is None or mask.shape != size or not mask.any():
        mask = np.ones(size, dtype=bool)
        where = "image"
    else:
        where = "object"
    values = [
        np.mean([luminance(model.image_at(xy, light)[..., :3])[mask].mean() for light in model.lightings])
        for xy in points[["x", "y"]].to_numpy(dtype=float)
    ]
    return np.asarray(values, dtype=float), where


def figure4_points(grid: pd.DataFrame) -> pd.DataFrame:
    """The rows Figure 4 draws: the inverse-rendered points (their returned parameters), else Eq. 5's."""
    invert = grid[grid["method"].astype(str) == "invert"]
    return invert if len(invert) else grid[grid["method"].astype(str) == "interp"]


def _plain_counts(grid: pd.DataFrame) -> dict[str, Any]:
    """Figure 3 as the grid judged it: one plain render per point at the stimuli's spp."""
    invert = grid[grid["method"].astype(str) == "invert"]
    if invert.empty or not {"optimizer_error", "eq5_error"} <= set(invert.columns):
        return {"points": 0, "below": 0, "not_below": 0, "mean_eq5": math.nan, "mean_inverse": math.nan}
    opt, eq5 = invert["optimizer_error"].astype(float), invert["eq5_error"].astype(float)
    return {
        "points": int(len(invert)),
        "below": int((opt < eq5).sum()),
        "not_below": int((opt >= eq5).sum()),
        "mean_eq5": float(eq5.mean()),
        "mean_inverse": float(opt.mean()),
    }


def _known(recovery: pd.DataFrame | None) -> dict[str, Any]:
    if recovery is None or recovery.empty:
        return {"materials": 0, "mae": math.nan, "image_error": math.nan}
    return {
        "materials": int(len(recovery)),
        "mae": float(recovery["mae"].mean()),
        "mae_eq5": float(recovery["mae_eq5"].mean()),
        "mae_reduced": float(recovery["mae_reduced"].mean()),
        # per RGB value, as the paper's 0.048 appears to be (docs/inverse-rendering.md, section 4)
        "image_error": float(recovery["rms_error"].mean()),
        "image_error_l2": float(recovery["image_error"].mean()),
        # per RGB value over the object's pixels only (NaN without a mask): the background dilutes the above
        "image_error_object": float(recovery["rms_error_object"].mean())
        if "rms_error_object" in recovery.columns
        else math.nan,
        "optimizer_below_eq5": int((recovery["image_error"] < recovery["eq5_error"]).sum()),
    }


def table2_samples(config: PipelineConfig, method: Any) -> dict[str, Any]:
    """The samples of Table 2's other geometries under ``method``: the first batch's ``spp``, and the
    ``noise_target`` and ``max_spp`` of :func:`~translucency.reports.steps.stimuli.table2_noise_options`
    (None where they get no more)."""
    options = table2_noise_options(config, method)
    return {"spp": int(config.spp), "noise_target": options.get("noise_target"), "max_spp": options.get("max_spp")}


def run_summary(ctx: PipelineContext, differences: dict[str, pd.DataFrame], trends: dict[str, dict]) -> dict[str, Any]:
    """The fields of ``paper-count.json`` from this run (``wall_s`` is the reproduce runner's);
    ``differences``: per judged method, :func:`~translucency.analysis.figure3.judge_differences` of its
    judgements."""
    config = ctx.config
    manifolds = ctx.artifacts.manifold
    primary = manifolds.primary
    stimuli = read_stimulus_set(ctx.artifacts.stimuli.dir).stimuli
    summary: dict[str, Any] = {
        "materials": int(stimuli["material_id"].nunique()),
        "resolution": int(config.resolution),
        "spp": int(stimuli["spp"].median()),
        "spp_detail": _spp_detail(config, stimuli),
        "method": config.method,
        "methods": list(manifolds.methods),
        "geometry": Path(str(config.geometry)).stem,
        "generality_geometries": [Path(str(g)).stem for g in config.generality_geometries],
        "lighting": lighting_fill(config.envmap),
        "envmap": None if config.envmap is None else str(config.envmap),
        # the learned metric's weights of the metrics step (--metric-weights), by content
        "metric_weights": metric_weights_record(config) or None,
        "grid_size": int(config.grid_size),
        "invert_points": config.invert_points,
        "seed": int(config.seed),
        "table2": primary.table2,
        "table2_samples": table2_samples(config, methods_of(config.method)[0]),
        "d_p": primary.d_p,
        "d_p_max": primary.d_p_max,
        # both ways on the same renders: raw distances (the paper's method) and debiased ones
        "d_p_raw": primary.d_p_both.get("raw", {}).get("mean"),
        "d_p_both": primary.d_p_both,
        "known": _known(primary.recovery),
        # the first known_hires of the same materials, targets and evaluations at hires_resolution px
        "known_hires": {**_known(primary.recovery_hires), "resolution": int(config.hires_resolution)},
        "figure3": {},
        "figure3_plain": {},
        "figure4": {},
        "judge": {
            "spp": int(config.judge_spp),
            "seeds": int(config.judge_seeds),
            "estimator": "translucency.manifold.inverse.evaluate_error_debiased",
            # points where the method returned Eq. 5: nothing rendered (a difference of 0 by construction)
            "returned_start": "not rendered",
        },
        "by_method": {},
        "paper": {"d_p": PAPER_D_P, "table2": dict(PAPER_TABLE2), "known": dict(PAPER_KNOWN)},
    }
    for name, art in manifolds.methods.items():
        grid = art.grid
        interp = grid[grid["method"].astype(str) == "interp"]
        summary["figure3_plain"][name] = {
            **_plain_counts(grid),
            "grid_points": int(len(interp)),
            "mean_eq5_all_points": float(interp["image_error"].astype(float).mean()),
        }
        if name in differences:
            summary["figure3"][name] = (
                verdict_counts(differences[name])
                if len(differences[name])
                else {
                    "points": 0,
                    **{v: 0 for v in VERDICTS},
                    "rendered": 0,
                    "mean_eq5": math.nan,
                    "mean_inverse": math.nan,
                }
            )
            invert = grid[grid["method"].astype(str) == "invert"]
            returned = invert["returned"].astype(str) if "returned" in invert else pd.Series([], dtype=str)
            summary["figure3"][name].update(
                alpha=JUDGE_ALPHA,
                # where the recipe returned its start (its acceptance test or final check refused)
                # the difference is 0 by construction: counted apart from the ties the judge found
                returned_start=int((returned == "eq5").sum()),
                kept_result=int((returned == "optimizer").sum()),
                wilcoxon=grid_wilcoxon(differences[name]).to_dict() if len(differences[name]) else None,
                by_point=_by_point(differences[name], dict(zip(invert["point"].astype(int), returned))),
            )
        rows = figure4_points(grid)
        returned = rows["returned"].astype(str) if "returned" in rows.columns else pd.Series(["eq5"] * len(rows))
        summary["figure4"][name] = {
            "source": "inverse rendering" if (grid["method"].astype(str) == "invert").any() else "Eq. 5",
            "points": int(len(rows)),
            "from_optimizer": int((returned == "optimizer").sum()),
            "spearman": trends[name],
        }
        summary["by_method"][name] = {
            "recipe": next(m.recipe for m in methods_of(config.method) if m.name == name),
            "d_p": art.d_p,
            "d_p_max": art.d_p_max,
            "d_p_both": art.d_p_both,
            "table2": art.table2,
            "known": _known(art.recovery),
            "known_hires": {**_known(art.recovery_hires), "resolution": int(config.hires_resolution)},
            "manifold": str(Path(art.dir).name),
        }
    return summary


def _spp_detail(config: Any, stimuli: pd.DataFrame) -> dict[str, Any]:
    """The stimuli's samples: the first batch, what the noise target added, and the noise ratios."""
    return {
        "first_batch": int(config.spp),
        "median": float(stimuli["spp"].median()),
        "min": int(stimuli["spp"].min()),
        "max": int(stimuli["spp"].max()),
        "noise_target": config.noise_target,
        "max_spp": config.max_spp,
        "noise_ratio_median": float(stimuli["noise_ratio"].median()) if "noise_ratio" in stimuli else None,
        "noise_ratio_max": float(stimuli["noise_ratio"].max()) if "noise_ratio" in stimuli else None,
        "stimuli": int(len(stimuli)),
        # stimuli left above the target at max_spp (render_stimulus_set warns about them)
        "above_target": (
            int((stimuli["noise_ratio"] > config.noise_target).sum())
            if config.noise_target is not None and "noise_ratio" in stimuli
            else None
        ),
    }


def _by_point(verdicts: pd.DataFrame, returned: dict[int, str]) -> list[dict[str, Any]]:
    """Each judged point's ``point`` (its index in the full grid, so its seed), ``verdict``,
    ``difference`` (inverse minus Eq. 5; 0 where Eq. 5 was returned), ``eq5`` and ``inverse``
    (mean debiased errors; NaN where nothing was rendered) and ``returned`` (``eq5`` or
    ``optimizer``, from ``returned`` by point; None where the grid does not say): what another
    run's page needs to count this run at that run's points."""
    if not len(verdicts):
        return []
    return [
        {
            "point": int(row["point"]),
            "verdict": str(row["verdict"]),
            "difference": float(row["difference"]),
            "eq5": float(row["eq5"]),
            "inverse": float(row["inverse"]),
            "returned": returned.get(int(row["point"])),
        }
        for row in verdicts.sort_values("point").to_dict("records")
    ]


def _paragraphs(config: Any, summary: dict[str, Any]) -> list[str]:
    """The section's text: Figure 3's judged counts and Wilcoxon test (or why it is not judged), and
    what Figure 4 is drawn from."""
    return [
        (
            "Figure 3 judged without render noise: "
            + "; ".join(
                f"{m}: of {c['points']} inverse-rendered points {c['below']} below Eq. 5, {c['tie']} tied, {c['above']} above "
                f"(mean debiased error over the {c['rendered']} points where it returned other parameters than Eq. 5: "
                f"{c['mean_inverse']:.4g} against Eq. 5's {c['mean_eq5']:.4g})"
                for m, c in summary["figure3"].items()
            )
            + f", at {config.judge_spp} spp with {config.judge_seeds} fresh seeds "
            f"per point (a two-sided paired t-test at alpha = {JUDGE_ALPHA}). Across the grid, a Wilcoxon signed-rank "
            "test of inverse minus Eq. 5: "
            + "; ".join(
                f"{m}: p = {c['wilcoxon']['p_value']:.3g} (one-sided {c['wilcoxon']['p_value_less']:.3g}), median "
                f"difference {c['wilcoxon']['median_difference']:+.4g} (95 % bootstrap interval "
                f"{c['wilcoxon']['median_low']:+.4g} to {c['wilcoxon']['median_high']:+.4g}); "
                f"{c['returned_start']} points returned Eq. 5 (a difference of 0 by construction)"
                for m, c in summary["figure3"].items()
                if c.get("wilcoxon")
            )
            + "."
        )
        if config.judge_spp
        else "Figure 3 is not judged without render noise in this run (judge_spp 0): its errors are single plain renders "
        "at the stimuli's spp, whose own noise can be as large as the differences (use `translucency reproduce`).",
        "Figure 4 is drawn from "
        + "; ".join(
            f"{m}: {f['source']} at {f['points']} points"
            + (f" ({f['from_optimizer']} from the optimiser)" if f["source"] == "inverse rendering" else "")
            for m, f in summary["figure4"].items()
        )
        + ". The paper (Sec. 4.4.4) describes lower sigma_t* and albedo* towards the glass-like end of a diagonal and "
        "brightness along the horizontal axis mostly following albedo; the table gives those trends as rank correlations "
        "(Isomap's axes have no fixed sign, so compare magnitudes and which axis carries each quantity).",
    ]


def run(ctx: PipelineContext) -> dict[str, Any]:
    """Judge Figure 3 without render noise (with ``judge_spp``), Figure 4's trends, and the summary."""
    config = ctx.config
    methods = methods_of(config.method)
    differences: dict[str, pd.DataFrame] = {}
    trends: dict[str, dict] = {}
    claims: dict[str, dict] = {}
    tables = []
    for method in methods:
        art = ctx.artifacts.manifold.methods[method.name]
        if config.judge_spp:
            with ctx.phases("judging"):
                judged = judge_grid(
                    art,
                    spp=int(config.judge_spp),
                    seeds=int(config.judge_seeds),
                    seed=int(config.seed),
                    recipe=method.recipe,
                    scheduler=config.scheduler,
                    show_progress=ctx.show_progress,
                    evaluate=ctx.ops.evaluate_error_debiased,
                )
            # where the method returned Eq. 5 nothing was rendered: a difference of 0 by construction
            start = [point for point, _, eq5, inverse in inverted_points(art) if inverse == eq5]
            differences[method.name] = with_start_ties(judge_differences(judged) if len(judged) else judged, start)
            if len(judged):
                tables.append(
                    (
                        f"figure3_judged_{method.name}",
                        differences[method.name],
                        f"Figure 3 judged without render noise ({method.name} method, recipe '{method.recipe}'): "
                        f"debiased errors at {config.judge_spp} spp, mean of {config.judge_seeds} fresh seeds; "
                        f"difference = inverse - eq5, its standard error and a two-sided paired t-test (t, p_value); "
                        f"below or above where p < {JUDGE_ALPHA}, else a tie",
                    )
                )
        points = figure4_points(art.grid)
        trends[method.name] = reduced_parameter_trends(points)
        if len(points) < 3:  # a rank correlation needs three points (a run that inverted one or two)
            claims[method.name] = {"untested": f"{len(points)} Figure 4 point(s); a rank correlation needs 3"}
        else:
            brightness, where = point_brightness(art.dir, points)
            claims[method.name] = {
                "brightness": f"mean linear luminance of the Eq. 3 images ({where} pixels), mean over lightings",
                **figure4_claims(points.assign(brightness=brightness)),
            }
    summary = run_summary(ctx, differences, trends)
    summary["figure4_claims"] = claims
    atomic_write_json(Path(ctx.work_dir) / SUMMARY_FILE, summary)
    counts = pd.DataFrame([{"method": m, **c} for m, c in summary["figure3"].items()])
    if len(counts):
        tables.insert(
            0,
            (
                "figure3_judged",
                counts,
                "Figure 3 judged without render noise: points below, tied with and "
                "above Eq. 5 per method, and the mean debiased errors",
            ),
        )
    tables.append(
        (
            "figure4_trends",
            pd.DataFrame([{"method": m, "quantity": q, **rho} for m, t in trends.items() for q, rho in t.items()]),
            "Figure 4's trends: Spearman rank correlation of log10 sigma_t* and albedo* with the manifold's axes and "
            "diagonals, over Figure 4's points",
        )
    )
    paragraphs = _paragraphs(config, summary)
    ctx.report.add_section(
        "Reproduction: Figure 3 without noise, Figure 4's trends", *paragraphs, tables=tables, order=_ORDER
    )
    return summary
