"""The file-level ``analyze user-study``: reading targets, rendering missing errors (the one
MaterialRenderer, with a stimulus set's scene options), the command line."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from translucency.cli import main
from translucency.errors import AnalysisError
from translucency.reports.user_study_analysis import analyze_trials_file, render_errors
from translucency.studies.trials import read_targets, simulated_editing_trials, write_trials


def test_targets_without_renders_is_an_error(tmp_path):
    path = write_trials(tmp_path / "t.csv", simulated_editing_trials(seed=0))
    with pytest.raises(AnalysisError, match=r"--targets is only used with --renders"):
        analyze_trials_file(path, targets=tmp_path / "targets.csv", task="matching")
    with pytest.raises(AnalysisError, match=r"--renders needs --targets FILE"):
        analyze_trials_file(path, renders=True, task="matching")


# ---------------------------------------------------------------- error from renders (tiny, slow)
TARGETS_CSV = "target_id,roughness,sigma_t,albedo,g\nm1,0.1,10,0.9,0.3\n"


@pytest.mark.slow
def test_render_errors_match_a_direct_render(tmp_path, artifacts_dir):
    from translucency.images import write_png
    from translucency.metrics.cubic_root import cubic_root_distance
    from translucency.stimuli.geometry import load_geometry
    from translucency.stimuli.lighting import get_lighting
    from translucency.stimuli.materials import Material
    from translucency.stimuli.render import render_image
    from translucency.stimuli.scene import build_scene

    (tmp_path / "targets.csv").write_text(TARGETS_CSV)
    targets = read_targets(tmp_path / "targets.csv")
    trials = pd.DataFrame(
        [
            # s1 found the target exactly; s2 a denser, darker material; s3's error was logged already
            {
                "participant_id": "s1",
                "condition": "a",
                "target_id": "m1",
                "lighting": "side",
                "error": np.nan,
                "roughness": 0.1,
                "sigma_t": 10.0,
                "albedo": 0.9,
                "g": 0.3,
            },
            {
                "participant_id": "s2",
                "condition": "a",
                "target_id": "m1",
                "lighting": "side",
                "error": np.nan,
                "roughness": 0.3,
                "sigma_t": 100.0,
                "albedo": 0.5,
                "g": 0.0,
            },
            {
                "participant_id": "s3",
                "condition": "a",
                "target_id": "m1",
                "lighting": "side",
                "error": 0.25,
                "roughness": 0.3,
                "sigma_t": 100.0,
                "albedo": 0.5,
                "g": 0.0,
            },
        ]
    )
    natural = {**trials.iloc[0].to_dict(), "participant_id": "s4", "lighting": "envmap"}
    trials = pd.concat([trials, pd.DataFrame([natural])], ignore_index=True)
    trials["task"] = ["matching"] * 3 + ["natural"]
    out = render_errors(trials, targets, resolution=16, spp=8, seed=3)
    assert out["error_source"].tolist() == ["rendered", "rendered", "logged", "missing"]
    assert out["error"].iloc[0] == 0.0  # same material, same seed: the same image
    assert out["error"].iloc[2] == 0.25
    # independent: render both materials directly and take the cubic root distance
    geometry, rig = load_geometry("sphere"), get_lighting("side")
    images = [
        render_image(build_scene(Material(**m), geometry, rig, width=16, height=16, spp=8), spp=8, seed=3)
        for m in (
            {"roughness": 0.3, "sigma_t": 100.0, "albedo": 0.5, "g": 0.0},
            {"roughness": 0.1, "sigma_t": 10.0, "albedo": 0.9, "g": 0.3},
        )
    ]
    expected = cubic_root_distance(*images)
    if not (expected > 0 and out["error"].iloc[1] == pytest.approx(expected, rel=1e-6)):
        for name, image in zip(("result", "target"), images):
            write_png(artifacts_dir / f"user_study_render_error_{name}.png", image)
        pytest.fail(f"rendered error {out['error'].iloc[1]} != direct {expected} (images in {artifacts_dir})")


def test_read_targets_types_and_errors(tmp_path):
    from translucency.errors import InputFileError

    path = tmp_path / "targets.csv"
    path.write_text("target_id,roughness,sigma_t,albedo,g\n007, 0.1,10,0.9,0.3\n")
    targets = read_targets(path)
    assert targets.index.tolist() == ["007"] and targets.loc["007"].tolist() == [0.1, 10.0, 0.9, 0.3]
    with pytest.raises(InputFileError, match=r"targets file .*absent\.csv not found"):
        read_targets(tmp_path / "absent.csv")
    path.write_text("target_id,roughness,sigma_t,albedo\nm1,0.1,10,0.9\n")
    with pytest.raises(InputFileError, match=r"lacks column\(s\) g"):
        read_targets(path)
    path.write_text("target_id,roughness,sigma_t,albedo,g\nm1,0.1,10,0.9,0.3\nm2,0.1,,0.9,0.3\n")
    with pytest.raises(AnalysisError, match=r"targets\.csv: row 2, column sigma_t: '' is not a number"):
        read_targets(path)
    path.write_text("target_id,roughness,sigma_t,albedo,g\nm1,0.1,10,0.9,0.3\nm1,0.2,10,0.9,0.3\n")
    with pytest.raises(AnalysisError, match=r"target_id 'm1' appears twice"):
        read_targets(path)


def test_render_errors_renders_each_target_once(tmp_path):
    # no Mitsuba: the renderer's stand-in render_image counts the materials it is asked for (read back
    # from the scene dict)
    from translucency.stimuli.material_renderer import MaterialRenderer

    calls = []

    def fake_render(scene, *, spp, seed, variant=None):
        calls.append((scene["obj"]["bsdf"]["alpha"], spp, seed))
        return np.full((4, 4, 3), 0.1 * len(calls), dtype=np.float32)

    (tmp_path / "targets.csv").write_text(TARGETS_CSV)
    result = {"roughness": 0.3, "sigma_t": 100.0, "albedo": 0.5, "g": 0.0}
    trials = pd.DataFrame(
        [
            {
                "participant_id": s,
                "task": "matching",
                "condition": c,
                "target_id": "m1",
                "lighting": light,
                "error": np.nan,
                **result,
            }
            for s in ("s1", "s2")
            for c in ("a", "b")
            for light in ("side", "back")
        ]
    )
    renderer = MaterialRenderer("sphere", resolution=8, spp=2, seed=5, render_image=fake_render)
    out = render_errors(trials, read_targets(tmp_path / "targets.csv"), renderer=renderer)
    assert (out["error_source"] == "rendered").all() and (out["error"] > 0).all()
    # 8 trials, one result material, one target, two lightings: 2 x 2 renders, not 2 x 8
    assert len(calls) == 4
    # GGX alpha tells the result (roughness 0.3) from the target (0.1): each rendered under both lightings
    assert sorted(c[0] for c in calls) == [0.1, 0.1, 0.3, 0.3] and all(c[1:] == (2, 5) for c in calls)


@pytest.mark.slow
def test_cli_renders_fills_the_error(tmp_path, capsys):
    (tmp_path / "targets.csv").write_text(TARGETS_CSV)
    rows = []
    for s, (a_params, b_params) in enumerate(
        [((0.1, 10, 0.9, 0.3), (0.3, 100, 0.5, 0.0)), ((0.1, 12, 0.9, 0.3), (0.3, 100, 0.5, 0.0))]
    ):
        for block, (condition, p) in enumerate((("manifold", a_params), ("sliders", b_params)), start=1):
            rows.append(
                {
                    "participant_id": f"s{s}",
                    "task": "matching",
                    "condition": condition,
                    "block": block,
                    "trial": 1,
                    "target_id": "m1",
                    "lighting": "back",
                    "time_s": 30.0 + s,
                    "satisfaction": 5,
                    "roughness": p[0],
                    "sigma_t": p[1],
                    "albedo": p[2],
                    "g": p[3],
                }
            )
    path = write_trials(tmp_path / "trials.csv", pd.DataFrame(rows))
    argv = [
        "analyze",
        "user-study",
        "--trials",
        str(path),
        "--renders",
        "--targets",
        str(tmp_path / "targets.csv"),
        "--resolution",
        "16",
        "--spp",
        "4",
        "--dv",
        "error",
        "--no-likert",
        "--json",
    ]
    assert main(argv) == 0
    record = json.loads(capsys.readouterr().out)
    assert record["rendered_errors"] == 4
    desc = {d["condition"]: d for d in record["descriptives"]}
    assert desc["manifold"]["mean"] < desc["sliders"]["mean"]
    (tmp_path / "bad_targets.csv").write_text("target_id,roughness,sigma_t,albedo,g\nm2,0.1,10,0.9,0.3\n")
    argv[argv.index(str(tmp_path / "targets.csv"))] = str(tmp_path / "bad_targets.csv")
    assert main(argv) == 1
    assert "target_id 'm1' is not in the targets file" in capsys.readouterr().err


def test_renders_with_stimuli_use_the_sets_distribution_and_scale(tmp_path):
    """A set rendered with GGX at medium scale 0.25 gets result and target renders with GGX at 0.25
    (before MaterialRenderer, analyze user-study rendered Beckmann at scale 1 whatever the set)."""
    from translucency._io import write_provenance

    stimuli = tmp_path / "stimuli"
    stimuli.mkdir()
    write_provenance(
        stimuli, config={"distribution": "ggx", "geometry": {"spec": "sphere", "thickness_match": {"scale": 0.25}}}
    )
    seen = []

    def fake_render(scene, *, spp, seed, variant=None):
        obj = scene["obj"]
        seen.append((obj["bsdf"]["distribution"], obj["interior"].get("scale", 1.0), spp, seed))
        return np.full((8, 8, 3), 0.1 * len(seen), dtype=np.float32)

    (tmp_path / "targets.csv").write_text(TARGETS_CSV)
    rows = [
        {
            "participant_id": s,
            "task": "matching",
            "condition": c,
            "block": b,
            "trial": 1,
            "target_id": "m1",
            "lighting": "back",
            "time_s": 30.0,
            "satisfaction": 5,
            "roughness": 0.3,
            "sigma_t": 100.0 + i,
            "albedo": 0.5,
            "g": 0.0,
        }
        for i, (s, (b, c)) in enumerate((s, bc) for s in ("s1", "s2") for bc in ((1, "manifold"), (2, "sliders")))
    ]
    path = write_trials(tmp_path / "trials.csv", pd.DataFrame(rows))
    record = analyze_trials_file(
        path,
        renders=True,
        targets=tmp_path / "targets.csv",
        stimuli=stimuli,
        resolution=8,
        spp=4,
        seed=2,
        render_image=fake_render,
        dvs=["error"],
        likert=None,
    )
    assert record["rendered_errors"] == 4 and len(seen) == 5  # one target, four results
    assert set(seen) >= {("ggx", 0.25, 4, 2)} and {s[:2] for s in seen} == {("ggx", 0.25)}
    with pytest.raises(AnalysisError, match="--stimuli is only used with --renders"):
        analyze_trials_file(path, stimuli=stimuli)
