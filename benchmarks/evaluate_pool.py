"""Evaluations on the render pool against one thread in the process (the same bits, their seconds).

On a stimulus set's manifold (``MDIR``: its geometry, size and scene options), one material's
:func:`~translucency.manifold.inverse.evaluate_errors` (the grid's plain evaluation, ``--spp``),
:func:`~translucency.manifold.inverse.evaluate_error_debiased` and
:func:`~translucency.manifold.inverse.evaluate_error_extrapolated` (the judge's, ``--judge-spp``)
with ``workers=1`` (each render in this process on one Dr.Jit thread) and ``workers=N`` (the
renders as independent jobs of the render pool), alternating for ``--rounds`` rounds after one
untimed call of each (the pool's start and the scenes' first loads). Prints each estimator's
seconds and the ratio pool / one thread, and whether every result was bit-identical.

    nice -n 5 .venv/bin/python benchmarks/evaluate_pool.py MDIR [--workers 2] [--rounds 3] [--json-out FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("manifold", type=Path)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--spp", type=int, default=0, help="plain evaluation spp (default: the set's)")
    parser.add_argument("--judge-spp", type=int, default=128)
    parser.add_argument("--json-out", type=Path)
    args = parser.parse_args(argv)

    from translucency.manifold.grid import grid_points, point_targets, render_context
    from translucency.manifold.inverse import evaluate_error_debiased, evaluate_error_extrapolated, evaluate_errors
    from translucency.manifold.model import load_manifold

    model = load_manifold(args.manifold)
    context = render_context(model)
    xy = grid_points(model, 6)[0]
    targets = point_targets(model, xy)
    material = model.parameters_at(xy, method="samples")
    spp = args.spp or context.spp
    estimators = {
        "evaluate_errors": lambda kw: evaluate_errors(
            targets, material, context.geometry, spp=spp, seed=11, masks=(None,), **kw
        ),
        "evaluate_error_debiased": lambda kw: evaluate_error_debiased(
            targets, material, context.geometry, spp=args.judge_spp, seed=11, **kw
        ),
        "evaluate_error_extrapolated": lambda kw: evaluate_error_extrapolated(
            targets, material, context.geometry, spp=args.judge_spp, seed=11, **kw
        ),
    }
    settings = {"one thread": replace(context, workers=1), "pool": replace(context, workers=args.workers)}
    seconds = {name: {s: [] for s in settings} for name in estimators}
    results = {name: {} for name in estimators}
    for rnd in range(args.rounds + 1):
        for name, run in estimators.items():
            for label, ctx in settings.items():
                t = time.perf_counter()
                value = run(ctx.evaluation)
                if rnd:  # round 0 is the untimed warm-up
                    seconds[name][label].append(time.perf_counter() - t)
                results[name].setdefault(label, value)
                if results[name][label] != value:
                    raise SystemExit(f"{name} {label}: not reproducible ({value} != {results[name][label]})")
    out = {
        "command": "python benchmarks/evaluate_pool.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "scale": {
            "size": [context.width, context.height],
            "lightings": len(targets),
            "spp": spp,
            "judge_spp": args.judge_spp,
            "workers": args.workers,
            "rounds": args.rounds,
            "cores": os.cpu_count(),
        },
        "estimators": {},
    }
    for name in estimators:
        one, pool = (float(np.median(seconds[name][s])) for s in settings)
        same = results[name]["one thread"] == results[name]["pool"]
        out["estimators"][name] = {"one_thread_s": one, "pool_s": pool, "ratio": pool / one, "same_bits": same}
        print(
            f"{name:28s} one thread {one:6.2f} s  pool of {args.workers} {pool:6.2f} s  ratio {pool / one:.2f}  "
            f"same bits {same}"
        )
    if args.json_out:
        args.json_out.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
