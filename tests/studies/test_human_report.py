"""The human-space pipeline step: the SIMULATED observers' space resembles their own metric (cubic
root) more than an unrelated matrix, is compared with the manifold, and is labelled SIMULATED."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from _twoafc_helpers import make_stimulus_set
from translucency.manifold.build import build_manifold
from translucency.metrics.io import write_distances
from translucency.reports.pipeline import (
    ManifoldArtifacts,
    ManifoldStepArtifacts,
    MetricsArtifacts,
    PipelineArtifacts,
    PipelineConfig,
    PipelineContext,
    StimuliArtifacts,
    StudyArtifacts,
)
from translucency.reports.report import Report
from translucency.stimuli.distances import compute_distances
from translucency.studies.triplets.design import DesignSpec, create_study
from translucency.studies.triplets.importer import import_answers
from translucency.studies.triplets.simulate import simulate_study


@pytest.fixture(scope="module")
def context(tmp_path_factory):
    root = tmp_path_factory.mktemp("human-step")
    stimuli = make_stimulus_set(root / "set", n_materials=8, size=8)
    create_study(
        stimuli, root / "study", spec=DesignSpec(hit_size=40, controls_per_hit=2, answers_per_triplet=4, seed=0)
    )
    simulate_study(
        root / "study",
        root / "batch.csv",
        metric="cubic_root",
        images_dir=stimuli,
        participants=8,
        random_fraction=0.0,
        slope=2.0,
        seed=0,
    )
    import_answers(root / "study", root / "responses.csv", batch_results=root / "batch.csv")
    compute_distances(stimuli, "cubic_root", root / "cubic_root.csv")
    ids = [f"m{i:03d}" for i in range(8)]
    rng = np.random.default_rng(5)
    noise = rng.uniform(0.1, 1.0, (8, 8))
    unrelated = np.triu(noise, 1) + np.triu(noise, 1).T
    write_distances(root / "unrelated.csv", pd.DataFrame(unrelated, index=ids, columns=ids))
    build_manifold(stimuli, root / "manifold", metric="cubic_root", n_neighbors=5)
    manifold = ManifoldArtifacts(
        method="toolkit", dir=root / "manifold", grid=pd.DataFrame(), d_p=0.0, d_p_max=0.0, table2={}
    )
    artifacts = PipelineArtifacts(
        stimuli=StimuliArtifacts(stimuli),
        study=StudyArtifacts(dir=root / "study", responses=root / "responses.csv", table1=root / "none.csv"),
        metrics=MetricsArtifacts(
            distances={"cubic_root": root / "cubic_root.csv", "unrelated": root / "unrelated.csv"}
        ),
        manifold=ManifoldStepArtifacts(methods={"toolkit": manifold}),
    )
    return PipelineContext(
        config=PipelineConfig(seed=0), work_dir=root / "work", report=Report(root / "report"), artifacts=artifacts
    )


def test_the_simulated_space_resembles_the_observers_metric(context):
    from translucency.reports.steps.human import run

    run(context)
    (section,) = context.report.sections  # no data_dir: no Lagunas section
    assert "SIMULATED" in section.title and "SIMULATED" in section.paragraphs[0]
    stem, table, caption = section.tables[0]
    assert "SIMULATED" in caption
    rows = table.set_index("space")
    assert rows.loc["cubic_root", "mantel_r_with_human_space"] > 0.9
    assert rows.loc["unrelated", "mantel_r_with_human_space"] < 0.5
    assert "**cubic_root**" in section.paragraphs[2]
    human = rows.iloc[0]["held_out_majority"]
    assert human >= rows.loc["cubic_root", "held_out_majority"] - 0.05 > rows.loc["unrelated", "held_out_majority"]
    assert "Procrustes distance" in section.paragraphs[3]
    ((figure, _),) = section.figures
    assert (context.report.out_dir / "figures" / figure).is_file()


def test_without_a_study_the_section_says_skipped(tmp_path):
    from translucency.reports.steps.human import run

    ctx = PipelineContext(config=PipelineConfig(), work_dir=tmp_path / "work", report=Report(tmp_path / "report"))
    run(ctx)
    assert "Skipped" in ctx.report.sections[0].paragraphs[0]


@pytest.mark.slow
def test_lagunas_ceiling_row(shared_data, tmp_path):
    """With the data: the human space's test accuracy as the ceiling row beside cubic root's."""
    from translucency.reports.steps.human import _lagunas_section

    folder = shared_data / "lagunas2019"
    if not folder.is_dir():
        pytest.skip(f"{folder} not present")
    ctx = PipelineContext(config=PipelineConfig(), work_dir=tmp_path / "work", report=Report(tmp_path / "report"))
    _lagunas_section(ctx, folder)
    (section,) = ctx.report.sections
    rows = section.tables[0][1].set_index("metric")
    ceiling = rows.index[1]
    assert "ceiling" in ceiling and rows.loc[ceiling, "majority"] > rows.loc["cubic_root", "majority"] + 0.1
    assert (rows["triplets"] == 3000).all() and (rows["ties"] == 262).all()
    # scored once per run: given the studies step's result, the human step takes it as it is
    from translucency.reports.steps.studies import lagunas_cubic_root

    scored = object()
    assert lagunas_cubic_root(ctx, folder, scored)[0] is scored
