"""The Lagunas et al. 2019 human space: test accuracy and seconds of each method at 2 and 4 dimensions,
and test accuracy against the number of training triplets.

Part 1 fits every method (soe, tste, ckl) at 2 and 4 dimensions on the whole train split (22,801
triplets, 92,892 answers; ``translucency study embed --format lagunas2019`` with its defaults: 4
random starts, seed 0) and scores the test split (3,000 triplets, 262 ties left out of the majority
accuracy), with the wall and CPU seconds of each fit (every start; reading the files excluded).
Part 2 fits on random subsets of the train triplets (``--sizes``, each drawn ``--repeats`` times with
seeds 0, 1, ...) and scores the whole test split each time. Both print one JSON object (and write it
to ``--json-out``); docs/human-space.md's figures come from docs/human-space.json.

Run (from the repository root)::

    nice -n 10 .venv/bin/python benchmarks/human_space.py [--data ../shared/data/lagunas2019]
        [--json-out docs/human-space.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402

from translucency._io import atomic_write_json  # noqa: E402
from translucency.analysis.ordinal_embedding import EMBEDDING_METHODS, embedding_accuracy, fit_ordinal_embedding  # noqa: E402
from translucency.studies.triplets.lagunas_votes import lagunas2019_votes  # noqa: E402


def _fit_and_score(train, test, *, method: str, dims: int, seed: int) -> dict:
    wall, cpu = time.perf_counter(), time.process_time()
    fit = fit_ordinal_embedding(train, dims=dims, method=method, seed=seed)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    scored = embedding_accuracy(fit.coords, test)
    return {
        "method": method,
        "dims": dims,
        "seed": seed,
        "train_triplets": len(train),
        "train_votes": int(train[["votes_a", "votes_b"]].to_numpy().sum()),
        "test_accuracy": scored.majority,
        "test_raw": scored.raw,
        "train_accuracy": embedding_accuracy(fit.coords, train).majority,
        "wall_seconds": round(wall, 2),
        "cpu_seconds": round(cpu, 2),
        "iterations": fit.iterations,
        "converged": fit.converged,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=REPO.parent / "shared" / "data" / "lagunas2019")
    parser.add_argument("--dims", default="2,4", help="dimensions of part 1")
    parser.add_argument(
        "--sizes",
        default="250,500,1000,2000,4000,8000,16000",
        help="training-triplet counts of part 2 (the whole split is part 1)",
    )
    parser.add_argument("--curve-dims", type=int, default=2, help="dimensions of part 2")
    parser.add_argument("--repeats", type=int, default=3, help="subsets drawn per size in part 2")
    parser.add_argument("--json-out", type=Path)
    args = parser.parse_args()
    train, _ = lagunas2019_votes(args.data, "train")
    test, _ = lagunas2019_votes(args.data, "test")
    full = []
    for dims in (int(d) for d in args.dims.split(",")):
        for method in EMBEDDING_METHODS:
            row = _fit_and_score(train, test, method=method, dims=dims, seed=0)
            print(json.dumps(row), file=sys.stderr, flush=True)
            full.append(row)
    curve = []
    for size in (int(s) for s in args.sizes.split(",")):
        for repeat in range(args.repeats):
            subset = train.iloc[np.random.default_rng(repeat).permutation(len(train))[:size]]
            for method in EMBEDDING_METHODS:
                row = _fit_and_score(subset, test, method=method, dims=args.curve_dims, seed=repeat)
                print(json.dumps(row), file=sys.stderr, flush=True)
                curve.append(row)
    result = {
        "data": "lagunas2019: train split fitted, test split scored (3000 triplets, 262 ties, 11800 answers)",
        "command": "python benchmarks/human_space.py " + " ".join(sys.argv[1:]),
        "cpus": os.cpu_count(),
        "load_average_at_end": None,
        "whole_train_split": full,
        "curve": curve,
    }
    result["load_average_at_end"] = [round(x, 2) for x in os.getloadavg()]
    text = json.dumps(result, indent=1)
    print(text)
    if args.json_out:
        atomic_write_json(args.json_out, result)


if __name__ == "__main__":
    main()
