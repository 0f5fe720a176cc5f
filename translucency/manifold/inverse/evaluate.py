"""Errors of a material against the targets, on fresh forward renders with the stimuli's integrator.

Reported errors use these (``translucency.metrics.get("cubic_root")``'s distance on a fresh forward
render), never the optimiser's differentiable surrogate.
"""

from __future__ import annotations

import os
from typing import Any, Mapping, Sequence

import numpy as np

from ...errors import ManifoldError
from ...metrics.debias import cube_root_transform, debiased_norm
from ...stimuli.material_renderer import MaterialRenderer, check_scene_options, error_to_target
from ...stimuli.materials import Material
from ...stimuli.scene import DEFAULT_DISTRIBUTION
from .seeds import DEBIASED_SEED_OFFSET

__all__ = ["evaluate_error", "evaluate_errors", "evaluate_error_debiased"]


def evaluate_error(
    targets: Mapping[str, np.ndarray],
    material: Material,
    geometry: Any,
    *,
    spp: int,
    seed: int = 0,
    integrator: str = "volpath",
    variant: str | None = None,
    distribution: str = DEFAULT_DISTRIBUTION,
    medium_scale: float = 1.0,
    envmap: str | os.PathLike | None = None,
    mask: np.ndarray | None = None,
) -> float:
    """Cubic root distance, mean over lightings, between ``targets`` and forward renders of ``material``.

    Renders at the targets' size with the stimuli's integrator (``volpath``, unbounded depth), so
    the error is comparable with the distances between stimuli; ``distribution``,
    ``medium_scale`` and ``envmap`` must be the stimulus set's (:func:`translucency.manifold.grid.render_context`).
    Lighting k renders with ``seed + k``; each error is
    :func:`~translucency.stimuli.material_renderer.error_to_target` (over ``mask``'s pixels only
    where one is given, e.g. the stimulus set's object mask).
    """
    options = dict(integrator=integrator, variant=variant, distribution=distribution, medium_scale=medium_scale)
    return evaluate_errors(targets, material, geometry, spp=spp, seed=seed, envmap=envmap, masks=(mask,), **options)[0]


def evaluate_errors(
    targets: Mapping[str, np.ndarray],
    material: Material,
    geometry: Any,
    *,
    spp: int,
    masks: Sequence[np.ndarray | None],
    seed: int = 0,
    integrator: str = "volpath",
    variant: str | None = None,
    distribution: str = DEFAULT_DISTRIBUTION,
    medium_scale: float = 1.0,
    envmap: str | os.PathLike | None = None,
) -> list[float]:
    """:func:`evaluate_error` over each of ``masks`` (None: every pixel) from the same renders: one
    render per lighting, whatever the number of masks (the renderer keeps it in memory)."""
    distribution, medium_scale = check_scene_options(distribution, medium_scale)
    errors = []
    for k, (light, target) in enumerate(targets.items()):
        h, w = np.asarray(target).shape[:2]
        renderer = MaterialRenderer(
            geometry,
            (int(w), int(h)),
            int(spp),
            variant=variant,
            seed=int(seed) + k,
            integrator=integrator,
            distribution=distribution,
            medium_scale=medium_scale,
            envmap=envmap,
        )
        errors.append([error_to_target(renderer, material, target, light, mask=m) for m in masks])
    return [float(v) for v in np.mean(errors, axis=0)]


def evaluate_error_debiased(
    targets: Mapping[str, np.ndarray],
    material: Material,
    geometry: Any,
    *,
    spp: int,
    seed: int = 0,
    variant: str | None = None,
    distribution: str = DEFAULT_DISTRIBUTION,
    medium_scale: float = 1.0,
    envmap: str | os.PathLike | None = None,
) -> float:
    """The cubic root error with the render's own noise taken out, mean over lightings.

    Two independent renders of ``spp // 2`` samples (seeds ``seed + k`` and
    ``seed + DEBIASED_SEED_OFFSET + k`` for lighting k) and ``sqrt(max(sum (cbrt(a) - t) (cbrt(b) - t), 0))``
    per lighting: with independent noise the sum's expectation is the noise-free squared distance
    plus the target's own noise variance, the same for every material. The plain
    :func:`evaluate_error` adds the render's noise variance instead, which differs between
    materials (a clear or dark material renders with less noise and scores better than it is), so
    two materials whose noise-free distances are close are ranked by their noise. Offsets as
    :func:`evaluate_error` (the target's first three channels, the stimuli's integrator).
    """
    if int(spp) < 2:
        raise ManifoldError(f"a debiased evaluation renders two halves: spp={spp} must be at least 2")
    distribution, medium_scale = check_scene_options(distribution, medium_scale)
    errors = []
    for k, (light, target) in enumerate(targets.items()):
        target = np.asarray(target)[..., :3]
        h, w = target.shape[:2]
        renderer = MaterialRenderer(
            geometry,
            resolution=(int(w), int(h)),
            spp=int(spp) // 2,
            variant=variant,
            distribution=distribution,
            medium_scale=medium_scale,
            envmap=envmap,
        )
        cbrt_target = cube_root_transform(target)
        residuals = [
            cube_root_transform(renderer.render(material, light, seed=int(seed) + offset + k)[..., :3]) - cbrt_target
            for offset in (0, DEBIASED_SEED_OFFSET)
        ]
        errors.append(debiased_norm(*residuals))
    return float(np.mean(errors))
