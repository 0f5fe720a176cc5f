"""Setting a request up: the rigs, folders and geometry, and every stimulus's scene and cache
description (:func:`render_description`); nothing is rendered here."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..._io import ensure_writable_dir, remove_stale_temporary
from ..cache import RenderCache, default_cache_dir, software_versions
from ..lighting import get_lighting
from ..materials import Material
from ..parts import StimulusParts
from ..scene import SCENE_VERSION, build_scene, scene_description
from .request import StimulusSetRequest, stimulus_seed

__all__ = ["render_description"]


def render_description(
    scene: dict, material: Material, *, geometry_key: str, lighting_key: Any, variant: str, versions: dict[str, str]
) -> dict[str, Any]:
    """What a render of ``scene`` depends on: the render cache's key, less each part's spp, seed and part.

    The scene's settings (:func:`~.scene.scene_description`: integrator and its depths, image size,
    sampler, microfacet distribution) and the medium's scale are read from the scene dict, so a
    changed scene default changes the key.
    """
    description = {
        "scene_version": SCENE_VERSION,
        "material": material.to_dict(),
        "geometry": geometry_key,
        "lighting": lighting_key,
        **scene_description(scene),
        "variant": variant,
        "versions": versions,
    }
    if "scale" in scene["obj"]["interior"]:  # build_scene sets it only when it is not 1
        description["medium_scale"] = scene["obj"]["interior"]["scale"]
    return description


@dataclass(frozen=True)
class _Setting:
    """Where a request renders: the folders, the geometry and rigs, the variant, and its stimuli."""

    out_dir: Path
    cache: RenderCache
    geometry: Any  # .geometry.Geometry
    thickness: dict[str, Any] | None
    rigs: dict[str, Any]
    variant: str
    stimuli: list[StimulusParts]


def _set_up(request: StimulusSetRequest) -> _Setting:
    """Check the rigs and folders, load the geometry and build every stimulus's scene (no render yet)."""
    from .._mitsuba import set_variant
    from ..geometry import (
        check_thickness_measured,
        load_geometry,
        thickness_matched_size,
    )

    rigs = {name: get_lighting(name, envmap=request.envmap) for name in request.lightings}
    cache_dir = request.cache_dir
    cache = RenderCache(Path(cache_dir) if cache_dir is not None else default_cache_dir()).check_writable()
    cache.remove_temporary()
    remove_stale_temporary(cache.root / "geometry")
    geom = load_geometry(request.geometry, cache_dir=cache.root / "geometry")
    thickness = None
    if request.match_thickness is not None:
        reference = load_geometry(request.match_thickness, cache_dir=cache.root / "geometry")
        check_thickness_measured(reference, what=f"--match-thickness {request.match_thickness}")
        check_thickness_measured(geom, what=f"--geometry {request.geometry}")
        size = thickness_matched_size(geom, reference)
        # Shrinking the object by size/geom.size with the camera and lights scaled alike is the same
        # image as keeping the framing and scaling sigma_t by that factor: the object stays framed.
        thickness = {
            "reference": str(request.match_thickness),
            "statistic": "p95",
            "size": size,
            "scale": size / geom.size,
            "reference_thickness": reference.thickness.p95,
            "geometry_thickness": geom.thickness.p95,
        }
    out_dir = ensure_writable_dir(request.out)  # also removes the temporary files of a killed run
    remove_stale_temporary(out_dir / "masks")
    medium_scale = 1.0 if thickness is None else float(thickness["scale"])
    variant = set_variant(request.variant)
    versions = software_versions()
    stimuli: list[StimulusParts] = []
    for mid, material in zip(request.material_ids, request.materials):
        for lighting in request.lightings:
            rig = rigs[lighting]
            scene = build_scene(
                material,
                geom,
                rig,
                width=request.resolution,
                height=request.resolution,
                spp=request.spp,
                integrator=request.integrator,
                sampler=request.sampler,
                distribution=request.distribution,
                medium_scale=medium_scale,
                rfilter=request.rfilter,
            )
            base = render_description(
                scene, material, geometry_key=geom.key, lighting_key=rig.key(), variant=variant, versions=versions
            )
            s_seed = stimulus_seed(request.seed, mid, lighting)
            stimuli.append(StimulusParts(f"{mid}_{lighting}", mid, material, lighting, s_seed, scene, base))
    return _Setting(out_dir, cache, geom, thickness, rigs, variant, stimuli)
