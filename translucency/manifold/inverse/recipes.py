"""Inverse-rendering recipes: what a fit runs (Adam levels, a line search, a compass polish),
and the two that ship: the paper's and the toolkit's (:data:`RECIPES`).

* ``paper``: the paper's Section 4.3, lr 0.025, 100 iterations at 128 x 128 from the Eq. 5 start;
  the paper gives no sample count: we use 16 spp (primal) and 16 spp (adjoint). Nothing else.
* ``verified``, the toolkit's default (:data:`DEFAULT_RECIPE`): ``polished``'s steps coarse to
  fine (8 Adam steps, their gradient through one half of each debiased pair, the line search and
  the compass polish at 64 px, a quarter of the pixels, with twice the samples in the search; the
  polish's check at 128 px and 32 spp), then a held-out
  acceptance test at 128 px (:class:`AcceptanceTest`: up to four common-seed replicates, a
  one-sided paired t-test at alpha = 0.05 in all, looks after two and three replicates at 0.01
  and the last at a calibrated 0.0375, stops for futility after one and after two, corrected for
  the cube root's Jensen bias) that returns the start unless the result renders closer to the target; the
  optimiser's own result is reported either way. Until 2026-12-24 its test had no early look (the
  benchmarks' ``verified-2026-12-23``), and until later that day no futility stop after one
  replicate and the polish check at 64 spp (``verified-2026-12-24``, :mod:`.baselines`); until the
  end of that day its Adam steps differentiated both halves (``verified-twosided``); until
  2026-12-25 it had no look after two replicates (``verified-2026-12-25``).
* ``polished``, the default until issue 29: 8 Adam steps on the debiased loss
  (:attr:`InverseLevel.debiased`) with the learning rate falling geometrically from 0.1 to 0.01
  and the mean of the last half of the iterates as their result, a debiased line search from the
  start towards it (:attr:`InverseRecipe.search`), then a compass search on its common-seed loss
  (:attr:`InverseRecipe.polish`) with a held-out check, all at 32 spp, and a held-out final check of
  the result against the start at 64 spp (:attr:`InverseRecipe.final_check`). On the 12-point sphere
  benchmark of docs/inverse-rendering.md it has a lower mean error than the paper's recipe.

The benchmarks' baselines (``plain``, ``debiased``) are in :mod:`.baselines`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

from ...errors import ManifoldError

__all__ = ["InverseLevel", "AcceptanceTest", "InverseRecipe", "RECIPES", "DEFAULT_RECIPE", "get_recipe"]


@dataclass(frozen=True)
class InverseLevel:
    """A run of Adam steps at the recipe's resolution.

    Parameters
    ----------
    iterations : int
        Adam steps.
    spp : int
        Samples per pixel of the primal render, whose residual ``cbrt(render) - cbrt(target)``
        drives the gradient. Noise biases it: the mean cube root of a noisy pixel is below the
        cube root of its mean (Jensen), so a noisy primal pulls the fit towards brighter materials
        (measured: at 8 spp on a 32 x 32 sphere a darker wrong albedo scores better than the true
        one). Keep it well above ``spp_grad``.
    lr : float
        Adam learning rate (latent units per step, roughly).
    spp_grad : int, default=0
        Samples per pixel of the adjoint (gradient) pass, with its own seed; 0: ``spp``.
    lr_final : float, default=0.0
        Learning rate of the last step, reached geometrically from ``lr`` (0: constant ``lr``).
    average : float, default=0.0
        Fraction of the level's last iterates whose mean (in latent space) ends the level
        (0: the last iterate). With a noisy gradient the iterates jitter around the optimum; their
        mean is closer to it than any one of them (Polyak-Ruppert averaging).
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
    resolution : int, default=0
        This level's inverse-rendering size (longest side; the target is box-downsampled to it);
        0: the recipe's. A coarse level first (64 px: a quarter of the pixels, so about a quarter
        of a 128-px step's time) moves far for little where Eq. 5 is far off.
    one_sided : bool, default=False
        On a debiased level, differentiate through the first half only: the second half is a plain
        render with no adjoint pass, and the gradient is ``2 sum (cbrt(b) - t) d cbrt(a)``, whose
        expectation is the two-sided gradient's (the halves are independent and alike), with the
        first half's adjoint at the whole ``spp_grad`` so that the adjoint samples stay the same.
        The loss reported is unchanged. One adjoint pass per lighting instead of two: on Lucy at
        64 px an adjoint pass is mostly Python and tracing, not samples (docs/inverse-rendering.md,
        section 14).
    """

    iterations: int
    spp: int
    lr: float
    spp_grad: int = 0
    lr_final: float = 0.0
    average: float = 0.0
    debiased: bool = False
    resolution: int = 0
    one_sided: bool = False

    def __post_init__(self) -> None:
        if self.one_sided and not self.debiased:
            raise ManifoldError("a one-sided gradient differentiates one of a debiased level's halves: set debiased")
        if self.debiased and self.spp < 2:
            raise ManifoldError(f"a debiased level renders two halves: spp={self.spp} must be at least 2")
        if not (0.0 <= self.average < 1.0) or self.lr_final < 0:
            raise ManifoldError(f"level average={self.average} must be in [0, 1) and lr_final={self.lr_final} >= 0")
        if self.resolution != 0 and self.resolution < 4:
            raise ManifoldError(f"level resolution={self.resolution} must be 0 (the recipe's) or at least 4")
        if self.iterations < 0 or self.spp < 1 or not self.lr > 0 or self.spp_grad < 0:
            raise ManifoldError(
                f"level iterations={self.iterations}, spp={self.spp}, lr={self.lr}, "
                f"spp_grad={self.spp_grad}: need >= 0, >= 1, > 0, >= 0"
            )


@dataclass(frozen=True)
class AcceptanceTest:
    """A held-out test of a fit's result against its start: is the result closer to the target?

    Both candidates are rendered ``replicates`` times at the recipe's resolution, each replicate
    with its own four seeds per lighting that no other render of the fit uses, and the *same*
    seeds for both candidates (common random numbers: most of the render noise is shared and
    cancels in their difference). A replicate's value is the difference of the two candidates'
    debiased squared distances D(n) = ``sum (cbrt(a) - t) (cbrt(b) - t)`` (two independent halves
    a, b of n = ``spp // 2`` samples; over pixels, mean over lightings). D(n) has no term for a
    render's noise variance, but the cube root's Jensen bias remains: E cbrt(a) is below
    cbrt(E a), by more for a noisier material and less at more samples, so a noisier result can
    look closer at few samples and farther at many (measured on the sphere benchmark's point 10:
    the difference was -25.6, -6.8, +7.0 and +21.2 with halves of 8, 16, 32 and 64 samples, about
    the same step per doubling). So each replicate also gives D(n/2) from the same renders (its
    four quarters, :meth:`~.search.CommonSeedLoss.quartered`). The leading term of the bias is
    proportional to 1 / n (the delta method: E cbrt(X_n) = cbrt(mu) - var / (9 mu^(5/3) n) + ...),
    so ``2 D(n) - D(n/2)`` removes it (Richardson's extrapolation to infinitely many samples); with
    ``jensen_correction`` a replicate's value is the difference ``diff(n) + max(drift, 0)``, the
    drift being ``diff(n) - diff(n/2)``: corrected where the difference grows with the samples
    (against the result), given no credit where it shrinks. The replicates are independent, so a
    one-sided paired t-test of "the result is not closer"
    (:func:`translucency.analysis.figure3.acceptance_test`) at level ``alpha`` decides: when the
    result is not closer, it accepts with probability at most ``alpha`` (checked on A/A cases in
    tests/manifold/test_acceptance.py); otherwise the start is
    returned.

    Parameters
    ----------
    alpha : float, default=0.05
        The false-acceptance rate.
    replicates : int, default=4
        Independent common-seed replicates (at least 2: a t-test needs a spread).
    spp : int, default=32
        Samples per pixel of each candidate per replicate and lighting, as four independent
        quarters of ``spp // 4`` (two halves of ``spp // 2``).
    jensen_correction : bool, default=True
        Correct each replicate's difference for the cube root's Jensen bias where it is against
        the result (above); False: the plain difference of D(n).
    futility_after : int, default=2
        After this many replicates, stop and return the start when the result's mean is not below
        the start's (0: never stop early). Stopping for futility can only refuse, so it keeps the
        false-acceptance rate at or below ``alpha`` and saves the remaining renders where the fit
        found nothing.
    futility_early : int, default=0
        A futility look before ``futility_after``'s too: after this many replicates (at least 1),
        stop likewise where their mean is not below 0 (after one: where the first difference is
        not). It only refuses, so alpha holds; what it costs is power, the chance of refusing a
        result that is closer (after one replicate, at a true difference of one replicate's
        standard deviation, about 0.16). 0: none.
    early_look : int, default=0
        After this many replicates, accept at once where the one-sided t-test's p-value is below
        ``early_alpha``, saving the remaining replicates' renders where the result is clearly closer
        (0: no early look). The last look then tests at ``alpha - early_alpha``, so that the two
        looks together accept a result that is not closer with probability at most ``alpha``
        (Bonferroni: the chance of either is at most the sum of the two).
    early_alpha : float, default=0.0
        The early look's level (in (0, alpha) with an early look).
    first_look : int, default=0
        A look before ``early_look``'s too: after this many replicates (at least 2), accept at once
        where the p-value is below ``first_alpha`` (0: none). With two replicates the t-test has one
        degree of freedom, so only a result that is closer by far more than the replicates' spread
        passes (p < 0.01 needs t > 31.8), which is where most of the sphere benchmark's wins are
        (docs/inverse-rendering.md, section 19). The last look then tests at ``alpha - early_alpha
        - first_alpha`` (Bonferroni, as for the early look) unless ``last_look_alpha`` says otherwise.
    first_alpha : float, default=0.0
        The first look's level (with ``early_alpha``, below ``alpha``).
    last_look_alpha : float, default=0.0
        The last look's level where it is calibrated rather than Bonferroni's (0: ``alpha`` less the
        early looks' levels, which keeps the total at most ``alpha`` whatever the looks'
        correlation, but below it: the futility stops and the looks' overlap leave part of
        ``alpha`` unspent). A calibrated level is the largest at which the whole sequential test
        accepts A/A cases (normal, independent replicate differences of mean 0: the t-test's own
        assumptions) at most ``alpha`` of the time, counted by
        :func:`~translucency.manifold.inverse.acceptance.false_acceptance_rate` (the shipped
        test's 0.0375: 0.0494 over 4 million simulated cases, against 0.0427 at Bonferroni's 0.03).
    """

    alpha: float = 0.05
    replicates: int = 4
    spp: int = 32
    futility_after: int = 2
    jensen_correction: bool = True
    early_look: int = 0
    early_alpha: float = 0.0
    futility_early: int = 0
    first_look: int = 0
    first_alpha: float = 0.0
    last_look_alpha: float = 0.0

    def __post_init__(self) -> None:
        if not (0.0 < self.alpha < 0.5):
            raise ManifoldError(f"acceptance alpha={self.alpha} must be in (0, 0.5)")
        if self.replicates < 2 or self.spp < 4:
            raise ManifoldError(
                f"acceptance replicates={self.replicates} and spp={self.spp} must be at least 2 and 4 "
                "(a t-test needs two replicates; the renders are four quarters)"
            )
        if not (0 <= self.futility_after <= self.replicates):
            raise ManifoldError(
                f"acceptance futility_after={self.futility_after} must be in 0..replicates ({self.replicates})"
            )
        if self.futility_early and not (1 <= self.futility_early < self.futility_after):
            raise ManifoldError(
                f"acceptance futility_early={self.futility_early} must be in 1..futility_after - 1 "
                f"({self.futility_after - 1})"
            )
        if self.early_look and not (2 <= self.early_look < self.replicates and 0.0 < self.early_alpha < self.alpha):
            raise ManifoldError(
                f"acceptance early_look={self.early_look} must be in 2..{self.replicates - 1} and "
                f"early_alpha={self.early_alpha} in (0, alpha={self.alpha})"
            )
        if not self.early_look and self.early_alpha:
            raise ManifoldError(f"acceptance early_alpha={self.early_alpha} needs an early_look")
        if self.first_look and not (
            self.early_look
            and 2 <= self.first_look < self.early_look
            and 0.0 < self.first_alpha < self.alpha - self.early_alpha
        ):
            raise ManifoldError(
                f"acceptance first_look={self.first_look} needs an early_look and must be in "
                f"2..{max(2, self.early_look - 1)}, and first_alpha={self.first_alpha} in (0, alpha - early_alpha="
                f"{self.alpha - self.early_alpha:g})"
            )
        if not self.first_look and self.first_alpha:
            raise ManifoldError(f"acceptance first_alpha={self.first_alpha} needs a first_look")
        if not (0.0 <= self.last_look_alpha <= self.alpha):
            raise ManifoldError(
                f"acceptance last_look_alpha={self.last_look_alpha} must be in (0, alpha={self.alpha}] (0: Bonferroni's)"
            )

    @property
    def last_alpha(self) -> float:
        """The last look's level: ``last_look_alpha`` where set, else ``alpha`` less what the early looks spent."""
        return self.last_look_alpha or self.alpha - self.early_alpha - self.first_alpha


@dataclass(frozen=True)
class InverseRecipe:
    """How to run Eq. 4 from a start (the Eq. 5 parameters).

    Parameters
    ----------
    name : str
    levels : tuple of InverseLevel
        Run in order, each continuing from the previous parameters.
    resolution : int, default=128
        Inverse-rendering size (longest side); the target is box-downsampled to it when larger.
    max_depth : int, default=-1
        prbvolpath depth (-1 unbounded, Russian roulette; DESIGN.md: its default 6 darkens dense media).
    keep_start : bool, default=False
        Return the Eq. 5 parameters instead of the optimum when a render of them with a selection
        seed is closer to the target (:func:`translucency.manifold.grid.invert_at` checks, with
        the plain error at the evaluation's sample count). The optimiser's own result is still
        evaluated and reported (``optimizer_error``), and ``returned`` says which came back.
    search : tuple of float, default=()
        A line search after the last level: the debiased losses (:class:`InverseLevel`'s
        ``debiased``) at ``start + t (end - start)`` (latent space) for each t listed, rendered as
        two renders of ``search_spp // 2`` samples per lighting whose seeds are shared by every t
        (common random numbers, so that the comparison sees the parameters' difference rather than
        noise draws), and the lowest wins. Its seeds are fit seeds
        (:func:`~translucency.manifold.inverse.seeds.fit_seeds`), never an evaluation's.
        ``(0.0, ...)`` lets the optimiser return its start where it found nothing better; t > 1
        goes further than the iterates did. () : no search.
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
        resolves the slope (docs/inverse-rendering.md, section 6). Needs ``search``. () : no polish.
    polish_evaluations : int, default=16
        Losses the polish may render at most (each: two ``search_spp // 2`` renders per lighting).
    polish_check : bool, default=False
        Render the polished point and the line search's point once more, with two more fit seeds
        per lighting that neither the search nor the polish used, and keep the polish only where it
        is lower there too. The polish keeps the lowest of many common-seed losses, so part of what
        it gains is that seed's noise, fitted (measured at the points where Eq. 5 is good: about
        half); a held-out pair of renders catches most moves that only fitted noise.
    polish_check_spp : int, default=0
        Samples per pixel of the polish check's two renders per lighting (halves of
        ``polish_check_spp // 2``); 0: ``search_spp``.
    polish_check_resolution : int, default=0
        Size (longest side) of the polish check's renders; 0: the recipe's. (Checking at the
        search's 64 px instead costs a quarter, but on the Lucy grid it let through polishes that
        the acceptance test then refused, and lost a point that the 128-px check's line-search
        result won: docs/inverse-rendering.md, section 10.)
    min_improvement : float, default=0.002
        Relative decrease of the loss that a compass move must make to be kept.
    final_check : bool, default=False
        Render the recipe's result and its start (the Eq. 5 parameters) once more at the end, two
        renders of ``final_check_spp // 2`` samples per lighting with fit seeds that no other
        render of the fit used, and return the start unless the result's debiased loss is lower
        there: a recipe whose result is worse than its start is resolved-worse only where this
        check was wrong, not where the fit's own (reused) seeds flattered it.
    final_check_spp : int, default=64
    search_resolution : int, default=0
        Size (longest side) of the line search's and the polish's renders; 0: the recipe's.
    accept : AcceptanceTest, optional
        A held-out acceptance test of the result against the start at the recipe's resolution,
        after everything else: the start comes back unless the test accepts
        (:class:`AcceptanceTest`). None: no test.
    batched : bool, default=False
        Render a lighting's independent renders at the recipe's resolution (the acceptance test's
        four quarters; the polish check's two halves, as the means of two quarters each) in one
        call: a scene whose camera is a Mitsuba ``batch`` sensor of four copies side by side
        (:func:`~.scenes.batched_scene_dict`), with the lighting's first seed, instead of one call
        per render. The renders are as independent and alike as before (other noise draws, so other
        bits), and a call's tracing and launch is paid once. That scene takes the place of the
        recipe-resolution scene; the line search's and the polish's renders at
        ``search_resolution`` stay a call each, since every scene loaded in the process slows every
        render (Dr.Jit traces each virtual call over the objects of all of them; measured: a 64-px
        sphere render took 0.120 s with its three scenes loaded, 0.138 s with six and 0.152 s with
        nine; docs/inverse-rendering.md, section 20).
    """

    name: str
    levels: tuple[InverseLevel, ...]
    resolution: int = 128
    max_depth: int = -1
    keep_start: bool = False
    search: tuple[float, ...] = ()
    search_spp: int = 64
    polish: tuple[float, ...] = ()
    polish_evaluations: int = 16
    polish_check: bool = False
    min_improvement: float = 0.002
    final_check: bool = False
    final_check_spp: int = 64
    search_resolution: int = 0
    accept: AcceptanceTest | None = None
    polish_check_resolution: int = 0
    polish_check_spp: int = 0
    batched: bool = False

    def __post_init__(self) -> None:
        if not self.levels:
            raise ManifoldError("an inverse-rendering recipe needs at least one level")
        if any(not (math.isfinite(float(x)) and float(x) >= 0) for x in self.search) or self.search_spp < 1:
            raise ManifoldError(f"recipe search={self.search!r} needs finite steps >= 0 and search_spp >= 1")
        if any(not (math.isfinite(float(x)) and float(x) > 0) for x in self.polish) or self.polish_evaluations < 0:
            raise ManifoldError(
                f"recipe polish={self.polish!r} needs finite steps > 0 and "
                f"polish_evaluations={self.polish_evaluations} >= 0"
            )
        if self.polish_check_spp and self.polish_check_spp < 2:
            raise ManifoldError(
                f"recipe polish_check_spp={self.polish_check_spp} renders two halves: it must be 0 or at least 2"
            )
        if self.polish_check and not self.polish:
            raise ManifoldError("recipe polish_check checks a polish: give polish steps too")
        if self.polish and not self.search:
            raise ManifoldError(
                "recipe polish renders with the line search's seeds: it needs a search (e.g. search=(0.0, 1.0))"
            )
        if self.final_check_spp < 2:
            raise ManifoldError(
                f"recipe final_check_spp={self.final_check_spp} renders two halves: it must be at least 2"
            )
        if self.resolution < 4:
            raise ManifoldError(f"recipe resolution={self.resolution} must be at least 4")
        if self.batched:  # a batched loss renders four copies of spp // 4 samples each
            uneven = {
                name: spp
                for name, spp in (
                    ("search_spp", self.search_spp),
                    ("polish_check_spp", self.polish_check_spp),
                    ("final_check_spp", self.final_check_spp),
                    ("accept.spp", self.accept.spp if self.accept else 0),
                )
                if spp % 4
            }
            if uneven:
                raise ManifoldError(f"a batched recipe renders quarters: {uneven} must be multiples of 4")
        for field_name in ("search_resolution", "polish_check_resolution"):
            size = getattr(self, field_name)
            if size != 0 and size < 4:
                raise ManifoldError(f"recipe {field_name}={size} must be 0 (the recipe's) or at least 4")

    @property
    def iterations(self) -> int:
        return sum(level.iterations for level in self.levels)


RECIPES: dict[str, InverseRecipe] = {
    "paper": InverseRecipe("paper", (InverseLevel(100, 16, 0.025),), resolution=128),
    # Few Adam steps on the debiased loss (two 16-spp halves, 2-spp adjoints each), then the line
    # search and a compass search on a common-seed debiased loss with a held-out check, all at
    # 32 spp: where Eq. 5 is far off the compass moves go much further than Adam's steps did
    # (docs/inverse-rendering.md, section 6). The final check returns Eq. 5 where two fresh renders
    # do not confirm that the result is closer to the target.
    "polished": InverseRecipe(
        "polished",
        (InverseLevel(8, 32, 0.1, spp_grad=4, lr_final=0.01, average=0.5, debiased=True),),
        resolution=128,
        search=(0.0, 0.5, 1.0, 1.5),
        search_spp=32,
        polish=(0.4, 0.2),
        polish_evaluations=12,
        polish_check=True,
        final_check=True,
    ),
    # Coarse to fine and tested: Adam's steps, the line search and the polish at 64 px (a quarter
    # of the pixels), then a held-out acceptance test at the recipe's 128 px that returns the start
    # unless the result renders closer to the target at alpha = 0.05 (docs/inverse-rendering.md,
    # sections 9 and 19: looks after two and three replicates). The Adam steps' gradient goes through one half of each debiased pair: an adjoint
    # pass on Lucy is mostly Python and tracing, and one per lighting costs 0.66 of two (section 14).
    "verified": InverseRecipe(
        "verified",
        (
            InverseLevel(
                8, 32, 0.1, spp_grad=4, lr_final=0.02, average=0.5, debiased=True, resolution=64, one_sided=True
            ),
        ),
        resolution=128,
        search=(0.0, 0.5, 1.0, 1.5),
        search_spp=64,
        search_resolution=64,
        polish=(0.4, 0.2),
        polish_evaluations=8,
        polish_check=True,
        polish_check_spp=32,
        batched=True,
        accept=AcceptanceTest(
            alpha=0.05,
            replicates=4,
            spp=32,
            futility_after=2,
            futility_early=1,
            jensen_correction=True,
            early_look=3,
            early_alpha=0.01,
            first_look=2,
            first_alpha=0.01,
            last_look_alpha=0.0375,
        ),
    ),
}

#: The recipe used wherever none is named (the CLI, the grid, the toolkit method, recovery).
DEFAULT_RECIPE = "verified"


def get_recipe(name: str | InverseRecipe, /, **overrides: Any) -> InverseRecipe:
    """A recipe by name (:data:`RECIPES`) or as given, optionally with fields replaced.

    Raises
    ------
    ManifoldError
        An unknown name.
    """
    if isinstance(name, InverseRecipe):
        recipe = name
    elif name in RECIPES:
        recipe = RECIPES[name]
    else:
        raise ManifoldError(f"unknown inverse-rendering recipe {name!r}: choose from {', '.join(RECIPES)}")
    return replace(recipe, **overrides) if overrides else recipe
