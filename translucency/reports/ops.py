"""What the report's steps render, fit and recover with: :class:`PipelineOps`.

The steps call these functions through ``ctx.ops`` (:class:`~translucency.reports.pipeline.PipelineContext`),
so that every call is to the real function unless a caller passes others in: a test runs the
pipeline with fakes (``run_pipeline(config, out, ops=PipelineOps(recover_known=fake))``) instead of
patching modules.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

from ..manifold.grid import GRID_OPS, GridOps, compute_grid
from ..manifold.inverse import evaluate_error_debiased
from ..manifold.recovery import recover_known
from ..stimuli.batch import render_set

__all__ = ["PipelineOps", "PIPELINE_OPS"]


@dataclass(frozen=True)
class PipelineOps:
    """The functions the steps call that render, fit or recover: the real ones by default."""

    #: The stimuli step's renders (:func:`translucency.stimuli.batch.render_set`).
    render_set: Callable[..., dict[str, Any]] = render_set
    #: The manifold step's grids (:func:`translucency.manifold.grid.compute_grid`), called with ``ops=grid``.
    compute_grid: Callable[..., dict[str, Any]] = compute_grid
    #: What the grids' points evaluate and invert with (:class:`~translucency.manifold.grid.GridOps`).
    grid: GridOps = GRID_OPS
    #: The manifold step's known materials (:func:`translucency.manifold.recovery.recover_known`).
    recover_known: Callable[..., Any] = recover_known
    #: The reproduction step's noise-free judgements
    #: (:func:`translucency.manifold.inverse.evaluate_error_debiased`).
    evaluate_error_debiased: Callable[..., float] = evaluate_error_debiased


#: The real functions: every run's default.
PIPELINE_OPS = PipelineOps()
