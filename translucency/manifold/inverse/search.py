"""The derivative-free steps after Adam: the line search and the compass polish, on a debiased
loss rendered with common seeds (:class:`CommonSeedLoss`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ...errors import ManifoldError
from ...stimuli.materials import PARAMETERS
from .scenes import CBRT_OFFSET, set_latents, split_copies
from .state import FitState

__all__ = [
    "CommonSeedLoss",
    "quartered_distances",
    "CompassResult",
    "compass_search",
    "line_search",
    "polish",
    "final_check",
]


#: Copies of the camera in a batched loss's scene (:func:`~.scenes.batched_scene_dict`): the
#: acceptance test's four quarters, or two halves of two quarters each, from one scene per lighting.
BATCH_COPIES = 4


def _residual(image: np.ndarray, cbrt_target: np.ndarray) -> np.ndarray:
    """``cbrt(max(image, 0) + CBRT_OFFSET) - cbrt_target``: one render's cube-root residual."""
    return np.cbrt(np.maximum(image, 0.0) + CBRT_OFFSET) - cbrt_target


def quartered_distances(
    quarters: Sequence[np.ndarray],
    cbrt_target: np.ndarray,
    transform: Callable[[np.ndarray], np.ndarray] | None = None,
) -> tuple[float, float]:
    """``(D(n), D(n/2))`` of four independent renders of n / 2 samples each: the debiased squared
    distance of the two halves (the means of quarters 0, 1 and of 2, 3) and the mean of the four
    products of a quarter of one half with a quarter of the other (:meth:`CommonSeedLoss.quartered`).
    ``transform`` is the per-pixel cube root (None: the optimiser's, with :data:`CBRT_OFFSET`)."""

    def residual(image: np.ndarray) -> np.ndarray:
        return _residual(image, cbrt_target) if transform is None else transform(image) - cbrt_target

    a = residual(0.5 * (quarters[0] + quarters[1]))
    b = residual(0.5 * (quarters[2] + quarters[3]))
    cube = [residual(q) for q in quarters]
    half = np.mean([np.sum(cube[i] * cube[j]) for i in (0, 1) for j in (2, 3)])
    return float(np.sum(a * b)), float(half)


class CommonSeedLoss:
    """The debiased loss of a latent (mean over lightings), rendered with one fixed pair of seeds
    per lighting: every latent sees the same noise draws (common random numbers), so two nearby
    latents differ by their parameters, not by their noise.

    ``fit`` is the fit's state and ``seeds[k]`` the seeds lighting k renders with, taken from the
    fit's :class:`~.seeds.SeedPlan` by use: two (``line_search``, ``polish_check``,
    ``final_check``) for a call and :meth:`squared`, four (``acceptance``) for :meth:`quartered`;
    every call renders two ``spp // 2`` renders per lighting at ``resolution`` (0: the recipe's).
    :meth:`squared` is the mean over lightings of the debiased *squared* distance (unclamped: an
    unbiased estimate of the noise-free squared distance, so that the difference of two latents'
    is unbiased too); a call is the mean of the per-lighting distances.
    """

    def __init__(self, fit: FitState, seeds: Sequence[Sequence[int]], spp: int, resolution: int = 0) -> None:
        if len(seeds) != len(fit.names):
            raise ManifoldError(
                f"a common-seed loss needs one seed tuple per lighting ({len(fit.names)}), got {len(seeds)}"
            )
        self.fit, self.spp = fit, spp
        self.lighting_seeds = tuple(tuple(int(s) for s in per_lighting) for per_lighting in seeds)
        self.size = fit.size_at(resolution)
        self._cbrt_targets = fit.cbrt_targets(*self.size)

    @property
    def batched(self) -> bool:
        """Whether this loss renders a lighting's renders in one call: with the recipe's
        ``batched``, at the recipe's own resolution (the polish check's and the acceptance test's
        renders; the line search's and the polish's at 64 px stay a call each: a batched scene
        more in the process would slow every other render, :attr:`~.recipes.InverseRecipe.batched`)."""
        return self.fit.recipe.batched and self.size == self.fit.size

    def seeds(self) -> list[int]:
        """Every seed this loss renders with, lighting by lighting (batched: each lighting's first,
        its one call holding all of the lighting's renders)."""
        if self.batched:
            return [per_lighting[0] for per_lighting in self.lighting_seeds]
        return [s for per_lighting in self.lighting_seeds for s in per_lighting]

    def _renders(self, k: int, light: str, latent: Mapping[str, float], count: int) -> list[np.ndarray]:
        """``count`` (2 or 4) independent renders of ``latent`` under lighting ``k``, of
        ``spp // count`` samples each (RGB): a call per seed, or batched one call of the scene of
        :data:`BATCH_COPIES` copies with the lighting's first seed, each copy ``spp // 4`` samples;
        two renders are then the means of copies 0, 1 and of copies 2, 3."""
        fit = self.fit
        seeds = self.lighting_seeds[k]
        if len(seeds) != count:
            raise ManifoldError(f"this loss renders {count} seeds per lighting, got {len(seeds)} for lighting {k}")
        if self.batched:
            scene, params = fit.scene(light, self.size, copies=BATCH_COPIES)
            set_latents(fit.mi, params, latent)
            image = np.asarray(fit.mi.render(scene, params, spp=max(1, self.spp // 4), seed=seeds[0]))[..., :3]
            quarters = split_copies(image, BATCH_COPIES, self.size[1])
            return quarters if count == 4 else [0.5 * (quarters[0] + quarters[1]), 0.5 * (quarters[2] + quarters[3])]
        scene, params = fit.scene(light, self.size)
        set_latents(fit.mi, params, latent)
        spp = max(1, self.spp // count)
        return [np.asarray(fit.mi.render(scene, params, spp=spp, seed=seed))[..., :3] for seed in seeds]

    def _products(self, latent: Mapping[str, float]) -> list[float]:
        """Per lighting, ``sum (cbrt(a) - t) (cbrt(b) - t)`` of the two renders of ``latent``."""
        products = []
        for k, light in enumerate(self.fit.names):
            a, b = (_residual(image, self._cbrt_targets[light]) for image in self._renders(k, light, latent, 2))
            products.append(float(np.sum(a * b)))
        return products

    def squared(self, latent: Mapping[str, float]) -> float:
        return float(np.mean(self._products(latent)))

    def quartered(self, latent: Mapping[str, float]) -> tuple[float, float]:
        """``(D(n), D(n/2))``: the mean over lightings of the debiased squared distance from two
        halves of ``n = spp // 2`` samples, and from renders of ``n / 2``, all from the same four
        independent renders of ``spp // 4`` per lighting (the lighting's four seeds, quarters 0, 1
        one half and 2, 3 the other: :meth:`~.seeds.SeedPlan.acceptance`): the halves are the means of two quarters each, and D(n/2) the mean of the
        four products of a quarter of one half with a quarter of the other.

        The cube root of a noisy pixel is below the cube root of its mean (Jensen), by more for a
        noisier material and by less at more samples, so D depends on n; D(n) - D(n/2) says how
        much (:func:`~translucency.manifold.inverse.acceptance.acceptance` corrects with it).
        """
        full, half = [], []
        for k, light in enumerate(self.fit.names):
            d_n, d_half = quartered_distances(self._renders(k, light, latent, 4), self._cbrt_targets[light])
            full.append(d_n)
            half.append(d_half)
        return float(np.mean(full)), float(np.mean(half))

    def __call__(self, latent: Mapping[str, float]) -> float:
        # the debiased distance (InverseLevel.debiased): a material's own noise would otherwise
        # favour the latent that renders with less of it (debiased_norm's clamp, per lighting)
        return float(np.mean([math.sqrt(max(p, 0.0)) for p in self._products(latent)]))


@dataclass(frozen=True)
class CompassResult:
    """Where a compass search ended: its latent and loss, the kept moves, the losses rendered."""

    latent: dict[str, float]
    loss: float
    moves: list[dict[str, Any]] = field(default_factory=list)
    evaluations: int = 0


def compass_search(
    loss: Callable[[dict[str, float]], float],
    latent: Mapping[str, float],
    value: float,
    *,
    steps: Sequence[float],
    free: Sequence[str],
    first: Mapping[str, float] | None = None,
    max_evaluations: int = 16,
    min_improvement: float = 0.002,
) -> CompassResult:
    """A compass search from ``latent`` (whose loss is ``value``): for each step size in turn
    (largest first), each free latent moves by +/- the step (``first[name]``'s sign first, else
    +), a move is kept when it lowers the loss by more than ``min_improvement`` (relative) and
    repeated while it keeps doing so; a sweep without a kept move gives way to the next step size.
    At most ``max_evaluations`` losses are rendered (:attr:`InverseRecipe.polish`)."""
    latent = dict(latent)
    moves: list[dict[str, Any]] = []
    evaluations = 0
    for step in steps:
        moved_this_sweep = True
        while moved_this_sweep and evaluations < max_evaluations:
            moved_this_sweep = False
            for name in free:
                sign0 = 1.0 if first is None else first[name]
                for sign in (sign0, -sign0):
                    moved = False
                    while evaluations < max_evaluations:  # repeat a kept move while it helps
                        trial = {**latent, name: latent[name] + sign * float(step)}
                        trial_value = loss(trial)
                        evaluations += 1
                        if not trial_value < value * (1.0 - min_improvement):
                            break
                        moves.append({"parameter": name, "step": sign * float(step), "loss": trial_value})
                        latent, value, moved = trial, trial_value, True
                    if moved:
                        moved_this_sweep = True
                        break  # it went one way: the other cannot be better as well
    return CompassResult(latent, value, moves, evaluations)


def line_search(
    fit: FitState, start: Mapping[str, float], end: Mapping[str, float], loss: CommonSeedLoss
) -> tuple[dict[str, float], list[float], int]:
    """The latents at ``recipe.search``'s steps from ``start`` towards ``end``: the best one, every
    step's loss and the index of the best."""
    trials = [
        {name: start[name] + float(step) * (end[name] - start[name]) for name in PARAMETERS}
        for step in fit.recipe.search
    ]
    losses = [loss(trial) for trial in trials]
    fit.used.extend(loss.seeds())
    best = int(np.argmin(losses))
    return trials[best], losses, best


def polish(
    fit: FitState,
    searched: dict[str, float],
    value: float,
    start: Mapping[str, float],
    end: Mapping[str, float],
    loss: CommonSeedLoss,
) -> tuple[dict[str, float], dict[str, Any]]:
    """``recipe.polish``'s compass search from the line search's latent, and its held-out check
    (``polish_check``): the latent to keep and what happened (moves, evaluations, check, kept)."""
    recipe = fit.recipe
    # Try first the way the iterates went (their end against the start), then the other.
    first = {name: 1.0 if end[name] >= start[name] else -1.0 for name in fit.free}
    result = compass_search(
        loss,
        searched,
        value,
        steps=recipe.polish,
        free=fit.free,
        first=first,
        max_evaluations=recipe.polish_evaluations,
        min_improvement=recipe.min_improvement,
    )
    check = None
    if result.moves and recipe.polish_check:
        check_spp = recipe.polish_check_spp or recipe.search_spp
        seeds = [fit.seed_plan.polish_check(k) for k in range(len(fit.names))]
        held_out = CommonSeedLoss(fit, seeds, spp=check_spp, resolution=recipe.polish_check_resolution)
        check = [held_out(searched), held_out(result.latent)]
        fit.used.extend(held_out.seeds())
    kept = bool(result.moves) and (check is None or check[1] < check[0])
    report = {
        "polish_moves": result.moves,
        "polish_evaluations": result.evaluations,
        "loss": result.loss if kept else value,
        "polish_check": check,
        "polish_kept": kept,
    }
    return (result.latent if kept else searched), report


def final_check(
    fit: FitState, start: Mapping[str, float], result: dict[str, float]
) -> tuple[dict[str, float], dict[str, Any]]:
    """``recipe.final_check``: the result against the start on two fresh renders per lighting
    (seeds no other render of the fit used); the latent to return (the start unless the result's
    debiased loss is lower) and what the check saw (``start_loss``, ``result_loss``, ``kept``:
    whether the result stayed, ``result``: its latent)."""
    report: dict[str, Any] = {"start_loss": None, "result_loss": None, "kept": True, "result": dict(result)}
    if all(result[name] == start[name] for name in PARAMETERS):
        return result, report  # nothing to check: the fit returned its start
    seeds = [fit.seed_plan.final_check(k) for k in range(len(fit.names))]
    held_out = CommonSeedLoss(fit, seeds, spp=fit.recipe.final_check_spp)
    report.update(start_loss=held_out(start), result_loss=held_out(result))
    fit.used.extend(held_out.seeds())
    report["kept"] = bool(report["result_loss"] < report["start_loss"])
    return (result if report["kept"] else dict(start)), report
