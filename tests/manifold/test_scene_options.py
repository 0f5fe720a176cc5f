"""Inverse rendering renders the stimulus set's scene: its microfacet distribution and its medium
scale (a thickness-matched set's factor on sigma_t), in the fit, in the evaluation and in the cache key."""

from __future__ import annotations


import numpy as np
import pytest

from translucency.errors import ManifoldError, StimulusError
from translucency.manifold import load_manifold
from translucency.manifold.build import build_manifold
from translucency.manifold.grid import compute_point, render_settings, stimulus_scene_options
from translucency.manifold.grid.keys import _point_key
from translucency.manifold.grid.points import _cached_context, _cached_model, _clear_caches
from translucency.stimuli.materials import PARAMETERS, Material


def _record(root, distribution="ggx", scale=0.25):
    """Give a (synthetic) set the provenance a `render --distribution D --match-thickness REF` run writes."""
    from translucency._io import write_provenance

    geometry = {"spec": "sphere", "name": "sphere", "thickness_match": None if scale is None else {"scale": scale}}
    config = {"geometry": geometry}
    if distribution is not None:
        config["distribution"] = distribution
    write_provenance(root, config=config)


def test_render_settings_read_the_sets_distribution_and_scale(synthetic_stimuli, tmp_path):
    build_manifold(synthetic_stimuli, tmp_path / "m")
    model = load_manifold(tmp_path / "m")
    # no provenance (a hand-made set): build_scene's defaults, Beckmann at scale 1
    assert (render_settings(model)["distribution"], render_settings(model)["medium_scale"]) == ("beckmann", 1.0)
    _record(synthetic_stimuli, "ggx", 0.25)
    settings = render_settings(model)
    assert (settings["distribution"], settings["medium_scale"]) == ("ggx", 0.25)
    _record(synthetic_stimuli, "beckmann", None)  # distribution recorded, not thickness-matched
    assert stimulus_scene_options(synthetic_stimuli) == {"distribution": "beckmann", "medium_scale": 1.0}


@pytest.mark.parametrize(
    "distribution, scale, match",
    [("phong", None, "distribution 'phong'"), ("ggx", -2.0, "medium scale -2.0"), ("ggx", "big", "medium scale 'big'")],
)
def test_an_unknown_recorded_value_is_one_clear_error(synthetic_stimuli, distribution, scale, match):
    _record(synthetic_stimuli, distribution, scale)
    with pytest.raises(ManifoldError, match=match) as info:
        stimulus_scene_options(synthetic_stimuli)
    assert "provenance.json" in str(info.value) and "\n" not in str(info.value)


def test_the_inverse_scene_is_the_sets_scene(synthetic_stimuli, tmp_path):
    """compute_point's renderer carries the set's options, and the scene it loads has them (no render)."""
    from translucency.manifold import grid, inverse
    from translucency.stimuli.geometry import load_geometry
    from translucency.stimuli.lighting import get_lighting
    from translucency.stimuli.scene import build_scene

    _record(synthetic_stimuli, "ggx", 0.25)
    build_manifold(synthetic_stimuli, tmp_path / "m")
    _clear_caches()
    mdir = str((tmp_path / "m").resolve())
    model = _cached_model(mdir)
    xy = tuple(map(float, grid.grid_points(model, 3)[0]))
    row = compute_point(mdir, xy, "interp", "polished", seed=3)  # one 8 px evaluation render
    assert np.isfinite(row["image_error"])
    context = _cached_context(mdir, None)  # what compute_point rendered with, and the fit's renderer
    renderer = context.inverse_renderer("polished")
    assert (context.distribution, context.medium_scale) == ("ggx", 0.25)
    assert (renderer.distribution, renderer.medium_scale) == ("ggx", 0.25)

    m, sphere = Material(0.1, 10.0, 0.9, 0.3), load_geometry("sphere")
    d = inverse.inverse_scene_dict(
        m, sphere, "side", 8, 8, distribution=renderer.distribution, medium_scale=renderer.medium_scale
    )
    assert d["obj"]["bsdf"]["distribution"] == "ggx" and d["obj"]["interior"]["scale"] == 0.25
    # the stimuli's scene of the same material, bar the gradient integrator
    stim = build_scene(m, sphere, get_lighting("side"), width=8, height=8, spp=4, distribution="ggx", medium_scale=0.25)
    assert {k: v for k, v in d.items() if k != "integrator"}.keys() == {k for k in stim if k != "integrator"}
    assert d["obj"] == stim["obj"] and d["sensor"]["film"] == stim["sensor"]["film"]
    # the loaded scene the optimiser renders: GGX, and sigma_t's factor among the traversed parameters
    mi = inverse.require_ad_variant()
    scene, params = inverse.inverse_scene(
        mi, sphere, "side", 8, 8, -1, m, distribution=renderer.distribution, medium_scale=renderer.medium_scale
    )
    assert float(np.asarray(params["obj.interior_medium.scale"])) == pytest.approx(0.25)
    obj = next(s for s in scene.shapes() if s.id() == "obj")
    assert "distribution = ggx" in str(obj.bsdf())
    plain, plain_params = inverse.inverse_scene(mi, sphere, "side", 8, 8, -1, m)
    assert plain is not scene and float(np.asarray(plain_params["obj.interior_medium.scale"])) == pytest.approx(1.0)
    with pytest.raises(StimulusError, match="distribution 'phong'"):  # checked before anything renders
        inverse.InverseRenderer(sphere, distribution="phong").fit({"side": np.zeros((8, 8, 3), np.float32)}, m)


def test_the_point_key_changes_with_the_distribution_and_the_scale():
    xy = np.array([0.1, 0.2])
    base = _point_key(xy, "invert", "paper", 0, "stamp")
    assert base == _point_key(xy, "invert", "paper", 0, "stamp", "beckmann", 1.0)  # old point files stay valid
    keys = {
        base,
        _point_key(xy, "invert", "paper", 0, "stamp", "ggx", 1.0),
        _point_key(xy, "invert", "paper", 0, "stamp", "beckmann", 0.25),
        _point_key(xy, "interp", "paper", 0, "stamp", "ggx", 1.0),
        _point_key(xy, "interp", "paper", 0, "stamp"),
    }
    assert len(keys) == 5


@pytest.mark.slow
def test_a_regridded_set_with_another_distribution_is_computed_again(synthetic_stimuli, tmp_path):
    from translucency.manifold.grid import compute_grid

    build_manifold(synthetic_stimuli, tmp_path / "m")
    first = compute_grid(tmp_path / "m", size=3, method="interp", max_points=1, show_progress=False)
    _record(synthetic_stimuli, "ggx", None)
    again = compute_grid(tmp_path / "m", size=3, method="interp", max_points=1, show_progress=False)
    assert first["computed"] == 1 and again["computed"] == 1 and again["cached"] == 0
    assert len(list((tmp_path / "m" / "grid_points").glob("interp-*.json"))) == 2


@pytest.mark.slow
def test_the_true_material_of_a_thickness_matched_set_scores_best_at_the_sets_scale(tmp_path):
    """The evaluation renders the set's scene: the material a thickness-matched set was rendered
    with is closer to its own images at the set's medium scale than at scale 1 (what inverse
    rendering rendered before it read the scale)."""
    from translucency.images import read_image
    from translucency.manifold.inverse import evaluate_error
    from translucency.stimuli.batch import render_stimulus_set
    from translucency.stimuli.geometry import load_geometry
    from translucency.stimuli.io import read_stimulus_set

    truth = Material(0.1, 20.0, 0.9, 0.0)
    out = tmp_path / "s"
    render_stimulus_set(
        [truth],
        out=out,
        geometry="sphere",
        match_thickness="statue",
        lightings=["front", "back"],
        resolution=16,
        spp=64,
        cache_dir=tmp_path / "c",
        distribution="ggx",
        show_progress=False,
    )
    options = stimulus_scene_options(out)
    assert options["distribution"] == "ggx" and 0 < options["medium_scale"] < 1
    stim = read_stimulus_set(out).stimuli
    targets = {row.lighting: read_image(out / row.image) for row in stim.itertuples()}
    sphere = load_geometry("sphere", cache_dir=tmp_path / "c" / "geometry")
    # At the set's scale the render differs from the set's image by noise only: two seeds agree.
    fixed = [evaluate_error(targets, truth, sphere, spp=64, seed=s, **options) for s in (101, 202)]
    assert abs(fixed[0] - fixed[1]) < 0.15 * fixed[0]
    # At scale 1 (sigma_t about 8.6x too dense here) the render is another scene: well above the noise.
    unscaled = evaluate_error(targets, truth, sphere, spp=64, seed=101, distribution="ggx")
    assert unscaled > 1.4 * max(fixed)


def test_the_fit_renders_with_the_renderers_options():
    """Every render of a fit asks for the set's scene (no render: the first one stops the fit)."""
    from dataclasses import replace

    from translucency.manifold.inverse import fit as fit_module
    from translucency.manifold.inverse import get_recipe
    from translucency.manifold.inverse.latents import latent_from_material
    from translucency.stimuli.geometry import load_geometry

    seen = []

    class Stop(Exception):
        pass

    def fake_scene(mi, geometry, lighting, width, height, max_depth, material, **kw):
        seen.append(kw)
        raise Stop

    renderer = fit_module.InverseRenderer(
        load_geometry("sphere"), recipe="polished", distribution="ggx", medium_scale=0.25
    )
    start = Material(0.1, 10.0, 0.9, 0.0)
    state = renderer.fit_state({"side": np.zeros((8, 8, 3), np.float32)}, start, 0, PARAMETERS)
    state = replace(state, load_scene=fake_scene)  # the fit's scenes, faked: nothing renders
    with pytest.raises(Stop):
        fit_module.run_level(state, 0, get_recipe("polished").levels[0], latent_from_material(start))
    assert seen == [{"copies": 1, "distribution": "ggx", "medium_scale": 0.25}]


def test_invert_at_renders_with_its_context(synthetic_stimuli, tmp_path):
    """invert_at fits and evaluates in its render context's scene (the set's when none is given),
    and renders the start's evaluation after the fit (its scenes would slow the fit down)."""
    from translucency.manifold.grid import RenderContext, invert_at
    from translucency.stimuli.geometry import load_geometry

    build_manifold(synthetic_stimuli, tmp_path / "m")
    model = load_manifold(tmp_path / "m")
    seen = []

    class Stop(Exception):
        pass

    def fake_error(targets, material, geometry, *, spp, seed, **scene):
        seen.append((spp, scene))
        raise Stop

    class FakeFit:
        def fit(self, targets, start, *, seed, before_acceptance=None):
            seen.append("fit")
            self.acceptance_, self.material_ = None, start
            return self

    class FittingNothing(RenderContext):  # the context's inverse renderer, faked: nothing renders
        def inverse_renderer(self, recipe):
            return FakeFit()

    context = FittingNothing(
        stimuli=None, width=8, height=8, spp=12, geometry=load_geometry("sphere"), distribution="ggx", medium_scale=0.25
    )
    with pytest.raises(Stop):
        invert_at(model, (0.0, 0.0), context=context, evaluate_error=fake_error)
    with pytest.raises(Stop):
        invert_at(model, (0.0, 0.0), evaluate_error=fake_error)  # the set's own: build_scene's defaults (no provenance)
    assert seen == [
        "fit",
        (12, {"distribution": "ggx", "medium_scale": 0.25}),
        (render_settings(model)["spp"], {"distribution": "beckmann", "medium_scale": 1.0}),
    ]


def test_invert_at_evaluates_eq5_beside_the_fit_with_a_render_pool(synthetic_stimuli, tmp_path):
    """With a render pool (``workers`` > 1: the evaluations render in its processes), Eq. 5's
    evaluation runs while the fit does, since it does not depend on it: the fake fit below waits
    for it to have started (with one worker it would come after the fit, as the test above shows)."""
    import threading

    from translucency.manifold.grid import RenderContext, invert_at
    from translucency.stimuli.geometry import load_geometry

    build_manifold(synthetic_stimuli, tmp_path / "m")
    model = load_manifold(tmp_path / "m")
    init = model.parameters_at((0.0, 0.0), method="samples")
    evaluating, seen = threading.Event(), []

    class Stop(Exception):
        pass

    def fake_error(targets, material, geometry, *, spp, seed, workers, **scene):
        seen.append(("evaluation", material == init, workers))
        evaluating.set()
        return 1.0

    class FakeFit:
        def fit(self, targets, start, *, seed, before_acceptance=None):
            seen.append(("fit saw the evaluation", evaluating.wait(timeout=30)))
            raise Stop

    class FittingNothing(RenderContext):
        def inverse_renderer(self, recipe):
            return FakeFit()

    context = FittingNothing(stimuli=None, width=8, height=8, spp=12, geometry=load_geometry("sphere"), workers=2)
    with pytest.raises(Stop):
        invert_at(model, (0.0, 0.0), context=context, evaluate_error=fake_error)
    assert seen == [("evaluation", True, 2), ("fit saw the evaluation", True)]


@pytest.mark.parametrize("workers", [1, 2])
def test_invert_at_evaluates_the_tested_result_beside_its_acceptance_test(synthetic_stimuli, tmp_path, workers):
    """The result a fit hands its acceptance test is reported whatever the test decides: with a
    render pool its evaluation starts there, while the test renders (the fake test below waits for
    it to have started), and its error is the one reported; with one worker it renders after the
    fit, as before. Either way once, and under the point's evaluation seed."""
    import threading

    from translucency.manifold.grid import RenderContext, invert_at
    from translucency.manifold.inverse import evaluation_seed
    from translucency.stimuli.geometry import load_geometry

    build_manifold(synthetic_stimuli, tmp_path / "m")
    model = load_manifold(tmp_path / "m")
    init = model.parameters_at((0.0, 0.0), method="samples")
    found = Material(0.3, 7.0, 0.8, 0.1)
    evaluated, seen = threading.Event(), []

    def fake_error(targets, material, geometry, *, spp, seed, **scene):
        assert seed == evaluation_seed(0)
        seen.append("eq5" if material == init else "result")
        if material == found:
            evaluated.set()
        return 1.0 if material == init else 0.5

    class FakeFit:
        def fit(self, targets, start, *, seed, before_acceptance=None):
            before_acceptance(found)
            seen.append(("the test saw the evaluation", evaluated.wait(timeout=30 if workers > 1 else 0.1)))
            self.acceptance_ = {"result": found, "returned": "start"}
            self.material_, self.search_, self.final_check_ = start, None, None
            self.loss_history_, self.seconds_, self.iterations_ = [], 0.0, 0
            return self

    class FittingNothing(RenderContext):
        def inverse_renderer(self, recipe):
            return FakeFit()

    context = FittingNothing(stimuli=None, width=8, height=8, spp=12, geometry=load_geometry("sphere"), workers=workers)
    row = invert_at(model, (0.0, 0.0), context=context, evaluate_error=fake_error, interp_error=1.0)
    assert (row["optimizer_error"], row["eq5_error"], row["returned"]) == (0.5, 1.0, "eq5")
    beside = workers > 1
    assert seen == (
        ["result", ("the test saw the evaluation", True)]
        if beside
        else [("the test saw the evaluation", False), "result"]
    )


def test_recipes_keep_their_point_keys():
    """Point files written before the recipe had polish fields, and before the unused options went
    (start, patience, smoothing, min_size, a level's scale and lightings_per_step), stay valid:
    the keys below are what the code gave then; a polished recipe gets a key of its own."""
    from translucency.manifold.inverse import get_recipe
    from translucency.manifold.inverse.baselines import BASELINE_RECIPES

    xy = np.array([0.5, -0.25])
    before = {"paper": "3a0722def92ede61df2f", "plain": "c347bbda89d3a705c0ea", "debiased": "589386272720b85d8f9b"}
    recipes = {"paper": "paper", **BASELINE_RECIPES}
    assert {r: _point_key(xy, "invert", recipes[r], 0, "stamp") for r in before} == before
    assert _point_key(xy, "invert", "polished", 0, "stamp") not in before.values()
    # the polished recipe's keys before the unused options went and the final check came (2026-12-21):
    # without the check it keeps them; with it (the shipped polished) its results differ, and so its key
    unchecked = get_recipe("polished", final_check=False)
    assert _point_key(xy, "invert", unchecked, 0, "stamp") == "4fca2bfecf7f7ce3268f"
    assert _point_key(xy, "invert", get_recipe(unchecked, keep_start=True), 0, "stamp") == "7cd2fabbdd5a56dc0f00"
    assert _point_key(xy, "invert", "polished", 0, "stamp") not in {"4fca2bfecf7f7ce3268f", *before.values()}


def test_the_verified_recipe_of_2026_12_23_keeps_its_point_keys():
    """``verified`` before its test got an early look: that recipe, spelled with the new fields,
    keeps the key its point files were written under; the shipped ``verified`` (other results)
    and the 64-px polish check get new ones; ``polished`` (unchanged) keeps its own."""
    from dataclasses import replace

    from translucency.manifold.inverse.baselines import BASELINE_RECIPES

    xy = np.array([0.5, -0.25])
    before = replace(BASELINE_RECIPES["verified-2026-12-23"], name="verified")
    assert _point_key(xy, "invert", before, 0, "stamp") == "989400750875ee98a59a"
    assert _point_key(xy, "invert", "verified", 0, "stamp") != "989400750875ee98a59a"
    check64 = replace(BASELINE_RECIPES["verified-check64"], name="verified")
    assert _point_key(xy, "invert", check64, 0, "stamp") not in {
        "989400750875ee98a59a",
        _point_key(xy, "invert", "verified", 0, "stamp"),
    }
    assert _point_key(xy, "invert", "polished", 0, "stamp") == "daad92e1d7c7bebc8c72"
    # verified with its early look (2026-12-24) keeps its key beside the fields added since (a
    # futility look after one replicate, the polish check's own spp); today's, which uses them, has another
    early_look = replace(BASELINE_RECIPES["verified-2026-12-24"], name="verified")
    assert _point_key(xy, "invert", early_look, 0, "stamp") == "60da306102593ef98ce5"
    assert _point_key(xy, "invert", "verified", 0, "stamp") not in {"60da306102593ef98ce5", "989400750875ee98a59a"}
    # verified with both halves differentiated (until the end of 2026-12-24) keeps its key; today's
    # one-sided gradient gives another
    two_sided = replace(BASELINE_RECIPES["verified-twosided"], name="verified")
    assert _point_key(xy, "invert", two_sided, 0, "stamp") == "5812c4cb5d0fee7b2aad"
    assert _point_key(xy, "invert", "verified", 0, "stamp") != "5812c4cb5d0fee7b2aad"
    # verified without the look after two replicates (until the end of 2026-12-25) keeps its key
    # beside the two fields added for it; today's, with the look, has another
    no_first_look = replace(BASELINE_RECIPES["verified-2026-12-25"], name="verified")
    assert _point_key(xy, "invert", no_first_look, 0, "stamp") == "d306f0cdceee2233594a"
    assert _point_key(xy, "invert", "verified", 0, "stamp") != "d306f0cdceee2233594a"
    # verified with a call per render (until 2026-12-25's second session) keeps its key beside
    # ``batched``; today's batched renders have another
    unbatched = replace(BASELINE_RECIPES["verified-unbatched"], name="verified")
    assert _point_key(xy, "invert", unbatched, 0, "stamp") == "8286afa41e95957932c1"
    assert _point_key(xy, "invert", "verified", 0, "stamp") != "8286afa41e95957932c1"
