"""MS-SSIM (Wang, Simoncelli and Bovik 2003) with pytorch-msssim; distance ``1 - MS-SSIM``.

HDR preparation: each linear image is display-encoded as the stimulus previews are: scaled by
``2**exposure`` (default 0: linear 1.0 is display white), clipped to [0, 1] and sRGB-encoded,
then compared with ``data_range=1`` (colour images: MS-SSIM per channel, averaged over channels,
as pytorch-msssim does).

Image size: the standard five scales with an 11-pixel window need a shorter side above
``(11 - 1) * 2**4 = 160`` pixels (pytorch-msssim asserts it). Smaller images use as many scales as
fit (the largest ``s`` with ``min(H, W) > 10 * 2**(s - 1)``: 4 scales at 128 px, 3 at 48 px, 1 below
21 px) with the first ``s`` of Wang et al.'s weights renormalised to sum to 1 — so the finest scales
keep their relative importance and no image is resampled. Below 11 pixels the window shrinks to the
largest odd size that fits. With five scales the library's ``ms_ssim`` is called as is; with fewer
the same loop is run over the library's own ``_ssim`` per scale.

References
----------
Wang, Simoncelli and Bovik (2003), "Multiscale structural similarity for image quality assessment",
Asilomar Conference on Signals, Systems and Computers.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._progress import progress
from ..errors import MetricError
from ._torch import display_encode, require, torch_device
from .base import ImageLike, Images, Masks, Metric, as_image_batch, check_image_pair, symmetrize

__all__ = ["MS_SSIM_WEIGHTS", "ms_ssim_scales", "ms_ssim_distance", "MsSsimMetric"]

#: Wang et al. (2003) scale weights, finest first (pytorch-msssim's defaults).
MS_SSIM_WEIGHTS = (0.0448, 0.2856, 0.3001, 0.2363, 0.1333)
WIN_SIZE = 11
WIN_SIGMA = 1.5
#: Pairs per batch in ``pairwise`` (bounds memory at about 20 x pairs x C x H x W floats).
_PAIRS_PER_BATCH = 64


def ms_ssim_scales(height: int, width: int, win_size: int = WIN_SIZE) -> tuple[int, int]:
    """How many scales (at most 5) and which window size an image of this size gets.

    Returns
    -------
    (int, int)
        ``(scales, win_size)``: the largest ``s <= 5`` with ``min(height, width) > (win - 1) * 2**(s - 1)``,
        and the window (``win_size``, or the largest odd size <= the shorter side when that is smaller).
    """
    side = min(int(height), int(width))
    if side < 1:
        raise MetricError(f"image of size {height} x {width} is empty")
    win = win_size if side > win_size - 1 else (side if side % 2 == 1 else side - 1)
    win = max(win, 1)
    scales = 1
    # next scale if the window still fits after one more halving (and the image is not 1 pixel)
    while scales < len(MS_SSIM_WEIGHTS) and side > (win - 1) * 2**scales and side >= 2**scales:
        scales += 1
    return scales, win


def _scale_weights(scales: int) -> np.ndarray:
    """Wang et al.'s weights of the finest ``scales`` scales, renormalised to sum to 1 when fewer than
    five (all five are used as published; they sum to 1.0001)."""
    weights = np.asarray(MS_SSIM_WEIGHTS[:scales], dtype=np.float64)
    return weights if scales == len(MS_SSIM_WEIGHTS) else weights / weights.sum()


def _ms_ssim_torch(x: Any, y: Any, *, scales: int, win_size: int) -> Any:
    """MS-SSIM of two N x C x H x W tensors in [0, 1] (N values)."""
    import torch
    import torch.nn.functional as F
    from pytorch_msssim import ms_ssim
    from pytorch_msssim.ssim import _fspecial_gauss_1d, _ssim

    if scales == len(MS_SSIM_WEIGHTS) and win_size == WIN_SIZE:
        return ms_ssim(x, y, data_range=1.0, size_average=False, win_size=win_size, win_sigma=WIN_SIGMA)
    # Fewer scales than the library allows: its own per-scale _ssim and pooling, with renormalised weights.
    weights = torch.tensor(_scale_weights(scales), dtype=x.dtype, device=x.device)
    win = _fspecial_gauss_1d(win_size, WIN_SIGMA).repeat([x.shape[1], 1, 1, 1])
    mcs = []
    for level in range(scales):
        ssim_per_channel, cs = _ssim(x, y, data_range=1.0, win=win, size_average=False, K=(0.01, 0.03))
        if level < scales - 1:
            mcs.append(torch.relu(cs))
            padding = [s % 2 for s in x.shape[2:]]
            x = F.avg_pool2d(x, kernel_size=2, padding=padding)
            y = F.avg_pool2d(y, kernel_size=2, padding=padding)
    stacked = torch.stack(mcs + [torch.relu(ssim_per_channel)], dim=0)
    return torch.prod(stacked ** weights.view(-1, 1, 1), dim=0).mean(1)


def ms_ssim_distance(
    image_a: ImageLike, image_b: ImageLike, *, exposure: float = 0.0, device: str | None = None
) -> float:
    """``1 - MS-SSIM`` of two linear images after the display encoding of the module docstring.

    Parameters
    ----------
    image_a, image_b : ndarray or path
        Linear images of one shape.
    exposure : float, default=0.0
        Stops applied before clipping (``2**exposure``).
    device : str, optional
        Torch device (default ``cpu``).

    Returns
    -------
    float
        In [0, 1]; 0 for identical images.

    Raises
    ------
    MetricError
        Shapes differ, non-finite values, torch or pytorch-msssim missing.
    """
    return MsSsimMetric(exposure=exposure, device=device).distance(image_a, image_b)


class MsSsimMetric(Metric):
    """Registry wrapper of MS-SSIM; ``pairwise`` runs pairs in batches on the torch device.

    Parameters
    ----------
    exposure : float, default=0.0
        Stops before the display encoding.
    device : str, optional
        Torch device (default ``cpu``).
    """

    name = "ms_ssim"

    def __init__(self, *, exposure: float = 0.0, device: str | None = None) -> None:
        require("torch", self.name)
        require("pytorch_msssim", self.name)
        self.exposure = float(exposure)
        self.device = torch_device(device, self.name)

    def options(self) -> dict[str, Any]:
        return {"exposure": self.exposure, "device": str(self.device)}

    def _encode(self, batch: np.ndarray) -> Any:
        import torch

        return torch.from_numpy(display_encode(batch, self.exposure)).to(self.device)

    def distance(self, image_a: ImageLike, image_b: ImageLike, *, mask_a: Any = None, mask_b: Any = None) -> float:
        import torch

        a, b = check_image_pair(image_a, image_b)
        scales, win = ms_ssim_scales(*a.shape[:2])
        with torch.no_grad():
            value = _ms_ssim_torch(self._encode(a[None]), self._encode(b[None]), scales=scales, win_size=win)
        return float(1.0 - value[0].item())

    def pairwise(self, images: Images, masks: Masks = None, *, show_progress: bool | None = False) -> np.ndarray:
        """All pairs, factored: per image and scale the local means and variances are computed
        once, and per pair only the blurred product ``E[xy]`` (1 filtering instead of the
        library's 5). Hand-written because the library filters every pair from scratch; it runs on
        the CPU with SciPy's separable filtering (about 2.5x faster here than torch's grouped
        convolution) and the library's own Gaussian window, and
        ``tests/metrics/test_ms_ssim.py`` checks it against the library pair by pair."""
        import torch.nn.functional as F
        from pytorch_msssim.ssim import _fspecial_gauss_1d

        batch = as_image_batch(images)
        n = len(batch)
        scales, win_size = ms_ssim_scales(*batch.shape[1:3])
        weights = _scale_weights(scales)
        window = _fspecial_gauss_1d(win_size, WIN_SIGMA).numpy().ravel().astype(np.float32)
        c1, c2 = np.float32(0.01**2), np.float32(0.03**2)
        import torch

        x = torch.from_numpy(display_encode(batch, self.exposure))
        pyramid = []  # per scale: (images, local means, local variances), N x C x h x w float32
        for level in range(scales):
            xs = x.numpy()
            mu = _valid_blur(xs, window)
            pyramid.append((xs, mu, _valid_blur(xs * xs, window) - mu * mu))
            if level < scales - 1:
                x = F.avg_pool2d(x, kernel_size=2, padding=[s % 2 for s in x.shape[2:]])
        rows, cols = np.triu_indices(n, k=1)
        out = np.zeros((n, n))
        starts = range(0, len(rows), _PAIRS_PER_BATCH)
        for start in progress(starts, total=len(starts), desc="ms_ssim pairs", enabled=show_progress):
            i = rows[start : start + _PAIRS_PER_BATCH]
            j = cols[start : start + _PAIRS_PER_BATCH]
            value = np.ones((len(i), batch.shape[-1]))  # prod over scales of term**weight, per pair and channel
            for level, (xs, mu, var) in enumerate(pyramid):
                mu1, mu2 = mu[i], mu[j]
                sigma12 = _valid_blur(xs[i] * xs[j], window) - mu1 * mu2
                cs_map = (2 * sigma12 + c2) / (var[i] + var[j] + c2)
                if level == scales - 1:  # the coarsest scale contributes the full SSIM, the finer ones cs
                    cs_map = ((2 * mu1 * mu2 + c1) / (mu1 * mu1 + mu2 * mu2 + c1)) * cs_map
                term = np.maximum(cs_map.reshape(len(i), cs_map.shape[1], -1).mean(-1, dtype=np.float64), 0.0)
                value *= term ** weights[level]
            out[i, j] = 1.0 - value.mean(1)  # the mean over channels, as the library
        return symmetrize(out + out.T)


def _valid_blur(images: np.ndarray, window: np.ndarray) -> np.ndarray:
    """Separable 'valid' filtering of N x C x H x W with a 1-D window along H and W, as
    pytorch-msssim's ``gaussian_filter`` (which skips a dimension shorter than the window)."""
    from scipy.ndimage import correlate1d

    r = len(window) // 2
    out = images
    for axis in (-1, -2):
        if out.shape[axis] >= len(window):
            out = correlate1d(out, window, axis=axis, mode="constant")
            out = out[..., r : out.shape[-1] - r] if axis == -1 else out[..., r : out.shape[-2] - r, :]
    return out
