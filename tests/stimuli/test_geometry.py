"""Geometry: the procedural statue, built-ins, mesh files (normalised, oriented, cached), errors.

Reference values: a ball of diameter 1 is 1 thick everywhere; a slab is as thick as it is high;
the Stanford meshes are watertight with positive signed volume (``../shared/data/meshes/SOURCES.md``).
"""

from __future__ import annotations

import dataclasses
import errno
import os
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import trimesh

from translucency.errors import InputFileError, StimulusError
from translucency.stimuli import geometry as geometry_module
from translucency.stimuli._sdf import StatueParams, mesh_sdf, statue_sdf
from translucency.stimuli.geometry import (
    BUILTIN_GEOMETRIES,
    Geometry,
    ThicknessStats,
    load_geometry,
    measure_thickness,
    thickness_matched_size,
)
from translucency.stimuli.geometry.meshes import _normalise_and_store

STANFORD = ("lucy", "armadillo", "bunny", "xyzrgb_dragon")


@pytest.fixture(scope="module")
def geometry_cache(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("geometry-cache")


@pytest.fixture(scope="module")
def statue(geometry_cache) -> Geometry:
    return load_geometry("statue", cache_dir=geometry_cache)


def _assert_placed(g: Geometry, size: float = 1.0) -> None:
    vertices, _ = g.mesh_arrays()
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    assert max(hi - lo) == pytest.approx(size, abs=1e-5)
    assert lo[1] == pytest.approx(0.0, abs=1e-6)  # resting on the ground plane
    assert (lo[0] + hi[0]) / 2 == pytest.approx(0.0, abs=1e-6)
    assert (lo[2] + hi[2]) / 2 == pytest.approx(0.0, abs=1e-6)
    np.testing.assert_allclose(g.bbox_min, lo, atol=1e-5)
    np.testing.assert_allclose(g.bbox_max, hi, atol=1e-5)
    assert g.size == pytest.approx(size, abs=1e-5)


def _ply_header(path: Path) -> str:
    return path.read_bytes().split(b"end_header")[0].decode("ascii")


# --- statue -------------------------------------------------------------------------------------


def test_statue_is_watertight_single_body_and_placed(statue):
    assert statue.name == "statue" and statue.source == "builtin:statue"
    assert statue.watertight and statue.volume > 0
    assert 30_000 <= statue.triangle_count <= 100_000
    _assert_placed(statue)
    vertices, faces = statue.mesh_arrays()
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
    assert mesh.body_count == 1  # wings, staff and arms are all attached


def test_statue_has_thick_and_thin_parts(statue):
    t = statue.thickness
    assert statue.thickness_ratio == t.p95 / t.p05 >= 10.0
    # Thin: the wing sheets (designed 0.014 design units = 0.013 scene units at their rim).
    assert t.p05 < 0.02
    # Thick: the pedestal (0.12 + 0.024 design units = 0.135 scene units high).
    assert t.p95 > 0.09


def test_statue_pedestal_has_sharp_edges(statue):
    vertices, faces = statue.mesh_arrays()
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    angles = np.degrees(mesh.face_adjacency_angles)
    # A 90-degree box edge comes out of marching cubes as one fold of 90 degrees or a chamfer of
    # two 45-degree folds: either way folds of at least 40 degrees run along the pedestal's rim.
    sharp = mesh.face_adjacency_edges[angles > 40.0]
    midpoints = mesh.vertices[sharp].mean(axis=1)
    bottom_rim = midpoints[midpoints[:, 1] < 0.01]
    perimeter = 2 * (statue.extents[0] * 0.4 / 0.72 + statue.extents[2] * 0.3 / 0.45)  # pedestal footprint
    spacing = np.sqrt(2 * mesh.area / len(mesh.faces))
    assert len(bottom_rim) > 0.8 * perimeter / spacing


def test_statue_has_fine_surface_detail(geometry_cache, statue, tmp_path):
    # Switching off the grooves and noise smooths the figure: the angles between its neighbouring
    # faces (above the pedestal) drop from several degrees to under one (median). The smooth one is
    # made as load_geometry makes the statue, from the generator and the shared normalisation.
    smooth = dataclasses.replace(StatueParams(), fold_depth=0.0, noise_amplitude=0.0)
    payload = geometry_module._builtin_payload("statue", 1.0)
    key = geometry_module._hash({**payload, "params": smooth.as_dict()})
    assert statue.key == geometry_module._hash(payload) and key != statue.key  # parameters enter the key
    vertices, faces = mesh_sdf(lambda p: statue_sdf(p, smooth), *geometry_module._STATUE_BOUNDS, smooth.pitch)
    plain = _normalise_and_store(
        vertices,
        faces,
        name="statue",
        key=key,
        source="builtin:statue",
        cache=tmp_path,
        size=1.0,
        face_normals=False,
        started=time.perf_counter(),
    )

    def median_fold_degrees(g):
        mesh = trimesh.Trimesh(*g.mesh_arrays(), process=False)
        above = mesh.vertices[mesh.face_adjacency_edges].mean(axis=1)[:, 1] > 0.3
        return float(np.median(np.degrees(mesh.face_adjacency_angles[above])))

    detailed, smoothed = median_fold_degrees(statue), median_fold_degrees(plain)
    assert detailed > 3.0 and smoothed < 1.0 and statue.surface_area > plain.surface_area


def test_statue_is_deterministic(statue, tmp_path):
    again = load_geometry("statue", cache_dir=tmp_path)  # generated afresh in an empty cache
    assert again.key == statue.key
    assert again.mesh_path != statue.mesh_path
    v1, f1 = statue.mesh_arrays()
    v2, f2 = again.mesh_arrays()
    np.testing.assert_array_equal(f1, f2)
    np.testing.assert_array_equal(v1, v2)
    assert again == dataclasses.replace(statue, mesh_path=again.mesh_path)


def test_statue_is_the_default_and_names_are_case_insensitive(geometry_cache, statue):
    assert geometry_module.DEFAULT_GEOMETRY == "statue"
    assert load_geometry(" Statue ", cache_dir=geometry_cache).key == statue.key
    # None (an option left unset on the command line) means the default too.
    assert load_geometry(None, cache_dir=geometry_cache) == statue


# --- sphere and cube ----------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["sphere", "cube"])
def test_builtin_placement(name, geometry_cache):
    g = load_geometry(name, cache_dir=geometry_cache)
    assert g.watertight and g.volume > 0 and not g.normals_flipped
    _assert_placed(g)
    np.testing.assert_allclose(g.bbox_min, (-0.5, 0.0, -0.5), atol=1e-6)
    np.testing.assert_allclose(g.bbox_max, (0.5, 1.0, 0.5), atol=1e-6)


def test_sphere_and_cube_shape_dicts(geometry_cache):
    sphere = load_geometry("sphere", cache_dir=geometry_cache)
    cube = load_geometry("cube", cache_dir=geometry_cache)
    assert sphere.shape_dict() == {"type": "ply", "filename": str(sphere.mesh_path), "face_normals": False}
    assert cube.shape_dict()["face_normals"] is True  # flat faces, no smoothing across the edges
    assert "bsdf" not in cube.shape_dict() and "interior" not in cube.shape_dict()
    assert sphere.volume == pytest.approx(np.pi / 6, rel=0.01)  # ball of diameter 1
    assert cube.volume == pytest.approx(1.0, rel=1e-9)
    assert len({sphere.key, cube.key}) == 2


def test_size_scales_the_placement(geometry_cache):
    unit = load_geometry("sphere", cache_dir=geometry_cache)
    double = load_geometry("sphere", cache_dir=geometry_cache, size=2.0)
    assert double.key != unit.key
    _assert_placed(double, size=2.0)
    assert double.thickness.median == pytest.approx(2 * unit.thickness.median, rel=0.01)


# --- thickness measure --------------------------------------------------------------------------


def test_thickness_of_a_ball_is_its_diameter():
    ball = trimesh.creation.icosphere(subdivisions=4, radius=0.5)
    t = measure_thickness(ball.vertices, ball.faces)
    assert t.median == pytest.approx(1.0, rel=0.01)
    assert t.p05 == pytest.approx(1.0, rel=0.02)
    assert t.ratio == pytest.approx(1.0, abs=0.03)


def test_thickness_of_a_slab_is_its_height():
    slab = trimesh.creation.box(extents=(1.0, 0.05, 1.0))
    for _ in range(5):
        slab = slab.subdivide()
    t = measure_thickness(slab.vertices, slab.faces)
    assert t.median == pytest.approx(0.05, rel=0.02)


def test_thickness_matched_size(geometry_cache, statue):
    sphere = load_geometry("sphere", cache_dir=geometry_cache)
    size = thickness_matched_size(sphere, statue)
    assert size == pytest.approx(statue.thickness.p95, rel=1e-6)  # a ball is as thick as it is wide
    matched = load_geometry("sphere", cache_dir=geometry_cache, size=size)
    assert matched.thickness.p95 == pytest.approx(statue.thickness.p95, rel=0.01)
    with pytest.raises(StimulusError, match="unknown thickness statistic 'mean'"):
        thickness_matched_size(sphere, statue, statistic="mean")


def test_thickness_stats_validate():
    with pytest.raises(ValueError, match="positive and ordered"):
        ThicknessStats(p05=0.2, median=0.1, p95=0.3, maximum=0.4)


# --- mesh files ---------------------------------------------------------------------------------


def test_inverted_mesh_is_flipped_outwards(tmp_path):
    ball = trimesh.creation.icosphere(subdivisions=3, radius=3.0)
    ball.apply_translation((10.0, -4.0, 2.0))
    ball.invert()
    assert ball.volume < 0
    path = tmp_path / "inside_out.obj"
    ball.export(path)
    g = load_geometry(path, cache_dir=tmp_path / "cache")
    assert g.normals_flipped and g.volume > 0
    assert g.source_scale == pytest.approx(1 / 6.0, rel=1e-3)
    _assert_placed(g)
    vertices, faces = g.mesh_arrays()
    assert trimesh.Trimesh(vertices, faces, process=False).volume > 0


def test_ply_input_and_vertex_merging(tmp_path):
    # An OBJ/PLY written with one vertex per face corner (unmerged) must still come out watertight.
    box = trimesh.creation.box(extents=(2.0, 4.0, 1.0))
    soup = trimesh.Trimesh(box.vertices[box.faces].reshape(-1, 3), np.arange(36).reshape(-1, 3), process=False)
    path = tmp_path / "soup.ply"
    soup.export(path)
    g = load_geometry(path, cache_dir=tmp_path / "cache")
    assert g.watertight and g.vertex_count == 8 and g.triangle_count == 12
    np.testing.assert_allclose(g.extents, (0.5, 1.0, 0.25), atol=1e-6)


def test_non_watertight_mesh_warns(tmp_path):
    ball = trimesh.creation.icosphere(subdivisions=3)
    open_ball = trimesh.Trimesh(ball.vertices, ball.faces[:-10], process=False)
    path = tmp_path / "open.ply"
    open_ball.export(path)
    with pytest.warns(UserWarning, match="open.ply is not watertight") as record:
        g = load_geometry(path, cache_dir=tmp_path / "cache")
    assert not g.watertight
    assert record[0].filename == __file__  # stacklevel=2: points at the caller
    with pytest.warns(UserWarning, match="not watertight"):  # again from the cache
        load_geometry(path, cache_dir=tmp_path / "cache")


def test_watertight_mesh_does_not_warn(tmp_path):
    path = tmp_path / "ball.obj"
    trimesh.creation.icosphere(subdivisions=2).export(path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_geometry(path, cache_dir=tmp_path / "cache")


@pytest.mark.parametrize("stem", STANFORD)
def test_stanford_meshes_load_oriented_and_placed(stem, shared_data, geometry_cache):
    path = shared_data / "meshes" / f"{stem}.obj"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # all four are watertight (SOURCES.md): no warning
        g = load_geometry(path, cache_dir=geometry_cache)
    assert g.name == stem and g.source == str(path.resolve())
    assert g.watertight and g.volume > 0 and not g.normals_flipped
    _assert_placed(g)
    # Normals are left to Mitsuba (the dragon's vn are not unit length): none in the PLY.
    header = _ply_header(g.mesh_path)
    assert "property float x" in header and " nx" not in header
    assert g.thickness.p05 > 0


def test_stanford_lucy_matches_source_figures(shared_data, geometry_cache):
    g = load_geometry(shared_data / "meshes" / "lucy.obj", cache_dir=geometry_cache)
    assert g.triangle_count == 99_970  # SOURCES.md
    # Extents 930.1 x 1597.2 x 533.8 (Y up): height becomes 1.
    np.testing.assert_allclose(g.extents, (930.1 / 1597.2, 1.0, 533.8 / 1597.2), atol=1e-3)


# --- cache --------------------------------------------------------------------------------------


def test_cache_is_reused_without_regenerating(geometry_cache, statue):
    # A rebuild replaces both files atomically (new inodes): a hit leaves them, and the folder, as they were.
    files = (statue.mesh_path, statue.mesh_path.with_suffix(".json"))
    before = [(os.stat(f).st_ino, os.stat(f).st_mtime_ns) for f in files]
    listing = sorted(geometry_cache.iterdir())
    again = load_geometry("statue", cache_dir=geometry_cache)
    assert again == statue
    assert [(os.stat(f).st_ino, os.stat(f).st_mtime_ns) for f in files] == before
    assert sorted(geometry_cache.iterdir()) == listing


def test_broken_cache_entry_is_rebuilt(tmp_path):
    g = load_geometry("cube", cache_dir=tmp_path)
    sidecar = g.mesh_path.with_suffix(".json")
    sidecar.write_text("{not json")
    again = load_geometry("cube", cache_dir=tmp_path)
    assert again == g
    assert sidecar.read_text().startswith("{")
    assert not list(tmp_path.glob(".*.tmp"))  # atomic writes leave no temporaries


def test_file_key_follows_content(tmp_path):
    path = tmp_path / "thing.obj"
    trimesh.creation.icosphere(subdivisions=2).export(path)
    first = load_geometry(path, cache_dir=tmp_path / "cache")
    trimesh.creation.box().export(path)
    second = load_geometry(path, cache_dir=tmp_path / "cache")
    assert first.key != second.key and second.triangle_count == 12
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    copy = elsewhere / "thing.obj"
    copy.write_bytes(path.read_bytes())
    third = load_geometry(copy, cache_dir=tmp_path / "cache")
    assert third.key == second.key and third.mesh_path == second.mesh_path
    assert third.source == str(copy.resolve())


def test_default_cache_dir(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    path = geometry_module.default_geometry_cache()
    assert path.name == "geometry" and "translucency" in str(path)


# --- errors -------------------------------------------------------------------------------------


def test_unknown_name_lists_builtins(tmp_path):
    with pytest.raises(StimulusError, match=r"unknown geometry 'teapot': use one of statue, sphere, cube"):
        load_geometry("teapot", cache_dir=tmp_path)
    assert BUILTIN_GEOMETRIES == ("statue", "sphere", "cube")


def test_spec_of_the_wrong_type(tmp_path):
    with pytest.raises(StimulusError, match=r"geometry 3 must be a name \(statue, sphere, cube\) or a mesh path"):
        load_geometry(3, cache_dir=tmp_path)


def test_missing_file(tmp_path):
    with pytest.raises(InputFileError, match=r"mesh file not found: .*nothere\.obj"):
        load_geometry(tmp_path / "nothere.obj", cache_dir=tmp_path)


def test_unsupported_suffix(tmp_path):
    path = tmp_path / "model.stl"
    trimesh.creation.box().export(path)
    with pytest.raises(InputFileError, match=r"unsupported mesh file .*model\.stl \(suffix '\.stl'\)"):
        load_geometry(path, cache_dir=tmp_path)


@pytest.mark.parametrize(
    ("filename", "content", "message"),
    [
        ("notes.obj", b"this is a shopping list\nmilk\neggs\n", r"notes\.obj has no triangles"),
        ("empty.ply", b"", r"empty\.ply is empty"),
        ("empty.obj", b"   \n", r"empty\.obj is empty"),
        ("text.ply", b"hello, not a ply\n", r"text\.ply is not a readable PLY mesh"),
        ("points.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\n", r"points\.obj has no triangles"),
        ("line.obj", b"v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n", r"line\.obj has only degenerate faces"),
    ],
)
def test_file_that_is_not_a_mesh(tmp_path, filename, content, message):
    path = tmp_path / filename
    path.write_bytes(content)
    with pytest.raises(InputFileError, match=message):
        load_geometry(path, cache_dir=tmp_path / "cache")


def test_folder_instead_of_file(tmp_path):
    folder = tmp_path / "meshes.obj"
    folder.mkdir()
    with pytest.raises(InputFileError, match="is a folder"):
        load_geometry(folder, cache_dir=tmp_path)


def test_unreadable_file(tmp_path, monkeypatch):
    path = tmp_path / "locked.obj"
    trimesh.creation.box().export(path)
    path.chmod(0)
    if os.access(path, os.R_OK):
        # Root (as in CI) and Windows read a mode-0 file anyway: there, reading this one path fails as
        # the OS makes it fail for everyone else, so that the error is checked everywhere.
        read_bytes = Path.read_bytes

        def refuse(self: Path) -> bytes:
            if self.resolve() == path.resolve():
                raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(self))
            return read_bytes(self)

        monkeypatch.setattr(Path, "read_bytes", refuse)
    try:
        with pytest.raises(InputFileError, match=r"cannot read mesh file .*locked\.obj: Permission denied"):
            load_geometry(path, cache_dir=tmp_path / "cache")
    finally:
        path.chmod(0o644)


def test_unwritable_cache(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    with pytest.raises(InputFileError, match=r"cannot write to output folder .*a-file/geometry"):
        load_geometry("cube", cache_dir=blocker / "geometry")


def test_a_cache_hit_writes_nothing_so_a_read_only_cache_still_serves_it(tmp_path):
    # root writes into a chmod-ed folder anyway, so the test looks for writes instead of refusing them:
    # a write probe, a temporary file or a rebuild would each change a folder's modification time
    g = load_geometry("cube", cache_dir=tmp_path)
    folders = [Path(root) for root, _, _ in os.walk(tmp_path)]
    long_ago = 1_000_000_000 * 10**9
    for folder in folders:
        os.utime(folder, ns=(long_ago, long_ago))
    assert load_geometry("cube", cache_dir=tmp_path) == g
    assert [folder.stat().st_mtime_ns for folder in folders] == [long_ago] * len(folders)
    load_geometry("sphere", cache_dir=tmp_path)  # a miss writes (and so needs a writable folder)
    assert tmp_path.stat().st_mtime_ns != long_ago


@pytest.mark.parametrize("size", [0.0, -1.0, float("nan")])
def test_bad_size(size, tmp_path):
    with pytest.raises(StimulusError, match="size=.* must be a positive number"):
        load_geometry("cube", cache_dir=tmp_path, size=size)


def test_error_messages_are_one_line(tmp_path):
    for spec in ("teapot", tmp_path / "missing.ply", tmp_path / "x.stl"):
        with pytest.raises((StimulusError, InputFileError)) as info:
            load_geometry(spec, cache_dir=tmp_path)
        assert "\n" not in str(info.value)


# --- rendering ----------------------------------------------------------------------------------


def _render_pair(g: Geometry, artifacts_dir: Path):
    """16x16 renders of the scene with and without the object, and the object's mask."""
    from translucency.stimuli.lighting import get_lighting
    from translucency.stimuli.materials import Material
    from translucency.stimuli.render import object_mask, render_image
    from translucency.stimuli.scene import build_scene

    scene = build_scene(Material(0.2, 5.0, 0.8, 0.0), g, get_lighting("side"), width=16, height=16, spp=4)
    empty = {k: v for k, v in scene.items() if k != "obj"}
    with_object = render_image(scene, spp=4, seed=1)
    without = render_image(empty, spp=4, seed=1)
    mask = object_mask(scene)
    return with_object, without, mask


@pytest.mark.slow
@pytest.mark.parametrize("spec", ["statue", "sphere", "cube", *STANFORD])
def test_geometry_renders_visibly(spec, request, geometry_cache, artifacts_dir):
    # Only the Stanford meshes need the shared data (built-ins render without it).
    path = request.getfixturevalue("shared_data") / "meshes" / f"{spec}.obj" if spec in STANFORD else spec
    g = load_geometry(path, cache_dir=geometry_cache)
    with_object, without, mask = _render_pair(g, artifacts_dir)
    difference = np.abs(with_object - without).mean(axis=2)
    try:
        assert np.isfinite(with_object).all()
        # The object covers a good part of the frame (the camera frames a 1-unit object) ...
        assert 0.05 < mask.mean() < 0.9
        # ... and changes the image there (in mean over its pixels, beyond the 4-spp noise).
        assert difference[mask].mean() > 3 * difference[~mask].mean()
    except AssertionError:
        from translucency.images import write_exr

        write_exr(artifacts_dir / f"geometry-{g.name}-16px.exr", with_object)
        raise
