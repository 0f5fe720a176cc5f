"""`translucency report` end to end on tiny settings: --method both writes the ablation table, and
--scheduler sends every render and grid point to a dask cluster (and resumes from the caches)."""

from __future__ import annotations

import json
import warnings

import pandas as pd
import pytest

from translucency.reports.pipeline import TOOLKIT_METHOD, configure, run_pipeline, select_steps

_STEPS = select_steps(["stimuli", "manifold"])


@pytest.mark.slow
def test_method_both_writes_the_ablation_table(tmp_path):
    """Real renders, manifolds, Table 2 and Eq. 5 evaluations; inverse rendering itself (minutes
    per point, tested in tests/manifold/test_inverse.py) is replaced by a recorder, passed in as the
    run's ``ops``, that returns the Eq. 5 start with an error that depends on the recipe, so the
    table's columns can be checked."""
    from translucency.manifold.grid import GridOps
    from translucency.reports.ops import PipelineOps

    recipes = []

    def recorded_invert_at(model, xy, *, recipe, interp_error=None, **kwargs):
        from translucency.manifold.inverse import get_recipe

        recipe = get_recipe(recipe).name  # a name or an InverseRecipe
        recipes.append((recipe, model.blend))
        start = model.parameters_at(xy, method="samples")
        factor = 0.5 if recipe == TOOLKIT_METHOD.recipe else 2.0
        return {
            "x": float(xy[0]),
            "y": float(xy[1]),
            **start.to_dict(),
            "image_error": factor * interp_error,
            "eq5_error": interp_error,
            "optimizer_error": factor * interp_error,
            "returned": "optimizer",
            "seconds": 0.0,
            "iterations": 0,
            "start": "eq5",
            "recipe": recipe,
        }

    known_calls = []

    def recorded_recover_known(model, truths, *, recipe, seed, **kwargs):
        known_calls.append((recipe, len(truths), model.blend, seed))
        return pd.DataFrame(
            [
                {
                    "known": j,
                    "recipe": recipe,
                    "mae": 0.1 + j,
                    "mae_eq5": 0.2,
                    "mae_reduced": 0.05,
                    "mae_reduced_eq5": 0.1,
                    "image_error": 1.0,
                    "eq5_error": 2.0 - 1.5 * j,
                    "rms_error": 0.04,
                    "seconds": 0.0,
                }
                for j in range(seed - 1000, seed - 1000 + len(truths))
            ]
        )

    # no differentiable variant is needed: nothing here inverse-renders
    grid_ops = GridOps(invert_at=recorded_invert_at, require_ad_variant=lambda: None)
    ops = PipelineOps(grid=grid_ops, recover_known=recorded_recover_known)
    cfg = configure(
        "demo",
        method="both",
        materials=7,
        resolution=12,
        spp=4,
        grid_size=3,
        invert=True,
        invert_points=1,
        geometry="sphere",
        generality_geometries=("cube",),
        lightings=("front", "back"),
        cache_dir=tmp_path / "cache",
        known=2,
    )
    result = run_pipeline(cfg, tmp_path / "out", steps=_STEPS, ops=ops)
    table = pd.read_csv(tmp_path / "out" / "tables" / "manifold_ablation.csv")
    assert list(table["variant"]) == [
        "paper",
        "paper + debias",
        "paper + blend",
        "paper + recipe",
        "paper + table2_first_batch",
        "toolkit",
    ]
    toolkit = TOOLKIT_METHOD.recipe
    assert toolkit != "paper" and list(table["recipe"]) == ["paper", "paper", "paper", toolkit, "paper", toolkit]
    assert list(table["blend"]) == ["linear", "linear", "log", "linear", "linear", "log"]
    assert table[["d_P", "interp_error", "invert_error", "table2_cube"]].notna().all().all()
    assert (table["points"] > 0).all()
    # One inversion per recipe and blend (Table 2's samples share the paper's grid); "won" counts error < Eq. 5's.
    own_grid = table[table["variant"] != "paper + table2_first_batch"]
    assert sorted(recipes) == sorted(zip(own_grid["recipe"], own_grid["blend"]))
    assert list(table["invert_won"]) == [0, 0, 0, 1, 0, 1] == list(table["optimizer_won"])
    # Variants that share distances share the manifold, hence d_P and Table 2.
    by = table.set_index("variant")
    assert by.loc["paper", "d_P"] == by.loc["paper + blend", "d_P"] == by.loc["paper + recipe", "d_P"]
    assert by.loc["paper + debias", "table2_cube"] == by.loc["toolkit", "table2_cube"]
    # without a noise target the first batch is every sample: the same Table 2 renders
    assert by.loc["paper + table2_first_batch", "table2_cube"] == by.loc["paper", "table2_cube"]
    assert by.loc["paper", "interp_error"] == by.loc["paper + recipe", "interp_error"]
    assert result["method"] == "both" and len(result["ablation"]) == 6
    md = (tmp_path / "out" / "index.md").read_text()
    assert "## Method" in md and "**blend** (linear -> log)" in md and "left open by the paper" in md
    # The primary (paper) folder keeps the paper's grid; the thickness match is reported.
    grid = pd.read_csv(tmp_path / "out" / "work" / "manifold" / "grid.csv")
    assert set(grid.loc[grid["method"] == "invert", "recipe"]) == {"paper"}
    assert (tmp_path / "out" / "tables" / "manifold_thickness_match.csv").is_file()
    prov = json.loads((tmp_path / "out" / "work" / "manifold" / "provenance.json").read_text())
    assert prov["blend"] == "linear"
    # Known materials are recovered on each method's manifold with its recipe, and summarised.
    # one call per known material (seed 1000 + j, each result kept in its own file so a killed run resumes)
    assert known_calls == [
        ("paper", 1, "linear", 1000),
        ("paper", 1, "linear", 1001),
        (TOOLKIT_METHOD.recipe, 1, "log", 1000),
        (TOOLKIT_METHOD.recipe, 1, "log", 1001),
    ]
    recovery = pd.read_csv(tmp_path / "out" / "tables" / "manifold_recovery.csv")
    assert list(recovery["method"]) == ["paper", "paper", "toolkit", "toolkit"]
    summary = pd.read_csv(tmp_path / "out" / "tables" / "manifold_summary.csv").set_index("quantity")["value"]
    assert float(summary["parameter MAE, 2 known materials (paper 0.14)"]) == pytest.approx(0.6)
    assert float(summary["known materials where the optimiser beat its Eq. 5 start"]) == 1


@pytest.mark.slow
def test_report_scheduler_runs_renders_and_grid_on_a_local_cluster_and_resumes(tmp_path):
    distributed = pytest.importorskip("distributed")
    cfg = configure(
        "demo",
        method="toolkit",
        materials=10,
        resolution=16,
        spp=4,
        grid_size=2,
        invert=False,
        geometry="sphere",
        generality_geometries=("cube",),
        lightings=("front", "back"),
        cache_dir=tmp_path / "cache",
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with distributed.LocalCluster(
            n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
        ) as cluster:
            from dataclasses import replace

            run_pipeline(replace(cfg, scheduler=cluster.scheduler_address), tmp_path / "out", steps=_STEPS)
            prefixes = set(cluster.scheduler.task_prefixes)
            again = run_pipeline(replace(cfg, scheduler=cluster.scheduler_address), tmp_path / "out", steps=_STEPS)
    assert "compute_point" in prefixes and "render_part" in prefixes, prefixes
    stim = json.loads((tmp_path / "out" / "work" / "stimuli" / "provenance.json").read_text())
    assert stim["config"]["scheduler"] == cluster.scheduler_address
    # The second run found everything in the render cache and the grid's point files.
    assert stim["summary"]["rendered"] == 0 and stim["summary"]["cached"] == 20
    generality = json.loads((tmp_path / "out" / "work" / "generality" / "cube_matched" / "provenance.json").read_text())
    assert generality["summary"]["rendered"] == 0 and generality["config"]["scheduler"] == cluster.scheduler_address
    assert again["seconds"]["manifold"] >= 0
