"""The optimiser's scenes: the stimuli's scene with ``prbvolpath``, loaded once per process.

Gradients come from Mitsuba 3's ``prbvolpath`` (DESIGN.md: ``volpath`` under AD gives a sigma_t
gradient about 7x too small and is 30x slower). The differentiable loss is the cubic root distance
written in Dr.Jit (the metrics module's numpy version has no gradient) with a small offset inside
the cube root, ``cbrt(x + CBRT_OFFSET)``, because the cube root's derivative is infinite at 0
(black pixels).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ...errors import ManifoldError, RenderError
from ...stimuli.material_renderer import check_scene_options
from ...stimuli.materials import PARAMETERS, Material
from ...stimuli.scene import DEFAULT_DISTRIBUTION, TRAVERSAL_KEYS
from .latents import parameter_from_latent

__all__ = [
    "CBRT_OFFSET",
    "require_ad_variant",
    "inverse_scene_dict",
    "inverse_scene",
    "set_latents",
    "cbrt_targets",
    "resize_image",
    "BATCH_MARGIN",
    "batched_scene_dict",
    "split_copies",
    "clear_inverse_scenes",
]

#: Offset inside the differentiable cube root (d cbrt/dx is infinite at 0).
CBRT_OFFSET = 1e-4

#: Loaded prbvolpath scenes of this process and their traversal maps, by (geometry key, lighting,
#: width, height, max_depth, variant, distribution, medium scale), shared by every fit: loading
#: and compiling a scene costs more than a step, and the material is set through the traversal
#: map (which leaves the distribution and the medium's ``scale`` as built).
_SCENES: dict[tuple, tuple[Any, Any]] = {}


def require_ad_variant(variant: str | None = None, *, load_variant: Callable[[str], Any] | None = None) -> Any:
    """The mitsuba module with a differentiable (``*_ad_*``) variant set, or a clear ManifoldError.

    ``load_variant`` imports Mitsuba with a variant set or raises RenderError (default
    :func:`translucency.stimuli._mitsuba.mitsuba_module`; a test passes one that fails)."""
    from ...stimuli._mitsuba import current_variant, mitsuba_module

    load_variant = mitsuba_module if load_variant is None else load_variant
    wanted = variant or (current_variant() if (current_variant() or "").find("_ad_") > 0 else "llvm_ad_rgb")
    if "_ad_" not in wanted:
        raise ManifoldError(
            f"inverse rendering needs a differentiable Mitsuba variant such as llvm_ad_rgb, not {wanted}"
        )
    try:
        return load_variant(wanted)
    except RenderError as exc:
        raise ManifoldError(
            f"inverse rendering needs Mitsuba's {wanted} variant (gradients), which cannot start here: {exc}"
        ) from None


def inverse_scene_dict(
    material: Material,
    geometry: Any,
    lighting: str,
    width: int,
    height: int,
    max_depth: int = -1,
    *,
    distribution: str = DEFAULT_DISTRIBUTION,
    medium_scale: float = 1.0,
    envmap: str | os.PathLike | None = None,
) -> dict[str, Any]:
    """The scene dict the optimiser renders: the stimuli's :func:`~translucency.stimuli.scene.build_scene`
    with the set's distribution, medium scale and fill map, and ``prbvolpath`` for gradients."""
    from ...stimuli.lighting import get_lighting
    from ...stimuli.scene import build_scene

    distribution, medium_scale = check_scene_options(distribution, medium_scale)
    return build_scene(
        material,
        geometry,
        get_lighting(lighting, envmap=envmap),
        width=width,
        height=height,
        spp=4,
        integrator="prbvolpath",
        max_depth=max_depth,
        distribution=distribution,
        medium_scale=medium_scale,
    )


#: Columns of margin on either side of each copy of a batched render (:func:`batched_scene_dict`):
#: the film's gaussian filter (Mitsuba's, standard deviation 0.5 px, radius 2 px) splats a sample
#: up to 2 px away, so with 2 columns no copy's samples reach another copy's kept pixels.
BATCH_MARGIN = 2


def batched_scene_dict(scene_dict: dict[str, Any], copies: int, margin: int = BATCH_MARGIN) -> dict[str, Any]:
    """``scene_dict`` with its camera replaced by a Mitsuba ``batch`` sensor of ``copies`` copies of
    it side by side, each ``margin`` columns wider on either side (the same pixels: its vertical
    field of view is the camera's and the pixel pitch stays), so that one render call gives
    ``copies`` independent renders of the scene (:func:`split_copies` cuts them out): their pixels
    draw from disjoint stretches of the sampler's stream. One call instead of ``copies`` saves the
    per-call cost of tracing and launching (measured: four 8-spp quarters at 128 px in one call took
    0.66 of four calls on the sphere, 0.54 on Lucy; docs/inverse-rendering.md, section 20).

    A copy's edge pixels also receive the filtered samples of its margin, which a single render's
    edge pixels do not (they see only samples inside the image): a copy differs from a single
    render there by the same amount for every material wherever the edge shows only the
    background, so a comparison of two materials rendered alike is unaffected."""
    if copies < 1 or margin < 0:
        raise ManifoldError(f"a batched render needs copies >= 1 and margin >= 0, got {copies} and {margin}")
    camera = {k: v for k, v in scene_dict["sensor"].items() if k not in ("film", "sampler")}
    film = dict(scene_dict["sensor"]["film"])
    width, height = int(film["width"]), int(film["height"])
    fov = float(camera.get("fov", 0.0))
    axis = camera.get("fov_axis", "x")
    if axis == "smaller":
        axis = "x" if width < height else "y"
    if axis not in ("x", "y"):
        raise ManifoldError(f"a batched render keeps the pixels of fov_axis x, y or smaller, not {axis!r}")
    if axis == "x":  # the same pixel pitch with a wider film: state the vertical field of view
        fov = math.degrees(2.0 * math.atan(math.tan(math.radians(fov) / 2.0) * height / width))
    copy = {**camera, "fov": fov, "fov_axis": "y", "film": {**film, "width": width + 2 * margin}}
    sensor = {
        "type": "batch",
        "film": {**film, "width": copies * (width + 2 * margin)},
        "sampler": dict(scene_dict["sensor"]["sampler"]),
        **{f"copy_{i}": copy for i in range(copies)},
    }
    return {**scene_dict, "sensor": sensor}


def split_copies(image: np.ndarray, copies: int, width: int, margin: int = BATCH_MARGIN) -> list[np.ndarray]:
    """The ``copies`` renders of ``width`` columns in a batched render's image (:func:`batched_scene_dict`)."""
    stride = width + 2 * margin
    if image.shape[1] != copies * stride:
        raise ManifoldError(
            f"a batched render of {copies} copies of {width} columns is {copies * stride} wide, got {image.shape[1]}"
        )
    return [image[:, i * stride + margin : i * stride + margin + width] for i in range(copies)]


def inverse_scene(
    mi: Any,
    geometry: Any,
    lighting: str,
    width: int,
    height: int,
    max_depth: int,
    material: Material,
    *,
    distribution: str = DEFAULT_DISTRIBUTION,
    medium_scale: float = 1.0,
    envmap: str | os.PathLike | None = None,
    copies: int = 1,
) -> tuple[Any, Any]:
    """``(scene, traversal map)`` of :func:`inverse_scene_dict`, loaded once per process and key;
    ``material`` is only the first load's (set the parameters through the map: :func:`set_latents`).
    ``copies`` > 1: the scene of :func:`batched_scene_dict`, whose one render holds that many."""
    from ...stimuli.render import load_scene

    key = (
        str(getattr(geometry, "key", id(geometry))),
        lighting,
        width,
        height,
        max_depth,
        mi.variant(),
        distribution,
        float(medium_scale),
        None if envmap is None else str(Path(envmap).resolve()),
        copies,
    )
    if key not in _SCENES:
        scene_dict = inverse_scene_dict(
            material,
            geometry,
            lighting,
            width,
            height,
            max_depth,
            distribution=distribution,
            medium_scale=medium_scale,
            envmap=envmap,
        )
        if copies > 1:
            scene_dict = batched_scene_dict(scene_dict, copies)
        scene = load_scene(scene_dict, variant=mi.variant())
        _SCENES[key] = (scene, mi.traverse(scene))
    return _SCENES[key]


def clear_inverse_scenes() -> None:
    """Forget the optimiser's loaded scenes (:func:`inverse_scene`'s). Every scene loaded in the
    process slows every render, including those of other scenes (Dr.Jit traces each virtual call
    over the registered objects of all loaded scenes: a 64-px render of the fit's own three sphere
    scenes took 0.120 s alone and 0.138 s with three more; ``benchmarks/batched_renders.py``), so a process
    that fits with another recipe next (a benchmark's A/B) starts it with that recipe's scenes only."""
    _SCENES.clear()


def set_latents(mi: Any, params: Any, latent: dict[str, float]) -> None:
    """Set a loaded scene's material to the parameters of ``latent`` (no gradient)."""
    import drjit as dr

    for name in PARAMETERS:
        # opaque: a literal would be compiled into the kernel, one new kernel per material
        params[TRAVERSAL_KEYS[name]] = dr.opaque(mi.Float, parameter_from_latent(name, latent[name]))
    params.update()


def cbrt_targets(targets: dict[str, np.ndarray], height: int, width: int) -> dict[str, np.ndarray]:
    """Each target at ``height`` x ``width``, its first three channels, as ``cbrt(max(x, 0) + CBRT_OFFSET)``."""
    return {
        light: np.cbrt(np.maximum(resize_image(img, height, width)[..., :3], 0.0) + CBRT_OFFSET)
        for light, img in targets.items()
    }


def resize_image(image: np.ndarray, height: int, width: int) -> np.ndarray:
    """Area-average ``image`` (H x W x C, linear) to ``height`` x ``width`` (exact box for integer factors)."""
    img = np.asarray(image, dtype=np.float32)
    h, w = img.shape[:2]
    if (h, w) == (height, width):
        return img
    if h % height == 0 and w % width == 0:
        fh, fw = h // height, w // width
        return img.reshape(height, fh, width, fw, -1).mean(axis=(1, 3)).astype(np.float32)
    from skimage.transform import resize

    return resize(img, (height, width) + img.shape[2:], order=1, anti_aliasing=True, preserve_range=True).astype(
        np.float32
    )
