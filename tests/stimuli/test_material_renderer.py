"""The one renderer of "material against target": a set's scene options, the render cache, the error.

No Mitsuba: a stand-in for ``render_image``, passed in as the renderer's ``render_image``, records
the scene dicts it is given (except the one slow test, which checks the real render against a
direct one)."""

from __future__ import annotations

import numpy as np
import pytest

from translucency.errors import StimulusError
from translucency.metrics.cubic_root import cubic_root_distance
from translucency.stimuli.material_renderer import (
    MaterialRenderer,
    error_to_target,
    stimulus_set_geometry_spec,
    stimulus_set_scene_options,
)
from translucency.stimuli.materials import Material

MATERIAL = Material(0.1, 10.0, 0.9, 0.3)


def write_stimulus_set(root, *, distribution="ggx", scale=0.25, size=8, spp=16):
    """A stimulus-set folder (one material, two lightings) with the provenance of
    ``render --distribution D --match-thickness REF`` (scale None: not thickness-matched)."""
    from translucency.stimuli.io import write_stimulus_set as write_set

    rows, images = [], {}
    for light in ("front", "back"):
        images[f"m000_{light}"] = np.full((size, size, 3), 0.5, np.float32)
        rows.append(
            {
                "stimulus_id": f"m000_{light}",
                "material_id": "m000",
                "geometry": "sphere",
                "lighting": light,
                "width": size,
                "height": size,
                "spp": spp,
                "seed": 0,
                "image": f"m000_{light}.exr",
                "preview": "",
                "render_seconds": 0.0,
            }
        )
    geometry = {"spec": "cube", "name": "cube", "thickness_match": None if scale is None else {"scale": scale}}
    config = {"geometry": geometry}
    if distribution is not None:
        config["distribution"] = distribution
    write_set(root, [MATERIAL], rows, images, material_ids=["m000"], provenance={"config": config})
    return root


class SceneRecorder:
    """A stand-in for ``render_image`` (a MaterialRenderer's ``render_image``): records the scene
    dicts it is given; each render is a flat image of the call number / 10."""

    def __init__(self):
        self.calls = []

    def __call__(self, scene, *, spp, seed, variant=None):
        self.calls.append({"scene": scene, "spp": spp, "seed": seed})
        film = scene["sensor"]["film"]
        return np.full((film["height"], film["width"], 3), 0.1 * len(self.calls), np.float32)


@pytest.fixture()
def recorder():
    return SceneRecorder()


def test_for_stimulus_set_reads_geometry_size_spp_and_scene_options(tmp_path):
    root = write_stimulus_set(tmp_path / "s", distribution="ggx", scale=0.25, size=8, spp=16)
    renderer = MaterialRenderer.for_stimulus_set(root)
    assert (renderer.geometry, renderer.resolution, renderer.spp) == ("cube", (8, 8), 16)
    assert (renderer.distribution, renderer.medium_scale) == ("ggx", 0.25)
    # given settings replace the set's; the scene options stay the set's
    other = MaterialRenderer.for_stimulus_set(root, geometry="sphere", resolution=4, spp=2, seed=7)
    assert (other.geometry, other.resolution, other.spp, other.seed) == ("sphere", (4, 4), 2, 7)
    assert (other.distribution, other.medium_scale) == ("ggx", 0.25)


def test_a_set_without_provenance_renders_at_build_scene_defaults(tmp_path):
    root = write_stimulus_set(tmp_path / "s")
    (root / "provenance.json").unlink()
    assert stimulus_set_scene_options(root) == {"distribution": "beckmann", "medium_scale": 1.0}
    assert stimulus_set_geometry_spec(root) == "sphere"  # stimuli.csv's name


@pytest.mark.parametrize(
    "distribution, scale, match", [("phong", None, "distribution 'phong'"), ("ggx", -2.0, "medium scale -2.0")]
)
def test_a_bad_recorded_option_is_one_line_naming_provenance(tmp_path, distribution, scale, match):
    root = write_stimulus_set(tmp_path / "s", distribution=distribution, scale=scale)
    with pytest.raises(StimulusError, match=match) as info:
        MaterialRenderer.for_stimulus_set(root)
    assert "provenance.json" in str(info.value) and "\n" not in str(info.value)


def test_renders_carry_the_sets_distribution_and_scale(tmp_path, recorder):
    renderer = MaterialRenderer.for_stimulus_set(
        write_stimulus_set(tmp_path / "s"), geometry="sphere", seed=3, render_image=recorder
    )
    renderer.render(MATERIAL, "side")
    obj = recorder.calls[0]["scene"]["obj"]
    assert obj["bsdf"]["distribution"] == "ggx" and obj["interior"]["scale"] == 0.25
    assert (recorder.calls[0]["spp"], recorder.calls[0]["seed"]) == (16, 3)


def test_each_image_is_rendered_once_and_the_cache_serves_a_new_renderer(tmp_path, recorder):
    settings = {
        "geometry": "sphere",
        "resolution": 8,
        "spp": 2,
        "cache_dir": tmp_path / "cache",
        "render_image": recorder,
    }
    first = MaterialRenderer(**settings).render(MATERIAL, "side")
    again = MaterialRenderer(**settings)
    assert np.array_equal(again.render(MATERIAL, "side"), first) and len(recorder.calls) == 1
    again.render(MATERIAL, "side", seed=1)  # another seed is another image
    MaterialRenderer(**settings, distribution="ggx").render(MATERIAL, "side")  # another scene too
    assert len(recorder.calls) == 3
    no_cache = MaterialRenderer("sphere", 8, 2, render_image=recorder)
    no_cache.render(MATERIAL, "side")
    no_cache.render(MATERIAL, "side")  # kept in memory
    assert len(recorder.calls) == 4


def test_error_to_target_is_the_plain_cube_root_distance(recorder):
    renderer = MaterialRenderer("sphere", (6, 4), 2, render_image=recorder)
    target = np.full((4, 6, 4), 0.9, np.float32)  # an alpha channel is ignored
    error = error_to_target(renderer, MATERIAL, target, "side")
    assert error == pytest.approx(cubic_root_distance(np.full((4, 6, 3), 0.9), np.full((4, 6, 3), 0.1)))
    # over a mask: the 6 pixels inside it, whatever the target is outside
    mask = np.zeros((4, 6), bool)
    mask[1:3, 2:5] = True
    target[0, 0, :3] = 50.0
    inside = error_to_target(renderer, MATERIAL, target, "side", mask=mask)
    assert inside == pytest.approx(cubic_root_distance(np.full((6, 3), 0.9), np.full((6, 3), 0.1)))
    assert error_to_target(renderer, MATERIAL, target, "side") > error
    with pytest.raises(StimulusError, match="target image is 8x8 but the renders are 6x4"):
        error_to_target(renderer, MATERIAL, np.zeros((8, 8, 3)), "side")


def test_the_cache_description_is_read_from_the_scene_and_keys_stay_as_they_were():
    from translucency.stimuli import scene as scene_module
    from translucency.stimuli.cache import software_versions
    from translucency.stimuli.lighting import get_lighting

    renderer = MaterialRenderer("sphere", 8, 4, variant="scalar_rgb", distribution="ggx", medium_scale=0.5)
    got = renderer.description(MATERIAL, "side", seed=2)
    # the dict written out by hand before it was read from the scene: cached renders stay valid
    assert got == {
        "kind": "material-render",
        "scene_version": scene_module.SCENE_VERSION,
        "material": MATERIAL.to_dict(),
        "geometry": renderer.loaded_geometry().key,
        "lighting": get_lighting("side").key(),
        "width": 8,
        "height": 8,
        "integrator": "volpath",
        "max_depth": -1,
        "rr_depth": 5,
        "sampler": "independent",
        "distribution": "ggx",
        "medium_scale": 0.5,
        "spp": 4,
        "seed": 2,
        "variant": "scalar_rgb",
        "versions": software_versions(),
    }

    class DeeperScenes(MaterialRenderer):
        """Scenes as build_scene would build them with another default (``rr_depth``)."""

        def scene(self, material, lighting, *, spp=None):
            scene = super().scene(material, lighting, spp=spp)
            return {**scene, "integrator": {**scene["integrator"], "rr_depth": 9}}

    deeper = DeeperScenes("sphere", 8, 4, variant="scalar_rgb", distribution="ggx", medium_scale=0.5)
    assert deeper.description(MATERIAL, "side", seed=2)["rr_depth"] == 9  # a new scene default, a new key


def test_bad_settings_are_one_line():
    with pytest.raises(StimulusError, match="resolution"):
        MaterialRenderer("sphere", 0, 4)
    with pytest.raises(StimulusError, match="spp"):
        MaterialRenderer("sphere", 8, 0)
    with pytest.raises(StimulusError, match="medium scale"):
        MaterialRenderer("sphere", 8, 4, medium_scale=0.0)


@pytest.mark.slow
def test_a_render_is_the_direct_render(tmp_path):
    from translucency.stimuli.geometry import load_geometry
    from translucency.stimuli.lighting import get_lighting
    from translucency.stimuli.render import render_image
    from translucency.stimuli.scene import build_scene

    renderer = MaterialRenderer("sphere", 8, 4, seed=5, distribution="ggx", medium_scale=0.5, cache_dir=tmp_path / "c")
    direct = render_image(
        build_scene(
            MATERIAL,
            load_geometry("sphere"),
            get_lighting("back"),
            width=8,
            height=8,
            spp=4,
            distribution="ggx",
            medium_scale=0.5,
        ),
        spp=4,
        seed=5,
    )
    # Equal up to the last float bit: after other tests have kept a loaded scene of the same structure,
    # a re-parameterised kept scene and a first load can differ by 1 ulp (tests/stimuli/test_render.py);
    # another material, lighting, scene option or seed differs by far more.
    np.testing.assert_allclose(renderer.render(MATERIAL, "back"), direct, rtol=1e-5, atol=1e-6)
    cached = MaterialRenderer(
        "sphere", 8, 4, seed=5, distribution="ggx", medium_scale=0.5, cache_dir=tmp_path / "c"
    ).render(MATERIAL, "back")
    assert np.array_equal(cached, renderer.render(MATERIAL, "back"))  # from the render cache: the same bits
