"""Figures 7 and 11 and the editing-study pipeline step."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure

from translucency.analysis.user_study import analyze_user_study
from translucency.reports.user_study import (
    figure_7,
    figure_11,
    save_figure,
    significance_stars,
    significance_table,
    statistics_table,
)
from translucency.studies.trials import simulated_editing_trials


@pytest.fixture(scope="module")
def results():
    trials = simulated_editing_trials(seed=0)
    return analyze_user_study(trials, task="matching"), analyze_user_study(trials, task="natural")


def test_stars():
    assert [significance_stars(p) for p in (0.0004, 0.004, 0.04, 0.4, float("nan"))] == ["***", "**", "*", "n.s.", "?"]


def test_significance_uses_bonferroni_for_anova(results):
    matching, _ = results
    table = significance_table(matching.anova, matching.wilcoxon).set_index("dv")
    anova = matching.anova.set_index("dv")
    assert table.loc["error", "p"] == anova.loc["error", "p_bonferroni"]
    assert table.loc["error", "text"].startswith("F(1, 15) = ")
    assert table.loc["satisfaction", "test"] == "Wilcoxon" and table.loc["satisfaction", "text"].startswith("W = ")
    stats = statistics_table(matching.anova, matching.wilcoxon)
    assert stats["test"].tolist() == ["rm-ANOVA", "rm-ANOVA", "Wilcoxon"]
    assert stats["effect_size"].iloc[2] == matching.wilcoxon["rbc"].iloc[0]


def test_figure_7_panels_points_and_intervals(results, tmp_path):
    matching, _ = results
    fig = figure_7(
        matching.descriptives,
        matching.subject_means,
        significance_table(matching.anova, matching.wilcoxon),
        conditions=matching.conditions,
    )
    assert isinstance(fig, Figure)
    axes = fig.axes
    assert [ax.get_ylabel() for ax in axes] == ["time per trial (s)", "error (cubic root metric)", "satisfaction (1-7)"]
    error_axis = axes[1]
    # one grey line per participant behind the means
    assert sum(1 for line in error_axis.lines if line.get_color() == "0.6") == 16
    # the mean marker of each condition sits at the mean of the subject means
    desc = matching.descriptives.set_index(["dv", "condition"])
    markers = [line for line in error_axis.lines if line.get_marker() == "o"]
    centres = sorted(float(np.asarray(m.get_ydata())[0]) for m in markers)
    assert centres == pytest.approx(sorted(desc.loc["error", "subject_mean"]))
    assert "**" in [t.get_text() for t in error_axis.texts] or "***" in [t.get_text() for t in error_axis.texts]
    path = save_figure(fig, tmp_path / "fig7.png")
    assert path.read_bytes()[:4] == b"\x89PNG"


def test_figure_11_has_time_and_satisfaction(results):
    _, natural = results
    fig = figure_11(natural.descriptives, natural.subject_means, significance_table(natural.anova, natural.wilcoxon))
    assert [ax.get_ylabel() for ax in fig.axes] == ["time per trial (s)", "satisfaction (1-7)"]
    # a variable the analysis has no values for (error, natural task) gets no panel, even when asked for
    fig = figure_7(natural.descriptives, natural.subject_means)
    assert [ax.get_ylabel() for ax in fig.axes] == ["time per trial (s)", "satisfaction (1-7)"]
    # no significance table: no bar, no stars
    assert all(not ax.texts and not ax.get_title() for ax in fig.axes)


def test_figure_11_title_and_long_note_fit_the_figure(results, tmp_path):
    # the report's note over Figure 11's two panels used to run past both edges of the figure
    _, natural = results
    note = "SIMULATED data (16 simulated participants, 10 of them in the natural task), not the paper's sessions"
    fig = figure_11(
        natural.descriptives,
        natural.subject_means,
        significance_table(natural.anova, natural.wilcoxon),
        title="Figure 11 (simulated): natural task",
        note=note,
    )
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()  # with its constrained layout
    renderer = canvas.get_renderer()
    box, frame = fig._suptitle.get_window_extent(renderer), fig.bbox
    assert box.x0 >= frame.x0 and box.x1 <= frame.x1 and box.y1 <= frame.y1, (box, frame)
    assert "not the paper's sessions" in fig._suptitle.get_text().replace("\n", " ")
    for ax in fig.axes:  # the panels stay below the heading
        assert ax.get_window_extent(renderer).y1 <= box.y0 + 1


def test_pipeline_step_labels_simulated_and_adds_lanza(tmp_path, shared_data):
    from translucency.reports.pipeline import PipelineConfig, run_pipeline, select_steps

    summary = run_pipeline(PipelineConfig(data_dir=shared_data), tmp_path / "report", steps=select_steps(["analysis"]))
    text = Path(summary["report"]).read_text()
    assert "Editing study (simulated): Figures 7 and 11" in text
    assert "Figure 7 (simulated data)" in text and "Figure 11 (simulated data)" in text
    assert "Real logged sessions: Lanza et al. 2022" in text
    figures = tmp_path / "report" / "figures"
    for name in ("figure7_matching_simulated.png", "figure11_natural_simulated.png", "lanza2021_static_dynamic.png"):
        assert (figures / name).stat().st_size > 1000
    assert (tmp_path / "report" / "work" / "user_study" / "provenance.json").is_file()
    assert (tmp_path / "report" / "tables" / "user_study_tests_lanza2021.csv").is_file()
