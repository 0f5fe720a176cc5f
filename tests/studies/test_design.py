"""2AFC design: triplet counts (paper Section 3.2.2: 1,680 per lighting for M = 16, 5,040 over three),
side randomisation, control trials, HIT packing, the study folder and bad input."""

from __future__ import annotations

import json
from math import comb

import numpy as np
import pandas as pd
import pytest

from _twoafc_helpers import make_stimulus_set
from translucency.cli import main
from translucency.errors import StudyError
from translucency.studies.triplets.design import DesignSpec, all_triplets, make_design, select_stimuli
from translucency.studies.io import read_study


def _stimuli(m: int, lightings=("front", "side", "back")) -> pd.DataFrame:
    return pd.DataFrame(
        [{"stimulus_id": f"s{i}_{lt}", "material_id": f"m{i}", "lighting": lt} for lt in lightings for i in range(m)]
    )


def test_paper_triplet_counts():
    triplets = all_triplets(_stimuli(16))
    assert len(triplets) == 5040  # paper: 5,040 triplets
    assert (triplets.groupby("lighting").size() == 1680).all()  # 16 x C(15, 2)
    # every triplet once: (reference, unordered pair, lighting) unique, candidates distinct from each other and from r
    key = triplets.apply(lambda r: (r.reference, frozenset((r.candidate_a, r.candidate_b)), r.lighting), axis=1)
    assert key.is_unique
    assert (triplets["candidate_a"] != triplets["candidate_b"]).all()
    assert (triplets["reference"] != triplets["candidate_a"]).all() and (
        triplets["reference"] != triplets["candidate_b"]
    ).all()
    # never mixes lightings within a triplet
    light_of = lambda s: s.split("_")[1]  # noqa: E731
    assert all(light_of(r) == light_of(a) == light_of(b) == lt for r, a, b, lt in triplets.itertuples(index=False))


@pytest.mark.parametrize("m", [3, 4, 7])
def test_triplets_per_lighting(m):
    assert len(all_triplets(_stimuli(m, ("front",)))) == m * comb(m - 1, 2)


def test_design_sides_controls_and_hits():
    spec = DesignSpec(answers_per_triplet=5, hit_size=17, controls_per_hit=3, seed=7)
    design = make_design(_stimuli(6), spec)
    tests = design[~design["is_control"]]
    controls = design[design["is_control"]]
    assert len(tests) == 3 * 6 * comb(5, 2)
    assert design["trial_id"].is_unique
    # left/right randomised: about half the triplets are swapped from the canonical order
    canonical = all_triplets(_stimuli(6))
    merged = tests.merge(canonical, on=["reference", "lighting"], suffixes=("", "_c"))
    same_pair = merged[
        ((merged.candidate_a == merged.candidate_a_c) & (merged.candidate_b == merged.candidate_b_c))
        | ((merged.candidate_a == merged.candidate_b_c) & (merged.candidate_b == merged.candidate_a_c))
    ]
    swapped = (same_pair.candidate_a == same_pair.candidate_b_c).mean()
    assert 0.35 < swapped < 0.65
    # controls: the expected side shows the reference itself, the other side a different material of that lighting
    n_hits = design["hit_id"].nunique()
    assert (controls.groupby("hit_id").size() == 3).all() and len(controls) == 3 * n_hits
    for row in controls.itertuples():
        same = row.candidate_a if row.expected == "a" else row.candidate_b
        other = row.candidate_b if row.expected == "a" else row.candidate_a
        assert same == row.reference and other != row.reference
        assert other.split("_")[1] == row.lighting
    assert set(controls["expected"]) == {"a", "b"}
    assert (tests["expected"] == "").all()
    # HIT packing: sizes differ by at most one; positions are 1..n within each HIT
    test_sizes = tests.groupby("hit_id").size()
    assert test_sizes.max() <= 17 and test_sizes.max() - test_sizes.min() <= 1
    for _, hit in design.groupby("hit_id"):
        assert sorted(hit["position"]) == list(range(1, len(hit) + 1))


def test_design_is_deterministic_by_seed():
    a = make_design(_stimuli(5), DesignSpec(seed=3, hit_size=10))
    b = make_design(_stimuli(5), DesignSpec(seed=3, hit_size=10))
    c = make_design(_stimuli(5), DesignSpec(seed=4, hit_size=10))
    pd.testing.assert_frame_equal(a, b)
    assert not a.equals(c)


def test_create_study_folder(tmp_path):
    stimuli = make_stimulus_set(tmp_path / "set", n_materials=5)
    rc = main(
        [
            "study",
            "design",
            "--stimuli",
            str(stimuli),
            "--out",
            str(tmp_path / "study"),
            "--count",
            "4",
            "--hit-size",
            "10",
            "--answers-per-triplet",
            "3",
            "--seed",
            "1",
            "--json",
        ]
    )
    assert rc == 0
    study = read_study(tmp_path / "study")
    assert len(study.design[~study.design["is_control"]]) == 3 * 4 * comb(3, 2)
    assert study.config["assignments_per_hit"] == 3 and study.answers_per_triplet == 3
    assert set(study.stimuli["material_id"]) == {"m000", "m001", "m002", "m003"}
    for sid in study.stimuli["stimulus_id"]:
        assert study.image_file(sid).is_file()
        assert study.image_file(sid).read_bytes() == (stimuli / f"{sid}.png").read_bytes()  # the preview, as is
    prov = json.loads((tmp_path / "study" / "provenance.json").read_text())
    assert prov["seeds"]["design"] == 1 and prov["inputs_hash"]


def test_study_pngs_encode_the_exr_without_a_preview(tmp_path):
    from PIL import Image

    from translucency.images import preview_8bit, read_image

    stimuli = make_stimulus_set(tmp_path / "set", n_materials=3, lightings=("front",))
    table = pd.read_csv(stimuli / "stimuli.csv")
    table.assign(preview="").to_csv(stimuli / "stimuli.csv", index=False)
    for png in stimuli.glob("*.png"):
        png.unlink()
    assert (
        main(["study", "design", "--stimuli", str(stimuli), "--out", str(tmp_path / "study"), "--hit-size", "3"]) == 0
    )
    for sid in table["stimulus_id"]:
        with Image.open(tmp_path / "study" / "images" / f"{sid}.png") as im:
            shown = np.asarray(im)
        np.testing.assert_array_equal(shown, preview_8bit(read_image(stimuli / f"{sid}.exr")))


def test_materials_by_id_and_errors(tmp_path):
    stimuli = make_stimulus_set(tmp_path / "set", n_materials=4, lightings=("front",))
    from translucency.stimuli.io import read_stimulus_set

    s = read_stimulus_set(stimuli)
    chosen = select_stimuli(s.stimuli, s.material_ids, "m000,m002,m003", None)
    assert list(chosen["material_id"]) == ["m000", "m002", "m003"]
    with pytest.raises(StudyError, match="unknown material id"):
        select_stimuli(s.stimuli, s.material_ids, "m000,m009,m002", None)
    with pytest.raises(StudyError, match="at least 3 materials"):
        select_stimuli(s.stimuli, s.material_ids, "m000,m001", None)
    with pytest.raises(StudyError, match="unknown lighting"):
        select_stimuli(s.stimuli, s.material_ids, None, ["back"])
    with pytest.raises(StudyError, match="hit_size"):
        DesignSpec(hit_size=0)


def test_design_cli_bad_input(tmp_path, capsys):
    rc = main(["study", "design", "--stimuli", str(tmp_path / "missing"), "--out", str(tmp_path / "study")])
    err = capsys.readouterr().err.strip()
    assert rc == 1 and err.startswith("translucency: ") and len(err.splitlines()) == 1
    assert "not found" in err
    assert not (tmp_path / "study").exists()
