"""Seeds of a fit's renders.

Every render of a fit has its own seed, hashed from the fit's ``seed``, the level, the step and the
lighting (primal and adjoint apart); :func:`evaluation_seed` gives the seed of the final evaluation
renders and :func:`selection_seed` that of the renders that pick what a grid point returns, and a
fit never uses either (:func:`fit_seeds` lists the fit's seeds; a hash that lands on one of them is
re-drawn), so an evaluation is a fresh render.
"""

from __future__ import annotations

import hashlib
from typing import Any

from .recipes import InverseRecipe, get_recipe

__all__ = [
    "evaluation_seed",
    "evaluation_seeds",
    "selection_seed",
    "selection_seeds",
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


def fit_seeds(seed: int, recipe: str | InverseRecipe, n_lightings: int) -> list[tuple[int, int, int, int, int]]:
    """The renders of a fit: ``(level, step, lighting index, primal seed, adjoint seed)``.

    Lighting index k is the k-th target. A ``debiased`` level's second render of lighting k is
    row ``k + n_lightings``. The recipe's line search (``search``) adds one row per lighting at
    level ``len(recipe.levels)``, step 0, whose two seeds are its two independent renders (the
    ``polish`` renders with them too); ``polish_check`` adds the rows of step 1, ``final_check``
    those of step 2 and ``accept`` those of steps 3 .. 3 + replicates - 1 (drawn last, so that they
    leave every other seed as it was without them).
    Hashes that land on an evaluation or selection seed of ``seed`` or on a seed already given out
    are re-drawn, so every seed is distinct and none is an evaluation's.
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
    if recipe.final_check:  # the result against the start: two more per lighting
        for k in range(n_lightings):
            rows.append((len(recipe.levels), 2, k, draw("final", k, "a"), draw("final", k, "b")))
    if recipe.accept is not None:  # the acceptance test: four per lighting and replicate, steps 3, 4, ...
        for r in range(recipe.accept.replicates):
            for k in range(2 * n_lightings):
                rows.append((len(recipe.levels), 3 + r, k, draw("accept", r, k, "a"), draw("accept", r, k, "b")))
    return rows
