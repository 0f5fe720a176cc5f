"""`translucency reproduce`: the preset, the noise-free Figure 3 judge, the summary, the page
generated from it (its numbers regenerated from the run's own files), and a resumed run."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pandas as pd
import pytest

from translucency.analysis.figure3 import judge_differences, reduced_parameter_trends, verdict_counts
from translucency.errors import AnalysisError, InputFileError, TranslucencyError


def test_out_of_a_killed_run_resumes_and_other_folders_are_refused(tmp_path, capsys):
    """`reproduce --out` had no owner check and no lock (any file name passed); a killed run's folder
    (index.md, work/, reproduce-runs.json, no provenance.json) is told by its run marker."""
    from translucency._io import RUN_MARKER
    from translucency.cli import main

    killed = tmp_path / "killed"
    (killed / "work").mkdir(parents=True)
    (killed / "index.md").write_text("partial")
    (killed / "reproduce-runs.json").write_text("[]")

    def refusal(argv):
        assert main(argv) == 1
        err = capsys.readouterr().err
        assert err.count("\n") == 1, err
        return err

    assert "already holds index.md but no provenance.json" in refusal(["reproduce", "--out", str(killed)])
    (killed / RUN_MARKER).write_text('{"translucency_command": "reproduce"}')
    assert "meshes/lucy.obj" in refusal(["reproduce", "--out", str(killed)])  # past the folder check
    (killed / RUN_MARKER).write_text('{"translucency_command": "study simulate"}')
    err = refusal(["reproduce", "--out", str(killed)])
    assert "holds an unfinished run of 'translucency study simulate'" in err
    (killed / RUN_MARKER).unlink()
    (killed / "provenance.json").write_text('{"translucency_command": "render"}')
    assert "holds the provenance.json of 'translucency render'" in refusal(["reproduce", "--out", str(killed)])
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "provenance.json").write_text('{"command": ["x"]}')
    (foreign / "notes.txt").write_text("mine")
    assert "holds notes.txt" in refusal(["reproduce", "--out", str(foreign)])


def test_reproduce_config_is_the_papers_count_on_lucy(tmp_path):
    from translucency.reports.reproduce import reproduce_config

    with pytest.raises(TranslucencyError, match="meshes/lucy.obj"):
        reproduce_config()
    with pytest.raises(TranslucencyError, match="not found"):
        reproduce_config(data_dir=tmp_path)
    (tmp_path / "meshes").mkdir()
    for name in ("lucy.obj", "armadillo.obj", "bunny.obj"):
        (tmp_path / "meshes" / name).write_text("")
    cfg = reproduce_config(data_dir=tmp_path)
    assert cfg.geometry.endswith("lucy.obj")
    assert [g.rsplit("/", 1)[-1] for g in cfg.generality_geometries] == ["armadillo.obj", "bunny.obj", "sphere", "cube"]
    assert (cfg.materials, cfg.resolution, cfg.grid_size, cfg.method, cfg.invert, cfg.invert_points) == (
        100,
        128,
        12,
        "toolkit",
        True,
        None,
    )
    assert cfg.noise_target is not None and cfg.judge_spp // 2 > cfg.spp and cfg.judge_seeds >= 4 and cfg.known > 0
    assert (cfg.known_hires, cfg.hires_resolution) == (2, 512)
    # fewer known materials than the default's hires ones: as many at 512 px as there are; asked for more, refused
    assert reproduce_config(geometry="sphere", known=1).known_hires == 1
    assert reproduce_config(geometry="sphere", known=0).known_hires == 0
    with pytest.raises(TranslucencyError, match="known_hires=3 .* cannot exceed known"):
        reproduce_config(geometry="sphere", known=2, known_hires=3)
    small = reproduce_config(geometry="sphere", materials=8, method="paper")
    assert (small.geometry, small.materials, small.method, small.study_materials) == ("sphere", 8, "paper", 8)


def test_metric_weights_add_the_metrics_step_and_their_hash_to_the_summary(tmp_path):
    from translucency.metrics.learned import file_sha256
    from translucency.reports.pipeline import metric_weights_record
    from translucency.reports.reproduce import reproduce_config, reproduce_steps
    from translucency.reports.reproduction_page import command_line

    plain = reproduce_config(geometry="sphere")
    assert [s.name for s in reproduce_steps(plain)] == ["stimuli", "manifold", "reproduction"]
    assert metric_weights_record(plain) == {}
    weights = tmp_path / "weights.json"
    weights.write_text("{}")
    learned = reproduce_config(geometry="sphere", metric_weights=weights)
    # in pipeline order: the manifold step then reuses the metrics step's cubic root matrices
    assert [s.name for s in reproduce_steps(learned)] == [
        "stimuli",
        "metrics",
        "manifold",
        "reproduction",
    ]
    assert metric_weights_record(learned) == {
        "metric_weights": str(weights),
        "metric_weights_sha256": file_sha256(weights),
    }
    # the page shows the machine's file as a placeholder, as it does the other paths
    assert command_line(["translucency", "reproduce", "--metric-weights", str(weights)]).endswith(
        "--metric-weights WEIGHTS"
    )


def test_judge_differences_calls_a_point_by_its_paired_t_test():
    rows = []
    for seed, (a, b, c) in enumerate([(-1.0, 0.1, 0.5), (-1.1, -0.2, 0.6), (-0.9, 0.3, 0.55), (-1.05, -0.4, 0.52)]):
        rows += [
            {"point": 0, "eq5": 5.0 + seed, "inverse": 5.0 + seed + a},  # clearly below
            {"point": 1, "eq5": 5.0, "inverse": 5.0 + b},  # -0.05 +- 0.15: tie
            {"point": 2, "eq5": 3.0, "inverse": 3.0 + c},  # clearly above
        ]
    judgements = pd.DataFrame(rows)
    verdicts = judge_differences(judgements).set_index("point")
    assert list(verdicts["verdict"]) == ["below", "tie", "above"]
    assert verdicts.loc[1, "difference"] == pytest.approx(-0.05)
    assert verdicts.loc[1, "stderr"] == pytest.approx(np.std([0.1, -0.2, 0.3, -0.4], ddof=1) / 2)
    assert verdicts.loc[1, "p_value"] > 0.05 > verdicts.loc[0, "p_value"]
    counts = verdict_counts(verdicts.reset_index())
    assert (counts["points"], counts["below"], counts["tie"], counts["above"]) == (3, 1, 1, 1)
    with pytest.raises(AnalysisError, match="point 0 has 1 judgement"):
        judge_differences(judgements.iloc[[0, 1, 2, 4, 5]])


def test_points_that_returned_eq5_are_ties_by_construction_and_left_out_of_the_means():
    """The judge renders nothing where the method returned Eq. 5: those points join the verdicts as
    ties with a difference of exactly 0 (the grid's Wilcoxon test ranks them), and the mean errors
    are over the rendered points."""
    from translucency.analysis.figure3 import grid_wilcoxon, with_start_ties

    rows = []
    for a, b in [(-1.0, 0.1), (-1.1, -0.2), (-0.9, 0.3)]:
        rows += [{"point": 0, "eq5": 5.0, "inverse": 5.0 + a}, {"point": 3, "eq5": 7.0, "inverse": 7.0 + b}]
    verdicts = with_start_ties(judge_differences(pd.DataFrame(rows)), [1, 2])
    assert list(verdicts["point"]) == [0, 1, 2, 3]
    assert list(verdicts["verdict"]) == ["below", "tie", "tie", "tie"]
    assert list(verdicts["difference"].iloc[1:3]) == [0.0, 0.0] and verdicts["eq5"].iloc[1:3].isna().all()
    counts = verdict_counts(verdicts)
    assert (counts["points"], counts["rendered"], counts["below"], counts["tie"]) == (4, 2, 1, 3)
    assert counts["mean_eq5"] == pytest.approx(6.0) and counts["mean_inverse"] == pytest.approx(
        (4.0 + 7.0 + 0.2 / 3) / 2
    )
    test = grid_wilcoxon(verdicts)
    assert (test.points, test.nonzero) == (4, 2)
    only_ties = with_start_ties(judge_differences(pd.DataFrame(rows)).iloc[:0], [4])
    assert verdict_counts(only_ties)["rendered"] == 0 and math.isnan(verdict_counts(only_ties)["mean_eq5"])
    with pytest.raises(AnalysisError, match="point 3 was judged"):
        with_start_ties(judge_differences(pd.DataFrame(rows)), [3])


def test_the_page_gives_figure3_as_a_test_and_names_a_missing_field():
    """A summary whose judge left the returned-Eq. 5 points unrendered: the page prints its verdicts,
    the returned-Eq. 5 and kept counts and the Wilcoxon test from the JSON; without one of them the
    generator stops with one line naming it."""
    import copy
    from pathlib import Path

    from translucency.errors import InputFileError
    from translucency.reports.reproduction_page import fmt, read_summary, reproduction_page

    kept = read_summary(Path(__file__).resolve().parents[2] / "docs" / "reproduction" / "paper-count.json")
    s = copy.deepcopy(kept)
    s["judge"]["returned_start"] = "not rendered"
    wilcoxon = {
        "points": 106,
        "nonzero": 27,
        "statistic": 20.0,
        "p_value": 0.00123,
        "p_value_less": 0.000615,
        "median_difference": 0.0,
        "median_low": -0.0123,
        "median_high": 0.0,
    }
    s["figure3"]["toolkit"].update(
        points=106, rendered=27, returned_start=79, kept_result=27, alpha=0.05, wilcoxon=wilcoxon
    )
    s["table2_samples"] = {"spp": 32, "noise_target": 0.5, "max_spp": 256}
    s["known_hires"] = {**s["known"], "materials": 2, "mae": 0.171, "image_error": 0.0391, "resolution": 512}
    page = reproduction_page(s, summary_name="reproduction/x.json", others=[])
    assert "rendered as the stimuli are: 32 spp, then more up to 256 until each noise ratio is at most 0.5" in page
    c = s["figure3"]["toolkit"]
    assert _cell(page, "toolkit", "returned Eq. 5") == "79" and _cell(page, "toolkit", "kept result") == "27"
    assert _cell(page, "toolkit", "below") == str(c["below"])
    assert _cell(page, "toolkit", "mean inverse (kept)") == fmt(c["mean_inverse"], 4)
    assert "two-sided p = 0.00123 (one-sided, inverse below Eq. 5: 0.000615) over 106 points, 27 of them" in page
    assert "95 % bootstrap interval -0.0123 to 0" in page
    for field in ("wilcoxon", "returned_start"):
        broken = copy.deepcopy(s)
        del broken["figure3"]["toolkit"][field]
        with pytest.raises(InputFileError, match=f"figure3.toolkit lacks {field}"):
            reproduction_page(broken, summary_name="reproduction/x.json", others=[])
    assert _cell(page, "this run, 512 px", "parameter MAE") == "0.171"
    assert _cell(page, "paper (Sec. 4.3, 512 px)", "image error per value") == "0.037"
    broken = copy.deepcopy(s)
    del broken["known_hires"]["resolution"]
    with pytest.raises(InputFileError, match="lacks known_hires.resolution"):
        reproduction_page(broken, summary_name="reproduction/x.json", others=[])
    broken = copy.deepcopy(s)
    del broken["table2_samples"]["max_spp"]
    with pytest.raises(InputFileError, match="lacks table2_samples.max_spp"):
        reproduction_page(broken, summary_name="reproduction/x.json", others=[])
    broken = copy.deepcopy(s)
    del broken["figure3"]["toolkit"]["wilcoxon"]["median_low"]
    with pytest.raises(InputFileError, match="wilcoxon.median_low"):
        reproduction_page(broken, summary_name="reproduction/x.json", others=[])
    # a summary from before (its judge rendered every point: the first paper-count run's) keeps its page
    before = read_summary(Path(__file__).resolve().parents[2] / "docs/reproduction-history/paper-count-2026-12-21.json")
    assert "returned_start" not in before["judge"]
    assert "## Figure 3 judged without render noise\n" in reproduction_page(before, summary_name="r.json", others=[])


def _by_point(verdicts: list[str], differences: list[float]) -> list[dict]:
    """A summary's ``by_point`` list: point i has verdicts[i] and differences[i]; a 0 difference
    stands for a point where Eq. 5 was returned (nothing rendered)."""
    return [
        {
            "point": i,
            "verdict": v,
            "difference": d,
            "eq5": math.nan if d == 0 else 3.0 + i,
            "inverse": math.nan if d == 0 else 3.0 + i + d,
            "returned": "eq5" if d == 0 else "optimizer",
        }
        for i, (v, d) in enumerate(zip(verdicts, differences))
    ]


def test_the_page_counts_this_run_again_at_a_further_runs_points():
    """An ablation at fewer points (`--method paper --invert-points 16`, `--also`): the page adds
    this run's verdicts at as many of its points, those `--invert-points` picks (the same rule the
    further run picked its own by), counted and Wilcoxon-tested over those points alone; a point this
    run does not hold, or a summary without per-point verdicts, stops it with one line."""
    import copy
    from pathlib import Path

    from scipy import stats

    from translucency.reports.reproduction_page import fmt, read_summary, reproduction_page

    kept = read_summary(Path(__file__).resolve().parents[2] / "docs" / "reproduction" / "paper-count.json")
    s = copy.deepcopy(kept)
    verdicts = ["below", "tie", "tie", "above", "tie", "tie", "tie"]
    differences = [-0.4, 0.0, 0.0, 0.3, 0.05, 0.02, 0.0]
    s["figure3"]["toolkit"]["by_point"] = _by_point(verdicts, differences)
    s["figure3_plain"]["toolkit"]["grid_points"] = 7  # --invert-points 3 picks points 0, 3 and 6 of 7
    other = copy.deepcopy(s)
    other["method"], other["methods"], other["invert_points"] = "paper", ["paper"], 3
    other["figure3"] = {"paper": {**s["figure3"]["toolkit"], "points": 3}}
    other["figure3"]["paper"]["by_point"] = _by_point(["tie"] * 3, [0.1] * 3)
    page = reproduction_page(s, summary_name="reproduction/x.json", others=[("paper3.json", other)])
    prefix = "| toolkit at 3 points spread as paper's (run `paper3.json` (paper, "
    label = next(line.split("|")[1].strip() for line in page.splitlines() if line.startswith(prefix))
    assert (_cell(page, label, "points"), _cell(page, label, "returned Eq. 5"), _cell(page, label, "kept result")) == (
        "3",
        "1",
        "2",
    )
    assert [_cell(page, label, v) for v in ("below", "tie", "above")] == ["1", "1", "1"]
    assert _cell(page, label, "mean Eq. 5 (kept)") == fmt((3.0 + 6.0) / 2, 4)  # points 0 and 3; 6 returned Eq. 5
    expected = stats.wilcoxon([-0.4, 0.3, 0.0], zero_method="pratt")
    assert f"- {label}: two-sided p = {fmt(float(expected.pvalue))}" in page
    assert "that `--invert-points N` picks" in page and "Every run on this page was judged the same way." in page
    other["judge"] = {**s["judge"], "spp": 64}
    assert "Judged otherwise: run `paper3.json`" in reproduction_page(s, others=[("paper3.json", other)])
    s["figure3_plain"]["toolkit"]["grid_points"] = 9  # picks 0, 4 and 8: this run has no point 8
    with pytest.raises(
        InputFileError, match="figure3.toolkit.by_point has no point 8: that run did not judge every point"
    ):
        reproduction_page(s, others=[("paper3.json", other)])
    del s["figure3"]["toolkit"]["by_point"]
    with pytest.raises(InputFileError, match="figure3.toolkit lacks by_point: rerun translucency reproduce"):
        reproduction_page(s, others=[("paper3.json", other)])
    del s["figure3_plain"]["toolkit"]["grid_points"]
    with pytest.raises(InputFileError, match="summary lacks figure3_plain.toolkit.grid_points"):
        reproduction_page(s, others=[("paper3.json", other)])


def test_reduced_parameter_trends_are_rank_correlations_with_the_axes():
    x = np.arange(6, dtype=float)
    points = pd.DataFrame(
        {
            "x": x,
            "y": [0.0, 1.0, 0.5, 0.2, 0.9, 0.1],
            "roughness": 0.1,
            "sigma_t": 10.0 ** (x - 1),
            "albedo": 0.9 - 0.1 * x,
            "g": 0.0,
        }
    )
    trends = reduced_parameter_trends(points)
    # sigma_t* = sigma_t (1 - albedo g) with g = 0 rises with x; albedo* = albedo falls with it
    assert trends["sigma_t_reduced"]["x"] == pytest.approx(1.0)
    assert trends["albedo_reduced"]["x"] == pytest.approx(-1.0)
    assert abs(trends["sigma_t_reduced"]["y"]) < 1.0
    assert math.isnan(reduced_parameter_trends(points.iloc[:2])["albedo_reduced"]["x"])


def test_judge_seeds_are_fresh():
    from translucency.manifold.inverse import DEBIASED_SEED_OFFSET, evaluation_seeds, fit_seeds, selection_seeds
    from translucency.reports.steps.reproduction import judge_seeds

    for recipe in ("paper", "polished"):
        seeds = judge_seeds(7, 3, recipe, 3)
        renders = {
            s + o
            for s in seeds
            for o in (0, 1, 2, DEBIASED_SEED_OFFSET, DEBIASED_SEED_OFFSET + 1, DEBIASED_SEED_OFFSET + 2)
        }
        taken = evaluation_seeds(7, 3) | selection_seeds(7, 3) | {x for row in fit_seeds(7, recipe, 3) for x in row[3:]}
        assert len(seeds) == 3 and len(renders) == 18 and not renders & taken
        assert judge_seeds(7, 3, recipe, 3) == seeds  # deterministic: a resumed run finds its files


def test_page_refuses_a_summary_without_the_fields(tmp_path):
    from translucency.reports.reproduction_page import command_line, read_summary

    (tmp_path / "s.json").write_text(json.dumps({"materials": 8}))
    with pytest.raises(InputFileError, match="lacks field\\(s\\) resolution, spp, wall_s"):
        read_summary(tmp_path / "s.json")
    with pytest.raises(InputFileError, match="no such summary"):
        read_summary(tmp_path / "none.json")
    assert (
        command_line(["translucency", "reproduce", "--out", "/x/y", "--cache", "/c", "--data", "/d", "--json"])
        == "translucency reproduce --out OUT --cache CACHE --data DATA"
    )


def test_envmap_is_checked_before_any_step_and_taken_by_every_step(tmp_path):
    from translucency.reports.pipeline import STEPS, check_config, configure

    exr = tmp_path / "sky.exr"
    with pytest.raises(TranslucencyError, match="no such file"):
        check_config(configure("demo", envmap=exr))
    exr.write_bytes(b"")
    # the manifold step renders under the set's map (tests/manifold/test_envmap_scenes.py)
    check_config(configure("demo", envmap=exr), STEPS)


def _cell(page: str, row_label: str, column: str) -> str:
    """The cell of a Markdown table on ``page`` in the row starting with ``row_label`` under ``column``
    (the first table whose header has that column and that row)."""
    lines = page.splitlines()
    for i, line in enumerate(lines):
        if line.startswith("| ") and i + 1 < len(lines) and lines[i + 1].startswith("| ---"):
            header = [c.strip() for c in line.strip("|").split("|")]
            j = i + 2
            while j < len(lines) and lines[j].startswith("| "):
                cells = [c.strip() for c in lines[j].strip("|").split("|")]
                if cells[0] == row_label and column in header:
                    return cells[header.index(column)]
                j += 1
    raise AssertionError(f"no row {row_label!r} with column {column!r} on the page")


@pytest.mark.slow
def test_small_run_summary_and_page_regenerate_from_the_runs_files(tmp_path):
    """A tiny real run (renders, manifolds, Table 2, Eq. 5 and the noise-free judge at 4 spp); inverse
    rendering itself (minutes a point, tests/manifold/test_inverse.py) and known-material recovery
    are stood in by recorders, passed in as the run's ``ops``. The page's numbers are recomputed from
    the run's own files."""
    from translucency.analysis.figure3 import judge_differences
    from translucency.manifold.checks import generality_table, leave_one_out_stability
    from translucency.manifold.grid import GridOps
    from translucency.manifold.io import read_manifold_distances
    from translucency.reports.ops import PipelineOps
    from translucency.reports.reproduce import reproduce_config, run_reproduce
    from translucency.reports.reproduction_page import fmt, write_reproduction_page

    inverted = []

    def fake_invert_at(model, xy, *, recipe, interp_error=None, **kwargs):
        start = model.parameters_at(xy, method="samples")
        moved = start.to_dict() | {"albedo": min(1.0, start.albedo * 1.3 + 0.05)}
        inverted.append(xy)
        # the first point as if its acceptance test refused: Eq. 5 returned, nothing for the judge to render
        returned = start.to_dict() if len(inverted) == 1 else moved
        return {
            "x": float(xy[0]),
            "y": float(xy[1]),
            **returned,
            "image_error": interp_error,
            "eq5_error": interp_error,
            "optimizer_error": 0.9 * interp_error,
            "returned": "eq5" if len(inverted) == 1 else "optimizer",
            "optimizer": moved,
            "seconds": 0.0,
            "iterations": 0,
            "start": "eq5",
            "recipe": "polished",
        }

    known_calls = []

    def fake_recover_known(model, truths, *, recipe, seed, **kwargs):
        known_calls.append((seed, kwargs.get("resolution")))
        return pd.DataFrame(
            [
                {
                    "known": 0,
                    "recipe": recipe,
                    "mae": 0.1 * (seed - 999),
                    "mae_eq5": 0.3,
                    "mae_reduced": 0.05,
                    "mae_reduced_eq5": 0.1,
                    "image_error": 1.0,
                    "eq5_error": 2.0,
                    "rms_error": 0.01 * (seed - 999),
                    "seconds": 0.0,
                }
            ]
        )

    # no differentiable variant is needed: nothing here inverse-renders
    grid_ops = GridOps(invert_at=fake_invert_at, require_ad_variant=lambda: None)
    ops = PipelineOps(grid=grid_ops, recover_known=fake_recover_known)
    cfg = reproduce_config(
        geometry="sphere",
        generality_geometries=("cube",),
        lightings=("front", "back"),
        materials=7,
        resolution=12,
        spp=4,
        max_spp=16,
        grid_size=3,
        known=2,
        known_hires=1,
        hires_resolution=24,
        judge_spp=4,
        judge_seeds=2,
        cache_dir=tmp_path / "cache",
    )
    out = tmp_path / "run"
    result = run_reproduce(cfg, out, command=["translucency", "reproduce", "--out", str(out), "--count", "7"], ops=ops)
    summary = json.loads((out / "paper-count.json").read_text())
    for name in ("materials", "resolution", "spp", "wall_s", "method", "table2", "d_p", "figure3", "known"):
        assert name in summary
    stimuli = pd.read_csv(out / "work" / "stimuli" / "stimuli.csv")
    assert (summary["materials"], summary["resolution"], summary["method"]) == (7, 12, "toolkit")
    # the spp chosen by the noise target: first batch 4, at most 16, the median of what the stimuli got
    assert summary["spp"] == int(stimuli["spp"].median()) and 4 <= summary["spp"] <= 16
    assert summary["spp_detail"]["noise_target"] == 0.5 and summary["spp_detail"]["first_batch"] == 4
    assert result["wall_s"] == summary["wall_s"] > 0 and known_calls == [(1000, None), (1001, None), (1000, 24)]

    # Table 2 and d_P from the run's own manifolds
    work = out / "work"
    stability = leave_one_out_stability(read_manifold_distances(work / "manifold"), n_neighbors=5)
    assert summary["d_p"] == pytest.approx(stability.procrustes_mean)
    # both ways on the same renders: the toolkit's (debiased) manifold and one from raw distances
    (raw_dir,) = work.glob("manifold_raw_*")
    raw = leave_one_out_stability(read_manifold_distances(raw_dir), n_neighbors=5)
    assert summary["d_p_raw"] == pytest.approx(raw.procrustes_mean) != pytest.approx(summary["d_p"])
    assert summary["d_p_both"]["debiased"]["mean"] == pytest.approx(summary["d_p"])
    values = raw.per_material["procrustes"].dropna()
    assert summary["d_p_both"]["raw"]["median"] == pytest.approx(float(values.median()))
    assert summary["d_p_both"]["raw"]["above"] == pytest.approx(float((values > 0.05).mean()))
    # Table 2's cube at the first batch alone (debiased distances: its noise adds no bias), the stimuli beyond it
    (cube_dir,) = (work / "generality").glob("cube_matched_first_batch_manifold_*")
    cube = pd.read_csv(work / "generality" / "cube_matched_first_batch" / "stimuli.csv")
    assert set(cube["spp"]) == {4} and stimuli["spp"].max() > 4
    assert summary["table2_samples"] == {"spp": 4, "noise_target": None, "max_spp": None}
    t2 = generality_table(
        {"sphere": read_manifold_distances(work / "manifold"), "cube": read_manifold_distances(cube_dir)},
        reference="sphere",
        permutations=999,
        seed=cfg.seed,
    )
    assert summary["table2"]["cube"] == pytest.approx(float(t2["mantel_r"].iloc[0]))
    # Figure 3's verdicts from the judgement files (every inverted point but the one that returned
    # Eq. 5, two fresh seeds each), and that point a tie by construction
    records = [json.loads(p.read_text()) for p in sorted((work / "manifold" / "judge_points").glob("*.json"))]
    frame = pd.DataFrame(
        [{"point": r["point"], "eq5": e, "inverse": i} for r in records for e, i in zip(r["eq5"], r["inverse"])]
    )
    judged = judge_differences(frame)
    verdicts = judged["verdict"].value_counts()
    counts = summary["figure3"]["toolkit"]
    assert counts["points"] == len(records) + 1 == summary["figure3_plain"]["toolkit"]["grid_points"] > 1
    assert (counts["returned_start"], counts["kept_result"], counts["rendered"]) == (1, len(records), len(records))
    assert (counts["below"], counts["tie"], counts["above"]) == (
        int(verdicts.get("below", 0)),
        int(verdicts.get("tie", 0)) + 1,
        int(verdicts.get("above", 0)),
    )
    assert counts["mean_eq5"] == pytest.approx(judged["eq5"].mean())
    assert counts["wilcoxon"]["points"] == len(records) + 1 and summary["judge"]["returned_start"] == "not rendered"
    # each point's verdict for a further run's page (an ablation at fewer points): the judged ones as
    # judged, the one that returned Eq. 5 a tie of 0 with nothing rendered
    by_point = pd.DataFrame(counts["by_point"]).set_index("point")
    assert list(by_point.index) == sorted(by_point.index) and len(by_point) == counts["points"]
    judged_at = judged.set_index("point")
    assert (by_point.loc[judged_at.index, "verdict"] == judged_at["verdict"]).all()
    assert np.allclose(by_point.loc[judged_at.index, "difference"], judged_at["difference"])
    start_point = by_point[by_point["returned"] == "eq5"]
    assert len(start_point) == 1 and start_point["difference"].iloc[0] == 0 and np.isnan(start_point["eq5"].iloc[0])
    assert summary["known"]["mae"] == pytest.approx((0.1 + 0.2) / 2)
    # the first known material again from 24 px targets (the paper's 512 beside its 128, here 2 x 12)
    assert summary["known_hires"]["materials"] == 1 and summary["known_hires"]["resolution"] == 24
    assert summary["known_hires"]["mae"] == pytest.approx(0.1)

    page_path = tmp_path / "docs" / "reproduction.md"
    written = write_reproduction_page(out / "paper-count.json", page_path)
    page = page_path.read_text()
    assert _cell(page, "this run", "cube") == fmt(float(t2["mantel_r"].iloc[0]))
    assert "The other geometries are rendered at 4 spp (the stimuli's first batch, no noise target)." in page
    assert _cell(page, "this run", "d_P (mean)") == fmt(stability.procrustes_mean)
    assert _cell(page, "raw distances (the paper's method)", "median") == fmt(float(values.median()))
    # Section 4.4.4's sentences, each a test with its verdict on the page; brightness over the object's pixels
    claims = summary["figure4_claims"]["toolkit"]
    assert "(object pixels)" in claims["brightness"]
    rows = [line for line in page.splitlines() if line.startswith("| toolkit | ") and line.count("|") == 6]
    assert [r.rsplit("|", 2)[1].strip() for r in rows] == [
        "yes" if claims[k]["supported"] else "no"
        for k in ("glass_diagonal", "brightness_horizontal", "brightness_albedo")
    ]
    for verdict in ("below", "tie", "above"):
        assert _cell(page, "toolkit", verdict) == str(counts[verdict])
    assert _cell(page, "toolkit", "returned Eq. 5") == "1" and _cell(page, "toolkit", "kept result") == str(
        len(records)
    )
    assert _cell(page, "toolkit", "mean Eq. 5 (kept)") == fmt(float(frame.groupby("point")["eq5"].mean().mean()), 4)
    wilcoxon = counts["wilcoxon"]
    assert f"two-sided p = {fmt(wilcoxon['p_value'])}" in page
    assert f"median difference {fmt(wilcoxon['median_difference'], 4)}" in page
    assert _cell(page, "this run", "parameter MAE") == fmt(0.15)
    assert _cell(page, "this run, 24 px", "parameter MAE") == fmt(0.1)
    assert _cell(page, "paper (24 px)", "parameter MAE") == "not given"  # the paper's second size is 512
    assert str(out) not in page and "--out OUT" in page  # a placeholder, not the machine's folder
    assert "procedural sky" in page and "## Where the paper is silent" in page
    above = int((stimuli["noise_ratio"] > 0.5).sum())
    assert f"this run: {above} of {len(stimuli)} stimuli stayed above the target 0.5 at 16 spp" in page
    # where the time went: every timed part of this run, inside its steps
    phases = summary["phase_seconds"]
    assert {"manifolds", "stability", "grid Eq. 5", "Table 2 renders", "known materials", "judging"} <= set(phases)
    assert sum(phases.values()) <= sum(summary["step_seconds"].values()) <= summary["wall_s"] + 0.1
    assert _cell(page, "judging", "seconds") == fmt(phases["judging"], 6)
    assert set(written["figures"]) >= {"manifold_fig3.png", "manifold_fig4.png"}
    assert json.loads((tmp_path / "docs" / "reproduction" / "paper-count.json").read_text())["d_p"] == summary["d_p"]
    # Figure 4 is drawn from the inverse-rendered points, and the report says so
    md = (out / "index.md").read_text()
    assert re.search(r"from inverse rendering at \d+ of \d+ grid points", md)

    # A second invocation (as after a kill) computes nothing again and adds its time.
    judged_before = {p.name: p.stat().st_mtime_ns for p in (work / "manifold" / "judge_points").glob("*.json")}
    known_calls.clear()
    again = run_reproduce(cfg, out, ops=ops)
    assert known_calls == [] and again["figure3"] == result["figure3"] and again["d_p"] == result["d_p"]
    assert judged_before == {p.name: p.stat().st_mtime_ns for p in (work / "manifold" / "judge_points").glob("*.json")}
    runs = json.loads((out / "reproduce-runs.json").read_text())
    assert len(runs) == 2 and again["wall_s"] == pytest.approx(sum(r["wall_s"] for r in runs), abs=0.2)
    summed = json.loads((out / "paper-count.json").read_text())
    assert summed["timed_invocations"] == 2
    assert summed["phase_seconds"]["judging"] == pytest.approx(
        sum(r["phase_seconds"]["judging"] for r in runs), abs=0.01
    )


def test_the_phase_clock_counts_a_nested_part_once():
    from translucency.reports.pipeline import PhaseClock

    ticks = iter([0.0, 1.0, 4.0, 10.0, 10.0, 12.0])  # outer 0-10 holding inner 1-4; then inner again 10-12
    clock = PhaseClock(clock=lambda: next(ticks))
    with clock("outer"):
        with clock("inner"):
            pass
    with clock("inner"):
        pass
    assert clock.totals == {"inner": 5.0, "outer": 7.0}


def test_the_committed_page_is_what_the_generator_writes_from_its_summary():
    """docs/reproduction.md is generated: regenerating it from the summary kept beside it gives the same text
    (after a new run: `translucency reproduce --page docs/reproduction.md --summary OUT/paper-count.json`)."""
    from pathlib import Path

    from translucency.reports.reproduction_page import read_summary, reproduction_page

    docs = Path(__file__).resolve().parents[2] / "docs"
    kept = sorted((docs / "reproduction").glob("*.json"))
    main = next((p for p in kept if p.name == "paper-count.json"), kept[0] if len(kept) == 1 else None)
    assert main is not None, f"docs/reproduction/ holds {', '.join(p.name for p in kept)}: which is the page's run?"
    others = [(f"reproduction/{p.name}", read_summary(p)) for p in kept if p != main]
    page = reproduction_page(read_summary(main), summary_name=f"reproduction/{main.name}", others=others)
    assert (docs / "reproduction.md").read_text() == page


@pytest.mark.slow
def test_a_stopped_invocation_keeps_the_steps_it_finished_and_its_parts_so_far(tmp_path):
    """SIGTERM in the manifold step: the runs file records why it stopped, the stimuli step's seconds
    and the manifold step's parts so far, so that a resumed run's breakdown has them."""
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    out = tmp_path / "run"
    argv = [sys.executable, "-m", "translucency", "reproduce", "--out", str(out), "--cache", str(tmp_path / "cache")]
    argv += ["--geometry", "sphere", "--generality", "cube", "--count", "7", "--resolution", "12", "--spp", "4"]
    argv += ["--max-spp", "16", "--grid-size", "3", "--invert-points", "1", "--known", "0", "--judge-spp", "4"]
    argv += ["--judge-seeds", "2"]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    proc = subprocess.Popen(
        argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, start_new_session=True
    )
    err = []
    try:
        for line in proc.stderr:  # until the manifold step has started
            err.append(line)
            if "step 2/3 manifold:" in line:
                break
        time.sleep(2.0)
        assert proc.poll() is None, "".join(err)
        os.killpg(proc.pid, signal.SIGTERM)
        _, rest = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 143, "".join(err) + rest
    assert rest.rstrip().endswith("translucency: terminated (SIGTERM); run the command again to resume")
    (run,) = json.loads((out / "reproduce-runs.json").read_text())
    assert run["finished"] == "stopped: SIGTERM" and run["wall_s"] > 0
    assert set(run["step_seconds"]) == {"stimuli"} and run["step_seconds"]["stimuli"] > 0
    assert run["phase_seconds"] and sum(run["phase_seconds"].values()) <= run["wall_s"]
