"""The pipeline step that ranks the metrics on the lanza2021 matching data."""

from __future__ import annotations

import pytest

from translucency.reports.pipeline import PipelineConfig, PipelineContext
from translucency.reports.report import Report


def test_paper_ranks_follow_table_1():
    from translucency.reports.steps.matching import _paper_ranks

    # Table 1, majority accuracy averaged over side, back, front: cubic root 0.807, LPIPS 0.763,
    # anisoshading 0.650, MS-SSIM and FovVideoVDP both 0.270
    assert _paper_ranks() == {
        "cubic_root": "1",
        "lpips": "2",
        "anisoshading": "3",
        "ms_ssim": "4=",
        "fovvideovdp": "4=",
    }


def test_step_without_the_data_adds_nothing(tmp_path):
    from translucency.reports.steps.matching import run

    ctx = PipelineContext(
        config=PipelineConfig(data_dir=tmp_path), work_dir=tmp_path / "work", report=Report(tmp_path / "r")
    )
    assert run(ctx) is None and ctx.report.sections == []


def test_step_on_the_real_data(shared_data, tmp_path):
    from translucency.reports.steps.matching import run

    if not (shared_data / "lanza2021_dynamic").is_dir():
        pytest.fail("lanza2021_dynamic missing from the shared data")

    def two_fast(data_dir=None, metric_weights=None):  # two fast metrics keep the test short
        return {"cubic_root": {}, "anisoshading": {}}, {"lpips": "no weights here"}

    cache = tmp_path / "cache"
    config = PipelineConfig(data_dir=shared_data, cache_dir=cache)
    ctx = PipelineContext(config=config, work_dir=tmp_path / "work", report=Report(tmp_path / "r"))
    run(ctx, available=two_fast)
    (section,) = ctx.report.sections
    assert "not the paper's 2AFC" in section.title
    text = " ".join(section.paragraphs)
    assert "asymmetric matching" in text and "static" in text and "integer log2 densities" in text
    assert "box-averaged 4 x 4 (128 x 128)" in text and "lpips (no weights here)" in text
    stem, table, _ = section.tables[0]
    assert table["metric"].tolist() == sorted(
        table["metric"], key=lambda m: -table.set_index("metric").loc[m, "r_human"]
    )
    assert table["rank"].tolist() == [1, 2]
    assert (table["r_human_low"] <= table["r_human"]).all() and (table["r_human"] <= table["r_human_high"]).all()
    assert table.set_index("metric").loc["cubic_root", "paper_rank"] == "1"
    first, second = table.iloc[0], table.iloc[1]
    assert (first["r_below_first"], first["r_below_first_low"], first["r_below_first_high"]) == (0.0, 0.0, 0.0)
    assert second["r_below_first"] == pytest.approx(first["r_human"] - second["r_human"])
    assert second["r_below_first_low"] <= second["r_below_first"] <= second["r_below_first_high"]
    assert (tmp_path / "r" / "figures" / "matching_lanza2021.png").stat().st_size > 0
    assert (tmp_path / "work" / "matching" / "cubic_root_cells.csv").is_file()
    # the distances went into the cache: a second run computes none and gives the same table
    again = PipelineContext(config=config, work_dir=tmp_path / "work2", report=Report(tmp_path / "r2"))
    results = run(again, available=two_fast).results
    assert all(r["distances"] == {"computed": 0, "cached": 216} for r in results.values())
    assert again.report.sections[0].tables[0][1].drop(columns="seconds").equals(table.drop(columns="seconds"))


def test_step_caches_in_its_work_folder_without_a_render_cache(shared_data, tmp_path):
    from translucency.reports.steps.matching import run

    if not (shared_data / "lanza2021_dynamic").is_dir():
        pytest.fail("lanza2021_dynamic missing from the shared data")

    def cubic_root_only(data_dir=None, metric_weights=None):
        return {"cubic_root": {}}, {}

    config = PipelineConfig(data_dir=shared_data)
    for _ in range(2):
        ctx = PipelineContext(config=config, work_dir=tmp_path / "work", report=Report(tmp_path / "r"))
        made = run(ctx, available=cubic_root_only)
    assert list((tmp_path / "work" / "matching" / "cache" / "matching-distances").glob("cubic_root-*.json"))
    assert made.results["cubic_root"]["distances"] == {"computed": 0, "cached": 216}


def test_the_learned_metric_is_evaluated_with_its_weights(shared_data, tmp_path, uniform_learned_weights):
    from translucency.reports.steps.matching import _evaluate_metrics
    from translucency.studies.matching.evaluate import read_lanza2021_matching

    torch = pytest.importorskip("torch")
    pytest.importorskip("lpips")
    if not (shared_data / "lanza2021_dynamic").is_dir():
        pytest.fail("lanza2021_dynamic missing from the shared data")
    weights = uniform_learned_weights
    mset = read_lanza2021_matching(shared_data / "lanza2021_dynamic")
    ctx = PipelineContext(config=PipelineConfig(), work_dir=tmp_path / "work", report=Report(tmp_path / "r"))
    (tmp_path / "work").mkdir()
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # small forward passes on a shared machine: one thread (tests/metrics/conftest.py)
    try:
        # the weights go in as evaluate-matching's --metric-weights; the cache is keyed by their SHA-256
        # (tests/studies/test_learned_metric_commands.py)
        result = _evaluate_metrics(ctx, {"learned": {"weights": weights}}, mset, 16, tmp_path / "work", tmp_path / "c")
    finally:
        torch.set_num_threads(threads)
    assert result["learned"]["options"]["weights"] == str(weights)
    assert result["learned"]["distances"]["computed"] == 216
    assert (tmp_path / "work" / "learned_cells.csv").is_file()
