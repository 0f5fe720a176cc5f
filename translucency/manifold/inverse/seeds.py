"""Seeds of a fit's renders, by use: :class:`SeedPlan`.

Every render of a fit has its own seed, hashed from the fit's ``seed`` and what the render is
for (:class:`SeedPlan` lists the uses: the Adam steps' primal and adjoint renders, the line
search's, the polish's held-out check's, the final check's and the acceptance test's renders).
Three more families of seeds belong to the same point and never meet a fit's:

* :func:`evaluation_seed`: the final evaluation renders (lighting k: ``+ k``, and the debiased
  evaluation's second renders ``+ DEBIASED_SEED_OFFSET + k``; :func:`evaluation_seeds` lists them);
* :func:`selection_seed`: the renders that pick what a grid point returns (lighting k: ``+ k``),
  never within 64 of the evaluation seed (:func:`selection_seeds`);
* the report's judge seeds (``translucency.reports.steps.reproduction.judge_seeds``), drawn
  after all of these and clear of :meth:`SeedPlan.all`.

A fit's hash that lands on an evaluation or selection seed, or on one already given out, is
re-drawn, so an evaluation is a fresh render and no two renders of a fit share their noise.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Any, NamedTuple

from ...errors import ManifoldError
from .recipes import InverseRecipe, get_recipe

__all__ = [
    "evaluation_seed",
    "evaluation_seeds",
    "selection_seed",
    "selection_seeds",
    "AdamSeeds",
    "SeedPlan",
    "fit_seeds",
    "DEBIASED_SEED_OFFSET",
]

#: Offset of the second render's seeds in :func:`~translucency.manifold.inverse.evaluate_error_debiased`.
DEBIASED_SEED_OFFSET = 32


def _hash_seed(*parts: Any) -> int:
    digest = hashlib.blake2b(repr(parts).encode(), digest_size=8).digest()
    return int.from_bytes(digest, "little") & 0x7FFFFFFF


def evaluation_seed(seed: int) -> int:
    """Seed of the evaluation renders of a point whose fit uses ``seed``; lighting k renders with
    ``evaluation_seed(seed) + k`` (:func:`~translucency.manifold.inverse.evaluate_error`'s convention)."""
    return min(_hash_seed("evaluation", int(seed)), 0x7FFFFFFF - 64)


def evaluation_seeds(seed: int, n_lightings: int) -> set[int]:
    """Every seed the evaluation renders of ``n_lightings`` lightings use (the plain evaluation's
    ``base + k`` and the debiased one's second renders, ``base + DEBIASED_SEED_OFFSET + k``)."""
    base = evaluation_seed(seed)
    return {base + k for k in range(int(n_lightings))} | {
        base + DEBIASED_SEED_OFFSET + k for k in range(int(n_lightings))
    }


def selection_seed(seed: int) -> int:
    """Seed of the renders that pick the returned parameters (lighting k: ``+ k``); it is neither
    a fit's nor an evaluation's."""
    retry = 0
    evaluation = evaluation_seed(seed)
    while True:
        base = min(_hash_seed("select", int(seed), retry), 0x7FFFFFFF - 64)
        if abs(base - evaluation) > 64:
            return base
        retry += 1


def selection_seeds(seed: int, n_lightings: int) -> set[int]:
    base = selection_seed(seed)
    return {base + k for k in range(int(n_lightings))}


class AdamSeeds(NamedTuple):
    """The two seeds of one Adam render: its primal pass and its adjoint (gradient) pass."""

    primal: int
    adjoint: int


@dataclass(frozen=True)
class SeedPlan:
    """Every seed of one fit, by use: built once per fit by :meth:`draw` from ``(seed, recipe,
    n_lightings)``; lighting k is the fit's k-th target throughout.

    * :meth:`adam` ``(level, step, lighting)``: the :class:`AdamSeeds` of that Adam step's render
      of the lighting, one on a plain level and two on a ``debiased`` level (its two half renders,
      whose product of residuals is the loss);
    * :meth:`line_search` ``(lighting)``: the line search's two independent renders ``(a, b)``,
      the same for all its steps and for the polish that follows it (common random numbers);
    * :meth:`polish_check` ``(lighting)``: the polish's held-out check's two renders;
    * :meth:`final_check` ``(lighting)``: the final check's two renders (the result against the
      start);
    * :meth:`acceptance` ``(replicate, lighting)``: the acceptance test's four independent renders
      of one replicate (quarters 0, 1 are one half, 2, 3 the other:
      :meth:`~.search.CommonSeedLoss.quartered`);
    * :meth:`all`: every seed above, in the order drawn (what the point's other seeds, the
      evaluation's, the selection's and the judge's of the module docstring, keep clear of).

    Draw order (it fixes every value, re-draws included): the Adam levels, level by level and
    step by step, a step's first renders of every lighting before a debiased step's second ones,
    primal before adjoint; then the line search, the polish check, the final check, and the
    acceptance test last, replicate by replicate, so that a recipe with more of it leaves every
    other seed as it was. A use the recipe does not have gets no seeds (and asking for them raises
    ``ManifoldError``). Each seed is the hash of the fit's ``seed``, the use and its indices, and a
    retry count that goes up while the hash lands on an evaluation or selection seed of ``seed``
    or on a seed already drawn.

    Examples
    --------
    >>> plan = SeedPlan.draw(0, "verified", 1)
    >>> plan.adam(0, 0, 0)  # the first level is debiased: two half renders
    (AdamSeeds(primal=525252791, adjoint=108134520), AdamSeeds(primal=1659617375, adjoint=1473387107))
    >>> plan.line_search(0)
    (299642371, 770675325)
    >>> len(plan.all()) == len(set(plan.all()))
    True
    """

    seed: int
    recipe_name: str
    n_lightings: int
    #: ``[level][step][lighting]``: the step's :class:`AdamSeeds` per render of the lighting.
    adam_renders: tuple[tuple[tuple[tuple[AdamSeeds, ...], ...], ...], ...]
    #: ``[lighting]``: ``(a, b)``; empty where the recipe has no line search.
    line_search_renders: tuple[tuple[int, int], ...] = ()
    polish_check_renders: tuple[tuple[int, int], ...] = ()
    final_check_renders: tuple[tuple[int, int], ...] = ()
    #: ``[replicate][lighting]``: the four quarters' seeds.
    acceptance_renders: tuple[tuple[tuple[int, int, int, int], ...], ...] = ()

    def __post_init__(self) -> None:
        if self.n_lightings < 1:
            raise ManifoldError(f"a seed plan needs at least one lighting, got n_lightings={self.n_lightings}")

    @classmethod
    def draw(cls, seed: int, recipe: str | InverseRecipe, n_lightings: int) -> "SeedPlan":
        """The plan of the fit of ``n_lightings`` targets with ``recipe`` and base ``seed``."""
        recipe = get_recipe(recipe)
        n = int(n_lightings)
        taken = evaluation_seeds(seed, n) | selection_seeds(seed, n)

        def draw(*parts: Any) -> int:
            retry = 0
            while True:
                value = _hash_seed("fit", int(seed), *parts, retry)
                if value not in taken:
                    taken.add(value)
                    return value
                retry += 1

        def pairs(*use: Any, rows: int) -> list[tuple[int, int]]:
            # the hash parts: the use, its row (lighting, or k + n for a second half) and the render
            return [(draw(*use, k, "a"), draw(*use, k, "b")) for k in range(rows)]

        adam = []
        for li, level in enumerate(recipe.levels):
            halves = 2 if level.debiased else 1
            steps = []
            for it in range(level.iterations):
                # row k + h * n is lighting k's render h (drawn in row order)
                rows = [AdamSeeds(draw(li, it, k, "primal"), draw(li, it, k, "adjoint")) for k in range(halves * n)]
                steps.append(tuple(tuple(rows[k + h * n] for h in range(halves)) for k in range(n)))
            adam.append(tuple(steps))
        line_search = pairs("search", rows=n) if recipe.search else []
        polish_check = pairs("check", rows=n) if recipe.polish and recipe.polish_check else []
        final_check = pairs("final", rows=n) if recipe.final_check else []
        acceptance = []
        for r in range(recipe.accept.replicates if recipe.accept is not None else 0):
            rows = pairs("accept", r, rows=2 * n)  # row k is lighting k's first half, k + n its second
            acceptance.append(tuple((*rows[k], *rows[k + n]) for k in range(n)))
        return cls(
            seed=int(seed),
            recipe_name=recipe.name,
            n_lightings=n,
            adam_renders=tuple(adam),
            line_search_renders=tuple(line_search),
            polish_check_renders=tuple(polish_check),
            final_check_renders=tuple(final_check),
            acceptance_renders=tuple(acceptance),
        )

    def _missing(self, use: str) -> ManifoldError:
        return ManifoldError(f"recipe {self.recipe_name!r} has no {use}: its fit draws no seeds for one")

    def adam(self, level: int, step: int, lighting: int) -> tuple[AdamSeeds, ...]:
        """The Adam step's renders of ``lighting``: one :class:`AdamSeeds`, two on a debiased level."""
        return self.adam_renders[level][step][lighting]

    def line_search(self, lighting: int) -> tuple[int, int]:
        """The line search's (and the polish's) two renders of ``lighting``."""
        if not self.line_search_renders:
            raise self._missing("line search")
        return self.line_search_renders[lighting]

    def polish_check(self, lighting: int) -> tuple[int, int]:
        """The polish's held-out check's two renders of ``lighting``."""
        if not self.polish_check_renders:
            raise self._missing("polish check")
        return self.polish_check_renders[lighting]

    def final_check(self, lighting: int) -> tuple[int, int]:
        """The final check's two renders of ``lighting``."""
        if not self.final_check_renders:
            raise self._missing("final check")
        return self.final_check_renders[lighting]

    def acceptance(self, replicate: int, lighting: int) -> tuple[int, int, int, int]:
        """The acceptance test's four quarter renders of ``lighting`` in ``replicate``."""
        if not self.acceptance_renders:
            raise self._missing("acceptance test")
        return self.acceptance_renders[replicate][lighting]

    def rows(self) -> list[tuple[int, int, int, int, int]]:
        """:func:`fit_seeds`' listing of this plan, in the order drawn."""
        n, after = self.n_lightings, len(self.adam_renders)
        rows = [
            (li, it, k + h * n, *step[k][h])
            for li, level in enumerate(self.adam_renders)
            for it, step in enumerate(level)
            for h in range(len(step[0]))
            for k in range(n)
        ]
        for row, renders in enumerate((self.line_search_renders, self.polish_check_renders, self.final_check_renders)):
            rows += [(after, row, k, *pair) for k, pair in enumerate(renders)]
        for r, replicate in enumerate(self.acceptance_renders):
            rows += [(after, 3 + r, k, *quarters[:2]) for k, quarters in enumerate(replicate)]
            rows += [(after, 3 + r, k + n, *quarters[2:]) for k, quarters in enumerate(replicate)]
        return rows

    def all(self) -> list[int]:
        """Every seed of the plan, in the order drawn (all distinct)."""
        return [s for row in self.rows() for s in row[3:]]


def fit_seeds(seed: int, recipe: str | InverseRecipe, n_lightings: int) -> list[tuple[int, int, int, int, int]]:
    """The renders of a fit as rows ``(level, step, row, seed a, seed b)``: :meth:`SeedPlan.rows`
    of :meth:`SeedPlan.draw` ``(seed, recipe, n_lightings)``, the listing the docs and the
    benchmarks read. Ask the plan for a use's seeds by name instead of by row.

    Adam level l's step i has rows ``(l, i, k)`` (lighting k; a debiased level's second render is
    row ``k + n_lightings``) with ``(primal, adjoint)``; after the levels, at level
    ``len(recipe.levels)``, step 0 is the line search, 1 the polish check, 2 the final check and
    3 + r the acceptance test's replicate r (rows k and k + n_lightings: lighting k's two halves),
    each with two renders ``(a, b)``.
    """
    return SeedPlan.draw(seed, recipe, n_lightings).rows()
