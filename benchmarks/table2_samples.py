"""Table 2 at the first batch's samples against Table 2 under the stimuli's noise target (issue 30).

The toolkit method renders Table 2's other geometries at the first batch's spp only
(``Method.table2_first_batch``): its distances are debiased, and render noise adds variance to a
debiased distance, not bias. This measures what that costs on a finished ``translucency reproduce``
run: it renders the named geometries again as the run's stimuli were rendered (the first batch from
the run's render cache, then more samples until the noise target, at most ``max_spp``), builds
their debiased manifolds, and prints the Mantel r of each against the run's reference manifold both
ways, with the render seconds of each.

    .venv/bin/python benchmarks/table2_samples.py RUN --data ../shared/data --cache CACHE \\
        [--geometries sphere] [--json-out FILE]

RUN is the reproduce ``--out`` folder (its ``paper-count.json`` and ``work/``); CACHE its render cache.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("--data", type=Path, required=True, help="the folder with meshes/ (the run's --data)")
    parser.add_argument("--cache", type=Path, required=True, help="the run's render cache")
    parser.add_argument("--geometries", default="sphere", help="comma-separated Table 2 geometries (labels)")
    parser.add_argument("--json-out", type=Path)
    args = parser.parse_args(argv)

    from translucency._io import atomic_write_json
    from translucency.manifold.build import build_manifold
    from translucency.manifold.checks import generality_table
    from translucency.manifold.grid.context import stimulus_scene_options
    from translucency.manifold.io import read_manifold_distances
    from translucency.stimuli.batch import render_stimulus_set
    from translucency.stimuli.io import read_stimulus_set
    from translucency.stimuli.material_renderer import stimulus_set_geometry_spec

    summary = json.loads((args.run / "paper-count.json").read_text())
    work = args.run / "work"
    stim = read_stimulus_set(work / "stimuli")
    table = stim.stimuli
    reference_spec = stimulus_set_geometry_spec(work / "stimuli")  # as the run gave it (match_thickness's key)
    reference = read_manifold_distances(work / "manifold")
    detail = summary["spp_detail"]
    rows = []
    for label in [g.strip() for g in args.geometries.split(",") if g.strip()]:
        spec = (
            str(args.data / "meshes" / f"{label}.obj") if (args.data / "meshes" / f"{label}.obj").is_file() else label
        )
        first = work / "generality" / f"{label}_matched_first_batch"
        out = args.run / "table2-samples" / f"{label}_matched_noise_target"
        t0 = time.perf_counter()
        rendered = render_stimulus_set(
            [stim.material(m) for m in stim.material_ids],
            material_ids=stim.material_ids,
            out=out,
            geometry=spec,
            lightings=sorted(set(table["lighting"]), key=list(table["lighting"]).index),
            resolution=int(summary["resolution"]),
            spp=int(detail["first_batch"]),
            seed=int(summary["seed"]),
            cache_dir=args.cache,
            distribution=stimulus_scene_options(work / "stimuli")["distribution"],
            match_thickness=reference_spec,
            noise_target=float(detail["noise_target"]),
            max_spp=int(detail["max_spp"]),
        )
        seconds = time.perf_counter() - t0
        manifold = out.parent / f"{out.name}_manifold_debiased"
        build_manifold(out, manifold, metric="cubic_root", n_neighbors=5, debias=True)
        matrices = {
            summary["geometry"]: reference,
            f"{label} first batch": read_manifold_distances(first.parent / f"{first.name}_manifold_debiased"),
            f"{label} noise target": read_manifold_distances(manifold),
        }
        t2 = generality_table(matrices, reference=summary["geometry"], permutations=999, seed=int(summary["seed"]))
        by = dict(zip(t2["geometry"], t2["mantel_r"]))
        spp = read_stimulus_set(out).stimuli["spp"]
        rows.append(
            {
                "geometry": label,
                "mantel_r_first_batch": float(by[f"{label} first batch"]),
                "mantel_r_noise_target": float(by[f"{label} noise target"]),
                "summary_table2": summary["table2"].get(label),
                "first_batch_spp": int(detail["first_batch"]),
                "noise_target_spp_median": float(spp.median()),
                "noise_target_seconds": round(seconds, 1),
                "noise_target_rendered": rendered.get("rendered"),
            }
        )
        print(json.dumps(rows[-1]), flush=True)
    result = {
        "command": "python benchmarks/table2_samples.py " + " ".join(argv or sys.argv[1:]),
        "run": str(args.run),
        "materials": int(summary["materials"]),
        "resolution": int(summary["resolution"]),
        # the run's own Table 2 renders, every geometry at the first batch (its phase clock)
        "run_table2_render_seconds": (summary.get("phase_seconds") or {}).get("Table 2 renders"),
        "geometries": list(summary["table2"]),
        "rows": rows,
    }
    if args.json_out:
        atomic_write_json(args.json_out, result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
