"""The chromatic 2AFC design (issue 16): hue change against translucency change, and the study path on it."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from translucency.cli import main
from translucency.errors import StudyError
from translucency.stimuli.io import write_stimulus_set
from translucency.stimuli.materials import Material, hue_variants
from translucency.studies.triplets.design import DesignSpec, chromatic_groups, chromatic_triplets, make_design
from translucency.studies.io import read_study

HUES = (30.0, 150.0, 270.0)
LIGHTINGS = ("front", "side")


def _chromatic_set(root, n_translucencies=3, size=8, seed=0, with_grey=True):
    """Translucencies i (brightness rising with i) each in HUES (a small tint per hue), plus one grey."""
    rng = np.random.default_rng(seed)
    materials, ids, looks = [], [], []
    for i in range(n_translucencies):
        base = Material(0.1 + 0.05 * i, 2.0 + 3 * i, 0.3 + 0.1 * i, 0.0)
        variants, clipped = hue_variants(base, HUES, 0.05)
        assert not any(clipped)
        for h, v in enumerate(variants):
            materials.append(v)
            ids.append(f"t{i}h{h}")
            looks.append(0.1 + 0.25 * i + np.array(v.rgb) * 0.05)
    if with_grey:
        materials.append(Material(0.2, 1.0, 0.5, 0.0))
        ids.append("grey")
        looks.append(np.full(3, 0.5))
    rows, images = [], {}
    for lighting in LIGHTINGS:
        for mid, look in zip(ids, looks):
            sid = f"{mid}_{lighting}"
            images[sid] = (np.ones((size, size, 3)) * look + rng.normal(0, 0.003, (size, size, 3))).astype(np.float32)
            rows.append(
                dict(
                    stimulus_id=sid,
                    material_id=mid,
                    geometry="sphere",
                    lighting=lighting,
                    width=size,
                    height=size,
                    spp=4,
                    seed=0,
                    image=f"{sid}.exr",
                    preview=f"{sid}.png",
                    render_seconds=0.01,
                )
            )
    return write_stimulus_set(root, materials, rows, images, material_ids=ids)


def test_groups_read_translucency_and_hue_from_materials_csv(tmp_path):
    from translucency.stimuli.io import read_stimulus_set

    groups = chromatic_groups(read_stimulus_set(_chromatic_set(tmp_path / "set")).materials).set_index("material_id")
    assert (
        groups.loc["t0h0", "translucency"] == groups.loc["t0h2", "translucency"] != groups.loc["t1h0", "translucency"]
    )
    assert groups.loc["t0h1", "hue_group"] == groups.loc["t2h1", "hue_group"] != groups.loc["t0h0", "hue_group"]
    assert groups.loc["t1h2", "hue"] == pytest.approx(270.0, abs=1e-3)
    assert groups.loc["grey", "hue_group"] == "" and np.isnan(groups.loc["grey", "hue"])


def test_chromatic_triplet_structure(tmp_path):
    from translucency.stimuli.io import read_stimulus_set

    sset = read_stimulus_set(_chromatic_set(tmp_path / "set"))
    groups = chromatic_groups(sset.materials)
    stimuli = sset.stimuli[["stimulus_id", "material_id", "lighting"]]
    triplets = chromatic_triplets(stimuli, groups)
    t, h = 3, len(HUES)
    assert (triplets.groupby("lighting").size() == t * h * (h - 1) * (t - 1)).all()
    info = groups.set_index("material_id")
    material = dict(zip(stimuli["stimulus_id"], stimuli["material_id"]))
    for ref, a, b, lighting in triplets.itertuples(index=False):
        r, ca, cb = (info.loc[material[s]] for s in (ref, a, b))
        # a: same translucency, other hue; b: other translucency, same hue; all under one lighting
        assert ca["translucency"] == r["translucency"] and ca["hue_group"] != r["hue_group"]
        assert cb["translucency"] != r["translucency"] and cb["hue_group"] == r["hue_group"]
        assert all(s.endswith(lighting) for s in (ref, a, b))
        assert "grey" not in (material[ref], material[a], material[b])
    assert not triplets.duplicated().any()
    # Packed like any design: sides randomised, controls added, every triplet once.
    design = make_design(stimuli, DesignSpec(hit_size=10, controls_per_hit=1, seed=3), triplets=triplets)
    tests = design[~design["is_control"]]
    assert len(tests) == len(triplets)
    translucency_of = {sid: info.loc[m, "translucency"] for sid, m in material.items()}
    left_is_same = np.mean(
        [translucency_of[a] == translucency_of[r] for r, a in zip(tests["reference"], tests["candidate_a"])]
    )
    assert 0.3 < left_is_same < 0.7  # sides randomised
    assert set(map(frozenset, tests[["reference", "candidate_a", "candidate_b"]].to_numpy())) == set(
        map(frozenset, triplets[["reference", "candidate_a", "candidate_b"]].to_numpy())
    )


def test_chromatic_design_refuses_a_grey_set_or_unshared_hues(tmp_path):
    from _twoafc_helpers import make_stimulus_set

    grey = make_stimulus_set(tmp_path / "grey", n_materials=4)
    with pytest.raises(StudyError, match="albedo_r"):
        from translucency.studies.triplets.design import create_study

        create_study(grey, tmp_path / "study", chromatic=True)
    stimuli = pd.DataFrame({"stimulus_id": ["a", "b", "c"], "material_id": ["a", "b", "c"], "lighting": "front"})
    groups = pd.DataFrame(
        {
            "material_id": ["a", "b", "c"],
            "translucency": ["t1", "t2", "t3"],
            "hue": [10.0, 20.0, 30.0],
            "hue_group": ["h1", "h2", "h3"],
        }
    )
    with pytest.raises(StudyError, match="no chromatic triplet"):
        chromatic_triplets(stimuli, groups)


def test_design_simulate_import_accuracy_work_on_the_chromatic_design(tmp_path, capsys):
    stimuli = _chromatic_set(tmp_path / "set")
    study = tmp_path / "study"

    def run(*argv):
        assert main([*argv, "--json"]) == 0, capsys.readouterr().err
        return json.loads(capsys.readouterr().out)

    design = run(
        "study",
        "design",
        "--stimuli",
        str(stimuli),
        "--out",
        str(study),
        "--chromatic",
        "--hit-size",
        "12",
        "--controls-per-hit",
        "2",
        "--answers-per-triplet",
        "5",
        "--seed",
        "1",
    )
    assert design["design"] == "chromatic" and design["triplets"] == len(LIGHTINGS) * 3 * 3 * 2 * 2
    s = read_study(study)
    assert s.config["design"] == "chromatic"
    assert {"translucency", "hue"} <= set(s.stimuli.columns)
    sim = run(
        "study",
        "simulate",
        "--study",
        str(study),
        "--images",
        str(stimuli),
        "--metric",
        "cubic_root",
        "--participants",
        "20",
        "--random-fraction",
        "0.1",
        "--slope",
        "3",
        "--seed",
        "1",
        "--out",
        str(tmp_path / "batch.csv"),
    )
    assert sim["simulated"] is True
    run(
        "study",
        "import",
        "--batch-results",
        str(tmp_path / "batch.csv"),
        "--study",
        str(study),
        "--out",
        str(tmp_path / "responses.csv"),
    )
    acc = run(
        "study",
        "accuracy",
        "--responses",
        str(tmp_path / "responses.csv"),
        "--images",
        str(stimuli),
        "--metric",
        "cubic_root",
        "--bootstrap",
        "50",
    )
    assert set(acc["by_lighting"]) == set(LIGHTINGS) and 0.5 <= acc["majority"] <= 1.0
    # The simulated observers see the images: the tint is small, the translucency step large, so
    # they pick the same-translucency candidate.
    responses = pd.read_csv(tmp_path / "responses.csv")
    trials = pd.read_csv(study / "design.csv")
    info = s.stimuli.set_index("stimulus_id")["translucency"]
    tests = responses[~responses["is_control"]][["trial_id", "choice"]].merge(
        trials[["trial_id", "reference", "candidate_a", "candidate_b"]], on="trial_id"
    )
    chosen = np.where(tests["choice"] == "a", tests["candidate_a"], tests["candidate_b"])
    same_translucency = (info.loc[chosen].to_numpy() == info.loc[tests["reference"]].to_numpy()).mean()
    assert same_translucency > 0.8
