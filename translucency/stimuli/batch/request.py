"""What a batch is asked to render (:class:`StimulusSetRequest`, checked when it is made) and its defaults."""

from __future__ import annotations

import hashlib
import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..._io import check_safe_id
from ...errors import StimulusError
from ..defaults import GEOMETRY, LIGHTING_NAMES, MAX_SPP, RESOLUTION, SAMPLER, SEED, SPP
from ..materials import Material
from ..parts import PARTS
from ..scene import DEFAULT_DISTRIBUTION, DEFAULT_RFILTER, RFILTERS
from ..workers import check_workers

__all__ = [
    "DEFAULT_SPP",
    "DEFAULT_RESOLUTION",
    "DEFAULT_MAX_SPP",
    "NOISE_SCALE_DESCRIPTION",
    "STIMULUS_EXTRA_COLUMNS",
    "StimulusSetRequest",
    "stimulus_seed",
]

# a set's defaults, defined (and explained) in stimuli/defaults.py, where the parser reads them
DEFAULT_SPP = SPP
DEFAULT_RESOLUTION = RESOLUTION
DEFAULT_MAX_SPP = MAX_SPP
NOISE_SCALE_DESCRIPTION = "median debiased cubic root distance between different materials under the same lighting"
#: Columns of stimuli.csv beyond DESIGN.md's.
STIMULUS_EXTRA_COLUMNS = ("mask", "noise_cubic_root", "noise_ratio", "render_seed", "image_sha256")


def stimulus_seed(seed: int, material_id: str, lighting: str) -> int:
    """The stimulus's own seed (31-bit hash of the set seed, material id and lighting).

    Every stimulus gets independent noise: with one seed for all, the background noise would be
    identical across materials, which breaks the independence that debiased distances assume.
    """
    digest = hashlib.sha256(f"translucency-stimulus/{int(seed)}/{material_id}/{lighting}".encode()).digest()
    return int.from_bytes(digest[:4], "little") & 0x7FFFFFFF


def _validate_spp(name: str, value: int) -> int:
    if not isinstance(value, (int, np.integer)) or value < PARTS or value % PARTS:
        raise StimulusError(
            f"{name}={value!r} must be a multiple of {PARTS} (every stimulus is {PARTS} independent parts), e.g. 64"
        )
    return int(value)


@dataclass(frozen=True)
class StimulusSetRequest:
    """What :func:`render_stimulus_set` is asked to render, checked when it is made (nothing is read).

    Attributes
    ----------
    materials : tuple of Material
    out : path
        The stimulus-set folder (created; files in it are replaced atomically).
    material_ids : tuple of str, optional
        Default ``m000``, ``m001``, ...; after construction always set.
    geometry : str or path, default="statue"
        A built-in name or a PLY/OBJ path (:func:`~.geometry.load_geometry`).
    lightings : tuple of str
        Rig names (default: every rig, :data:`~.defaults.LIGHTING_NAMES`).
    resolution : int
        Square image size in pixels.
    spp : int
        Samples per pixel (:data:`PARTS` parts of ``spp/4``); with ``noise_target``, the first batch.
    seed : int
        Set seed; each stimulus derives its own (:func:`stimulus_seed`).
    cache_dir : path, optional
        Render cache (default :func:`~.cache.default_cache_dir`); geometry is cached in
        ``cache_dir/geometry``.
    variant : str, optional
        Mitsuba variant (default ``llvm_ad_rgb``).
    envmap : path, optional
        HDR/EXR environment instead of the procedural sky.
    scheduler : str or distributed.Client, optional
        Address of a running dask.distributed scheduler (or a client): renders run on its
        workers, which must see the same files (geometry cache, envmap). Default: local workers.
    workers : int, optional
        Local render processes, each on one Dr.Jit thread (:mod:`~.workers`; default: the
        machine's cores, 1 for a ``cuda_*`` variant; 1 renders in this process). The images are the
        same bits for any count.
    sampler, integrator : str
        Passed to :func:`~.scene.build_scene`.
    noise_target : float, optional
        Add samples until every stimulus's noise ratio is at most this (see module docstring).
    max_spp : int, default=4096
        Most samples per pixel a stimulus gets with ``noise_target``.
    noise_scale : float, optional
        Absolute cubic root distance to use as the noise scale instead of the median
        inter-material distance (needed for a single material).
    show_progress : bool, optional
        Progress bar on stderr (default: when stderr is a terminal).
    config : dict, optional
        Extra record for ``provenance.json`` (e.g. the command-line options).
    distribution : {"beckmann", "ggx"}, optional
        Microfacet distribution of the rough dielectric (default
        :data:`~.scene.DEFAULT_DISTRIBUTION`; the paper's is Beckmann); after construction always set.
    rfilter : {"gaussian", "box"}, default=DEFAULT_RFILTER
        The film's reconstruction filter (:func:`~.scene.build_scene`); provenance and the summary
        record it when it is not the default.
    match_thickness : str or path, optional
        A reference geometry spec (e.g. a path to lucy.obj): ``geometry`` is scaled to be as thick
        as it (:func:`~.geometry.thickness_matched_size` on the p95 thickness, the paper's Sec.
        4.4.3): the medium's density is scaled by ``size / geometry.size``, which gives the image of
        the re-scaled object with camera and lights scaled alike (it stays framed). The factor and
        both thicknesses go into provenance and the summary (``thickness_match``).

    Raises
    ------
    StimulusError
        No materials, repeated or unsafe ids, no or repeated lightings, a bad spp, resolution,
        seed, noise target, max spp or noise scale.
    """

    materials: tuple[Material, ...]
    out: str | os.PathLike
    material_ids: tuple[str, ...] | None = None
    geometry: str | os.PathLike = GEOMETRY
    lightings: tuple[str, ...] = LIGHTING_NAMES
    resolution: int = DEFAULT_RESOLUTION
    spp: int = DEFAULT_SPP
    seed: int = SEED
    cache_dir: str | os.PathLike | None = None
    variant: str | None = None
    envmap: str | os.PathLike | None = None
    scheduler: str | Any | None = None
    workers: int | None = None
    sampler: str = SAMPLER
    integrator: str = "volpath"
    noise_target: float | None = None
    max_spp: int = DEFAULT_MAX_SPP
    noise_scale: float | None = None
    show_progress: bool | None = None
    config: dict | None = None
    distribution: str | None = None
    match_thickness: str | os.PathLike | None = None
    rfilter: str = DEFAULT_RFILTER

    def __post_init__(self) -> None:
        def normalise(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        materials = tuple(self.materials)
        normalise("materials", materials)
        if not materials:
            raise StimulusError("no materials to render: give --count N >= 1 or a --materials file with rows")
        for m in materials:
            if not isinstance(m, Material):
                raise StimulusError(f"materials must be Material objects, got {type(m).__name__}")
        ids = (
            tuple(f"m{i:03d}" for i in range(len(materials)))
            if self.material_ids is None
            else tuple(check_safe_id(x, what="material_id") for x in self.material_ids)
        )
        if len(ids) != len(materials) or len(set(ids)) != len(ids):
            raise StimulusError("material_ids must be unique and one per material")
        normalise("material_ids", ids)
        lightings = tuple(str(x).strip() for x in self.lightings if str(x).strip())
        if not lightings:
            raise StimulusError(f"no lightings given: choose from {', '.join(LIGHTING_NAMES)}")
        if len(set(lightings)) != len(lightings):
            raise StimulusError(f"lightings {','.join(lightings)} repeat a name")
        normalise("lightings", lightings)
        normalise("spp", _validate_spp("spp", self.spp))
        if not isinstance(self.resolution, (int, np.integer)) or not 8 <= self.resolution <= 4096:
            raise StimulusError(f"resolution={self.resolution!r} must be an integer in 8..4096")
        if not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise StimulusError(f"seed={self.seed!r} must be a non-negative integer")
        target = self.noise_target
        if target is not None:
            if not (isinstance(target, (int, float)) and math.isfinite(target) and target > 0):
                raise StimulusError(f"noise target {target!r} must be a positive number (e.g. 0.05)")
            normalise("max_spp", _validate_spp("max_spp", self.max_spp))
            if self.max_spp < self.spp:
                raise StimulusError(f"max_spp={self.max_spp} is below spp={self.spp}: raise --max-spp or lower --spp")
            if self.noise_scale is None and len(materials) < 2:
                raise StimulusError(
                    "a noise target needs at least 2 materials to measure the set's spread, or --noise-scale"
                )
        if self.noise_scale is not None and not (math.isfinite(self.noise_scale) and self.noise_scale > 0):
            raise StimulusError(f"noise scale {self.noise_scale!r} must be a positive cubic root distance")
        if self.distribution is None:
            normalise("distribution", DEFAULT_DISTRIBUTION)
        if self.rfilter not in RFILTERS:
            raise StimulusError(f"unknown film filter {self.rfilter!r}: choose from {', '.join(RFILTERS)}")
        # A GPU variant renders one image across the whole device: more processes would only share it.
        gpu = self.workers is None and str(self.variant or "").startswith("cuda")
        normalise("workers", 1 if gpu else check_workers(self.workers))
