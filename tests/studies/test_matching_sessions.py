"""``study matching-from-sessions``: the editing study's matching trials into the tidy matching layout."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from translucency.cli import main
from translucency.images import read_image
from translucency.stimuli.cache import RenderCache
from translucency.stimuli.geometry import load_geometry
from translucency.stimuli.lighting import get_lighting
from translucency.stimuli.material_renderer import MaterialRenderer
from translucency.stimuli.materials import Material
from translucency.stimuli.render import render_image
from translucency.stimuli.scene import build_scene
from translucency.studies.matching.sessions import _Images, candidate_family

RES, SPP = 16, 4
TARGETS = {
    "t1": dict(roughness=0.1, sigma_t=4.0, albedo=0.8, g=0.0),
    "t2": dict(roughness=0.3, sigma_t=16.0, albedo=0.6, g=0.3),
}
# two participants x two matching trials (one per target), plus a natural-task row that is skipped
FINALS = {
    ("p1", "t1"): dict(roughness=0.15, sigma_t=2.0, albedo=0.7, g=0.1),
    ("p1", "t2"): dict(roughness=0.25, sigma_t=32.0, albedo=0.65, g=0.2),
    ("p2", "t1"): dict(roughness=0.12, sigma_t=8.0, albedo=0.85, g=-0.1),
    ("p2", "t2"): dict(roughness=0.35, sigma_t=8.0, albedo=0.5, g=0.4),
}


def _trials(tmp_path, lighting="side"):
    rows = []
    for (p, t), final in FINALS.items():
        rows.append(
            dict(
                participant_id=p,
                task="matching",
                condition="sliders",
                block=1,
                trial=int(t[1]),
                target_id=t,
                lighting=lighting,
                time_s=10.0,
                satisfaction=5,
                **final,
                lighting_toggles=0,
            )
        )
    rows.append(
        dict(
            participant_id="p1",
            task="natural",
            condition="sliders",
            block=2,
            trial=1,
            target_id="t1",
            lighting=lighting,
            time_s=10.0,
            satisfaction=5,
            **FINALS[("p1", "t1")],
            lighting_toggles=0,
        )
    )
    path = tmp_path / "trials.csv"
    pd.DataFrame(rows).to_csv(path, index=False)
    targets = tmp_path / "targets.csv"
    pd.DataFrame([{"target_id": k, **v} for k, v in TARGETS.items()]).to_csv(targets, index=False)
    return path, targets


def _convert(capsys, trials, targets, out, *extra):
    code = main(
        [
            "study",
            "matching-from-sessions",
            "--trials",
            str(trials),
            "--targets",
            str(targets),
            "--out",
            str(out),
            "--resolution",
            str(RES),
            "--spp",
            str(SPP),
            "--cache",
            str(out.parent / "cache"),
            "--json",
            *map(str, extra),
        ]
    )
    captured = capsys.readouterr()
    return code, captured


def test_path_family_endpoints_and_log_sigma_t():
    target, final = TARGETS["t1"], FINALS[("p1", "t1")]
    family = dict(candidate_family(target, final, "path", 7))
    assert sorted(family) == [-1.0, -0.5, 0.0, 0.5, 1.0, 1.5, 2.0]
    assert family[0.0] == Material(**target) and family[1.0] == Material(**final)
    # sigma_t halves from t=0 to t=1, so it halves again by t=2 (log space), while albedo moves linearly
    assert family[2.0].sigma_t == pytest.approx(1.0) and family[0.5].sigma_t == pytest.approx(2 * math.sqrt(2))
    assert family[2.0].albedo == pytest.approx(0.6)
    # beyond the bounds on the far side: t = -1 would need roughness 0.05, fine; a tiny roughness target drops out
    low = dict(target, roughness=0.011)
    levels = [lv for lv, _ in candidate_family(low, final, "path", 7)]
    assert -1.0 not in levels and 0.0 in levels and 1.0 in levels


@pytest.mark.slow
def test_converter_then_evaluate_matching(tmp_path, capsys):
    trials, targets = _trials(tmp_path)
    out = tmp_path / "tidy"
    code, captured = _convert(capsys, trials, targets, out, "--target-lighting", "front")
    assert code == 0, captured.err
    result = json.loads(captured.out)
    assert result["n_trials"] == 4 and result["cells"] == 4 and result["skipped"]["not_matching_or_no_final"] == 1
    tidy = pd.read_csv(out / "trials.csv")
    assert sorted(tidy["participant_id"]) == ["p1", "p1", "p2", "p2"]
    assert (tidy["estimate"] == 1.0).all() and (tidy["truth"] == 0.0).all()
    assert set(tidy["lighting"]) == {"side"} and set(tidy["target_lighting"]) == {"front"}
    cands = pd.read_csv(out / "candidates.csv")
    assert cands.groupby("cell")["level"].apply(list).map(len).eq(7).all()
    # t = 1 is the participant's final material, rendered under the trial's lighting like a direct render
    shape = load_geometry("sphere")
    for _, trial in tidy.iterrows():
        final = FINALS[(trial["participant_id"], trial["target_id"])]
        row = cands[(cands["cell"] == trial["cell"]) & (cands["level"] == 1.0)].iloc[0]
        direct = render_image(
            build_scene(Material(**final), shape, get_lighting("side"), width=RES, height=RES, spp=SPP), spp=SPP, seed=0
        )
        # Equal up to the last float bit: once other tests have kept a loaded scene of the same
        # structure, a re-parameterised kept scene and a first load can differ by 1 ulp (2e-7;
        # tests/stimuli/test_render.py); a wrong material or lighting differs by far more.
        np.testing.assert_allclose(read_image(out / row["match_image"]), direct, rtol=1e-5, atol=1e-6)
        # the target image is the target material under the other lighting
        target = render_image(
            build_scene(
                Material(**TARGETS[trial["target_id"]]), shape, get_lighting("front"), width=RES, height=RES, spp=SPP
            ),
            spp=SPP,
            seed=0,
        )
        np.testing.assert_allclose(read_image(out / row["target_image"]), target, rtol=1e-5, atol=1e-6)
    # a second conversion reads every image from the render cache
    code, captured = _convert(capsys, trials, targets, tmp_path / "again", "--target-lighting", "front")
    assert code == 0 and json.loads(captured.out)["images"]["rendered"] == 0
    # and the tidy folder feeds the evaluation: human value 1, truth 0 in every cell
    assert (
        main(
            [
                "study",
                "evaluate-matching",
                str(out),
                "--format",
                "tidy",
                "--metric",
                "cubic_root",
                "--bootstrap",
                "50",
                "--out",
                str(tmp_path / "cells.csv"),
                "--json",
            ]
        )
        == 0
    )
    evaluation = json.loads(capsys.readouterr().out)
    assert evaluation["cells"] == 4 and evaluation["participants"] == 2
    cells = pd.read_csv(tmp_path / "cells.csv")
    assert (cells["human_mean"] == 1.0).all() and (cells["truth"] == 0.0).all()
    assert evaluation["mae_human"] == pytest.approx((cells["metric_value"] - 1.0).abs().mean())
    assert evaluation["mae_truth"] == pytest.approx(cells["metric_value"].abs().mean())


@pytest.mark.slow
def test_named_axis_shares_a_family_per_target(tmp_path, capsys):
    trials, targets = _trials(tmp_path)
    out = tmp_path / "tidy"
    code, captured = _convert(
        capsys, trials, targets, out, "--target-lighting", "back", "--axis", "sigma_t", "--steps", "3"
    )
    assert code == 0, captured.err
    tidy = pd.read_csv(out / "trials.csv")
    assert sorted(tidy["cell"].unique()) == ["sliders/t1@side", "sliders/t2@side"]
    p1 = tidy[(tidy["participant_id"] == "p1") & (tidy["target_id"] == "t1")].iloc[0]
    assert p1["estimate"] == pytest.approx(1.0) and p1["truth"] == pytest.approx(2.0)  # log2 sigma_t
    cands = pd.read_csv(out / "candidates.csv")
    assert len(cands) == 6 and (cands.groupby("cell")["roughness"].nunique() == 1).all()


@pytest.mark.slow
def test_each_image_is_written_once(tmp_path, capsys):
    trials, targets = _trials(tmp_path)
    out = tmp_path / "tidy"
    code, captured = _convert(
        capsys, trials, targets, out, "--target-lighting", "back", "--axis", "sigma_t", "--steps", "3"
    )
    assert code == 0, captured.err
    images = json.loads(captured.out)["images"]
    # 4 trials on 2 targets, 2 cells of 3 candidates: 8 images, none of them twice
    assert images["rendered"] + images["cached"] == 8 == len(list((out / "images").glob("*.exr")))


def test_each_image_description_is_built_once(tmp_path):
    """A target recurs in every trial on it and a render needs its cache key: one description per image."""
    built = []

    class Counting(MaterialRenderer):
        def description(self, material, lighting, **options):
            built.append((material, lighting))
            return super().description(material, lighting, **options)

    def blank(scene, **options):  # the render is not what is tested
        return np.zeros((RES, RES, 3), np.float32)

    renderer = Counting("sphere", RES, SPP, cache_dir=tmp_path / "cache", render_image=blank)
    images = _Images(renderer, RenderCache(tmp_path / "cache"), tmp_path / "images")
    (tmp_path / "images").mkdir()
    t1, t2 = Material(**TARGETS["t1"]), Material(**TARGETS["t2"])
    paths = [images.path(m, L, "row") for m in (t1, t2, t1, t2) for L in ("back", "side")]
    assert built == [(t1, "back"), (t1, "side"), (t2, "back"), (t2, "side")]
    assert paths[:4] == paths[4:] and len(set(paths)) == 4
    assert images.counts == {"rendered": 4, "cached": 0} and len(list((tmp_path / "images").glob("*.exr"))) == 4


def test_refuses_the_same_lighting(tmp_path, capsys):
    trials, targets = _trials(tmp_path, lighting="front")
    out = tmp_path / "tidy"
    code, captured = _convert(capsys, trials, targets, out)  # no --target-lighting
    assert code == 1
    assert captured.err.startswith("translucency: ") and "by construction" in captured.err
    assert len(captured.err.strip().splitlines()) == 1
    code, captured = _convert(capsys, trials, targets, out, "--target-lighting", "front")
    assert code == 1 and "every usable matching trial is under --target-lighting front" in captured.err
    assert not (out / "trials.csv").exists()


@pytest.mark.slow
def test_targets_from_the_export_provenance(tmp_path, capsys):
    trials, _ = _trials(tmp_path)
    study = {"targets": [{"id": "t1", "material": TARGETS["t1"]}, {"id": "t2", "material": None}]}
    (tmp_path / "provenance.json").write_text(json.dumps({"config": {"db": "x.sqlite", "study": study}}))
    argv = [
        "study",
        "matching-from-sessions",
        "--trials",
        str(trials),
        "--out",
        str(tmp_path / "tidy"),
        "--target-lighting",
        "front",
        "--resolution",
        str(RES),
        "--spp",
        str(SPP),
        "--steps",
        "3",
        "--cache",
        str(tmp_path / "cache"),
        "--json",
    ]
    assert main(argv) == 1
    assert "target_id 't2' has no material" in capsys.readouterr().err
    study["targets"][1]["material"] = TARGETS["t2"]
    (tmp_path / "provenance.json").write_text(json.dumps({"config": {"db": "x.sqlite", "study": study}}))
    assert main(argv) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["n_trials"] == 4 and result["n_candidates"] == 4 * 5  # t = -1, 0, 0.5, 1, 2


@pytest.mark.slow
def test_renders_take_the_study_manifolds_scene_options(tmp_path, capsys):
    """The study's manifold's stimulus set was rendered with GGX: so are the candidates (found through
    the provenance beside the trials), and ``--stimuli`` names a set directly."""
    trials, targets = _trials(tmp_path)
    stimuli, manifold = tmp_path / "set", tmp_path / "manifold"
    stimuli.mkdir()
    manifold.mkdir()
    (stimuli / "stimuli.csv").write_text("stimulus_id\n")
    (stimuli / "provenance.json").write_text(json.dumps({"config": {"distribution": "ggx"}}))
    (manifold / "provenance.json").write_text(json.dumps({"stimuli": str(stimuli)}))
    (tmp_path / "provenance.json").write_text(json.dumps({"config": {"study": {"manifold": str(manifold)}}}))
    out = tmp_path / "tidy"
    code, captured = _convert(capsys, trials, targets, out, "--target-lighting", "front")
    assert code == 0, captured.err
    config = json.loads((out / "provenance.json").read_text())["config"]
    assert config["stimuli"] == str(stimuli) and config["scene_options"]["distribution"] == "ggx"
    tidy, cands = pd.read_csv(out / "trials.csv"), pd.read_csv(out / "candidates.csv")
    trial = tidy.iloc[0]
    row = cands[(cands["cell"] == trial["cell"]) & (cands["level"] == 1.0)].iloc[0]
    final = Material(**FINALS[(trial["participant_id"], trial["target_id"])])
    shape = load_geometry("sphere")
    ggx, beckmann = (
        render_image(
            build_scene(final, shape, get_lighting("side"), width=RES, height=RES, spp=SPP, distribution=d),
            spp=SPP,
            seed=0,
        )
        for d in ("ggx", "beckmann")
    )
    assert np.max(np.abs(ggx - beckmann)) > 1e-3  # the option shows in the image at all
    np.testing.assert_allclose(read_image(out / row["match_image"]), ggx, rtol=1e-5, atol=1e-6)
    (stimuli / "provenance.json").write_text(json.dumps({"config": {"distribution": "beckmann"}}))
    code, captured = _convert(
        capsys, trials, targets, tmp_path / "direct", "--target-lighting", "front", "--stimuli", stimuli
    )
    assert code == 0, captured.err
    assert (
        json.loads((tmp_path / "direct" / "provenance.json").read_text())["config"]["scene_options"]["distribution"]
        == "beckmann"
    )
