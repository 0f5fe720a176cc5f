"""Lighting rigs: directions, the key light stays out of view, deterministic environment."""

from __future__ import annotations

import math

import numpy as np
import pytest

from translucency.errors import InputFileError, StimulusError
from translucency.stimuli.lighting import (
    CAMERA_FOV,
    CAMERA_ORIGIN,
    CAMERA_TARGET,
    LIGHTINGS,
    get_lighting,
    look_at_matrix,
    procedural_envmap,
)


def _light_corners(rig):
    m = rig.scene_entries()["key_light"]["to_world"]
    return [m @ np.array([x, y, 0.0, 1.0]) for x in (-1, 1) for y in (-1, 1)]


def _in_view(point):
    cam = look_at_matrix(CAMERA_ORIGIN, CAMERA_TARGET)
    local = np.linalg.inv(cam) @ point
    if local[2] <= 0:
        return False  # behind the camera
    half = math.tan(math.radians(CAMERA_FOV / 2))
    return abs(local[0] / local[2]) <= half and abs(local[1] / local[2]) <= half


@pytest.mark.parametrize("name", list(LIGHTINGS))
def test_key_light_is_never_in_view(name):
    rig = get_lighting(name)
    assert not any(_in_view(c) for c in _light_corners(rig))
    # It faces the object: its normal (+z local) points at the target.
    m = rig.scene_entries()["key_light"]["to_world"]
    normal = m[:3, 2] / np.linalg.norm(m[:3, 2])
    to_target = np.asarray(CAMERA_TARGET) - rig.light_position
    assert np.dot(normal, to_target / np.linalg.norm(to_target)) > 0.999


@pytest.mark.parametrize("name", list(LIGHTINGS))
def test_light_does_not_occlude_the_object(name):
    # No ray from the camera to a corner of the object's bounding box (1 unit, on y = 0) meets
    # the light's rectangle.
    m = get_lighting(name).scene_entries()["key_light"]["to_world"]
    inv = np.linalg.inv(m)
    o = inv @ np.array([*CAMERA_ORIGIN, 1.0])
    for x in (-0.5, 0.5):
        for y in (0.0, 1.0):
            for z in (-0.5, 0.5):
                p = inv @ np.array([x, y, z, 1.0])
                t = o[2] / (o[2] - p[2]) if o[2] != p[2] else -1.0
                if 0.0 < t < 1.0:
                    hit = o + t * (p - o)
                    assert not (abs(hit[0]) <= 1 and abs(hit[1]) <= 1)


def test_directions_relative_to_camera():
    cam_dir = np.asarray(CAMERA_ORIGIN) - np.asarray(CAMERA_TARGET)
    cam_dir /= np.linalg.norm(cam_dir)
    front, side, back = (get_lighting(n).light_direction for n in ("front", "side", "back"))
    assert np.dot(front, cam_dir) > 0.5  # towards the camera
    assert abs(np.dot(side, cam_dir)) < 0.1  # perpendicular
    assert np.dot(back, cam_dir) < -0.5  # behind the object


def test_procedural_envmap_is_deterministic_and_brighter_above():
    a, b = procedural_envmap(), procedural_envmap(64, 32)
    assert a.shape == (32, 64, 3) and a.dtype == np.float32
    np.testing.assert_array_equal(a, b)
    assert a[0].mean() < a[15].mean()  # the sky brightens towards the horizon
    assert np.allclose(a[17:], 0.3)  # a grey floor below it: a nearly uniform backdrop
    assert not a.flags.writeable


def test_errors_and_envmap_hash(tmp_path):
    with pytest.raises(StimulusError, match="unknown lighting 'top'"):
        get_lighting("top")
    with pytest.raises(InputFileError, match="environment map .* not found"):
        get_lighting("front", envmap=tmp_path / "none.exr")
    from translucency.images import write_exr

    env = write_exr(tmp_path / "env.exr", np.ones((8, 16, 3), np.float32))
    rig = get_lighting("front", envmap=env)
    assert rig.key() != get_lighting("front").key()
    assert rig.scene_entries()["environment"]["filename"] == str(env)


def test_unreadable_or_misshapen_envmap_fails_before_rendering(tmp_path):
    from translucency.images import write_exr

    junk = tmp_path / "junk.exr"
    junk.write_text("not an image")
    with pytest.raises(InputFileError, match="junk.exr is not a readable EXR"):
        get_lighting("side", envmap=junk)
    square = write_exr(tmp_path / "square.exr", np.ones((16, 16, 3), np.float32))
    with pytest.raises(InputFileError, match="lat-long"):
        get_lighting("side", envmap=square)
    text = tmp_path / "env.txt"
    text.write_text("x")
    with pytest.raises(InputFileError, match="expected an .exr or .hdr"):
        get_lighting("side", envmap=text)


@pytest.mark.parametrize(
    "value, words",
    [(np.nan, "1 NaN value"), (np.inf, "1 infinite value"), (-0.5, "1 negative value")],
)
def test_an_envmap_with_a_bad_texel_is_refused_naming_it(tmp_path, value, words):
    from translucency.images import write_exr

    sky = np.full((8, 16, 3), 0.5, np.float32)
    sky[2, 7, 1] = value
    env = write_exr(tmp_path / "env.exr", sky)
    with pytest.raises(InputFileError, match=rf"env\.exr has {words}\(s\) \(first at row 2, column 7\)"):
        get_lighting("front", envmap=env)
    # the same map, once fixed, is taken: the check looks at the texels, not at the file
    sky[2, 7, 1] = 0.5
    get_lighting("front", envmap=write_exr(tmp_path / "env.exr", sky))


def test_a_black_envmap_is_refused_and_a_very_bright_one_taken(tmp_path):
    from translucency.images import write_exr

    with pytest.raises(InputFileError, match=r"black \(every value is 0\)"):
        get_lighting("front", envmap=write_exr(tmp_path / "black.exr", np.zeros((8, 16, 3), np.float32)))
    # 1e30 is finite: it renders (white), so it is not refused
    get_lighting("front", envmap=write_exr(tmp_path / "bright.exr", np.full((8, 16, 3), 1e30, np.float32)))
