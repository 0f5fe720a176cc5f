"""``translucency study evaluate-matching``: the lanza2021 data through the CLI, and the tidy format."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pandas as pd
import pytest

from translucency.analysis.matching import evaluate_matching
from translucency.cli import main
from translucency.images import read_image
from translucency.metrics import get
from translucency.studies.lanza_sessions import read_lanza2021
from translucency.studies.matching.evaluate import candidate_distances, read_lanza2021_matching, read_tidy_matching


@pytest.fixture(scope="module")
def lanza_dir(shared_data):
    path = shared_data / "lanza2021_dynamic"
    if not path.is_dir():
        pytest.fail(f"{path} missing from the shared data")
    return path


def _run(capsys, *argv) -> dict:
    assert main(["study", "evaluate-matching", *map(str, argv), "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_lanza2021_through_the_cli(lanza_dir, tmp_path, capsys):
    out = tmp_path / "cells.csv"
    r = _run(capsys, lanza_dir, "--format", "lanza2021", "--metric", "cubic_root", "--bootstrap", "300", "--out", out)
    assert (r["cells"], r["participants"], r["trials"]) == (36, 12, 432)  # 12 x 3 pf x 4 densities x 3 positions
    table = pd.read_csv(out)
    assert len(table) == 36 and table["trials"].eq(12).all()
    assert [c for c in table.columns if c.startswith("d_")] == [f"d_{d}" for d in range(2, 8)]
    assert table["metric_value"].between(2, 7).all()

    # people against the truth, recomputed from the importer's trials table
    static = read_lanza2021(lanza_dir).query("condition == 'static'")
    means = static.groupby(["pf", "target_log2_density", "lighting"])["estimated_log2_density"].mean()
    truth = means.index.get_level_values("target_log2_density").to_numpy()
    assert r["human_mae_truth"] == pytest.approx(np.abs(means.to_numpy() - truth).mean())
    assert r["human_r_truth"] == pytest.approx(np.corrcoef(means.to_numpy(), truth)[0, 1])
    merged = table.merge(
        means.rename("check").reset_index(),
        left_on=["pf", "target_density", "match_position"],
        right_on=["pf", "target_log2_density", "lighting"],
    )
    assert len(merged) == 36 and np.allclose(merged["human_mean"], merged["check"])

    # one cell's distances recomputed from the image files (pf_0 side_left uses 'side-left' file names)
    site = lanza_dir / "website_interface" / "pf_0"
    target = read_image(site / "targets" / "density_4" / "den_16_static_stimuli.png")
    row = table[(table["pf"] == 0) & (table["target_density"] == 4) & (table["match_position"] == "side_left")].iloc[0]
    metric = get("cubic_root")
    for d in range(2, 8):
        match = read_image(site / "matches" / "side_left" / f"Lucy_position_side-left_density_{d}.0.png")
        assert row[f"d_{d}"] == pytest.approx(metric.distance(target, match), rel=1e-6)

    # the figures are those of the per-cell table
    assert r["r_human"] == pytest.approx(np.corrcoef(table["metric_value"], table["human_mean"])[0, 1])
    assert r["mae_truth"] == pytest.approx((table["metric_value"] - table["truth"]).abs().mean())
    for name in ("r_human", "mae_human", "human_r_truth", "human_mae_truth"):
        lo, hi = r[f"{name}_ci"]
        assert lo <= r[name] <= hi and lo < hi
    assert "r_truth_ci" not in r


def test_lanza2021_reader(lanza_dir):
    mset = read_lanza2021_matching(lanza_dir)
    assert len(mset.trials) == 432 and set(mset.trials["participant_id"]) == set(
        read_lanza2021(lanza_dir)["participant_id"]
    )
    assert len(mset.candidates) == 36 * 6  # pf_12's side_right views have no trials and no images: left out
    assert set(mset.candidates["match_position"]) == {"front", "back", "side_left"}
    assert mset.candidates.groupby(list(mset.keys))["target_image"].nunique().eq(1).all()
    assert "static targets" in mset.description


def test_lpips_options_only_with_lpips(lanza_dir, capsys):
    assert main(["study", "evaluate-matching", str(lanza_dir), "--metric", "cubic_root", "--lpips-net", "squeeze"]) == 1
    assert "--lpips-net applies to --metric lpips only" in capsys.readouterr().err


def _tidy_study(root, rng):
    """Three cells of tiny grey images; the match at level L has brightness L / 10."""
    (root / "img").mkdir(parents=True)
    from translucency.images import write_png

    trials, candidates = [], []
    for cell, true_level in (("a", 2.0), ("b", 3.0), ("c", 4.0)):
        write_png(root / "img" / f"target_{cell}.png", np.full((8, 8, 3), true_level / 10 + 0.02, np.float32))
        for level in (1.0, 2.0, 3.0, 4.0, 5.0):
            name = f"img/match_{cell}_{level:g}.png"
            write_png(root / name, np.full((8, 8, 3), level / 10, np.float32))
            candidates.append(
                {"cell": cell, "level": level, "target_image": f"img/target_{cell}.png", "match_image": name}
            )
        for p in ("p1", "p2", "p3"):
            trials.append(
                {
                    "participant_id": p,
                    "cell": cell,
                    "estimate": true_level + rng.normal(0, 0.5),
                    "truth": true_level,
                    "time_s": 3.0,
                }
            )
    pd.DataFrame(trials).to_csv(root / "trials.csv", index=False)
    pd.DataFrame(candidates).to_csv(root / "candidates.csv", index=False)


def test_tidy_format_and_cache(tmp_path, capsys):
    study = tmp_path / "study"
    _tidy_study(study, np.random.default_rng(0))
    cache = tmp_path / "cache"
    first = _run(capsys, study, "--format", "tidy", "--metric", "cubic_root", "--bootstrap", "100", "--cache", cache)
    assert first["distances"] == {"computed": 15, "cached": 0}
    second = _run(capsys, study, "--format", "tidy", "--metric", "cubic_root", "--bootstrap", "100", "--cache", cache)
    assert second["distances"] == {"computed": 0, "cached": 15}
    assert {k: v for k, v in second.items() if k not in ("distances", "seconds")} == {
        k: v for k, v in first.items() if k not in ("distances", "seconds")
    }
    # the same figures straight from the pure function on distances computed here
    trials = pd.read_csv(study / "trials.csv")
    candidates = pd.read_csv(study / "candidates.csv")
    metric = get("cubic_root")
    candidates["distance"] = [
        metric.distance(read_image(study / t), read_image(study / m))
        for t, m in zip(candidates["target_image"], candidates["match_image"])
    ]
    direct = evaluate_matching(trials, candidates, keys=["cell"], n_boot=100, seed=0)
    assert first["r_human"] == pytest.approx(direct.r_human)
    assert first["mae_truth"] == pytest.approx(direct.mae_truth)
    assert first["mae_human_ci"] == pytest.approx(list(direct.intervals["mae_human"]))
    # the text summary names every statistic, its interval where it has one, and the file written
    assert (
        main(
            [
                "study",
                "evaluate-matching",
                str(study),
                "--format",
                "tidy",
                "--metric",
                "cubic_root",
                "--bootstrap",
                "100",
                "--cache",
                str(cache),
                "--out",
                str(tmp_path / "cells.csv"),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert f"r_human          {first['r_human']:.3f} [{first['r_human_ci'][0]:.3f}," in text
    assert f"mae_truth        {first['mae_truth']:.3f}\n" in text and f"wrote {tmp_path / 'cells.csv'}" in text
    assert len(pd.read_csv(tmp_path / "cells.csv")) == 3
    # a different downsample is a different cache entry
    third = _run(
        capsys,
        study,
        "--format",
        "tidy",
        "--metric",
        "cubic_root",
        "--bootstrap",
        "0",
        "--cache",
        cache,
        "--downsample",
        "2",
    )
    assert third["distances"]["computed"] == 15


def test_tidy_format_errors(tmp_path, capsys):
    study = tmp_path / "study"
    _tidy_study(study, np.random.default_rng(0))
    (study / "img" / "match_b_3.png").unlink()
    out = tmp_path / "cells.csv"
    out.write_text("keep me\n")
    code = main(
        ["study", "evaluate-matching", str(study), "--format", "tidy", "--metric", "cubic_root", "--out", str(out)]
    )
    err = capsys.readouterr().err
    assert code == 1 and err.startswith("translucency: ") and "candidates.csv row 9" in err and err.count("\n") == 1
    assert out.read_text() == "keep me\n"  # nothing half-written
    assert (
        main(["study", "evaluate-matching", str(tmp_path / "nowhere"), "--format", "tidy", "--metric", "cubic_root"])
        == 1
    )
    assert "trials.csv" in capsys.readouterr().err


def test_candidate_distances_downsample_box_averages(tmp_path):
    from translucency.images import write_exr

    a = np.zeros((4, 4, 3), np.float32)
    a[:2, :2] = 4.0  # one 2x2 block: its box average is 4, others 0
    write_exr(tmp_path / "a.exr", a)
    write_exr(tmp_path / "b.exr", np.zeros((4, 4, 3), np.float32))
    frame = pd.DataFrame({"target_image": [tmp_path / "a.exr"], "match_image": [tmp_path / "b.exr"]})
    full, _ = candidate_distances(frame, "cubic_root")
    half, _ = candidate_distances(frame, "cubic_root", downsample=2)
    metric = get("cubic_root")
    assert full["distance"][0] == pytest.approx(metric.distance(a, np.zeros_like(a)))
    small = np.zeros((2, 2, 3), np.float32)
    small[0, 0] = 4.0
    assert half["distance"][0] == pytest.approx(metric.distance(small, np.zeros_like(small)))


def test_candidate_distances_read_each_image_once_and_hash_only_for_a_cache(tmp_path):
    study = tmp_path / "study"
    _tidy_study(study, np.random.default_rng(0))
    candidates = read_tidy_matching(study).candidates
    cached, _ = candidate_distances(candidates, "cubic_root", cache_dir=tmp_path / "cache")
    reads: list[str] = []

    def counting_read(path, *args, **kwargs):
        reads.append(str(path))
        return read_image(path, *args, **kwargs)

    def no_hash(path):
        raise AssertionError(f"{path} hashed without a cache")

    plain, timing = candidate_distances(candidates, "cubic_root", read_image=counting_read, hash_image=no_hash)
    assert timing["computed"] == 15 and timing["cached"] == 0
    assert plain["distance"].tolist() == pytest.approx(cached["distance"].tolist())
    # 3 targets shared by 5 matches each, and 15 match images: each read once
    assert sorted(reads) == sorted(set(reads)) and len(reads) == 18
    # with the cache, each file is hashed once, and the cache is keyed by the SHA-256 of its bytes
    hashed: list[str] = []

    def counting_hash(path):
        hashed.append(str(path))
        return hashlib.sha256(path.read_bytes()).hexdigest()

    _, timing = candidate_distances(candidates, "cubic_root", cache_dir=tmp_path / "cache", hash_image=counting_hash)
    assert timing == {**timing, "computed": 0, "cached": 15} and sorted(hashed) == sorted(set(reads))
