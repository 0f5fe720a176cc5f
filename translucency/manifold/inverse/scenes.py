"""The optimiser's scenes: the stimuli's scene with ``prbvolpath``, loaded once per process.

Gradients come from Mitsuba 3's ``prbvolpath`` (DESIGN.md: ``volpath`` under AD gives a sigma_t
gradient about 7x too small and is 30x slower). The differentiable loss is the cubic root distance
written in Dr.Jit (the metrics module's numpy version has no gradient) with a small offset inside
the cube root, ``cbrt(x + CBRT_OFFSET)``, because the cube root's derivative is infinite at 0
(black pixels).
"""

from __future__ import annotations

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
) -> tuple[Any, Any]:
    """``(scene, traversal map)`` of :func:`inverse_scene_dict`, loaded once per process and key;
    ``material`` is only the first load's (set the parameters through the map: :func:`set_latents`)."""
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
        scene = load_scene(scene_dict, variant=mi.variant())
        _SCENES[key] = (scene, mi.traverse(scene))
    return _SCENES[key]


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
