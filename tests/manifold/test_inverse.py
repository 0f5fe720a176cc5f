"""Inverse rendering (Eq. 4): reparameterisation (fast) and recovery of known parameters (slow)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from translucency.errors import ManifoldError
from translucency.manifold.inverse import (
    RECIPES, InverseLevel, InverseRecipe, get_recipe, latent_from_material, material_from_latent, resize_image,
)
from translucency.stimuli.materials import Material


@pytest.mark.parametrize("m", [Material(0.01, 0.01, 0.0, -0.98), Material(0.6, 10000.0, 1.0, 0.98), Material(0.2, 3.0, 0.5, 0.1)])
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
    assert RECIPES["paper"].resolution == 128 and RECIPES["paper"].start == "eq5"
    with pytest.raises(ManifoldError, match="unknown inverse-rendering recipe 'fast'"):
        get_recipe("fast")
    with pytest.raises(ManifoldError, match="scale"):
        InverseLevel(0.0, 10, 4, 0.1)
    with pytest.raises(ManifoldError, match="start"):
        InverseRecipe("x", (InverseLevel(1.0, 1, 1, 0.1),), start="nearest")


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
    recipe = InverseRecipe("test", (InverseLevel(1.0, 30, 32, 0.05, spp_grad=8),), resolution=32)
    fitted = InverseRenderer(geom, recipe=recipe, seed=1).fit(targets, init=start, free=("albedo", "roughness"))
    m = fitted.material_
    err_start = evaluate_error(targets, start, geom, spp=64, seed=9)
    err_end = evaluate_error(targets, m, geom, spp=64, seed=9)
    ok = abs(m.albedo - true.albedo) < 0.1 and abs(m.roughness - true.roughness) < 0.1 and err_end < 0.6 * err_start
    if not ok:
        for light, target in targets.items():
            write_exr(artifacts_dir / f"inverse_target_{light}.exr", target)
            write_exr(artifacts_dir / f"inverse_fit_{light}.exr",
                      render_image(build_scene(m, geom, get_lighting(light), width=32, height=32, spp=64), spp=64, seed=3))
    assert ok, f"recovered {m} (start error {err_start:.3f}, final {err_end:.3f}); true {true}"
    assert fitted.material_.sigma_t == pytest.approx(1.0) and fitted.material_.g == pytest.approx(0.0, abs=1e-9)


def test_without_a_differentiable_variant_is_one_clear_error(monkeypatch):
    import translucency.stimuli._mitsuba as mitsuba_setup
    from translucency.errors import RenderError
    from translucency.manifold.inverse import require_ad_variant

    def no_llvm(variant=None):
        raise RenderError("variant llvm_ad_rgb needs libLLVM >= 17: run 'apt-get install libllvm19'")

    monkeypatch.setattr(mitsuba_setup, "mitsuba_module", no_llvm)
    with pytest.raises(ManifoldError, match="needs Mitsuba's llvm_ad_rgb variant .* libllvm19"):
        require_ad_variant()
    with pytest.raises(ManifoldError, match="differentiable Mitsuba variant"):
        require_ad_variant("scalar_rgb")
