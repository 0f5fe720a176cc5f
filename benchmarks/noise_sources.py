"""Where the render noise of a stimulus comes from, measured as noise against seconds.

For each configuration, every stimulus (materials x lightings) is rendered twice with independent
seeds. The variance of one render in cube-root space, summed over pixels and channels, is
``v = d(a, b)**2 / 2`` (``d`` the cubic root distance between the two renders); Mitsuba's render
seconds ``t`` are timed after a warm-up render that compiles the kernel. For an unbiased Monte Carlo
estimator ``v`` falls as ``1/t``, so ``v * t`` is the figure of merit: the columns

* ``floor``: the noise floor ``sqrt(2 v) / D`` (the expected distance between two renders of one
  stimulus as a fraction of ``D``, the median debiased distance between different materials under
  the same lighting, in the same configuration), median over stimuli;
* ``s/img``: seconds per render, mean over stimuli;
* ``equal-time``: ``sqrt(f**2 t / (f0**2 t0))`` with ``f`` the floor of a stimulus, against the
  baseline row (geometric mean over stimuli): the noise floor this configuration has at the
  baseline's cost, relative to the baseline's; below 1 is better.

Sections: ``samplers`` (independent, stratified, multijitter, ldsampler, orthogonal at the sample
counts each accepts), ``lights`` (key-light size at constant power, key-light strength),
``environment`` (the procedural envmap, importance sampled; a constant environment of the same mean;
none), ``pixels`` (which pixels the squared noise comes from: object / ground / rest, and luminance
bands of the image), ``denoise`` (issue 35: OIDN on the film's ``gaussian`` filter, the stimuli's,
against ``box``; at each of ``--denoise-spp`` one render per stimulus and filter, raw and denoised
(colour only), against that filter's reference of 2 x ``--denoise-reference-spp / 2`` spp: ``img err``
the median over stimuli of the cubic root distance to the reference over ``D`` (the median distance
between the references of different materials under one lighting), ``dist err`` / ``dist bias`` the
RMS and mean of ``(d - d_ref) / D`` over material pairs and lightings (plain distances: a denoised
image has no noise estimate to debias with), ``s/img`` render plus denoise seconds).

Run (under contention from other users of the machine; timings are relative within one run):

    nice -n 10 .venv/bin/python benchmarks/noise_sources.py --resolution 128 --materials 4 --spp 64
    nice -n 10 .venv/bin/python benchmarks/noise_sources.py --sections denoise --geometry sphere \
        --resolution 96 --lightings front,back --materials 4 --json docs/stimuli/denoise-rfilter.json
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _noise_common import DEFAULT_WORK, RenderStore, cubic_root_sq, describe, fmt_table, luminance_bins  # noqa: E402

from translucency._io import atomic_write_text  # noqa: E402
from translucency.images import luminance  # noqa: E402
from translucency.metrics.debias import cube_root_transform, debias_distance_matrix  # noqa: E402
from translucency.stimuli.geometry import load_geometry  # noqa: E402
from translucency.stimuli.lighting import LIGHTINGS, LightingRig, get_lighting, procedural_envmap  # noqa: E402
from translucency.stimuli.materials import sample_materials  # noqa: E402
from translucency.stimuli.render import object_mask  # noqa: E402
from translucency.stimuli.scene import DEFAULT_RFILTER, build_scene  # noqa: E402

#: Sample counts each sampler accepts near 64 and 256 (Mitsuba 3.9 rounds others, with a warning):
#: stratified and ldsampler want a power of 4, orthogonal the square of a prime.
SAMPLER_SPP = {
    "independent": (64, 256),
    "stratified": (64, 256),
    "multijitter": (64, 256),
    "ldsampler": (64, 256),
    "orthogonal": (49, 289),
}


def _pair(store, scene, spp, seed, desc):
    a, ta = store.render(scene, spp=spp, seed=seed, description=desc)
    b, tb = store.render(scene, spp=spp, seed=seed + 1, description=desc)
    return a, b, 0.5 * (ta + tb)


def run_config(
    store,
    geometry,
    materials,
    lightings,
    *,
    resolution,
    spp,
    sampler="independent",
    rig_options=None,
    environment=None,
    tag="",
    keep_images=False,
):
    """Render every stimulus of one configuration twice; per-stimulus v, t and the set's D."""
    rig_options = rig_options or {}
    rows = []
    for li, lname in enumerate(lightings):
        rig = get_lighting(lname, **rig_options)
        means, variances = [], []
        for mi_, material in enumerate(materials):
            scene = build_scene(material, geometry, rig, width=resolution, height=resolution, spp=spp, sampler=sampler)
            if environment is not None:
                if environment == "none":
                    scene.pop("environment")
                else:
                    scene["environment"] = copy.deepcopy(environment)
            desc = describe(
                material,
                rig,
                resolution=resolution,
                sampler=sampler,
                geometry=geometry.key,
                environment=tag or "default",
            )
            seed = 1000 * (li + 1) + 10 * mi_
            a, b, seconds = _pair(store, scene, spp, seed, desc)
            v = cubic_root_sq(a, b) / 2.0
            mean = 0.5 * (a.astype(np.float64) + b)
            means.append(mean)
            variances.append(v / 2.0)  # the mean of two renders has half the variance of one
            row = {"lighting": lname, "material": mi_, "v": v, "seconds": seconds}
            if keep_images:
                row.update(a=a, b=b, scene=scene)
            rows.append(row)
        n = len(means)
        raw = np.sqrt(np.array([[cubic_root_sq(means[i], means[j]) for j in range(n)] for i in range(n)]))
        d = debias_distance_matrix(raw, np.array(variances))
        scale = float(np.median(d[np.triu_indices(n, 1)]))
        for row in rows:
            if row["lighting"] == lname:
                row["D"] = scale
                row["floor"] = math.sqrt(2 * row["v"]) / scale if scale > 0 else float("inf")
    return rows


def denoise_section(store, geometry, materials, lightings, *, resolution, levels, reference_spp):
    """Rows of the ``denoise`` section: per film filter and spp, raw and OIDN-denoised frames."""
    from translucency.metrics.cubic_root import cubic_root_distance
    from translucency.stimuli.denoise import denoise_image

    table = []
    for rfilter in ("gaussian", "box"):
        extra = {} if rfilter == DEFAULT_RFILTER else {"rfilter": rfilter}
        scenes, refs = {}, {}
        for lname in lightings:
            rig = get_lighting(lname)
            for mi_, material in enumerate(materials):
                scene = build_scene(
                    material, geometry, rig, width=resolution, height=resolution, spp=4, rfilter=rfilter
                )
                desc = describe(material, rig, resolution=resolution, geometry=geometry.key, **extra)
                parts = [
                    store.render(scene, spp=reference_spp // 2, seed=90_000 + k, description=desc)[0] for k in (0, 1)
                ]
                scenes[(lname, mi_)] = (scene, desc)
                refs[(lname, mi_)] = np.mean(parts, axis=0)
        n = len(materials)
        pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
        ref_d = {
            (lname, i, j): cubic_root_distance(refs[(lname, i)], refs[(lname, j)])
            for lname in lightings
            for i, j in pairs
        }
        scale = {lname: float(np.median([ref_d[(lname, i, j)] for i, j in pairs])) for lname in lightings}
        denoise_image(refs[(lightings[0], 0)])  # OIDN's first call loads its model: not timed
        for spp in levels:
            frames, seconds = {"raw": {}, "oidn": {}}, {"raw": [], "oidn": []}
            for key, (scene, desc) in scenes.items():
                image, t = store.render(
                    scene, spp=spp, seed=1000 + 10 * key[1] + lightings.index(key[0]), description=desc
                )
                t0 = time.perf_counter()
                frames["oidn"][key] = denoise_image(image)
                seconds["oidn"].append(t + time.perf_counter() - t0)
                frames["raw"][key] = image
                seconds["raw"].append(t)
            for way in ("raw", "oidn"):
                img = [cubic_root_distance(frames[way][k], refs[k]) / scale[k[0]] for k in scenes]
                dist = [
                    (cubic_root_distance(frames[way][(lname, i)], frames[way][(lname, j)]) - ref_d[(lname, i, j)])
                    / scale[lname]
                    for lname in lightings
                    for i, j in pairs
                ]
                table.append(
                    {
                        "config": f"{rfilter} {way}",
                        "rfilter": rfilter,
                        "way": way,
                        "spp": spp,
                        "img err": float(np.median(img)),
                        "img err by lighting": {
                            lname: float(np.median([e for k, e in zip(scenes, img) if k[0] == lname]))
                            for lname in lightings
                        },
                        "dist err": float(np.sqrt(np.mean(np.square(dist)))),
                        "dist bias": float(np.mean(dist)),
                        "s/img": float(np.mean(seconds[way])),
                    }
                )
    return table


def summarize(name, rows, baseline_rows=None, spp=None):
    # Noise relative to each configuration's own D, so that configurations with different images
    # (light strength, environment) compare fairly.
    vt = np.array([r["floor"] ** 2 * r["seconds"] for r in rows])
    out = {
        "config": name,
        "spp": spp,
        "floor": float(np.median([r["floor"] for r in rows])),
        "s/img": float(np.mean([r["seconds"] for r in rows])),
    }
    if baseline_rows is not None:
        base = np.array([r["floor"] ** 2 * r["seconds"] for r in baseline_rows])
        ok = (vt > 0) & (base > 0)
        out["equal-time"] = float(np.sqrt(np.exp(np.mean(np.log(vt[ok] / base[ok])))))
    return out


def pixel_breakdown(rows, lightings):
    """Shares of the summed squared noise (and of the pixels) by region and luminance band."""
    regions = {"object": 0.0, "ground": 0.0, "rest": 0.0}
    region_pixels = dict.fromkeys(regions, 0.0)
    bands: dict[str, float] = {}
    band_pixels: dict[str, float] = {}
    per_lighting = {}
    for row in rows:
        a, b, scene = row["a"], row["b"], row["scene"]
        per_pixel = ((cube_root_transform(a) - cube_root_transform(b)) ** 2).sum(axis=-1) / 2.0
        obj = object_mask(scene)
        ground = object_mask(scene, shape_id="ground") & ~obj
        rest = ~obj & ~ground
        for name, m in (("object", obj), ("ground", ground), ("rest", rest)):
            regions[name] += float(per_pixel[m].sum())
            region_pixels[name] += float(m.sum())
        lum = luminance(0.5 * (a + b))
        for name, m in luminance_bins(lum).items():
            bands[name] = bands.get(name, 0.0) + float(per_pixel[m].sum())
            band_pixels[name] = band_pixels.get(name, 0.0) + float(m.sum())
        lt = per_lighting.setdefault(row["lighting"], {"object": 0.0, "total": 0.0})
        lt["object"] += float(per_pixel[obj].sum())
        lt["total"] += float(per_pixel.sum())
    total = sum(regions.values())
    npx = sum(region_pixels.values())
    region_rows = [
        {"region": k, "noise share": regions[k] / total, "pixel share": region_pixels[k] / npx} for k in regions
    ]
    band_rows = [{"luminance": k, "noise share": bands[k] / total, "pixel share": band_pixels[k] / npx} for k in bands]
    lighting_rows = [{"lighting": k, "object noise share": v["object"] / v["total"]} for k, v in per_lighting.items()]
    return region_rows, band_rows, lighting_rows


def mean_envmap_radiance() -> float:
    """Solid-angle mean of the procedural environment (lat-long rows weighted by sin(theta))."""
    env = procedural_envmap()
    h = env.shape[0]
    theta = (np.arange(h) + 0.5) / h * math.pi
    w = np.sin(theta)
    return float((env[..., 0].mean(axis=1) * w).sum() / w.sum())


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--resolution", type=int, default=128)
    parser.add_argument("--materials", type=int, default=4, help="first N of the 8 Halton materials (seed 0)")
    parser.add_argument("--spp", type=int, default=64, help="spp of the light/environment/pixel sections")
    parser.add_argument("--geometry", default="statue")
    parser.add_argument("--lightings", default=",".join(LIGHTINGS))
    parser.add_argument("--sections", default="samplers,lights,environment,pixels")
    parser.add_argument("--denoise-spp", default="4,16,64", help="spp levels of the denoise section")
    parser.add_argument("--denoise-reference-spp", type=int, default=1024)
    parser.add_argument("--work", type=Path, default=DEFAULT_WORK)
    parser.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    args = parser.parse_args(argv)

    t_start = time.perf_counter()
    store = RenderStore(args.work / "renders")
    geometry = load_geometry(args.geometry)
    materials = sample_materials(8, seed=0)[: args.materials]
    lightings = [s.strip() for s in args.lightings.split(",") if s.strip()]
    sections = {s.strip() for s in args.sections.split(",")}
    common = dict(resolution=args.resolution)
    results: dict[str, list] = {}
    print(
        f"# noise sources: {len(materials)} materials x {len(lightings)} lightings, {args.geometry}, "
        f"{args.resolution}x{args.resolution}, volpath unbounded depth"
    )

    if "samplers" in sections:
        table = []
        for level in (0, 1):
            base = run_config(store, geometry, materials, lightings, spp=SAMPLER_SPP["independent"][level], **common)
            for sampler, counts in SAMPLER_SPP.items():
                rows = (
                    base
                    if sampler == "independent"
                    else run_config(store, geometry, materials, lightings, spp=counts[level], sampler=sampler, **common)
                )
                table.append(summarize(sampler, rows, base, counts[level]))
        results["samplers"] = table
        print("\n## samplers (equal-time noise against independent at the same level)")
        print(fmt_table(table, ["config", "spp", "floor", "s/img", "equal-time"]))

    if "lights" in sections:
        base = run_config(store, geometry, materials, lightings, spp=args.spp, **common)
        default = LightingRig("back")
        size0, radiance0 = default.light_size, default.light_radiance
        table = [summarize(f"size {size0:g}, radiance {radiance0:g} (default)", base, base, args.spp)]
        for factor in (0.5, 2.0):
            size, radiance = size0 * factor, radiance0 / factor**2
            rows = run_config(
                store,
                geometry,
                materials,
                lightings,
                spp=args.spp,
                rig_options={"light_size": size, "light_radiance": radiance},
                **common,
            )
            table.append(summarize(f"size {size:g}, radiance {radiance:g} (same power)", rows, base, args.spp))
        for factor in (0.5, 2.0):
            radiance = radiance0 * factor
            rows = run_config(
                store, geometry, materials, lightings, spp=args.spp, rig_options={"light_radiance": radiance}, **common
            )
            table.append(summarize(f"size {size0:g}, radiance {radiance:g}", rows, base, args.spp))
        results["lights"] = table
        print("\n## key light (floor is against each configuration's own D)")
        print(fmt_table(table, ["config", "spp", "floor", "s/img", "equal-time"]))

    if "environment" in sections:
        base = run_config(store, geometry, materials, lightings, spp=args.spp, **common)
        mean = mean_envmap_radiance()
        constant = {"type": "constant", "radiance": {"type": "rgb", "value": [mean] * 3}}
        table = [summarize("procedural envmap (default)", base, base, args.spp)]
        rows = run_config(
            store,
            geometry,
            materials,
            lightings,
            spp=args.spp,
            environment=constant,
            tag=f"constant-{mean:.4f}",
            **common,
        )
        table.append(summarize(f"constant {mean:.3f}", rows, base, args.spp))
        rows = run_config(store, geometry, materials, lightings, spp=args.spp, environment="none", tag="none", **common)
        table.append(summarize("no environment", rows, base, args.spp))
        results["environment"] = table
        print("\n## environment")
        print(fmt_table(table, ["config", "spp", "floor", "s/img", "equal-time"]))

    if "pixels" in sections:
        rows = run_config(store, geometry, materials, lightings, spp=args.spp, keep_images=True, **common)
        region_rows, band_rows, lighting_rows = pixel_breakdown(rows, lightings)
        results["pixels"] = {"regions": region_rows, "bands": band_rows, "lightings": lighting_rows}
        print(f"\n## where the squared noise is (cube-root space, {args.spp} spp, all stimuli pooled)")
        print(fmt_table(region_rows, ["region", "noise share", "pixel share"]))
        print()
        print(fmt_table(band_rows, ["luminance", "noise share", "pixel share"]))
        print()
        print(fmt_table(lighting_rows, ["lighting", "object noise share"]))

    if "denoise" in sections:
        levels = [int(x) for x in args.denoise_spp.split(",") if x.strip()]
        table = denoise_section(
            store,
            geometry,
            materials,
            lightings,
            resolution=args.resolution,
            levels=levels,
            reference_spp=args.denoise_reference_spp,
        )
        results["denoise"] = table
        print(f"\n## OIDN (colour) on the gaussian film against box, {args.denoise_reference_spp}-spp references")
        print(fmt_table(table, ["config", "spp", "img err", "dist err", "dist bias", "s/img"]))

    print(
        f"\n# {store.rendered} renders made, {store.reused} reused from {args.work}; "
        f"{time.perf_counter() - t_start:.0f} s wall"
    )
    if args.json:
        results = {
            "command": "python benchmarks/noise_sources.py " + " ".join(sys.argv[1:] if argv is None else argv),
            "materials": len(materials),
            "lightings": lightings,
            "geometry": args.geometry,
            "resolution": args.resolution,
            "wall_s": round(time.perf_counter() - t_start, 1),
            **results,
        }
        atomic_write_text(args.json, json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
