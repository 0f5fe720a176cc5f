"""Renders: physics that can be checked, determinism, masks and the noise estimate (slow, tiny)."""

from __future__ import annotations

import numpy as np
import pytest

from translucency.images import write_png
from translucency.stimuli import Material, build_scene, get_lighting
from translucency.stimuli.render import (
    clear_loaded_scenes,
    load_scene,
    object_mask,
    render_halves,
    render_image,
)

pytestmark = pytest.mark.slow
RES = 24


@pytest.fixture(scope="module")
def sphere(tmp_path_factory):
    from translucency.stimuli.geometry import load_geometry

    return load_geometry("sphere", cache_dir=tmp_path_factory.mktemp("geometry"))


def _scene(material, geometry, lighting="side", res=RES):
    return build_scene(material, geometry, get_lighting(lighting), width=res, height=res, spp=16)


def _save(artifacts_dir, name, *images):
    for i, img in enumerate(images):
        write_png(artifacts_dir / f"stimuli-{name}-{i}.png", img)


def test_output_type_and_determinism(sphere, artifacts_dir):
    s = _scene(Material(0.2, 2.0, 0.8, 0.0), sphere)
    a = render_image(s, spp=8, seed=3)
    b = render_image(s, spp=8, seed=3)
    c = render_image(s, spp=8, seed=4)
    assert a.shape == (RES, RES, 3) and a.dtype == np.float32
    if not np.allclose(a, b, rtol=1e-5, atol=1e-6):
        _save(artifacts_dir, "determinism", a, b)
    # Same seed, same image, up to the order of Dr.Jit's parallel atomic adds into the film
    # (the Gaussian filter splats into neighbouring pixels): measured differences 2e-7.
    np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
    assert np.abs(a - c).max() > 1e-2  # another seed, other noise
    # A kept, re-parameterised scene renders what a fresh load renders.
    render_image(_scene(Material(0.5, 100.0, 0.1, 0.5), sphere), spp=8, seed=3)
    d = render_image(s, spp=8, seed=3)
    fresh = render_image(load_scene(s), spp=8, seed=3)
    np.testing.assert_allclose(d, fresh, rtol=1e-4, atol=1e-5)
    clear_loaded_scenes()


def test_higher_albedo_is_brighter(sphere, artifacts_dir):
    mask = object_mask(_scene(Material(0.1, 1.0, 0.5, 0.0), sphere))
    means = []
    images = []
    for albedo in (0.1, 0.5, 0.95):
        img = render_image(_scene(Material(0.1, 20.0, albedo, 0.0), sphere), spp=32, seed=1)
        images.append(img)
        means.append(float(img[mask].mean()))
    if not means[0] < means[1] < means[2]:
        _save(artifacts_dir, "albedo", *images)
    # Dense medium (sigma_t 20 per unit on a 1-unit sphere): the object's mean radiance rises with
    # albedo by far more than the noise at 32 spp (measured: about 0.08, 0.12, 0.35).
    assert means[0] < 0.9 * means[1] and means[1] < 0.7 * means[2]


def test_near_zero_extinction_is_nearly_clear(sphere, artifacts_dir):
    # sigma_t = 0.01 over a path of about 1 unit: transmittance 0.99, so the medium's albedo
    # hardly matters, while at sigma_t = 50 it decides everything.
    mask = object_mask(_scene(Material(0.05, 0.01, 0.5, 0.0), sphere))
    thin = [render_image(_scene(Material(0.05, 0.01, a, 0.0), sphere), spp=32, seed=2) for a in (0.0, 1.0)]
    dense = [render_image(_scene(Material(0.05, 50.0, a, 0.0), sphere), spp=32, seed=2) for a in (0.0, 1.0)]
    thin_diff = abs(thin[1][mask].mean() - thin[0][mask].mean()) / thin[0][mask].mean()
    dense_diff = abs(dense[1][mask].mean() - dense[0][mask].mean()) / dense[0][mask].mean()
    if not (thin_diff < 0.03 and dense_diff > 1.0):
        _save(artifacts_dir, "clear", *thin, *dense)
    assert thin_diff < 0.03
    assert dense_diff > 1.0


def test_object_mask_of_the_sphere(sphere):
    mask = object_mask(_scene(Material(0.1, 1.0, 0.5, 0.0), sphere, res=32))
    assert mask.shape == (32, 32) and mask.dtype == bool
    ys, xs = np.nonzero(mask)
    # Centred horizontally, a disc: area close to pi r^2 of its bounding box's half-width.
    assert abs((xs.min() + xs.max()) / 2 - 15.5) <= 1.0
    r = (xs.max() - xs.min() + 1) / 2
    assert mask.sum() == pytest.approx(np.pi * r * r, rel=0.12)
    assert not mask[0].any() and not mask[:, 0].any()  # background at the borders


def test_noise_estimate_matches_seed_to_seed_distance(sphere):
    """``noise_cubic_root`` of two independent stimuli sums to their expected squared distance.

    Tolerance: measured ratios (measured/estimated, 4-part jackknife, 6 materials, 32 px) were
    0.99-1.06; for 2 halves 1.03-1.18. We allow 0.75..1.35 for 3 materials at 24 px.
    """
    from translucency.stimuli.batch import PARTS

    c = lambda x: np.cbrt(np.maximum(x, 0.0))
    measured = estimated = 0.0
    for m in (Material(0.1, 5.0, 0.9, 0.0), Material(0.3, 0.5, 0.5, 0.5), Material(0.05, 50.0, 0.3, -0.3)):
        s = _scene(m, sphere, "back")
        a = render_halves(s, spp=64, seed=10, parts=PARTS)
        b = render_halves(s, spp=64, seed=11, parts=PARTS)
        measured += float(np.sum((c(a.image) - c(b.image)) ** 2))
        estimated += a.noise_cubic_root + b.noise_cubic_root
    assert 0.75 < measured / estimated < 1.35


def test_render_errors(sphere):
    from translucency.errors import RenderError

    s = _scene(Material(0.1, 1.0, 0.5, 0.0), sphere)
    with pytest.raises(RenderError, match="spp=0"):
        render_image(s, spp=0, seed=1)
    with pytest.raises(RenderError, match="seed=-1"):
        render_image(s, spp=4, seed=-1)
    with pytest.raises(RenderError, match="multiple of 2"):
        render_halves(s, spp=5, seed=1)
    bad = dict(s, obj={"type": "ply", "filename": "/nonexistent/mesh.ply"})
    with pytest.raises(RenderError, match="Mitsuba cannot load the scene"):
        render_image(bad, spp=4, seed=1)


def test_render_with_an_envmap_file_finishes_through_the_cli(tmp_path, artifacts_dir):
    # `render --envmap FILE` waited forever in load_scene (issue 31): Mitsuba's EXR reader needs a
    # worker of Dr.Jit's pool, and scenes load on one thread, which leaves the pool none. Run as a
    # real process with a time limit; the map's radiance (0.5, unlike the procedural sky's 0.2 to
    # 0.35) must be what the top rows, which see the sky, show.
    import os
    import subprocess
    import sys
    from pathlib import Path

    from translucency.images import read_image, write_exr

    env = write_exr(tmp_path / "sky.exr", np.full((16, 32, 3), 0.5, np.float32))
    out = tmp_path / "set"
    argv = ["render", "--count", "1", "--geometry", "sphere", "--lightings", "front", "--resolution", "16"]
    argv += ["--spp", "4", "--envmap", str(env), "--out", str(out), "--cache", str(tmp_path / "cache")]
    repo = Path(__file__).resolve().parents[2]
    done = subprocess.run(
        [sys.executable, "-m", "translucency", *argv, "--json"],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "PYTHONPATH": str(repo)},
    )
    assert done.returncode == 0, done.stderr
    image = read_image(out / "m000_front.exr")
    if not np.allclose(image[0], 0.5, atol=1e-3):
        _save(artifacts_dir, "envmap", image)
    np.testing.assert_allclose(image[0], 0.5, atol=1e-3)
