"""The manifold step under --method paper: the linear Eq. 5 and the paper's recipe reach the code."""

from __future__ import annotations

import numpy as np
import pytest

from translucency.reports.pipeline import PipelineArtifacts, PipelineContext, StimuliArtifacts, configure
from translucency.reports.report import Report


def test_manifold_step_passes_linear_blend_raw_distances_and_the_paper_recipe(synthetic_stimuli, tmp_path):
    """Under ``paper`` the manifold folder carries the linear Eq. 5 and the grid runs the paper recipe."""
    import translucency.reports.steps.manifold as step
    from translucency.manifold.grid import GRID_OPS
    from translucency.manifold.io import write_grid
    from translucency.manifold.model import load_manifold
    from translucency.reports.ops import PipelineOps

    import pandas as pd

    calls = []

    def fake_compute_grid(mdir, **kwargs):
        calls.append((mdir, kwargs))
        if kwargs["method"] == "both":
            raise RuntimeError("inversion reached")
        # the grid.csv a grid of one Eq. 5 point writes (the step reads it back)
        row = {"x": 0.0, "y": 0.0, "roughness": 0.1, "sigma_t": 1.0, "albedo": 0.5, "g": 0.0}
        write_grid(mdir, pd.DataFrame([{**row, "image_error": 1.0, "method": "interp", "point": 0}]))
        return {"points": 1, "mean_error": {"interp": 1.0}}

    cfg = configure(
        "demo",
        method="paper",
        geometry="sphere",
        generality_geometries=(),
        invert=True,
        scheduler="tcp://127.0.0.1:1",
        invert_points=3,
    )
    ctx = PipelineContext(
        config=cfg,
        work_dir=tmp_path / "work",
        report=Report(tmp_path / "r"),
        ops=PipelineOps(compute_grid=fake_compute_grid),
        artifacts=PipelineArtifacts(stimuli=StimuliArtifacts(synthetic_stimuli)),
    )
    with pytest.raises(RuntimeError, match="inversion reached"):
        step.run(ctx)
    (mdir, interp), (mdir2, invert) = calls
    assert mdir == mdir2 and interp["method"] == "interp" and "max_points" not in interp
    assert invert["recipe"] == "paper" and invert["max_points"] == 3 and invert["scheduler"] == "tcp://127.0.0.1:1"
    assert interp["ops"] is invert["ops"] is GRID_OPS  # the grid's points render and fit for real
    model = load_manifold(mdir)
    assert model.blend == "linear"
    # The Eq. 5 start at a point between samples is the plain weighted mean of the samples' sigma_t.
    xy = model.coords[:3].mean(axis=0)
    idx, w = model.weights(xy)
    expected = float(np.dot(w, model.materials["sigma_t"].to_numpy()[idx]))
    assert model.parameters_at(xy, method="samples").sigma_t == pytest.approx(expected, rel=1e-9)
