"""The OIDN wrapper: shape, dtype, error reduction on synthetic noise, clear errors."""
from __future__ import annotations

import sys

import numpy as np
import pytest

from translucency.errors import RenderError
from translucency.stimuli.denoise import denoise_image, denoise_render, require_pyoidn


def _smooth_image(size: int = 48) -> np.ndarray:
    y, x = np.mgrid[0:size, 0:size] / size
    return np.stack([0.2 + 0.5 * x, 0.3 + 0.3 * np.sin(3 * y), 0.1 + 0.4 * x * y], axis=-1).astype(np.float32)


def _noisy(clean: np.ndarray, seed: int = 0) -> np.ndarray:
    # Multiplicative Gamma noise: non-negative and skewed like a Monte Carlo estimate at 4 spp.
    return (clean * np.random.default_rng(seed).gamma(4.0, 0.25, clean.shape)).astype(np.float32)


def test_denoise_shape_dtype_and_mse_reduction():
    clean = _smooth_image()
    noisy = _noisy(clean)
    out = denoise_image(noisy.astype(np.float64))
    assert out.shape == clean.shape
    assert out.dtype == np.float32
    assert np.all(out >= 0)
    mse_noisy = float(((noisy - clean) ** 2).mean())
    mse_out = float(((out - clean) ** 2).mean())
    # Measured: about 100x lower (0.044 -> 0.0004); demand 10x.
    assert mse_out < mse_noisy / 10


def test_denoise_with_feature_buffers():
    clean = _smooth_image()
    normal = np.zeros_like(clean)
    normal[..., 2] = 1.0
    out = denoise_image(_noisy(clean, 1), albedo=np.clip(clean, 0, 1), normal=normal, quality="fast")
    assert out.shape == clean.shape
    assert float(((out - clean) ** 2).mean()) < float(((_noisy(clean, 1) - clean) ** 2).mean()) / 10


def test_missing_pyoidn_names_the_install_command(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyoidn", None)  # makes `import pyoidn` raise ImportError
    with pytest.raises(RenderError, match=r"pip install pyoidn"):
        require_pyoidn()
    with pytest.raises(RenderError, match=r"pip install pyoidn"):
        denoise_image(_smooth_image(8))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"color": np.zeros((8, 8))}, "H x W x 3"),
        ({"color": np.full((8, 8, 3), np.nan)}, "NaN"),
        ({"color": np.zeros((8, 8, 3)), "albedo": np.zeros((4, 4, 3))}, "albedo buffer is 4 x 4"),
        ({"color": np.zeros((8, 8, 3)), "normal": np.zeros((8, 8, 3))}, "together with an albedo"),
        ({"color": np.zeros((8, 8, 3)), "quality": "best"}, "unknown OIDN quality"),
    ],
)
def test_denoise_errors(kwargs, match):
    with pytest.raises(RenderError, match=match):
        denoise_image(**kwargs)


def test_denoise_render_rejects_unknown_features():
    with pytest.raises(RenderError, match="unknown denoise features"):
        denoise_render(np.zeros((8, 8, 3), np.float32), {}, features="depth")
