"""The baselines the benchmarks compare the shipped recipes with (docs/inverse-rendering.md); not
offered by the CLI. Grid points computed with them keep their cache keys.

* ``plain``: one level, all lightings every step, a 32-spp primal and a 4-spp adjoint (a primal
  sample costs about a tenth of an adjoint one, and the gradient's noise comes mostly from the
  primal residual), 14 Adam steps from the Eq. 5 start with the learning rate falling
  geometrically from 0.1 to 0.01, and the mean of the last half of the iterates as the result.
* ``debiased``: the plain schedule on the debiased loss, then a debiased line search from the
  start towards the averaged end at steps 0, 0.5, 1, 1.5 (step 0 returns the start). On the
  12-point benchmark it ended below ``plain`` at every point.
* ``verified-2026-12-23``: ``verified`` as it shipped until 2026-12-24 (the kept runs
  tested-sphere12 and tested-lucy30): no early look in the acceptance test.
* ``verified-check64``: ``verified`` with the polish's check at the search's 64 px (a quarter of
  its cost); on the Lucy grid it lost a win (docs/inverse-rendering.md, section 10).
* ``verified-2026-12-24``: ``verified`` as it shipped on 2026-12-24: no futility stop after the
  acceptance test's first replicate, the polish's check at the search's 64 spp (the kept runs of
  docs/inverse-rendering.md, section 11, call today's ``verified`` ``verified-lean``).
* ``verified-search32``: ``verified`` with the line search's and the polish's losses at 32 spp
  (two halves of 16 per lighting at 64 px) instead of 64. Measured on the Lucy grid and not
  shipped (docs/inverse-rendering.md, section 12): 0.94 of the cost, one win fewer, and the
  optimiser's own result above Eq. 5 at 9 of 30 points against 2 (more noise-fitted polish moves,
  which the acceptance test then pays to refuse).
* ``verified-adam5``: ``verified`` with 5 Adam steps instead of 8 (the learning rate still falling
  from 0.1 to 0.02, so each step is larger; the mean of the last half of the iterates as before);
  the line search and the polish then start from a shorter move. Measured on the Lucy grid and not
  shipped (docs/inverse-rendering.md, section 13): 0.86 of the cost, below Eq. 5 at 5 of 30 points
  against 8 (fewer than ``polished``'s 7).
* ``verified-adam32``: ``verified-twosided`` with its 8 Adam steps at 32 px (a quarter of the
  64-px level's pixels) and twice the samples per pixel (64 primal as two halves of 32, 8 adjoint);
  measured on three Lucy points and in step profiles, and dropped (docs/inverse-rendering.md,
  section 14): its level took as long at 32 px as at 64 px, since on Lucy a step's time is mostly
  the adjoint pass's Python and tracing, not its samples.
* ``verified-coarse``: ``verified`` (one-sided) with its Adam level at 32 px and twice the samples
  per pixel (64 primal, 8 adjoint), the 32-px level of ``verified-adam32`` on today's gradient;
  its steps profiled no cheaper than the 64-px ones (section 14), so it was not run on a grid.
* ``verified-twosided``: ``verified`` as it shipped until the end of 2026-12-24, its Adam steps'
  gradient through both halves of each debiased pair; ``verified`` now differentiates one
  (:attr:`~.recipes.InverseLevel.one_sided`; the kept runs of section 14 call it
  ``verified-onesided``): 0.90 of the cost on the Lucy grid, the same wins.
* ``verified-accept16``: ``verified`` with its acceptance test's replicates at half the samples
  (16 spp, four quarters of 4) and up to 8 of them instead of 4 (the looks as before: futility
  after 1 and 2, an early look after 3 at 0.01, the last at 0.04). Measured on 4 sphere points and
  dropped (docs/inverse-rendering.md, section 16): the cube root's Jensen bias takes most of a
  difference at so few samples (a point accepted after 3 replicates needed 8), and at one point
  it accepted a result that the judge finds no closer.
* ``verified-2026-12-25``: ``verified`` as it shipped until 2026-12-25's first session: no look
  after two replicates (the early look after three at 0.01, the last at 0.04); the kept runs of
  docs/inverse-rendering.md up to section 18 ran it as ``verified``.
* ``verified-unbatched``: ``verified`` as it shipped until 2026-12-25's second session, each of a
  common-seed loss's renders its own call (``batched=False``); the kept runs of section 19 ran it
  as ``verified``.
"""

from __future__ import annotations

from dataclasses import replace

from .recipes import RECIPES, InverseLevel, InverseRecipe

__all__ = ["BASELINE_RECIPES"]

#: ``verified`` as it shipped until 2026-12-25's second session (one call per render).
_UNBATCHED = replace(RECIPES["verified"], name="verified-unbatched", batched=False)

#: ``verified`` as it shipped until 2026-12-25's first session (no look after two replicates): the
#: recipe the baselines below vary, as they were measured.
_NO_FIRST_LOOK = replace(
    _UNBATCHED,
    name="verified-2026-12-25",
    accept=replace(_UNBATCHED.accept, first_look=0, first_alpha=0.0, last_look_alpha=0.0),
)

#: ``verified`` as it shipped until the end of 2026-12-24 (both halves differentiated).
_TWO_SIDED = replace(
    _NO_FIRST_LOOK,
    name="verified-twosided",
    levels=(replace(_NO_FIRST_LOOK.levels[0], one_sided=False),),
)

#: ``verified`` as it shipped on 2026-12-24, the recipe the two older baselines vary.
_EARLY_LOOK = replace(
    _TWO_SIDED,
    name="verified-2026-12-24",
    polish_check_spp=0,
    accept=replace(_TWO_SIDED.accept, futility_early=0),
)

BASELINE_RECIPES: dict[str, InverseRecipe] = {
    "plain": InverseRecipe(
        "plain", (InverseLevel(14, 32, 0.1, spp_grad=4, lr_final=0.01, average=0.5),), resolution=128
    ),
    "debiased": InverseRecipe(
        "debiased",
        (InverseLevel(14, 32, 0.1, spp_grad=4, lr_final=0.01, average=0.5, debiased=True),),
        resolution=128,
        search=(0.0, 0.5, 1.0, 1.5),
        search_spp=64,
    ),
    "verified-2026-12-24": _EARLY_LOOK,
    "verified-2026-12-23": replace(
        _EARLY_LOOK, name="verified-2026-12-23", accept=replace(_EARLY_LOOK.accept, early_look=0, early_alpha=0.0)
    ),
    "verified-check64": replace(_EARLY_LOOK, name="verified-check64", polish_check_resolution=64),
    "verified-search32": replace(_TWO_SIDED, name="verified-search32", search_spp=32),
    "verified-adam5": replace(_TWO_SIDED, name="verified-adam5", levels=(replace(_TWO_SIDED.levels[0], iterations=5),)),
    "verified-adam32": replace(
        _TWO_SIDED,
        name="verified-adam32",
        levels=(replace(_TWO_SIDED.levels[0], resolution=32, spp=64, spp_grad=8),),
    ),
    "verified-twosided": _TWO_SIDED,
    "verified-accept16": replace(
        _NO_FIRST_LOOK,
        name="verified-accept16",
        accept=replace(_NO_FIRST_LOOK.accept, spp=16, replicates=8),
    ),
    "verified-2026-12-25": _NO_FIRST_LOOK,
    "verified-unbatched": _UNBATCHED,
    "verified-coarse": replace(
        _NO_FIRST_LOOK,
        name="verified-coarse",
        levels=(replace(_NO_FIRST_LOOK.levels[0], resolution=32, spp=64, spp_grad=8),),
    ),
}
