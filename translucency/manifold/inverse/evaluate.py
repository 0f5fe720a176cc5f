"""Errors of a material against the targets, on fresh forward renders with the stimuli's integrator.

Reported errors use these (``translucency.metrics.get("cubic_root")``'s distance on a fresh forward
render), never the optimiser's differentiable surrogate.
"""

from __future__ import annotations

import math
import os
from typing import Any, Mapping, Sequence

import numpy as np

from ...errors import ManifoldError
from ...metrics.debias import cube_root_transform, debiased_norm
from ...stimuli.material_renderer import MaterialRenderer, check_scene_options, image_error_to_target, render_jobs
from ...stimuli.materials import Material
from ...stimuli.scene import DEFAULT_DISTRIBUTION
from .search import quartered_distances
from .seeds import DEBIASED_SEED_OFFSET

__all__ = ["evaluate_error", "evaluate_errors", "evaluate_error_debiased", "evaluate_error_extrapolated"]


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
    workers: int = 1,
) -> float:
    """Cubic root distance, mean over lightings, between ``targets`` and forward renders of ``material``.

    Renders at the targets' size with the stimuli's integrator (``volpath``, unbounded depth), so
    the error is comparable with the distances between stimuli; ``distribution``,
    ``medium_scale`` and ``envmap`` must be the stimulus set's (:func:`translucency.manifold.grid.render_context`).
    Lighting k renders with ``seed + k``; each error is
    :func:`~translucency.stimuli.material_renderer.error_to_target` (over ``mask``'s pixels only
    where one is given, e.g. the stimulus set's object mask). With ``workers`` > 1 the lightings'
    renders run at once in the render pool (:func:`~translucency.stimuli.material_renderer.render_jobs`:
    the same bits, every core).
    """
    options = dict(
        integrator=integrator, variant=variant, distribution=distribution, medium_scale=medium_scale, workers=workers
    )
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
    workers: int = 1,
) -> list[float]:
    """:func:`evaluate_error` over each of ``masks`` (None: every pixel) from the same renders: one
    render per lighting, whatever the number of masks."""
    renders = _renders_per_lighting(
        targets,
        material,
        geometry,
        spp=int(spp),
        seeds=(int(seed),),
        integrator=integrator,
        variant=variant,
        distribution=distribution,
        medium_scale=medium_scale,
        envmap=envmap,
        workers=workers,
    )
    errors = [
        [image_error_to_target(images[0], target, mask=m) for m in masks]
        for images, target in zip(renders, targets.values())
    ]
    return [float(v) for v in np.mean(errors, axis=0)]


def _renders_per_lighting(
    targets: Mapping[str, np.ndarray],
    material: Material,
    geometry: Any,
    *,
    spp: int,
    seeds: Sequence[int],
    workers: int,
    **scene: Any,
) -> list[list[np.ndarray]]:
    """For lighting k (``targets``' order), the renders of ``material`` at the target's size and
    ``spp``, with seed ``s + k`` for each s of ``seeds``; all started at once with ``workers`` > 1
    (:func:`~translucency.stimuli.material_renderer.render_jobs`)."""
    scene["distribution"], scene["medium_scale"] = check_scene_options(scene["distribution"], scene["medium_scale"])
    jobs = []
    for k, (light, target) in enumerate(targets.items()):
        h, w = np.asarray(target).shape[:2]
        renderer = MaterialRenderer(geometry, (int(w), int(h)), int(spp), workers=workers, **scene)
        jobs += [(renderer, material, light, int(s) + k) for s in seeds]
    images = render_jobs(jobs)
    return [images[k * len(seeds) : (k + 1) * len(seeds)] for k in range(len(targets))]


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
    workers: int = 1,
) -> float:
    """The cubic root error with the render's own noise taken out, mean over lightings.

    Two independent renders of ``spp // 2`` samples (seeds ``seed + k`` and
    ``seed + DEBIASED_SEED_OFFSET + k`` for lighting k) and ``sqrt(max(sum (cbrt(a) - t) (cbrt(b) - t), 0))``
    per lighting: with independent noise the sum's expectation is the noise-free squared distance
    plus the target's own noise variance, the same for every material. The plain
    :func:`evaluate_error` adds the render's noise variance instead, which differs between
    materials (a clear or dark material renders with less noise and scores better than it is), so
    two materials whose noise-free distances are close are ranked by their noise. Offsets as
    :func:`evaluate_error` (the target's first three channels, the stimuli's integrator);
    ``workers`` as there.
    """
    if int(spp) < 2:
        raise ManifoldError(f"a debiased evaluation renders two halves: spp={spp} must be at least 2")
    renders = _renders_per_lighting(
        targets,
        material,
        geometry,
        spp=int(spp) // 2,
        seeds=(int(seed), int(seed) + DEBIASED_SEED_OFFSET),
        variant=variant,
        distribution=distribution,
        medium_scale=medium_scale,
        envmap=envmap,
        workers=workers,
    )
    errors = []
    for images, target in zip(renders, targets.values()):
        cbrt_target = cube_root_transform(np.asarray(target)[..., :3])
        errors.append(debiased_norm(*(cube_root_transform(image[..., :3]) - cbrt_target for image in images)))
    return float(np.mean(errors))


def evaluate_error_extrapolated(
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
    workers: int = 1,
) -> tuple[float, float]:
    """``(debiased, extrapolated)``: the debiased error of :func:`evaluate_error_debiased` from two
    halves of ``spp // 2`` samples, and the same error extrapolated to infinitely many samples,
    both from the same four independent renders of ``spp // 4`` per lighting (seeds
    ``seed + j * DEBIASED_SEED_OFFSET + k`` for quarter j and lighting k; the halves are the means
    of quarters 0, 1 and of 2, 3).

    The debiased squared distance D(n) has no term for a render's noise variance, but the cube
    root's Jensen bias remains: E cbrt(X_n) = cbrt(mu) - c / n + O(1 / n^2) (the delta method), so
    D(n) = D + a / n + O(1 / n^2), with a larger for a noisier material: at a few samples a noisier
    candidate can look closer than it is. D(n / 2), the mean of the four products of a quarter of
    one half with a quarter of the other, has the same expansion with 2 a / n, so
    ``2 D(n) - D(n / 2)`` removes the first-order term (Richardson's extrapolation; the acceptance
    test of :class:`~.recipes.AcceptanceTest` corrects with the same drift). Each error is
    ``sqrt(max(D, 0))`` per lighting, then the mean over lightings. ``workers`` as
    :func:`evaluate_error`.
    """
    if int(spp) < 4:
        raise ManifoldError(f"an extrapolated evaluation renders four quarters: spp={spp} must be at least 4")
    renders = _renders_per_lighting(
        targets,
        material,
        geometry,
        spp=int(spp) // 4,
        seeds=[int(seed) + j * DEBIASED_SEED_OFFSET for j in range(4)],
        variant=variant,
        distribution=distribution,
        medium_scale=medium_scale,
        envmap=envmap,
        workers=workers,
    )
    debiased, extrapolated = [], []
    for images, target in zip(renders, targets.values()):
        quarters = [image[..., :3].astype(np.float64) for image in images]
        cbrt_target = cube_root_transform(np.asarray(target)[..., :3])
        d_n, d_half = quartered_distances(quarters, cbrt_target, transform=cube_root_transform)
        debiased.append(math.sqrt(max(d_n, 0.0)))
        extrapolated.append(math.sqrt(max(2.0 * d_n - d_half, 0.0)))
    return float(np.mean(debiased)), float(np.mean(extrapolated))
