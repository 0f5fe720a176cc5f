"""Editor preview: how soon is it clean, with and without denoising the progressive frames? (issues 22, 35)

For N Halton materials (seed 1) x the given lightings on a geometry at the editor's 128 px, the
preview's batches (4, 4, 8, 16, 32, ... spp: totals 4, 8, 16, ... up to ``--max-spp``, seeds 0, 1,
2, ... as :class:`translucency.editor.preview.PreviewWorker` renders them, on one Dr.Jit thread) are
accumulated; after each batch the frame's error to a reference render (``--reference-spp``, other
seeds) is measured as the cubic root distance over the median distance D between different
materials' references under the same lighting (the noise ratio of docs/noise.md). "Clean" is a
ratio at or below ``--target``. Each frame is measured raw and denoised with OIDN (pyoidn) three
ways: colour only, albedo, albedo + normal (feature buffers rendered once per material at 16 spp,
their time counted). Printed: per way, the median over stimuli of the seconds until the first clean
frame (render + feature + denoise time; a stimulus never clean within --max-spp counts as not
reached), and the ratio raw / denoised.

All of it is done once per film filter of ``--rfilters`` (default ``gaussian,box``: the stimuli's
and the preview's since issue 35), each against references rendered with that filter, in one run,
so that "before" (gaussian, raw) and "after" (box, denoised) are timed under the same load; the
summary prints after / before.

    nice -n 10 .venv/bin/python benchmarks/preview_denoise.py [--materials 4] [--lightings front,back]
        [--geometry sphere] [--resolution 128] [--max-spp 256] [--reference-spp 1024] [--target 0.15]
        [--rfilters gaussian,box] [--json-out FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from translucency._io import atomic_write_text


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--materials", type=int, default=4)
    parser.add_argument("--lightings", default="front,back")
    parser.add_argument("--geometry", default="sphere")
    parser.add_argument("--resolution", type=int, default=128)
    parser.add_argument("--max-spp", type=int, default=256)
    parser.add_argument("--reference-spp", type=int, default=1024)
    parser.add_argument("--target", type=float, default=0.15)
    parser.add_argument("--rfilters", default="gaussian,box")
    parser.add_argument("--json-out", type=Path)
    args = parser.parse_args()

    from translucency.stimuli import sample_materials

    materials = sample_materials(args.materials, seed=1)
    lightings = args.lightings.split(",")
    t_start = time.perf_counter()
    figures = {
        "command": "python benchmarks/preview_denoise.py " + " ".join(sys.argv[1:]),
        "materials": len(materials),
        "lightings": lightings,
        "geometry": args.geometry,
        "resolution": args.resolution,
        "max_spp": args.max_spp,
        "reference_spp": args.reference_spp,
        "target": args.target,
        "filters": {},
    }
    for rfilter in args.rfilters.split(","):
        figures["filters"][rfilter] = measure(args, materials, lightings, rfilter)
    filters = figures["filters"]
    if {"gaussian", "box"} <= set(filters):
        before = filters["gaussian"]["ways"]["raw"]["median_seconds_to_clean"]
        after = {w: v["median_seconds_to_clean"] for w, v in filters["box"]["ways"].items()}
        figures["box_over_gaussian_raw"] = {w: (t / before if before > 0 else float("nan")) for w, t in after.items()}
        print(
            "\nmedian s to clean, box over gaussian raw (today's preview): "
            + ", ".join(f"{w} {r:.2f}" for w, r in figures["box_over_gaussian_raw"].items())
        )
    figures["load_average"] = round(os.getloadavg()[0], 2)
    figures["wall_s"] = round(time.perf_counter() - t_start, 1)
    if args.json_out:
        atomic_write_text(args.json_out, json.dumps(figures, indent=2, default=float) + "\n")


def measure(args, materials, lightings, rfilter: str) -> dict:
    """The figures of one film filter: references, the progressive frames raw and denoised three ways."""
    from concurrent.futures import ThreadPoolExecutor

    from translucency.metrics.cubic_root import cubic_root_distance
    from translucency.stimuli.denoise import denoise_image, render_features
    from translucency.stimuli.material_renderer import MaterialRenderer
    from translucency.stimuli.workers import default_workers

    renderer = MaterialRenderer(args.geometry, resolution=args.resolution, spp=4, workers=1, rfilter=rfilter)
    # References in a pool of every core: 4 parts of reference_spp / 4 with seeds no batch uses.
    pooled = MaterialRenderer(
        args.geometry, resolution=args.resolution, spp=4, workers=default_workers(), rfilter=rfilter
    )
    jobs = [(m, l, part) for m in materials for l in lightings for part in range(4)]
    with ThreadPoolExecutor(default_workers()) as threads:
        parts = list(
            threads.map(lambda j: pooled.render(j[0], j[1], spp=args.reference_spp // 4, seed=10_000 + j[2]), jobs)
        )
    reference = {}
    for (m, l, _part), image in zip(jobs, parts):
        reference.setdefault((m, l), []).append(image)
    reference = {k: np.mean(v, axis=0) for k, v in reference.items()}
    scale = {
        l: float(
            np.median(
                [
                    cubic_root_distance(reference[(a, l)], reference[(b, l)])
                    for i, a in enumerate(materials)
                    for b in materials[i + 1 :]
                ]
            )
        )
        for l in lightings
    }
    renderer.render(materials[0], lightings[0], spp=4, seed=0)  # warm the kernel (a preview server does at start)
    denoise_image(reference[(materials[0], lightings[0])])  # and OIDN (its first call loads the model)

    ways = ("raw", "none", "albedo", "albedo+normal")
    reached: dict[str, list[float]] = {w: [] for w in ways}
    per_spp: dict[str, dict[int, list[float]]] = {w: {} for w in ways}
    change: dict[str, dict[int, list[float]]] = {w: {} for w in ways}  # mean |denoised - raw|, per total spp
    denoise_seconds: list[float] = []
    feature_seconds: list[float] = []
    for m in materials:
        for l in lightings:
            t0 = time.perf_counter()
            albedo, normal = render_features(renderer.scene(m, l), spp=16, seed=0)
            t_features = time.perf_counter() - t0
            feature_seconds.append(t_features)
            accum, total, seconds, batch = None, 0, 0.0, 0
            first_clean: dict[str, float] = {}
            while total < args.max_spp:
                spp = 4 if total == 0 else total
                t0 = time.perf_counter()
                image = renderer.render(m, l, spp=spp, seed=batch)
                seconds += time.perf_counter() - t0
                accum = image if accum is None else (accum * total + image * spp) / (total + spp)
                total += spp
                batch += 1
                for way in ways:
                    t0 = time.perf_counter()
                    if way == "raw":
                        frame = accum
                    else:
                        frame = denoise_image(
                            accum,
                            albedo=albedo if way != "none" else None,
                            normal=normal if way == "albedo+normal" else None,
                        )
                    spent_denoising = time.perf_counter() - t0
                    if way == "none":
                        denoise_seconds.append(spent_denoising)
                    # A preview denoises only the frame it shows, so the time is this frame's
                    # render total plus one denoise (and the feature buffers once).
                    spent = seconds + spent_denoising + (t_features if way in ("albedo", "albedo+normal") else 0.0)
                    ratio = cubic_root_distance(frame, reference[(m, l)]) / scale[l]
                    change[way].setdefault(total, []).append(float(np.mean(np.abs(frame - accum))))
                    if way == "raw":
                        change.setdefault("raw_noise", {}).setdefault(total, []).append(
                            float(np.mean(np.abs(accum - reference[(m, l)])))
                        )
                    per_spp[way].setdefault(total, []).append(ratio)
                    if ratio <= args.target and way not in first_clean:
                        first_clean[way] = spent
            for way in ways:
                reached[way].append(first_clean.get(way, np.inf))

    # The filter itself, on plain Gaussian noise of the renders' level: does it denoise at all here?
    rng = np.random.default_rng(0)
    noise = np.clip(0.5 + 0.3 * rng.standard_normal((args.resolution, args.resolution, 3)), 0, None).astype(np.float32)
    gaussian = {"std_before": float(noise.std()), "std_after": float(denoise_image(noise).std())}
    figures = {
        "rfilter": rfilter,
        "noise_scale": scale,
        "gaussian_noise_check": gaussian,
        "median_denoise_seconds": float(np.median(denoise_seconds)),
        "median_feature_seconds": float(np.median(feature_seconds)),
        "mean_abs_change_by_spp": {
            w: {spp: float(np.mean(v)) for spp, v in sorted(c.items())} for w, c in change.items()
        },
        "ways": {},
    }
    print(
        f"\n# film filter {rfilter}: {len(materials)} materials x {lightings} on {args.geometry} at "
        f"{args.resolution} px; reference {args.reference_spp} spp; clean = cubic root distance / D <= "
        f"{args.target} (D: {scale})"
    )
    print("way            median s to clean  clean within max-spp  ratio raw/way   median ratio per total spp")
    raw_median = float(np.median(reached["raw"]))
    for way in ways:
        median = float(np.median(reached[way]))
        curve = {spp: round(float(np.median(v)), 3) for spp, v in sorted(per_spp[way].items())}
        figures["ways"][way] = {
            "median_seconds_to_clean": median,
            "seconds_to_clean": reached[way],
            "clean": int(np.isfinite(reached[way]).sum()),
            "stimuli": len(reached[way]),
            "median_ratio_by_spp": curve,
        }
        print(
            f"{way:14s} {median:17.2f}  {int(np.isfinite(reached[way]).sum()):3d} of {len(reached[way]):3d}"
            f"         {raw_median / median if np.isfinite(median) and median > 0 else float('nan'):9.2f}   {curve}"
        )
    print(
        f"mean |frame - raw frame| by spp: { {w: {k: round(v, 5) for k, v in c.items()} for w, c in figures['mean_abs_change_by_spp'].items()} }"
    )
    print(f"OIDN on Gaussian noise of std {gaussian['std_before']:.3f}: std after {gaussian['std_after']:.3f}")
    print(
        f"OIDN {figures['median_denoise_seconds']:.3f} s a frame (median), feature buffers "
        f"{figures['median_feature_seconds']:.2f} s a stimulus"
    )
    return figures


if __name__ == "__main__":
    main()
