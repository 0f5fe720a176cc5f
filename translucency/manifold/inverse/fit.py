"""Eq. 4 by differentiable rendering: :class:`InverseRenderer`, an estimator in scikit-learn's shape.

``min_pi  mean_lightings  d(i_target, Render(pi))`` with ``d`` the cubic root distance, gradients
from ``prbvolpath`` (:mod:`.scenes`) and Adam (:class:`mitsuba.ad.Adam`) on the latents of
:mod:`.latents`, then the recipe's line search and compass polish (:mod:`.search`).
"""

from __future__ import annotations

import math
import os
import time
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ...errors import ManifoldError
from ...stimuli.material_renderer import check_scene_options
from ...stimuli.materials import PARAMETERS, Material
from ...stimuli.render import clear_loaded_scenes
from ...stimuli.scene import DEFAULT_DISTRIBUTION, TRAVERSAL_KEYS
from .latents import latent_from_material, material_from_latent, parameter_from_latent
from .recipes import DEFAULT_RECIPE, InverseLevel, InverseRecipe, get_recipe
from .scenes import CBRT_OFFSET, require_ad_variant
from .acceptance import acceptance
from .search import CommonSeedLoss, final_check, line_search, polish
from .seeds import AdamSeeds, SeedPlan
from .state import FitState

__all__ = ["InverseRenderer", "FitState"]


def _learning_rate(level: InverseLevel, it: int) -> float | None:
    """The step's learning rate on a geometric schedule from ``lr`` to ``lr_final`` (None: constant)."""
    if level.lr_final > 0 and level.iterations > 1:
        return level.lr * (level.lr_final / level.lr) ** (it / (level.iterations - 1))
    return None


def one_sided_product(diff: Any, diff_b: Any) -> Any:
    """``sum(diff * diff_b)`` (a Dr.Jit scalar) whose gradient is ``2 sum(diff_b * d diff)``: the
    debiased loss of :attr:`~.recipes.InverseLevel.one_sided`, differentiated through ``diff``'s
    render only (``diff_b``'s was rendered without an adjoint pass). With the two halves independent
    and alike, its expectation is the gradient of ``sum(diff * diff_b)`` through both."""
    import drjit as dr

    return dr.sum((2.0 * diff - dr.detach(diff)) * diff_b, axis=None)


def step_renders(mi: Any, scene: Any, params: Any, level: InverseLevel, renders: tuple[AdamSeeds, ...]) -> list[Any]:
    """One lighting's renders at one Adam step (``renders``: :meth:`~.seeds.SeedPlan.adam`'s seeds
    of the step and lighting): one render, or on a debiased level its two halves (on a one-sided
    level the second without an adjoint pass, the first with all of ``spp_grad``)."""
    import drjit as dr

    spp_grad = level.spp_grad or level.spp
    seed, seed_grad = renders[0]
    if not level.debiased:
        return [mi.render(scene, params, spp=level.spp, spp_grad=spp_grad, seed=seed, seed_grad=seed_grad)]
    (seed_b, seed_grad_b), half = renders[1], level.spp // 2
    if level.one_sided:
        img = mi.render(scene, params, spp=half, spp_grad=spp_grad, seed=seed, seed_grad=seed_grad)
        with dr.suspend_grad():
            return [img, mi.render(scene, params, spp=half, seed=seed_b)]
    half_grad = max(1, spp_grad // 2)
    return [
        mi.render(scene, params, spp=half, spp_grad=half_grad, seed=s, seed_grad=g)
        for s, g in ((seed, seed_grad), (seed_b, seed_grad_b))
    ]


def step_loss(level: InverseLevel, images: Sequence[Any], cbrt_target: Any) -> Any:
    """One lighting's differentiable loss from :func:`step_renders`' images (a Dr.Jit scalar): the
    cubic root distance of a render, or on a debiased level the product of the two halves'
    residuals (:func:`one_sided_product` on a one-sided level)."""
    import drjit as dr

    # The cubic root distance again, in Dr.Jit for its gradient: metrics.get("cubic_root")
    # is numpy (no gradient, and no offset to keep d cbrt/dx finite at black pixels).
    diffs = [dr.cbrt(dr.maximum(img, 0.0) + CBRT_OFFSET) - cbrt_target for img in images]
    if level.one_sided:
        return one_sided_product(*diffs)
    if level.debiased:
        return dr.sum(diffs[0] * diffs[1], axis=None)  # squared distance, noise-free in expectation
    return dr.sqrt(dr.sum(dr.square(diffs[0]), axis=None))


def _lighting_loss(
    fit: FitState,
    level: InverseLevel,
    light: str,
    values: Mapping[str, Any],
    cbrt_target: Any,
    renders: tuple[AdamSeeds, ...],
) -> Any:
    """One lighting's differentiable loss at one step: its scene at ``values``, then
    :func:`step_renders` and :func:`step_loss`."""
    scene, params = fit.scene(light, fit.size_at(level.resolution))
    for name, value in values.items():
        params[TRAVERSAL_KEYS[name]] = value
    params.update()
    for pair in renders[: 2 if level.debiased else 1]:
        fit.used.extend(pair)
    return step_loss(level, step_renders(fit.mi, scene, params, level, renders), cbrt_target)


def run_level(fit: FitState, li: int, level: InverseLevel, latent: dict[str, float]) -> dict[str, float]:
    """Adam steps of one level from ``latent``: the latent it ends at (its averaged iterates').
    Appends the level's losses to ``fit.level_histories`` and each step's free latents to ``fit.path``."""
    import drjit as dr

    mi, names = fit.mi, fit.names
    history: list[float] = []
    fit.level_histories.append(history)
    if not level.iterations:
        return latent
    targets = {light: mi.TensorXf(value) for light, value in fit.cbrt_targets(*fit.size_at(level.resolution)).items()}
    opt = mi.ad.Adam(lr=level.lr)
    for name in fit.free:
        opt[name] = mi.Float(latent[name])
    n_average = int(math.floor(level.average * level.iterations))
    averaged: list[dict[str, float]] = []
    for it in range(level.iterations):
        lr = _learning_rate(level, it)
        if lr is not None:
            opt.set_learning_rate(lr)
        values = {
            name: (
                parameter_from_latent(name, opt[name], dr)
                if name in fit.free
                else dr.opaque(mi.Float, parameter_from_latent(name, latent[name]))
            )
            for name in PARAMETERS
        }
        loss = None
        for k, light in enumerate(names):
            term = _lighting_loss(fit, level, light, values, targets[light], fit.seed_plan.adam(li, it, k))
            loss = term if loss is None else loss + term
        loss = loss / len(names)
        dr.backward(loss)
        opt.step()
        value = float(loss.array[0])
        history.append(math.sqrt(max(value, 0.0)) if level.debiased else value)  # on the distance's scale
        current = {name: float(opt[name].array[0]) for name in fit.free}
        fit.path.append(current)
        if it >= level.iterations - n_average:
            averaged.append(current)
    latent = dict(latent)
    for name in fit.free:
        latent[name] = float(np.mean([a[name] for a in averaged])) if averaged else float(opt[name].array[0])
    return latent


class InverseRenderer:
    """Eq. 4 by differentiable rendering: fit parameters to target images, one per lighting.

    Parameters
    ----------
    geometry : Geometry
        The object of the stimulus set (``translucency.stimuli.geometry.load_geometry``).
    recipe : str or InverseRecipe, default=DEFAULT_RECIPE ("verified")
    variant : str, optional
        A differentiable Mitsuba variant (default ``llvm_ad_rgb``).
    distribution : {"beckmann", "ggx"}, default=DEFAULT_DISTRIBUTION
        Microfacet distribution the targets were rendered with (the stimulus set's).
    medium_scale : float, default=1.0
        Factor on sigma_t the targets were rendered with (a thickness-matched set's ``scale``);
        the recovered sigma_t is the material's, before the factor, as in materials.csv.
    envmap : path, optional
        The lat-long fill map the targets were rendered with (the stimulus set's ``--envmap``);
        None: the procedural sky.

    Attributes
    ----------
    material_ : Material
        The recovered parameters.
    start_material_ : Material
        The start the fit was given.
    seed_ : int
        The fit's base seed.
    loss_history_ : list of float
        The surrogate loss (noisy: each step's own render) of every step, all levels in order.
    level_histories_ : list of list of float
        The same, per level.
    path_ : list of Material
        The iterate after every step (before any averaging).
    iterations_ : int
    seconds_ : float
    search_ : dict or None
        The line search's steps, losses and chosen step, and the polish's moves, evaluations,
        held-out check and whether it was kept (None: the recipe has no search).
    final_check_ : dict or None
        The recipe's final check (None: the recipe has none): ``start_loss`` and ``result_loss``
        (None where the result was the start), ``kept`` (False: the start was returned) and
        ``result`` (the Material before the check).
    acceptance_ : dict or None
        The recipe's acceptance test (None: the recipe has none): ``differences`` (one per
        replicate rendered: result minus start, debiased squared distances), ``statistic``,
        ``p_value``, ``alpha``, ``accepted``, ``stopped_early``, ``replicates``,
        ``mean_difference`` (:class:`~translucency.analysis.figure3.AcceptanceDecision`'s fields),
        ``returned`` (``optimizer`` or ``start``) and ``result`` (the Material it tested).
    phase_seconds_ : dict of str to float
        Wall seconds of each part of the fit (``setup``, ``level 0`` ..., ``search and polish``,
        ``final check``, ``acceptance``), for the benchmarks' accounts of where the time goes.
    seeds_ : list of int
        Every seed the fit rendered with, all in its :class:`~.seeds.SeedPlan` (``SeedPlan.draw(seed_, recipe, len(targets)).all()``).

    Examples
    --------
    ``InverseRenderer(geometry).fit({"side": img}, Material(0.1, 10, 0.9, 0), seed=1).material_``
    (needs Mitsuba with LLVM; see tests/manifold/test_inverse.py).
    """

    def __init__(
        self,
        geometry: Any,
        *,
        recipe: str | InverseRecipe = DEFAULT_RECIPE,
        variant: str | None = None,
        distribution: str = DEFAULT_DISTRIBUTION,
        medium_scale: float = 1.0,
        envmap: str | os.PathLike | None = None,
    ) -> None:
        self.geometry = geometry
        self.recipe = recipe
        self.variant = variant
        self.distribution = distribution
        self.medium_scale = medium_scale
        self.envmap = envmap

    def fit(
        self,
        targets: Mapping[str, np.ndarray],
        start: Material,
        *,
        seed: int = 0,
        free: Sequence[str] = PARAMETERS,
        before_acceptance: Callable[[Material], Any] | None = None,
    ) -> "InverseRenderer":
        """Optimise the parameters from ``start`` so that renders match ``targets``.

        Parameters
        ----------
        targets : mapping lighting -> H x W x 3 linear image
        start : Material
            Where the fit starts (the Eq. 5 parameters).
        seed : int, default=0
            Base seed of the renders (each render's seed is hashed from it: :class:`~.seeds.SeedPlan`).
        free : sequence of str
            Parameters to optimise; the others stay at the start's values.
        before_acceptance : callable, optional
            Called with the result that the recipe's acceptance test is about to test (the
            optimiser's own), before the test renders anything (``invert_at`` starts that result's
            evaluation there, in its render pool). Not called without a test.
        """
        t0 = time.perf_counter()
        # The render module's kept scenes (render_image's, e.g. a recovery's target renders) would
        # stay loaded through the fit and slow all of it: a fit after an evaluation's render took
        # 26.9 s instead of 22.5 (benchmarks/fit_beside_scenes.py, docs/inverse-rendering.md section 15).
        clear_loaded_scenes()
        state = self.fit_state(targets, start, seed, free)
        start_latent = latent_from_material(start)
        latent = start_latent
        phases: dict[str, float] = {}

        def clock(name: str, since: float) -> float:
            phases[name] = phases.get(name, 0.0) + time.perf_counter() - since
            return time.perf_counter()

        tick = clock("setup", t0)
        for li, level in enumerate(state.recipe.levels):
            latent = run_level(state, li, level, latent)
            tick = clock(f"level {li}", tick)
        self.search_ = None
        if state.recipe.search:
            latent, self.search_ = self._search(state, start_latent, latent)
            tick = clock("search and polish", tick)
        self.final_check_ = None
        if state.recipe.final_check:
            latent, self.final_check_ = final_check(state, start_latent, latent)
            self.final_check_["result"] = material_from_latent(self.final_check_["result"])
            tick = clock("final check", tick)
        self.acceptance_ = None
        if state.recipe.accept is not None:
            if before_acceptance is not None:
                before_acceptance(material_from_latent(latent))
            latent, self.acceptance_ = acceptance(state, start_latent, latent)
            self.acceptance_["result"] = material_from_latent(self.acceptance_["result"])
            tick = clock("acceptance", tick)
        self.phase_seconds_ = {name: round(value, 3) for name, value in phases.items()}
        history = [value for level_history in state.level_histories for value in level_history]
        self.material_ = material_from_latent(latent)
        self.start_material_ = start
        self.seed_ = int(seed)
        self.loss_history_ = history
        self.level_histories_ = state.level_histories
        self.path_ = [material_from_latent({**latent, **p}) for p in state.path]
        self.iterations_ = len(history)
        self.seeds_ = state.used
        self.seconds_ = time.perf_counter() - t0
        return self

    def fit_state(self, targets: Mapping[str, np.ndarray], start: Material, seed: int, free: Sequence[str]) -> FitState:
        """The checked inputs of a fit, as one :class:`FitState` (what :meth:`fit` runs on; the
        acceptance test's A/A checks and ``benchmarks/invert_jensen.py`` render with it directly).

        Raises
        ------
        ManifoldError
            No targets, targets of different sizes, unknown free parameters, or no differentiable
            Mitsuba variant.
        """
        recipe = get_recipe(self.recipe)
        distribution, medium_scale = check_scene_options(self.distribution, self.medium_scale)
        if not targets:
            raise ManifoldError("inverse rendering needs at least one target image")
        unknown = [p for p in free if p not in PARAMETERS]
        if unknown or not free:
            raise ManifoldError(f"free parameters {list(free)} must be a non-empty subset of {', '.join(PARAMETERS)}")
        mi = require_ad_variant(self.variant)
        shapes = {np.asarray(t).shape[:2] for t in targets.values()}
        if len(shapes) != 1:
            raise ManifoldError(f"target images differ in size: {sorted(shapes)}")
        th, tw = shapes.pop()
        factor = min(1.0, recipe.resolution / max(th, tw))
        size = (max(4, round(th * factor)), max(4, round(tw * factor)))
        return FitState(
            mi=mi,
            recipe=recipe,
            geometry=self.geometry,
            scene_options={
                "distribution": distribution,
                "medium_scale": medium_scale,
                # a map only where the targets had one: the procedural sky's scenes are asked for as before
                **({"envmap": self.envmap} if self.envmap is not None else {}),
            },
            targets=targets,
            size=size,
            seed_plan=SeedPlan.draw(seed, recipe, len(targets)),
            free=tuple(free),
            start=start,
        )

    @staticmethod
    def _search(
        state: FitState, start: dict[str, float], end: dict[str, float]
    ) -> tuple[dict[str, float], dict[str, Any]]:
        """The line search from ``start`` towards ``end`` and the polish from its best step."""
        seeds = [state.seed_plan.line_search(k) for k in range(len(state.names))]
        loss = CommonSeedLoss(state, seeds, spp=state.recipe.search_spp, resolution=state.recipe.search_resolution)
        searched, losses, best = line_search(state, start, end, loss)
        latent, polished = polish(state, searched, losses[best], start, end, loss)
        report = {
            "steps": [float(s) for s in state.recipe.search],
            "losses": losses,
            "chosen": float(state.recipe.search[best]),
            **polished,
        }
        return latent, report
