"""The acceptance test's false-acceptance rate and power by simulation, for the shipped test and others (issue 29).

Each test of ``--recipes`` (shipped recipes or the benchmarks' baselines, by name) is run by
:func:`translucency.manifold.inverse.acceptance.false_acceptance_rate` on ``--cases`` sequences of
independent normal replicate differences: at shift 0 (A/A cases: its false-acceptance rate, over
several seeds) and at each ``--shifts`` value (a result closer by that many of a replicate's
standard deviations: how often it is accepted, and how many replicates it takes). Nothing is
rendered; the t statistics do not depend on the differences' scale, so the figures hold for any
render noise under the t-test's own assumptions (independent, normal replicates).

    .venv/bin/python benchmarks/acceptance_level.py [--recipes verified,verified-2026-12-25]
        [--last-looks 0,0.04] [--cases 4000000] [--seeds 3] [--json-out FILE]

``--last-looks`` adds the first recipe's test with those last-look levels (0: Bonferroni's).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

from _kept import write_summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recipes", default="verified,verified-2026-12-25")
    parser.add_argument("--last-looks", default="0,0.04", help="the first recipe's test at these last-look levels")
    parser.add_argument("--cases", type=int, default=4_000_000)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--shifts", default="-0.5,-1,-2,-3,-5,-10,-30")
    parser.add_argument("--json-out", type=Path)
    args = parser.parse_args(argv)

    from translucency.manifold.inverse import get_recipe
    from translucency.manifold.inverse.acceptance import false_acceptance_rate
    from translucency.manifold.inverse.baselines import BASELINE_RECIPES

    names = args.recipes.split(",")
    tests = {name: get_recipe(BASELINE_RECIPES.get(name) or name).accept for name in names}
    for level in (float(v) for v in args.last_looks.split(",") if v):
        tests[f"{names[0]} (last look {level:g})"] = replace(tests[names[0]], last_look_alpha=level)
    shifts = [float(v) for v in args.shifts.split(",")]
    rows = []
    for label, test in tests.items():
        rates = [false_acceptance_rate(test, cases=args.cases, seed=seed)[0] for seed in range(args.seeds)]
        power = {shift: false_acceptance_rate(test, cases=args.cases // 10, seed=100, shift=shift) for shift in shifts}
        rows.append(
            {
                "test": label,
                "looks": {
                    "first": [test.first_look, test.first_alpha],
                    "early": [test.early_look, test.early_alpha],
                    "last": [test.replicates, test.last_alpha],
                },
                "a_a_accepted": rates,
                "power": {str(s): {"accepted": a, "replicates": r} for s, (a, r) in power.items()},
            }
        )
        print(
            f"{label}: looks {rows[-1]['looks']}; A/A accepted "
            + ", ".join(f"{r:.5f}" for r in rates)
            + " | closer by (sd): "
            + "; ".join(f"{s:g}: {a:.3f} in {r:.2f}" for s, (a, r) in power.items())
        )
    if args.json_out:
        write_summary(
            args.json_out,
            __file__,
            argv,
            {"cases": args.cases, "power_cases": args.cases // 10, "seeds": args.seeds, "tests": rows},
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
