"""Scene dicts: pure data per the contract, loadable, with DESIGN.md's traversal keys."""

from __future__ import annotations

import json

import numpy as np
import pytest

from translucency.errors import StimulusError
from translucency.stimuli import Material, get_lighting
from translucency.stimuli.scene import TRAVERSAL_KEYS, build_scene, material_parameters


class Ball:
    """Stand-in with the Geometry contract (name, key, shape_dict)."""

    name, key = "ball", "0" * 64

    def shape_dict(self):
        return {"type": "sphere", "center": [0.0, 0.5, 0.0], "radius": 0.5}


MAT = Material(roughness=0.2, sigma_t=3.0, albedo=0.7, g=0.4)


def _scene(**kw):
    return build_scene(MAT, Ball(), get_lighting("side"), width=16, height=12, spp=4, **kw)


def test_scene_follows_the_contract():
    s = _scene()
    obj = s["obj"]
    # The paper's Mitsuba 0.6 rough dielectric defaults to Beckmann, and so does the toolkit (docs/reproduction.md).
    assert obj["bsdf"] == {
        "type": "roughdielectric",
        "distribution": "beckmann",
        "alpha": 0.2,
        "int_ior": 1.5,
        "ext_ior": 1.0,
    }
    assert "scale" not in obj["interior"]
    assert obj["interior"]["type"] == "homogeneous" and obj["interior"]["sample_emitters"] is False
    assert obj["interior"]["phase"] == {"type": "hg", "g": 0.4}
    assert s["integrator"] == {"type": "volpath", "max_depth": -1, "rr_depth": 5}
    film = s["sensor"]["film"]
    assert (film["width"], film["height"]) == (16, 12)
    assert s["sensor"]["sampler"] == {"type": "independent", "sample_count": 4}
    assert {"key_light", "environment", "ground"} <= set(s)


def test_scene_is_pure_data():
    # Only plain values and numpy arrays: no Mitsuba objects, so it can be hashed, pickled, sent.
    def check(v):
        if isinstance(v, dict):
            for x in v.values():
                check(x)
        elif isinstance(v, (list, tuple)):
            for x in v:
                check(x)
        else:
            assert isinstance(v, (str, int, float, bool, np.ndarray)), type(v)

    check(_scene())
    a, b = _scene(), _scene()
    assert json.dumps(a, default=lambda x: x.tolist()) == json.dumps(b, default=lambda x: x.tolist())


def test_geometry_dict_is_not_mutated():
    g = Ball()
    before = g.shape_dict()
    build_scene(MAT, g, get_lighting("front"), width=8, height=8, spp=1)
    assert g.shape_dict() == before


def test_prbvolpath_gets_an_explicit_depth_and_samplers():
    s = _scene(integrator="prbvolpath", max_depth=64, sampler="stratified")
    assert s["integrator"]["type"] == "prbvolpath" and s["integrator"]["max_depth"] == 64
    assert s["sensor"]["sampler"]["type"] == "stratified"


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"integrator": "path"}, "unknown integrator 'path'"),
        ({"sampler": "sobol"}, "unknown sampler 'sobol'"),
        ({"max_depth": 0}, "max_depth=0"),
    ],
)
def test_bad_options(kw, match):
    with pytest.raises(StimulusError, match=match):
        _scene(**kw)


def test_bad_size_and_spp():
    with pytest.raises(StimulusError, match="width=0"):
        build_scene(MAT, Ball(), get_lighting("side"), width=0, height=8, spp=4)
    with pytest.raises(StimulusError, match="spp=0"):
        build_scene(MAT, Ball(), get_lighting("side"), width=8, height=8, spp=0)


def test_traversal_keys_on_a_loaded_scene():
    from translucency.stimuli._mitsuba import mitsuba_module
    from translucency.stimuli.render import load_scene

    mi = mitsuba_module()
    params = mi.traverse(load_scene(_scene()))
    for field, key in TRAVERSAL_KEYS.items():
        assert key in params, key
        value = params[key]
        value = float(value[0]) if hasattr(value, "__len__") else float(value)
        assert value == pytest.approx(getattr(MAT, field), rel=1e-6)
    assert material_parameters(MAT)[TRAVERSAL_KEYS["g"]] == 0.4


def test_render_command_offers_exactly_the_samplers_build_scene_accepts():
    import argparse

    from translucency.cli import build_parser
    from translucency.stimuli.scene import SAMPLERS

    top = build_parser()
    commands = next(a for a in top._actions if isinstance(a, argparse._SubParsersAction))
    render = commands.choices["render"]
    (sampler,) = [a for a in render._actions if "--sampler" in a.option_strings]
    assert tuple(sampler.choices) == SAMPLERS
    for name in SAMPLERS:  # every choice builds
        build_scene(Material(0.1, 1.0, 0.9, 0.0), Ball(), get_lighting("front"), width=4, height=4, spp=4, sampler=name)


def test_distribution_and_medium_scale_reach_the_scene():
    s = _scene(distribution="ggx", medium_scale=0.25)
    assert s["obj"]["bsdf"]["distribution"] == "ggx"
    assert s["obj"]["interior"]["scale"] == 0.25 and s["obj"]["interior"]["sigma_t"] == MAT.sigma_t


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"distribution": "phong"}, "microfacet distribution 'phong'"),
        ({"medium_scale": 0.0}, "medium_scale=0.0"),
        ({"medium_scale": float("nan")}, "medium_scale=nan"),
    ],
)
def test_bad_distribution_or_scale_is_refused(kw, match):
    with pytest.raises(StimulusError, match=match):
        _scene(**kw)


def test_film_filter_is_a_named_choice_and_the_default_description_is_as_before():
    from translucency.stimuli.scene import DEFAULT_RFILTER, RFILTERS, scene_description

    assert DEFAULT_RFILTER == "gaussian" and RFILTERS == ("gaussian", "box")
    default, box = _scene(), _scene(rfilter="box")
    assert default["sensor"]["film"]["rfilter"] == {"type": "gaussian"}
    assert box["sensor"]["film"]["rfilter"] == {"type": "box"}
    # the default scene's description (so its cache key) names no filter, exactly as before issue 35
    assert scene_description(default) == {
        "width": 16,
        "height": 12,
        "integrator": "volpath",
        "max_depth": -1,
        "rr_depth": 5,
        "sampler": "independent",
        "distribution": "beckmann",
    }
    assert scene_description(box) == {**scene_description(default), "rfilter": "box"}
    with pytest.raises(StimulusError, match="unknown film filter 'tent': choose from gaussian, box"):
        _scene(rfilter="tent")
