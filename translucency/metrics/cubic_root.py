"""The cubic root metric (Ngan et al. 2006; Gkioulekas et al. 2013).

The L2 norm, over all pixels and channels, of the difference of the per-pixel cube roots of two
linear images. The cube root roughly mimics the compressive response of lightness to luminance
(CIE L* is a cube root above its linear toe), so differences in dark regions count more than in a
plain L2 of linear radiance.

References
----------
Ngan, Durand and Matusik (2006), "Image-driven navigation of analytical BRDF models", EGSR.
Gkioulekas, Xiao, Zhao, Adelson, Zickler and Bala (2013), "Understanding the role of phase function
in translucent appearance", ACM TOG 32(5).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .base import ImageLike, Images, Masks, Metric, as_image_batch, check_image_pair, symmetrize
from .debias import cube_root_transform

__all__ = ["cubic_root_distance", "cubic_root_pairwise", "cube_root_features", "CubicRootMetric"]


def cube_root_features(images: np.ndarray) -> np.ndarray:
    """Per-pixel cube roots of an N x H x W x C batch, flattened to N x (H*W*C), float64.

    Negative values (floating-point residue of a renderer or denoiser; radiance is never negative)
    count as 0: it is :func:`translucency.metrics.debias.cube_root_transform`, so the noise
    estimates of the stimulus set and the distances share one transform.
    """
    batch = np.asarray(images)
    return cube_root_transform(batch.reshape(len(batch), -1))


def cubic_root_distance(image_a: ImageLike, image_b: ImageLike, *, rms: bool = False) -> float:
    """The cubic root distance ``|| a^(1/3) - b^(1/3) ||_2`` over all pixels and channels.

    Parameters
    ----------
    image_a, image_b : ndarray or path
        Linear images of one shape (H x W or H x W x C); uint8 arrays are sRGB-decoded first.
    rms : bool, default=False
        Divide by ``sqrt(H * W * C)``: the root-mean-square difference per value, which does not
        grow with the resolution (the scale of per-image errors such as the paper's 0.037-0.048
        inverse-rendering errors). The default is the plain norm the noise estimates use.

    Returns
    -------
    float
        The distance (0 for identical images).

    Raises
    ------
    MetricError
        Shapes differ or values are not finite.

    Examples
    --------
    >>> import numpy as np
    >>> cubic_root_distance(np.full((1, 2), 8.0), np.full((1, 2), 1.0))  # sqrt(2 * (2 - 1)**2)
    1.4142135623730951
    """
    a, b = check_image_pair(image_a, image_b)
    diff = cube_root_transform(a) - cube_root_transform(b)
    total = float(np.sum(diff * diff))
    return float(np.sqrt(total / diff.size if rms else total))


def cubic_root_pairwise(images: Images, *, rms: bool = False) -> np.ndarray:
    """The N x N cubic root distance matrix through one matrix product.

    ``||x_i - x_j||^2 = |x_i|^2 + |x_j|^2 - 2 x_i . x_j`` with the Gram matrix ``X X^T`` of the
    cube-root features. The features are centred on their mean first (distances do not change),
    which keeps the cancellation error small for near-identical images; tiny negative squares from
    rounding are clamped to 0, and the diagonal is exactly 0.

    Returns
    -------
    ndarray
        N x N float64, symmetric, zero diagonal.
    """
    features = cube_root_features(as_image_batch(images))
    features -= features.mean(axis=0, keepdims=True)
    gram = features @ features.T
    sq_norms = np.diag(gram).copy()
    squared = sq_norms[:, None] + sq_norms[None, :] - 2.0 * gram
    np.maximum(squared, 0.0, out=squared)
    if rms:
        squared /= features.shape[1]
    return symmetrize(np.sqrt(squared))


class CubicRootMetric(Metric):
    """Registry wrapper of :func:`cubic_root_distance`.

    Parameters
    ----------
    rms : bool, default=False
        Per-value root-mean-square instead of the plain norm (see :func:`cubic_root_distance`).
    """

    name = "cubic_root"

    def __init__(self, *, rms: bool = False) -> None:
        self.rms = bool(rms)

    def options(self) -> dict[str, Any]:
        return {"rms": self.rms}

    def distance(self, image_a: ImageLike, image_b: ImageLike, *, mask_a: Any = None, mask_b: Any = None) -> float:
        return cubic_root_distance(image_a, image_b, rms=self.rms)

    def pairwise(self, images: Images, masks: Masks = None, *, show_progress: bool | None = False) -> np.ndarray:
        return cubic_root_pairwise(images, rms=self.rms)
