"""Pipeline step: the manifold of the stimulus set, Figures 2-4, stability and Table 2, per method.

For each method of ``config.method`` (:func:`translucency.reports.pipeline.methods_of`) it builds
the manifold of ``ctx.artifacts.stimuli`` from the metrics step's cubic root matrix, debiased
when the method says so and the set has noise estimates (``ctx.artifacts.metrics``' ``debiased``,
else its ``distances``: distances.csv paths; without the metrics step it computes the matrix), with
the method's Eq. 5 blend, into ``work_dir/manifold`` (the first method) or
``work_dir/manifold_<debias>_<blend>`` (the others). Then: leave-one-out stability (d_P); a
``config.grid_size`` grid with parameter interpolation (Eq. 5) plus inverse rendering (Eq. 4, the
method's recipe) when ``config.invert`` (the demo has it off: about half a minute per point on two
cores); and Table 2 over ``config.generality_geometries``, for which the same materials are
rendered (through the render cache) on each geometry, thickness-matched to the reference when the
method says so (``render --match-thickness``).

Under ``method="both"`` the renders are shared and an ablation table is added: the paper's method,
the paper's method with each of the toolkit's departures alone, and the toolkit's method, each with
Table 2, d_P and Figure 3's mean errors. The step returns each method's record and the ablation
(:class:`~translucency.reports.artifacts.ManifoldStepArtifacts`).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any, Sequence

import pandas as pd

from translucency._io import atomic_write_json, ensure_writable_dir, read_provenance
from translucency.manifold.inverse import get_recipe
from translucency.manifold.io import write_grid
from translucency.manifold.model import load_manifold
from translucency.reports.manifold import (
    figure_grid_error,
    figure_manifold_images,
    figure_reduced_parameters,
    figure_stability,
    generality_matrix,
)
from translucency.reports.paper_values import PAPER_D_P, PAPER_KNOWN, PAPER_MATERIALS, PAPER_TABLE2
from translucency.reports.artifacts import ManifoldArtifacts, ManifoldStepArtifacts
from translucency.reports.pipeline import DEPARTURES, PipelineContext, methods_of
from translucency.reports.steps._manifold_work import SharedWork, geometry_label
from translucency.stimuli.materials import sample_materials

__all__ = ["run", "ablation_variants"]

_ORDER = 40


def ablation_variants(methods: tuple) -> list[tuple[str, Any]]:
    """(label, Method) of every variant a run computes: each method, and under paper + toolkit the
    paper's method with each toolkit departure alone (``paper + debias`` ...), in the table's order."""
    if len(methods) == 1:
        return [(methods[0].name, methods[0])]
    paper, toolkit = methods
    out = [(paper.name, paper)]
    for field in DEPARTURES:
        if getattr(paper, field) != getattr(toolkit, field):
            out.append(
                (f"paper + {field}", replace(paper, name=f"paper + {field}", **{field: getattr(toolkit, field)}))
            )
    out.append((toolkit.name, toolkit))
    return out


def _recovery(
    ctx: PipelineContext, shared: Any, methods: Sequence[Any], *, count: int, resolution: int | None = None
) -> pd.DataFrame | None:
    """The first ``count`` of the ``config.known`` known materials recovered on each method's manifold
    with its recipe, from targets at ``resolution`` px (None: the stimuli's)."""
    config = ctx.config
    if not count:
        return None
    # Another Halton seed than the stimulus set's, so that no known material is a sample; the first
    # `count` of config.known's (a Halton prefix), so that the materials at two sizes are the same ones.
    truths = sample_materials(int(config.known), seed=int(config.seed) + 96)[: int(count)]
    at_size = {} if resolution is None else {"resolution": int(resolution)}
    frames = []
    for method in methods:
        mdir = shared.manifold(method).dir
        model = load_manifold(mdir)
        # One known material at a time (seed 1000 + j, as one call for all would give it), each kept in its
        # own file under MDIR/known_points, so that a killed run resumes after the last finished one.
        folder = ensure_writable_dir(Path(mdir) / "known_points")
        stamp = str(read_provenance(mdir).get("inputs_hash"))
        rows = []
        for j, truth in enumerate(truths):
            fields = {
                "truth": truth.to_dict(),
                "recipe": asdict(get_recipe(method.recipe)),
                "seed": 1000 + j,
                "stamp": stamp,
                **at_size,
            }
            key = hashlib.sha256(json.dumps(fields, sort_keys=True, default=str).encode()).hexdigest()[:20]
            path = folder / f"{key}.json"
            if not path.is_file():
                row = (
                    ctx.ops.recover_known(
                        model, [truth], recipe=method.recipe, seed=1000 + j, cache_dir=config.cache_dir, **at_size
                    )
                    .iloc[0]
                    .to_dict()
                )
                atomic_write_json(path, {**row, "known": j})
            rows.append(json.loads(path.read_text()))
        frame = pd.DataFrame(rows)
        frame.insert(0, "method", method.name)
        frames.append(frame)
    return pd.concat(frames, ignore_index=True)


def _recovery_summary(rows: pd.DataFrame) -> list[dict[str, Any]]:
    return [
        {
            "quantity": f"parameter MAE, {len(rows)} known materials (paper {PAPER_KNOWN['mae_128']:g})",
            "value": float(rows["mae"].mean()),
        },
        {"quantity": "parameter MAE of the Eq. 5 starts", "value": float(rows["mae_eq5"].mean())},
        {"quantity": "reduced-parameter MAE (sigma_t*, albedo*)", "value": float(rows["mae_reduced"].mean())},
        {
            "quantity": f"image error per value, known materials (paper {PAPER_KNOWN['image_error_128']:g})",
            "value": float(rows["rms_error"].mean()),
        },
        {
            "quantity": "known materials where the optimiser beat its Eq. 5 start",
            "value": int((rows["image_error"] < rows["eq5_error"]).sum()),
        },
    ]


def _figure3_numbers(grid_frame: pd.DataFrame) -> dict[str, Any]:
    """Mean image error per method and at how many points inverse rendering beat Eq. 5."""
    out: dict[str, Any] = {}
    interp = grid_frame[grid_frame["method"].astype(str) == "interp"].set_index("point")["image_error"]
    out["interp_error"] = float(interp.mean()) if len(interp) else float("nan")
    invert = grid_frame[grid_frame["method"].astype(str) == "invert"].set_index("point")["image_error"]
    out["points"] = int(len(interp))
    if len(invert):
        shared = invert.index.intersection(interp.index)
        out["invert_error"] = float(invert.mean())
        out["invert_won"] = int((invert.loc[shared] < interp.loc[shared]).sum())
    else:
        out["invert_error"], out["invert_won"] = float("nan"), None
    # With keep_start the returned error is at most Eq. 5's by construction: the optimiser's own
    # error against Eq. 5's (fresh, paired renders) is the result.
    rows = grid_frame[grid_frame["method"].astype(str) == "invert"]
    if len(rows) and {"optimizer_error", "eq5_error"} <= set(rows.columns):
        out["optimizer_error"] = float(rows["optimizer_error"].astype(float).mean())
        out["optimizer_won"] = int((rows["optimizer_error"].astype(float) < rows["eq5_error"].astype(float)).sum())
    else:
        out["optimizer_error"], out["optimizer_won"] = float("nan"), None
    return out


def _variant_row(label: str, method: Any, shared: SharedWork) -> dict[str, Any]:
    stability = shared.stability_of(method)
    t2 = shared.generality(method)
    _, grid_frame = shared.grid(method)
    row = {
        "variant": label,
        "debias": method.debias,
        "blend": method.blend,
        "recipe": method.recipe,
        "distribution": method.distribution,
        "match_thickness": method.match_thickness,
        "d_P": stability.procrustes_mean,
        **_figure3_numbers(grid_frame),
    }
    if t2 is not None:
        row.update({f"table2_{g}": r for g, r in zip(t2["geometry"], t2["mantel_r"])})
    return row


def _ablation_table(shared: SharedWork, methods: tuple) -> pd.DataFrame:
    """One row per variant (:func:`ablation_variants`): d_P, Figure 3's mean errors and Table 2."""
    variants = ablation_variants(methods)
    # Cheap work first (manifolds, d_P, Table 2 for every variant), then the grids: the methods
    # themselves before the single-departure variants, so a run cut short has those first.
    for _, m in variants:
        shared.stability_of(m)
        shared.generality(m)
    order = [v for v in variants if v[1] in methods] + [v for v in variants if v[1] not in methods]
    rows = {label: _variant_row(label, m, shared) for label, m in order}
    return pd.DataFrame([rows[label] for label, _ in variants])


def _figure3_caption(method_name: str, invert: bool) -> str:
    """Figure 3's caption: what its panels show for ``method_name``."""
    return (
        f"Figure 3 ({method_name} method): cubic root error between the interpolated image and the render of the "
        "point's parameters"
        + (
            ", parameter interpolation (left) and inverse rendering (right)."
            if invert
            else ", parameter interpolation only (inverse rendering is off in this configuration; "
            "run 'translucency manifold grid --method both' to add it)."
        )
    )


def _figure4(model: Any, grid_frame: pd.DataFrame, path: Path) -> str:
    """Draw Figure 4 to ``path``; its caption."""
    # Figure 4 from the inverse-rendered parameters, as the paper's, wherever any point was inverted
    # (--invert-points may cap them: then only those points are drawn); Eq. 5 only without inversions.
    counts = grid_frame["method"].astype(str).value_counts()
    fig4_method = "invert" if counts.get("invert", 0) else "interp"
    figure_reduced_parameters(model, grid_frame, path, method=fig4_method)
    fig4_source = (
        f"inverse rendering at {counts.get('invert', 0)} of {counts.get('interp', 0)} grid points (points whose "
        "parameters did not come from the optimiser are crossed out)"
        if fig4_method == "invert"
        else "parameter interpolation (Eq. 5): inverse rendering is off in this run"
    )
    return (
        "Figure 4: reduced extinction sigma_t* (log scale) and reduced albedo alpha* over the "
        f"manifold, from {fig4_source}."
    )


def _figures(
    ctx: PipelineContext, shared: SharedWork, methods: tuple, model: Any, grid_frame: pd.DataFrame, stability: Any
) -> list[tuple[str, str]]:
    """Draw Figures 2-4 and the stability figure of the first method (and Figure 3 of the second); (PNG, caption)."""
    config, primary = ctx.config, methods[0]
    figures = []
    figure_manifold_images(
        model, ctx.report.figure_path("manifold_fig2.png"), grid_size=max(6, int(config.grid_size) * 2)
    )
    figures.append(
        (
            "manifold_fig2.png",
            "Figure 2: the manifold (Eq. 3 images at grid points inside the hull; "
            "dark red: hull; yellow dots: the rendered samples), one panel per lighting.",
        )
    )
    figure_grid_error(model, grid_frame, ctx.report.figure_path("manifold_fig3.png"))
    figures.append(("manifold_fig3.png", _figure3_caption(primary.name, config.invert)))
    figures.append(("manifold_fig4.png", _figure4(model, grid_frame, ctx.report.figure_path("manifold_fig4.png"))))
    figure_stability(model, stability.per_material, ctx.report.figure_path("manifold_stability.png"))
    figures.append(
        (
            "manifold_stability.png",
            "Stability: normalised Procrustes distance of each leave-one-out manifold "
            f"to the full one (paper: mean {PAPER_D_P} for {PAPER_MATERIALS} materials on Lucy).",
        )
    )
    if len(methods) > 1:
        other = methods[1]
        other_folder = shared.manifold(other)
        _, other_grid = shared.grid(other)
        figure_grid_error(
            load_manifold(other_folder.dir), other_grid, ctx.report.figure_path(f"manifold_fig3_{other.name}.png")
        )
        figures.append((f"manifold_fig3_{other.name}.png", f"Figure 3 ({other.name} method), on its own manifold."))
    return figures


def _table2_tables(shared: SharedWork, primary: Any, t2: pd.DataFrame | None) -> list[tuple[str, pd.DataFrame, str]]:
    """Table 2 as the paper's matrix and in full, and its geometries' thickness match (none without Table 2)."""
    if t2 is None:
        return []
    tables = [
        (
            "manifold_table2",
            generality_matrix(t2),
            f"Table 2 ({primary.name} method): Mantel r (Pearson) "
            "between the reference geometry's manifold distances and each other geometry's "
            "(paper: " + ", ".join(f"{g} {r}" for g, r in PAPER_TABLE2.items()) + ")",
        ),
        ("manifold_table2_long", t2, "Table 2 in full: Mantel r, permutation p (999, seeded) and shared materials"),
    ]
    matched = {k: v for k, v in shared.thickness_match.items() if v}
    if matched and primary.match_thickness:
        tables.append(
            (
                "manifold_thickness_match",
                pd.DataFrame(
                    [
                        {
                            "geometry": k,
                            "reference": geometry_label(v["reference"]),
                            "reference_p95_thickness": v["reference_thickness"],
                            "geometry_p95_thickness_at_size_1": v["geometry_thickness"],
                            "scale": v["scale"],
                        }
                        for k, v in matched.items()
                    ]
                ),
                "Table 2 geometries thickness-matched to the reference (p95 of the shrinking-ball thickness; scale on the "
                "medium's density, equivalent to shrinking the object with camera and lights)",
            )
        )
    return tables


def _recovery_table(recovery: pd.DataFrame, resolution: int | None = None) -> tuple[str, pd.DataFrame, str]:
    """The known-material recovery table with its caption (``resolution``: its targets' size, None: the stimuli's)."""
    return (
        "manifold_recovery" if resolution is None else f"manifold_recovery_{resolution}px",
        recovery,
        ("" if resolution is None else f"At {resolution} px (targets and evaluations; the fit at its recipe's sizes). ")
        + "Parameter recovery: known materials (another Halton seed than the "
        "set's) rendered like the stimuli and inverted from Eq. 5 at the closest grid point, per method. "
        "mae: mean absolute error of the four parameters in normalised units (roughness and log10 sigma_t "
        "over their bounds, albedo, (g + 1) / 2); mae_reduced: of sigma_t* and albedo*; rms_error: image "
        f"error per RGB value (the paper: MAE {PAPER_KNOWN['mae_128']:g}, error {PAPER_KNOWN['image_error_128']:g} "
        "at 128 px)",
    )


def _ablation_entry(table: pd.DataFrame) -> tuple[str, pd.DataFrame, str]:
    """The ablation table with its caption."""
    return (
        "manifold_ablation",
        table,
        "Ablation on the same renders: the paper's method, the paper's method with "
        "each toolkit departure alone, and the toolkit's method. d_P: mean leave-one-out Procrustes distance "
        f"(paper {PAPER_D_P}); interp_error / invert_error: Figure 3's mean errors; invert_won: points (of `points`) "
        "where inverse rendering beat Eq. 5; table2_*: Mantel r against the reference",
    )


def _method_records(
    shared: SharedWork,
    methods: tuple,
    recovery: pd.DataFrame | None,
    recovery_hires: pd.DataFrame | None,
) -> dict[str, ManifoldArtifacts]:
    """Each method's folder, grid, d_P, Table 2 and recovery rows, by its name."""

    def rows_of(frame: pd.DataFrame | None, method: Any) -> pd.DataFrame | None:
        return None if frame is None else frame[frame["method"] == method.name].reset_index(drop=True)

    records = {}
    for method in methods:
        t2m = shared.generality(method)
        stab = shared.stability_of(method)
        records[method.name] = ManifoldArtifacts(
            method=method.name,
            dir=shared.manifold(method).dir,
            grid=shared.grid(method).frame,
            d_p=float(stab.procrustes_mean),
            d_p_max=float(stab.procrustes_max),
            d_p_both=shared.stability_both_ways(method),
            table2={} if t2m is None else {str(g): float(r) for g, r in zip(t2m["geometry"], t2m["mantel_r"])},
            recovery=rows_of(recovery, method),
            recovery_hires=rows_of(recovery_hires, method),
        )
    return records


def _summary(
    built: dict, stability: Any, grid: dict, grid_frame: pd.DataFrame, recovery: pd.DataFrame | None, primary: Any
) -> pd.DataFrame:
    """The manifold at a glance: its size, d_P, the grid's mean errors and the first method's recovery."""
    figure3 = _figure3_numbers(grid_frame)
    return pd.DataFrame(
        [
            {"quantity": "materials (M)", "value": built["materials"]},
            {"quantity": "Isomap neighbours", "value": built["neighbors"]},
            {"quantity": "hull vertices", "value": built["hull_vertices"]},
            {"quantity": "procrustes_mean (leave-one-out)", "value": stability.procrustes_mean},
            {"quantity": "procrustes_max", "value": stability.procrustes_max},
            {"quantity": "grid points inside the hull", "value": grid["points"]},
            *({"quantity": f"mean image error ({m})", "value": v} for m, v in grid["mean_error"].items()),
            *(
                [{"quantity": "points where inverse rendering won", "value": figure3["invert_won"]}]
                if figure3["invert_won"] is not None
                else []
            ),
            *([] if recovery is None else _recovery_summary(recovery[recovery["method"] == primary.name])),
        ]
    )


def _section_text(
    built: dict, distances_kind: str, primary: Any, invert: bool, stability: Any, table2_note: str
) -> str:
    """The section's paragraph: how the manifold was built and navigated, and its stability."""
    blend_text = (
        "the paper's linear weighted mean of all four parameters"
        if primary.blend == "linear"
        else "sigma_t blended in log space, the others linearly"
    )
    return (
        f"Isomap ({built['neighbors']} neighbours, 2-D) on the {distances_kind} cubic root distances of {built['materials']} materials "
        f"averaged over {', '.join(built['lightings'])} lighting ({primary.name} method); navigation by a triangle kernel over the "
        "5 nearest samples (Eq. 3; width min(r6, r1 + r2), so samples are reproduced exactly and weights vary continuously); "
        f"parameters by Eq. 5 ({blend_text})"
        + (
            f" and by inverse rendering (Eq. 4, recipe '{primary.recipe}')."
            if invert
            else "; inverse rendering is off in this configuration (config.invert = False)."
        )
        + f" Leave-one-out stability: mean normalised Procrustes distance {stability.procrustes_mean:.3g} "
        f"(max {stability.procrustes_max:.3g}, n = {stability.n}); the paper reports {PAPER_D_P} for {PAPER_MATERIALS} materials."
        + table2_note
    )


def run(ctx: PipelineContext) -> ManifoldStepArtifacts:
    """Build, check and draw the manifold of each method; add the report section (and the ablation)."""
    config = ctx.config
    # --neighbors sets both methods' Isomap neighbours (and N of Eq. 3 stays 5); the paper's is 5.
    methods = tuple(replace(m, n_neighbors=int(config.neighbors)) for m in methods_of(config.method))
    primary = methods[0]
    shared = SharedWork(ctx, ctx.artifacts.stimuli.dir, primary)
    table = _ablation_table(shared, methods)

    folder = shared.manifold(primary)
    mdir, built, distances_kind = folder.dir, folder.built, folder.kind
    stability = shared.stability_of(primary)
    grid, grid_frame = shared.grid(primary)
    # Variants sharing the primary's folder (same distances and blend) wrote their grid.csv after it.
    write_grid(mdir, grid_frame)
    model = load_manifold(mdir)
    with ctx.phases("figures"):
        figures = _figures(ctx, shared, methods, model, grid_frame, stability)

    t2 = shared.generality(primary)
    tables = _table2_tables(shared, primary, t2)
    table2_note = "" if t2 is not None else " Table 2 is skipped: no geometry besides the reference was configured."
    with ctx.phases("known materials"):
        recovery = _recovery(ctx, shared, methods, count=config.known)
    recovery_hires = None
    if config.known_hires:
        with ctx.phases(f"known materials at {config.hires_resolution} px"):
            recovery_hires = _recovery(
                ctx, shared, methods, count=config.known_hires, resolution=int(config.hires_resolution)
            )
    if recovery is not None:
        tables.append(_recovery_table(recovery))
    if recovery_hires is not None:
        tables.append(_recovery_table(recovery_hires, int(config.hires_resolution)))
    records = _method_records(shared, methods, recovery, recovery_hires)
    summary = _summary(built, stability, grid, grid_frame, recovery, primary)
    tables.insert(0, ("manifold_summary", summary, f"The manifold at a glance ({primary.name} method)"))
    if len(methods) > 1:
        tables.append(_ablation_entry(table))
    ctx.report.add_section(
        "The manifold of translucent appearance",
        _section_text(built, distances_kind, primary, config.invert, stability, table2_note),
        "The images are renders of this run's stimuli; no simulated data enters this section.",
        tables=tables,
        figures=figures,
        order=_ORDER,
    )
    return ManifoldStepArtifacts(
        methods=records, thickness_match=dict(shared.thickness_match), ablation=table if len(methods) > 1 else None
    )
