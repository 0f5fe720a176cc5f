"""Batched renders (``InverseRecipe.batched``): one call of a Mitsuba ``batch`` sensor holds the
independent renders of a common-seed loss; its copies must show the camera's own pixels and draw
independent noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from translucency.errors import ManifoldError
from translucency.manifold.inverse.scenes import BATCH_MARGIN, batched_scene_dict, split_copies


def _scene_dict(width: int, height: int, fov_axis: str = "smaller") -> dict:
    return {
        "type": "scene",
        "sensor": {
            "type": "perspective",
            "fov": 30.0,
            "fov_axis": fov_axis,
            "film": {"type": "hdrfilm", "width": width, "height": height},
            "sampler": {"type": "independent", "sample_count": 4},
        },
    }


@pytest.mark.parametrize(
    ("width", "height", "axis", "vertical_fov"),
    [
        (16, 16, "smaller", 30.0),  # square: the smaller axis's field of view is the vertical one
        (24, 16, "smaller", 30.0),  # landscape: the smaller axis is the vertical one
        (12, 16, "smaller", math.degrees(2 * math.atan(math.tan(math.radians(15.0)) * 16 / 12))),
        (16, 16, "x", 30.0),
        (24, 16, "y", 30.0),
    ],
)
def test_a_batched_scene_keeps_the_cameras_vertical_field_of_view_and_pixel_pitch(width, height, axis, vertical_fov):
    given = _scene_dict(width, height, axis)
    batched = batched_scene_dict(given, 4)
    sensor = batched["sensor"]
    assert sensor["type"] == "batch" and sensor["film"]["width"] == 4 * (width + 2 * BATCH_MARGIN)
    assert sensor["film"]["height"] == height
    copies = [v for k, v in sensor.items() if k.startswith("copy_")]
    assert len(copies) == 4
    for copy in copies:
        assert copy["fov_axis"] == "y" and copy["fov"] == pytest.approx(vertical_fov)
        assert (copy["film"]["width"], copy["film"]["height"]) == (width + 2 * BATCH_MARGIN, height)
        assert "sampler" not in copy
    assert given == _scene_dict(width, height, axis)  # the camera given is left as it was


def test_a_batched_scene_refuses_what_it_cannot_keep_and_a_wrong_width_is_one_error():
    from translucency.manifold.inverse import RECIPES, get_recipe

    with pytest.raises(ManifoldError, match=r"polish_check_spp.: 30. must be multiples of 4"):
        get_recipe(RECIPES["verified"], polish_check_spp=30)
    with pytest.raises(ManifoldError, match="fov_axis"):
        batched_scene_dict(_scene_dict(16, 16, "diagonal"), 2)
    with pytest.raises(ManifoldError, match="copies >= 1"):
        batched_scene_dict(_scene_dict(16, 16), 0)
    with pytest.raises(ManifoldError, match="2 copies of 16 columns is 40 wide, got 32"):
        split_copies(np.zeros((16, 32, 3)), 2, 16)
    image = np.arange(2 * 40).reshape(2, 40)
    first, second = split_copies(image, 2, 16)
    assert first.tolist() == image[:, 2:18].tolist() and second.tolist() == image[:, 22:38].tolist()


@pytest.mark.slow
@pytest.mark.parametrize(("width", "height"), [(16, 16), (12, 16)])
def test_batched_copies_render_the_cameras_pixels_with_independent_noise(width, height):
    """Each copy of a batched render is a render of the camera's own image: the copies' mean
    matches a many-sample single render inside the image to within its noise (measured: 0.04 to
    0.055 of the image's brightness at these samples, a plain render's the same; copies whose films
    kept the camera's own width, the view squeezed, miss by 0.19 to 0.25), and two copies' noise is
    uncorrelated (the same noise would correlate 1)."""
    import mitsuba as mi

    from translucency.manifold.inverse import latent_from_material
    from translucency.manifold.inverse.scenes import inverse_scene, set_latents
    from translucency.stimuli.geometry import load_geometry
    from translucency.stimuli.materials import Material

    mi.set_variant("llvm_ad_rgb")
    sphere, material = load_geometry("sphere"), Material(0.2, 5.0, 0.85, 0.3)
    latent = latent_from_material(material)
    plain, plain_params = inverse_scene(mi, sphere, "side", width, height, -1, material)
    batch, batch_params = inverse_scene(mi, sphere, "side", width, height, -1, material, copies=4)
    set_latents(mi, plain_params, latent)
    set_latents(mi, batch_params, latent)
    reference = np.asarray(mi.render(plain, plain_params, spp=16384, seed=1))[..., :3]
    copies = split_copies(np.asarray(mi.render(batch, batch_params, spp=1024, seed=2))[..., :3], 4, width)
    inside = (slice(None), slice(BATCH_MARGIN, width - BATCH_MARGIN))
    residuals = [c[inside] - reference[inside] for c in copies]
    rms = np.sqrt(np.mean(np.mean(residuals, axis=0) ** 2)) / np.sqrt(np.mean(reference[inside] ** 2))
    assert rms < 0.1
    correlation = np.corrcoef(residuals[0].ravel(), residuals[1].ravel())[0, 1]
    assert abs(correlation) < 0.3
    assert not np.array_equal(copies[0], copies[1])
