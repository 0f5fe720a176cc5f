"""The metric interface, the registry and the one shared input check.

Every metric works on *linear* HDR images: H x W (one channel) or H x W x C float arrays, or for
:meth:`Metric.pairwise` a sequence of them or one stacked N x H x W x C array. Arrays of dtype
``uint8`` are taken to be sRGB-encoded 8-bit images and are decoded to linear with
:func:`translucency.images.srgb_to_linear` (exactly what :func:`translucency.images.read_image` does
for PNG/JPEG files); a path is read with :func:`~translucency.images.read_image`.
"""

from __future__ import annotations

import importlib
import inspect
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence, Union

import numpy as np

from .._progress import progress
from ..errors import MetricError
from ..images import read_image, srgb_to_linear

__all__ = [
    "Metric",
    "ImageLike",
    "Images",
    "Masks",
    "as_linear_image",
    "as_image_batch",
    "check_image_pair",
    "get",
    "names",
    "MetricEntry",
    "entry",
    "debiasable_names",
    "register",
    "symmetrize",
    "as_mask_batch",
]

ImageLike = Union[np.ndarray, str, os.PathLike]
#: Several images: a sequence of :data:`ImageLike`, or one stacked N x H x W (x C) array.
Images = Union[Sequence[ImageLike], np.ndarray]
#: One H x W boolean object mask (or None) per image, or None for no masks.
Masks = Union[Sequence[Any], None]


def as_linear_image(image: ImageLike, *, label: str = "image") -> np.ndarray:
    """One image as linear float32 H x W x C (a 2-D array becomes H x W x 1).

    ``uint8`` arrays are sRGB-decoded; paths are read with :func:`translucency.images.read_image`.

    Raises
    ------
    MetricError
        Not 2-D or 3-D, empty, or with non-finite values.
    """
    if isinstance(image, (str, os.PathLike)):
        arr = read_image(Path(image))
    else:
        arr = np.asarray(image)
        if arr.dtype == np.uint8:
            # 8-bit images are display-encoded: decode to linear like read_image does for PNG/JPEG.
            arr = srgb_to_linear(arr.astype(np.float32) / 255.0)
        elif arr.dtype == bool or not np.issubdtype(arr.dtype, np.number):
            raise MetricError(f"{label} has dtype {arr.dtype}; pass a linear float image or a uint8 sRGB image")
        arr = arr.astype(np.float32, copy=False)
    if arr.ndim == 2:
        arr = arr[..., None]
    if arr.ndim != 3 or arr.size == 0:
        raise MetricError(f"{label} has shape {arr.shape}; expected H x W or H x W x C")
    if not np.isfinite(arr).all():
        bad = int(np.size(arr) - np.count_nonzero(np.isfinite(arr)))
        raise MetricError(f"{label} has {bad} non-finite value(s) (NaN or inf); fix or re-render it")
    return arr


def check_image_pair(image_a: ImageLike, image_b: ImageLike) -> tuple[np.ndarray, np.ndarray]:
    """The shared pair check of every metric: both linear, same shape, finite.

    Returns
    -------
    (ndarray, ndarray)
        Both images as linear float32 H x W x C.

    Raises
    ------
    MetricError
        Shapes differ, or an image is malformed (see :func:`as_linear_image`).
    """
    a = as_linear_image(image_a, label="image_a")
    b = as_linear_image(image_b, label="image_b")
    if a.shape != b.shape:
        raise MetricError(f"images differ in shape: {a.shape} and {b.shape}; resize or re-render to one resolution")
    return a, b


def as_image_batch(images: Images) -> np.ndarray:
    """A batch of images as linear float32 N x H x W x C, all of one shape.

    A 4-D array is N x H x W x C; a 3-D array is N x H x W (one channel); a sequence holds images
    accepted by :func:`as_linear_image`.

    Raises
    ------
    MetricError
        An empty batch, images of different shapes, or a malformed image (named by index).
    """
    if isinstance(images, np.ndarray) and images.ndim in (3, 4) and images.dtype != object:
        arr = images[..., None] if images.ndim == 3 else images
        if arr.shape[0] == 0:
            raise MetricError("no images given")
        if arr.dtype == np.uint8:
            arr = srgb_to_linear(arr.astype(np.float32) / 255.0)
        arr = np.asarray(arr, dtype=np.float32)
        if not np.isfinite(arr).all():
            bad = np.flatnonzero(~np.isfinite(arr).reshape(len(arr), -1).all(axis=1))
            raise MetricError(f"image {int(bad[0])} has non-finite values (NaN or inf); fix or re-render it")
        return arr
    items = list(images)
    if not items:
        raise MetricError("no images given")
    arrays = [as_linear_image(im, label=f"image {i}") for i, im in enumerate(items)]
    for i, arr in enumerate(arrays):
        if arr.shape != arrays[0].shape:
            raise MetricError(
                f"image {i} has shape {arr.shape} but image 0 has {arrays[0].shape}; all images must have one shape"
            )
    return np.stack(arrays)


def as_mask_batch(masks: Sequence[Any] | np.ndarray | None, n: int, shape: tuple[int, int]) -> list[np.ndarray | None]:
    """Object masks for a batch: None, or one H x W boolean mask (or None) per image."""
    if masks is None:
        return [None] * n
    items = list(masks)
    if len(items) != n:
        raise MetricError(f"{len(items)} masks given for {n} images; give one per image (or None)")
    out: list[np.ndarray | None] = []
    for i, m in enumerate(items):
        if m is None:
            out.append(None)
            continue
        arr = np.asarray(m)
        if arr.ndim == 3:
            arr = arr[..., 0]
        if arr.shape != shape:
            raise MetricError(f"mask {i} has shape {arr.shape} but the images are {shape}")
        out.append(arr > (0.5 if arr.dtype != bool else 0))
    return out


def symmetrize(matrix: np.ndarray) -> np.ndarray:
    """Average ``matrix`` with its transpose and zero the diagonal exactly (float64)."""
    m = np.asarray(matrix, dtype=np.float64)
    m = 0.5 * (m + m.T)
    np.fill_diagonal(m, 0.0)
    return m


class Metric:
    """A named image distance.

    Subclasses set :attr:`name`, implement :meth:`distance`, and may override :meth:`pairwise`
    with something faster than the double loop (which is the reference it must agree with).

    Attributes
    ----------
    name : str
        The registry name.
    """

    name: str = ""
    #: Whether the distance uses object masks (only anisoshading does).
    uses_masks: bool = False

    def distance(self, image_a: ImageLike, image_b: ImageLike, *, mask_a=None, mask_b=None) -> float:
        """The distance between two linear images (masks are ignored unless :attr:`uses_masks`)."""
        raise NotImplementedError

    def pairwise(self, images: Images, masks: Masks = None, *, show_progress: bool | None = False) -> np.ndarray:
        """The N x N distance matrix of ``images`` (symmetric, zero diagonal, float64).

        ``masks`` (one H x W boolean object mask or None per image) matter only where
        :attr:`uses_masks`; ``show_progress`` draws a bar on stderr for the slow metrics (None: when
        stderr is a terminal). The default is the double loop over :meth:`distance`; metrics
        override it with batched code that must agree with that loop.
        """
        batch = as_image_batch(images)
        mask_list = as_mask_batch(masks, len(batch), batch.shape[1:3])
        n = len(batch)
        out = np.zeros((n, n))
        for i in progress(range(n), total=n, desc=f"{self.name} rows", enabled=show_progress):
            for j in range(i + 1, n):
                out[i, j] = self.distance(batch[i], batch[j], mask_a=mask_list[i], mask_b=mask_list[j])
        return symmetrize(out + out.T)

    def options(self) -> dict[str, Any]:
        """The options this metric was built with (for provenance)."""
        return {}

    def __repr__(self) -> str:
        opts = ", ".join(f"{k}={v!r}" for k, v in self.options().items())
        return f"{type(self).__name__}({opts})"


@dataclass(frozen=True)
class MetricEntry:
    """A registered metric: how to build it and what it can do (readable without building it).

    Attributes
    ----------
    factory : str or callable
        ``"module:attribute"`` (imported only when the metric is built, so torch stays optional)
        or a callable ``factory(**options) -> Metric``.
    debiasable : bool
        Its squared distances add the independent noise variances of both images, so render noise
        can be subtracted (:func:`translucency.metrics.debias.debias_distance_matrix`).
    cpu_only : bool
        It runs on NumPy and takes no ``device`` option (the command line's ``--device`` is dropped).
    """

    factory: str | Callable[..., Metric]
    debiasable: bool = False
    cpu_only: bool = False


# In the order of the paper's Table 1.
_REGISTRY: dict[str, MetricEntry] = {
    "cubic_root": MetricEntry("translucency.metrics.cubic_root:CubicRootMetric", debiasable=True, cpu_only=True),
    "anisoshading": MetricEntry("translucency.metrics.anisoshading:AnisoshadingMetric", cpu_only=True),
    "ms_ssim": MetricEntry("translucency.metrics.ms_ssim:MsSsimMetric"),
    "fovvideovdp": MetricEntry("translucency.metrics.fovvideovdp:FovVideoVdpMetric"),
    "lpips": MetricEntry("translucency.metrics.lpips:LpipsMetric"),
    # beyond the paper: channel weights over LPIPS's backbone fitted to triplets (study learn-metric)
    "learned": MetricEntry("translucency.metrics.learned:LearnedMetric"),
}
_BUILT_IN = frozenset(_REGISTRY)


def names() -> list[str]:
    """The registered metric names, in the order of the paper's Table 1 (then ``learned``)."""
    return list(_REGISTRY)


def entry(name: str) -> MetricEntry | None:
    """The registry entry of ``name`` (None when no metric has that name)."""
    return _REGISTRY.get(name)


def debiasable_names() -> list[str]:
    """The registered metrics whose distances can be debiased for render noise."""
    return [name for name, e in _REGISTRY.items() if e.debiasable]


def register(name: str, factory: Callable[..., Metric], *, debiasable: bool = False, cpu_only: bool = False) -> None:
    """Register a metric factory under ``name`` (``factory(**options) -> Metric``; see :class:`MetricEntry`)."""
    if not name or not name.isidentifier():
        raise MetricError(f"metric name {name!r} must be a Python identifier")
    _REGISTRY[name] = MetricEntry(factory, debiasable=debiasable, cpu_only=cpu_only)


def unregister(name: str) -> None:
    """Remove the metric registered as ``name`` (see :func:`register`); the built-in ones stay.

    Raises
    ------
    MetricError
        ``name`` is a built-in metric or not registered.
    """
    if name in _BUILT_IN:
        raise MetricError(f"metric {name!r} is built in and cannot be unregistered")
    if _REGISTRY.pop(name, None) is None:
        raise MetricError(f"no metric {name!r} is registered")


def get(name: str, **options: Any) -> Metric:
    """The metric registered as ``name``, built with ``options``.

    Raises
    ------
    MetricError
        Unknown name (the message lists the names), a bad option, or a missing optional
        dependency (torch for ``ms_ssim``, ``fovvideovdp`` and ``lpips``).

    Examples
    --------
    >>> import numpy as np
    >>> from translucency.metrics import get
    >>> get("cubic_root").distance(np.zeros((2, 2)), np.ones((2, 2)))
    2.0
    """
    registered = _REGISTRY.get(name)
    if registered is None:
        raise MetricError(f"unknown metric {name!r}; choose one of {', '.join(names())}")
    factory = registered.factory
    if isinstance(factory, str):
        module_name, attr = factory.split(":")
        factory = getattr(importlib.import_module(module_name), attr)
    try:
        inspect.signature(factory).bind(**options)
    except TypeError as exc:
        raise MetricError(f"metric {name!r}: bad option(s) {', '.join(sorted(options))} ({exc})") from None
    return factory(**options)
