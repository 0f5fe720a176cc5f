"""The anisoshading ratio (Kiyokawa, Nagai, Yamauchi and Kim 2022) and the distance ``|r_a - r_b|``.

Translucent objects blur the shading of their diffuse regions while their specular highlights stay
sharp and oriented along the surface; Kiyokawa et al. relate the perception of translucency to how
anisotropic the shading is inside the highlights compared with the rest of the surface. This module
computes that as one scalar per image:

1. luminance ``Y`` (Rec. 709) of the linear image;
2. a bank of 24 odd-symmetric filters at 15-degree steps: first derivatives of a Gaussian
   (``sigma`` = 1.5 px, 9 x 9 support), each of unit L2 norm so that white noise excites every
   orientation equally; the responses are taken with reflecting borders;
3. oriented energy ``E_k``: squared responses, blurred with a Gaussian (``pooling_sigma`` = 2 px)
   and downsampled by 2 (every second pixel);
4. per pixel, the anisotropy ``A = 1 - sqrt(min_k E_k / max_k E_k)`` (0 for isotropic structure or
   no structure at all, 1 for a perfectly oriented edge);
5. over the object's pixels (on the downsampled grid): highlights are ``Y >= mean(Y) + 1 std(Y)``,
   diffuse pixels are the rest with ``Y > diffuse_floor * mean(Y)`` (dark pixels, where the
   orientation is noise, count as neither);
6. the ratio ``r = mean(A over highlights) / mean(A over diffuse)``.

Opposite orientations of an odd-symmetric filter are negatives of each other, so after squaring the
24 filters give 12 distinct energies; the bank is kept at 24 to follow the paper's description.
The derivative of a Gaussian is steerable, so the 24 pooled energies are computed exactly from two
basis convolutions and three pooled maps (see :func:`anisotropy_map`), batched over images.

The object mask comes from the stimulus set (the ``mask`` column of ``stimuli.csv``: a PNG written by
the renderer) where known. Without a mask, the object is every pixel whose luminance exceeds
``mask_threshold`` (default 0.02) times the image's 99th-percentile luminance: right for objects on a
dark background, too generous for a lit ground plane (pass the renderer's mask there).

References
----------
Kiyokawa, Nagai, Yamauchi and Kim (2022), "The perception of translucency from surface gloss",
Vision Research 205, 108140.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from ..errors import MetricError
from ..images import luminance
from .base import ImageLike, Images, Masks, Metric, as_image_batch, as_mask_batch, check_image_pair, symmetrize

__all__ = [
    "oriented_filter_bank",
    "anisotropy_map",
    "anisoshading_ratio",
    "anisoshading_ratios",
    "anisoshading_distance",
    "AnisoshadingMetric",
]

#: Defaults (see the module docstring).
N_ORIENTATIONS = 24
FILTER_SIGMA = 1.5
FILTER_SIZE = 9
POOLING_SIGMA = 2.0
HIGHLIGHT_STD = 1.0
DIFFUSE_FLOOR = 0.05
MASK_THRESHOLD = 0.02
#: Images processed together (bounds memory at about 24 x chunk x H x W float64).
_CHUNK = 16


def _filter_grid(n_orientations: int, sigma: float, size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The kernel's pixel offsets x and y, its (unnormalised) Gaussian, and the filter angles in radians."""
    r = size // 2
    y, x = np.mgrid[-r : r + 1, -r : r + 1].astype(np.float64)
    gauss = np.exp(-(x * x + y * y) / (2.0 * sigma * sigma))
    return x, y, gauss, np.deg2rad(np.arange(n_orientations) * 360.0 / n_orientations)


def oriented_filter_bank(
    n_orientations: int = N_ORIENTATIONS, *, sigma: float = FILTER_SIGMA, size: int = FILTER_SIZE
) -> np.ndarray:
    """Odd-symmetric oriented filters: first derivatives of a Gaussian at ``360 / n`` degree steps.

    Returns
    -------
    ndarray
        ``n_orientations x size x size`` float64; filter ``k`` is the derivative along the
        direction at ``k * 360 / n_orientations`` degrees (x to the right, y down), with unit L2
        norm and zero sum.
    """
    if n_orientations < 2 or size < 3 or size % 2 == 0 or sigma <= 0:
        raise MetricError(
            f"filter bank needs n_orientations >= 2, an odd size >= 3 and sigma > 0 (got {n_orientations}, {size}, {sigma})"
        )
    x, y, gauss, angles = _filter_grid(n_orientations, sigma, size)
    bank = (np.cos(angles)[:, None, None] * x + np.sin(angles)[:, None, None] * y) * gauss
    return bank / np.sqrt((bank * bank).sum(axis=(1, 2), keepdims=True))


def anisotropy_map(
    luminances: np.ndarray,
    *,
    n_orientations: int = N_ORIENTATIONS,
    filter_sigma: float = FILTER_SIGMA,
    filter_size: int = FILTER_SIZE,
    pooling_sigma: float = POOLING_SIGMA,
) -> np.ndarray:
    """Per-pixel anisotropy ``A = 1 - sqrt(min_k E_k / max_k E_k)`` of a batch of luminance images.

    Parameters
    ----------
    luminances : ndarray
        N x H x W (or H x W) linear luminance.

    Returns
    -------
    ndarray
        N x ceil(H/2) x ceil(W/2) (or the 2-D map), float64, in [0, 1]; 0 where no filter responds.
    """
    from scipy.ndimage import gaussian_filter
    from scipy.signal import fftconvolve

    lum = np.asarray(luminances, dtype=np.float64)
    single = lum.ndim == 2
    if single:
        lum = lum[None]
    oriented_filter_bank(n_orientations, sigma=filter_sigma, size=filter_size)  # validates the options
    r = filter_size // 2
    # The first derivative of a Gaussian is steerable, exactly so on the sampled grid: the filter at
    # angle t is (cos t * Gx + sin t * Gy) / n_t, with Gx, Gy the x- and y-derivative kernels and n_t
    # its L2 norm. So each pooled energy blur(r_t^2) follows from three pooled maps
    # blur(rx^2), blur(rx*ry), blur(ry^2): 2 convolutions and 3 blurs instead of 24 and 24, with the
    # same values as filtering with the whole bank (tests/metrics/test_anisoshading.py does that).
    xx, yy, gauss, angles = _filter_grid(n_orientations, filter_sigma, filter_size)
    basis = np.stack([xx * gauss, yy * gauss])
    cos, sin = np.cos(angles), np.sin(angles)
    norms_sq = ((cos[:, None, None] * basis[0] + sin[:, None, None] * basis[1]) ** 2).sum(axis=(1, 2))
    out = []
    for start in range(0, len(lum), _CHUNK):
        # Reflecting borders (the edge pixel repeated, scipy.ndimage's 'reflect'), then a 'valid'
        # FFT convolution of the whole chunk with both basis kernels at once.
        padded = np.pad(lum[start : start + _CHUNK], ((0, 0), (r, r), (r, r)), mode="symmetric")
        rx, ry = np.moveaxis(fftconvolve(padded[:, None], basis[None], mode="valid", axes=(-2, -1)), 1, 0)
        pooled = [
            gaussian_filter(m, sigma=(0, pooling_sigma, pooling_sigma), mode="reflect")[..., ::2, ::2]
            for m in (rx * rx, rx * ry, ry * ry)
        ]
        energy = (
            (cos * cos)[:, None, None, None] * pooled[0][None]
            + (2 * cos * sin)[:, None, None, None] * pooled[1][None]
            + (sin * sin)[:, None, None, None] * pooled[2][None]
        ) / norms_sq[:, None, None, None]
        e_min = energy.min(axis=0)
        e_max = energy.max(axis=0)
        # Round-off leaves tiny negatives where the true energy is 0; such pixels have no structure.
        floor = 1e-12 * max(float(e_max.max()), 1e-300)
        ok = e_max > floor
        ratio = np.where(ok, np.clip(e_min, 0.0, None) / np.where(ok, e_max, 1.0), 1.0)
        out.append(1.0 - np.sqrt(ratio))
    result = np.concatenate(out)
    return result[0] if single else result


def _object_mask(lum: np.ndarray, mask: np.ndarray | None, mask_threshold: float) -> np.ndarray:
    if mask is not None:
        return np.asarray(mask, dtype=bool)
    return lum > mask_threshold * float(np.percentile(lum, 99.0))


def _ratio_from_maps(
    a_map: np.ndarray,
    lum_small: np.ndarray,
    obj_small: np.ndarray,
    *,
    highlight_std: float,
    diffuse_floor: float,
    label: str,
) -> float:
    values = lum_small[obj_small]
    if values.size < 2:
        raise MetricError(f"{label}: the object mask covers {values.size} pixel(s) at half resolution; check the mask")
    mean, std = float(values.mean()), float(values.std())
    highlight = obj_small & (lum_small >= mean + highlight_std * std)
    diffuse = obj_small & ~highlight & (lum_small > diffuse_floor * mean)
    if not highlight.any() or not diffuse.any():
        kind = "highlight" if not highlight.any() else "diffuse"
        raise MetricError(
            f"{label}: no {kind} pixels inside the object mask (uniform luminance?); the anisoshading ratio needs both"
        )
    a_diffuse = float(a_map[diffuse].mean())
    if a_diffuse <= 0.0:
        raise MetricError(f"{label}: the diffuse region has no oriented structure (A = 0); the ratio is undefined")
    return float(a_map[highlight].mean()) / a_diffuse


def anisoshading_ratios(
    images: Images,
    masks: Masks = None,
    *,
    n_orientations: int = N_ORIENTATIONS,
    filter_sigma: float = FILTER_SIGMA,
    filter_size: int = FILTER_SIZE,
    pooling_sigma: float = POOLING_SIGMA,
    highlight_std: float = HIGHLIGHT_STD,
    diffuse_floor: float = DIFFUSE_FLOOR,
    mask_threshold: float = MASK_THRESHOLD,
) -> np.ndarray:
    """The anisoshading ratio of every image of a batch (vectorised filtering).

    Parameters
    ----------
    images : sequence of images or N x H x W x C array
        Linear images of one shape.
    masks : sequence of (H x W bool or None), optional
        Object masks; None (or a None entry) uses the luminance threshold of the module docstring.

    Returns
    -------
    ndarray
        N float64 ratios.

    Raises
    ------
    MetricError
        An image without highlight or diffuse pixels in its mask (named by index), mismatched masks.
    """
    batch = as_image_batch(images)
    mask_list = as_mask_batch(masks, len(batch), batch.shape[1:3])
    lum = np.stack([luminance(im) for im in batch]).astype(np.float64)
    a_maps = anisotropy_map(
        lum,
        n_orientations=n_orientations,
        filter_sigma=filter_sigma,
        filter_size=filter_size,
        pooling_sigma=pooling_sigma,
    )
    ratios = np.empty(len(batch))
    for i in range(len(batch)):
        obj = _object_mask(lum[i], mask_list[i], mask_threshold)
        ratios[i] = _ratio_from_maps(
            a_maps[i],
            lum[i, ::2, ::2],
            obj[::2, ::2],
            highlight_std=highlight_std,
            diffuse_floor=diffuse_floor,
            label=f"image {i}",
        )
    return ratios


def anisoshading_ratio(image: ImageLike, mask: Any = None, **options: Any) -> float:
    """The anisoshading ratio of one linear image (see the module docstring; options as
    :func:`anisoshading_ratios`).

    Examples
    --------
    >>> import numpy as np
    >>> y, x = np.mgrid[0:64, 0:64]
    >>> shading = 0.2 + 0.1 * np.sin(x / 5.0) * np.cos(y / 7.0) + 1.5 * np.exp(-((x - 40) ** 2 + (y - 20) ** 2 / 9) / 20)
    >>> r = anisoshading_ratio(shading)
    >>> bool(r > 0)
    True
    """
    return float(anisoshading_ratios([image], None if mask is None else [mask], **options)[0])


def anisoshading_distance(
    image_a: ImageLike, image_b: ImageLike, *, mask_a: Any = None, mask_b: Any = None, **options: Any
) -> float:
    """``|r_a - r_b|``: the difference of the two images' anisoshading ratios.

    Raises
    ------
    MetricError
        Shapes differ, values are not finite, or a ratio is undefined (see :func:`anisoshading_ratios`).
    """
    a, b = check_image_pair(image_a, image_b)
    r = anisoshading_ratios(np.stack([a, b]), [mask_a, mask_b], **options)
    return float(abs(r[0] - r[1]))


# A dataclass so that the options are declared once, as fields (its generated keyword-only __init__
# is what the registry's option check binds to); eq and repr stay Metric's.
@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class AnisoshadingMetric(Metric):
    """Registry wrapper: ``pairwise`` computes each image's ratio once, then ``|r_i - r_j|``.

    Options (keyword-only) are those of :func:`anisoshading_ratios`.
    """

    name = "anisoshading"
    uses_masks = True

    n_orientations: int = N_ORIENTATIONS
    filter_sigma: float = FILTER_SIGMA
    filter_size: int = FILTER_SIZE
    pooling_sigma: float = POOLING_SIGMA
    highlight_std: float = HIGHLIGHT_STD
    diffuse_floor: float = DIFFUSE_FLOOR
    mask_threshold: float = MASK_THRESHOLD

    def __post_init__(self) -> None:
        oriented_filter_bank(self.n_orientations, sigma=self.filter_sigma, size=self.filter_size)  # validates

    def options(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def ratios(self, images: Images, masks: Masks = None) -> np.ndarray:
        """Each image's anisoshading ratio."""
        return anisoshading_ratios(images, masks, **self.options())

    def distance(self, image_a: ImageLike, image_b: ImageLike, *, mask_a: Any = None, mask_b: Any = None) -> float:
        return anisoshading_distance(image_a, image_b, mask_a=mask_a, mask_b=mask_b, **self.options())

    def pairwise(self, images: Images, masks: Masks = None, *, show_progress: bool | None = False) -> np.ndarray:
        r = self.ratios(images, masks)
        return symmetrize(np.abs(r[:, None] - r[None, :]))
