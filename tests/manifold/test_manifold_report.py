"""The pipeline step on a synthetic stimulus set (renders the grid's evaluation images: slow)."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.mark.slow
def test_step_adds_section_figures_and_artifact(synthetic_stimuli, tmp_path):
    import translucency.reports.steps.manifold as step
    from translucency.reports.pipeline import PipelineArtifacts, PipelineConfig, PipelineContext, StimuliArtifacts
    from translucency.reports.report import Report

    cfg = PipelineConfig(geometry="sphere", lightings=("front", "back"), grid_size=2, generality_geometries=("sphere",))
    ctx = PipelineContext(
        config=cfg,
        work_dir=tmp_path / "work",
        report=Report(tmp_path / "report"),
        artifacts=PipelineArtifacts(stimuli=StimuliArtifacts(synthetic_stimuli)),
    )
    made = step.run(ctx)
    assert Path(made.primary.dir, "coords.csv").is_file() and list(made.methods) == ["toolkit"]
    assert made.ablation is None and made.thickness_match == {}  # one method; no Table 2 geometry
    section = ctx.report.sections[-1]
    names = [f for f, _ in section.figures]
    assert names == ["manifold_fig2.png", "manifold_fig3.png", "manifold_fig4.png", "manifold_stability.png"]
    for name in names:
        assert (tmp_path / "report" / "figures" / name).stat().st_size > 1000
    assert "Table 2 is skipped" in section.paragraphs[0]
    # no metrics step and no noise estimates in the set: the note must say the distances are raw
    assert "on the raw cubic root distances" in section.paragraphs[0]


def _grid_frame(model):
    """Two points: the optimiser beats Eq. 5 at the first; at the second keep_start returned Eq. 5."""
    import pandas as pd

    from translucency.manifold.grid import grid_points

    (x0, y0), (x1, y1) = grid_points(model, 4)[:2]
    base = {"roughness": 0.2, "sigma_t": 3.0, "albedo": 0.8, "g": 0.1}
    return pd.DataFrame(
        [
            {"x": x0, "y": y0, **base, "image_error": 5.0, "method": "interp"},
            {"x": x1, "y": y1, **base, "image_error": 6.0, "method": "interp"},
            {
                "x": x0,
                "y": y0,
                **base,
                "image_error": 4.0,
                "method": "invert",
                "eq5_error": 5.0,
                "optimizer_error": 4.0,
                "returned": "optimizer",
            },
            {
                "x": x1,
                "y": y1,
                **base,
                "image_error": 6.0,
                "method": "invert",
                "eq5_error": 6.0,
                "optimizer_error": 7.0,
                "returned": "eq5",
            },
        ]
    )


def test_figure3_shows_the_optimisers_own_error_and_counts_wins(mdir_synthetic):
    import matplotlib.pyplot as plt

    import translucency.reports.manifold as figs
    from translucency.manifold import load_manifold

    model = load_manifold(mdir_synthetic)
    fig = figs.grid_error_figure(model, _grid_frame(model))  # the figure figure_grid_error saves
    left, right = fig.axes[:2]
    assert "below Eq. 5 at 1 of 2 points" in right.get_title()
    # the right panel's colours are optimizer_error (4, 7), not the returned parameters' (4, 6)
    assert sorted(right.collections[0].get_array().tolist()) == [4.0, 7.0]
    assert "mean error 5.5" in right.get_title() and "mean error 5.5" in left.get_title()
    plt.close(fig)


def test_figure4_marks_points_whose_parameters_are_not_the_optimisers(mdir_synthetic):
    import matplotlib.pyplot as plt

    import translucency.reports.manifold as figs
    from translucency.manifold import load_manifold

    model = load_manifold(mdir_synthetic)
    frame = _grid_frame(model)
    fig = figs.reduced_parameters_figure(model, frame)  # the figure figure_reduced_parameters saves
    ax = fig.axes[0]
    assert "1 of 2 not from the optimiser" in ax.get_title()
    crosses = [c for c in ax.collections if c.get_offsets().shape[0] == 1]
    assert len(crosses) == 1 and tuple(crosses[0].get_offsets()[0]) == (frame["x"].iloc[3], frame["y"].iloc[3])
    plt.close(fig)
