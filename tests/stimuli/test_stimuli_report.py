"""Pipeline step of the stimuli area: renders the set, records artifacts, adds the contact sheet."""

from __future__ import annotations

from dataclasses import replace

import pytest

from translucency.reports.pipeline import DEMO_CONFIG, PipelineContext
from translucency.reports.report import Report

pytestmark = pytest.mark.slow


def test_step_renders_and_adds_contact_sheet(tmp_path):
    from PIL import Image

    import translucency.reports.steps.stimuli as step
    from translucency.stimuli import read_stimulus_set

    config = replace(
        DEMO_CONFIG, materials=3, lightings=("side", "back"), resolution=16, spp=4, cache_dir=tmp_path / "cache"
    )
    ctx = PipelineContext(config=config, work_dir=tmp_path / "work", report=Report(tmp_path / "report"))
    made = step.run(ctx)
    assert made.dir == tmp_path / "work" / "stimuli"
    assert made.variant in ("llvm_ad_rgb", "scalar_rgb")
    stim = read_stimulus_set(made.dir)
    assert len(stim.materials) == 3 and stim.lightings == ["side", "back"]
    (section,) = ctx.report.sections
    name, _ = section.figures[0]
    sheet = Image.open(ctx.report.figure_path(name))
    assert sheet.height > sheet.width  # 3 rows of materials over 2 columns of lightings
    assert section.tables[0][1]["lighting"].tolist() == ["side", "back"]
    table = section.tables[0][1]
    assert table["stimuli"].tolist() == [3, 3] and (table["spp"] == 4).all()
    assert (table["median_distance"] > 0).all() and (table["noise_ratio_median"] > 0).all()
    assert "4 spp in 4 independent parts" in section.paragraphs[0]
    assert not [p.name for p in ctx.report.figure_path(name).parent.iterdir() if p.name.endswith(".tmp")]
