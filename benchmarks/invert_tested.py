"""Recipes judged by the paired tests of issue 29: cost in units, per-point verdicts, a grid-wide Wilcoxon.

On a stimulus set (rendered into ``--work`` on first use, or an existing manifold with
``--manifold``), at ``--points`` grid points spread over the hull (those of ``benchmarks/invert.py``
for the sphere benchmark: 12 of a 6 x 6 grid), every recipe of ``--recipes`` inverts the Eq. 3
target (interleaved point by point, so that drifting load hits them alike), and then

* **cost**: each point's wall seconds of :func:`translucency.manifold.grid.invert_at` (the fit and
  its two evaluation renders) in **units**: one material's plain 3-rig forward render at 32 spp at
  the stimuli's size, a 4-material plain Mitsuba loop's seconds / 4 (``invert_profile.py``'s
  ``reference_loop``), measured in the same process before the first point (the unit of every
  point's figure) and after the last (recorded beside it, to show how far the machine drifted
  during the run); and the kernels the point compiled (Dr.Jit's kernel history: 0 once
  the process, or the on-disk cache, has them);
* **judge**: the returned parameters and the Eq. 5 parameters, each rendered with the debiased
  estimator (:func:`~translucency.manifold.inverse.evaluate_error_debiased`, two halves of
  ``--judge-spp``) under ``--judge-seeds`` fresh seeds shared by the two (common random numbers;
  none a seed of the fit, the evaluation or the selection), then per point a two-sided paired
  t-test at ``--alpha`` (:func:`translucency.analysis.figure3.judge_differences`) and over the
  points a Wilcoxon signed-rank test with the median difference and its bootstrap interval
  (:func:`~translucency.analysis.figure3.grid_wilcoxon`). Where a recipe returned its start the
  difference is 0 without a render. The optimiser's own result (``optimizer``, which an
  acceptance test may have refused) is judged the same way where it differs from the returned
  parameters, so that what the test kept out stays visible.

With more than one recipe, each fit starts with only its own recipe's optimiser scenes loaded
(:func:`~translucency.manifold.inverse.scenes.clear_inverse_scenes`; it loads them again inside
its timed seconds: 0.02 s a sphere scene, 0.09-0.10 s a Lucy scene, ``benchmarks/scene_load.py``):
every loaded scene slows every render of the process, so
recipes that load different scenes (the batched recipe's four-copy scenes against the 128-px
scene) would otherwise slow each other (``--shared-scenes``: keep them all, as runs before
2026-12-25's second session did).

The JSON (``--json-out``) is rewritten after every point and judgement, and a rerun with the same
file skips what it holds (a killed run resumes).

    nice -n 5 .venv/bin/python benchmarks/invert_tested.py --work DIR [--count 16] [--geometry sphere]
        [--resolution 128] [--spp 32] [--points 12] [--grid 6] [--recipes verified,polished]
        [--judge-seeds 4] [--judge-spp 128] [--alpha 0.05] [--json-out FILE]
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

sys.path.insert(0, str(Path(__file__).resolve().parent))


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, required=True, help="folder of the stimulus set and manifold")
    parser.add_argument("--manifold", type=Path, help="an existing manifold folder (default WORK/manifold)")
    parser.add_argument("--count", type=int, default=16)
    parser.add_argument("--geometry", default="sphere")
    parser.add_argument("--resolution", type=int, default=128)
    parser.add_argument("--spp", type=int, default=32)
    parser.add_argument("--points", type=int, default=12)
    parser.add_argument("--grid", type=int, default=6, help="grid size whose inside points are spread over")
    parser.add_argument("--only", help="comma-separated indices of the points to run")
    parser.add_argument("--recipes", default="verified,polished")
    parser.add_argument("--judge-seeds", type=int, default=4)
    parser.add_argument("--judge-spp", type=int, default=128)
    parser.add_argument("--alpha", type=float, default=0.05)
    parser.add_argument("--no-judge", action="store_true", help="invert only")
    parser.add_argument(
        "--warmup", action="store_true", help="one untimed fit (another seed) before the first timed point"
    )
    parser.add_argument(
        "--shared-scenes",
        action="store_true",
        help="keep every recipe's optimiser scenes loaded through the run (each fit then renders beside all of them)",
    )
    parser.add_argument(
        "--eval-workers",
        type=int,
        default=2,
        help="render processes for the evaluations and the judge (1: in the fit's process, one thread)",
    )
    parser.add_argument(
        "--extrapolated",
        action="store_true",
        help="judge from four quarters of --judge-spp per seed: the debiased verdicts (its two halves) and the "
        "Jensen-extrapolated ones (evaluate_error_extrapolated), from the same renders",
    )
    parser.add_argument(
        "--reuse",
        metavar="FILE:RECIPE[,RECIPE]",
        help="take these recipes' fits (parameters, units, as that run measured them) from a kept run's JSON and "
        "only judge them here (a fit is determined by the point's seed up to its renders' unordered film adds, "
        "about 1e-7 in the parameters)",
    )
    parser.add_argument("--json-out", type=Path, required=True)
    parser.add_argument(
        "--markdown",
        type=Path,
        help="write the tables of JSON_OUT (a kept run) to this Markdown file and exit: nothing is rendered",
    )
    return parser


def _fmt(value, digits=3) -> str:
    try:
        value = float(value)
    except (TypeError, ValueError):
        return str(value)
    return "n/a" if not np.isfinite(value) else f"{value:.{digits}g}" if abs(value) < 1e-3 else f"{value:.{digits}f}"


def markdown(data: dict) -> str:
    """The kept run's tables: cost and verdicts per recipe, then every point."""
    scale = data["scale"]
    units = ", ".join(f"{u['when']} {u['seconds']:.2f} s" for u in data.get("units", []))
    lines = [
        "<!-- generated by benchmarks/invert_tested.py --markdown from its kept JSON; do not edit -->",
        f"Scale: {scale.get('materials')} materials, {scale['size'][0]} x {scale['size'][1]} px, {scale['spp']} spp "
        f"stimuli; {scale['points']} points of a {scale['grid']} x {scale['grid']} grid; judge: "
        f"{scale['judge_seeds']} common seeds per point at {scale['judge_spp']} spp "
        f"({scale.get('judge_renders', 'two halves')}); evaluations on {scale.get('eval_workers', 1)} render process(es); "
        f"{scale['cores']} cores. Unit (one material's plain 3-rig 32-spp forward render): {units}.",
        "",
        "Commands, in order: " + "; ".join(f"`{c}`" for c in data.get("commands", [data["command"]])),
        "",
        "| recipe | judge | points | units per point (mean / median) | returned the start | judged below / tie / "
        "above Eq. 5 (alpha) | Wilcoxon p (two-sided / one-sided) | median difference [95 % interval] | "
        "the optimiser's own result: below / tie / above |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for recipe, s in data["summary"].items():
        for judge, label in (("debiased", ""), ("extrapolated", "_extrapolated")):
            j, o = s.get(f"judged_returned{label}"), s.get(f"judged_optimizer{label}")
            if not j:
                continue
            w = j["wilcoxon"]
            reused = [r for r in data["rows"] if r["recipe"] == recipe and r.get("reused_from")]
            cost = f"{s['units_mean']:.1f} / {s['units_median']:.1f}" + (" (reused fits: that run's)" if reused else "")
            lines.append(
                f"| `{recipe}` | {judge} | {s['points']} | {cost} | "
                f"{s['returned'].get('eq5', 0)} | {j['below']} / {j['tie']} / {j['above']} ({j['alpha']}) | "
                f"{_fmt(w['p_value'], 3)} / {_fmt(w['p_value_less'], 3)} | {w['median_difference']:+.4f} "
                f"[{w['median_low']:+.4f}, {w['median_high']:+.4f}] | "
                + (f"{o['below']} / {o['tie']} / {o['above']}" if o else "")
                + " |"
            )
    lines += [
        "",
        "| point | recipe | units | returned | plain 32 spp: Eq. 5 / optimiser | acceptance p | judged: returned "
        "- Eq. 5 (p) | judged: optimiser - Eq. 5 (p) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    per = {
        (recipe, what): {v["point"]: v for v in s.get(f"judged_{what}", {}).get("per_point", [])}
        for recipe, s in data["summary"].items()
        for what in ("returned", "optimizer")
    }
    for row in sorted(data["rows"], key=lambda r: (r["point"], r["recipe"])):
        acc = row.get("acceptance") or {}
        cells = []
        for what in ("returned", "optimizer"):
            v = per.get((row["recipe"], what), {}).get(row["point"])
            cells.append(f"{v['difference']:+.4f} ({_fmt(v['p_value'], 2)}, {v['verdict']})" if v else "")
        lines.append(
            f"| {row['point']} | `{row['recipe']}` | {row['units']:.1f} | {row['returned']} | "
            f"{row['eq5_error']:.3f} / {row['optimizer_error']:.3f} | "
            f"{_fmt(acc.get('p_value'), 2) if acc else ''} | {cells[0]} | {cells[1]} |"
        )
    return "\n".join(lines) + "\n"


def _judge(
    targets, a, b, context, spp: int, seeds: list[int], extrapolated: bool = False, cache: dict | None = None
) -> dict[str, list]:
    """Per seed, ``(error of a, error of b)`` with the seed's renders for both: ``debiased`` (two
    halves) and, with ``extrapolated``, ``extrapolated`` from the same four quarters. ``cache``
    keeps b's errors by seed (b is the point's Eq. 5 for every judgement of a row: the same bits)."""
    from translucency.manifold.inverse import evaluate_error_debiased, evaluate_error_extrapolated

    names = ("debiased", "extrapolated") if extrapolated else ("debiased",)
    if a == b:  # the same parameters under the same seeds: the same bits
        return {name: [(0.0, 0.0) for _ in seeds] for name in names}
    kw = dict(spp=spp, **context.evaluation)

    def errors(material, seed):
        if extrapolated:
            return evaluate_error_extrapolated(targets, material, context.geometry, seed=seed, **kw)
        return (evaluate_error_debiased(targets, material, context.geometry, seed=seed, **kw),)

    cache = {} if cache is None else cache
    pairs = []
    for s in seeds:
        if s not in cache:
            cache[s] = errors(b, s)
        pairs.append((errors(a, s), cache[s]))
    return {name: [(ea[i], eb[i]) for ea, eb in pairs] for i, name in enumerate(names)}


#: The judgements a row may hold: the key suffix and its name in the summary.
JUDGES = {"": "", "_x": "_extrapolated"}


def _summaries(data: dict, alpha: float) -> dict:
    import pandas as pd

    from translucency.analysis.figure3 import grid_wilcoxon, judge_differences, verdict_counts

    out = {}
    for recipe in data["recipes"]:
        rows = [r for r in data["rows"] if r["recipe"] == recipe]
        if not rows:
            continue
        units = [r["units"] for r in rows]
        summary = {
            "points": len(rows),
            "units_mean": float(np.mean(units)),
            "units_median": float(np.median(units)),
            "wall_mean": float(np.mean([r["wall"] for r in rows])),
            "returned": {v: sum(r["returned"] == v for r in rows) for v in ("optimizer", "eq5")},
            "kernels_compiled_per_point": [r["kernels_compiled"] for r in rows],
        }
        for what, (suffix, label) in ((w, j) for w in ("returned", "optimizer") for j in JUDGES.items()):
            judged = [r for r in rows if r.get(f"judge_{what}{suffix}")]
            if not judged:
                continue
            frame = pd.DataFrame(
                [
                    {"point": r["point"], "eq5": e, "inverse": i}
                    for r in judged
                    for e, i in (pair[::-1] for pair in r[f"judge_{what}{suffix}"])
                ]
            )
            verdicts = judge_differences(frame, alpha=alpha)
            summary[f"judged_{what}{label}"] = {
                **verdict_counts(verdicts),
                "alpha": alpha,
                "wilcoxon": grid_wilcoxon(verdicts).to_dict(),
                "per_point": verdicts.to_dict(orient="records"),
            }
        out[recipe] = summary
    return out


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    if args.markdown:
        text = markdown(json.loads(args.json_out.read_text()))
        tmp = args.markdown.with_suffix(".tmp")
        tmp.write_text(text)
        tmp.replace(args.markdown)
        return 0

    import drjit as dr

    from invert_profile import Kernels, reference_loop
    from translucency.manifold.build import build_manifold
    from translucency.manifold.grid import grid_points, invert_at, point_targets, render_context
    from translucency.manifold.inverse import evaluate_error, evaluation_seed, get_recipe
    from translucency.manifold.inverse.baselines import BASELINE_RECIPES
    from translucency.manifold.inverse.scenes import clear_inverse_scenes
    from translucency.manifold.model import load_manifold
    from translucency.reports.steps.reproduction import judge_seeds
    from translucency.stimuli.io import read_stimulus_set
    from translucency.stimuli.materials import Material

    mdir = args.manifold or args.work / "manifold"
    if not (mdir / "coords.csv").is_file() and args.manifold is None:
        from translucency.stimuli.batch import render_set

        t0 = time.perf_counter()
        render_set(
            out=args.work / "stimuli",
            count=args.count,
            geometry=args.geometry,
            lightings=("front", "side", "back"),
            resolution=args.resolution,
            spp=args.spp,
            seed=1,
            show_progress=False,
        )
        build_manifold(args.work / "stimuli", mdir)
        print(f"stimulus set + manifold: {time.perf_counter() - t0:.1f} s", flush=True)
    model = load_manifold(mdir)
    # the evaluations' and the judge's renders as pool jobs (the same bits, every core)
    context = replace(render_context(model), workers=args.eval_workers)
    candidates = grid_points(model, args.grid)
    pick = np.linspace(0, len(candidates) - 1, min(args.points, len(candidates))).round().astype(int)
    points = candidates[pick]
    recipes = args.recipes.split(",")
    named = {r: BASELINE_RECIPES.get(r) or get_recipe(r) for r in recipes}
    data = json.loads(args.json_out.read_text()) if args.json_out.is_file() else {}
    data.setdefault("rows", [])
    data.update(
        recipes=recipes,
        scale={
            "manifold": str(mdir),
            "materials": int(read_stimulus_set(context.stimuli).stimuli["material_id"].nunique()),
            "size": [context.width, context.height],
            "spp": context.spp,
            "grid": args.grid,
            "points": int(len(points)),
            "judge_seeds": args.judge_seeds,
            "judge_spp": args.judge_spp,
            "judge_renders": "four quarters (debiased and extrapolated)" if args.extrapolated else "two halves",
            "cores": os.cpu_count(),
            "eval_workers": args.eval_workers,
        },
    )
    # every invocation, in order (a resumed or re-summarised run adds one); the first made the JSON
    data.setdefault("commands", []).append(
        "python benchmarks/invert_tested.py " + " ".join(argv if argv is not None else sys.argv[1:])
    )
    data.setdefault("command", data["commands"][0])

    def save() -> None:
        data["summary"] = _summaries(data, args.alpha)
        tmp = args.json_out.with_suffix(".tmp")
        tmp.write_text(json.dumps(data, indent=1, default=str))
        tmp.replace(args.json_out)

    unit_before = reference_loop(context.geometry, max(context.width, context.height), spp=32)
    data.setdefault("units", []).append({"when": "before", "seconds": unit_before})
    print(f"unit (one material's plain 3-rig 32-spp forward render): {unit_before:.2f} s", flush=True)
    kernels = Kernels(dr)
    if args.warmup:  # one untimed fit, so that the first timed point does not pay the process's first renders
        invert_at(model, points[0], recipe=named[recipes[0]], context=context, seed=10_000)
    if args.reuse:
        source, _, reused = args.reuse.partition(":")
        have = {(r["point"], r["recipe"]) for r in data["rows"]}
        for row in json.loads(Path(source).read_text())["rows"]:
            if (
                row["recipe"] in reused.split(",")
                and row["recipe"] in recipes
                and (row["point"], row["recipe"]) not in have
            ):
                kept = {k: v for k, v in row.items() if not k.startswith("judge_")}
                data["rows"].append({**kept, "reused_from": source})
    done = {(r["point"], r["recipe"]) for r in data["rows"] if r.get("judge_returned") or args.no_judge}
    order = [int(k) for k in args.only.split(",")] if args.only else range(len(points))
    for i in order:
        xy = points[i]
        targets = point_targets(model, xy)
        eq5 = model.parameters_at(xy, method="samples")
        eq5_error = None
        for recipe in recipes:
            if (i, recipe) in done:
                continue
            fitted = [r for r in data["rows"] if (r["point"], r["recipe"]) == (i, recipe)]
            if fitted:  # reused from a kept run (--reuse): judge it only
                row = fitted[0]
                data["rows"].remove(row)
            else:
                if eq5_error is None:
                    eq5_error = evaluate_error(
                        targets, eq5, context.geometry, spp=context.spp, seed=evaluation_seed(i), **context.evaluation
                    )
                if len(recipes) > 1 and not args.shared_scenes:
                    clear_inverse_scenes()
                kernels.read()
                t, c = time.perf_counter(), time.process_time()
                row = invert_at(model, xy, recipe=named[recipe], context=context, seed=i, interp_error=eq5_error)
                dr.sync_thread()
                wall = time.perf_counter() - t
                row.pop("loss_history", None)
                row.update(
                    point=i,
                    recipe=recipe,
                    wall=wall,
                    cpu=time.process_time() - c,
                    units=wall / unit_before,
                    kernels_compiled=kernels.read()["compiled"],
                )
            if not args.no_judge:
                renders = 4 if args.extrapolated else 2
                seeds = judge_seeds(i, args.judge_seeds, named[recipe], len(model.lightings), renders=renders)
                returned = Material.from_mapping({p: row[p] for p in ("roughness", "sigma_t", "albedo", "g")})
                optimum = Material.from_mapping(row["optimizer"])
                row["judge_seeds"] = seeds
                eq5_judged: dict = {}
                judge = dict(spp=args.judge_spp, seeds=seeds, extrapolated=args.extrapolated, cache=eq5_judged)
                judged = {"returned": _judge(targets, returned, eq5, context, **judge)}
                if optimum != returned:
                    judged["optimizer"] = _judge(targets, optimum, eq5, context, **judge)
                else:
                    judged["optimizer"] = judged["returned"]
                for what, by_judge in judged.items():
                    row[f"judge_{what}"] = by_judge["debiased"]
                    if "extrapolated" in by_judge:
                        row[f"judge_{what}_x"] = by_judge["extrapolated"]
            data["rows"].append(row)
            save()
            judged = row.get("judge_returned") or []
            diff = np.mean([a - b for a, b in judged]) if judged else float("nan")
            print(
                f"point {i} {recipe:9s} {row['wall']:6.1f} s = {row['units']:5.1f} units, returned {row['returned']:9s} "
                f"eq5 {row['eq5_error']:.3f} opt {row['optimizer_error']:.3f}; judged returned - eq5 {diff:+.4f}; "
                f"phases {row.get('phase_seconds')}",
                flush=True,
            )
    unit_after = reference_loop(context.geometry, max(context.width, context.height), spp=32)
    data["units"].append({"when": "after", "seconds": unit_after})
    save()
    for recipe, s in data["summary"].items():
        print(
            f"\n{recipe}: {s['points']} points, {s['units_mean']:.1f} units/point (unit {unit_before:.2f} s before, "
            f"{unit_after:.2f} s after), returned {s['returned']}"
        )
        for what in ("returned", "optimizer"):
            j = s.get(f"judged_{what}")
            if j:
                w = j["wilcoxon"]
                print(
                    f"  {what}: below {j['below']} tie {j['tie']} above {j['above']} at alpha {j['alpha']}; "
                    f"Wilcoxon p {w['p_value']:.4g} (one-sided {w['p_value_less']:.4g}), median difference "
                    f"{w['median_difference']:+.4f} [{w['median_low']:+.4f}, {w['median_high']:+.4f}]"
                )
    return 0


if __name__ == "__main__":
    sys.exit(main())
