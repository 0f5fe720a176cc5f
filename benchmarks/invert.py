"""Inverse rendering (Eq. 4): the paper's recipe against the toolkit's default on the same grid points.

Renders (or reuses from the render cache) a small stimulus set, builds its manifold, picks
``--points`` grid points inside the hull and inverts the Eq. 3 target at each with both recipes,
interleaved point by point so that drifting CPU contention hits both alike. Prints, per recipe,
the wall seconds per point (start selection, optimisation and the final evaluation render; the
first point also pays for recording the frozen steps) and the final image error (cubic root,
mean over lightings, against a fresh forward render at the stimuli's spp), plus the Eq. 5
(parameter interpolation) error at the same points for reference.

    nice -n 10 .venv/bin/python benchmarks/invert.py [--points 8] [--resolution 128] [--count 16]
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=8)
    parser.add_argument("--count", type=int, default=16, help="materials of the stimulus set")
    parser.add_argument("--resolution", type=int, default=128)
    parser.add_argument("--spp", type=int, default=32)
    parser.add_argument("--geometry", default="sphere")
    parser.add_argument("--work", type=Path, default=Path(tempfile.gettempdir()) / "translucency-bench-invert")
    parser.add_argument("--recipes", default="paper,default")
    parser.add_argument("--json-out", type=Path, help="also write the per-point results here")
    args = parser.parse_args(argv)

    from translucency.manifold.build import build_manifold
    from translucency.manifold.grid import grid_points, invert_at, stimulus_geometry, render_settings
    from translucency.manifold.inverse import InverseRenderer, evaluate_error
    from translucency.manifold.model import load_manifold
    from translucency.stimuli.batch import render_set

    stim = args.work / "stimuli"
    t0 = time.perf_counter()
    render_set(out=stim, count=args.count, geometry=args.geometry, lightings=("front", "side", "back"),
               resolution=args.resolution, spp=args.spp, seed=1, show_progress=False)
    build_manifold(stim, args.work / "manifold")
    print(f"stimulus set + manifold: {time.perf_counter() - t0:.1f} s "
          f"({args.count} materials, {args.geometry}, {args.resolution}px, {args.spp} spp)", flush=True)
    model = load_manifold(args.work / "manifold")
    settings = render_settings(model)
    geometry = stimulus_geometry(settings["stimuli"])
    candidates = grid_points(model, 6)
    pick = np.linspace(0, len(candidates) - 1, min(args.points, len(candidates))).round().astype(int)
    points = candidates[pick]
    recipes = args.recipes.split(",")
    renderers = {r: InverseRenderer(geometry, recipe=r, seed=0) for r in recipes}
    rows = []
    for i, xy in enumerate(points):
        targets = {light: model.image_at(xy, light) for light in model.lightings}
        interp = model.parameters_at(xy, method="samples")
        interp_error = evaluate_error(targets, interp, geometry, spp=settings["spp"], seed=i)
        for r in recipes:
            t = time.perf_counter()
            row = invert_at(model, xy, recipe=r, renderer=renderers[r], seed=i, eval_spp=settings["spp"])
            row.update(wall=time.perf_counter() - t, point=i, interp_error=interp_error)
            rows.append(row)
            print(f"point {i} {r:8s} error {row['image_error']:.4f} (interp {interp_error:.4f}) "
                  f"{row['wall']:.1f} s, {row['iterations']} steps, start {row['start']}", flush=True)
    print()
    print("recipe    points  s/point(mean)  s/point(median)  s/point(excl. first)  mean error  mean interp error")
    summary = {}
    for r in recipes:
        sel = [x for x in rows if x["recipe"] == r]
        walls = np.array([x["wall"] for x in sel])
        errs = np.array([x["image_error"] for x in sel])
        summary[r] = {"seconds_mean": float(walls.mean()), "seconds_median": float(np.median(walls)),
                      "seconds_excl_first": float(walls[1:].mean()) if len(walls) > 1 else float(walls.mean()),
                      "error_mean": float(errs.mean())}
        print(f"{r:8s}  {len(sel):6d}  {walls.mean():13.1f}  {np.median(walls):15.1f}  {summary[r]['seconds_excl_first']:20.1f}"
              f"  {errs.mean():10.4f}  {np.mean([x['interp_error'] for x in sel]):17.4f}")
    if "paper" in summary and "default" in summary:
        p, d = summary["paper"], summary["default"]
        print(f"\nspeed-up (paper / default, mean s/point): {p['seconds_mean'] / d['seconds_mean']:.1f}x; "
              f"excluding the first point: {p['seconds_excl_first'] / d['seconds_excl_first']:.1f}x; "
              f"error default / paper: {d['error_mean'] / p['error_mean']:.3f}")
    print("timings taken on a shared machine (2 cores, other jobs running): compare ratios, not absolutes")
    if args.json_out:
        from translucency._io import atomic_write_text

        atomic_write_text(args.json_out, json.dumps({"rows": rows, "summary": summary}, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
