"""Shared pieces of the torch-based metrics: the optional import, the device, the display encoding."""

from __future__ import annotations

import importlib
import logging
from typing import Any

import numpy as np

from ..errors import MetricError
from ..images import linear_to_srgb
from .defaults import DEVICE

__all__ = ["require", "torch_device", "display_encode", "quiet_cuda_notice"]

_EXTRA_HINT = "pip install 'translucency[perceptual]'"


def _no_cuda_runtime(record: logging.LogRecord) -> bool:
    # torch.utils.cpp_extension (imported by pyfvvdp) logs this on any machine that has a CUDA
    # toolkit but no GPU. It concerns building C++ extensions, which nothing here does; every other
    # record of that logger still gets through.
    return not str(record.msg).startswith("No CUDA runtime is found")


def quiet_cuda_notice() -> None:
    """Drop torch's "No CUDA runtime is found" log line at its source (the cpp_extension logger)."""
    logger = logging.getLogger("torch.utils.cpp_extension")
    if _no_cuda_runtime not in logger.filters:
        logger.addFilter(_no_cuda_runtime)


def require(module: str, metric: str) -> Any:
    """Import ``module`` (torch, lpips, pytorch_msssim, pyfvvdp) or raise one clear MetricError."""
    quiet_cuda_notice()
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MetricError(
            f"metric {metric!r} needs the package {module.split('.')[0]!r} ({exc.__class__.__name__}: {exc}); {_EXTRA_HINT}"
        ) from None


def torch_device(device: Any, metric: str) -> Any:
    """A torch device from a name (default :data:`~.defaults.DEVICE`)."""
    torch = require("torch", metric)
    try:
        dev = torch.device(device or DEVICE)
        torch.empty(1, device=dev)
    except (RuntimeError, TypeError, AssertionError) as exc:
        raise MetricError(
            f"metric {metric!r}: torch device {device!r} is not usable ({exc}); use --device cpu"
        ) from None
    return dev


def display_encode(batch: np.ndarray, exposure: float) -> np.ndarray:
    """Display encoding of linear HDR images: scale by ``2**exposure``, clip to [0, 1], sRGB-encode.

    The same encoding as the stimulus set's PNG previews (:func:`translucency.images.preview_8bit`)
    without the 8-bit rounding. Returns float32 N x C x H x W in [0, 1].
    """
    encoded = linear_to_srgb(np.asarray(batch, dtype=np.float32) * np.float32(2.0**exposure))
    return np.ascontiguousarray(np.moveaxis(encoded, -1, 1))
