"""Inverse rendering (the paper's Eq. 4): from a target image per lighting back to the four parameters.

``min_pi  mean_lightings  d(i_target, Render(pi))`` with ``d`` the cubic root distance, gradients
from Mitsuba 3's ``prbvolpath`` (DESIGN.md: ``volpath`` under AD gives a sigma_t gradient about 7x
too small and is 30x slower) and Adam (:class:`mitsuba.ad.Adam`).

Bounds by reparameterisation. Adam moves each latent by about ``lr`` per step whatever the gradient's
scale (DESIGN.md), so every latent is an unbounded number mapped into its range by a sigmoid:

* roughness = 0.01 + 0.59 s(z), albedo = s(z), g = 0.99 (2 s(z) - 1);
* sigma_t = exp(ln 0.01 + ln(10^6) s(z)): a sigmoid in *log* space over the whole 0.01 .. 10000
  range. Its slope at the centre is ln(10^6) / 4 = 3.45 log units per latent unit, so 100 steps of
  0.025 can move sigma_t by a factor of up to e^8.6 (about 5000), where a plain log(sigma_t) latent
  would move only e^2.5 = 12.

The differentiable loss is the cubic root distance written in Dr.Jit (the metrics module's numpy
version has no gradient) with a small offset inside the cube root, ``cbrt(x + 1e-4)``, because the
cube root's derivative is infinite at 0 (black pixels). Reported errors use
``translucency.metrics.get("cubic_root")`` on a fresh forward render, never this surrogate.

Recipes (:data:`RECIPES`):

* ``paper``: the paper's Section 4.3, lr 0.025, 100 iterations at 128 x 128 from the Eq. 5 start;
  the paper gives no sample count: we use 16 spp (primal) and 16 spp (adjoint). Nothing else.
* ``plain`` (called ``default`` until 2026-12-17): one
  level at the full 128 px (coarse levels optimise another loss), all lightings every step, a
  32-spp primal and a 4-spp adjoint (a primal sample costs about a tenth of an adjoint one, and
  the gradient's noise comes mostly from the primal residual ``cbrt(render) - cbrt(target)``),
  14 Adam steps from the Eq. 5 start with the learning rate falling geometrically from 0.1 to
  0.01, no early stopping (it stopped on noise), and the mean of the last half of the iterates as
  the result (Polyak-Ruppert averaging: the iterates of a noisy gradient jitter around the optimum).
* ``debiased`` (the default until 2026-12-18): the plain schedule on a debiased
  loss (``InverseLevel.debiased``: two independent half renders, the product of their residuals,
  whose expectation has no term for the render's own noise, which the plain loss rewards
  reducing), then a debiased line search (``InverseRecipe.search``) from the start towards the
  averaged end at steps 0, 0.5, 1, 1.5 (step 0 returns the start: the search found nothing better).
  On the 12-point benchmark it ended below the plain recipe at every point (docs/inverse-rendering.md).
* ``polished``, the toolkit's default (:data:`DEFAULT_RECIPE`): 8 of those debiased steps, the
  line search and then a compass search (``InverseRecipe.polish``) on its common-seed loss, one
  latent at a time, with a held-out check, all at 32 spp: on the same 12 points a lower mean error
  than ``debiased`` (far lower where Eq. 5 is far off), at about its cost (docs/inverse-rendering.md,
  section 6).

Seeds. Every render of a fit has its own seed, hashed from the renderer's ``seed``, the level, the
step and the lighting (primal and adjoint apart); :func:`evaluation_seed` gives the seed of the
final evaluation renders, and a fit never uses it (:func:`fit_seeds` lists the fit's seeds; a hash
that lands on an evaluation seed is re-drawn), so an evaluation is a fresh render.
"""
from __future__ import annotations

import hashlib
import math
import time
from dataclasses import dataclass, replace
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import ManifoldError, RenderError
from ..metrics.debias import cube_root_transform, debiased_norm
from ..stimuli.materials import BOUNDS, PARAMETERS, Material
from ..stimuli.scene import DEFAULT_DISTRIBUTION

__all__ = [
    "InverseLevel",
    "InverseRecipe",
    "RECIPES",
    "DEFAULT_RECIPE",
    "evaluate_error_debiased",
    "get_recipe",
    "InverseRenderer",
    "latent_from_material",
    "material_from_latent",
    "resize_image",
    "require_ad_variant",
    "evaluate_error",
    "evaluation_seed",
    "evaluation_seeds",
    "fit_seeds",
    "check_scene_options",
    "inverse_scene_dict",
]

_LOG_SIGMA = (math.log(BOUNDS["sigma_t"][0]), math.log(BOUNDS["sigma_t"][1]))
_ROUGH = BOUNDS["roughness"]
_G_MAX = 0.99
_CBRT_OFFSET = 1e-4
_EPS = 1e-6


@dataclass(frozen=True)
class InverseLevel:
    """One stage of an inverse-rendering recipe.

    Parameters
    ----------
    scale : float
        Image size as a fraction of the recipe's final resolution (0 < scale <= 1).
    iterations : int
        Adam steps at most.
    spp : int
        Samples per pixel of the primal render, whose residual ``cbrt(render) - cbrt(target)``
        drives the gradient. Noise biases it: the mean cube root of a noisy pixel is below the
        cube root of its mean (Jensen), so a noisy primal pulls the fit towards brighter materials
        (measured: at 8 spp on a 32 x 32 sphere a darker wrong albedo scores better than the true
        one). Keep it well above ``spp_grad``.
    lr : float
        Adam learning rate (latent units per step, roughly).
    lightings_per_step : int, default=0
        Lightings rendered per step, taken in turn (0: all). Fewer per step make a stochastic but
        unbiased estimate of the mean-over-lightings gradient at a fraction of the cost; at these
        sizes a step's cost is dominated by tracing the integrator in Python, not by pixels.
    spp_grad : int, default=0
        Samples per pixel of the adjoint (gradient) pass, with its own seed; 0: ``spp``.
    lr_final : float, default=0.0
        Learning rate of the last step, reached geometrically from ``lr`` (0: constant ``lr``).
    average : float, default=0.0
        Fraction of the level's last iterates whose mean (in latent space) ends the level
        (0: the last iterate). With a noisy gradient the iterates jitter around the optimum; their
        mean is closer to it than any one of them.
    debiased : bool, default=False
        Render the primal as two independent halves (``spp // 2`` and ``spp_grad // 2`` samples
        each, so a step costs what it did) and minimise the sum over pixels of the product of
        their cube-root residuals, ``sum (cbrt(a) - t) (cbrt(b) - t)``. With independent noise its
        expectation is the noise-free squared distance plus the target's own noise (the same for
        every material), whereas the squared residual of one render adds that render's noise
        variance, which differs between materials: the plain loss is pulled towards materials that
        render with less noise (measured on a 16-px sphere: a clear sphere scored 1.23 against the
        true milky material's 2.02 at 64 spp). The reported loss is the square root of the
        estimate (0 where it is negative).
    """

    scale: float
    iterations: int
    spp: int
    lr: float
    lightings_per_step: int = 0
    spp_grad: int = 0
    lr_final: float = 0.0
    average: float = 0.0
    debiased: bool = False

    def __post_init__(self) -> None:
        if self.debiased and self.spp < 2:
            raise ManifoldError(f"a debiased level renders two halves: spp={self.spp} must be at least 2")
        if not (0 < self.scale <= 1):
            raise ManifoldError(f"level scale={self.scale} must be in (0, 1]")
        if not (0.0 <= self.average < 1.0) or self.lr_final < 0:
            raise ManifoldError(f"level average={self.average} must be in [0, 1) and lr_final={self.lr_final} >= 0")
        if self.iterations < 0 or self.spp < 1 or not self.lr > 0 or self.lightings_per_step < 0 or self.spp_grad < 0:
            raise ManifoldError(
                f"level iterations={self.iterations}, spp={self.spp}, lr={self.lr}, "
                f"lightings_per_step={self.lightings_per_step}: need >= 0, >= 1, > 0, >= 0"
            )


@dataclass(frozen=True)
class InverseRecipe:
    """How to run Eq. 4.

    Parameters
    ----------
    name : str
    levels : tuple of InverseLevel
        Run in order, each continuing from the previous parameters.
    resolution : int, default=128
        Final inverse-rendering size (longest side); the target is box-downsampled to it when larger.
    start : {"eq5", "best"}
        ``eq5``: the Eq. 5 parameter blend; ``best``: whichever of Eq. 5 and the nearest samples has
        the lowest cubic root error against the target.
    patience : int, default=0
        Stop a level after this many cycles over the lightings (steps, when every step renders all
        of them) without a relative improvement of ``min_improvement`` of the smoothed loss
        (0: never stop early).
    min_improvement : float, default=0.002
    smoothing : float, default=0.7
        Weight of the previous value in the exponential moving average of the loss.
    max_depth : int, default=-1
        prbvolpath depth (-1 unbounded, Russian roulette; DESIGN.md: its default 6 darkens dense media).
    min_size : int, default=32
        Smallest side of a coarse level in pixels (levels are never smaller, nor larger than the final size).
    search : tuple of float, default=()
        A line search after the last level: the debiased losses (:class:`InverseLevel`'s
        ``debiased``) at ``start + t (end - start)`` (latent space) for each t listed, rendered at
        the final size as two renders of ``search_spp // 2`` samples per lighting whose seeds are
        shared by every t (common random numbers, so that the comparison sees the parameters'
        difference rather than noise draws), and the lowest wins. Its seeds are
        fit seeds (:func:`fit_seeds`), never an evaluation's. ``(0.0, ...)`` lets the optimiser
        return its start where it found nothing better; t > 1 goes further than the iterates did.
        () : no search.
    search_spp : int, default=64
    polish : tuple of float, default=()
        Step sizes (latent units, largest first) of a compass search after the line search, on
        the same debiased loss with the line search's seeds (common random numbers): from the
        best point so far, each free latent in turn moves by +/- the step (the direction the
        iterates moved first), a move is kept when it lowers the loss by more than
        ``min_improvement`` (relative) and repeated while it keeps doing so; a step size with no
        kept move gives way to the next. Derivative-free on purpose: where Eq. 5 is already good
        the loss is flat within the noise of a step's gradient, so Adam's iterates wander and the
        line search returns the start, while the difference of two common-seed renders still
        resolves the slope (docs/inverse-rendering.md, section 6). Needs ``search``.
        () : no polish.
    polish_evaluations : int, default=16
        Losses the polish may render at most (each: two ``search_spp // 2`` renders per lighting).
    polish_check : bool, default=False
        Render the polished point and the line search's point once more, with two more fit seeds
        per lighting that neither the search nor the polish used, and keep the polish only where it
        is lower there too. The polish keeps the lowest of many common-seed losses, so part of what
        it gains is that seed's noise, fitted (measured at the points where Eq. 5 is good: about
        half); a held-out pair of renders catches most moves that only fitted noise.
    keep_start : bool, default=False
        Return the start (or the Eq. 5 parameters) instead of the optimum when a render of it with
        a selection seed is closer to the target (:func:`translucency.manifold.grid.invert_at`
        checks; for the editor, which wants the best parameters it can get). The optimiser's own
        result is still evaluated and reported (``optimizer_error``), and ``returned`` says which
        parameters came back.
    """

    name: str
    levels: tuple[InverseLevel, ...]
    resolution: int = 128
    start: str = "eq5"
    patience: int = 0
    min_improvement: float = 0.002
    smoothing: float = 0.7
    max_depth: int = -1
    keep_start: bool = False
    min_size: int = 32
    search: tuple[float, ...] = ()
    search_spp: int = 64
    polish: tuple[float, ...] = ()
    polish_evaluations: int = 16
    polish_check: bool = False

    def __post_init__(self) -> None:
        if not self.levels:
            raise ManifoldError("an inverse-rendering recipe needs at least one level")
        if any(not (math.isfinite(float(x)) and float(x) >= 0) for x in self.search) or self.search_spp < 1:
            raise ManifoldError(f"recipe search={self.search!r} needs finite steps >= 0 and search_spp >= 1")
        if any(not (math.isfinite(float(x)) and float(x) > 0) for x in self.polish) or self.polish_evaluations < 0:
            raise ManifoldError(f"recipe polish={self.polish!r} needs finite steps > 0 and "
                                f"polish_evaluations={self.polish_evaluations} >= 0")
        if self.polish_check and not self.polish:
            raise ManifoldError("recipe polish_check checks a polish: give polish steps too")
        if self.polish and not self.search:
            raise ManifoldError("recipe polish renders with the line search's seeds: it needs a search (e.g. search=(0.0, 1.0))")
        if self.start not in ("eq5", "best"):
            raise ManifoldError(f"recipe start={self.start!r} must be 'eq5' or 'best'")
        if self.resolution < 4:
            raise ManifoldError(f"recipe resolution={self.resolution} must be at least 4")

    @property
    def iterations(self) -> int:
        return sum(level.iterations for level in self.levels)


RECIPES: dict[str, InverseRecipe] = {
    "paper": InverseRecipe("paper", (InverseLevel(1.0, 100, 16, 0.025),), resolution=128, start="eq5"),
    # 14 steps on the plain cubic root loss (named "default" until the debiased recipe, which beat
    # it at every one of 12 benchmark points, replaced it as the default; docs/inverse-rendering.md).
    "plain": InverseRecipe(
        "plain",
        (InverseLevel(1.0, 14, 32, 0.1, spp_grad=4, lr_final=0.01, average=0.5),),
        resolution=128, start="eq5",
    ),
    # The plain recipe's schedule on the debiased loss (two 16-spp halves, 2-spp adjoints each: the
    # same samples per step), then a debiased line search over the way from the start to the
    # averaged end (docs/inverse-rendering.md). The toolkit's default.
    "debiased": InverseRecipe(
        "debiased",
        (InverseLevel(1.0, 14, 32, 0.1, spp_grad=4, lr_final=0.01, average=0.5, debiased=True),),
        resolution=128, start="eq5", search=(0.0, 0.5, 1.0, 1.5), search_spp=64,
    ),
    # Fewer Adam steps, then the line search and a compass search on a common-seed debiased loss
    # (InverseRecipe.polish) with a held-out check, all at 32 spp, at about the debiased recipe's cost: where Eq. 5 is
    # far off the compass moves go much further than Adam's 14 steps did (docs/inverse-rendering.md,
    # section 6, where the same with debiased's 14 steps and 64 spp was measured as well).
    "polished": InverseRecipe(
        "polished",
        (InverseLevel(1.0, 8, 32, 0.1, spp_grad=4, lr_final=0.01, average=0.5, debiased=True),),
        resolution=128, start="eq5", search=(0.0, 0.5, 1.0, 1.5), search_spp=32,
        polish=(0.4, 0.2), polish_evaluations=12, polish_check=True,
    ),
}


#: The recipe used wherever none is named (the CLI, the grid, the toolkit method, recovery).
DEFAULT_RECIPE = "polished"


def get_recipe(name: str | InverseRecipe, /, **overrides: Any) -> InverseRecipe:
    """A recipe by name (:data:`RECIPES`: ``paper``, ``plain``, ``debiased``, ``polished``), optionally with fields replaced.

    Raises
    ------
    ManifoldError
        An unknown name; ``default`` (the plain recipe's old name) says what it became, rather
        than silently meaning another recipe than it used to.
    """
    if isinstance(name, InverseRecipe):
        recipe = name
    else:
        if name == "default":
            raise ManifoldError(f"the inverse-rendering recipe 'default' is now called 'plain'; the default recipe "
                                f"is {DEFAULT_RECIPE!r} (choose from {', '.join(RECIPES)})")
        if name not in RECIPES:
            raise ManifoldError(f"unknown inverse-rendering recipe {name!r}: choose from {', '.join(RECIPES)}")
        recipe = RECIPES[name]
    return replace(recipe, **overrides) if overrides else recipe


def _hash_seed(*parts: Any) -> int:
    digest = hashlib.blake2b(repr(parts).encode(), digest_size=8).digest()
    return int.from_bytes(digest, "little") & 0x7FFFFFFF


def evaluation_seed(seed: int) -> int:
    """Seed of the evaluation renders of a point whose fit uses ``seed``; lighting k renders with
    ``evaluation_seed(seed) + k`` (:func:`evaluate_error`'s convention)."""
    return min(_hash_seed("evaluation", int(seed)), 0x7FFFFFFF - 64)


#: Offset of the second render's seeds in :func:`evaluate_error_debiased`.
DEBIASED_SEED_OFFSET = 32


def evaluation_seeds(seed: int, n_lightings: int) -> set[int]:
    """Every seed the evaluation renders of ``n_lightings`` lightings use (the plain evaluation's
    ``base + k`` and the debiased one's second renders, ``base + DEBIASED_SEED_OFFSET + k``)."""
    base = evaluation_seed(seed)
    return {base + k for k in range(int(n_lightings))} | {base + DEBIASED_SEED_OFFSET + k for k in range(int(n_lightings))}


def fit_seeds(seed: int, recipe: str | InverseRecipe, n_lightings: int) -> list[tuple[int, int, int, int, int]]:
    """The renders of a fit: ``(level, step, lighting index, primal seed, adjoint seed)``.

    Lighting index k is the k-th target; a level that renders fewer lightings per step uses only
    the rows of the lightings it renders. A ``debiased`` level's second render of lighting k is
    row ``k + n_lightings``. The recipe's line search (``search``) adds one row per lighting at
    level ``len(recipe.levels)``, step 0, whose two seeds are its two independent renders (the
    ``polish`` renders with them too); ``polish_check`` adds the rows of step 1.
    Hashes that land on an evaluation seed of ``seed`` or on a seed already given out are
    re-drawn, so every seed is distinct and none is an evaluation's.
    """
    recipe = get_recipe(recipe)
    taken = evaluation_seeds(seed, n_lightings) | selection_seeds(seed, n_lightings)
    rows = []

    def draw(*parts: Any) -> int:
        retry = 0
        while True:
            value = _hash_seed("fit", int(seed), *parts, retry)
            if value not in taken:
                taken.add(value)
                return value
            retry += 1

    for li, level in enumerate(recipe.levels):
        renders = 2 if level.debiased else 1
        for it in range(level.iterations):
            for k in range(renders * n_lightings):
                rows.append((li, it, k, draw(li, it, k, "primal"), draw(li, it, k, "adjoint")))
    if recipe.search:  # the line search: two renders per lighting, the same for all its steps
        for k in range(n_lightings):
            rows.append((len(recipe.levels), 0, k, draw("search", k, "a"), draw("search", k, "b")))
    if recipe.polish and recipe.polish_check:  # the polish's held-out check: two more per lighting
        for k in range(n_lightings):
            rows.append((len(recipe.levels), 1, k, draw("check", k, "a"), draw("check", k, "b")))
    return rows


def selection_seed(seed: int) -> int:
    """Seed of the renders that pick a start or the returned parameters (lighting k: ``+ k``); it is
    neither a fit's nor an evaluation's."""
    base, retry = 0, 0
    evaluation = evaluation_seed(seed)
    while True:
        base = min(_hash_seed("select", int(seed), retry), 0x7FFFFFFF - 64)
        if abs(base - evaluation) > 64:
            return base
        retry += 1


def selection_seeds(seed: int, n_lightings: int) -> set[int]:
    base = selection_seed(seed)
    return {base + k for k in range(int(n_lightings))}


def _logit(p: float) -> float:
    p = min(max(p, _EPS), 1 - _EPS)
    return math.log(p / (1 - p))


def latent_from_material(material: Material) -> dict[str, float]:
    """The latents (inverse sigmoids) of ``material``; values at a bound are pulled in by 1e-6."""
    return {
        "roughness": _logit((material.roughness - _ROUGH[0]) / (_ROUGH[1] - _ROUGH[0])),
        "sigma_t": _logit((math.log(material.sigma_t) - _LOG_SIGMA[0]) / (_LOG_SIGMA[1] - _LOG_SIGMA[0])),
        "albedo": _logit(material.albedo),
        "g": _logit(0.5 * (material.g / _G_MAX + 1.0)),
    }


def _sigmoid(z: Any, dr: Any = None) -> Any:
    if dr is None:
        return 1.0 / (1.0 + math.exp(-z))
    return dr.rcp(1.0 + dr.exp(-z))


def _transform(name: str, z: Any, dr: Any = None) -> Any:
    s = _sigmoid(z, dr)
    if name == "roughness":
        return _ROUGH[0] + (_ROUGH[1] - _ROUGH[0]) * s
    if name == "sigma_t":
        lo, hi = _LOG_SIGMA
        return (dr.exp if dr is not None else math.exp)(lo + (hi - lo) * s)
    if name == "albedo":
        return s
    return _G_MAX * (2.0 * s - 1.0)


def material_from_latent(latent: Mapping[str, float]) -> Material:
    """The material of a latent dict (inverse of :func:`latent_from_material`)."""
    values = {name: float(_transform(name, float(latent[name]))) for name in PARAMETERS}
    values["sigma_t"] = min(max(values["sigma_t"], BOUNDS["sigma_t"][0]), BOUNDS["sigma_t"][1])
    values["roughness"] = min(max(values["roughness"], _ROUGH[0]), _ROUGH[1])
    return Material(**values)


def resize_image(image: np.ndarray, height: int, width: int) -> np.ndarray:
    """Area-average ``image`` (H x W x C, linear) to ``height`` x ``width`` (exact box for integer factors)."""
    img = np.asarray(image, dtype=np.float32)
    h, w = img.shape[:2]
    if (h, w) == (height, width):
        return img
    if h % height == 0 and w % width == 0:
        fh, fw = h // height, w // width
        return img.reshape(height, fh, width, fw, -1).mean(axis=(1, 3)).astype(np.float32)
    from skimage.transform import resize

    return resize(img, (height, width) + img.shape[2:], order=1, anti_aliasing=True, preserve_range=True).astype(np.float32)


def require_ad_variant(variant: str | None = None) -> Any:
    """The mitsuba module with a differentiable (``*_ad_*``) variant set, or a clear ManifoldError."""
    from ..stimuli._mitsuba import current_variant, mitsuba_module

    wanted = variant or (current_variant() if (current_variant() or "").find("_ad_") > 0 else "llvm_ad_rgb")
    if "_ad_" not in wanted:
        raise ManifoldError(f"inverse rendering needs a differentiable Mitsuba variant such as llvm_ad_rgb, not {wanted}")
    try:
        return mitsuba_module(wanted)
    except RenderError as exc:
        raise ManifoldError(
            f"inverse rendering needs Mitsuba's {wanted} variant (gradients), which cannot start here: {exc}"
        ) from None


#: Loaded prbvolpath scenes of this process and their traversal maps, by (geometry key, lighting,
#: width, height, max_depth, variant, distribution, medium scale), shared by every InverseRenderer:
#: loading and compiling a scene costs more than a step, and the material is set through the
#: traversal map (which leaves the distribution and the medium's ``scale`` as built).
_SCENES: dict[tuple, tuple[Any, Any]] = {}


def check_scene_options(distribution: str, medium_scale: float) -> tuple[str, float]:
    """``(distribution, medium_scale)`` checked, or one ManifoldError line naming the bad value."""
    from ..stimuli.scene import DISTRIBUTIONS

    if distribution not in DISTRIBUTIONS:
        raise ManifoldError(f"unknown microfacet distribution {distribution!r}: choose from {', '.join(DISTRIBUTIONS)}")
    if isinstance(medium_scale, bool) or not (isinstance(medium_scale, (int, float, np.floating))
                                              and math.isfinite(medium_scale) and medium_scale > 0):
        raise ManifoldError(f"medium scale {medium_scale!r} must be a positive number (the factor on sigma_t)")
    return str(distribution), float(medium_scale)


def inverse_scene_dict(material: Material, geometry: Any, lighting: str, width: int, height: int, max_depth: int = -1, *,
                       distribution: str = DEFAULT_DISTRIBUTION, medium_scale: float = 1.0) -> dict[str, Any]:
    """The scene dict the optimiser renders: the stimuli's :func:`~translucency.stimuli.scene.build_scene`
    with the set's distribution and medium scale, and ``prbvolpath`` for gradients."""
    from ..stimuli.lighting import get_lighting
    from ..stimuli.scene import build_scene

    distribution, medium_scale = check_scene_options(distribution, medium_scale)
    return build_scene(material, geometry, get_lighting(lighting), width=width, height=height, spp=4,
                       integrator="prbvolpath", max_depth=max_depth, distribution=distribution,
                       medium_scale=medium_scale)


def _scene(mi: Any, geometry: Any, lighting: str, width: int, height: int, max_depth: int, material: Material, *,
           distribution: str = DEFAULT_DISTRIBUTION, medium_scale: float = 1.0) -> tuple[Any, Any]:
    from ..stimuli.render import load_scene

    key = (str(getattr(geometry, "key", id(geometry))), lighting, width, height, max_depth, mi.variant(),
           distribution, float(medium_scale))
    if key not in _SCENES:
        scene_dict = inverse_scene_dict(material, geometry, lighting, width, height, max_depth,
                                        distribution=distribution, medium_scale=medium_scale)
        scene = load_scene(scene_dict, variant=mi.variant())
        _SCENES[key] = (scene, mi.traverse(scene))
    return _SCENES[key]


class InverseRenderer:
    """Eq. 4 by differentiable rendering: fit parameters to target images, one per lighting.

    Parameters
    ----------
    geometry : Geometry
        The object of the stimulus set (``translucency.stimuli.geometry.load_geometry``).
    recipe : str or InverseRecipe, default=DEFAULT_RECIPE ("polished")
    seed : int, default=0
        Base seed of the renders (each render's seed is hashed from it: :func:`fit_seeds`).
    variant : str, optional
        A differentiable Mitsuba variant (default ``llvm_ad_rgb``).
    distribution : {"beckmann", "ggx"}, default=DEFAULT_DISTRIBUTION
        Microfacet distribution the targets were rendered with (the stimulus set's).
    medium_scale : float, default=1.0
        Factor on sigma_t the targets were rendered with (a thickness-matched set's ``scale``);
        the recovered sigma_t is the material's, before the factor, as in materials.csv.

    Attributes
    ----------
    material_ : Material
        The recovered parameters.
    loss_history_ : list of float
        The surrogate loss (noisy: each step's own render) of every step, all levels in order.
    level_histories_ : list of list of float
        The same, per level.
    path_ : list of Material
        The iterate after every step (before any averaging).
    iterations_ : int
    seconds_ : float
    start_ : str
        ``eq5`` or the label of the candidate the fit started from.
    seeds_ : list of int
        Every seed the fit rendered with (primal, adjoint, start selection).

    Examples
    --------
    ``InverseRenderer(geometry).fit({"side": img}, init=Material(0.1, 10, 0.9, 0)).material_``
    (needs Mitsuba with LLVM; see tests/manifold/test_inverse.py).
    """

    def __init__(self, geometry: Any, *, recipe: str | InverseRecipe = DEFAULT_RECIPE, seed: int = 0, variant: str | None = None,
                 distribution: str = DEFAULT_DISTRIBUTION, medium_scale: float = 1.0) -> None:
        self.distribution, self.medium_scale = check_scene_options(distribution, medium_scale)
        self.geometry = geometry
        self.recipe = recipe
        self.seed = seed
        self.variant = variant

    def fit(
        self,
        targets: Mapping[str, np.ndarray],
        *,
        init: Material,
        candidates: Sequence[tuple[str, Material, float]] = (),
        init_error: float | None = None,
        free: Sequence[str] = PARAMETERS,
    ) -> "InverseRenderer":
        """Optimise the parameters so that renders match ``targets``.

        Parameters
        ----------
        targets : mapping lighting -> H x W x 3 linear image
        init : Material
            The Eq. 5 start.
        candidates : sequence of (label, Material, error)
            Other starts with their known cubic root errors (e.g. the nearest rendered samples);
            with the recipe's ``start="best"`` the lowest-error one wins against ``init`` (whose
            error is ``init_error``, or measured by a forward render when needed).
        init_error : float, optional
        free : sequence of str
            Parameters to optimise; the others stay at the start's values.
        """
        recipe = get_recipe(self.recipe)
        if not targets:
            raise ManifoldError("inverse rendering needs at least one target image")
        unknown = [p for p in free if p not in PARAMETERS]
        if unknown or not free:
            raise ManifoldError(f"free parameters {list(free)} must be a non-empty subset of {', '.join(PARAMETERS)}")
        mi = require_ad_variant(self.variant)
        t0 = time.perf_counter()
        shapes = {np.asarray(t).shape[:2] for t in targets.values()}
        if len(shapes) != 1:
            raise ManifoldError(f"target images differ in size: {sorted(shapes)}")
        th, tw = shapes.pop()
        factor = min(1.0, recipe.resolution / max(th, tw))
        final_h, final_w = max(4, round(th * factor)), max(4, round(tw * factor))
        names = list(targets)
        seeds = {(li, it, k): (p, a) for li, it, k, p, a in fit_seeds(self.seed, recipe, len(names))}
        used: list[int] = []

        start_material, start_label = init, "eq5"
        if recipe.start == "best" and candidates:
            best_label, best_material, best_error = min(candidates, key=lambda c: c[2])
            if init_error is None:
                # Judged with the selection seed, never with an evaluation seed.
                init_error = evaluate_error(targets, init, self.geometry, spp=8, seed=selection_seed(self.seed),
                                            distribution=self.distribution, medium_scale=self.medium_scale)
                used.extend(selection_seeds(self.seed, len(names)))
            if best_error < init_error:
                start_material, start_label = best_material, best_label

        latent = latent_from_material(start_material)
        level_histories: list[list[float]] = []
        path: list[dict[str, float]] = []
        for li, level in enumerate(recipe.levels):
            level_history: list[float] = []
            level_histories.append(level_history)
            if level.iterations:
                latent = self._run_level(mi, recipe, li, level, targets, names, latent, free, start_material,
                                         (final_h, final_w), seeds, used, level_history, path)
        history = [value for level_history in level_histories for value in level_history]
        steps = len(history)
        self.search_ = None
        if recipe.search:
            latent = self._line_search(mi, recipe, targets, names, latent_from_material(start_material), latent,
                                       (final_h, final_w), seeds, used, free)
        self.material_ = material_from_latent(latent)
        self.loss_history_ = history
        self.level_histories_ = level_histories
        self.path_ = [material_from_latent({**latent, **p}) for p in path]
        self.iterations_ = steps
        self.seconds_ = time.perf_counter() - t0
        self.start_ = start_label
        self.start_material_ = start_material
        self.seeds_ = used
        return self


    def _run_level(self, mi: Any, recipe: InverseRecipe, li: int, level: InverseLevel,
                   targets: Mapping[str, np.ndarray], names: list[str], latent: dict[str, float],
                   free: Sequence[str], start_material: Material, final_size: tuple[int, int],
                   seeds: Mapping[tuple[int, int, int], tuple[int, int]], used: list[int],
                   level_history: list[float], path: list[dict[str, float]]) -> dict[str, float]:
        """Adam steps of one level from ``latent``; the latent it ends at (its averaged iterates').
        Appends each step's loss to ``level_history`` and its free latents to ``path``."""
        import drjit as dr

        final_h, final_w = final_size
        # A coarse level never goes below min_size px (or the final size): smaller images hold
        # too few pixels of the object for its gradient to mean much.
        floor = min(recipe.min_size, final_h, final_w)
        scale = max(level.scale, floor / min(final_h, final_w))
        h, w = max(4, round(final_h * scale)), max(4, round(final_w * scale))
        cbrt_targets = {
            light: mi.TensorXf(np.cbrt(np.maximum(resize_image(img, h, w)[..., :3], 0.0) + _CBRT_OFFSET))
            for light, img in targets.items()
        }
        opt = mi.ad.Adam(lr=level.lr)
        for name in free:
            opt[name] = mi.Float(latent[name])
        per_step = level.lightings_per_step or len(names)
        cycle = max(1, math.ceil(len(names) / per_step))
        n_average = int(math.floor(level.average * level.iterations))
        averaged: list[dict[str, float]] = []
        ema, best_ema, since, cycle_losses = None, math.inf, 0, []
        for it in range(level.iterations):
            if level.lr_final > 0 and level.iterations > 1:
                opt.set_learning_rate(level.lr * (level.lr_final / level.lr) ** (it / (level.iterations - 1)))
            chosen = [(it * per_step + j) % len(names) for j in range(min(per_step, len(names)))]
            values = {name: (_transform(name, opt[name], dr) if name in free else mi.Float(_transform(name, latent[name])))
                      for name in PARAMETERS}
            loss = None
            for k in chosen:
                term = self._lighting_loss(mi, recipe, level, names, k, (h, w), values, start_material,
                                           cbrt_targets[names[k]], (seeds[(li, it, k)], seeds.get((li, it, k + len(names)))),
                                           used)
                loss = term if loss is None else loss + term
            loss = loss / len(chosen)
            dr.backward(loss)
            opt.step()
            value = float(loss.array[0])
            if level.debiased:
                value = math.sqrt(max(value, 0.0))  # on the distance's scale, as the plain loss
            level_history.append(value)
            current = {name: float(opt[name].array[0]) for name in free}
            path.append(current)
            if it >= level.iterations - n_average:
                averaged.append(current)
            cycle_losses.append(value)
            if len(cycle_losses) < cycle:
                continue  # compare whole cycles over the lightings (their losses differ in scale)
            value, cycle_losses = float(np.mean(cycle_losses)), []
            ema = value if ema is None else recipe.smoothing * ema + (1 - recipe.smoothing) * value
            if recipe.patience:
                if ema < best_ema * (1 - recipe.min_improvement):
                    best_ema, since = ema, 0
                else:
                    since += 1
                    if since >= recipe.patience:
                        break
        latent = dict(latent)
        for name in free:
            if averaged and len(averaged) == n_average:  # a level stopped early keeps its last iterate
                latent[name] = float(np.mean([a[name] for a in averaged]))
            else:
                latent[name] = float(opt[name].array[0])
        return latent

    def _lighting_loss(self, mi: Any, recipe: InverseRecipe, level: InverseLevel, names: list[str], k: int,
                       size: tuple[int, int], values: Mapping[str, Any], start_material: Material, cbrt_target: Any,
                       seed_pairs: tuple[tuple[int, int], tuple[int, int] | None], used: list[int]) -> Any:
        """One lighting's differentiable loss at one step (a Dr.Jit scalar): the cubic root distance
        of a render, or on a debiased level the product of two half renders' residuals."""
        import drjit as dr

        from ..stimuli.scene import TRAVERSAL_KEYS

        h, w = size
        scene, params = _scene(mi, self.geometry, names[k], w, h, recipe.max_depth, start_material,
                               distribution=self.distribution, medium_scale=self.medium_scale)
        for name, value in values.items():
            params[TRAVERSAL_KEYS[name]] = value
        params.update()
        (seed, seed_grad), second = seed_pairs
        used.extend((seed, seed_grad))
        spp_grad = level.spp_grad or level.spp
        if level.debiased:
            seed_b, seed_grad_b = second
            used.extend((seed_b, seed_grad_b))
            half, half_grad = level.spp // 2, max(1, spp_grad // 2)
            img = mi.render(scene, params, spp=half, spp_grad=half_grad, seed=seed, seed_grad=seed_grad)
            img_b = mi.render(scene, params, spp=half, spp_grad=half_grad, seed=seed_b, seed_grad=seed_grad_b)
            diff = dr.cbrt(dr.maximum(img, 0.0) + _CBRT_OFFSET) - cbrt_target
            diff_b = dr.cbrt(dr.maximum(img_b, 0.0) + _CBRT_OFFSET) - cbrt_target
            return dr.sum(diff * diff_b, axis=None)  # squared distance, noise-free in expectation
        img = mi.render(scene, params, spp=level.spp, spp_grad=spp_grad, seed=seed, seed_grad=seed_grad)
        # The cubic root distance again, in Dr.Jit for its gradient: metrics.get("cubic_root")
        # is numpy (no gradient, and no offset to keep d cbrt/dx finite at black pixels).
        diff = dr.cbrt(dr.maximum(img, 0.0) + _CBRT_OFFSET) - cbrt_target
        return dr.sqrt(dr.sum(dr.square(diff), axis=None))

    def _line_search(self, mi: Any, recipe: InverseRecipe, targets: Mapping[str, np.ndarray], names: list[str],
                     start: dict[str, float], end: dict[str, float], size: tuple[int, int],
                     seeds: Mapping[tuple[int, int, int], tuple[int, int]], used: list[int],
                     free: Sequence[str] = PARAMETERS) -> dict[str, float]:
        """The latent at the best of ``recipe.search``'s steps from ``start`` towards ``end``, then
        ``recipe.polish``'s compass search from there (same seeds: common random numbers)."""
        from ..stimuli.scene import TRAVERSAL_KEYS

        h, w = size
        cbrt_targets = {light: np.cbrt(np.maximum(resize_image(img, h, w)[..., :3], 0.0) + _CBRT_OFFSET)
                        for light, img in targets.items()}
        level = len(recipe.levels)

        def loss(trial: dict[str, float], row: int = 0) -> float:
            total = 0.0
            for k, light in enumerate(names):
                scene, params = _scene(mi, self.geometry, light, w, h, recipe.max_depth, material_from_latent(trial),
                                       distribution=self.distribution, medium_scale=self.medium_scale)
                for name in PARAMETERS:
                    params[TRAVERSAL_KEYS[name]] = mi.Float(_transform(name, trial[name]))
                params.update()
                residuals = []
                for seed in seeds[(level, row, k)]:
                    image = np.asarray(mi.render(scene, params, spp=max(1, recipe.search_spp // 2), seed=seed))[..., :3]
                    residuals.append(np.cbrt(np.maximum(image, 0.0) + _CBRT_OFFSET) - cbrt_targets[light])
                # the debiased distance (see InverseLevel.debiased): a material's own noise would
                # otherwise favour the step that renders with less of it
                total += debiased_norm(*residuals)
            return total / len(names)

        trials = [{name: start[name] + float(step) * (end[name] - start[name]) for name in PARAMETERS}
                  for step in recipe.search]
        losses = [loss(trial) for trial in trials]
        used.extend(s for k in range(len(names)) for s in seeds[(level, 0, k)])
        best = int(np.argmin(losses))
        searched = trials[best]
        # Try first the way the iterates went (their end against the start), then the other.
        first = {name: 1.0 if end[name] >= start[name] else -1.0 for name in free}
        latent, value, moves, evaluations = _compass_search(loss, searched, losses[best], recipe, free, first)
        check = None
        if moves and recipe.polish_check:
            check = [loss(searched, row=1), loss(latent, row=1)]
            used.extend(s for k in range(len(names)) for s in seeds[(level, 1, k)])
        polished = bool(moves) and (check is None or check[1] < check[0])
        self.search_ = {"steps": [float(s) for s in recipe.search], "losses": losses, "chosen": float(recipe.search[best]),
                        "polish_moves": moves, "polish_evaluations": evaluations,
                        "loss": value if polished else losses[best], "polish_check": check, "polish_kept": polished}
        return latent if polished else searched


def _compass_search(loss: Any, latent: dict[str, float], value: float, recipe: InverseRecipe, free: Sequence[str],
                    first: Mapping[str, float]) -> tuple[dict[str, float], float, list[dict[str, Any]], int]:
    """``recipe.polish``'s compass search from ``latent`` (whose loss is ``value``): the latent it
    ends at, its loss, the kept moves and the number of losses rendered (:class:`InverseRecipe`)."""
    moves: list[dict[str, Any]] = []
    evaluations = 0
    for step in recipe.polish:
        moved_this_sweep = True
        while moved_this_sweep and evaluations < recipe.polish_evaluations:
            moved_this_sweep = False
            for name in free:
                for sign in (first[name], -first[name]):
                    moved = False
                    while evaluations < recipe.polish_evaluations:  # repeat a kept move while it helps
                        trial = {**latent, name: latent[name] + sign * float(step)}
                        trial_value = loss(trial)
                        evaluations += 1
                        if not trial_value < value * (1.0 - recipe.min_improvement):
                            break
                        moves.append({"parameter": name, "step": sign * float(step), "loss": trial_value})
                        latent, value, moved = trial, trial_value, True
                    if moved:
                        moved_this_sweep = True
                        break  # it went one way: the other cannot be better as well
    return latent, value, moves, evaluations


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
) -> float:
    """Cubic root distance, mean over lightings, between ``targets`` and forward renders of ``material``.

    Renders at the targets' size with the stimuli's integrator (``volpath``, unbounded depth), so
    the error is comparable with the distances between stimuli; ``distribution`` and
    ``medium_scale`` must be the stimulus set's (:func:`translucency.manifold.grid.render_settings`).
    Lighting k renders with ``seed + k``; each error is
    :func:`~translucency.stimuli.material_renderer.error_to_target`.
    """
    from ..stimuli.material_renderer import MaterialRenderer, error_to_target

    distribution, medium_scale = check_scene_options(distribution, medium_scale)
    errors = []
    for k, (light, target) in enumerate(targets.items()):
        h, w = np.asarray(target).shape[:2]
        renderer = MaterialRenderer(geometry, (int(w), int(h)), int(spp), variant=variant, seed=int(seed) + k,
                                    integrator=integrator, distribution=distribution, medium_scale=medium_scale)
        errors.append(error_to_target(renderer, material, target, light))
    return float(np.mean(errors))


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
    from ..stimuli.material_renderer import MaterialRenderer

    if int(spp) < 2:
        raise ManifoldError(f"a debiased evaluation renders two halves: spp={spp} must be at least 2")
    distribution, medium_scale = check_scene_options(distribution, medium_scale)
    errors = []
    for k, (light, target) in enumerate(targets.items()):
        target = np.asarray(target)[..., :3]
        h, w = target.shape[:2]
        renderer = MaterialRenderer(geometry, resolution=(int(w), int(h)), spp=int(spp) // 2, variant=variant,
                                    distribution=distribution, medium_scale=medium_scale)
        cbrt_target = cube_root_transform(target)
        residuals = [cube_root_transform(renderer.render(material, light, seed=int(seed) + offset + k)[..., :3])
                     - cbrt_target for offset in (0, DEBIASED_SEED_OFFSET)]
        errors.append(debiased_norm(*residuals))
    return float(np.mean(errors))
