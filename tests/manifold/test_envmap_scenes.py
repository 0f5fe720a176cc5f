"""A stimulus set lit by a user's map (``render --envmap``) is compared with renders under the same
map: the set records it, and the manifold step's evaluations, inversions and judge render with it."""

from __future__ import annotations

import numpy as np
import pytest

from translucency.errors import ManifoldError, StimulusError
from translucency.stimuli.materials import Material


def _sky(path, value=(3.0, 2.0, 1.0)):
    """A bright warm uniform lat-long map, far from the procedural sky's grey 0.2 to 0.35."""
    from translucency.images import write_exr

    return write_exr(path, np.broadcast_to(np.asarray(value, np.float32), (16, 32, 3)).copy())


@pytest.fixture
def lit_set(tmp_path):
    from translucency.stimuli.batch import render_stimulus_set

    sky = _sky(tmp_path / "sky.exr")
    truth = Material(0.1, 20.0, 0.9, 0.0)
    out = tmp_path / "s"
    render_stimulus_set(
        [truth],
        out=out,
        geometry="sphere",
        lightings=["front"],
        resolution=12,
        spp=16,
        cache_dir=tmp_path / "c",
        envmap=sky,
        show_progress=False,
    )
    return out, sky, truth


def test_the_set_records_its_map_and_evaluations_render_under_it(lit_set, tmp_path):
    from translucency.images import read_image
    from translucency.manifold.grid import stimulus_scene_options
    from translucency.manifold.inverse import evaluate_error
    from translucency.stimuli.geometry import load_geometry
    from translucency.stimuli.io import read_stimulus_set
    from translucency.stimuli.material_renderer import MaterialRenderer

    out, sky, truth = lit_set
    options = stimulus_scene_options(out)
    assert options["envmap"] == str(sky.resolve())
    stim = read_stimulus_set(out).stimuli
    targets = {row.lighting: read_image(out / row.image) for row in stim.itertuples()}
    sphere = load_geometry("sphere", cache_dir=tmp_path / "c" / "geometry")
    under_map = [evaluate_error(targets, truth, sphere, spp=16, seed=s, **options) for s in (101, 202)]
    under_sky = evaluate_error(targets, truth, sphere, spp=16, seed=101, distribution=options["distribution"])
    # the true material under the set's map differs from its image by noise only; under the sky it
    # is another scene (the background alone is five to ten times as bright under the map)
    assert under_sky > 2 * max(under_map)
    assert MaterialRenderer.for_stimulus_set(out).envmap == sky.resolve()


def test_the_inverse_scene_and_the_point_key_take_the_map(lit_set, tmp_path):
    from translucency.manifold.grid import stimulus_scene_options
    from translucency.manifold.grid.keys import _point_key
    from translucency.manifold.inverse import InverseRenderer, inverse_scene_dict
    from translucency.stimuli.geometry import load_geometry

    out, sky, truth = lit_set
    options = stimulus_scene_options(out)
    sphere = load_geometry("sphere", cache_dir=tmp_path / "c" / "geometry")
    scene = inverse_scene_dict(truth, sphere, "front", 8, 8, **options)
    assert scene["environment"]["filename"] == str(sky.resolve())
    assert "bitmap" in inverse_scene_dict(truth, sphere, "front", 8, 8)["environment"]  # the procedural sky
    renderer = InverseRenderer(sphere, **options)
    state = renderer.fit_state({"front": np.zeros((8, 8, 3), np.float32)}, truth, 0, ("albedo",))
    assert state.scene_options["envmap"] == options["envmap"]
    xy = np.array([0.1, 0.2])
    plain = _point_key(xy, "invert", "paper", 0, "stamp", "beckmann", 1.0)
    assert plain == _point_key(xy, "invert", "paper", 0, "stamp")  # point files of sky-lit sets keep their names
    lit = _point_key(xy, "invert", "paper", 0, "stamp", "beckmann", 1.0, options["envmap"])
    _sky(sky, (0.2, 0.9, 0.2))  # other bytes under the same name: another key
    assert len({plain, lit, _point_key(xy, "invert", "paper", 0, "stamp", "beckmann", 1.0, str(sky))}) == 3


def test_a_missing_or_changed_map_is_one_line_naming_the_provenance(lit_set):
    from translucency.manifold.grid import stimulus_scene_options
    from translucency.stimuli.material_renderer import stimulus_set_scene_options

    out, sky, _ = lit_set
    _sky(sky, (0.2, 0.2, 0.9))
    with pytest.raises(StimulusError, match="has changed since the set was rendered") as info:
        stimulus_set_scene_options(out)
    assert "provenance.json" in str(info.value) and "\n" not in str(info.value)
    sky.unlink()
    with pytest.raises(ManifoldError, match=r"sky\.exr, which is missing"):
        stimulus_scene_options(out)
