"""``translucency render``: a stimulus set (materials x lightings on one geometry), cached."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from translucency.cli import named

# the library's defaults and allowed values, from a module that imports nothing (the parser loads no renderer)
import translucency.stimuli.defaults as stimulus_defaults

__all__ = ["register"]


def _lightings(text: str) -> list[str]:
    return [x.strip() for x in text.split(",") if x.strip()]


def register(top, groups) -> None:
    from translucency.cli import STIMULUS_SET_FILES, add_command
    from translucency.cli.options import add_render_options

    p = add_command(
        top,
        "render",
        _render,
        "render a stimulus set (materials x lightings on one geometry), cached",
        inputs=[("materials", None), ("envmap", None)],
        outputs=[("out", STIMULUS_SET_FILES), ("cache", ())],
    )
    _add_material_options(p)
    _add_image_options(p)
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="stimulus-set folder to write")
    add_render_options(p)
    p.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="local render processes, one Dr.Jit thread each (default: the machine's cores; the same bits for any N)",
    )
    _add_scene_options(p)
    _add_noise_options(p)


def _add_material_options(p: argparse.ArgumentParser) -> None:
    """What is rendered: sampled materials (how many, coloured or not) or a materials file's."""
    p.add_argument(
        "--count",
        type=int,
        metavar="N",
        help=f"sample N materials (Halton, paper's warps; default {stimulus_defaults.COUNT})",
    )
    p.add_argument(
        "--materials",
        type=Path,
        metavar="CSV",
        help="render the rows of this materials CSV (roughness,sigma_t,albedo,g[,material_id]"
        "[,albedo_r,albedo_g,albedo_b]) instead",
    )
    p.add_argument(
        "--chromatic",
        action="store_true",
        help="sample coloured albedos too (OKLab hue and chroma at the albedo's luminance; docs/chromatic.md)",
    )


def _add_image_options(p: argparse.ArgumentParser) -> None:
    """The object, the rigs, the image size, the samples and the seed."""
    p.add_argument(
        "--geometry",
        metavar="NAME|PATH",
        help=f"{', '.join(stimulus_defaults.BUILTIN_GEOMETRIES)} or a .ply/.obj mesh (default {stimulus_defaults.GEOMETRY})",
    )
    p.add_argument(
        "--lightings",
        type=_lightings,
        metavar="L,L",
        help=f"comma-separated rigs (default {','.join(stimulus_defaults.LIGHTING_NAMES)})",
    )
    p.add_argument(
        "--resolution",
        type=int,
        metavar="PX",
        help=f"square image size in pixels (default {stimulus_defaults.RESOLUTION})",
    )
    p.add_argument(
        "--spp",
        type=int,
        metavar="N",
        help=f"samples per pixel, a multiple of 4: four independent parts (default {stimulus_defaults.SPP})",
    )
    p.add_argument(
        "--seed",
        type=int,
        metavar="K",
        help=f"seed of the material sampling and the renders (default {stimulus_defaults.SEED})",
    )


def _add_scene_options(p: argparse.ArgumentParser) -> None:
    """The scene's sampler, microfacet distribution, film filter and the object's thickness."""
    p.add_argument(
        "--sampler",
        choices=stimulus_defaults.SAMPLERS,
        metavar="NAME",
        help=f"Mitsuba sampler: %(choices)s (default {stimulus_defaults.SAMPLER})",
    )
    p.add_argument(
        "--distribution",
        choices=stimulus_defaults.DISTRIBUTIONS,
        metavar="NAME",
        help=f"microfacet distribution of the rough dielectric: %(choices)s (default {stimulus_defaults.DISTRIBUTION}, "
        "the paper's)",
    )
    p.add_argument(
        "--rfilter",
        choices=stimulus_defaults.RFILTERS,
        metavar="NAME",
        help=f"the film's reconstruction filter: %(choices)s (default {stimulus_defaults.RFILTER}; box gives per-pixel noise, "
        "which a denoiser can remove; recorded in provenance.json when not the default)",
    )
    p.add_argument(
        "--match-thickness",
        metavar="REFERENCE",
        help="scale the geometry to the p95 thickness of REFERENCE (a geometry spec, e.g. lucy.obj), as the "
        "paper does for Table 2; the factor and both thicknesses go into provenance and --json",
    )


def _add_noise_options(p: argparse.ArgumentParser) -> None:
    """More samples until a noise target holds."""
    p.add_argument(
        "--noise-target",
        type=float,
        metavar="X",
        help="add samples until each stimulus's noise is below X times the median inter-material distance",
    )
    p.add_argument(
        "--max-spp",
        type=int,
        metavar="N",
        help=f"most spp per stimulus with --noise-target (default {stimulus_defaults.MAX_SPP})",
    )
    p.add_argument(
        "--noise-scale",
        type=float,
        metavar="X",
        help="absolute cubic root distance to use as the noise scale instead of the median",
    )


def _render(args: argparse.Namespace) -> dict[str, Any]:
    from translucency.stimuli.batch import render_set

    return render_set(
        out=args.out,
        count=args.count,
        materials_file=args.materials,
        cache_dir=args.cache,
        **named(
            args,
            "seed",
            "chromatic",
            "geometry",
            "lightings",
            "resolution",
            "spp",
            "variant",
            "envmap",
            "scheduler",
            "workers",
            "sampler",
            "noise_target",
            "max_spp",
            "noise_scale",
            "distribution",
            "match_thickness",
            "rfilter",
        ),
    )
