"""A common-seed loss's renders as one batched call against a call each, and what a loaded scene costs every render (issue 29).

Part 1 (``calls``): for each use of :class:`~translucency.manifold.inverse.search.CommonSeedLoss`
(two 32-spp halves at 64 px, the line search's and the polish's; two 16-spp halves at 128 px, the
polish check's, also as the batched recipe renders them: four copies of 8 spp, two per half; four
8-spp quarters at 128 px, the acceptance test's), the seconds per lighting of a call
per render against one call of the scene of :func:`~translucency.manifold.inverse.scenes.batched_scene_dict`,
alternating round by round in one process (both scenes loaded throughout).

Part 2 (``loaded``): the seconds of one 64-px 32-spp render of the fit's own three scenes, first
with only them loaded, then after each further set of three scenes (128 px; 128 px batched) is
loaded into the process: Dr.Jit traces each virtual call over the registered objects of every
loaded scene, so a scene that is loaded and not rendered still costs every render.

    .venv/bin/python benchmarks/batched_renders.py [--geometry sphere] [--rounds 10] [--json-out FILE]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from _kept import write_summary

from translucency.stimuli.defaults import LIGHTING_NAMES as LIGHTINGS

USES = [  # (label, size, renders, spp per render, copies in the batched scene)
    ("line search / polish halves", 64, 2, 32, 2),
    ("polish check halves", 128, 2, 16, 2),
    ("polish check halves, as the recipe batches them", 128, 2, 16, 4),
    ("acceptance quarters", 128, 4, 8, 4),
]


def _setup(geometry: str):
    import mitsuba as mi

    mi.set_variant("llvm_ad_rgb")
    from translucency.manifold.inverse import latent_from_material
    from translucency.manifold.inverse.scenes import inverse_scene, set_latents
    from translucency.stimuli.geometry import load_geometry
    from translucency.stimuli.materials import Material

    material = Material(0.2, 5.0, 0.85, 0.3)
    latent = latent_from_material(material)
    loaded_geometry = load_geometry(geometry)

    def scene(light: str, size: int, copies: int = 1):
        loaded = inverse_scene(mi, loaded_geometry, light, size, size, -1, material, copies=copies)
        set_latents(mi, loaded[1], latent)
        return loaded

    return mi, scene


def calls_against_batched(geometry: str, rounds: int) -> list[dict]:
    import numpy as np

    mi, scene = _setup(geometry)
    rows = []
    for label, size, renders, spp, copies in USES:
        plain = {light: scene(light, size) for light in LIGHTINGS}
        batched = {light: scene(light, size, copies) for light in LIGHTINGS}
        for light in LIGHTINGS:  # compile (or load from Dr.Jit's cache) before timing
            np.asarray(mi.render(*plain[light], spp=spp, seed=1))
            np.asarray(mi.render(*batched[light], spp=spp * renders // copies, seed=1))
        seconds = {"calls": 0.0, "batched": 0.0}
        for r in range(rounds):
            for light in LIGHTINGS:
                t0 = time.perf_counter()
                for k in range(renders):
                    np.asarray(mi.render(*plain[light], spp=spp, seed=10 * r + k))
                t1 = time.perf_counter()
                np.asarray(mi.render(*batched[light], spp=spp * renders // copies, seed=10 * r))
                seconds["calls"] += t1 - t0
                seconds["batched"] += time.perf_counter() - t1
        per = {k: v / (rounds * len(LIGHTINGS)) for k, v in seconds.items()}
        rows.append({"use": label, "size": size, "renders": renders, "spp": spp, "copies": copies, **per})
        print(
            f"{label} ({size} px, {renders} x {spp} spp, batched as {copies} copies): "
            f"{per['calls']:.4f} s a call each, {per['batched']:.4f} s batched per lighting "
            f"({per['batched'] / per['calls']:.3f})",
            flush=True,
        )
    return rows


def loaded_scenes(geometry: str, rounds: int) -> list[dict]:
    import numpy as np

    mi, scene = _setup(geometry)
    own = {light: scene(light, 64) for light in LIGHTINGS}

    def seconds_per_render() -> float:
        for light in LIGHTINGS:
            np.asarray(mi.render(*own[light], spp=32, seed=1))
        t0 = time.perf_counter()
        for r in range(rounds):
            for light in LIGHTINGS:
                np.asarray(mi.render(*own[light], spp=32, seed=r))
        return (time.perf_counter() - t0) / (rounds * len(LIGHTINGS))

    rows = [{"loaded": "the fit's three 64-px scenes", "scenes": 3, "seconds": seconds_per_render()}]
    for label, size, copies in [("+ three at 128 px", 128, 1), ("+ three at 128 px batched (4 copies)", 128, 4)]:
        for light in LIGHTINGS:
            np.asarray(mi.render(*scene(light, size, copies), spp=4, seed=1))
        rows.append({"loaded": label, "scenes": rows[-1]["scenes"] + 3, "seconds": seconds_per_render()})
    for row in rows:
        print(f"64-px 32-spp render with {row['scenes']} scenes loaded ({row['loaded']}): {row['seconds']:.4f} s")
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--geometry", default="sphere")
    parser.add_argument("--rounds", type=int, default=10)
    parser.add_argument("--part", choices=["calls", "loaded"], help=argparse.SUPPRESS)
    parser.add_argument("--json-out", type=Path)
    args = parser.parse_args(argv)
    if args.part:  # one part in this process (its own scenes only)
        rows = (calls_against_batched if args.part == "calls" else loaded_scenes)(args.geometry, args.rounds)
        print("ROWS", json.dumps(rows))
        return 0
    parts = {}
    for part in ("calls", "loaded"):  # each part in a fresh process: the other's scenes would slow it
        done = subprocess.run(
            [sys.executable, __file__, "--part", part, "--geometry", args.geometry, "--rounds", str(args.rounds)],
            capture_output=True,
            text=True,
        )
        if done.returncode:
            print(done.stderr, file=sys.stderr)
            return done.returncode
        lines = done.stdout.splitlines()
        print("\n".join(line for line in lines if not line.startswith("ROWS ")), flush=True)
        parts[part] = json.loads(next(line for line in lines if line.startswith("ROWS "))[5:])
    if args.json_out:
        write_summary(args.json_out, __file__, argv, {"geometry": args.geometry, "rounds": args.rounds, **parts})
    return 0


if __name__ == "__main__":
    sys.exit(main())
