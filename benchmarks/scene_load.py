"""Seconds to load the optimiser's scenes (``inverse_scene``), as a fit does after
``clear_inverse_scenes``: each lighting's scene at the line search's 64 px, the recipe's 128 px and
128 px batched (four copies), per geometry. A figure, not a test.

Run (from the repository root)::

    nice -n 10 .venv/bin/python benchmarks/scene_load.py [--geometry sphere,PATH] [--rounds 3] [--json-out FILE]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

from _kept import write_summary

from translucency.stimuli.defaults import LIGHTING_NAMES

SIZES = ((64, 1), (128, 1), (128, 4))  # (size, copies)


def load_seconds(geometry: str, rounds: int) -> list[dict]:
    import mitsuba as mi

    mi.set_variant("llvm_ad_rgb")
    from translucency.manifold.inverse.scenes import clear_inverse_scenes, inverse_scene
    from translucency.stimuli.geometry import load_geometry
    from translucency.stimuli.materials import Material

    material, loaded = Material(0.2, 5.0, 0.85, 0.3), load_geometry(geometry)
    inverse_scene(mi, loaded, LIGHTING_NAMES[0], 16, 16, -1, material)  # the process's first load pays its set-up
    rows = []
    for size, copies in SIZES:
        seconds = []
        for _ in range(rounds):
            clear_inverse_scenes()
            for light in LIGHTING_NAMES:
                t0 = time.perf_counter()
                inverse_scene(mi, loaded, light, size, size, -1, material, copies=copies)
                seconds.append(time.perf_counter() - t0)
        rows.append(
            {
                "geometry": Path(geometry).name,
                "size": size,
                "copies": copies,
                "median_s": statistics.median(seconds),
                "min_s": min(seconds),
                "max_s": max(seconds),
                "loads": len(seconds),
            }
        )
        print(
            f"{Path(geometry).name} {size} px x{copies}: median {rows[-1]['median_s']:.4f} s a scene "
            f"(min {rows[-1]['min_s']:.4f}, max {rows[-1]['max_s']:.4f}, {len(seconds)} loads)",
            flush=True,
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--geometry", default="sphere", help="comma-separated geometries (names or mesh paths)")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--json-out", type=Path)
    args = parser.parse_args(argv)
    rows = [row for geometry in args.geometry.split(",") for row in load_seconds(geometry, args.rounds)]
    if args.json_out:
        write_summary(args.json_out, __file__, argv, {"rounds": args.rounds, "rows": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
