"""Rendering a whole set: :func:`render_stimulus_set` (set up, first batch, noise target, write)
and :func:`render_set` (``translucency render``: sample or read the materials first)."""

from __future__ import annotations

import os
import time
import warnings
from typing import Any, Sequence

import numpy as np

from ...errors import StimulusError
from ..defaults import COUNT, GEOMETRY, LIGHTING_NAMES, SAMPLER, SEED
from ..materials import Material
from ..noise_target import refine_to_noise_target
from ..parts import PARTS
from ..scene import DEFAULT_RFILTER
from .request import (
    DEFAULT_MAX_SPP,
    DEFAULT_RESOLUTION,
    DEFAULT_SPP,
    NOISE_SCALE_DESCRIPTION,
    StimulusSetRequest,
)
from .runner import _Runner
from .setup import _set_up
from .write import _provenance, _write

__all__ = ["render_stimulus_set", "render_set"]


def _render(request: StimulusSetRequest) -> dict[str, Any]:
    """Render a :class:`StimulusSetRequest` into its folder; the summary of :func:`render_stimulus_set`."""
    t_start = time.perf_counter()
    setting = _set_up(request)
    stimuli = setting.stimuli
    runner = _Runner(setting.cache, setting.variant, request.scheduler, request.show_progress, request.workers)
    try:
        # First batch: PARTS parts of spp/PARTS for every stimulus.
        runner.run([(s, request.spp // PARTS) for s in stimuli])
        ratios, scale_values, unreached = refine_to_noise_target(
            stimuli,
            runner.run,
            request.lightings,
            noise_target=request.noise_target,
            max_spp=request.max_spp,
            noise_scale=request.noise_scale,
        )
        if unreached:
            warnings.warn(
                f"{len(unreached)} of {len(stimuli)} stimuli stay above noise target {request.noise_target} at "
                f"max spp {request.max_spp} (e.g. {unreached[0]}): raise --max-spp or the target",
                stacklevel=3,  # the caller of render_stimulus_set
            )
    finally:
        runner.close()

    counts = {
        "stimuli": len(stimuli),
        "rendered": sum(1 for s in stimuli if s.rendered_parts > 0),
        "cached": sum(1 for s in stimuli if s.rendered_parts == 0),
        "parts_rendered": runner.parts_rendered,
    }
    t_write = time.perf_counter()
    _write(request, setting, ratios, _provenance(request, setting, counts))
    write_seconds = time.perf_counter() - t_write
    spps = np.array([s.spp for s in stimuli])
    summary: dict[str, Any] = {
        **counts,
        "seconds": round(time.perf_counter() - t_start, 3),
        "render_seconds": round(runner.render_seconds, 3),
        "write_seconds": round(write_seconds, 3),
        "out": str(setting.out_dir),
        "variant": setting.variant,
        "spp": {"min": int(spps.min()), "max": int(spps.max()), "mean": float(spps.mean())},
        "noise_scale": {
            "description": NOISE_SCALE_DESCRIPTION
            if request.noise_scale is None
            else "absolute cubic root distance (--noise-scale)",
            "values": scale_values,
        },
        "distribution": request.distribution,
    }
    if request.rfilter != DEFAULT_RFILTER:
        summary["rfilter"] = request.rfilter
    if setting.thickness is not None:
        summary["thickness_match"] = setting.thickness
    if request.noise_target is not None:
        summary.update(
            {"noise_target": float(request.noise_target), "max_spp": int(request.max_spp), "unreached": unreached}
        )
    return summary


def render_stimulus_set(
    materials: Sequence[Material],
    *,
    out: str | os.PathLike,
    material_ids: Sequence[str] | None = None,
    geometry: str | os.PathLike = GEOMETRY,
    lightings: Sequence[str] = LIGHTING_NAMES,
    resolution: int = DEFAULT_RESOLUTION,
    spp: int = DEFAULT_SPP,
    seed: int = SEED,
    cache_dir: str | os.PathLike | None = None,
    variant: str | None = None,
    envmap: str | os.PathLike | None = None,
    scheduler: str | Any | None = None,
    workers: int | None = None,
    sampler: str = SAMPLER,
    integrator: str = "volpath",
    noise_target: float | None = None,
    max_spp: int = DEFAULT_MAX_SPP,
    noise_scale: float | None = None,
    show_progress: bool | None = None,
    config: dict | None = None,
    distribution: str | None = None,
    match_thickness: str | os.PathLike | None = None,
    rfilter: str = DEFAULT_RFILTER,
) -> dict[str, Any]:
    """Render ``materials`` under ``lightings`` on ``geometry`` into the stimulus-set folder ``out``.

    The parameters are those of :class:`StimulusSetRequest`, which checks them; then
    it renders the first batch, then :func:`~.noise_target.refine_to_noise_target` adds samples, and it
    writes the set (:func:`~.io.write_stimulus_set`).

    Returns
    -------
    dict
        ``stimuli`` (count), ``rendered`` (stimuli with at least one new render), ``cached``
        (stimuli entirely from the cache), ``parts_rendered``, ``seconds`` (wall time),
        ``render_seconds`` (inside Mitsuba's render calls), ``write_seconds``, ``out``, ``variant``,
        ``spp`` (total samples per pixel per stimulus: min, max, mean), ``noise_scale``
        (description and value per lighting), ``distribution``, ``rfilter`` (when not the default),
        ``thickness_match`` (with ``match_thickness``), and with ``noise_target``: ``noise_target``, ``max_spp``,
        ``unreached`` (stimulus ids above the target at ``max_spp``).

    Raises
    ------
    StimulusError, InputFileError, RenderError
        Bad input (unknown geometry or lighting, unreadable mesh, bad spp, unwritable folder);
        raised before anything is rendered.
    """
    return _render(
        StimulusSetRequest(
            materials=materials,
            out=out,
            material_ids=material_ids,
            geometry=geometry,
            lightings=lightings,
            resolution=resolution,
            spp=spp,
            seed=seed,
            cache_dir=cache_dir,
            variant=variant,
            envmap=envmap,
            scheduler=scheduler,
            workers=workers,
            sampler=sampler,
            integrator=integrator,
            noise_target=noise_target,
            max_spp=max_spp,
            noise_scale=noise_scale,
            show_progress=show_progress,
            config=config,
            distribution=distribution,
            match_thickness=match_thickness,
            rfilter=rfilter,
        )
    )


def render_set(
    *,
    out: str | os.PathLike,
    count: int | None = None,
    materials_file: str | os.PathLike | None = None,
    seed: int | None = SEED,
    chromatic: bool = False,
    **options: Any,
) -> dict[str, Any]:
    """``translucency render``: sample ``count`` materials (Halton, seed ``seed``; default
    :data:`~.defaults.COUNT`) or read
    ``materials_file``, then :func:`render_stimulus_set` with ``options``.

    With ``chromatic`` the sampled materials have a per-channel albedo
    (:func:`~.materials.sample_chromatic_materials`: OKLab hue and chroma); the summary's
    ``chromatic`` entry names the colour space, the chroma range and the materials whose chroma was
    reduced to fit the gamut (``clipped``). A materials file carries its own colour (columns
    ``albedo_r, albedo_g, albedo_b``), so ``chromatic`` with ``materials_file`` is an error.

    Raises
    ------
    StimulusError
        Both or a bad ``count``; as :func:`render_stimulus_set`.
    InputFileError
        The materials file is missing, lacks a column or has an out-of-range value (with its row).
    """
    from ..io import read_materials_csv
    from ..materials import CHROMA_RANGE, MaterialSampler, sample_chromatic_materials

    seed = SEED if seed is None else seed
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise StimulusError(f"--seed {seed!r} must be a non-negative integer (e.g. --seed 0)")
    if materials_file is not None and count is not None:
        raise StimulusError("give --count (sampled materials) or --materials FILE, not both")
    if materials_file is not None and chromatic:
        raise StimulusError(
            "--chromatic samples colours; a --materials file gives its own (columns albedo_r, albedo_g, "
            "albedo_b): leave out one of them"
        )
    colour = None
    if materials_file is not None:
        ids, materials = read_materials_csv(materials_file)
    elif chromatic:
        n = COUNT if count is None else count
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise StimulusError(f"--count {n!r} must be a positive integer")
        materials, clipped = sample_chromatic_materials(int(n), seed=int(seed))
        ids = None
        colour = {
            "colour_space": "OKLab hue and chroma at the albedo's Rec. 709 luminance",
            "chroma_range": list(CHROMA_RANGE),
            "clipped": [f"m{i:03d}" for i, c in enumerate(clipped) if c],
        }
    else:
        n = COUNT if count is None else count
        if not isinstance(n, (int, np.integer)) or n < 1:
            raise StimulusError(f"--count {n!r} must be a positive integer")
        materials = MaterialSampler(seed=int(seed)).sample(int(n))
        ids = None
    options = {k: v for k, v in options.items() if v is not None}
    config = {
        "count": count,
        "materials_file": str(materials_file) if materials_file else None,
        "material_sampler": None
        if materials_file is not None
        else "sample_chromatic_materials(seed=seed)"
        if chromatic
        else "MaterialSampler(seed=seed)",
    }
    if colour is not None:
        config["chromatic"] = colour
    summary = render_stimulus_set(materials, material_ids=ids, out=out, seed=seed, config=config, **options)
    if colour is not None:
        summary["chromatic"] = colour
    return summary
