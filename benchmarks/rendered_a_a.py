"""The acceptance test's false-acceptance rate on rendered A/A cases, batched and not (issue 29).

Each case is the start against itself: two fits of the same material, each with its own seed plan,
so that the two candidates render alike but with independent noise (nothing cancels, the hardest
A/A case for common random numbers). Each replicate's difference goes through the recipe's own
loss (batched where the recipe is), its Jensen correction and its sequential test
(:func:`~translucency.manifold.inverse.acceptance.rendered_a_a_case`); a test that keeps its level accepts at
most ``alpha`` of the cases. Printed per recipe: the cases accepted, their share and its 95 %
Clopper-Pearson interval (scipy's ``binomtest``), and how many replicates the cases drew. The scene
is a ``--size``-px sphere under side lighting, ``--spp`` samples per candidate and replicate.

    .venv/bin/python benchmarks/rendered_a_a.py [--recipes verified,verified-unbatched] [--cases 1000]
        [--size 16] [--spp 16] [--json-out FILE]
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

from _kept import write_summary


def rendered_a_a(recipe_name: str, cases: int, size: int, spp: int) -> dict:
    from scipy.stats import binomtest

    from translucency.manifold.inverse import (
        InverseLevel,
        InverseRecipe,
        InverseRenderer,
        get_recipe,
        latent_from_material,
    )
    from translucency.manifold.inverse.acceptance import rendered_a_a_case
    from translucency.manifold.inverse.baselines import BASELINE_RECIPES
    from translucency.stimuli.geometry import load_geometry
    from translucency.stimuli.lighting import get_lighting
    from translucency.stimuli.materials import Material
    from translucency.stimuli.render import render_image
    from translucency.stimuli.scene import build_scene

    shipped = get_recipe(BASELINE_RECIPES.get(recipe_name) or recipe_name)
    test = replace(shipped.accept, spp=spp)
    recipe = InverseRecipe("a-a", (InverseLevel(0, 4, 0.1),), resolution=size, accept=test, batched=shipped.batched)
    geom = load_geometry("sphere")
    target = {
        "side": render_image(
            build_scene(Material(0.2, 5.0, 0.9, 0.0), geom, get_lighting("side"), width=size, height=size, spp=256),
            spp=256,
            seed=5,
        )
    }
    start = Material(0.3, 2.0, 0.7, 0.2)
    latent = latent_from_material(start)
    renderer = InverseRenderer(geom, recipe=recipe)
    accepted, replicates = 0, []
    began = time.perf_counter()
    for case in range(cases):
        fits = [renderer.fit_state(target, start, 2 * case + i, ("albedo",)) for i in (0, 1)]
        decision, differences = rendered_a_a_case(fits, latent)
        accepted += bool(decision.accepted)
        replicates.append(len(differences))
    interval = binomtest(accepted, cases).proportion_ci(0.95)
    return {
        "recipe": recipe_name,
        "batched": shipped.batched,
        "alpha": test.alpha,
        "cases": cases,
        "accepted": accepted,
        "rate": accepted / cases,
        "interval_95": [interval.low, interval.high],
        "mean_replicates": sum(replicates) / cases,
        "seconds": time.perf_counter() - began,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recipes", default="verified,verified-unbatched")
    parser.add_argument("--cases", type=int, default=1000)
    parser.add_argument("--size", type=int, default=16)
    parser.add_argument("--spp", type=int, default=16)
    parser.add_argument("--json-out", type=Path)
    args = parser.parse_args(argv)
    rows = []
    for name in args.recipes.split(","):
        row = rendered_a_a(name, args.cases, args.size, args.spp)
        rows.append(row)
        low, high = row["interval_95"]
        print(
            f"{name} (batched: {row['batched']}): {row['accepted']} of {row['cases']} A/A cases accepted, "
            f"{row['rate']:.4f} (95 % interval {low:.4f} to {high:.4f}; alpha {row['alpha']}); "
            f"{row['mean_replicates']:.2f} replicates a case; {row['seconds']:.0f} s",
            flush=True,
        )
    if args.json_out:
        write_summary(
            args.json_out, __file__, argv, {"size": args.size, "spp": args.spp, "geometry": "sphere", "rows": rows}
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
