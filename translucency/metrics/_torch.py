"""Shared pieces of the torch-based metrics: the optional import, the device, the display encoding."""
from __future__ import annotations

import importlib
from typing import Any

import numpy as np

from ..errors import MetricError
from ..images import linear_to_srgb

__all__ = ["require", "torch_device", "display_encode"]

_EXTRA_HINT = "pip install 'translucency[perceptual]'"


def require(module: str, metric: str) -> Any:
    """Import ``module`` (torch, lpips, pytorch_msssim, pyfvvdp) or raise one clear MetricError."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MetricError(
            f"metric {metric!r} needs the package {module.split('.')[0]!r} ({exc.__class__.__name__}: {exc}); {_EXTRA_HINT}"
        ) from None


def torch_device(device: Any, metric: str) -> Any:
    """A torch device from a name (default ``cpu``)."""
    torch = require("torch", metric)
    try:
        dev = torch.device(device or "cpu")
        torch.empty(1, device=dev)
    except (RuntimeError, TypeError, AssertionError) as exc:
        raise MetricError(f"metric {metric!r}: torch device {device!r} is not usable ({exc}); use --device cpu") from None
    return dev


def display_encode(batch: np.ndarray, exposure: float) -> np.ndarray:
    """Display encoding of linear HDR images: scale by ``2**exposure``, clip to [0, 1], sRGB-encode.

    The same encoding as the stimulus set's PNG previews (:func:`translucency.images.preview_8bit`)
    without the 8-bit rounding. Returns float32 N x C x H x W in [0, 1].
    """
    encoded = linear_to_srgb(np.asarray(batch, dtype=np.float32) * np.float32(2.0**exposure))
    return np.ascontiguousarray(np.moveaxis(encoded, -1, 1))
