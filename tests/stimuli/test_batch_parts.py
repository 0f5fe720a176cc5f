"""The pieces of ``translucency render`` that need no renderer: the request's checks, the render
cache's description, the noise-target refinement and the stimulus-set writer."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from translucency.errors import StimulusError
from translucency.stimuli import Material, read_stimulus_set
from translucency.stimuli.batch import DEFAULT_MAX_SPP, StimulusSetRequest, render_description
from translucency.stimuli.noise_target import REFINEMENT_ROUNDS, next_part_spp, refine_to_noise_target
from translucency.stimuli.parts import PARTS, StimulusParts
from translucency.stimuli.cache import description_key
from translucency.stimuli.io import RENDERING_MARKER, STIMULUS_COLUMNS, write_stimulus_set
from translucency.stimuli.lighting import LIGHTINGS, get_lighting
from translucency.stimuli.scene import SCENE_VERSION, build_scene

MATS = (Material(0.1, 5.0, 0.9, 0.0), Material(0.3, 0.5, 0.3, 0.5))


def test_request_normalises_and_fills_the_defaults(tmp_path):
    request = StimulusSetRequest(iter(MATS), tmp_path, lightings=[" side ", "back", ""], spp=np.int64(8))
    assert request.materials == MATS and request.material_ids == ("m000", "m001")
    assert request.lightings == ("side", "back") and request.spp == 8 and type(request.spp) is int
    assert request.distribution == "beckmann" and StimulusSetRequest(MATS, tmp_path).lightings == tuple(LIGHTINGS)
    assert StimulusSetRequest(MATS, tmp_path, max_spp=3).max_spp == 3  # only checked with a noise target
    with pytest.raises(AttributeError):
        request.spp = 16


@pytest.mark.parametrize(
    "options, match",
    [
        ({"materials": ()}, "no materials to render"),
        ({"materials": ("x",)}, "materials must be Material objects, got str"),
        ({"material_ids": ["a", "a"]}, "material_ids must be unique and one per material"),
        ({"lightings": [" "]}, "no lightings given: choose from front, side, back"),
        ({"lightings": ["side", "side"]}, "lightings side,side repeat a name"),
        ({"spp": 6}, "spp=6 must be a multiple of 4"),
        ({"resolution": 4}, "resolution=4 must be an integer in 8..4096"),
        ({"seed": -1}, "seed=-1 must be a non-negative integer"),
        ({"noise_target": 0}, "noise target 0 must be a positive number"),
        ({"noise_target": 0.1, "max_spp": 10}, "max_spp=10 must be a multiple of 4"),
        ({"noise_target": 0.1, "max_spp": 4, "spp": 8}, "max_spp=4 is below spp=8"),
        ({"noise_target": 0.1, "materials": MATS[:1]}, "a noise target needs at least 2 materials"),
        ({"noise_scale": -1.0}, "noise scale -1.0 must be a positive cubic root distance"),
    ],
)
def test_request_checks_are_one_line_errors(tmp_path, options, match):
    options = {"materials": MATS, **options}
    with pytest.raises(StimulusError, match=match) as info:
        StimulusSetRequest(out=tmp_path, **options)
    assert "\n" not in str(info.value)
    assert not any(tmp_path.iterdir())  # nothing written


def test_request_refuses_an_unsafe_id(tmp_path):
    from translucency.errors import InputFileError

    with pytest.raises(InputFileError, match="material_id 'a/b' is not a valid id"):
        StimulusSetRequest(MATS, tmp_path, material_ids=["a/b", "c"])


class _Ball:
    name, key = "ball", "ball-key"

    def shape_dict(self):
        return {"type": "sphere", "center": [0, 0.5, 0], "radius": 0.5}


def test_render_description_is_the_cache_key_of_before_derived_from_the_scene():
    rig = get_lighting("side")
    versions = {"mitsuba": "1", "drjit": "2", "translucency": "3"}
    for medium_scale in (1.0, 0.75):
        scene = build_scene(MATS[0], _Ball(), rig, width=16, height=16, spp=8, medium_scale=medium_scale)
        got = render_description(
            scene, MATS[0], geometry_key="ball-key", lighting_key=rig.key(), variant="scalar_rgb", versions=versions
        )
        # what batch.py wrote out by hand before the key was derived: cached images stay valid
        before = {
            "scene_version": SCENE_VERSION,
            "material": MATS[0].to_dict(),
            "geometry": "ball-key",
            "lighting": rig.key(),
            "width": 16,
            "height": 16,
            "integrator": "volpath",
            "max_depth": -1,
            "rr_depth": 5,
            "sampler": "independent",
            "variant": "scalar_rgb",
            "versions": versions,
            "distribution": "beckmann",
        }
        if medium_scale != 1.0:
            before["medium_scale"] = medium_scale
        assert description_key(got) == description_key(before)
    # a scene setting that changes the image changes the key
    other = build_scene(MATS[0], _Ball(), rig, width=16, height=16, spp=8, rr_depth=7)
    changed = render_description(
        other, MATS[0], geometry_key="ball-key", lighting_key=rig.key(), variant="scalar_rgb", versions=versions
    )
    assert changed["rr_depth"] == 7 and description_key(changed) != description_key(before)
    # so does a film filter other than the default (the default is named nowhere: keys as before)
    boxed = build_scene(MATS[0], _Ball(), rig, width=16, height=16, spp=8, rfilter="box")
    box_key = render_description(
        boxed, MATS[0], geometry_key="ball-key", lighting_key=rig.key(), variant="scalar_rgb", versions=versions
    )
    assert box_key["rfilter"] == "box" and description_key(box_key) != description_key(before)


def test_next_part_spp_follows_the_one_over_spp_law_within_max():
    assert next_part_spp(16, 0.1, 0.1, 1024) is None  # at the target
    assert next_part_spp(1024, 0.5, 0.1, 1024) is None  # at the maximum
    # 16 * (0.2 / 0.1)^2 * 1.1 = 70.4 spp in all: 54 more, 13 per part
    assert next_part_spp(16, 0.2, 0.1, 1024) == 13
    assert next_part_spp(16, 0.2, 0.1, 32) == 4  # capped at max_spp
    assert next_part_spp(16, 0.1001, 0.1, 1024) == 1  # at least one sample per part
    assert next_part_spp(16, float("inf"), 0.1, 1024) == (1024 - 16) // PARTS


def _fake_stimuli(n=3, size=6, seed=0):
    rng = np.random.default_rng(seed)
    return [StimulusParts(f"m{i:03d}_side", f"m{i:03d}", MATS[0], "side", i, {}, {}) for i in range(n)], rng


def _add(rng, level=lambda i: 0.2 + 0.3 * i):
    """Batches of parts whose noise falls as 1/spp around a flat grey per material."""

    def add_batches(work):
        for s, part_spp in work:
            s.batches.append(int(part_spp))
            i = int(s.material_id[1:])
            for part in s.parts:
                part.append((level(i) + rng.normal(0, 0.3 / np.sqrt(part_spp), (6, 6, 3))).astype(np.float32))

    return add_batches


def test_refinement_adds_batches_until_the_target_and_reports_the_rest():
    stimuli, rng = _fake_stimuli()
    add = _add(rng)
    add([(s, 2) for s in stimuli])
    calls = []
    ratios, scales, unreached = refine_to_noise_target(
        stimuli,
        lambda work: calls.append(len(work)) or add(work),
        ["side"],
        noise_target=0.05,
        max_spp=4096,
        noise_scale=None,
    )
    assert calls and len(calls) <= REFINEMENT_ROUNDS and unreached == []
    assert all(ratios[s.stimulus_id] <= 0.05 for s in stimuli) and scales["side"] > 0
    assert all(s.spp > 8 and s.spp <= 4096 for s in stimuli)

    stimuli, rng = _fake_stimuli(seed=1)
    add = _add(rng)
    add([(s, 2) for s in stimuli])
    _, _, unreached = refine_to_noise_target(stimuli, add, ["side"], noise_target=1e-6, max_spp=64, noise_scale=None)
    assert unreached == [s.stimulus_id for s in stimuli] and all(s.spp == 64 for s in stimuli)

    stimuli, rng = _fake_stimuli(seed=2)
    _add(rng)([(s, 2) for s in stimuli])
    ratios, scales, unreached = refine_to_noise_target(
        stimuli,
        lambda work: pytest.fail("no target: no batches"),
        ["side"],
        noise_target=None,
        max_spp=DEFAULT_MAX_SPP,
        noise_scale=2.0,
    )
    assert unreached == [] and scales == {"side": 2.0}
    assert ratios["m000_side"] == pytest.approx(np.sqrt(2 * stimuli[0].noise()) / 2.0)


def test_refinement_stops_after_its_rounds():
    stimuli, rng = _fake_stimuli()
    add = _add(rng)
    add([(s, 1) for s in stimuli])
    calls = []
    # batches of one sample per part towards a target and a max_spp that are never reached: only the bound stops it
    refine_to_noise_target(
        stimuli,
        lambda work: calls.append(1) or add([(s, 1) for s, _ in work]),
        ["side"],
        noise_target=1e-9,
        max_spp=10**9,
        noise_scale=1.0,
    )
    assert len(calls) == REFINEMENT_ROUNDS


def _rows(ids, lightings, **extra):
    return [
        {
            "stimulus_id": f"{m}_{L}",
            "material_id": m,
            "geometry": "sphere",
            "lighting": L,
            "width": 4,
            "height": 4,
            "spp": 4,
            "seed": 0,
            "image": f"images/{m}_{L}.exr",
            "preview": f"{m}_{L}.png",
            "render_seconds": 0.0,
            **extra,
        }
        for m in ids
        for L in lightings
    ]


def test_write_stimulus_set_is_read_back(tmp_path):
    ids = ["a", "b"]
    images = {f"{m}_{L}": np.full((4, 4, 3), 0.1 + i, np.float32) for i, m in enumerate(ids) for L in ("front", "back")}
    args = dict(
        materials=MATS,
        rows=_rows(ids, ("front", "back"), mask="masks/mask.png", noise_cubic_root=0.5),
        images=images,
        material_ids=ids,
        masks={"masks/mask.png": np.eye(4, dtype=bool)},
        hash_images=True,
        provenance={"config": {"test": 1}, "seeds": {"seed": 0}},
    )
    # Marked while it is written: a write that fails on its way (materials.csv cannot replace a
    # folder) leaves the marker, and readers refuse the half-written set until a write completes.
    (tmp_path / "set" / "materials.csv").mkdir(parents=True)
    with pytest.raises(OSError):
        write_stimulus_set(tmp_path / "set", **args)
    assert (tmp_path / "set" / RENDERING_MARKER).exists()
    with pytest.raises(StimulusError, match="is being written or its render was interrupted"):
        read_stimulus_set(tmp_path / "set")
    (tmp_path / "set" / "materials.csv").rmdir()
    root = write_stimulus_set(tmp_path / "set", **args)
    assert not (root / RENDERING_MARKER).exists()
    sset = read_stimulus_set(root)
    assert list(sset.stimuli.columns) == [*STIMULUS_COLUMNS, "mask", "noise_cubic_root", "image_sha256"]
    assert sset.material_ids == ids and sset.material("b") == MATS[1]
    _, loaded = sset.load_images("back")
    np.testing.assert_array_equal(loaded, np.stack([images["a_back"], images["b_back"]]))
    assert (root / "a_front.png").is_file() and (root / "masks" / "mask.png").is_file()
    assert json.loads((root / "provenance.json").read_text())["config"] == {"test": 1}
    # the hashes are checked: replace an EXR and the set reads as mixed
    from translucency.images import write_exr

    write_exr(root / "images" / "a_front.exr", images["b_back"])
    with pytest.raises(StimulusError, match="mixes two renders"):
        read_stimulus_set(root)


def test_write_stimulus_set_column_order_and_no_preview(tmp_path):
    rows = _rows(["a"], ["side"], noise_ratio=0.1)
    rows[0]["preview"] = ""
    root = write_stimulus_set(
        tmp_path,
        MATS[:1],
        rows,
        {"a_side": np.ones((4, 4, 3), np.float32)},
        material_ids=["a"],
        columns=[*STIMULUS_COLUMNS, "mask", "noise_ratio"],
    )
    table = pd.read_csv(root / "stimuli.csv")
    assert list(table.columns) == [*STIMULUS_COLUMNS, "mask", "noise_ratio"] and table["mask"].isna().all()
    assert not list(root.glob("*.png")) and not (root / "provenance.json").exists()


def test_a_set_written_again_with_fewer_materials_keeps_no_orphans(tmp_path):
    # A killed run with --count 3 leaves c_*.exr; the run with --count 2 that completes the folder
    # removes what its stimuli.csv does not list (issue 24), and keeps what it lists.
    mats = (*MATS, Material(0.2, 1.0, 0.5, 0.0))
    images = {f"{m}_front": np.full((4, 4, 3), 0.1 + i, np.float32) for i, m in enumerate("abc")}
    root = write_stimulus_set(
        tmp_path / "set",
        mats,
        _rows(list("abc"), ("front",), mask="masks/mask.png"),
        images,
        material_ids=list("abc"),
        masks={"masks/mask.png": np.eye(4, dtype=bool)},
    )
    (root / "masks" / "old.png").write_bytes((root / "masks" / "mask.png").read_bytes())
    (root / "notes.txt").write_text("mine")
    write_stimulus_set(
        root,
        MATS,
        _rows(list("ab"), ("front",), mask="masks/mask.png"),
        {k: v for k, v in images.items() if not k.startswith("c")},
        material_ids=list("ab"),
        masks={"masks/mask.png": np.eye(4, dtype=bool)},
    )
    names = sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file())
    assert names == [
        "a_front.png",
        "b_front.png",
        "images/a_front.exr",
        "images/b_front.exr",
        "masks/mask.png",
        "materials.csv",
        "notes.txt",
        "stimuli.csv",
    ]
    assert len(read_stimulus_set(root).stimuli) == 2
