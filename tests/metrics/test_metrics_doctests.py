"""The docstring examples of the metrics modules run and hold."""

import doctest
import importlib

import pytest


@pytest.mark.parametrize(
    "module", ["base", "cubic_root", "anisoshading", "ms_ssim", "fovvideovdp", "lpips", "learned", "matrix", "io"]
)
def test_docstring_examples(module):
    mod = importlib.import_module(f"translucency.metrics.{module}")
    result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS)
    assert result.failed == 0
    if module in ("base", "cubic_root", "anisoshading", "learned"):  # the modules with examples: they must have run
        assert result.attempted > 0
