"""What the pipeline's steps hand on: each step's declared needs and product (reports/plan.py), the
order that follows from them, the refusal before anything is written when a need has no producer,
and the frozen records (reports/artifacts.py) that run_pipeline passes from one step to the next."""

from __future__ import annotations

import dataclasses
import io
import json

import pandas as pd
import pytest

from translucency.errors import TranslucencyError
from translucency.reports.pipeline import (
    STEPS,
    ManifoldStepArtifacts,
    MetricsArtifacts,
    PipelineArtifacts,
    PipelineConfig,
    StimuliArtifacts,
    Step,
    StudyArtifacts,
    run_pipeline,
    select_steps,
)
from translucency.reports.plan import order_steps


def test_artifacts_start_empty_and_are_frozen(tmp_path):
    empty = PipelineArtifacts()
    assert all(getattr(empty, f.name) is None for f in dataclasses.fields(empty))
    with pytest.raises(TypeError):
        PipelineArtifacts(stimuli_folder=tmp_path)  # a misspelt artifact is an error, not a new key
    with pytest.raises(dataclasses.FrozenInstanceError):
        empty.stimuli = StimuliArtifacts(tmp_path)  # only the pipeline hands a step's record on
    study = StudyArtifacts(dir=tmp_path, responses=tmp_path / "r.csv", table1=tmp_path / "t.csv")
    assert study.simulated is True
    with pytest.raises(dataclasses.FrozenInstanceError):
        study.simulated = False


def test_every_declaration_names_a_field_and_a_step_module():
    import importlib

    fields = {f.name for f in dataclasses.fields(PipelineArtifacts)}
    for step in STEPS:
        assert set(step.needs) | set(step.uses) | ({step.produces} - {None}) <= fields, step.name
        assert callable(importlib.import_module(f"translucency.reports.steps.{step.name}").run)
    # each record has exactly one producer
    produced = [step.produces for step in STEPS if step.produces]
    assert sorted(produced) == sorted(set(produced))


def test_the_order_follows_from_the_declarations():
    ordered = [step.name for step in order_steps(tuple(reversed(STEPS)))]
    position = {name: i for i, name in enumerate(ordered)}
    by_product = {step.produces: step.name for step in STEPS if step.produces}
    for step in STEPS:
        for artifact in step.needs + step.uses:
            assert position[by_product[artifact]] < position[step.name], (artifact, step.name)
    # where nothing decides, the order given: analysis and matching need nothing
    assert position["analysis"] < position["matching"]
    assert order_steps(STEPS) == STEPS  # the declared order is already one that works


def test_two_steps_waiting_on_each_other_are_refused():
    a = Step("a", "makes x from y", needs=("manifold",), produces="stimuli")
    b = Step("b", "makes y from x", needs=("stimuli",), produces="manifold")
    with pytest.raises(TranslucencyError, match="wait on each other"):
        order_steps((a, b))


@pytest.mark.parametrize(
    ("names", "missing", "add"),
    [
        (["metrics"], "stimuli", "stimuli"),
        (["studies"], "stimuli", "stimuli"),
        (["manifold"], "stimuli", "stimuli"),
        (["stimuli", "reproduction"], "manifold", "manifold"),
    ],
)
def test_a_need_without_a_producer_is_refused_before_anything_is_written(tmp_path, names, missing, add):
    out = tmp_path / "out"
    with pytest.raises(TranslucencyError) as caught:
        run_pipeline(PipelineConfig(), out, steps=select_steps(names), log=io.StringIO())
    message = str(caught.value)
    assert "\n" not in message and f"needs the {missing} artifacts" in message and f"add {add} to --steps" in message
    assert not out.exists()


def test_manifold_step_reuses_the_metrics_steps_matrices(tmp_path):
    from translucency.reports.steps._manifold_work import reuse_distances

    raw, debiased = tmp_path / "cubic_root.csv", tmp_path / "cubic_root_debiased.csv"
    metrics = MetricsArtifacts(distances={"cubic_root": raw}, debiased={"cubic_root": debiased})
    assert reuse_distances(metrics, debias=True) == (None, "raw")  # neither file exists yet
    raw.write_text("x\n")
    assert reuse_distances(metrics, debias=True) == (raw, "raw")  # no debiased matrix: the raw one
    debiased.write_text("x\n")
    assert reuse_distances(metrics, debias=True) == (debiased, "debiased")
    assert reuse_distances(metrics, debias=False) == (raw, "raw")
    assert reuse_distances(None, debias=False) == (None, "raw")  # no metrics step


def test_run_pipeline_hands_each_record_on_and_reports_the_variant_and_the_ablation(tmp_path):
    seen = {}
    ablation = pd.DataFrame({"variant": ["paper", "toolkit"], "d_P": [0.02, 0.01]})

    def render(ctx):
        return StimuliArtifacts(dir=tmp_path / "set", variant="scalar_rgb")

    def build(ctx):
        seen["stimuli"] = ctx.artifacts.stimuli
        return ManifoldStepArtifacts(methods={}, ablation=ablation)

    steps = (
        Step("build", "a fake manifold step", needs=("stimuli",), produces="manifold", run=build),
        Step("render", "a fake stimuli step", produces="stimuli", run=render),
    )
    result = run_pipeline(PipelineConfig(), tmp_path / "out", steps=steps, log=io.StringIO())
    assert seen["stimuli"] == StimuliArtifacts(dir=tmp_path / "set", variant="scalar_rgb")  # run after render
    assert result["ablation"] == [{"variant": "paper", "d_P": 0.02}, {"variant": "toolkit", "d_P": 0.01}]
    assert json.loads((tmp_path / "out" / "provenance.json").read_text())["mitsuba_variant"] == "scalar_rgb"
    quiet = Step("quiet", "a fake step with no product", run=lambda ctx: None)
    assert "ablation" not in run_pipeline(PipelineConfig(), tmp_path / "out2", steps=(quiet,), log=io.StringIO())


def test_a_record_from_a_step_that_declares_none_is_an_error(tmp_path):
    loose = Step("loose", "a fake step that returns what it does not declare", run=lambda ctx: {"x": 1})
    with pytest.raises(TranslucencyError, match="the loose step returned a dict but declares no product"):
        run_pipeline(PipelineConfig(), tmp_path / "out", steps=(loose,), log=io.StringIO())
