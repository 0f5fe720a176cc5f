"""The pipeline step on a synthetic stimulus set (renders the grid's evaluation images: slow)."""
from __future__ import annotations

from pathlib import Path

import pytest


@pytest.mark.slow
def test_step_adds_section_figures_and_artifact(synthetic_stimuli, tmp_path):
    import translucency.manifold._report as step
    from translucency.reports.pipeline import PipelineConfig, PipelineContext
    from translucency.reports.report import Report

    cfg = PipelineConfig(geometry="sphere", lightings=("front", "back"), grid_size=2, generality_geometries=("sphere",))
    ctx = PipelineContext(config=cfg, work_dir=tmp_path / "work", report=Report(tmp_path / "report"))
    ctx.artifacts["stimuli"] = synthetic_stimuli
    step.run(ctx)
    assert Path(ctx.artifacts["manifold"], "coords.csv").is_file()
    section = ctx.report.sections[-1]
    names = [f for f, _ in section.figures]
    assert names == ["manifold_fig2.png", "manifold_fig3.png", "manifold_fig4.png", "manifold_stability.png"]
    for name in names:
        assert (tmp_path / "report" / "figures" / name).stat().st_size > 1000
    assert "Table 2 is skipped" in section.paragraphs[0]
    # no metrics step and no noise estimates in the set: the note must say the distances are raw
    assert "on the raw cubic root distances" in section.paragraphs[0]
