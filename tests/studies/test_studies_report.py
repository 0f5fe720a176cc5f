"""The studies pipeline step: design -> export -> simulate -> import -> filter -> Table 1 (SIMULATED)."""

from __future__ import annotations

import pandas as pd
import pytest

from _twoafc_helpers import make_stimulus_set
from translucency.reports.pipeline import (
    MetricsArtifacts,
    PipelineArtifacts,
    PipelineConfig,
    PipelineContext,
    StimuliArtifacts,
)
from translucency.reports.report import Report


@pytest.mark.slow
def test_report_step(tmp_path):
    from translucency.reports.steps.studies import run

    stimuli = make_stimulus_set(tmp_path / "set", n_materials=5, size=16)
    ctx = PipelineContext(
        config=PipelineConfig(study_materials=4, simulated_participants=8),
        work_dir=tmp_path / "work",
        report=Report(tmp_path / "report"),
        artifacts=PipelineArtifacts(stimuli=StimuliArtifacts(stimuli)),
    )
    study = run(ctx)
    (section,) = ctx.report.sections
    assert "SIMULATED" in section.title and "SIMULATED" in section.paragraphs[0]
    stem, table, caption = section.tables[0]
    assert "SIMULATED" in caption and "cubic_root" in list(table["metric"])
    assert {"majority_side", "majority_back", "majority_front", "raw_side", "raw_back", "raw_front"} <= set(
        table.columns
    )
    # the simulated observers answer by cubic root distance: it must score best (measured 0.94), and
    # no metric's raw accuracy can pass the majority oracle's ceiling
    by_metric = table.set_index("metric")
    assert by_metric.loc["cubic_root", "majority_all"] > 0.8
    assert by_metric.loc["cubic_root", "majority_all"] == by_metric["majority_all"].max()
    assert (by_metric["raw_all"] <= by_metric["ceiling_all"] + 1e-12).all()
    assert study.simulated is True and study.lagunas_cubic_root is None  # no data_dir: no Lagunas score
    kept = pd.read_csv(study.responses)
    assert len(kept) > 0 and kept["participant_id"].str.startswith("SIMW").all()


def test_table1_has_the_learned_metric_given_its_weights(tmp_path, uniform_learned_weights, monkeypatch):
    from translucency.reports.steps.studies import run

    pytest.importorskip("lpips")
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "empty-torch-home"))  # no LPIPS backbone but the shared one
    monkeypatch.delenv("TRANSLUCENCY_LPIPS_WEIGHTS", raising=False)
    weights = uniform_learned_weights
    stimuli = make_stimulus_set(tmp_path / "set", n_materials=4, size=32)
    ctx = PipelineContext(
        config=PipelineConfig(study_materials=4, simulated_participants=5, metric_weights=weights),
        work_dir=tmp_path / "work",
        report=Report(tmp_path / "report"),
        artifacts=PipelineArtifacts(
            stimuli=StimuliArtifacts(stimuli),
            # as the metrics step leaves them (tests/metrics/test_metrics_report.py runs that step with weights)
            metrics=MetricsArtifacts(options={"cubic_root": {}, "learned": {"weights": weights}}),
        ),
    )
    run(ctx)
    (section,) = ctx.report.sections
    table = section.tables[0][1].set_index("metric")
    assert "learned" in table.index and 0.0 <= table.loc["learned", "majority_all"] <= 1.0
    assert 0.0 <= table.loc["learned", "raw_all"] <= table.loc["learned", "ceiling_all"] + 1e-12
