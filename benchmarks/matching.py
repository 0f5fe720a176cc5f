"""Wall and CPU seconds of the five metrics on the Lanza et al. 2022 matching images, and their figures.

Each metric computes the 216 distances of ``translucency study evaluate-matching --format lanza2021``
(36 cells x 6 match images, 512 x 512 PNGs decoded to linear) with no cache, then the evaluation
with 1000 participant resamples. One table row per metric, ranked by ``r_human``; the seconds are
the distances' (image reading included). Then the paired difference in ``r_human`` between the
first metric and each other one (the same seed draws the same participant resamples). On a shared machine the wall clock depends on the other
processes, the CPU time much less.

Run (from the repository root)::

    nice -n 10 .venv/bin/python benchmarks/matching.py [--data ../shared/data] [--downsample 1]
        [--metrics cubic_root,anisoshading,ms_ssim,fovvideovdp,lpips] [--threads 0] [--cache DIR]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from translucency.metrics import names  # noqa: E402
from translucency.studies.matching.evaluate import evaluate_matching_study, read_lanza2021_matching  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=REPO.parent / "shared" / "data")
    parser.add_argument("--downsample", type=int, default=1)
    parser.add_argument("--metrics", default=",".join(names()))
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: library default)")
    parser.add_argument("--cache", type=Path, help="keep the distances here (a second run then times the cache)")
    args = parser.parse_args()
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    mset = read_lanza2021_matching(args.data / "lanza2021_dynamic")
    squeeze = args.data / "lpips" / "squeezenet1_1_features.pth"
    rows = []
    t_all = time.perf_counter()
    for metric in [m.strip() for m in args.metrics.split(",") if m.strip()]:
        lpips = {"lpips_net": "squeeze", "lpips_weights": squeeze} if metric == "lpips" else {}
        c0, w0 = time.process_time(), time.perf_counter()
        r = evaluate_matching_study(
            None,
            metric=metric,
            matching_set=mset,
            downsample=args.downsample,
            n_boot=1000,
            seed=0,
            show_progress=False,
            cache_dir=args.cache,
            **lpips,
        )
        rows.append((metric, r, time.perf_counter() - w0, time.process_time() - c0))
        print(f"# {metric}: {r['seconds']:.1f} s wall for {r['distances']['computed']} distances", flush=True)
    rows.sort(key=lambda row: -(row[1]["r_human"] if row[1]["r_human"] is not None else -2))
    print(f"\ndownsample {args.downsample}; {mset.description}")
    print("| metric | r_human [95% CI] | mae_human [95% CI] | r_truth | mae_truth | distances wall s | cpu s |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for metric, r, _wall, cpu in rows:

        def f(name):
            v = r[name]
            ci = r.get(f"{name}_ci")
            s = "nan" if v is None else f"{v:.3f}"
            return s + (f" [{ci[0]:.3f}, {ci[1]:.3f}]" if ci and ci[0] is not None else "")

        print(
            f"| {metric} | {f('r_human')} | {f('mae_human')} | {f('r_truth')} | {f('mae_truth')} | "
            f"{r['seconds']:.1f} | {cpu:.1f} |"
        )
    from translucency.analysis.matching import paired_difference

    best = rows[0]
    for metric, r, _, _ in rows[1:]:
        d, (lo, hi) = paired_difference(best[1]["_result"], r["_result"], "r_human")
        print(
            f"r_human {best[0]} - {metric}: {d:.3f} [{lo:.3f}, {hi:.3f}] (paired over the same participant resamples)"
        )
    r = rows[0][1]
    print(
        f"people: human_r_truth {r['human_r_truth']:.3f} {r['human_r_truth_ci']}, human_mae_truth "
        f"{r['human_mae_truth']:.3f} {r['human_mae_truth_ci']}"
    )
    print(f"total wall {time.perf_counter() - t_all:.1f} s; cores {os.cpu_count()}")


if __name__ == "__main__":
    main()
