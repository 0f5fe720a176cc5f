"""A fit's seed plan (:class:`~translucency.manifold.inverse.seeds.SeedPlan`): each use's seeds by
name, every value the one the positional listing gave before the plan (so no fit renders other
bits and no cached result changes)."""

from __future__ import annotations

import hashlib
from dataclasses import FrozenInstanceError, replace
from typing import Any

import pytest

from translucency.errors import ManifoldError
from translucency.manifold.inverse import RECIPES, get_recipe
from translucency.manifold.inverse.baselines import BASELINE_RECIPES
from translucency.manifold.inverse.seeds import (
    DEBIASED_SEED_OFFSET,
    AdamSeeds,
    SeedPlan,
    evaluation_seeds,
    fit_seeds,
    selection_seeds,
)

ALL_RECIPES = {**RECIPES, **BASELINE_RECIPES}


def _reference_fit_seeds(seed: int, recipe: Any, n_lightings: int) -> list[tuple[int, int, int, int, int]]:
    """A frozen copy of ``fit_seeds`` (and of the hashes it drew from) as they were before the
    seed plan (commit d0aa610): the values every fit rendered with until then."""

    def hash_seed(*parts: Any) -> int:
        digest = hashlib.blake2b(repr(parts).encode(), digest_size=8).digest()
        return int.from_bytes(digest, "little") & 0x7FFFFFFF

    evaluation = min(hash_seed("evaluation", int(seed)), 0x7FFFFFFF - 64)
    retry = 0
    while True:
        selection = min(hash_seed("select", int(seed), retry), 0x7FFFFFFF - 64)
        if abs(selection - evaluation) > 64:
            break
        retry += 1
    taken = {evaluation + k for k in range(n_lightings)} | {evaluation + 32 + k for k in range(n_lightings)}
    taken |= {selection + k for k in range(n_lightings)}
    rows = []

    def draw(*parts: Any) -> int:
        retry = 0
        while True:
            value = hash_seed("fit", int(seed), *parts, retry)
            if value not in taken:
                taken.add(value)
                return value
            retry += 1

    for li, level in enumerate(recipe.levels):
        renders = 2 if level.debiased else 1
        for it in range(level.iterations):
            for k in range(renders * n_lightings):
                rows.append((li, it, k, draw(li, it, k, "primal"), draw(li, it, k, "adjoint")))
    if recipe.search:
        for k in range(n_lightings):
            rows.append((len(recipe.levels), 0, k, draw("search", k, "a"), draw("search", k, "b")))
    if recipe.polish and recipe.polish_check:
        for k in range(n_lightings):
            rows.append((len(recipe.levels), 1, k, draw("check", k, "a"), draw("check", k, "b")))
    if recipe.final_check:
        for k in range(n_lightings):
            rows.append((len(recipe.levels), 2, k, draw("final", k, "a"), draw("final", k, "b")))
    if recipe.accept is not None:
        for r in range(recipe.accept.replicates):
            for k in range(2 * n_lightings):
                rows.append((len(recipe.levels), 3 + r, k, draw("accept", r, k, "a"), draw("accept", r, k, "b")))
    return rows


@pytest.mark.parametrize("name", list(ALL_RECIPES))
@pytest.mark.parametrize("n_lightings", [1, 3])
def test_the_plan_gives_every_seed_the_listing_gave_before_it(name, n_lightings):
    recipe = ALL_RECIPES[name]
    for seed in (0, 1, 7, 123456):
        reference = _reference_fit_seeds(seed, recipe, n_lightings)
        plan = SeedPlan.draw(seed, recipe, n_lightings)
        assert fit_seeds(seed, recipe, n_lightings) == reference
        assert plan.all() == [s for row in reference for s in row[3:]]
        rows = {(level, step, k): (a, b) for level, step, k, a, b in reference}
        n, after = n_lightings, len(recipe.levels)
        for li, level in enumerate(recipe.levels):
            for it in range(level.iterations):
                for k in range(n):
                    second = (rows[(li, it, k + n)],) if level.debiased else ()
                    assert plan.adam(li, it, k) == (rows[(li, it, k)], *second)
        for k in range(n):
            for step, use in enumerate((plan.line_search, plan.polish_check, plan.final_check)):
                if (after, step, k) in rows:
                    assert use(k) == rows[(after, step, k)]
            for r in range(recipe.accept.replicates if recipe.accept else 0):
                assert plan.acceptance(r, k) == (*rows[(after, 3 + r, k)], *rows[(after, 3 + r, k + n)])


def test_the_plan_matches_literal_values():
    # values the fits rendered with before the plan (fit_seeds at commit d0aa610), written down
    plan = SeedPlan.draw(0, "verified", 1)  # a debiased first level: two renders per step
    assert plan.adam(0, 0, 0) == (AdamSeeds(525252791, 108134520), AdamSeeds(1659617375, 1473387107))
    assert plan.acceptance(3, 0)[2:] == (1260254054, 706824338)  # drawn last
    assert plan.all()[-2:] == [1260254054, 706824338] and len(plan.all()) == 52
    paper = SeedPlan.draw(5, "paper", 3)
    assert paper.adam(0, 0, 0) == ((600076891, 1173280052),)
    assert paper.adam(0, 99, 2) == ((1374598815, 1586398075),) and len(paper.all()) == 600


def test_the_plan_names_its_uses_and_refuses_one_its_recipe_lacks():
    recipe = get_recipe("verified")
    plan = SeedPlan.draw(3, recipe, 2)
    first, second = plan.adam(0, 0, 1)  # a debiased level: two half renders of lighting 1
    assert first.primal != first.adjoint and first != second
    assert len(set(plan.all())) == len(plan.all())
    assert not set(plan.all()) & (evaluation_seeds(3, 2) | selection_seeds(3, 2))
    base = min(evaluation_seeds(3, 2))
    assert base + DEBIASED_SEED_OFFSET in evaluation_seeds(3, 2)
    bare = SeedPlan.draw(
        3, replace(recipe, search=(), polish=(), polish_check=False, final_check=False, accept=None), 2
    )
    for use in (bare.line_search, bare.polish_check, bare.final_check):
        with pytest.raises(ManifoldError, match="has no"):
            use(0)
    with pytest.raises(ManifoldError, match="has no acceptance test"):
        bare.acceptance(0, 0)
    with pytest.raises(ManifoldError, match="at least one lighting"):
        SeedPlan.draw(3, recipe, 0)
    with pytest.raises(FrozenInstanceError):
        plan.seed = 4  # type: ignore[misc]
