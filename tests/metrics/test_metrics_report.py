"""The metrics pipeline step on a tiny synthetic stimulus set: files, artifacts, and skipped metrics named."""

import json

import pytest

from test_distances_command import make_stimulus_set
from translucency.metrics import read_distances
from translucency.reports.steps import metrics as _report
from translucency.reports.pipeline import PipelineArtifacts, PipelineConfig, PipelineContext, StimuliArtifacts
from translucency.reports.report import Report

pytest.importorskip("torch")


@pytest.fixture(autouse=True)
def _isolated(tmp_path, monkeypatch, one_torch_thread):
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "empty-torch-home"))
    monkeypatch.delenv("TRANSLUCENCY_LPIPS_WEIGHTS", raising=False)


def _context(tmp_path, data_dir):
    root, ids = make_stimulus_set(tmp_path / "set", n=4)
    ctx = PipelineContext(
        config=PipelineConfig(data_dir=data_dir),
        work_dir=tmp_path / "work",
        report=Report(tmp_path / "report"),
        artifacts=PipelineArtifacts(stimuli=StimuliArtifacts(root)),
    )
    return ctx, ids


def test_all_five_with_the_shared_lpips_weights(tmp_path, shared_data):
    ctx, ids = _context(tmp_path, shared_data)
    made = _report.run(ctx)
    paths = made.distances
    assert list(paths) == ["cubic_root", "anisoshading", "ms_ssim", "fovvideovdp", "lpips"]
    for name, path in paths.items():
        assert path == tmp_path / "work" / "distances" / f"{name}.csv"
        assert list(read_distances(path).index) == ids
        assert path.with_name(path.name + ".provenance.json").is_file()
    assert made.debiased["cubic_root"].name == "cubic_root_debiased.csv"
    prov = json.loads((tmp_path / "work" / "distances" / "provenance.json").read_text())
    assert prov["config"]["metrics"]["lpips"]["net"] == "squeeze"
    (section,) = [s for s in ctx.report.sections if s.title == "Image metrics"]
    stems = [stem for stem, _, _ in section.tables]
    assert stems == ["metrics_seconds", "metrics_correlations"]
    assert len(section.tables[1][1]) == 10  # every pair of the five metrics
    assert ctx.report.figure_path(section.figures[0][0]).is_file()


def test_lpips_without_weights_is_named_not_silently_skipped(tmp_path):
    ctx, _ = _context(tmp_path, None)
    made = _report.run(ctx)
    assert "lpips" not in made.distances and "cubic_root" in made.distances
    (section,) = [s for s in ctx.report.sections if s.title == "Image metrics"]
    assert any("Not computed" in p and "lpips" in p and "--lpips-weights" in p for p in section.paragraphs)


def test_seconds_table_summarises_the_written_matrices(tmp_path):
    import numpy as np

    ctx, _ = _context(tmp_path, None)
    made = _report.run(ctx)
    (section,) = [s for s in ctx.report.sections if s.title == "Image metrics"]
    table = section.tables[0][1].set_index("metric")
    files = {**made.distances, "cubic_root (debiased)": made.debiased["cubic_root"]}
    assert list(table.index) == list(files)
    for name, path in files.items():
        off = read_distances(path).to_numpy()[np.triu_indices(4, k=1)]
        assert table.loc[name, "median_distance"] == pytest.approx(float(np.median(off)), rel=1e-12)
        assert table.loc[name, "max_distance"] == pytest.approx(float(off.max()), rel=1e-12)
    assert table.loc["cubic_root (debiased)", "options"] == "debias=True"
    assert table.loc["cubic_root (debiased)", "median_distance"] < table.loc["cubic_root", "median_distance"]


def test_learned_with_metric_weights_is_computed_and_its_hash_recorded(tmp_path, uniform_learned_weights):
    from translucency.metrics.learned import file_sha256
    from translucency.reports.pipeline import PipelineConfig

    weights = uniform_learned_weights
    ctx, ids = _context(tmp_path, None)
    ctx.config = PipelineConfig(metric_weights=weights)
    made = _report.run(ctx)
    assert "learned" in made.distances
    assert list(read_distances(made.distances["learned"]).index) == ids
    assert made.options["learned"]["weights"] == weights  # what Table 1 builds it with
    (section,) = [s for s in ctx.report.sections if s.title == "Image metrics"]
    assert "learned" in list(section.tables[0][1]["metric"])
    sha = file_sha256(weights)
    assert any(sha in p for p in section.paragraphs)
    assert not any("**learned**" in p for p in section.paragraphs if p.startswith("Not computed"))
    prov = json.loads((tmp_path / "work" / "distances" / "provenance.json").read_text())
    assert prov["metric_weights_sha256"] == sha
    # the matrix's own record hashes the weights among its inputs: other weights, another hash
    first = json.loads(made.distances["learned"].with_name("learned.csv.provenance.json").read_text())
    weights.write_text(weights.read_text().replace("0.01", "0.02"))
    ctx.config = PipelineConfig(metric_weights=weights)
    again = _report.run(ctx)
    second = json.loads(again.distances["learned"].with_name("learned.csv.provenance.json").read_text())
    assert first["inputs_hash"] != second["inputs_hash"]


def test_learned_without_metric_weights_says_to_pass_them(tmp_path):
    ctx, _ = _context(tmp_path, None)
    assert "learned" not in _report.run(ctx).distances
    (section,) = [s for s in ctx.report.sections if s.title == "Image metrics"]
    assert any("**learned**" in p and "pass --metric-weights FILE" in p for p in section.paragraphs)
