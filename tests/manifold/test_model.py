"""load_manifold / ManifoldModel: the API the editor codes against."""

from __future__ import annotations


import numpy as np
import pandas as pd
import pytest

from translucency.errors import InputFileError, ManifoldError
from translucency.manifold import load_manifold
from translucency.manifold.build import build_manifold
from translucency.metrics import cubic_root_pairwise
from translucency.stimuli.io import read_stimulus_set


def _mean_distances(stim_dir):
    s = read_stimulus_set(stim_dir)
    mats = [cubic_root_pairwise(s.load_images(l)[1]) for l in s.lightings]
    ids = s.material_ids
    return pd.DataFrame(np.mean(mats, axis=0), index=ids, columns=ids)


@pytest.fixture()
def built(synthetic_stimuli, tmp_path):
    out = tmp_path / "manifold"
    build_manifold(synthetic_stimuli, out, distances=_mean_distances(synthetic_stimuli))
    return out


def test_folder_contents(built):
    for name in ("coords.csv", "distances.csv", "hull.json", "provenance.json"):
        assert (built / name).is_file()
    coords = pd.read_csv(built / "coords.csv")
    assert list(coords.columns) == ["material_id", "x", "y"]


def test_model_reproduces_samples_and_blends(built, synthetic_stimuli):
    model = load_manifold(built)
    s = read_stimulus_set(synthetic_stimuli)
    assert model.lightings == ["front", "back"]
    assert model.coords.shape == (16, 2) and model.hull_vertices.shape[1] == 2
    ids, stack = s.load_images("back")
    for i, mid in enumerate(model.material_ids):
        xy = model.coords[i]
        assert model.contains(xy)
        np.testing.assert_array_equal(model.image_at(xy, "back"), stack[ids.index(mid)])
        m = model.parameters_at(xy)
        assert m.as_array() == pytest.approx(s.material(mid).as_array(), rel=1e-9)
    centre = model.coords.mean(0)
    idx, w = model.weights(centre)
    img = model.image_at(centre, "front")
    assert img.dtype == np.float32 and img.shape == (8, 8, 3)
    expected = sum(wi * model.sample_image(model.material_ids[j], "front") for j, wi in zip(idx, w))
    np.testing.assert_allclose(img, expected, rtol=1e-5)
    far = model.coords.max(0) + 10.0
    assert not model.contains(far)
    assert model.contains(model.clamp(far))


def test_image_at_loads_each_lighting_once_and_blends_in_memory(built, synthetic_stimuli, tmp_path):
    # Speed is measured by benchmarks/editor.py (p95 of image_at); here: the images are read from
    # disk once per lighting, so no later call touches a file. Moving the image files away shows it.
    model = load_manifold(built)
    rng = np.random.default_rng(0)
    lo, hi = model.coords.min(0), model.coords.max(0)
    points = rng.uniform(lo, hi, size=(50, 2))
    first = model.image_at(points[0], "front")
    s = read_stimulus_set(synthetic_stimuli)
    files = [s.image_path(r) for L in s.lightings for _, r in s.rows(L).iterrows()]
    away = tmp_path / "away"
    away.mkdir()
    for i, f in enumerate(files):
        f.rename(away / str(i))
    images = [first, *(model.image_at(p, "front") for p in points[1:])]
    assert all(img.shape == first.shape and img.dtype == np.float32 for img in images)
    with pytest.raises(InputFileError):  # "back" was not read with "front"
        model.image_at(model.coords[0], "back")
    for i, f in enumerate(files):
        (away / str(i)).rename(f)
    model.image_at(model.coords[0], "back")
    for f in files:  # read once: "back" too is now served from memory
        f.unlink()
    model.image_at(model.coords[1], "back")


def test_errors(built, tmp_path):
    model = load_manifold(built)
    with pytest.raises(ManifoldError, match="unknown lighting 'side'"):
        model.image_at(model.coords[0], "side")
    with pytest.raises(ManifoldError, match="no inverse-rendered points"):
        model.parameters_at(model.coords[0], method="grid")
    with pytest.raises(Exception, match="not found"):
        load_manifold(tmp_path / "nowhere")
    with pytest.raises(InputFileError, match=r"coords\.csv not found: is .*nowhere a manifold folder"):
        load_manifold(tmp_path / "nowhere")
