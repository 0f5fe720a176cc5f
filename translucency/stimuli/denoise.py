"""Denoising renders with Intel Open Image Denoise (the ``pyoidn`` package, on the CPU).

OIDN's ``RT`` filter takes the noisy HDR colour and, optionally, two feature buffers that guide it:
the first-hit albedo and the shading normal. Mitsuba's ``aov`` integrator renders both
(``albedo:albedo,nn:sh_normal``) in a fraction of the colour's time: one camera ray per sample, no
light transport. The feature buffers are themselves rendered with few samples, so they are noisy at
rough and transmissive surfaces; the filter is told so (``cleanAux`` off) and prefilters them.

OIDN is trained on per-pixel noise: it removes the noise of a render with a ``box`` film filter
(``build_scene(..., rfilter="box")``) and leaves that of the stimuli's default ``gaussian`` film,
which correlates the noise across neighbouring pixels, almost untouched. The editor's preview
renders box-filtered frames and denoises them (``docs/editor.md``). The stimuli are *not* denoised:
a learned filter is biased (it blurs caustics and fine subsurface gradients differently for
different materials), so distances between denoised images are not distances between clean images,
and a denoised image has no noise estimate to debias with. ``docs/noise.md`` has the measurements.
"""

from __future__ import annotations

import copy
from typing import Any, Mapping

import numpy as np

from ..errors import RenderError

__all__ = [
    "AOV_INTEGRATOR",
    "DEFAULT_AOV_SPP",
    "FEATURES",
    "require_pyoidn",
    "denoise_image",
    "render_features",
    "denoise_render",
]

#: Mitsuba's AOV integrator with the two buffers OIDN uses, in this channel order.
AOV_INTEGRATOR = {"type": "aov", "aovs": "albedo:albedo,nn:sh_normal"}
#: Samples per pixel for the feature buffers (cheap: first hit only).
DEFAULT_AOV_SPP = 16
#: Which feature buffers guide the filter: ``none`` (colour only), ``albedo`` or ``albedo+normal``.
FEATURES = ("none", "albedo", "albedo+normal")


def require_pyoidn() -> Any:
    """Import ``pyoidn``, or raise one clear line saying how to install it.

    Raises
    ------
    RenderError
        ``pyoidn`` is not installed or its native library cannot be loaded.
    """
    try:
        import pyoidn
    except ImportError as exc:
        raise RenderError(
            f"denoising needs Intel Open Image Denoise: run 'pip install pyoidn' (or 'pip install translucency[denoise]'); import failed: {exc}"
        ) from None
    except OSError as exc:  # the bundled libOpenImageDenoise.so failed to load
        raise RenderError(
            f"pyoidn is installed but its native library does not load ({exc}); reinstall with 'pip install --force-reinstall pyoidn'"
        ) from None
    return pyoidn


def denoise_image(
    color: np.ndarray,
    *,
    albedo: np.ndarray | None = None,
    normal: np.ndarray | None = None,
    quality: str = "high",
) -> np.ndarray:
    """Denoise a linear HDR render with OIDN's ``RT`` filter on the CPU.

    Parameters
    ----------
    color : ndarray, H x W x 3
        Noisy linear radiance (non-negative; negative residue is clamped to zero).
    albedo : ndarray, H x W x 3, optional
        First-hit albedo in [0, 1] (clipped), e.g. from :func:`render_features`.
    normal : ndarray, H x W x 3, optional
        Shading normals in [-1, 1] (world space is fine). Needs ``albedo`` too (OIDN's rule).
    quality : {"high", "balanced", "fast"}, default="high"
        OIDN's quality/speed trade-off.

    Returns
    -------
    ndarray, H x W x 3, float32
        The denoised image, linear, non-negative.

    Raises
    ------
    RenderError
        ``pyoidn`` missing, images of the wrong shape, a normal buffer without albedo, or a failure
        inside OIDN.
    """
    pyoidn = require_pyoidn()
    c = _rgb(color, "color")
    buffers = {}
    if normal is not None and albedo is None:
        raise RenderError("OIDN uses a normal buffer only together with an albedo buffer; pass albedo= too")
    for name, buf, lo in (("albedo", albedo, 0.0), ("normal", normal, -1.0)):
        if buf is not None:
            b = _rgb(buf, name)
            if b.shape != c.shape:
                raise RenderError(
                    f"{name} buffer is {b.shape[0]} x {b.shape[1]} but the colour is {c.shape[0]} x {c.shape[1]}; render both at one resolution"
                )
            buffers[name] = np.ascontiguousarray(np.clip(b, lo, 1.0), dtype=np.float32)
    if quality not in ("high", "balanced", "fast"):
        raise RenderError(f"unknown OIDN quality {quality!r}; choose high, balanced or fast")
    try:
        out = pyoidn.denoise(
            np.ascontiguousarray(np.maximum(c, 0.0), dtype=np.float32),
            buffers.get("albedo"),
            buffers.get("normal"),
            hdr=True,
            clean_aux=False,
            quality=quality,
        )
    except (RuntimeError, ValueError, TypeError) as exc:
        raise RenderError(f"OIDN failed to denoise a {c.shape[0]} x {c.shape[1]} image: {exc}") from None
    return np.maximum(np.asarray(out, dtype=np.float32), 0.0)


def render_features(
    scene: Mapping[str, Any],
    *,
    spp: int = DEFAULT_AOV_SPP,
    seed: int = 0,
    variant: str | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Render the albedo and shading-normal buffers of a scene dict with Mitsuba's ``aov`` integrator.

    Parameters
    ----------
    scene : dict
        A scene dict as :func:`translucency.stimuli.scene.build_scene` returns; it is not modified
        (its integrator is swapped in a copy).
    spp : int, default=16
        Samples per pixel of the feature buffers.
    seed : int, default=0
        Sampler seed.
    variant : str, optional
        Mitsuba variant (the toolkit's default when None).

    Returns
    -------
    albedo, normal : ndarray, H x W x 3, float32
        First-hit albedo and world-space shading normal (zero where a ray leaves the scene).

    Raises
    ------
    RenderError
        Mitsuba cannot load or render the scene.
    """
    from ._mitsuba import mitsuba_module
    from .render import load_scene

    if int(spp) < 1:
        raise RenderError(f"feature buffer spp must be at least 1, got {spp}")
    mi = mitsuba_module(variant)
    features = copy.deepcopy(dict(scene))
    features["integrator"] = dict(AOV_INTEGRATOR)
    try:
        loaded = load_scene(features, variant=variant)
        image = np.asarray(mi.render(loaded, spp=int(spp), seed=int(seed)), dtype=np.float32)
    except RenderError:
        raise
    except Exception as exc:  # Mitsuba raises RuntimeError/ValueError with long text
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise RenderError(f"cannot render the albedo/normal buffers of this scene: {first}") from None
    if image.ndim != 3 or image.shape[-1] < 6:
        raise RenderError(f"the aov integrator returned {image.shape} instead of 6 channels (albedo, normal)")
    return np.ascontiguousarray(image[..., 0:3]), np.ascontiguousarray(image[..., 3:6])


def denoise_render(
    color: np.ndarray,
    scene: Mapping[str, Any],
    *,
    features: str = "albedo+normal",
    aov_spp: int = DEFAULT_AOV_SPP,
    seed: int = 0,
    variant: str | None = None,
    quality: str = "high",
) -> np.ndarray:
    """Denoise a render of ``scene``, rendering the feature buffers it asks for.

    Parameters
    ----------
    color : ndarray, H x W x 3
        The noisy render of ``scene`` (e.g. from :func:`translucency.stimuli.render.render_image`).
    scene : dict
        The scene dict it was rendered from.
    features : {"none", "albedo", "albedo+normal"}, default="albedo+normal"
        Which feature buffers guide the filter.
    aov_spp, seed, variant
        Passed to :func:`render_features`.
    quality : str, default="high"
        Passed to :func:`denoise_image`.

    Returns
    -------
    ndarray, H x W x 3, float32
        The denoised image.

    Raises
    ------
    RenderError
        Unknown ``features``, or any error of :func:`render_features` / :func:`denoise_image`.
    """
    if features not in FEATURES:
        raise RenderError(f"unknown denoise features {features!r}; choose one of {', '.join(FEATURES)}")
    require_pyoidn()
    if features == "none":
        return denoise_image(color, quality=quality)
    albedo, normal = render_features(scene, spp=aov_spp, seed=seed, variant=variant)
    return denoise_image(color, albedo=albedo, normal=normal if features == "albedo+normal" else None, quality=quality)


def _rgb(image: np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(image)
    if a.ndim != 3 or a.shape[-1] != 3 or min(a.shape[:2]) == 0:
        raise RenderError(f"{name} must be an H x W x 3 image, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise RenderError(f"{name} image has NaN or infinite pixels; re-render it before denoising")
    return a.astype(np.float32, copy=False)
