"""Inverse rendering (Eq. 4): reparameterisation (fast) and recovery of known parameters (slow)."""

from __future__ import annotations

import inspect
from dataclasses import replace
import math

import numpy as np
import pytest

from translucency.errors import ManifoldError
from translucency.manifold.inverse import (
    RECIPES,
    InverseLevel,
    InverseRecipe,
    get_recipe,
    latent_from_material,
    material_from_latent,
    resize_image,
)
from translucency.stimuli.materials import Material


@pytest.mark.parametrize(
    "m", [Material(0.01, 0.01, 0.0, -0.98), Material(0.6, 10000.0, 1.0, 0.98), Material(0.2, 3.0, 0.5, 0.1)]
)
def test_latents_round_trip_and_stay_in_bounds(m):
    back = material_from_latent(latent_from_material(m))
    assert back.roughness == pytest.approx(m.roughness, abs=1e-5)
    assert math.log(back.sigma_t) == pytest.approx(math.log(m.sigma_t), abs=1e-4)
    assert back.albedo == pytest.approx(m.albedo, abs=1e-5) and back.g == pytest.approx(m.g, abs=1e-5)
    for z in (-50.0, 50.0):
        Material.__post_init__(material_from_latent({k: z for k in ("roughness", "sigma_t", "albedo", "g")}))


def test_sigma_t_latent_is_scaled():
    """At the centre, one latent unit moves log(sigma_t) by ln(1e6)/4 = 3.45 (DESIGN.md's Adam fact)."""
    mid = Material(0.1, 10.0, 0.5, 0.0)
    z = latent_from_material(mid)["sigma_t"]
    lat = latent_from_material(mid)
    lat["sigma_t"] = z + 1e-3
    slope = (math.log(material_from_latent(lat).sigma_t) - math.log(10.0)) / 1e-3
    assert slope == pytest.approx(math.log(1e6) / 4, rel=0.01)


def test_recipes_and_errors():
    assert RECIPES["paper"].levels[0].lr == 0.025 and RECIPES["paper"].iterations == 100
    assert RECIPES["paper"].resolution == 128 and set(RECIPES) == {"paper", "polished", "verified"}
    with pytest.raises(
        ManifoldError, match="unknown inverse-rendering recipe 'fast': choose from paper, polished, verified"
    ):
        get_recipe("fast")
    # the benchmarks' baselines are not shipped recipes
    with pytest.raises(ManifoldError, match="unknown inverse-rendering recipe 'plain'"):
        get_recipe("plain")
    from translucency.manifold.grid import compute_grid
    from translucency.manifold.inverse import DEFAULT_RECIPE, InverseRenderer

    assert DEFAULT_RECIPE == "verified"
    assert RECIPES[DEFAULT_RECIPE].search and all(level.debiased for level in RECIPES[DEFAULT_RECIPE].levels)
    assert inspect.signature(InverseRenderer).parameters["recipe"].default == DEFAULT_RECIPE
    assert inspect.signature(compute_grid).parameters["recipe"].default == DEFAULT_RECIPE
    with pytest.raises(ManifoldError, match="lr=0"):
        InverseLevel(10, 4, 0)
    with pytest.raises(ManifoldError, match="resolution=2"):
        InverseRecipe("x", (InverseLevel(1, 1, 0.1),), resolution=2)


def test_resize_is_an_area_average():
    img = np.arange(16, dtype=np.float32).reshape(4, 4, 1)
    np.testing.assert_allclose(resize_image(img, 2, 2)[..., 0], [[2.5, 4.5], [10.5, 12.5]])


@pytest.mark.slow
def test_recovers_known_parameters_of_a_rendered_sphere(artifacts_dir):
    """32 x 32 sphere under two rigs; albedo and roughness free from a start too dark and too smooth.

    albedo and sigma_t are not both recoverable at this size: with both free the fit ends in the
    similarity valley between them (measured (sigma_t, albedo) = (0.34, 0.64) and (0.21, 0.74) for a
    true (1.0, 0.8), at equal image error), so sigma_t stays fixed here. Tolerances: albedo and
    roughness within 0.1, image error below 60 % of the start's.
    """
    from translucency.images import write_exr
    from translucency.manifold.inverse import InverseRenderer, evaluate_error
    from translucency.stimuli.geometry import load_geometry
    from translucency.stimuli.lighting import get_lighting
    from translucency.stimuli.render import render_image
    from translucency.stimuli.scene import build_scene

    geom = load_geometry("sphere")
    true = Material(0.3, 1.0, 0.8, 0.0)
    targets = {
        light: render_image(build_scene(true, geom, get_lighting(light), width=32, height=32, spp=64), spp=64, seed=3)
        for light in ("side", "back")
    }
    start = Material(0.1, 1.0, 0.4, 0.0)
    recipe = InverseRecipe("test", (InverseLevel(30, 32, 0.05, spp_grad=8),), resolution=32)
    fitted = InverseRenderer(geom, recipe=recipe).fit(targets, start, seed=1, free=("albedo", "roughness"))
    m = fitted.material_
    err_start = evaluate_error(targets, start, geom, spp=64, seed=9)
    err_end = evaluate_error(targets, m, geom, spp=64, seed=9)
    ok = abs(m.albedo - true.albedo) < 0.1 and abs(m.roughness - true.roughness) < 0.1 and err_end < 0.6 * err_start
    if not ok:
        for light, target in targets.items():
            write_exr(artifacts_dir / f"inverse_target_{light}.exr", target)
            write_exr(
                artifacts_dir / f"inverse_fit_{light}.exr",
                render_image(build_scene(m, geom, get_lighting(light), width=32, height=32, spp=64), spp=64, seed=3),
            )
    assert ok, f"recovered {m} (start error {err_start:.3f}, final {err_end:.3f}); true {true}"
    assert fitted.material_.sigma_t == pytest.approx(1.0) and fitted.material_.g == pytest.approx(0.0, abs=1e-9)
    # the seeds the fit rendered with are the listed ones, and none is the evaluation's
    from translucency.manifold.inverse import evaluation_seeds, fit_seeds

    listed = {s for *_, p, a in fit_seeds(1, recipe, 2) for s in (p, a)}
    assert set(fitted.seeds_) == listed and len(fitted.seeds_) == 2 * 30 * 2
    assert not set(fitted.seeds_) & evaluation_seeds(1, 2)
    assert len(fitted.path_) == 30 == len(fitted.loss_history_)


def test_without_a_differentiable_variant_is_one_clear_error():
    from translucency.errors import RenderError
    from translucency.manifold.inverse import require_ad_variant

    def no_llvm(variant=None):
        raise RenderError("variant llvm_ad_rgb needs libLLVM >= 17: run 'apt-get install libllvm19'")

    with pytest.raises(ManifoldError, match="needs Mitsuba's llvm_ad_rgb variant .* libllvm19"):
        require_ad_variant(load_variant=no_llvm)
    with pytest.raises(ManifoldError, match="differentiable Mitsuba variant"):
        require_ad_variant("scalar_rgb")


@pytest.mark.parametrize("recipe", ["paper", "polished", "verified", "plain", "debiased"])
def test_fit_seeds_are_distinct_and_never_an_evaluation_or_selection_seed(recipe):
    from translucency.manifold.inverse import evaluation_seeds, fit_seeds, selection_seeds
    from translucency.manifold.inverse.baselines import BASELINE_RECIPES

    rec = BASELINE_RECIPES.get(recipe) or get_recipe(recipe)
    recipe = rec
    # one render per step and lighting (two on a debiased level), and two per lighting for a line search
    expected = (
        sum((2 if level.debiased else 1) * level.iterations * 3 for level in rec.levels)
        + (3 if rec.search else 0)
        + (3 if rec.polish_check else 0)
        + (3 if rec.final_check else 0)
        + (2 * 3 * rec.accept.replicates if rec.accept else 0)  # four renders per lighting and replicate
    )
    for seed in range(40):
        rows = fit_seeds(seed, recipe, 3)
        assert len(rows) == expected
        used = [s for *_, p, a in rows for s in (p, a)]
        assert len(set(used)) == len(used)  # primal and adjoint apart, every step and lighting apart
        reserved = evaluation_seeds(seed, 3)  # the plain evaluation's and the debiased one's second renders
        assert len(reserved) == 6 and not reserved & set(used) and not selection_seeds(seed, 3) & (set(used) | reserved)
        assert all(0 <= s < 2**31 for s in used + sorted(reserved))
    # the listing depends on the base seed: two points never share a fit's noise
    assert {p for *_, p, _ in fit_seeds(0, recipe, 3)}.isdisjoint({p for *_, p, _ in fit_seeds(1, recipe, 3)})


def test_a_level_checks_its_schedule_and_averaging():
    with pytest.raises(ManifoldError, match="average=1.0"):
        InverseLevel(10, 4, 0.1, average=1.0)
    with pytest.raises(ManifoldError, match="lr_final=-1"):
        InverseLevel(10, 4, 0.1, lr_final=-1)
    paper = RECIPES["paper"]
    # the paper recipe is the paper's and nothing else (Section 4.3)
    assert len(paper.levels) == 1 and paper.levels[0].lr_final == 0 and paper.levels[0].average == 0
    assert not paper.keep_start and not paper.search and not paper.levels[0].debiased


class _ExactModel:
    """A stand-in manifold whose Eq. 3 target is a render of one material and whose Eq. 5 start is
    that very material: no parameters can do better than the start."""

    lightings = ("side",)

    def __init__(self, material, target):
        self.material, self.target = material, target

    def image_at(self, xy, light):
        return self.target

    def parameters_at(self, xy, method="samples"):
        return self.material


@pytest.mark.slow
def test_a_point_the_optimiser_cannot_improve_is_reported_as_such():
    """keep_start may return Eq. 5, but optimizer_error and returned say that the optimiser lost."""
    from translucency.manifold.grid import RenderContext, inverse_summary, invert_at
    from translucency.manifold.inverse import evaluate_error, evaluation_seed
    from translucency.stimuli.geometry import load_geometry
    from translucency.stimuli.lighting import get_lighting
    from translucency.stimuli.render import render_image
    from translucency.stimuli.scene import build_scene

    import pandas as pd

    geom = load_geometry("sphere")
    true = Material(0.2, 5.0, 0.9, 0.0)
    # 1024-spp target and 256-spp evaluations: at 32 spp a 16-px sphere's error is mostly noise
    # (measured: a clear glass sphere then scores better than the true milky one).
    target = render_image(
        build_scene(true, geom, get_lighting("side"), width=16, height=16, spp=1024), spp=1024, seed=5
    )
    model = _ExactModel(true, target)
    # Two huge steps: the optimum leaves the exact start far behind.
    wild = InverseRecipe("wild", (InverseLevel(2, 8, 3.0, spp_grad=4),), resolution=16, keep_start=True)
    context = RenderContext(stimuli=None, width=16, height=16, spp=256, geometry=geom)
    row = invert_at(model, (0.0, 0.0), recipe=wild, context=context, seed=3)
    assert row["optimizer_error"] > row["eq5_error"]
    assert row["returned"] == "eq5" and row["image_error"] == row["eq5_error"]
    assert row["optimizer"] != true.to_dict() and (row["roughness"], row["sigma_t"]) == (true.roughness, true.sigma_t)
    # eq5_error is the Eq. 5 parameters' render under the point's evaluation seed
    assert row["eq5_error"] == pytest.approx(
        evaluate_error({"side": target}, true, geom, spp=256, seed=evaluation_seed(3))
    )
    summary = inverse_summary(pd.DataFrame([{**row, "method": "invert"}]))
    assert summary["beat_eq5"] == 0 and summary["returned"] == {"eq5": 1}
    # without keep_start the optimiser's (worse) parameters come back, and say so
    plain = invert_at(model, (0.0, 0.0), recipe=wild, context=context, seed=3, keep_start=False)
    assert plain["returned"] == "optimizer" and plain["image_error"] == plain["optimizer_error"] > plain["eq5_error"]


def test_a_recipe_checks_its_line_search():
    with pytest.raises(ManifoldError, match="search="):
        InverseRecipe("bad", (InverseLevel(1, 4, 0.1),), search=(-0.5, 1.0))
    with pytest.raises(ManifoldError, match="search_spp"):
        InverseRecipe("bad", (InverseLevel(1, 4, 0.1),), search=(1.0,), search_spp=0)


@pytest.mark.slow
def test_the_line_search_picks_the_best_step_with_its_own_fit_seeds():
    """On a target rendered from the start itself, a search that may return the start (step 0)
    does, or a step whose shared-seed loss is no higher; its seeds are listed fit seeds."""
    from translucency.manifold.inverse import InverseRenderer, evaluation_seeds, fit_seeds
    from translucency.stimuli.geometry import load_geometry
    from translucency.stimuli.lighting import get_lighting
    from translucency.stimuli.render import render_image
    from translucency.stimuli.scene import build_scene

    geom = load_geometry("sphere")
    true = Material(0.2, 5.0, 0.9, 0.0)
    target = render_image(build_scene(true, geom, get_lighting("side"), width=16, height=16, spp=512), spp=512, seed=5)
    # Two wild steps leave the (exact) start far behind; the search compares start, half-way and end.
    recipe = InverseRecipe(
        "wild+search", (InverseLevel(2, 8, 3.0, spp_grad=4),), resolution=16, search=(0.0, 0.5, 1.0), search_spp=64
    )
    fitted = InverseRenderer(geom, recipe=recipe).fit({"side": target}, true, seed=2)
    search = fitted.search_
    assert search["steps"] == [0.0, 0.5, 1.0] and len(search["losses"]) == 3
    assert search["losses"][search["steps"].index(search["chosen"])] == min(search["losses"])
    assert search["chosen"] == 0.0 and fitted.material_.as_array() == pytest.approx(true.as_array(), rel=1e-5)
    listed = {s for *_, p, a in fit_seeds(2, recipe, 1) for s in (p, a)}
    assert set(fitted.seeds_) == listed and not listed & evaluation_seeds(2, 1)


def test_a_recipe_checks_its_polish():
    level = (InverseLevel(1, 4, 0.1),)
    with pytest.raises(ManifoldError, match="polish renders with the line search's seeds"):
        InverseRecipe("bad", level, polish=(0.2,))
    with pytest.raises(ManifoldError, match="polish=.*steps > 0"):
        InverseRecipe("bad", level, search=(0.0,), polish=(0.0,))
    with pytest.raises(ManifoldError, match="polish_evaluations=-1"):
        InverseRecipe("bad", level, search=(0.0,), polish=(0.2,), polish_evaluations=-1)
    with pytest.raises(ManifoldError, match="polish_check checks a polish"):
        InverseRecipe("bad", level, search=(0.0,), polish_check=True)


@pytest.mark.slow
def test_the_polish_goes_downhill_where_the_line_search_keeps_the_start():
    """From a start whose albedo is off, a search that can only return the start (step 0) keeps it;
    the compass polish then moves the albedo latent towards the truth within its budget, every
    kept move lowers the common-seed loss, and it renders with the listed fit seeds only."""
    from translucency.manifold.inverse import InverseRenderer, evaluation_seeds, fit_seeds
    from translucency.stimuli.geometry import load_geometry
    from translucency.stimuli.lighting import get_lighting
    from translucency.stimuli.render import render_image
    from translucency.stimuli.scene import build_scene

    geom = load_geometry("sphere")
    true = Material(0.2, 5.0, 0.9, 0.0)
    target = render_image(build_scene(true, geom, get_lighting("side"), width=16, height=16, spp=256), spp=256, seed=5)
    off = material_from_latent({**latent_from_material(true), "albedo": latent_from_material(true)["albedo"] - 1.0})
    tiny = (InverseLevel(1, 4, 1e-4, spp_grad=1),)  # one step that barely moves
    kept = InverseRenderer(geom, recipe=InverseRecipe("search", tiny, resolution=16, search=(0.0,), search_spp=64)).fit(
        {"side": target}, off, seed=2, free=("albedo",)
    )
    assert kept.search_["polish_moves"] == [] and kept.material_.albedo == pytest.approx(off.albedo, rel=1e-6)
    recipe = InverseRecipe(
        "polish", tiny, resolution=16, search=(0.0,), search_spp=64, polish=(0.5, 0.25), polish_evaluations=8
    )
    # only the albedo free: with all four, sigma_t and g trade against it along the similarity relation
    fitted = InverseRenderer(geom, recipe=recipe).fit({"side": target}, off, seed=2, free=("albedo",))
    search = fitted.search_
    assert {move["parameter"] for move in search["polish_moves"]} == {"albedo"}
    assert search["chosen"] == 0.0 and 0 < search["polish_evaluations"] <= 8
    losses = [search["losses"][0]] + [move["loss"] for move in search["polish_moves"]]
    assert len(losses) > 1 and all(b < a for a, b in zip(losses, losses[1:])) and search["loss"] == losses[-1]
    assert abs(fitted.material_.albedo - true.albedo) < abs(off.albedo - true.albedo) / 2
    listed = {s for *_, p, a in fit_seeds(2, recipe, 1) for s in (p, a)}
    assert set(fitted.seeds_) == listed and not listed & evaluation_seeds(2, 1)

    # The held-out check keeps a polish that is a real improvement, and renders with two more
    # listed seeds per lighting than the search and the polish.
    checked_recipe = replace(recipe, polish_check=True)
    checked = InverseRenderer(geom, recipe=checked_recipe).fit({"side": target}, off, seed=2, free=("albedo",))
    before, after = checked.search_["polish_check"]
    assert checked.search_["polish_kept"] and after < before
    assert abs(checked.material_.albedo - true.albedo) < abs(off.albedo - true.albedo) / 2
    listed_checked = {s for *_, p, a in fit_seeds(2, checked_recipe, 1) for s in (p, a)}
    assert set(checked.seeds_) == listed_checked and len(listed_checked - listed) == 2
    # polish_check_spp: 0 is the search's 64 (the same renders, up to the threads' summation
    # order); 16 renders the check's same seeds with a quarter of the samples
    spelled = InverseRenderer(geom, recipe=replace(checked_recipe, polish_check_spp=64)).fit(
        {"side": target}, off, seed=2, free=("albedo",)
    )
    quarter = InverseRenderer(geom, recipe=replace(checked_recipe, polish_check_spp=16)).fit(
        {"side": target}, off, seed=2, free=("albedo",)
    )
    assert spelled.search_["polish_check"] == pytest.approx(checked.search_["polish_check"], rel=1e-4)
    assert quarter.search_["polish_moves"] and quarter.search_["polish_check"] != pytest.approx(
        checked.search_["polish_check"], rel=1e-3
    )


@pytest.mark.slow
def test_the_polish_check_returns_the_searched_point_when_the_polish_fitted_noise():
    """From the exact material, any move the polish keeps on a 2-spp common-seed loss fits that
    seed's noise; where the held-out renders disagree, the search's point (the start) comes back."""
    from translucency.manifold.inverse import InverseRenderer
    from translucency.stimuli.geometry import load_geometry
    from translucency.stimuli.lighting import get_lighting
    from translucency.stimuli.render import render_image
    from translucency.stimuli.scene import build_scene

    geom = load_geometry("sphere")
    true = Material(0.2, 5.0, 0.9, 0.0)
    target = render_image(build_scene(true, geom, get_lighting("side"), width=16, height=16, spp=256), spp=256, seed=5)
    tiny = (InverseLevel(1, 4, 1e-4, spp_grad=1),)
    recipe = InverseRecipe(
        "noisy polish",
        tiny,
        resolution=16,
        search=(0.0,),
        search_spp=2,
        polish=(0.05,),
        polish_evaluations=6,
        polish_check=True,
        min_improvement=0.0,
    )
    outcomes = set()
    for seed in range(6):
        fitted = InverseRenderer(geom, recipe=recipe).fit({"side": target}, true, seed=seed)
        search = fitted.search_
        if not search["polish_moves"]:
            assert search["polish_check"] is None and fitted.material_.as_array() == pytest.approx(
                true.as_array(), rel=1e-6
            )
            continue
        before, after = search["polish_check"]
        outcomes.add(search["polish_kept"])
        assert search["polish_kept"] == (after < before)
        moved = fitted.material_.as_array() != pytest.approx(true.as_array(), rel=1e-6)
        assert moved == search["polish_kept"]
    assert False in outcomes  # at least one noise-fitted polish was caught


@pytest.mark.slow
def test_a_debiased_level_renders_two_halves_with_listed_seeds():
    from translucency.manifold.inverse import InverseRenderer, evaluation_seeds, fit_seeds
    from translucency.stimuli.geometry import load_geometry
    from translucency.stimuli.lighting import get_lighting
    from translucency.stimuli.render import render_image
    from translucency.stimuli.scene import build_scene

    with pytest.raises(ManifoldError, match="two halves: spp=1"):
        InverseLevel(1, 1, 0.1, debiased=True)
    geom = load_geometry("sphere")
    true = Material(0.3, 1.0, 0.8, 0.0)
    targets = {
        light: render_image(build_scene(true, geom, get_lighting(light), width=16, height=16, spp=64), spp=64, seed=3)
        for light in ("side", "back")
    }
    recipe = InverseRecipe("debiased", (InverseLevel(3, 8, 0.05, spp_grad=4, debiased=True),), resolution=16)
    fitted = InverseRenderer(geom, recipe=recipe).fit(targets, Material(0.1, 1.0, 0.4, 0.0), seed=4)
    listed = {s for *_, p, a in fit_seeds(4, recipe, 2) for s in (p, a)}
    # two renders (primal and adjoint seed each) per lighting and step, none an evaluation's
    assert set(fitted.seeds_) == listed and len(listed) == 3 * 2 * 2 * 2 and not listed & evaluation_seeds(4, 2)
    assert len(fitted.loss_history_) == 3 and all(v >= 0 and math.isfinite(v) for v in fitted.loss_history_)


def test_the_one_sided_product_keeps_the_loss_and_doubles_one_sides_gradient():
    import drjit as dr
    from drjit.llvm.ad import Float

    from translucency.manifold.inverse.fit import one_sided_product

    with pytest.raises(ManifoldError, match="one of a debiased level's halves"):
        InverseLevel(1, 8, 0.1, one_sided=True)
    x = Float([0.1, -0.2, 0.3])
    dr.enable_grad(x)
    diff, diff_b = x * x - 0.05, Float([1.0, 2.0, -3.0])
    term = one_sided_product(diff, diff_b)
    dr.backward(term)
    xs, bs = np.array([0.1, -0.2, 0.3]), np.array([1.0, 2.0, -3.0])
    assert float(term.array[0]) == pytest.approx(float(np.sum((xs**2 - 0.05) * bs)), rel=1e-6)
    assert np.asarray(dr.grad(x)) == pytest.approx(2.0 * bs * 2.0 * xs, rel=1e-6)  # 2 diff_b d(diff)/dx


@pytest.mark.slow
def test_a_one_sided_level_reports_the_two_sided_loss_from_the_same_seeds():
    from translucency.manifold.inverse import InverseRenderer
    from translucency.stimuli.geometry import load_geometry
    from translucency.stimuli.lighting import get_lighting
    from translucency.stimuli.render import render_image
    from translucency.stimuli.scene import build_scene

    geom = load_geometry("sphere")
    true = Material(0.3, 1.0, 0.8, 0.0)
    targets = {
        light: render_image(build_scene(true, geom, get_lighting(light), width=16, height=16, spp=64), spp=64, seed=3)
        for light in ("side", "back")
    }
    level = InverseLevel(3, 8, 0.05, spp_grad=4, debiased=True)
    fits = {
        one_sided: InverseRenderer(
            geom, recipe=InverseRecipe("d", (replace(level, one_sided=one_sided),), resolution=16)
        ).fit(targets, Material(0.1, 1.0, 0.4, 0.0), seed=4)
        for one_sided in (False, True)
    }
    # the first step renders the same primal halves (the second one-sided half has no adjoint pass)
    assert fits[True].loss_history_[0] == pytest.approx(fits[False].loss_history_[0], rel=1e-6)
    assert set(fits[True].seeds_) == set(fits[False].seeds_)
    # the gradients differ (one side's adjoint, with all the adjoint samples), so the steps do
    assert fits[True].loss_history_[1:] != pytest.approx(fits[False].loss_history_[1:], rel=1e-6)
    assert fits[True].material_.as_array() != pytest.approx(Material(0.1, 1.0, 0.4, 0.0).as_array(), rel=1e-3)


@pytest.mark.slow
def test_the_debiased_evaluation_takes_the_renders_noise_out():
    """Against a clean target, a noisy render of the true material has a plain error of about its
    noise; the debiased one is near zero, and a wrong material stays clearly above it."""
    from translucency.manifold.inverse import evaluate_error, evaluate_error_debiased
    from translucency.stimuli.geometry import load_geometry
    from translucency.stimuli.lighting import get_lighting
    from translucency.stimuli.render import render_image
    from translucency.stimuli.scene import build_scene

    geom = load_geometry("sphere")
    true, wrong = Material(0.2, 5.0, 0.9, 0.0), Material(0.2, 5.0, 0.6, 0.0)
    target = {
        "side": render_image(
            build_scene(true, geom, get_lighting("side"), width=16, height=16, spp=2048), spp=2048, seed=5
        )
    }
    plain = evaluate_error(target, true, geom, spp=16, seed=11)
    debiased = evaluate_error_debiased(target, true, geom, spp=16, seed=11)
    assert debiased < 0.5 * plain
    assert evaluate_error_debiased(target, wrong, geom, spp=16, seed=11) > 2 * debiased
    with pytest.raises(ManifoldError, match="two halves: spp=1"):
        evaluate_error_debiased(target, true, geom, spp=1)


def test_the_extrapolated_distance_removes_the_cube_roots_jensen_bias():
    """Quarters of a pixel of mean mu with heavy-tailed render noise (a gamma draw): the debiased
    squared distance D(n) of two halves still carries the cube root's bias (E cbrt(X) < cbrt(mu)),
    larger for the noisier candidate, so at n samples the noisier of two equally distant
    candidates looks closer; 2 D(n) - D(n/2) from the same quarters removes most of it."""
    from translucency.manifold.inverse.search import quartered_distances
    from translucency.metrics.debias import cube_root_transform

    rng = np.random.default_rng(3)
    pixels = 200_000
    target = cube_root_transform(np.full(pixels, 0.5))
    truth = float(np.sum((np.cbrt(0.3) - target) ** 2))

    def quarters(shape: float) -> list[np.ndarray]:  # mean 0.3, variance 0.09 / shape per quarter
        return [rng.gamma(shape, 0.3 / shape, pixels) for _ in range(4)]

    noisy, clean = (quartered_distances(quarters(k), target, transform=cube_root_transform) for k in (1.0, 20.0))
    assert noisy[0] > truth * 1.05 and noisy[1] > noisy[0]  # the bias, larger at half the samples
    extrapolated = [2 * d_n - d_half for d_n, d_half in (noisy, clean)]
    assert abs(noisy[0] - clean[0]) > 4 * abs(extrapolated[0] - extrapolated[1])
    assert all(abs(e - truth) < 0.25 * (noisy[0] - truth) for e in extrapolated)
    flat = quartered_distances([np.full(pixels, 0.3)] * 4, target, transform=cube_root_transform)
    assert flat == pytest.approx((truth, truth))  # no noise: nothing to extrapolate


@pytest.mark.slow
def test_the_extrapolated_evaluation_renders_four_quarters():
    from translucency.manifold.inverse import evaluate_error_extrapolated
    from translucency.stimuli.geometry import load_geometry
    from translucency.stimuli.lighting import get_lighting
    from translucency.stimuli.render import render_image
    from translucency.stimuli.scene import build_scene

    geom = load_geometry("sphere")
    true, wrong = Material(0.2, 5.0, 0.9, 0.0), Material(0.2, 5.0, 0.6, 0.0)
    target = {
        "side": render_image(
            build_scene(true, geom, get_lighting("side"), width=16, height=16, spp=2048), spp=2048, seed=5
        )
    }
    debiased, extrapolated = evaluate_error_extrapolated(target, true, geom, spp=32, seed=11)
    wrong_debiased, wrong_extrapolated = evaluate_error_extrapolated(target, wrong, geom, spp=32, seed=11)
    assert wrong_debiased > 2 * debiased and wrong_extrapolated > 2 * extrapolated
    # the same four renders by hand (quarter j of lighting k: seed + j * DEBIASED_SEED_OFFSET + k):
    # its halves' debiased error is evaluate_error_debiased's estimator, the extrapolation 2 D(n) - D(n/2)
    from translucency.manifold.inverse.search import quartered_distances
    from translucency.manifold.inverse.seeds import DEBIASED_SEED_OFFSET
    from translucency.metrics.debias import cube_root_transform
    from translucency.stimuli.material_renderer import MaterialRenderer

    renderer = MaterialRenderer(geom, resolution=(16, 16), spp=8)
    quarters = [renderer.render(wrong, "side", seed=11 + j * DEBIASED_SEED_OFFSET).astype(np.float64) for j in range(4)]
    d_n, d_half = quartered_distances(
        quarters, cube_root_transform(target["side"][..., :3]), transform=cube_root_transform
    )
    assert (wrong_debiased, wrong_extrapolated) == pytest.approx(
        (math.sqrt(d_n), math.sqrt(2 * d_n - d_half)), rel=1e-12
    )
    assert wrong_extrapolated != pytest.approx(wrong_debiased, rel=1e-3)  # the correction did something
    with pytest.raises(ManifoldError, match="four quarters: spp=2"):
        evaluate_error_extrapolated(target, true, geom, spp=2)


@pytest.mark.slow
def test_an_evaluation_on_the_render_pool_gives_the_same_bits():
    """The lightings' and halves' renders as independent pool jobs (every core) give exactly the
    errors of the one-thread renders in this process."""
    from translucency.manifold.inverse import (
        evaluate_error_debiased,
        evaluate_error_extrapolated,
        evaluate_errors,
    )
    from translucency.stimuli.geometry import load_geometry

    geom = load_geometry("sphere")
    rng = np.random.default_rng(0)
    targets = {light: rng.uniform(0.0, 1.0, (12, 12, 3)).astype(np.float32) for light in ("front", "side")}
    material = Material(0.2, 5.0, 0.8, 0.1)
    mask = np.zeros((12, 12), bool)
    mask[3:9, 3:9] = True
    for workers in (1, 2):
        got = (
            evaluate_errors(targets, material, geom, spp=8, seed=3, masks=(None, mask), workers=workers),
            evaluate_error_debiased(targets, material, geom, spp=8, seed=3, workers=workers),
            evaluate_error_extrapolated(targets, material, geom, spp=8, seed=3, workers=workers),
        )
        if workers == 1:
            one_thread = got
    assert got == one_thread and got[0][0] != got[0][1]


def test_a_recipe_checks_its_final_check():
    with pytest.raises(ManifoldError, match="final_check_spp=1 renders two halves"):
        InverseRecipe("bad", (InverseLevel(1, 4, 0.1),), final_check=True, final_check_spp=1)
    assert RECIPES["polished"].final_check and not RECIPES["paper"].final_check


@pytest.mark.slow
def test_the_final_check_returns_the_start_unless_fresh_renders_confirm_the_result():
    """Wild Adam steps from the exact material end far off: the held-out renders say so and the
    start comes back. From a start whose albedo is off, the polish's result is confirmed and kept.
    Either way the check renders with its own listed fit seeds, none an evaluation's."""
    from translucency.manifold.inverse import InverseRenderer, evaluation_seeds, fit_seeds
    from translucency.stimuli.geometry import load_geometry
    from translucency.stimuli.lighting import get_lighting
    from translucency.stimuli.render import render_image
    from translucency.stimuli.scene import build_scene

    geom = load_geometry("sphere")
    true = Material(0.2, 5.0, 0.9, 0.0)
    target = {
        "side": render_image(
            build_scene(true, geom, get_lighting("side"), width=16, height=16, spp=256), spp=256, seed=5
        )
    }
    wild = InverseRecipe("wild", (InverseLevel(2, 8, 3.0, spp_grad=4),), resolution=16, final_check=True)
    fitted = InverseRenderer(geom, recipe=wild).fit(target, true, seed=2)
    check = fitted.final_check_
    assert not check["kept"] and check["start_loss"] < check["result_loss"]
    assert fitted.material_.as_array() == pytest.approx(true.as_array(), rel=1e-5)
    assert check["result"].as_array() != pytest.approx(true.as_array(), rel=1e-3)  # what it checked was off
    listed = {s for *_, p, a in fit_seeds(2, wild, 1) for s in (p, a)}
    assert set(fitted.seeds_) == listed and not listed & evaluation_seeds(2, 1)
    assert len(listed - {s for *_, p, a in fit_seeds(2, replace(wild, final_check=False), 1) for s in (p, a)}) == 2

    off = material_from_latent({**latent_from_material(true), "albedo": latent_from_material(true)["albedo"] - 1.0})
    polish = InverseRecipe(
        "polish",
        (InverseLevel(1, 4, 1e-4, spp_grad=1),),
        resolution=16,
        search=(0.0,),
        search_spp=64,
        polish=(0.5, 0.25),
        polish_evaluations=8,
        final_check=True,
    )
    kept = InverseRenderer(geom, recipe=polish).fit(target, off, seed=2, free=("albedo",))
    assert kept.final_check_["kept"] and kept.final_check_["result_loss"] < kept.final_check_["start_loss"]
    assert (
        kept.material_ == kept.final_check_["result"]
        and abs(kept.material_.albedo - true.albedo) < abs(off.albedo - true.albedo) / 2
    )
