"""One grid point: Eq. 5 (``interp``) or inverse rendering, Eq. 4 (``invert``), evaluated honestly.

:func:`compute_point` runs in-process or on a dask worker; it reads the manifold and its
:class:`~.context.RenderContext` once per process (:func:`_cached_model`, :func:`_cached_context`).
What it renders and fits with is a :class:`GridOps` argument (the real functions by default), so
that a test can hand it a fake evaluator or inverter.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any, Callable, Sequence

from ...stimuli.materials import Material
from ..defaults import INVERSE_SEED
from ..inverse import (
    DEFAULT_RECIPE,
    InverseRecipe,
    InverseRenderer,
    evaluate_error,
    evaluation_seed,
    get_recipe,
    require_ad_variant,
    selection_seed,
)
from ..model import load_manifold
from .context import RenderContext, point_targets, render_context

__all__ = ["invert_at", "keep_start_pick", "GridOps", "GRID_OPS", "compute_point"]

#: An image-error evaluator, called as :func:`~translucency.manifold.inverse.evaluate_error` is:
#: ``(targets, material, geometry, *, spp, seed, **scene) -> float``.
ErrorFunction = Callable[..., float]


def invert_at(
    model: Any,
    xy: Sequence[float],
    *,
    recipe: str | InverseRecipe = DEFAULT_RECIPE,
    context: RenderContext | None = None,
    seed: int = INVERSE_SEED,
    eval_spp: int | None = None,
    interp_error: float | None = None,
    keep_start: bool | None = None,
    evaluate_error: ErrorFunction = evaluate_error,
) -> dict[str, Any]:
    """Inverse-render the Eq. 3 target at ``xy`` (Eq. 4) from Eq. 5 and evaluate the result honestly.

    The Eq. 5 parameters and the optimiser's result are rendered with the same evaluation seeds
    (:func:`~translucency.manifold.inverse.evaluation_seed`), which no render of the fit used, so
    ``optimizer_error`` and ``eq5_error`` are fresh, paired measurements. With ``keep_start``
    (the recipe's, or this argument) the returned parameters are whichever of the optimum and
    Eq. 5 renders closest with a separate selection seed, and ``image_error`` is the
    evaluation-seed error of what is returned (never the selection render's, which would be biased
    towards the lucky winner).

    Parameters
    ----------
    context : RenderContext, optional
        The targets' scene and the evaluations' sample count; default: the model's stimulus set's
        (:func:`render_context`). The fit renders with an
        :class:`~translucency.manifold.inverse.InverseRenderer` of this context and ``recipe``, and
        Eq. 5's evaluation, and the optimiser's result's once the fit hands it to its acceptance
        test, render beside the fit or after it (:meth:`RenderContext.beside`).
    eval_spp : int, optional
        Samples per pixel of the evaluation renders (default: the context's).
    interp_error : float, optional
        The Eq. 5 parameters' error under this point's evaluation seed, when already known (the
        grid's ``interp`` row); rendered otherwise.
    keep_start : bool, optional
        Override the recipe's ``keep_start``.
    evaluate_error : callable, default=:func:`~translucency.manifold.inverse.evaluate_error`
        What renders and scores the evaluations and ``keep_start``'s pick (a test passes a fake).

    Returns
    -------
    dict
        ``x, y, roughness, sigma_t, albedo, g`` (the returned parameters), ``image_error`` (theirs),
        ``eq5_error``, ``optimizer_error``, ``returned`` (``optimizer`` or ``eq5``, the start:
        Eq. 5 where the recipe's acceptance test refused or ``keep_start`` picked it),
        ``optimizer`` (the optimiser's parameters, whatever was returned), ``seconds``,
        ``iterations``, ``start``, ``recipe``, ``eval_seed``, ``loss_first``, ``loss_last``,
        ``loss_history``, and ``acceptance`` (the recipe's acceptance test: ``statistic``,
        ``p_value``, ``alpha``, ``accepted``, ``replicates``, ``differences``,
        ``mean_difference``, ``stopped_early``; None without one).
    """
    rec = get_recipe(recipe)
    keep = rec.keep_start if keep_start is None else bool(keep_start)
    context = context if context is not None else render_context(model)
    spp = int(eval_spp or context.spp)
    targets = point_targets(model, xy)
    init = model.parameters_at(xy, method="samples")
    eval_seed = evaluation_seed(seed)

    def error(material: Material, render_seed: int) -> float:
        return evaluate_error(targets, material, context.geometry, spp=spp, seed=render_seed, **context.evaluation)

    with context.beside() as submit:
        eq5_pending = submit(lambda: error(init, eval_seed)) if interp_error is None else None
        tested: dict[Material, Callable[[], float]] = {}

        def evaluate_tested(result: Material) -> None:
            # reported whatever the acceptance test decides, so its evaluation need not wait for the test
            if result != init:
                tested[result] = submit(lambda: error(result, eval_seed))

        fitted = context.inverse_renderer(rec).fit(targets, init, seed=seed, before_acceptance=evaluate_tested)
        if eq5_pending is not None:
            interp_error = eq5_pending()
        accept = fitted.acceptance_
        # the optimiser's own result: with an acceptance test, the one it tested, whatever it returned
        optimum = accept["result"] if accept else fitted.material_
        # the same material under the same seed renders the same bits: no render for a fit that found nothing
        if optimum == init:
            optimizer_error = interp_error
        else:
            optimizer_error = tested[optimum]() if optimum in tested else error(optimum, eval_seed)
    material, image_error, returned = optimum, optimizer_error, "optimizer"
    if accept and accept["returned"] == "start":
        material, image_error, returned = init, interp_error, "eq5"
    elif (
        keep
        and keep_start_pick(targets, optimum, init, context, seed=seed, spp=spp, evaluate_error=evaluate_error) == "eq5"
    ):
        material, image_error, returned = init, interp_error, "eq5"
    return _invert_row(
        xy, material, image_error, interp_error, optimum, optimizer_error, returned, fitted, rec, eval_seed
    )


def keep_start_pick(
    targets: dict[str, Any],
    optimum: Material,
    start: Material,
    context: RenderContext,
    *,
    seed: int,
    spp: int,
    evaluate_error: ErrorFunction = evaluate_error,
) -> str:
    """``keep_start``'s choice at a point whose fit used ``seed``: ``"optimizer"`` or ``"eq5"``,
    whichever renders closer to ``targets`` under the point's
    :func:`~translucency.manifold.inverse.selection_seed` (one plain render of each at ``spp``
    by ``evaluate_error``; the optimiser on an exact tie)."""
    select = selection_seed(seed)
    scores = {
        label: evaluate_error(targets, m, context.geometry, spp=spp, seed=select, **context.evaluation)
        for label, m in (("optimizer", optimum), ("eq5", start))
    }
    return min(scores, key=scores.__getitem__)


def _invert_row(
    xy: Sequence[float],
    material: Material,
    image_error: float,
    interp_error: float,
    optimum: Material,
    optimizer_error: float,
    returned: str,
    fitted: InverseRenderer,
    recipe: InverseRecipe,
    eval_seed: int,
) -> dict[str, Any]:
    """:func:`invert_at`'s row."""
    history = fitted.loss_history_
    search, check, accept = fitted.search_, fitted.final_check_, fitted.acceptance_
    return {
        "x": float(xy[0]),
        "y": float(xy[1]),
        **material.to_dict(),
        "image_error": float(image_error),
        "eq5_error": float(interp_error),
        "optimizer_error": float(optimizer_error),
        "returned": returned,
        "optimizer": optimum.to_dict(),
        "seconds": round(fitted.seconds_, 3),
        "phase_seconds": dict(getattr(fitted, "phase_seconds_", {})),
        "iterations": fitted.iterations_,
        "start": "eq5",
        "recipe": recipe.name,
        "eval_seed": int(eval_seed),
        "loss_first": float(history[0]) if history else float("nan"),
        "loss_last": float(history[-1]) if history else float("nan"),
        "loss_history": [round(float(v), 5) for v in history],
        # the recipe's line search (if any): the step it chose, 0 being the start
        "search_step": float(search["chosen"]) if search else float("nan"),
        # and its polish (if any): the compass moves it made and whether they were kept (a held-out
        # check may return the search's point instead)
        "polish_moves": len(search["polish_moves"]) if search else 0,
        "polish_kept": bool(search["polish_kept"]) if search else False,
        # and its final check (if any): False where it returned the start; the result it checked
        "final_check_kept": bool(check["kept"]) if check else None,
        "unchecked": check["result"].to_dict() if check else None,
        # and its acceptance test (if any): the statistic, p-value and decision; the optimiser's
        # result is ``optimizer`` either way, the returned parameters those above
        "acceptance": ({k: v for k, v in accept.items() if k not in ("result", "returned")} if accept else None),
    }


@dataclass(frozen=True)
class GridOps:
    """What the grid renders and fits with: the real functions by default.

    :func:`compute_point`, :func:`~.plan.compute_grid` and :func:`~.invert.invert_manifold_point`
    take one as ``ops``, so that every call they make is to these fields, and a test passes its
    fakes in (``GridOps(invert_at=fake)``) instead of patching a module. ``evaluate_error`` is
    also the evaluator the real ``invert_at`` is given.
    """

    #: Renders a material and scores it against the targets (``interp`` rows, the inversions' evaluations).
    evaluate_error: ErrorFunction = evaluate_error
    #: Eq. 4 at one point (``invert`` rows): :func:`invert_at`'s signature.
    invert_at: Callable[..., dict[str, Any]] = invert_at
    #: Refuses, in one line, a run with inversions where no differentiable Mitsuba variant is available.
    require_ad_variant: Callable[[], Any] = require_ad_variant

    def invert(self, model: Any, xy: Sequence[float], **options: Any) -> dict[str, Any]:
        """:attr:`invert_at` at ``xy`` with :attr:`evaluate_error` as its evaluator; ``options`` are its others."""
        return self.invert_at(model, xy, evaluate_error=self.evaluate_error, **options)


#: The real functions: every caller's default.
GRID_OPS = GridOps()


@lru_cache(maxsize=2)
def _cached_model(mdir: str) -> Any:
    return load_manifold(mdir)


@lru_cache(maxsize=4)
def _cached_context(mdir: str, geometry_spec: str | None, workers: int = 1) -> RenderContext:
    # Read stimuli.csv and load the geometry once per manifold and process, not once per grid point.
    return replace(render_context(_cached_model(mdir), geometry_spec), workers=workers)


def _clear_caches() -> None:
    _cached_model.cache_clear()
    _cached_context.cache_clear()


def compute_point(
    mdir: str,
    xy: tuple[float, float],
    method: str,
    recipe: str | InverseRecipe,
    seed: int,
    geometry_spec: str | None = None,
    interp_error: float | None = None,
    workers: int = 1,
    *,
    ops: GridOps = GRID_OPS,
) -> dict[str, Any]:
    """One grid point by one method (runs in-process or on a dask worker); returns its grid row.

    Both methods evaluate with the point's :func:`~translucency.manifold.inverse.evaluation_seed`,
    so an ``interp`` row's ``image_error`` is the ``eq5_error`` of the point's ``invert`` row.
    ``workers``: :attr:`RenderContext.workers` of the evaluations (the same bits whatever it is).
    ``ops``: what the point renders and fits with (:class:`GridOps`).
    """
    model = _cached_model(str(mdir))
    context = _cached_context(str(mdir), geometry_spec, workers)
    t0 = time.perf_counter()
    if method == "interp":
        material = model.parameters_at(xy, method="samples")
        error = ops.evaluate_error(
            point_targets(model, xy),
            material,
            context.geometry,
            spp=context.spp,
            seed=evaluation_seed(seed),
            **context.evaluation,
        )
        return {
            "x": float(xy[0]),
            "y": float(xy[1]),
            **material.to_dict(),
            "image_error": error,
            "method": "interp",
            "seconds": round(time.perf_counter() - t0, 3),
            "iterations": 0,
            "start": "eq5",
            "recipe": "",
            "eq5_error": error,
            "returned": "eq5",
            "eval_seed": evaluation_seed(seed),
        }
    row = ops.invert(model, xy, recipe=recipe, context=context, seed=seed, interp_error=interp_error)
    row["method"] = "invert"
    return row
