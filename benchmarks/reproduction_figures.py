"""Figures 3 and 4 of docs/reproduction.md from the grid point files of a `report --method both` run
(its report was not written: the run was stopped before the last inversions).

    python benchmarks/reproduction_figures.py docs/reproduction  # reads /tmp/wt12/run/out/work
    python benchmarks/reproduction_figures.py docs/reproduction WORK  # WORK/manifold and, if there, WORK/manifold_debiased_log
"""
import json, glob, sys
from pathlib import Path
import pandas as pd
from translucency.manifold.model import load_manifold
from translucency.reports.manifold import figure_grid_error, figure_reduced_parameters

out = Path(sys.argv[1])
work = Path(sys.argv[2] if len(sys.argv) > 2 else "/tmp/wt12/run/out/work")
for folder, recipe, name in (("manifold", "paper", "paper"), ("manifold_debiased_log", "debiased", "toolkit")):
    if not (work / folder).is_dir():  # e.g. a copy of a `--method paper` run's manifold alone
        continue
    rows = [json.load(open(f)) for f in sorted(glob.glob(str(work / folder / "grid_points" / "*.json")))]
    frame = pd.DataFrame([r for r in rows if r["method"] == "interp" or r.get("recipe") == recipe])
    frame["point"] = range(len(frame))
    model = load_manifold(work / folder)
    suffix = "" if name == "paper" else "_toolkit"
    figure_grid_error(model, frame, out / f"manifold_fig3{suffix}.png")
    figure_reduced_parameters(model, frame, out / f"manifold_fig4{suffix}.png", method="interp")
    print(name, frame.groupby("method")["image_error"].agg(["mean", "count"]).to_dict())
