"""Parameter recovery: inverse rendering of known materials that are not in the manifold.

The paper (Section 4.3) reports that inverting renders of known materials at 128 px recovers the
parameters with a mean absolute error of 0.14 and a cubic root error of 0.048, without saying how
it normalises the parameters. Here a known material's renders (one per lighting of the manifold,
with the stimulus set's size, samples and scene) are the targets; the start is Eq. 5 at the grid
point whose Eq. 3 images are closest to them; the optimiser's result and the Eq. 5 start are
scored in the units of :func:`normalised`.

Normalisation: roughness to [0, 1] over its sampling bounds, sigma_t as log10 over its bounds
(six decades -> [0, 1]), albedo as is, g as (g + 1) / 2. Where the images cannot tell the
parameters apart (sigma_t against albedo and g, by the similarity relations of DESIGN.md), the
reduced parameters sigma_t* = sigma_t (1 - albedo g) and albedo* are scored as well
(:func:`normalised_reduced`).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import replace
from functools import partial
from typing import Any, Callable, Sequence

import numpy as np
import pandas as pd

from ..errors import ManifoldError
from ..metrics import get as get_metric
from ..stimuli.io import read_stimulus_set
from ..stimuli.material_renderer import MaterialRenderer, render_jobs
from ..stimuli.render import object_mask
from ..stimuli.materials import BOUNDS, Material
from ..stimuli.workers import default_workers
from .grid import RenderContext, grid_points, point_targets, render_context, render_settings
from .inverse import (
    DEFAULT_RECIPE,
    InverseRecipe,
    InverseRenderer,
    evaluate_error,
    evaluate_errors,
    evaluation_seed,
    get_recipe,
    resize_image,
)

__all__ = ["normalised", "normalised_reduced", "known_targets", "recover_known", "RECOVERY_COLUMNS"]

#: Columns of :func:`recover_known`'s frame, beyond the three parameter sets
#: (``truth_*``, ``eq5_*``, ``opt_*`` for roughness, sigma_t, albedo, g).
RECOVERY_COLUMNS = (
    "known",
    "recipe",
    "mae",
    "mae_eq5",
    "mae_reduced",
    "mae_reduced_eq5",
    "image_error",
    "eq5_error",
    "rms_error",
    "rms_error_object",
    "seconds",
)

_PARAMS = ("roughness", "sigma_t", "albedo", "g")


def normalised(material: Material) -> np.ndarray:
    """roughness, sigma_t, albedo, g mapped to [0, 1] over their bounds (sigma_t in log10)."""
    r0, r1 = BOUNDS["roughness"]
    s0, s1 = (math.log10(b) for b in BOUNDS["sigma_t"])
    return np.array(
        [
            (material.roughness - r0) / (r1 - r0),
            (math.log10(material.sigma_t) - s0) / (s1 - s0),
            material.albedo,
            (material.g + 1.0) / 2.0,
        ]
    )


def normalised_reduced(material: Material) -> np.ndarray:
    """sigma_t* (log10 over sigma_t's bounds, clipped at the lower one) and albedo*."""
    s0, s1 = (math.log10(b) for b in BOUNDS["sigma_t"])
    st = max(material.sigma_t_reduced, BOUNDS["sigma_t"][0])
    return np.array([(math.log10(st) - s0) / (s1 - s0), material.albedo_reduced])


def known_targets(
    model: Any, truth: Material, *, seed: int, renderer: MaterialRenderer | None = None
) -> dict[str, np.ndarray]:
    """Renders of ``truth`` under each of the manifold's lightings, with its stimulus set's size,
    samples, geometry and scene options (``renderer``: one made for that set, reused across
    materials; by default made here); lighting k renders with seed ``seed + k``, all at once with a
    renderer of a render pool (``workers`` > 1: :func:`~translucency.stimuli.material_renderer.render_jobs`)."""
    if renderer is None:
        renderer = MaterialRenderer.for_stimulus_set(render_settings(model)["stimuli"])
    images = render_jobs([(renderer, truth, light, seed + k) for k, light in enumerate(model.lightings)])
    return dict(zip(model.lightings, images))


def _at_resolution(context: RenderContext, resolution: int | None) -> RenderContext:
    """``context`` with its longest side ``resolution`` px, the aspect kept (None: as it is)."""
    if resolution is None:
        return context
    if isinstance(resolution, bool) or not isinstance(resolution, int) or resolution < 8:
        raise ManifoldError(f"resolution={resolution!r} must be an integer of at least 8 pixels")
    scale = resolution / max(context.width, context.height)
    return replace(context, width=max(1, round(context.width * scale)), height=max(1, round(context.height * scale)))


def _target_mask(
    context: RenderContext, set_size: tuple[int, int], renderer: MaterialRenderer, material: Material, lighting: str
) -> np.ndarray | None:
    """The object's pixels at the targets' size: the set's mask at its own size, else as the set's
    writer finds them in a render of ``material``; None without one (or an empty one)."""
    if (context.height, context.width) == set_size:
        mask = read_stimulus_set(context.stimuli).object_mask() if context.stimuli is not None else None
    else:
        mask = object_mask(renderer.scene(material, lighting), variant=renderer.variant)
    if mask is not None and (mask.shape != (context.height, context.width) or not mask.any()):
        return None
    return mask


def _parameter_errors(truth: Material, eq5: Material, found: Material) -> dict[str, float]:
    """The mean absolute error of the recovered and the Eq. 5 parameters, normalised, in all four
    and in the reduced ones."""
    return {
        "mae": float(np.abs(normalised(found) - normalised(truth)).mean()),
        "mae_eq5": float(np.abs(normalised(eq5) - normalised(truth)).mean()),
        "mae_reduced": float(np.abs(normalised_reduced(found) - normalised_reduced(truth)).mean()),
        "mae_reduced_eq5": float(np.abs(normalised_reduced(eq5) - normalised_reduced(truth)).mean()),
    }


def recover_known(
    model: Any,
    truths: Sequence[Material],
    *,
    recipe: str | InverseRecipe = DEFAULT_RECIPE,
    seed: int = 1000,
    search_size: int = 12,
    cache_dir: str | os.PathLike | None = None,
    resolution: int | None = None,
    inverse_renderer: Callable[[RenderContext, InverseRecipe], InverseRenderer] = RenderContext.inverse_renderer,
) -> pd.DataFrame:
    """Invert renders of known materials and score the recovered parameters.

    Parameters
    ----------
    model : ManifoldModel
        A manifold loaded from its folder (its stimulus set gives the renders' settings).
    truths : sequence of Material
        Materials not in the manifold (e.g. another Halton seed than the set's).
    recipe : str or InverseRecipe
        Inverse-rendering recipe (a name of :data:`~translucency.manifold.inverse.RECIPES`).
    seed : int
        Known material j uses seed ``seed + j`` for its fit and its evaluation seed; its target
        renders use ``50_000 + 10 * (seed + j)`` onwards, which neither uses.
    search_size : int
        The start is Eq. 5 at the point of this ``search_size`` x ``search_size`` grid whose Eq. 3
        images are closest to the targets.
    cache_dir : path, optional
        Render cache for the known materials' target renders (a rerun reads them back).
    resolution : int, optional
        The targets' and the evaluations' longest side (the paper's 512 beside its 128), the aspect
        kept; None: the stimulus set's. The start's search compares the targets box-downsampled to the
        set's size with the grid's Eq. 3 images, and the fit downsamples them to its recipe's sizes
        as it does any target, so only the targets and the two evaluations render at this size.
    inverse_renderer : callable, default=RenderContext.inverse_renderer
        ``(context, recipe) -> InverseRenderer``: the fitter, made once for every known material
        (by default one of the set's scene, at its size); a test passes one that records its fits.

    Returns
    -------
    DataFrame
        One row per known material: :data:`RECOVERY_COLUMNS` and ``truth_*``, ``eq5_*``, ``opt_*``.
        ``image_error`` and ``eq5_error`` are cubic root errors (mean over the lightings) under one
        fresh evaluation seed; ``rms_error`` is ``image_error`` per RGB value, i.e. divided by
        sqrt(3 H W) (the paper's 0.048 is per value); ``rms_error_object`` the same over the
        object's pixels only (the set's mask; NaN for a set without one): the background, where
        every material renders alike, dilutes ``rms_error``.
    """
    if not truths:
        raise ManifoldError("recover_known needs at least one known material")
    rec = get_recipe(recipe)
    # one material at a time: the evaluations' renders may use every core (the same bits)
    context = replace(render_context(model), workers=default_workers())
    metric = get_metric("cubic_root")
    search = grid_points(model, search_size)
    images = [point_targets(model, xy) for xy in search]
    renderer = inverse_renderer(context, rec)
    set_size = (context.height, context.width)
    context = _at_resolution(context, resolution)
    # one target renderer for every known material: the set read and its geometry loaded once, the render cache
    target_renderer = MaterialRenderer.for_stimulus_set(
        context.stimuli, cache_dir=cache_dir, resolution=(context.width, context.height), workers=context.workers
    )
    mask = _target_mask(context, set_size, target_renderer, truths[0], model.lightings[0])
    rows = []
    for j, truth in enumerate(truths):
        point_seed = seed + j
        targets = known_targets(model, truth, seed=50_000 + 10 * point_seed, renderer=target_renderer)
        at_set_size = {light: resize_image(t, *set_size) for light, t in targets.items()}
        distance = [
            np.mean([metric.distance(at_set_size[light], image[light]) for light in model.lightings])
            for image in images
        ]
        eq5 = model.parameters_at(search[int(np.argmin(distance))], method="samples")
        eval_seed = evaluation_seed(point_seed)
        fit = partial(renderer.fit, targets, eq5, seed=point_seed)
        evaluation = partial(
            evaluate_error, targets, eq5, context.geometry, spp=context.spp, seed=eval_seed, **context.evaluation
        )
        t0 = time.perf_counter()
        _, eq5_error = context.fit_beside(fit, evaluation)
        found = renderer.material_
        # the whole image and the object's pixels of the same renders
        error, error_object = evaluate_errors(
            targets, found, context.geometry, spp=context.spp, seed=eval_seed, masks=(None, mask), **context.evaluation
        )
        row: dict[str, Any] = {
            "known": j,
            "recipe": rec.name,
            **_parameter_errors(truth, eq5, found),
            "image_error": float(error),
            "eq5_error": float(eq5_error),
            "rms_error": float(error) / math.sqrt(3 * np.prod(next(iter(targets.values())).shape[:2])),
            "rms_error_object": math.nan if mask is None else float(error_object) / math.sqrt(3 * int(mask.sum())),
            "seconds": round(time.perf_counter() - t0, 3),
        }
        for prefix, material in (("truth", truth), ("eq5", eq5), ("opt", found)):
            row.update({f"{prefix}_{name}": float(getattr(material, name)) for name in _PARAMS})
        rows.append(row)
    return pd.DataFrame(rows)
